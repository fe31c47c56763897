//! `gainsched`: command-line shell over the `gainsched-codegen` library.

mod cli_mpc;
mod cli_sim;

use clap::{Parser, Subcommand};
use faer::MatRef;
use gainsched_codegen::design::lqr::{design_at, PointDesign};
use gainsched_codegen::design::riccati::{self, RiccatiProblem, RiccatiSolution};
use gainsched_codegen::design::TimeDomain;
use gainsched_codegen::lqr_file::LqrFile;
use gainsched_codegen::model::{Dynamics, Robofly};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::process::ExitCode;

#[cfg(feature = "mimalloc")]
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "gainsched",
    version,
    about = "Gain-scheduled LQR and MPC tables for flying robots"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve an LQR: from a problem file, or for a built-in model at hover.
    Lqr {
        /// Problem file (.toml or .json) with kind, A, B, Q, R and optional S.
        #[arg(required_unless_present = "model", conflicts_with = "model")]
        file: Option<PathBuf>,
        /// Built-in model trimmed at hover with the paper's Q and R (SI reading).
        #[arg(long, value_parser = ["robofly"])]
        model: Option<String>,
        /// Controller rate in Hz: design in discrete time after zero-order hold.
        #[arg(long, requires = "model")]
        rate: Option<f64>,
        /// Print one JSON object instead of a report.
        #[arg(long)]
        json: bool,
    },
    /// Generate the no_std schedule module of a spec into `DIR/<name>.rs`.
    Generate {
        /// Schedule spec (.toml).
        spec: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Also write every grid point's data as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write nothing; exit non-zero if `DIR/<name>.rs` differs from what would be generated.
        #[arg(long)]
        check: bool,
        /// Print the wall-clock time of each stage (read, pipeline, MPC, emission) to stderr.
        #[arg(long)]
        timings: bool,
    },
    /// Solve the spec's MPC for one initial state with Clarabel, the runtime's ADMM and the LQR.
    Mpc {
        /// Schedule spec (.toml) with an `[mpc]` section.
        spec: PathBuf,
        /// Initial state, comma-separated, in the model's SI units (reference: the trim state).
        #[arg(
            long,
            allow_hyphen_values = true,
            required_unless_present = "export_qp"
        )]
        x0: Option<String>,
        /// Override the spec's horizon.
        #[arg(long)]
        horizon: Option<usize>,
        /// Write sampled QP instances with both solutions as JSON to this file instead.
        #[arg(long, conflicts_with = "x0")]
        export_qp: Option<PathBuf>,
        /// Number of instances for --export-qp.
        #[arg(long, default_value_t = 100, requires = "export_qp")]
        samples: usize,
        /// Print one JSON object instead of a report.
        #[arg(long, conflicts_with = "export_qp")]
        json: bool,
    },
    /// Fly a scenario with the spec's controllers on the nonlinear plant.
    Simulate {
        /// Schedule spec (.toml).
        spec: PathBuf,
        /// Scenario: a name in `<spec dir>/scenarios/` or a .toml file.
        #[arg(long)]
        scenario: String,
        /// Controllers (hover-lqr, scheduled-lqr, mpc-admm, mpc-clarabel); default: the scenario's.
        #[arg(long = "controller")]
        controllers: Vec<String>,
        /// Also write a CSV trajectory per controller and PNG plots into this directory.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the metrics as one JSON object keyed by controller.
        #[arg(long)]
        json: bool,
        /// Control rate in Hz for continuous-time designs (default 1000).
        #[arg(long)]
        rate: Option<f64>,
    },
    /// Fly every scenario next to the spec and write one self-contained HTML report.
    Report {
        /// Schedule spec (.toml); its scenarios are read from `<spec dir>/scenarios/`.
        spec: PathBuf,
        /// Output directory for report.html.
        #[arg(long)]
        out: PathBuf,
        /// Control rate in Hz for continuous-time designs (default 1000).
        #[arg(long)]
        rate: Option<f64>,
    },
}

