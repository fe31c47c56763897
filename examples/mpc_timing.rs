//! Times the runtime's ADMM and Clarabel on the instances of a
//! `gainsched mpc --export-qp` file, for `tests/python/bench_mpc_vs_osqp.py`
//! (which times OSQP on the same instances in the same run).
//!
//! ```text
//! cargo build --release --example mpc_timing
//! target/release/examples/mpc_timing EXPORT.json
//! ```
//!
//! Rebuilds the MPC from the spec named in the file with its blocks and
//! the export's `rho` and iteration count (checking that its first inputs
//! are the export's, bit for bit), solves
//! every instance (every solve starts cold: the worst case a fixed
//! iteration count has to cover), and prints one JSON object: per-solve
//! nanoseconds (minimum over repeats per instance, the ADMM's in rounds over
//! all instances; median, min and p95 over instances) for the ADMM (the
//! runtime's code in the table precision) and for Clarabel, and the ADMM's
//! multiply-accumulate count.

use gainsched_codegen::design::mpc::host::HostSolver;
use gainsched_codegen::design::mpc::{self, MpcDesign};
use gainsched_codegen::spec::Spec;
use serde_json::{json, Value};
use std::hint::black_box;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

const REPEATS: usize = 200;

fn stats(mut ns: Vec<f64>) -> Value {
    ns.sort_by(f64::total_cmp);
    let pick = |q: f64| ns[((ns.len() - 1) as f64 * q).round() as usize];
    json!({"median": pick(0.5), "min": ns[0], "p95": pick(0.95)})
}

/// The minimum over `REPEATS` timings of `f(i)` for every instance `i <
/// n`, in rounds over all instances: an instance's repeats are spread over
/// the whole measurement (200 rounds of 200 solves of ~5 us: 200 ms), so a
/// burst of other work on the machine cannot cover all of them, as it could
/// when they ran back to back (1 ms per instance).
fn times_min(n: usize, mut f: impl FnMut(usize)) -> Vec<f64> {
    let mut best = vec![f64::INFINITY; n];
    for _ in 0..REPEATS {
        for (i, b) in best.iter_mut().enumerate() {
            let t = Instant::now();
            f(i);
            *b = b.min(t.elapsed().as_nanos() as f64);
        }
    }
    best
}

fn admm_times(d: &MpcDesign, x0s: &[Vec<f64>]) -> Result<Vec<f64>, String> {
    let run = d.runner().map_err(|e| e.to_string())?;
    let mut mem = run.memory();
    Ok(times_min(x0s.len(), |i| {
        black_box(run.run(black_box(&x0s[i]), &d.x_trim, &mut mem, None));
    }))
}

fn run(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let spec_path = v["spec"].as_str().ok_or("export has no spec")?;
    let blocks: Vec<usize> = v["blocks"]
        .as_array()
        .ok_or("export has no blocks")?
        .iter()
        .map(|b| {
            b.as_u64()
                .map(|b| b as usize)
                .ok_or("a block is not a count")
        })
        .collect::<Result<_, _>>()?;
    let mut spec = Spec::read(Path::new(spec_path)).map_err(|e| e.to_string())?;
    // the export's tuning, pinned: the same tables without the rho search
    let admm = &v["admm"];
    let (Some(rho), Some(k)) = (admm["rho"].as_f64(), admm["iterations"].as_u64()) else {
        return Err("export has no admm.rho and admm.iterations".into());
    };
    let cfg = spec.mpc.as_mut().ok_or("the spec has no [mpc]")?;
    cfg.admm.rho = Some(rho);
    cfg.admm.iterations = Some(u32::try_from(k).map_err(|e| e.to_string())?);
    let d = mpc::design(&spec, Some(&blocks)).map_err(|e| e.to_string())?;
    let inst = v["instances"].as_array().ok_or("export has no instances")?;
    let vecs = |key: &str| -> Result<Vec<Vec<f64>>, String> {
        inst.iter()
            .map(|i| {
                i[key]
                    .as_array()
                    .map(|a| a.iter().filter_map(Value::as_f64).collect())
                    .ok_or_else(|| format!("instance without {key}"))
            })
            .collect()
    };
    let (x0s, dx0s) = (vecs("x0")?, vecs("dx0")?);
    // the tables timed are the export's: the same first inputs, bit for bit
    let check = d.runner().map_err(|e| e.to_string())?;
    for (i, (x0, e)) in x0s.iter().zip(inst).enumerate() {
        let want: Vec<f64> = e["admm"]["u0"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .ok_or_else(|| format!("instance {i} without admm.u0"))?;
        let got = check.run(x0, &d.x_trim, &mut check.memory(), None).u0;
        if got != want {
            return Err(format!(
                "instance {i}: the rebuilt ADMM gives {got:?}, the export {want:?}"
            ));
        }
    }
    let admm = admm_times(&d, &x0s)?;
    let host = HostSolver::new(&d.qp);
    let clarabel: Vec<f64> = dx0s
        .iter()
        .map(|dx| {
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t = Instant::now();
                black_box(host.solve(black_box(dx), &d.x_trim).ok());
                best = best.min(t.elapsed().as_nanos() as f64);
            }
            best
        })
        .collect();
    // per iteration: the splitting matrix, S~ and the stage rows twice
    // (`AdmmTables::macs_per_iteration`); once per solve: the signals' T dx
    let per_iteration = d.admm.macs_per_iteration(&d.qp);
    let iterations = d.tuning.iterations as usize;
    let per_solve = iterations * per_iteration + d.qp.signal_x.nrows() * d.qp.nx;
    Ok(json!({
        "admm_ns": stats(admm),
        "clarabel_ns": stats(clarabel),
        "instances": inst.len(),
        "iterations": iterations,
        "macs_per_iteration": per_iteration,
        "macs_per_solve": per_solve,
    }))
}

fn main() -> ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: mpc_timing EXPORT.json");
        return ExitCode::from(2);
    };
    match run(Path::new(&path)) {
        Ok(v) => {
            println!("{v}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("mpc_timing: error: {e}");
            ExitCode::FAILURE
        }
    }
}
