//! `generate(&Spec)`: the pure entry point (reads no environment, writes no
//! files), and the thin helpers for the CLI and for `build.rs`.

use crate::design::mpc::MpcError;
use crate::design::TimeDomain;
use crate::emit::{self, EmitError};
use crate::grid::{self, GridError, GridResult};
use crate::spec::{ReadError, Spec};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A generated schedule.
#[derive(Debug, Clone)]
pub struct Generated {
    /// File name for the module (`<name>.rs`).
    pub file_name: String,
    /// The module source, header included.
    pub source: String,
    /// The per-node results, for reports and JSON.
    pub grid: GridResult,
    /// Human-readable generation report.
    pub report: String,
    /// Size of the numeric tables, bytes.
    pub table_bytes: usize,
    /// The MPC, when the spec has an `[mpc]` section.
    pub mpc: Option<crate::design::mpc::MpcDesign>,
    /// Size in bytes of the MPC tables (0 without MPC).
    pub mpc_bytes: usize,
    /// The scheduled MPC, when the spec has `[mpc.schedule]` (then
    /// [`Generated::mpc`] is its centre node's single-point MPC).
    pub scheduled_mpc: Option<crate::design::mpc::schedule::ScheduledMpcDesign>,
    /// How long each stage took (never part of the output: the same spec
    /// gives the same bytes whatever these say).
    pub timings: Timings,
}

/// Wall-clock time of the stages of one generation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// Reading and checking the spec (zero when [`generate`] is handed a
    /// parsed [`Spec`]).
    pub read: Duration,
    /// The grid pipeline ([`grid::run`]): trims, exact linearizations,
    /// zero-order holds, Riccati solves and their checks, midpoint checks.
    pub pipeline: Duration,
    /// The MPC design (zero without an `[mpc]` section).
    pub mpc: Duration,
    /// Emitting and formatting the module, and the report.
    pub emission: Duration,
}

impl Timings {
    /// One line for people: `read 0.3 ms, pipeline 71.2 ms, ...`.
    pub fn describe(&self) -> String {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        format!(
            "read {:.2} ms, pipeline {:.2} ms, MPC {:.2} ms, emission {:.2} ms",
            ms(self.read),
            ms(self.pipeline),
            ms(self.mpc),
            ms(self.emission)
        )
    }
}

