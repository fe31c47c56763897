//! `gainsched simulate` and `gainsched report`.

use gainsched_codegen::generate::write_if_changed;
use gainsched_codegen::report::{write_report, ReportInput};
use gainsched_codegen::sim::flight::{Flight, Metrics};
use gainsched_codegen::sim::plot::write_plots;
use gainsched_codegen::sim::scenario::{ControllerKind, Scenario};
use gainsched_codegen::sim::Simulation;
use gainsched_codegen::spec::Spec;
use rayon::prelude::*;
use serde_json::{Map, Value};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Where named scenarios live, for a spec: `<spec dir>/scenarios/`.
pub fn scenario_dir(spec: &Path) -> PathBuf {
    spec.parent()
        .unwrap_or_else(|| Path::new("."))
        .join("scenarios")
}

/// The scenario files next to a spec, sorted by name.
pub fn scenario_files(spec: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(scenario_dir(spec))
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// A scenario by file path or by name (`<spec dir>/scenarios/NAME.toml`).
pub fn find_scenario(spec: &Path, name: &str) -> Result<Scenario, String> {
    let as_path = Path::new(name);
    let path = if as_path.extension().is_some_and(|x| x == "toml") {
        as_path.to_path_buf()
    } else {
        scenario_dir(spec).join(format!("{name}.toml"))
    };
    if !path.is_file() {
        let known: Vec<String> = scenario_files(spec)
            .iter()
            .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .collect();
        return Err(format!(
            "scenario '{name}': no file {} (known: {})",
            path.display(),
            if known.is_empty() {
                "none".to_string()
            } else {
                known.join(", ")
            }
        ));
    }
    Scenario::read(&path).map_err(|e| e.to_string())
}

/// Progress on stderr: one line per finished flight, and a live
/// percentage when stderr is a terminal.
struct Progress {
    live: bool,
    state: Mutex<Vec<(String, f64)>>,
}

impl Progress {
    fn new(names: &[String]) -> Self {
        Self {
            live: std::io::stderr().is_terminal(),
            state: Mutex::new(names.iter().map(|n| (n.clone(), 0.0)).collect()),
        }
    }

    fn update(&self, i: usize, f: f64) {
        if !self.live {
            return;
        }
        let Ok(mut s) = self.state.lock() else {
            return;
        };
        if let Some(e) = s.get_mut(i) {
            e.1 = f;
        }
        let line: Vec<String> = s
            .iter()
            .map(|(n, f)| format!("{n} {:>3.0}%", f * 100.0))
            .collect();
        eprint!("\r  {}", line.join("  "));
    }

    fn finish(&self) {
        if self.live {
            eprintln!();
        }
    }
}

/// Flies `scenario` with `kinds` in parallel (each flight is sequential
/// and deterministic), in the order given.
pub fn fly_all(
    sim: &Simulation,
    scenario: &Scenario,
    kinds: &[ControllerKind],
) -> Result<Vec<Flight>, String> {
    let names: Vec<String> = kinds.iter().map(|k| k.name().to_string()).collect();
    let progress = Progress::new(&names);
    eprintln!(
        "flying '{}' ({} s at {} Hz) with {}",
        scenario.name,
        scenario.duration,
        sim.rate_hz,
        names.join(", ")
    );
    let out: Vec<Result<Flight, String>> = kinds
        .par_iter()
        .enumerate()
        .map(|(i, k)| {
            let t0 = std::time::Instant::now();
            let r = sim
                .fly(scenario, *k, &mut |f| progress.update(i, f))
                .map_err(|e| e.to_string());
            if r.is_ok() && !progress.live {
                eprintln!("  {} done in {:.1} s", k.name(), t0.elapsed().as_secs_f64());
            }
            r
        })
        .collect();
    progress.finish();
    out.into_iter().collect()
}

fn cm(v: f64) -> String {
    format!("{:.2} cm", v * 100.0)
}

/// The metrics table: one row per metric, one column per controller.
pub fn table(flights: &[Flight]) -> String {
    type Row = (&'static str, fn(&Metrics) -> String);
    let rows: [Row; 14] = [
        ("RMS position error", |m| cm(m.rms_position)),
        ("max position error", |m| cm(m.max_position)),
        ("RMS x-y error", |m| cm(m.rms_xy)),
        ("final error", |m| format!("{:.3} mm", m.final_error * 1e3)),
        ("settled", |m| match (m.settled, m.settling_time) {
            (true, Some(t)) => format!("yes ({t:.3} s)"),
            (false, Some(t)) => format!("no ({t:.3} s)"),
            _ => "no".to_string(),
        }),
        ("max tilt", |m| format!("{:.1} deg", m.max_tilt_deg)),
        ("peak acceleration", |m| {
            format!("{:.2} g", m.peak_acceleration_g)
        }),
        ("limit active", |m| {
            format!("{:.1} %", m.limit_active_share * 100.0)
        }),
        ("violations before projection", |m| {
            format!("{}", m.violations_before_projection)
        }),
        ("max violation before projection", |m| {
            format!("{:.2} V", m.max_violation_before_projection)
        }),
        ("violations sent", |m| format!("{}", m.violations_sent)),
        ("fallbacks", |m| format!("{}", m.fallbacks)),
        ("outside the grid", |m| {
            format!("{:.1} %", m.clamped_share * 100.0)
        }),
        ("mean solver iterations", |m| {
            format!("{:.1}", m.mean_iterations)
        }),
    ];
    let mut cells: Vec<Vec<String>> = vec![std::iter::once("metric".to_string())
        .chain(flights.iter().map(|f| f.controller.name().to_string()))
        .collect()];
    for (name, f) in rows {
        cells.push(
            std::iter::once(name.to_string())
                .chain(flights.iter().map(|fl| f(&fl.metrics)))
                .collect(),
        );
    }
    let widths: Vec<usize> = (0..cells[0].len())
        .map(|c| {
            cells
                .iter()
                .map(|r| r[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut s = String::new();
    for (i, r) in cells.iter().enumerate() {
        let line: Vec<String> = r
            .iter()
            .enumerate()
            .map(|(c, v)| {
                if c == 0 {
                    format!("{v:<w$}", w = widths[c])
                } else {
                    format!("{v:>w$}", w = widths[c])
                }
            })
            .collect();
        s.push_str(line.join("  ").trim_end());
        s.push('\n');
        if i == 0 {
            s.push_str(&"-".repeat(widths.iter().sum::<usize>() + 2 * (widths.len() - 1)));
            s.push('\n');
        }
    }
    s
}

/// The metrics as one JSON object keyed by controller.
pub fn metrics_json(flights: &[Flight]) -> Value {
    let mut m = Map::new();
    for f in flights {
        m.insert(
            f.controller.name().to_string(),
            serde_json::to_value(f.metrics).unwrap_or(Value::Null),
        );
    }
    Value::Object(m)
}

/// The trajectory of a flight as CSV (SI units; angles in rad).
pub fn csv(f: &Flight, inputs: &[String]) -> String {
    let mut s = String::from(
        "t_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad,u_mps,v_mps,w_mps,p_radps,q_radps,r_radps,\
         x_ref_m,y_ref_m,z_ref_m,vx_ref_mps,vy_ref_mps,vz_ref_mps,phi_ref_rad,theta_ref_rad",
    );
    for n in inputs {
        s.push_str(&format!(",{n}_V"));
    }
    for n in inputs {
        s.push_str(&format!(",{n}_raw_V"));
    }
    s.push_str(",status,iterations,fx_N,fy_N,fz_N\n");
    for r in &f.records {
        let mut v: Vec<String> = vec![format!("{}", r.t)];
        v.extend(r.x.iter().map(|x| format!("{x}")));
        v.extend(r.reference.position.iter().map(|x| format!("{x}")));
        v.extend(r.reference.velocity.iter().map(|x| format!("{x}")));
        v.push(format!("{}", r.sigma_ref[6]));
        v.push(format!("{}", r.sigma_ref[7]));
        v.extend(r.u.iter().map(|x| format!("{x}")));
        v.extend(r.raw.iter().map(|x| format!("{x}")));
        v.push(format!("{}", r.status.bits()));
        v.push(format!("{}", r.iterations));
        v.extend(r.force.iter().map(|x| format!("{x}")));
        s.push_str(&v.join(","));
        s.push('\n');
    }
    s
}

/// `gainsched simulate`.
pub fn run(
    spec_path: &Path,
    scenario: &str,
    controllers: &[String],
    out: Option<&Path>,
    json_out: bool,
    rate: Option<f64>,
) -> Result<(), String> {
    let scenario = find_scenario(spec_path, scenario)?;
    let mut kinds = Vec::new();
    for c in controllers {
        let k = ControllerKind::from_name(c).ok_or_else(|| {
            format!(
                "unknown controller '{c}' (expected one of: {})",
                ControllerKind::ALL.map(ControllerKind::name).join(", ")
            )
        })?;
        if !kinds.contains(&k) {
            kinds.push(k);
        }
    }
    let spec = Spec::read(spec_path).map_err(|e| e.to_string())?;
    let sim = Simulation::new(spec, rate).map_err(|e| e.to_string())?;
    let kinds = if kinds.is_empty() {
        let (ok, skipped) = sim.available(&scenario.controllers);
        if !skipped.is_empty() {
            eprintln!(
                "note: {} has no [mpc] section; not flying {}",
                spec_path.display(),
                skipped
                    .iter()
                    .map(|k| k.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        ok
    } else {
        kinds
    };
    let flights = fly_all(&sim, &scenario, &kinds)?;
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
        for f in &flights {
            let path = dir.join(format!("{}-{}.csv", scenario.name, f.controller.name()));
            write_if_changed(&path, &csv(f, &sim.spec.inputs)).map_err(|e| e.to_string())?;
        }
        let pngs = write_plots(dir, &scenario, &flights, &sim.limits, &sim.spec.inputs)
            .map_err(|e| e.to_string())?;
        eprintln!(
            "wrote {} CSV files and {} into {}",
            flights.len(),
            pngs.iter()
                .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .collect::<Vec<_>>()
                .join(", "),
            dir.display()
        );
    }
    if json_out {
        println!("{}", metrics_json(&flights));
    } else {
        println!(
            "{} on {} ({} Hz){}",
            scenario.name,
            spec_path.display(),
            sim.rate_hz,
            if scenario.description.is_empty() {
                String::new()
            } else {
                format!(": {}", scenario.description)
            }
        );
        print!("{}", table(&flights));
    }
    Ok(())
}

/// `gainsched report`: every scenario next to the spec, flown by every
/// controller the spec has, in one HTML page.
pub fn report(spec_path: &Path, out: &Path, rate: Option<f64>) -> Result<(), String> {
    let files = scenario_files(spec_path);
    if files.is_empty() {
        return Err(format!(
            "no scenarios in {} (the report flies every *.toml there)",
            scenario_dir(spec_path).display()
        ));
    }
    let scenarios: Vec<Scenario> = files
        .iter()
        .map(|p| Scenario::read(p).map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;
    let spec = Spec::read(spec_path).map_err(|e| e.to_string())?;
    let sim = Simulation::new(spec, rate).map_err(|e| e.to_string())?;
    let mut flown = Vec::new();
    for s in &scenarios {
        let (kinds, _) = sim.available(&s.controllers);
        flown.push(fly_all(&sim, s, &kinds)?);
    }
    let input = ReportInput {
        sim: &sim,
        scenarios: scenarios
            .iter()
            .zip(&flown)
            .map(|(s, f)| (s, f.as_slice()))
            .collect(),
    };
    let path = write_report(out, &input).map_err(|e| e.to_string())?;
    for (s, f) in scenarios.iter().zip(&flown) {
        println!("{}:", s.name);
        print!("{}", table(f));
    }
    println!("wrote {}", path.display());
    Ok(())
}
