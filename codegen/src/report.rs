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
use crate::schedule::{GridResult, NodeResult};
use crate::sim::flight::{Flight, Metrics};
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

/// Viridis, sampled at 11 points and interpolated.
fn viridis(t: f64) -> RGBColor {
    const C: [(f64, f64, f64); 11] = [
        (0.267, 0.005, 0.329),
        (0.283, 0.141, 0.458),
        (0.254, 0.265, 0.530),
        (0.207, 0.372, 0.553),
        (0.164, 0.471, 0.558),
        (0.128, 0.567, 0.551),
        (0.135, 0.659, 0.518),
        (0.267, 0.749, 0.441),
        (0.478, 0.821, 0.319),
        (0.741, 0.873, 0.150),
        (0.993, 0.906, 0.144),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 10.0;
    let i = (x.floor() as usize).min(9);
    let f = x - i as f64;
    let mix = |a: f64, b: f64| ((a + (b - a) * f) * 255.0).round() as u8;
    let (a, b) = (C[i], C[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A tick label on a breakpoint axis: 4 decimals at most, no `-0`.
fn tick(v: f64) -> String {
    let s = format!("{:.4}", v + 0.0);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// Cell edges around breakpoints `b` (midpoints, extended at the ends).
fn edges(b: &[f64]) -> Vec<f64> {
    match b {
        [] => vec![],
        [x] => {
            let h = (x.abs() * 0.1).max(0.5);
            vec![x - h, x + h]
        }
        _ => {
            let n = b.len();
            let mut e = vec![b[0] - 0.5 * (b[1] - b[0])];
            e.extend(b.windows(2).map(|w| 0.5 * (w[0] + w[1])));
            e.push(b[n - 1] + 0.5 * (b[n - 1] - b[n - 2]));
            e
        }
    }
}

/// The nodes shown: all for 1 or 2 axes, else those at the centre of axes
/// 3 and up.
fn shown_nodes<'g>(spec: &Spec, grid: &'g GridResult) -> Vec<&'g NodeResult> {
    let centre: Vec<usize> = spec.axes.iter().map(|a| a.breakpoints.len() / 2).collect();
    grid.nodes
        .iter()
        .filter(|n| n.index.iter().zip(&centre).skip(2).all(|(i, c)| i == c))
        .collect()
}

fn row_norm(k: &faer::Mat<f64>, i: usize) -> f64 {
    if i >= k.nrows() {
        return f64::NAN;
    }
    (0..k.ncols())
        .map(|j| k[(i, j)] * k[(i, j)])
        .sum::<f64>()
        .sqrt()
}

fn grid_maps(root: &Canvas<'_>, spec: &Spec, grid: &GridResult) -> DrawResult {
    let area = frame(root, "Trim inputs and gain-row norms over the grid", &[])?;
    let nu = spec.inputs.len().min(3);
    let panels = area.split_evenly((2, nu.max(1)));
    let nodes = shown_nodes(spec, grid);
    for i in 0..nu {
        let name = &spec.inputs[i];
        let unit = spec.input_units.get(i).map_or("", String::as_str);
        let trim: Vec<f64> = nodes
            .iter()
            .map(|n| n.u_trim.get(i).copied().unwrap_or(f64::NAN))
            .collect();
        let gain: Vec<f64> = nodes.iter().map(|n| row_norm(&n.lqr.k, i)).collect();
        map(
            &panels[i],
            spec,
            &nodes,
            &trim,
            &format!("trim {name} ({unit})"),
        )?;
        map(
            &panels[nu + i],
            spec,
            &nodes,
            &gain,
            &format!("|K row {name}| (SI)"),
        )?;
    }
    Ok(())
}

/// One map: a heat map over the first two axes, a line over one axis, a
/// single value without axes.
fn map(
    area: &Canvas<'_>,
    spec: &Spec,
    nodes: &[&NodeResult],
    values: &[f64],
    caption: &str,
) -> DrawResult {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let axis_values = |k: usize| -> Vec<f64> {
        let a = &spec.axes[k];
        a.breakpoints.iter().map(|b| b / a.factor).collect()
    };
    let desc = |k: usize| format!("{} ({})", spec.axes[k].variable, spec.axes[k].unit);
    if spec.axes.len() < 2 {
        let xs: Vec<f64> = match spec.axes.len() {
            1 => nodes
                .iter()
                .map(|n| n.values.first().copied().unwrap_or(0.0) / spec.axes[0].factor)
                .collect(),
            _ => vec![0.0; nodes.len()],
        };
        let (x0, x1) = padded_range(xs.iter().copied(), 1.0);
        let (y0, y1) = padded_range(values.iter().copied(), 1e-3 * hi.abs().max(1e-9));
        let mut chart = ChartBuilder::on(area)
            .caption(caption, (FONT, 18))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let x_desc = if spec.axes.len() == 1 {
            desc(0)
        } else {
            String::new()
        };
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.12))
            .draw()?;
        let pts: Vec<(f64, f64)> = xs
            .iter()
            .copied()
            .zip(values.iter().copied())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let color = RGBColor(31, 119, 180);
        chart.draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))?;
        chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))?;
        return Ok(());
    }
    let (xb, yb) = (axis_values(0), axis_values(1));
    let (xe, ye) = (edges(&xb), edges(&yb));
    let (Some(&x0), Some(&x1), Some(&y0), Some(&y1)) =
        (xe.first(), xe.last(), ye.first(), ye.last())
    else {
        return Err("an axis without breakpoints".into());
    };
    let constant = lo <= hi && hi - lo <= 1e-6 * lo.abs().max(hi.abs()) + 1e-9;
    let caption = if constant {
        format!("{caption}: {} everywhere", num(0.5 * (lo + hi), 6))
    } else {
        caption.to_string()
    };
    let (chart_area, bar_area) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(104));
    let mut chart = ChartBuilder::on(&chart_area)
        .caption(caption, (FONT, 18))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(desc(0))
        .y_desc(desc(1))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .draw()?;
    // colour scale: the padded value range (a near-constant map is one colour)
    let (b0, b1) = if lo <= hi {
        padded_range([lo, hi], 1e-6 * lo.abs().max(hi.abs()) + 1e-9)
    } else {
        (-1.0, 1.0)
    };
    let t = |v: f64| (v - b0) / (b1 - b0);
    chart.draw_series(nodes.iter().zip(values).filter_map(|(n, v)| {
        let (i, j) = (*n.index.first()?, *n.index.get(1)?);
        let color = if v.is_finite() {
            viridis(t(*v))
        } else {
            RGBColor(200, 200, 200)
        };
        Some(Rectangle::new(
            [(xe[i], ye[j]), (*xe.get(i + 1)?, *ye.get(j + 1)?)],
            color.filled(),
        ))
    }))?;
    if constant {
        return Ok(());
    }
    let mut bar = ChartBuilder::on(&bar_area)
        .margin_top(40)
        .margin_bottom(48)
        .margin_left(4)
        .right_y_label_area_size(74)
        .build_cartesian_2d(0.0..1.0, b0..b1)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .label_style((FONT, 13))
        .draw()?;
    let steps = 64;
    bar.draw_series((0..steps).map(|k| {
        let a = b0 + (b1 - b0) * k as f64 / steps as f64;
        let b = b0 + (b1 - b0) * (k + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], viridis(t(0.5 * (a + b))).filled())
    }))?;
    Ok(())
}