/// Why generation failed.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// The spec could not be read or is invalid.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Grid points failed (all of them listed).
    #[error(transparent)]
    Grid(#[from] GridError),
    /// The MPC could not be built.
    #[error("{}: {source}", file.display())]
    Mpc {
        /// The spec file.
        file: PathBuf,
        /// Cause (boxed: the MPC's errors are large, and generation's
        /// result should stay small).
        source: Box<MpcError>,
    },
    /// Internal emission failure.
    #[error(transparent)]
    Emit(#[from] EmitError),
    /// [`build_rs`] was called outside a build script.
    #[error("$OUT_DIR: cannot write: OUT_DIR is not set (call this from build.rs)")]
    NoOutDir,
    /// Writing the output failed.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// Target file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

/// Runs the pipeline and emits the module.
pub fn generate(spec: &Spec) -> Result<Generated, GenerateError> {
    let start = Instant::now();
    let grid = grid::run(spec)?;
    let pipeline = start.elapsed();
    let start = Instant::now();
    let mpc_err = |source| GenerateError::Mpc {
        file: spec.file.clone(),
        source: Box::new(source),
    };
    let (mpc, scheduled_mpc) = match &spec.mpc {
        Some(m) if m.schedule.is_some() => {
            let law = crate::design::mpc::schedule::LawTable {
                axes: spec.axes.iter().map(|a| a.breakpoints.clone()).collect(),
                gain: grid.nodes.iter().map(|n| n.lqr.k.clone()).collect(),
                x_trim: grid.nodes.iter().map(|n| n.x_trim.clone()).collect(),
                u_trim: grid.nodes.iter().map(|n| n.u_trim.clone()).collect(),
            };
            let d = crate::design::mpc::schedule::design_scheduled(spec, law).map_err(mpc_err)?;
            (Some(d.centre().clone()), Some(d))
        }
        Some(_) => (
            Some(crate::design::mpc::design(spec, None).map_err(mpc_err)?),
            None,
        ),
        None => (None, None),
    };
    let mpc_time = start.elapsed();
    let start = Instant::now();
    let source = format!(
        "{}{}",
        emit::header(spec, mpc.as_ref(), scheduled_mpc.as_ref()),
        emit::module(spec, &grid, mpc.as_ref(), scheduled_mpc.as_ref())?
    );
    let table_bytes = emit::table_bytes(spec);
    let mpc_bytes = mpc
        .as_ref()
        .map_or(0, |d| crate::emit::mpc::table_bytes(d, spec.precision));
    let mut report = report(spec, &grid, table_bytes);
    if let Some(d) = &mpc {
        let _ = writeln!(report, "{}", crate::emit::mpc::summary(d));
        let _ = writeln!(
            report,
            "MPC tables: {mpc_bytes} bytes ({} variables, {} rows; the {} x {} splitting matrix, \
             {} multiply-adds per iteration)",
            d.qp.nv(),
            d.qp.nr(),
            d.qp.nv(),
            d.qp.nv(),
            d.admm.macs_per_iteration(&d.qp),
        );
    }
    if let Some(d) = &scheduled_mpc {
        let _ = writeln!(report, "{}", crate::emit::mpc::scheduled_summary(d));
    }
    let emission = start.elapsed();
    Ok(Generated {
        file_name: format!("{}.rs", spec.name),
        source,
        grid,
        report,
        table_bytes,
        mpc,
        mpc_bytes,
        scheduled_mpc,
        timings: Timings {
            read: Duration::ZERO,
            pipeline,
            mpc: mpc_time,
            emission,
        },
    })
}

fn report(spec: &Spec, grid: &GridResult, table_bytes: usize) -> String {
    let mut r = String::new();
    let dims: Vec<String> = spec
        .axes
        .iter()
        .map(|a| format!("{} ({} points)", a.variable, a.breakpoints.len()))
        .collect();
    let _ = writeln!(
        r,
        "{}: {} grid nodes over {}; {} design{}",
        spec.name,
        grid.nodes.len(),
        dims.join(" x "),
        match grid.domain {
            TimeDomain::Continuous => "continuous-time".to_string(),
            TimeDomain::Discrete => "discrete-time".to_string(),
        },
        spec.rate_hz
            .map_or(String::new(), |hz| format!(" at {hz} Hz"))
    );
    let (measure, bound) = match grid.domain {
        TimeDomain::Continuous => ("spectral abscissa", "< 0"),
        TimeDomain::Discrete => ("spectral radius", "< 1"),
    };
    if let Some(worst) = grid
        .nodes
        .iter()
        .max_by(|a, b| a.lqr.stability_margin.total_cmp(&b.lqr.stability_margin))
    {
        let _ = writeln!(
            r,
            "worst closed-loop eigenvalue at the nodes: {measure} {:.6} ({bound}) at {}",
            worst.lqr.stability_margin, worst.label
        );
    }
    // time constant of a closed-loop eigenvalue: -1/Re(l), or -T/ln|l|
    let tau = |&(re, im): &(f64, f64)| match grid.domain {
        TimeDomain::Continuous => -1.0 / re,
        TimeDomain::Discrete => -1.0 / (spec.rate_hz.unwrap_or(1.0) * re.hypot(im).ln()),
    };
    let taus = grid
        .nodes
        .iter()
        .flat_map(|n| n.lqr.closed_loop_eigenvalues.iter().map(tau));
    let (fast, slow) = taus.fold((f64::INFINITY, 0.0f64), |(lo, hi), t| {
        (lo.min(t), hi.max(t))
    });
    let _ = writeln!(
        r,
        "closed-loop time constants over the grid: slowest {slow:.3} s, fastest {:.3} ms",
        fast * 1e3
    );
    if let Some(m) = grid
        .midpoints
        .iter()
        .max_by(|a, b| a.margin.total_cmp(&b.margin))
    {
        let _ = writeln!(
            r,
            "frozen-parameter check at {} cell midpoints (interpolated gain): worst {measure} {:.6} at {}",
            grid.midpoints.len(),
            m.margin,
            m.label
        );
    }
    let worst_res = grid
        .nodes
        .iter()
        .map(|n| n.lqr.residual)
        .fold(0.0f64, f64::max);
    let worst_trim = grid
        .nodes
        .iter()
        .map(|n| n.trim_residual)
        .fold(0.0f64, f64::max);
    let _ = writeln!(
        r,
        "worst Riccati relative residual {worst_res:.2e}; worst trim residual {worst_trim:.2e}"
    );
    let drifts: Vec<String> = grid
        .nodes
        .iter()
        .flat_map(|n| n.remaining.iter().map(|(s, _)| s.clone()))
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    if !drifts.is_empty() {
        let _ = writeln!(
            r,
            "derivatives that the trim cannot cancel somewhere on the grid (frozen operating points): {}",
            drifts.join(", ")
        );
    }
    let _ = writeln!(r, "tables: {table_bytes} bytes");
    r
}

/// Reads a spec and generates it.
pub fn generate_file(path: &Path) -> Result<Generated, GenerateError> {
    let start = Instant::now();
    let spec = Spec::read(path)?;
    let read = start.elapsed();
    let mut g = generate(&spec)?;
    g.timings.read = read;
    Ok(g)
}

/// Writes `contents` to `path` atomically (temporary file in the same
/// directory, then rename) and only when the content differs. Returns
/// whether the file was written.
pub fn write_if_changed(path: &Path, contents: &str) -> Result<bool, GenerateError> {
    if std::fs::read_to_string(path).is_ok_and(|old| old == contents) {
        return Ok(false);
    }
    let err = |source| GenerateError::Write {
        path: path.to_path_buf(),
        source,
    };
    let tmp = path.with_extension("rs.tmp");
    std::fs::write(&tmp, contents).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e)
    })?;
    Ok(true)
}

/// For `build.rs`: generates `spec` into `$OUT_DIR/<name>.rs` (written only
/// when it changed), prints `cargo:rerun-if-changed` for the spec, and
/// returns the path to `include!`.
///
/// ```no_run
/// // build.rs
/// let out = gainsched_codegen::generate::build_rs("../../schedules/robofly-envelope.toml")
///     .unwrap_or_else(|e| panic!("{e}"));
/// // src/main.rs: mod schedule { include!(concat!(env!("OUT_DIR"), "/robofly_envelope.rs")); }
/// # let _ = out;
/// ```
pub fn build_rs(spec: impl AsRef<Path>) -> Result<PathBuf, GenerateError> {
    let spec = spec.as_ref();
    println!("cargo:rerun-if-changed={}", spec.display());
    let out_dir = std::env::var_os("OUT_DIR")
        .map(PathBuf::from)
        .ok_or(GenerateError::NoOutDir)?;
    let g = generate_file(spec)?;
    let path = out_dir.join(&g.file_name);
    write_if_changed(&path, &g.source)?;
    Ok(path)
}
