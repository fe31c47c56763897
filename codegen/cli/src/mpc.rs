//! `gainsched mpc`: the three answers (Clarabel, the runtime's ADMM, LQR) for
//! one initial state, or an export of QP instances for other solvers.

use crate::error::CliError;
use gainsched_codegen::design::mpc::{self, MpcDesign};
use gainsched_codegen::generate::write_if_changed;
use gainsched_codegen::spec::mpc::MAX_HORIZON;
use gainsched_codegen::spec::Spec;
use std::path::Path;

fn parse_x0(text: &str, nx: usize, names: &[String]) -> Result<Vec<f64>, CliError> {
    let vals: Vec<&str> = text.split(',').map(str::trim).collect();
    if vals.len() != nx {
        return Err(CliError::InitialStateLength {
            given: vals.len(),
            expected: nx,
            states: names.to_vec(),
        });
    }
    vals.iter()
        .zip(names)
        .map(|(v, n)| {
            v.parse::<f64>().map_err(|_| CliError::InitialStateValue {
                value: v.to_string(),
                state: n.clone(),
            })
        })
        .collect()
}

fn fmt_row(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:>12.6}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `gainsched mpc SPEC --x0 ...` or `--export-qp FILE`.
pub fn run(
    spec_path: &Path,
    x0: Option<&str>,
    blocks: Option<Vec<usize>>,
    export: Option<&Path>,
    samples: usize,
    as_json: bool,
) -> Result<(), CliError> {
    let spec = Spec::read(spec_path)?;
    if blocks
        .as_ref()
        .is_some_and(|b| b.is_empty() || b.len() > MAX_HORIZON || b.contains(&0))
    {
        return Err(CliError::Horizon { max: MAX_HORIZON });
    }
    let d = mpc::design(&spec, blocks.as_deref()).map_err(|source| CliError::Mpc {
        path: spec_path.to_path_buf(),
        source: Box::new(source),
    })?;
    if let Some(path) = export {
        return export_qp(&spec, &d, path, samples);
    }
    let Some(x0) = x0 else {
        return Err(CliError::NoInitialState);
    };
    let x0 = parse_x0(x0, d.qp.nx, &spec.states)?;
    let c = d.compare(&x0)?;
    if as_json {
        println!("{}", c.to_json(&spec));
        return Ok(());
    }
    let t = &d.tuning;
    println!(
        "MPC at {}: N = {} blocks of {:?} ticks, {} variables, {} rows; ADMM rho = {} ({}), {} iterations ({})",
        d.label,
        d.qp.horizon(),
        d.qp.blocks,
        d.qp.nv(),
        d.qp.nr(),
        t.rho,
        if t.auto_rho { "auto" } else { "spec" },
        t.iterations,
        if t.auto_iterations { "auto" } else { "spec" }
    );
    let head: Vec<String> = spec.inputs.iter().map(|n| format!("{n:>12}")).collect();
    println!("first input       {}", head.join(" "));
    println!(
        "  clarabel        {}   {} in {} iterations",
        fmt_row(&d.first_input(&c.host)),
        c.host.status.name(),
        c.host.iterations
    );
    println!(
        "  admm            {}   {:?} after {} iterations",
        fmt_row(&c.admm.u0),
        c.admm.solve.status,
        c.admm.solve.iterations
    );
    println!(
        "  lqr             {}   {}",
        fmt_row(&c.lqr),
        if c.lqr_within_limits {
            "within the limits"
        } else {
            "VIOLATES the limits (unconstrained law)"
        }
    );
    println!("corrections to the LQR (block: clarabel | admm plan)");
    for (k, (cl, a)) in c.clarabel.iter().zip(&c.admm.plan).enumerate() {
        println!("  {k:>3}  {} | {}", fmt_row(cl), fmt_row(a));
    }
    Ok(())
}

fn export_qp(spec: &Spec, d: &MpcDesign, path: &Path, samples: usize) -> Result<(), CliError> {
    if samples == 0 {
        return Err(CliError::Samples);
    }
    let doc = d.export_qp(spec, samples)?;
    write_if_changed(path, &format!("{doc}\n"))?;
    println!(
        "wrote {samples} QP instances (N = {}, {} variables) to {}",
        d.qp.horizon(),
        d.qp.nv(),
        path.display()
    );
    Ok(())
}
