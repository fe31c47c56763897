//! Which of the MPC's tables change over the schedule's grid, and by how
//! much: the measurement behind the storage of a scheduled MPC (issue 21,
//! "store what varies").
//!
//! ```text
//! cargo run --release --example mpc_variation [SPEC] [STRIDE]
//! ```
//!
//! Designs the spec's MPC (default `schedules/robofly-envelope.toml`) at
//! the grid nodes of a sub-grid (every `STRIDE`-th breakpoint of each axis,
//! default 4, the last always included: 3 x 3 on the envelope), with the
//! `rho` and iteration count that `auto` chose at the spec's own point
//! pinned, so that every node's tables come from the same splitting. Prints
//! per table its entries, its `f32` bytes per node, and over the nodes the
//! largest change from the spec's own point relative to the table's
//! largest entry at either, `|t_node - t_0|_max / max(|t_node|_max,
//! |t_0|_max)`, with the node where it is largest (a table of zeros at the
//! spec's point, like hover's trim state, changes by 1 where it is not). A table with a change of zero is the same at every
//! node and needs storing once. A node where the MPC cannot be designed
//! (for instance, its trim outside the state limits) is listed and left
//! out.

use gainsched_codegen::design::mpc::{self, MpcDesign};
use gainsched_codegen::spec::Spec;
use std::path::Path;
use std::process::ExitCode;

/// The tables of one design, by name, flattened (row-major for matrices).
fn tables(d: &MpcDesign) -> Vec<(&'static str, Vec<f64>)> {
    let mat = |m: &faer::Mat<f64>| -> Vec<f64> {
        (0..m.nrows())
            .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
            .collect()
    };
    vec![
        ("x_trim", d.x_trim.clone()),
        ("u_trim", d.u_trim.clone()),
        ("lqr gain K", mat(&d.lqr.k)),
        ("signal_state T", mat(&d.qp.signal_x)),
        ("signal_gain S~", mat(&d.admm.signal_gain)),
        ("kkt_inverse", mat(&d.admm.kkt_inverse)),
        ("hessian_factor", d.admm.hessian_factor.clone()),
        ("input_scale D", d.admm.input_scale.clone()),
        ("row_scale e", d.admm.row_scale.clone()),
        ("penalty mu~", d.admm.penalty.clone()),
    ]
}

fn run(spec_path: &Path, stride: usize) -> Result<(), String> {
    let mut spec = Spec::read(spec_path).map_err(|e| e.to_string())?;
    let base = mpc::design(&spec, None).map_err(|e| e.to_string())?;
    let base_tables = tables(&base);
    let axes: Vec<Vec<f64>> = spec.axes.iter().map(|a| a.breakpoints.clone()).collect();
    let picks: Vec<Vec<usize>> = axes
        .iter()
        .map(|b| {
            let mut v: Vec<usize> = (0..b.len()).step_by(stride.max(1)).collect();
            if v.last() != Some(&(b.len() - 1)) {
                v.push(b.len() - 1);
            }
            v
        })
        .collect();
    let cfg = spec.mpc.as_mut().ok_or("the spec has no [mpc]")?;
    cfg.admm.rho = Some(base.tuning.rho);
    cfg.admm.iterations = Some(base.tuning.iterations);
    // every combination of the picked breakpoints, last axis fastest
    let mut nodes: Vec<Vec<usize>> = vec![vec![]];
    for p in &picks {
        nodes = nodes
            .into_iter()
            .flat_map(|n| {
                p.iter().map(move |&i| {
                    let mut m = n.clone();
                    m.push(i);
                    m
                })
            })
            .collect();
    }
    let mut worst: Vec<(f64, String)> = vec![(0.0, String::new()); base_tables.len()];
    let mut skipped = 0usize;
    for ix in &nodes {
        let mut flat = 0usize;
        for (i, b) in ix.iter().zip(&axes) {
            flat = flat * b.len() + i;
        }
        let point: Vec<f64> = ix.iter().zip(&axes).map(|(i, b)| b[*i]).collect();
        let cfg = spec.mpc.as_mut().ok_or("the spec has no [mpc]")?;
        cfg.point = point.clone();
        cfg.node = Some(flat);
        let d = match mpc::design(&spec, None) {
            Ok(d) => d,
            Err(e) => {
                // e.g. a trim outside the state limits at the envelope's edge
                println!("node {point:?} (SI): no MPC: {e}");
                skipped += 1;
                continue;
            }
        };
        for ((name, t0), ((_, t), w)) in base_tables.iter().zip(tables(&d).iter().zip(&mut worst)) {
            if t.len() != t0.len() {
                return Err(format!(
                    "node {point:?}: {name} has {} entries, not {}",
                    t.len(),
                    t0.len()
                ));
            }
            let scale = t0
                .iter()
                .chain(t.iter())
                .fold(0.0f64, |m, v| m.max(v.abs()))
                .max(f64::MIN_POSITIVE);
            let change = t
                .iter()
                .zip(t0)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
                / scale;
            if change > w.0 {
                *w = (change, format!("{point:?}"));
            }
        }
    }
    println!(
        "{}: MPC at {:?}; {} nodes ({} per axis, stride {stride}; {skipped} without an MPC), rho {} \
         and {} iterations pinned",
        spec_path.display(),
        base.point,
        nodes.len(),
        picks.iter().map(|p| p.len().to_string()).collect::<Vec<_>>().join(" x "),
        base.tuning.rho,
        base.tuning.iterations
    );
    println!(
        "{:<16} {:>8} {:>10} {:>12}  at (SI)",
        "table", "entries", "f32 bytes", "max change"
    );
    let (mut varying, mut shared) = (0usize, 0usize);
    for ((name, t0), (w, at)) in base_tables.iter().zip(&worst) {
        let bytes = 4 * t0.len();
        if *w > 0.0 {
            varying += bytes;
        } else {
            shared += bytes;
        }
        println!("{name:<16} {:>8} {bytes:>10} {w:>12.3e}  {at}", t0.len());
    }
    println!(
        "bytes per node that vary: {varying}; the same at every node: {shared}; {} nodes: {} bytes \
         stored, {} if everything were stored per node",
        nodes.len(),
        varying * (nodes.len() - skipped) + shared,
        (varying + shared) * (nodes.len() - skipped)
    );
    Ok(())
}

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let spec = args
        .next()
        .unwrap_or_else(|| "schedules/robofly-envelope.toml".into());
    let stride = match args.next().map(|s| s.parse::<usize>()) {
        None => 4,
        Some(Ok(s)) if s > 0 => s,
        Some(_) => {
            eprintln!("mpc_variation: error: STRIDE must be a positive integer");
            return ExitCode::from(2);
        }
    };
    match run(Path::new(&spec), stride) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mpc_variation: error: {e}");
            ExitCode::FAILURE
        }
    }
}
