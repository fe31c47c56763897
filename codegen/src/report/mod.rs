//! The HTML report of a simulated spec: one self-contained page (inline CSS,
//! pictures embedded as base64 PNG data URIs, no script, no external link)
//! with the spec, the grid (trims, gains, closed-loop poles, the midpoint
//! stability check), the table sizes, the MPC tuning, and every scenario's
//! metrics and pictures.
//!
//! The page is a pure function of its input: no time stamp, no path other
//! than the spec's as given, every number formatted explicitly, so the same
//! input gives the same bytes. [`write_report`] writes `report.html` only
//! (the pictures are inside it; `sim::plot::write_plots` writes them as
//! files when wanted).

use crate::design::TimeDomain;
use crate::grid::{GridResult, NodeResult};
use crate::sim::flight::{Flight, Metrics};
use crate::sim::output::NO_STATE_LIMITS;
use crate::sim::plot::{
    self, frame, padded_range, render_png, Canvas, DrawResult, PlotError, FONT,
};
use crate::sim::scenario::Scenario;
use crate::sim::Simulation;
use crate::spec::{ModelSpec, Spec};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What the report shows.
pub struct ReportInput<'a> {
    /// The generated spec.
    pub sim: &'a Simulation,
    /// Every scenario with its flights (one per controller, in column
    /// order).
    pub scenarios: Vec<(&'a Scenario, &'a [Flight])>,
}

/// The page. A picture that cannot be drawn is replaced by a visible error
/// note (use [`write_report`] to fail instead).
pub fn html(input: &ReportInput<'_>) -> String {
    page(input, false).unwrap_or_else(|e| {
        // `page` fails only when strict; keep the signature total anyway
        format!("<!DOCTYPE html><p>{}</p>", escape(&e.to_string()))
    })
}

/// Writes `dir/report.html` atomically (creating `dir`) and returns its
/// path; fails on the first picture that cannot be drawn.
pub fn write_report(dir: &Path, input: &ReportInput<'_>) -> Result<PathBuf, PlotError> {
    let text = page(input, true)?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let path = dir.join("report.html");
    plot::write_atomic(&path, text.as_bytes())?;
    Ok(path)
}

