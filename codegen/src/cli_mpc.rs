//! `gainsched mpc`: the three answers (Clarabel, the runtime's ADMM, LQR) for
//! one initial state, or an export of QP instances for other solvers.

use gainsched_codegen::design::mpc::{self, tune, MpcDesign};
use gainsched_codegen::generate::write_if_changed;
use gainsched_codegen::spec::Spec;
use serde_json::{json, Value};
use std::path::Path;

/// Seed of the exported instances (differs from the tuning seed, so the
/// export tests states the tuning never saw).
const EXPORT_SEED: u64 = 0x6578_706f_7274_2d31;

fn parse_x0(text: &str, nx: usize, names: &[String]) -> Result<Vec<f64>, String> {
    let vals: Vec<&str> = text.split(',').map(str::trim).collect();
    if vals.len() != nx {
        return Err(format!(
            "--x0 has {} values but the model has {nx} states ({})",
            vals.len(),
            names.join(", ")
        ));
    }
    vals.iter()
        .zip(names)
        .map(|(v, n)| {
            v.parse::<f64>()
                .map_err(|_| format!("--x0: '{v}' (state {n}) is not a number"))
        })
        .collect()
}

fn stages(flat: &[f64], u_trim: &[f64]) -> Vec<Vec<f64>> {
    flat.chunks(u_trim.len())
        .map(|c| c.iter().zip(u_trim).map(|(d, t)| d + t).collect())
        .collect()
}

fn feasible(d: &MpcDesign, u: &[f64]) -> bool {
    (0..d.h.len()).all(|i| {
        let gu: f64 = (0..u.len()).map(|j| d.g[(i, j)] * u[j]).sum();
        gu <= d.h[i] + 1e-9 * (1.0 + d.h[i].abs())
    })
}

fn fmt_row(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:>12.6}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `gainsched mpc SPEC --x0 ...`.
pub fn run(
    spec_path: &Path,
    x0: Option<&str>,
    horizon: Option<usize>,
    export: Option<&Path>,
    samples: usize,
    as_json: bool,
) -> Result<(), String> {
    let spec = Spec::read(spec_path).map_err(|e| e.to_string())?;
    if horizon == Some(0) || horizon.is_some_and(|n| n > gainsched_codegen::spec::mpc::MAX_HORIZON)
    {
        return Err(format!(
            "--horizon must be 1 to {}",
            gainsched_codegen::spec::mpc::MAX_HORIZON
        ));
    }
    let d = mpc::design(&spec, horizon).map_err(|e| format!("{}: {e}", spec_path.display()))?;
    if let Some(path) = export {
        return export_qp(&spec, spec_path, &d, path, samples);
    }
    let Some(x0) = x0 else {
        return Err("give --x0 V1,...,Vn (the initial state) or --export-qp FILE".into());
    };
    let x0 = parse_x0(x0, d.qp.nx, &spec.states)?;
    let x_ref = d.x_trim.clone();
    let dx0: Vec<f64> = x0.iter().zip(&x_ref).map(|(a, b)| a - b).collect();
    let host = d.host_solve(&dx0).map_err(|e| format!("Clarabel: {e}"))?;
    let clar_u = stages(&host.du, &d.u_trim);
    let run = d.runner().map_err(|e| e.to_string())?;
    let mut mem = run.memory();
    let admm = run.run(&x0, &x_ref, &mut mem, None);
    let lqr = d.lqr_input(&dx0);
    let t = &d.tuning;
    if as_json {
        let doc = json!({
            "spec": spec_path.display().to_string(),
            "point": d.label,
            "horizon": d.qp.horizon,
            "inputs": spec.inputs,
            "x0": x0,
            "x_ref": x_ref,
            "clarabel": {
                "u0": clar_u.first(),
                "U": clar_u,
                "status": host.status.name(),
                "iterations": host.iterations,
            },
            "admm": {
                "u0": admm.u0,
                "U": admm.sequence,
                "iterations": admm.solve.iterations,
                "status": format!("{:?}", admm.solve.status),
                "rho": t.rho,
                "tolerance": t.tolerance,
            },
            "lqr": {
                "u0": lqr,
                "within_limits": feasible(&d, &lqr),
            },
        });
        println!("{doc}");
        return Ok(());
    }
    println!(
        "MPC at {}: N = {}, {} variables, {} constraint rows; ADMM rho = {} ({}), {} iterations ({})",
        d.label,
        d.qp.horizon,
        d.qp.nv(),
        d.qp.nz(),
        t.rho,
        if t.auto_rho { "auto" } else { "spec" },
        t.iterations,
        if t.auto_iterations { "auto" } else { "spec" }
    );
    let head: Vec<String> = spec.inputs.iter().map(|n| format!("{n:>12}")).collect();
    println!("first input       {}", head.join(" "));
    println!(
        "  clarabel        {}   {} in {} iterations",
        fmt_row(&clar_u[0]),
        host.status.name(),
        host.iterations
    );
    println!(
        "  admm            {}   {:?} after {} iterations",
        fmt_row(&admm.u0),
        admm.solve.status,
        admm.solve.iterations
    );
    println!(
        "  lqr             {}   {}",
        fmt_row(&lqr),
        if feasible(&d, &lqr) {
            "within the limits"
        } else {
            "VIOLATES the limits (unconstrained law)"
        }
    );
    println!("sequence (stage: clarabel | admm prediction)");
    for (k, (c, a)) in clar_u.iter().zip(&admm.sequence).enumerate() {
        println!("  {k:>3}  {} | {}", fmt_row(c), fmt_row(a));
    }
    Ok(())
}