fn run_generate(
    spec: &std::path::Path,
    out: &std::path::Path,
    json_out: Option<&std::path::Path>,
    check: bool,
    timings: bool,
) -> Result<(), String> {
    use gainsched_codegen::generate::{generate_file, write_if_changed};
    let g = generate_file(spec).map_err(|e| e.to_string())?;
    if timings {
        eprintln!("timings: {}", g.timings.describe());
    }
    let target = out.join(&g.file_name);
    if check {
        let current = std::fs::read_to_string(&target).unwrap_or_default();
        if current != g.source {
            return Err(format!(
                "{} is out of date with {} (regenerate with `gainsched generate {} --out {}`)",
                target.display(),
                spec.display(),
                spec.display(),
                out.display()
            ));
        }
        print!("{}", g.report);
        println!("{} is up to date", target.display());
        return Ok(());
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    if let Some(path) = json_out {
        let nodes: Vec<Value> = g
            .grid
            .nodes
            .iter()
            .map(|n| {
                json!({
                    "label": n.label,
                    "index": n.index,
                    "scheduling_values": n.values,
                    "x_trim": n.x_trim,
                    "u_trim": n.u_trim,
                    "trim_residual": n.trim_residual,
                    "trim_remaining": n.remaining.iter().map(|(s, v)| json!({"state": s, "derivative": v})).collect::<Vec<_>>(),
                    "A": rows(n.a.as_ref()),
                    "B": rows(n.b.as_ref()),
                    "A_design": rows(n.design_a.as_ref()),
                    "B_design": rows(n.design_b.as_ref()),
                    "K": rows(n.lqr.k.as_ref()),
                    "P": rows(n.lqr.p.as_ref()),
                    "closed_loop_eigenvalues": n.lqr.closed_loop_eigenvalues.iter().map(|e| [e.0, e.1]).collect::<Vec<_>>(),
                    "riccati_residual": n.lqr.residual,
                })
            })
            .collect();
        let doc = json!({
            "spec": spec.display().to_string(),
            "domain": g.grid.domain,
            "nodes": nodes,
            "midpoints": g.grid.midpoints.iter().map(|m| json!({"label": m.label, "margin": m.margin})).collect::<Vec<_>>(),
        });
        write_if_changed(path, &format!("{doc}\n")).map_err(|e| e.to_string())?;
    }
    write_if_changed(&target, &g.source).map_err(|e| e.to_string())?;
    print!("{}", g.report);
    println!("wrote {}", target.display());
    Ok(())
}

fn rows(m: MatRef<'_, f64>) -> Value {
    Value::Array(
        (0..m.nrows())
            .map(|i| Value::Array((0..m.ncols()).map(|j| json!(m[(i, j)])).collect()))
            .collect(),
    )
}

fn solution_json(kind: TimeDomain, s: &RiccatiSolution) -> serde_json::Map<String, Value> {
    let mut o = serde_json::Map::new();
    o.insert("kind".into(), json!(kind));
    o.insert("K".into(), rows(s.k.as_ref()));
    o.insert("P".into(), rows(s.p.as_ref()));
    o.insert(
        "closed_loop_eigenvalues".into(),
        json!(s
            .closed_loop_eigenvalues
            .iter()
            .map(|e| [e.0, e.1])
            .collect::<Vec<_>>()),
    );
    o.insert("residual".into(), json!(s.residual));
    o.insert("stability_margin".into(), json!(s.stability_margin));
    o.insert("iterations".into(), json!(s.iterations));
    o.insert("refinements".into(), json!(s.refinements));
    o
}

/// Time constant of each closed-loop mode, s (`-1/Re(l)`, or `-T/ln|l|`).
fn time_constants(kind: TimeDomain, rate: Option<f64>, eig: &[(f64, f64)]) -> Vec<f64> {
    let mut t: Vec<f64> = eig
        .iter()
        .map(|&(re, im)| match kind {
            TimeDomain::Continuous => -1.0 / re,
            TimeDomain::Discrete => -1.0 / (rate.unwrap_or(1.0) * re.hypot(im).ln()),
        })
        .collect();
    t.sort_by(|a, b| b.total_cmp(a));
    t.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * a.abs());
    t
}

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
    let tc = time_constants(kind, rate, &s.closed_loop_eigenvalues);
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

