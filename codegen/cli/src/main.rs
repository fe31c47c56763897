//! `gainsched`: command-line shell over the `gainsched-codegen` library.

mod error;
mod generate;
mod lqr;
mod lqr_file;
mod mpc;
mod sim;

use clap::{Parser, Subcommand};
use error::CliError;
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
        /// Override the spec's blocks with this many blocks of one tick, solved every tick.
        #[arg(long, conflicts_with = "blocks")]
        horizon: Option<usize>,
        /// Override the spec's blocks (control ticks per block, comma-separated), solved every
        /// first-block ticks.
        #[arg(long, value_delimiter = ',')]
        blocks: Option<Vec<usize>>,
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
            (Some(path), _) => lqr::run_file(path, *json),
            (None, Some(_)) => lqr::run_model(*rate, *json),
            (None, None) => Err(CliError::NoProblem),
        },
        Command::Generate {
            spec,
            out,
            json,
            check,
            timings,
        } => generate::run(spec, out, json.as_deref(), *check, *timings),
        Command::Mpc {
            spec,
            x0,
            horizon,
            blocks,
            export_qp,
            samples,
            json,
        } => mpc::run(
            spec,
            x0.as_deref(),
            horizon.map(|n| vec![1; n]).or_else(|| blocks.clone()),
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
        } => sim::run(spec, scenario, controllers, out.as_deref(), *json, *rate),
        Command::Report { spec, out, rate } => sim::report(spec, out, *rate),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gainsched: error: {}", error::one_line(&e));
            ExitCode::FAILURE
        }
    }
}
