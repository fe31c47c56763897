//! `gainsched lqr`: the LQR of a problem file, or of a built-in model at
//! hover, as a report or as JSON.

use crate::error::CliError;
use crate::lqr_file::LqrFile;
use faer::MatRef;
use gainsched_codegen::design::lqr::design_at;
use gainsched_codegen::design::riccati::{self, RiccatiProblem, RiccatiSolution};
use gainsched_codegen::design::TimeDomain;
use gainsched_codegen::model::{Dynamics, Robofly};
use serde_json::Value;
use std::path::Path;

fn print_matrix(title: &str, m: MatRef<'_, f64>, row_names: &[String], col_names: &[String]) {
    println!("{title}");
    print!("{:>8}", "");
    for c in col_names {
        print!(" {c:>11}");
    }
    println!();
    for (i, rn) in row_names.iter().enumerate().take(m.nrows()) {
        print!("{rn:>8}");
        for j in 0..m.ncols() {
            print!(" {:>11.4e}", m[(i, j)]);
        }
        println!();
    }
}

fn print_solution(
    kind: TimeDomain,
    rate: Option<f64>,
    s: &RiccatiSolution,
    states: &[String],
    inputs: &[String],
) {
    print_matrix(
        "gain K (u = u_trim - K (x - x_ref)):",
        s.k.as_ref(),
        inputs,
        states,
    );
    println!("closed-loop eigenvalues:");
    for (re, im) in &s.closed_loop_eigenvalues {
        println!("  {re:>14.6e} {im:+.6e}i");
    }
    let tc = s.time_constants(kind, rate);
    if let (Some(slow), Some(fast)) = (tc.first(), tc.last()) {
        println!("closed-loop time constants: slowest {slow:.4} s, fastest {fast:.3e} s");
    }
    let (measure, bound) = match kind {
        TimeDomain::Continuous => ("spectral abscissa", "< 0"),
        TimeDomain::Discrete => ("spectral radius", "< 1"),
    };
    println!(
        "certificate: relative residual {:.3e}; {measure} {:.6e} ({bound}); {} doubling steps, {} Newton refinements",
        s.residual, s.stability_margin, s.iterations, s.refinements
    );
}

/// `gainsched lqr FILE`.
pub fn run_file(path: &Path, as_json: bool) -> Result<(), CliError> {
    let f = LqrFile::read(path)?;
    let sol = riccati::solve(&RiccatiProblem {
        domain: f.kind,
        a: f.a.as_ref(),
        b: f.b.as_ref(),
        q: f.q.as_ref(),
        r: f.r.as_ref(),
        s: f.s.as_ref().map(|s| s.as_ref()),
    })
    .map_err(|source| CliError::Riccati {
        path: path.to_path_buf(),
        source,
    })?;
    if as_json {
        println!("{}", Value::Object(sol.to_json(f.kind)));
    } else {
        let states: Vec<String> = (0..f.a.nrows()).map(|i| format!("x{i}")).collect();
        let inputs: Vec<String> = (0..f.b.ncols()).map(|i| format!("u{i}")).collect();
        println!(
            "{} LQR from {}",
            match f.kind {
                TimeDomain::Continuous => "continuous-time",
                TimeDomain::Discrete => "discrete-time",
            },
            path.display()
        );
        print_solution(f.kind, None, &sol, &states, &inputs);
    }
    Ok(())
}

/// `gainsched lqr --model robofly [--rate HZ]`: the paper's design at hover.
pub fn run_model(rate: Option<f64>, as_json: bool) -> Result<(), CliError> {
    let model = Robofly::default();
    let (q, r) = (Robofly::paper_q(), Robofly::paper_r());
    let d = design_at(&model, &Robofly::hover_trim_spec(), "hover", &q, &r, rate).map_err(
        |source| CliError::Design {
            model: "robofly",
            source: Box::new(source),
        },
    )?;
    if as_json {
        println!("{}", d.to_json("robofly", &model, &q, &r));
        return Ok(());
    }
    let kind = d.domain();
    let s = &d.lqr;
    match rate {
        None => println!("RoboFly hover LQR, continuous time (the paper's design)"),
        Some(hz) => println!("RoboFly hover LQR, discrete time after zero-order hold at {hz} Hz"),
    }
    println!("weights: the paper's Q = diag(0.02, 0.02, 0.01, 0.1, 0.1, 0.1, 1, 1, 4, 4), R = diag(2, 1, 1), read in SI units (m, m/s, rad, rad/s, V)");
    let trim_line: Vec<String> = model
        .input_names()
        .iter()
        .zip(&d.trim.u)
        .map(|(n, v)| format!("{n} = {v:.4} V"))
        .collect();
    println!(
        "hover trim: {} (residual {:.1e}, {} iterations)",
        trim_line.join(", "),
        d.trim.target_residual,
        d.trim.iterations
    );
    print_solution(kind, rate, s, model.state_names(), model.input_names());
    let tc = s.time_constants(kind, rate);
    if tc.first().is_some_and(|t| *t > 2.0) {
        println!(
            "note: the slowest closed-loop mode takes {:.1} s; the paper's weights carry no units, and read in SI they give this slow position loop (see MODEL.md)",
            tc[0]
        );
    }
    Ok(())
}