fn run_file(path: &std::path::Path, as_json: bool) -> Result<(), String> {
    let f = LqrFile::read(path).map_err(|e| e.to_string())?;
    let sol = riccati::solve(&RiccatiProblem {
        domain: f.kind,
        a: f.a.as_ref(),
        b: f.b.as_ref(),
        q: f.q.as_ref(),
        r: f.r.as_ref(),
        s: f.s.as_ref().map(|s| s.as_ref()),
    })
    .map_err(|e| format!("{}: {e}", path.display()))?;
    if as_json {
        println!("{}", Value::Object(solution_json(f.kind, &sol)));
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

fn run_model(rate: Option<f64>, as_json: bool) -> Result<(), String> {
    let model = Robofly::default();
    let (q, r) = (Robofly::paper_q(), Robofly::paper_r());
    let d: PointDesign = design_at(&model, &Robofly::hover_trim_spec(), "hover", &q, &r, rate)
        .map_err(|e| format!("robofly: {e}"))?;
    let kind = if rate.is_some() {
        TimeDomain::Discrete
    } else {
        TimeDomain::Continuous
    };
    let s = &d.solution;
    if as_json {
        let mut o = solution_json(kind, s);
        o.insert("model".into(), json!("robofly"));
        o.insert("rate_hz".into(), json!(rate));
        o.insert("states".into(), json!(model.state_names()));
        o.insert("inputs".into(), json!(model.input_names()));
        o.insert("x_trim".into(), json!(d.trim.x));
        o.insert("u_trim".into(), json!(d.trim.u));
        o.insert("trim_residual".into(), json!(d.trim.target_residual));
        o.insert("A".into(), rows(d.a.as_ref()));
        o.insert("B".into(), rows(d.b.as_ref()));
        if rate.is_some() {
            o.insert("A_d".into(), rows(d.design_a.as_ref()));
            o.insert("B_d".into(), rows(d.design_b.as_ref()));
        }
        o.insert("Q".into(), rows(q.as_ref()));
        o.insert("R".into(), rows(r.as_ref()));
        o.insert(
            "time_constants".into(),
            json!(time_constants(kind, rate, &s.closed_loop_eigenvalues)),
        );
        println!("{}", Value::Object(o));
        return Ok(());
    }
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
    let tc = time_constants(kind, rate, &s.closed_loop_eigenvalues);
    if tc.first().is_some_and(|t| *t > 2.0) {
        println!(
            "note: the slowest closed-loop mode takes {:.1} s; the paper's weights carry no units, and read in SI they give this slow position loop (see MODEL.md)",
            tc[0]
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        // `gainsched ... | head`: the reader left; exit quietly like other
        // Unix tools (128 + SIGPIPE) instead of reporting an internal error.
        if msg.contains("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(141);
        }
        eprintln!("gainsched: internal error (please report): {msg}");
    }));
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Lqr {
            file,
            model,
            rate,
            json,
        } => match (file, model) {
            (Some(path), _) => run_file(path, *json),
            (None, Some(_)) => run_model(*rate, *json),
            (None, None) => Err("give a problem FILE or --model".to_string()),
        },
        Command::Generate {
            spec,
            out,
            json,
            check,
            timings,
        } => run_generate(spec, out, json.as_deref(), *check, *timings),
        Command::Mpc {
            spec,
            x0,
            horizon,
            export_qp,
            samples,
            json,
        } => cli_mpc::run(
            spec,
            x0.as_deref(),
            *horizon,
            export_qp.as_deref(),
            *samples,
            *json,
        ),
        Command::Simulate {
            spec,
            scenario,
            controllers,
            out,
            json,
            rate,
        } => cli_sim::run(spec, scenario, controllers, out.as_deref(), *json, *rate),
        Command::Report { spec, out, rate } => cli_sim::report(spec, out, *rate),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("gainsched: error: {msg}");
            ExitCode::FAILURE
        }
    }
}
