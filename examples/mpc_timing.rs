//! Times the runtime's ADMM and Clarabel on the instances of a
//! `gainsched mpc --export-qp` file, for `tests/python/bench_mpc_vs_osqp.py`
//! (which times OSQP on the same instances in the same run).
//!
//! ```text
//! cargo build --release --example mpc_timing
//! target/release/examples/mpc_timing EXPORT.json
//! ```
//!
//! Rebuilds the MPC from the spec named in the file at its horizon, solves
//! every instance cold (fresh workspace: the worst case a fixed iteration
//! count has to cover), and prints one JSON object: per-solve nanoseconds
//! (minimum over repeats per instance, the ADMM's in rounds over all
//! instances; median, min and p95 over instances)
//! for the ADMM and for Clarabel, and the ADMM's multiply-accumulate count.
//! For the RoboFly dimensions (10 states, 3 inputs, 6 rows) the ADMM runs on
//! exactly the fixed-size types a firmware uses.

use gainsched_codegen::design::mpc::admm::{OwnedMpc, VecMemory};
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
    let (nx, nu, nc) = (d.qp.nx, d.qp.nu, d.qp.nc);
    if (nx, nu, nc) == (10, 3, 6) {
        let owned =
            OwnedMpc::<f32, 10, 3, 6>::new(&d.qp, &d.admm, &d.x_trim, &d.u_trim, d.limits())
                .map_err(|e| e.to_string())?;
        let m = owned.mpc();
        let xr: [f32; 10] = core::array::from_fn(|i| d.x_trim[i] as f32);
        let xs: Vec<[f32; 10]> = x0s
            .iter()
            .map(|x0| core::array::from_fn(|i| x0[i] as f32))
            .collect();
        let mut mem = VecMemory::<f32>::new(d.qp.nv());
        let mut u = [0.0f32; 3];
        Ok(times_min(xs.len(), |i| {
            mem.reset();
            black_box(m.solve(black_box(&xs[i]), &xr, &mut mem, &mut u));
        }))
    } else {
        let run = d.runner().map_err(|e| e.to_string())?;
        let mut mem = run.memory();
        Ok(times_min(x0s.len(), |i| {
            mem.reset();
            black_box(run.run(black_box(&x0s[i]), &d.x_trim, &mut mem, None));
        }))
    }
}

fn run(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let spec_path = v["spec"].as_str().ok_or("export has no spec")?;
    let horizon = v["horizon"].as_u64().ok_or("export has no horizon")? as usize;
    let spec = Spec::read(Path::new(spec_path)).map_err(|e| e.to_string())?;
    let d = mpc::design(&spec, Some(horizon)).map_err(|e| e.to_string())?;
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
    let (x0s, qs) = (vecs("x0")?, vecs("q")?);
    let admm = admm_times(&d, &x0s)?;
    let host = HostSolver::new(&d.qp);
    let clarabel: Vec<f64> = qs
        .iter()
        .map(|q| {
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t = Instant::now();
                black_box(host.solve(black_box(q)).ok());
                best = best.min(t.elapsed().as_nanos() as f64);
            }
            best
        })
        .collect();
    let nv = d.qp.nv();
    // Douglas-Rachford: M (2z - t^) per iteration over M's diagonal blocks
    // (plus N stage projections, not multiply-adds), the two state gains
    // once per solve
    let per_iteration = d.admm.macs_per_iteration();
    let iterations = d.tuning.iterations as usize;
    let per_solve = iterations * per_iteration + 2 * nv * d.qp.nx;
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