fn poles(root: &Canvas<'_>, grid: &GridResult) -> DrawResult {
    let discrete = grid.domain == TimeDomain::Discrete;
    let title = if discrete {
        "Closed-loop poles of every node (z-plane, unit circle dashed)"
    } else {
        "Closed-loop poles of every node (s-plane)"
    };
    let area = frame(root, title, &[])?;
    let all: Vec<(f64, f64)> = grid
        .nodes
        .iter()
        .flat_map(|n| n.lqr.closed_loop_eigenvalues.iter().copied())
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .collect();
    // distance to the stability boundary, to pick the slow half
    let slack = |p: &(f64, f64)| {
        if discrete {
            1.0 - p.0.hypot(p.1)
        } else {
            -p.0
        }
    };
    let mut slow = all.clone();
    slow.sort_by(|a, b| slack(a).total_cmp(&slack(b)));
    slow.truncate(all.len().div_ceil(2));
    let panels = area.split_evenly((1, 2));
    pole_panel(&panels[0], &all, discrete, true, "all poles")?;
    pole_panel(
        &panels[1],
        &slow,
        discrete,
        false,
        "zoom: the half closest to the stability boundary",
    )?;
    Ok(())
}

fn pole_panel(
    area: &Canvas<'_>,
    pts: &[(f64, f64)],
    discrete: bool,
    whole: bool,
    caption: &str,
) -> DrawResult {
    let with_circle = discrete && whole;
    let extra: Vec<(f64, f64)> = if with_circle {
        vec![(-1.0, -1.0), (1.0, 1.0)]
    } else {
        vec![]
    };
    let (x0, x1) = padded_range(pts.iter().chain(&extra).map(|p| p.0), 1e-6);
    let (y0, y1) = padded_range(pts.iter().chain(&extra).map(|p| p.1), 1e-6);
    let (x_desc, y_desc) = if discrete {
        ("Re z", "Im z")
    } else {
        ("Re s (1/s)", "Im s (rad/s)")
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    let boundary = plot::LIMIT.stroke_width(2);
    if discrete {
        let circle: Vec<(f64, f64)> = (0..=720)
            .map(|k| {
                let a = k as f64 * std::f64::consts::PI / 360.0;
                (a.cos(), a.sin())
            })
            .filter(|(x, y)| *x >= x0 && *x <= x1 && *y >= y0 && *y <= y1)
            .collect();
        chart.draw_series(DashedLineSeries::new(circle, 6, 4, boundary))?;
    } else if x0 < 0.0 && x1 > 0.0 {
        chart.draw_series(DashedLineSeries::new(
            [(0.0, y0), (0.0, y1)],
            6,
            4,
            boundary,
        ))?;
    }
    let color = RGBColor(31, 119, 180);
    chart.draw_series(pts.iter().map(|p| Cross::new(*p, 4, color.stroke_width(1))))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plot::tests::{decode, flight, limits, scenario};
    use crate::sim::scenario::ControllerKind;
    use crate::spec::Spec;

    fn spec(text: &str) -> Spec {
        Spec::parse(Path::new("test.toml"), text).unwrap()
    }

    const GRID: &str = r#"
name = "robofly_small"
rate = 1000.0
[model]
kind = "robofly"
[weights]
state_units = "si"
input_units = "si"
Q = { diag = [0.02, 0.02, 0.01, 0.1, 0.1, 0.1, 1.0, 1.0, 4.0, 4.0] }
R = { diag = [2.0, 1.0, 1.0] }
[[axes]]
variable = "u"
breakpoints = [-0.25, 0.0, 0.25]
unit = "m/s"
[[axes]]
variable = "theta"
breakpoints = [-10.0, 0.0, 10.0]
unit = "deg"
[trim]
free = ["A", "dA", "Vo"]
targets = ["w", "p", "q"]
initial = { A = 120.0 }
[constraints]
box = { A = [0.0, 250.0] }
linear = [{ G = [[1, 1, 1], [1, 1, -1], [1, -1, 1], [1, -1, -1]], h = [250, 250, 250, 250] }]
"#;

    fn images(html: &str) -> Vec<Vec<u8>> {
        html.split("src=\"data:image/png;base64,")
            .skip(1)
            .map(|s| unbase64(&s[..s.find('"').unwrap()]))
            .collect()
    }

    fn unbase64(s: &str) -> Vec<u8> {
        const T: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut bits = 0u32;
        let mut n = 0;
        let mut out = vec![];
        for c in s.bytes().filter(|c| *c != b'=') {
            bits = (bits << 6) | T.iter().position(|t| *t == c).unwrap() as u32;
            n += 6;
            if n >= 8 {
                n -= 8;
                out.push((bits >> n) as u8);
            }
        }
        out
    }

    #[test]
    fn base64_and_escape_follow_the_standards() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
        assert_eq!(unbase64(&base64(&[0, 255, 7, 9, 200])), [0, 255, 7, 9, 200]);
        assert_eq!(
            escape("<a href=\"x\">'&'</a>"),
            "&lt;a href=&quot;x&quot;&gt;&#39;&amp;&#39;&lt;/a&gt;"
        );
        assert_eq!(num(0.000123456, 3), "1.23e-4");
        assert_eq!(num(129.1937, 4), "129.2");
        assert_eq!(num(0.25, 4), "0.2500");
        assert_eq!(num(-2.0, 1), "-2");
        assert_eq!(short(-10.000000000000002), "-10");
        assert_eq!(short(-1e-12), "0");
        assert_eq!(short(0.125), "0.125");
    }

    #[test]
    fn the_report_has_every_section_embeds_valid_pngs_and_escapes_text() {
        let sim = Simulation::new(spec(GRID), None).unwrap();
        let s = scenario("circle");
        let flights = vec![
            flight(ControllerKind::HoverLqr, 0.05, 600),
            flight(ControllerKind::ScheduledLqr, 0.01, 600),
        ];
        let input = ReportInput {
            sim: &sim,
            scenarios: vec![(&s, &flights)],
        };
        let page = html(&input);
        for needle in [
            "<h2 id=\"spec\">Spec</h2>",
            "<h2 id=\"grid\">Grid</h2>",
            "Midpoint stability check",
            "All 4 cell midpoints are stable",
            "<h2 id=\"sizes\">Tables</h2>",
            "<h2 id=\"scenario-0\">Scenario: circle</h2>",
            "<th>hover-lqr</th><th>scheduled-lqr</th>",
            "RMS position error (mm)",
            "-10, 0, 10",
            "robofly_small",
            &sim.spec.sha256,
        ] {
            assert!(page.contains(needle), "missing {needle}");
        }
        // the scenario's description is escaped, nothing external is loaded
        assert!(page.contains("a &lt;small&gt; circle &amp; more"));
        assert!(!page.contains("<small> circle"));
        assert!(!page.contains("http://") && !page.contains("https://"));
        assert!(!page.contains("<script") && !page.contains("picture unavailable"));
        assert!(!page.contains("id=\"mpc\""), "no [mpc] section in the spec");
        // 2 grid pictures + 3 per scenario, all decodable
        let pngs = images(&page);
        assert_eq!(pngs.len(), 5);
        for (k, png) in pngs.iter().enumerate() {
            let (w, h, _) = decode(png);
            assert_eq!(w, plot::WIDTH, "picture {k}");
            assert!(h == plot::HEIGHT || h == 600, "picture {k}: {h}");
        }
        // deterministic, and written atomically as the only file
        assert_eq!(page, html(&input));
        let dir = std::env::temp_dir().join(format!("gainsched-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = write_report(&dir, &input).unwrap();
        assert_eq!(path, dir.join("report.html"));
        assert_eq!(std::fs::read_to_string(&path).unwrap(), page);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        // a file where the directory should be: a one-line error naming it
        let bad = path.join("sub");
        let e = write_report(&bad, &input).unwrap_err();
        assert!(e.to_string().starts_with(&bad.display().to_string()), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
        // without flight records: strict writing fails, the page says why
        let mut none = flights.clone();
        for f in &mut none {
            f.records.clear();
        }
        let input = ReportInput {
            sim: &sim,
            scenarios: vec![(&s, &none)],
        };
        assert!(html(&input).contains("picture unavailable: circle-xy.png: nothing to plot"));
        assert!(matches!(
            write_report(&dir, &input),
            Err(PlotError::Empty { .. })
        ));
        let _ = limits();
    }

    #[test]
    fn one_axis_grids_and_cell_edges() {
        assert_eq!(edges(&[0.0, 1.0, 3.0]), [-0.5, 0.5, 2.0, 4.0]);
        assert_eq!(edges(&[2.0]), [1.5, 2.5]);
        assert_eq!(
            (tick(-0.00001), tick(0.25), tick(-30.0)),
            ("0".into(), "0.25".into(), "-30".into())
        );
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        let text = GRID.replace(
            "[[axes]]\nvariable = \"theta\"\nbreakpoints = [-10.0, 0.0, 10.0]\nunit = \"deg\"\n",
            "",
        );
        let sim = Simulation::new(spec(&text), None).unwrap();
        assert_eq!(sim.spec.axes.len(), 1);
        let page = html(&ReportInput {
            sim: &sim,
            scenarios: vec![],
        });
        assert_eq!(images(&page).len(), 2);
        assert!(page.contains("All 2 cell midpoints are stable"), "{page}");
    }
}