/// Escapes text for HTML content and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= c.len() {
                out.push(char::from(T[(n >> shift) as usize & 63]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// `v` with `digits` significant digits (scientific outside `[1e-3, 1e6)`).
pub fn num(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{:.*e}", digits.saturating_sub(1), v);
    }
    let decimals = (digits as i32 - 1 - a.log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}

/// `v` rounded to 9 decimals, shortest form (`-10`, `0.125`): for values
/// written by people (breakpoints, rates).
pub fn short(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let r = (v * 1e9).round() / 1e9 + 0.0;
    if r.is_finite() {
        format!("{r}")
    } else {
        format!("{v}")
    }
}

const CSS: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:2em auto;\
max-width:1240px;padding:0 1em;color:#222;line-height:1.4}\
h1{font-size:1.7em}h2{border-bottom:2px solid #ddd;padding-bottom:.2em;margin-top:2em}\
table{border-collapse:collapse;margin:.6em 0}td,th{border:1px solid #ccc;padding:.25em .6em;\
text-align:left;vertical-align:top}th{background:#f3f3f3}td.n{text-align:right;\
font-variant-numeric:tabular-nums}img{max-width:100%;height:auto;border:1px solid #eee;\
margin:.5em 0}code,pre{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:.9em}\
pre{background:#f7f7f7;padding:.8em;overflow-x:auto}.bad{color:#b00;font-weight:bold}\
.error{background:#fee;border:1px solid #b00;padding:.5em}nav a{margin-right:1em}";

struct Page {
    out: String,
    strict: bool,
}

impl Page {
    fn raw(&mut self, s: &str) {
        self.out.push_str(s);
    }

    fn text(&mut self, tag: &str, s: &str) {
        let _ = writeln!(self.out, "<{tag}>{}</{tag}>", escape(s));
    }

    /// A table: header cells, then rows of `(cell, numeric)`.
    fn table(&mut self, head: &[String], rows: &[Vec<(String, bool)>]) {
        self.raw("<table><tr>");
        for h in head {
            let _ = write!(self.out, "<th>{}</th>", escape(h));
        }
        self.raw("</tr>\n");
        for r in rows {
            self.raw("<tr>");
            for (c, numeric) in r {
                let class = if *numeric { " class=\"n\"" } else { "" };
                let _ = write!(self.out, "<td{class}>{}</td>", escape(c));
            }
            self.raw("</tr>\n");
        }
        self.raw("</table>\n");
    }

    fn picture(&mut self, alt: &str, png: Result<Vec<u8>, PlotError>) -> Result<(), PlotError> {
        match png {
            Ok(bytes) => {
                let _ = writeln!(
                    self.out,
                    "<img alt=\"{}\" src=\"data:image/png;base64,{}\">",
                    escape(alt),
                    base64(&bytes)
                );
                Ok(())
            }
            Err(e) if !self.strict => {
                let _ = writeln!(
                    self.out,
                    "<p class=\"error\">picture unavailable: {}</p>",
                    escape(&e.to_string())
                );
                Ok(())
            }
            Err(e) => Err(e),
        }
    }
}

fn kv(rows: &[(&str, String)]) -> Vec<Vec<(String, bool)>> {
    rows.iter()
        .map(|(k, v)| vec![(k.to_string(), false), (v.clone(), false)])
        .collect()
}

fn page(input: &ReportInput<'_>, strict: bool) -> Result<String, PlotError> {
    let sim = input.sim;
    let spec = &sim.spec;
    let g = &sim.generated;
    let mut p = Page {
        out: String::new(),
        strict,
    };
    p.raw("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    let _ = writeln!(
        p.out,
        "<title>gainsched report: {}</title>\n<style>{CSS}</style>\n</head>\n<body>",
        escape(&spec.name)
    );
    p.text("h1", &format!("gainsched report: {}", spec.name));
    p.raw("<nav><a href=\"#spec\">spec</a><a href=\"#grid\">grid</a><a href=\"#sizes\">tables</a>");
    if g.mpc.is_some() {
        p.raw("<a href=\"#mpc\">MPC</a>");
    }
    for (i, (s, _)) in input.scenarios.iter().enumerate() {
        let _ = write!(p.out, "<a href=\"#scenario-{i}\">{}</a>", escape(&s.name));
    }
    p.raw("</nav>\n");

    spec_section(&mut p, sim);
    grid_section(&mut p, spec, &g.grid)?;

    p.raw("<h2 id=\"sizes\">Tables</h2>\n");
    p.table(
        &["table".into(), "bytes".into()],
        &[
            vec![
                ("gain schedule".into(), false),
                (g.table_bytes.to_string(), true),
            ],
            vec![("MPC".into(), false), (g.mpc_bytes.to_string(), true)],
        ],
    );

    if let Some(m) = &g.mpc {
        p.raw("<h2 id=\"mpc\">MPC</h2>\n");
        let t = &m.tuning;
        let auto = |a: bool| if a { " (auto)" } else { " (spec)" };
        let horizon = spec
            .mpc
            .as_ref()
            .map_or_else(|| "?".into(), |c| c.horizon.to_string());
        let unit = spec.input_units.first().cloned().unwrap_or_default();
        p.table(
            &["".into(), "".into()],
            &kv(&[
                ("operating point", m.label.clone()),
                ("horizon", horizon),
                ("rho", format!("{}{}", num(t.rho, 4), auto(t.auto_rho))),
                (
                    "ADMM iterations",
                    format!("{}{}", t.iterations, auto(t.auto_iterations)),
                ),
                (
                    "tolerance (first input)",
                    format!("{} {unit}", num(t.tolerance, 4)),
                ),
                (
                    "worst |u0 ADMM - u0 Clarabel|",
                    format!("{} {unit}", num(t.worst_error, 4)),
                ),
                (
                    "median |u0 ADMM - u0 Clarabel|",
                    format!("{} {unit}", num(t.median_error, 4)),
                ),
                (
                    "samples (with an active limit)",
                    format!("{} ({})", t.samples, t.active),
                ),
                (
                    "terminal LQR stability margin",
                    num(m.lqr.stability_margin, 6),
                ),
            ]),
        );
    }

    for (i, (scenario, flights)) in input.scenarios.iter().enumerate() {
        scenario_section(&mut p, i, sim, scenario, flights)?;
    }

    p.raw("<h2>Generation report</h2>\n<details><summary>text report of <code>gainsched generate</code></summary>\n");
    p.text("pre", &g.report);
    p.raw("</details>\n");
    let _ = writeln!(
        p.out,
        "<p><small>gainsched-codegen {}; spec sha256 <code>{}</code></small></p>\n</body>\n</html>",
        escape(env!("CARGO_PKG_VERSION")),
        escape(&spec.sha256)
    );
    Ok(p.out)
}

fn spec_section(p: &mut Page, sim: &Simulation) {
    let spec = &sim.spec;
    let g = &sim.generated;
    p.raw("<h2 id=\"spec\">Spec</h2>\n");
    let rate = match spec.rate_hz {
        Some(r) => format!("{} Hz (discrete design)", short(r)),
        None => format!("continuous design, flown at {} Hz", num(sim.rate_hz, 6)),
    };
    let model = match &spec.model {
        ModelSpec::Nonlinear(_) => "nonlinear (trimmed at every node)",
        ModelSpec::Linear(_) => "linear",
    };
    p.table(
        &["".into(), "".into()],
        &kv(&[
            ("name", spec.name.clone()),
            ("file", spec.file.display().to_string()),
            ("sha256", spec.sha256.clone()),
            ("model", model.into()),
            ("rate", rate),
            ("grid", format!("{} nodes", g.grid.nodes.len())),
            ("states", spec.states.join(", ")),
            ("inputs", spec.inputs.join(", ")),
        ]),
    );
    p.text("h3", "Scheduling axes");
    let rows: Vec<Vec<(String, bool)>> = spec
        .axes
        .iter()
        .map(|a| {
            let bp: Vec<String> = a.breakpoints.iter().map(|b| short(b / a.factor)).collect();
            vec![
                (a.variable.clone(), false),
                (a.unit.clone(), false),
                (a.breakpoints.len().to_string(), true),
                (bp.join(", "), false),
            ]
        })
        .collect();
    p.table(
        &[
            "variable".into(),
            "unit".into(),
            "breakpoints".into(),
            "values".into(),
        ],
        &rows,
    );
    p.text("h3", "Weights (SI units)");
    let diag =
        |m: &faer::Mat<f64>, names: &[String], units: &[String]| -> Vec<Vec<(String, bool)>> {
            (0..m.nrows().min(m.ncols()))
                .map(|i| {
                    let unit = units.get(i).map_or("", String::as_str);
                    vec![
                        (
                            names.get(i).cloned().unwrap_or_else(|| format!("#{i}")),
                            false,
                        ),
                        (unit.to_string(), false),
                        (num(m[(i, i)], 6), true),
                    ]
                })
                .collect()
        };
    let mut rows = diag(&spec.q, &spec.states, &spec.state_units);
    for r in &mut rows {
        r.insert(0, ("Q".into(), false));
    }
    let mut r_rows = diag(&spec.r, &spec.inputs, &spec.input_units);
    for r in &mut r_rows {
        r.insert(0, ("R".into(), false));
    }
    rows.extend(r_rows);
    p.table(
        &[
            "weight".into(),
            "variable".into(),
            "unit".into(),
            "diagonal".into(),
        ],
        &rows,
    );
    p.text("h3", "Input limits");
    let c = &spec.constraints;
    if c.labels.is_empty() {
        p.text("p", "none");
    } else {
        let rows: Vec<Vec<(String, bool)>> =
            c.labels.iter().map(|l| vec![(l.clone(), false)]).collect();
        p.table(&["G u <= h".into()], &rows);
    }
}

fn grid_section(p: &mut Page, spec: &Spec, grid: &GridResult) -> Result<(), PlotError> {
    p.raw("<h2 id=\"grid\">Grid</h2>\n");
    let slice = match spec.axes.len() {
        0 | 1 => String::new(),
        2 => String::new(),
        _ => {
            let others: Vec<String> = spec.axes[2..]
                .iter()
                .map(|a| {
                    let b = &a.breakpoints[a.breakpoints.len() / 2];
                    format!("{} = {} {}", a.variable, short(b / a.factor), a.unit)
                })
                .collect();
            format!(" (slice at {})", others.join(", "))
        }
    };
    p.text(
        "p",
        &format!("Trim inputs and the size of each input's gain row over the grid{slice}."),
    );
    let png = render_png("grid-gains.png", (plot::WIDTH, plot::HEIGHT), |root| {
        grid_maps(root, spec, grid)
    });
    p.picture("trim inputs and gain norms over the grid", png)?;
    let png = render_png("grid-poles.png", (plot::WIDTH, 600), |root| {
        poles(root, grid)
    });
    p.picture("closed-loop poles of every node", png)?;

    p.text("h3", "Midpoint stability check");
    let (name, stable) = match grid.domain {
        TimeDomain::Discrete => ("spectral radius", 1.0),
        TimeDomain::Continuous => ("spectral abscissa", 0.0),
    };
    if grid.midpoints.is_empty() {
        p.text("p", "No cells (every axis has a single breakpoint).");
        return Ok(());
    }
    let mut order: Vec<usize> = (0..grid.midpoints.len()).collect();
    order.sort_by(|a, b| {
        grid.midpoints[*b]
            .margin
            .total_cmp(&grid.midpoints[*a].margin)
            .then(a.cmp(b))
    });
    let unstable = grid
        .midpoints
        .iter()
        .filter(|m| m.margin >= stable || m.margin.is_nan())
        .count();
    let verdict = if unstable == 0 {
        format!(
            "All {} cell midpoints are stable with the interpolated gain ({name} < {stable}).",
            grid.midpoints.len()
        )
    } else {
        format!(
            "{unstable} of {} cell midpoints are NOT stable with the interpolated gain ({name} >= {stable}).",
            grid.midpoints.len()
        )
    };
    if unstable == 0 {
        p.text("p", &verdict);
    } else {
        let _ = writeln!(p.out, "<p class=\"bad\">{}</p>", escape(&verdict));
    }
    let row = |i: &usize| {
        let m = &grid.midpoints[*i];
        vec![(m.label.clone(), false), (num(m.margin, 8), true)]
    };
    let head = ["cell midpoint".to_string(), name.to_string()];
    let worst: Vec<_> = order.iter().take(10).map(row).collect();
    p.text("p", "Worst cells (closest to instability):");
    p.table(&head, &worst);
    if order.len() > 10 {
        p.raw("<details><summary>every cell</summary>\n");
        let all: Vec<_> = (0..grid.midpoints.len()).map(|i| row(&i)).collect();
        p.table(&head, &all);
        p.raw("</details>\n");
    }
    Ok(())
}

fn scenario_section(
    p: &mut Page,
    i: usize,
    sim: &Simulation,
    scenario: &Scenario,
    flights: &[Flight],
) -> Result<(), PlotError> {
    let _ = writeln!(
        p.out,
        "<h2 id=\"scenario-{i}\">Scenario: {}</h2>",
        escape(&scenario.name)
    );
    if !scenario.description.is_empty() {
        p.text("p", &scenario.description);
    }
    p.text(
        "p",
        &format!(
            "{} s at {} Hz; settled means the position error stays within {} mm over the final {} s.",
            short(scenario.duration),
            short(sim.rate_hz),
            short(scenario.settle.tolerance * 1e3),
            short(scenario.settle.window)
        ),
    );
    if flights.is_empty() {
        p.text("p", "No flights.");
        return Ok(());
    }
    let mut head = vec!["metric".to_string()];
    head.extend(flights.iter().map(|f| f.controller.name().to_string()));
    let rows: Vec<Vec<(String, bool)>> = METRICS
        .iter()
        .map(|(label, f)| {
            let mut r = vec![(label.to_string(), false)];
            r.extend(flights.iter().map(|fl| (f(&fl.metrics), true)));
            r
        })
        .collect();
    p.table(&head, &rows);
    match plot::render_plots(scenario, flights, &sim.limits, &sim.spec.inputs) {
        Ok(pictures) => {
            for (name, bytes) in pictures {
                p.picture(&name, Ok(bytes))?;
            }
        }
        Err(e) => p.picture(&scenario.name, Err(e))?,
    }
    Ok(())
}

type MetricRow = (&'static str, fn(&Metrics) -> String);

fn pct(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

/// The metrics table's rows: label with unit, value.
const METRICS: &[MetricRow] = &[
    ("RMS position error (mm)", |m| num(m.rms_position * 1e3, 4)),
    ("max position error (mm)", |m| num(m.max_position * 1e3, 4)),
    ("RMS x-y error (mm)", |m| num(m.rms_xy * 1e3, 4)),
    ("final position error (mm)", |m| num(m.final_error * 1e3, 4)),
    ("settled", |m| if m.settled { "yes" } else { "no" }.into()),
    ("settling time (s)", |m| {
        m.settling_time
            .map_or_else(|| "never".into(), |t| num(t, 4))
    }),
    ("max tilt (deg)", |m| num(m.max_tilt_deg, 4)),
    ("max |phi| (deg)", |m| num(m.max_abs_phi_deg, 4)),
    ("max |theta| (deg)", |m| num(m.max_abs_theta_deg, 4)),
    ("time beyond the state limits (s)", |m| {
        m.max_state_limit_excess.map_or_else(
            || NO_STATE_LIMITS.into(),
            |_| num(m.time_beyond_state_limit, 4),
        )
    }),
    ("largest state-limit excess (row units)", |m| {
        m.max_state_limit_excess
            .map_or_else(|| NO_STATE_LIMITS.into(), |e| num(e, 4))
    }),
    ("peak acceleration (g)", |m| num(m.peak_acceleration_g, 4)),
    ("periods on a limit", |m| pct(m.limit_active_share)),
    ("violations before projection", |m| {
        m.violations_before_projection.to_string()
    }),
    ("largest violation before projection (V)", |m| {
        num(m.max_violation_before_projection, 4)
    }),
    ("violations sent (must be 0)", |m| {
        m.violations_sent.to_string()
    }),
    ("fallbacks", |m| m.fallbacks.to_string()),
    ("periods outside the grid", |m| pct(m.clamped_share)),
    ("mean solver iterations", |m| num(m.mean_iterations, 4)),
];

// ---- grid pictures ----

mod pictures;
use pictures::*;

#[cfg(test)]
mod tests;