fn rows(m: &faer::Mat<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

fn export_qp(
    spec: &Spec,
    spec_path: &Path,
    d: &MpcDesign,
    path: &Path,
    samples: usize,
) -> Result<(), String> {
    if samples == 0 {
        return Err("--samples must be at least 1".into());
    }
    let states = tune::sample_states(&d.qp, &d.lqr.k, &d.lqr.p, samples, EXPORT_SEED);
    let run = d.runner().map_err(|e| e.to_string())?;
    let mut instances = Vec::with_capacity(states.len());
    for dx0 in &states {
        let x0: Vec<f64> = d.x_trim.iter().zip(dx0).map(|(a, b)| a + b).collect();
        let q = d.qp.linear_term(dx0);
        let host = d.host_solve(dx0).map_err(|e| format!("Clarabel: {e}"))?;
        let mut mem = run.memory();
        let admm = run.run(&x0, &d.x_trim, &mut mem, None);
        let admm_du: Vec<f64> = admm
            .sequence
            .iter()
            .flat_map(|s| s.iter().zip(&d.u_trim).map(|(u, t)| u - t))
            .collect();
        instances.push(json!({
            "x0": x0,
            "dx0": dx0,
            "q": q,
            "clarabel": {
                "status": host.detail,
                "dU": host.du,
                "u0": (0..d.qp.nu).map(|j| d.u_trim[j] + host.du[j]).collect::<Vec<_>>(),
            },
            "admm": {
                "dU": admm_du,
                "u0": admm.u0,
                "iterations": admm.solve.iterations,
                "status": format!("{:?}", admm.solve.status),
            },
        }));
    }
    let t = &d.tuning;
    let doc = json!({
        "format": "gainsched-mpc-qp/1",
        "spec": spec_path.display().to_string(),
        "point": d.label,
        "horizon": d.qp.horizon,
        "nx": d.qp.nx,
        "nu": d.qp.nu,
        "nc": d.qp.nc,
        "states": spec.states,
        "inputs": spec.inputs,
        "H": rows(&d.qp.h),
        "C": rows(&d.qp.c),
        "l": vec![Value::Null; d.qp.nz()],
        "u": d.qp.upper,
        "x_ref": d.x_trim,
        "u_trim": d.u_trim,
        "input_constraints": { "G": rows(&d.g), "h": d.h },
        "admm": {
            "rho": t.rho,
            "momentum": d.admm.momentum,
            "start": d.admm.start,
            "alpha": d.admm.alpha,
            "iterations": t.iterations,
            "tolerance": t.tolerance,
            "worst_error": t.worst_error,
            "median_error": t.median_error,
            "precision": format!("{:?}", d.precision).to_lowercase(),
        },
        "instances": instances,
    });
    write_if_changed(path, &format!("{doc}\n")).map_err(|e| e.to_string())?;
    println!(
        "wrote {} QP instances (N = {}, {} variables) to {}",
        states.len(),
        d.qp.horizon,
        d.qp.nv(),
        path.display()
    );
    Ok(())
}
