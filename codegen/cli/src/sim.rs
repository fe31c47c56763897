//! `gainsched simulate` and `gainsched report`.

use crate::error::CliError;
use gainsched_codegen::generate::write_if_changed;
use gainsched_codegen::report::{write_report, ReportInput};
use gainsched_codegen::sim::flight::Flight;
use gainsched_codegen::sim::output::{metrics_json, table};
use gainsched_codegen::sim::plot::write_plots;
use gainsched_codegen::sim::scenario::lookup::{all_scenarios, find_scenario};
use gainsched_codegen::sim::scenario::{ControllerKind, Scenario};
use gainsched_codegen::sim::Simulation;
use gainsched_codegen::spec::Spec;
use rayon::prelude::*;
use std::io::IsTerminal;
use std::path::Path;
use std::sync::Mutex;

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
fn fly_all(
    sim: &Simulation,
    scenario: &Scenario,
    kinds: &[ControllerKind],
) -> Result<Vec<Flight>, CliError> {
    let names: Vec<String> = kinds.iter().map(|k| k.name().to_string()).collect();
    let progress = Progress::new(&names);
    eprintln!(
        "flying '{}' ({} s at {} Hz) with {}",
        scenario.name,
        scenario.duration,
        sim.rate_hz,
        names.join(", ")
    );
    let out: Vec<Result<Flight, CliError>> = kinds
        .par_iter()
        .enumerate()
        .map(|(i, k)| {
            let t0 = std::time::Instant::now();
            let r = sim
                .fly(scenario, *k, &mut |f| progress.update(i, f))
                .map_err(CliError::from);
            if r.is_ok() && !progress.live {
                eprintln!("  {} done in {:.1} s", k.name(), t0.elapsed().as_secs_f64());
            }
            r
        })
        .collect();
    progress.finish();
    out.into_iter().collect()
}

/// `gainsched simulate`.
pub fn run(
    spec_path: &Path,
    scenario: &str,
    controllers: &[String],
    out: Option<&Path>,
    json_out: bool,
    rate: Option<f64>,
) -> Result<(), CliError> {
    let scenario = find_scenario(spec_path, scenario)?;
    let mut kinds = Vec::new();
    for c in controllers {
        let k = ControllerKind::from_name(c)
            .ok_or_else(|| CliError::UnknownController { name: c.clone() })?;
        if !kinds.contains(&k) {
            kinds.push(k);
        }
    }
    let spec = Spec::read(spec_path)?;
    let sim = Simulation::new(spec, rate)?;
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
        std::fs::create_dir_all(dir).map_err(|source| CliError::CreateDir {
            path: dir.to_path_buf(),
            source,
        })?;
        for f in &flights {
            let path = dir.join(format!("{}-{}.csv", scenario.name, f.controller.name()));
            write_if_changed(&path, &f.csv(&sim.spec.inputs))?;
        }
        let pngs = write_plots(dir, &scenario, &flights, &sim.limits, &sim.spec.inputs)?;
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
pub fn report(spec_path: &Path, out: &Path, rate: Option<f64>) -> Result<(), CliError> {
    let scenarios = all_scenarios(spec_path)?;
    let spec = Spec::read(spec_path)?;
    let sim = Simulation::new(spec, rate)?;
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
    let path = write_report(out, &input)?;
    for (s, f) in scenarios.iter().zip(&flown) {
        println!("{}:", s.name);
        print!("{}", table(f));
    }
    println!("wrote {}", path.display());
    Ok(())
}
