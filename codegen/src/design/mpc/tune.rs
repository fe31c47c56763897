//! Offline choice of `rho` and of the iteration count, by comparing the
//! runtime's ADMM (in the table precision) with Clarabel on sampled initial
//! states.

use super::admm::{runner, tables, AdmmRunner, AdmmTables};
use super::condense::CondensedQp;
use super::host::{HostSolver, HostStatus};
use super::MpcError;
use crate::limits::Limits;
use crate::rng::SplitMix;
use crate::spec::{AdmmConfig, Precision};
use faer::Mat;
use rayon::prelude::*;

/// `rho` candidates for `auto`: six per decade from `1e-3` to `1e3`
/// (`10^(k/6)` to three digits, written out, so that no power function's
/// rounding enters the choice).
pub const RHO_GRID: [f64; 37] = [
    1e-3, 1.47e-3, 2.15e-3, 3.16e-3, 4.64e-3, 6.81e-3, 1e-2, 1.47e-2, 2.15e-2, 3.16e-2, 4.64e-2,
    6.81e-2, 1e-1, 1.47e-1, 2.15e-1, 3.16e-1, 4.64e-1, 6.81e-1, 1e0, 1.47e0, 2.15e0, 3.16e0,
    4.64e0, 6.81e0, 1e1, 1.47e1, 2.15e1, 3.16e1, 4.64e1, 6.81e1, 1e2, 1.47e2, 2.15e2, 3.16e2,
    4.64e2, 6.81e2, 1e3,
];

/// Seed of the tuning samples (ASCII "gainschd").
pub const TUNING_SEED: u64 = 0x6761_696e_7363_6864;

/// Saturation levels of the samples, cycled: the unconstrained LQR step
/// `-K dx` uses this fraction of the distance from the trim to the nearest
/// limit (values above 1 saturate at least the first input).
pub const LEVELS: [f64; 16] = [
    0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0, 1.2, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0,
];

/// The margin between the achieved worst case on the samples and the target
/// tolerance that `auto` demands (so that unseen states stay inside it).
pub const MARGIN: f64 = 2.0;

/// What the tuning chose and what it achieved.
#[derive(Debug, Clone, PartialEq)]
pub struct Tuning {
    /// `rho` used.
    pub rho: f64,
    /// Iterations per solve.
    pub iterations: u32,
    /// `rho` was chosen (`auto`).
    pub auto_rho: bool,
    /// The iteration count was chosen (`auto`).
    pub auto_iterations: bool,
    /// The tolerance the first input is held to (spec, SI input units).
    pub tolerance: f64,
    /// Worst `|u0_admm - u0_clarabel|_inf` over the samples at the chosen
    /// settings.
    pub worst_error: f64,
    /// Median of the same.
    pub median_error: f64,
    /// Number of samples.
    pub samples: usize,
    /// Samples whose Clarabel solution has an active limit at some stage.
    pub active: usize,
}

/// `count` initial deviations `dx0`: random directions (uniform per state,
/// scaled by `1/sqrt(P_ii)` so every state carries comparable cost), each
/// scaled so that the LQR step `-K dx0` reaches one of the [`LEVELS`] of the
/// distance to the limits. About half saturate. Deterministic for a seed.
pub fn sample_states(
    qp: &CondensedQp,
    k: &Mat<f64>,
    p: &Mat<f64>,
    count: usize,
    seed: u64,
) -> Vec<Vec<f64>> {
    let mut rng = SplitMix::new(seed);
    let scale: Vec<f64> = (0..qp.nx)
        .map(|i| {
            let pii = p[(i, i)];
            if pii > 0.0 {
                1.0 / pii.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let mut out = Vec::with_capacity(count);
    let mut s = 0usize;
    while out.len() < count {
        let dir: Vec<f64> = scale.iter().map(|sc| sc * rng.symmetric()).collect();
        let du: Vec<f64> = (0..qp.nu)
            .map(|i| -(0..qp.nx).map(|j| k[(i, j)] * dir[j]).sum::<f64>())
            .collect();
        // Largest fraction of any row's slack that the step uses.
        let mut t: f64 = 0.0;
        for i in 0..qp.nc {
            let gdu: f64 = (0..qp.nu).map(|j| qp.stage_g[(i, j)] * du[j]).sum();
            let slack = qp.stage_upper[i];
            if slack > 1e-9 {
                t = t.max(gdu / slack);
            }
        }
        if !(t.is_finite() && t > 1e-12) {
            continue;
        }
        let level = LEVELS[s % LEVELS.len()];
        s += 1;
        out.push(dir.iter().map(|d| d * level / t).collect());
    }
    out
}

/// The reference first inputs (absolute) and whether a limit is active, from
/// Clarabel.
pub fn references(
    qp: &CondensedQp,
    u_trim: &[f64],
    states: &[Vec<f64>],
) -> Result<Vec<(Vec<f64>, bool)>, MpcError> {
    let host = HostSolver::new(qp);
    states
        .par_iter()
        .enumerate()
        .map(|(i, dx)| {
            let sol = host.solve(&qp.linear_term(dx))?;
            if sol.status != HostStatus::Solved {
                return Err(MpcError::Reference {
                    sample: i,
                    status: sol.detail,
                });
            }
            let cu: Vec<f64> = (0..qp.nz())
                .map(|r| (0..qp.nv()).map(|c| qp.c[(r, c)] * sol.du[c]).sum())
                .collect();
            let active = cu
                .iter()
                .zip(&qp.upper)
                .any(|(v, b)| *v > b - 1e-6 * (1.0 + b.abs()));
            let u0 = (0..qp.nu).map(|j| u_trim[j] + sol.du[j]).collect();
            Ok((u0, active))
        })
        .collect()
}

/// Errors `[sample][k - 1]` of the cold-started runtime ADMM after `k`
/// iterations, `k = 1..=kmax`.
fn errors(
    run: &dyn AdmmRunner,
    x_trim: &[f64],
    states: &[Vec<f64>],
    refs: &[(Vec<f64>, bool)],
    kmax: u32,
) -> Vec<Vec<f64>> {
    states
        .par_iter()
        .zip(refs)
        .map(|(dx, (u_ref, _))| {
            let x: Vec<f64> = x_trim.iter().zip(dx).map(|(a, b)| a + b).collect();
            let mut mem = run.memory();
            let mut e = vec![f64::INFINITY; kmax as usize];
            let mut obs = |k: u32, u: &[f64]| {
                let err = u
                    .iter()
                    .zip(u_ref)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                if let Some(slot) = e.get_mut(k as usize - 1) {
                    *slot = if err.is_finite() { err } else { f64::INFINITY };
                }
            };
            run.run(&x, x_trim, &mut mem, Some(&mut obs));
            e
        })
        .collect()
}

fn worst(errs: &[Vec<f64>], k: u32) -> f64 {
    errs.iter().map(|e| e[k as usize - 1]).fold(0.0, f64::max)
}

fn median(errs: &[Vec<f64>], k: u32) -> f64 {
    let mut v: Vec<f64> = errs.iter().map(|e| e[k as usize - 1]).collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The smallest `k` from which the worst case stays within `limit`.
fn settles(errs: &[Vec<f64>], kmax: u32, limit: f64) -> Option<u32> {
    let mut best = None;
    for k in (1..=kmax).rev() {
        if worst(errs, k) <= limit {
            best = Some(k);
        } else {
            break;
        }
    }
    best
}

/// The inputs the tuning needs besides the QP.
pub struct TuneInput<'a> {
    /// The QP.
    pub qp: &'a CondensedQp,
    /// LQR gain (sampling).
    pub k: &'a Mat<f64>,
    /// DARE solution (sampling).
    pub p: &'a Mat<f64>,
    /// Trim state.
    pub x_trim: &'a [f64],
    /// Trim input.
    pub u_trim: &'a [f64],
    /// Absolute limits.
    pub limits: Limits<'a>,
    /// Table precision (the ADMM is run in it).
    pub precision: Precision,
}

/// Chooses (or checks) `rho` and the iteration count per `cfg`, and returns
/// the tables and what was achieved.
pub fn tune(inp: &TuneInput<'_>, cfg: &AdmmConfig) -> Result<(AdmmTables, Tuning), MpcError> {
    let states = sample_states(inp.qp, inp.k, inp.p, cfg.samples, TUNING_SEED);
    let refs = references(inp.qp, inp.u_trim, &states)?;
    let active = refs.iter().filter(|r| r.1).count();
    let kmax = cfg.iterations.unwrap_or(cfg.max_iterations);
    let rhos: Vec<f64> = match cfg.rho {
        Some(r) => vec![r],
        None => RHO_GRID.to_vec(),
    };
    let limit = cfg.tolerance / MARGIN;
    let evals: Vec<(f64, Vec<Vec<f64>>)> = rhos
        .par_iter()
        .map(|&rho| {
            let t = tables(inp.qp, rho, (cfg.alpha, cfg.momentum, cfg.start), kmax)?;
            let run = match inp.precision {
                Precision::F32 => runner::<f32>(inp.qp, &t, inp.x_trim, inp.u_trim, inp.limits)?,
                Precision::F64 => runner::<f64>(inp.qp, &t, inp.x_trim, inp.u_trim, inp.limits)?,
            };
            Ok((rho, errors(run.as_ref(), inp.x_trim, &states, &refs, kmax)))
        })
        .collect::<Result<_, MpcError>>()?;
    // (iterations, worst) per rho, then the best: fewest iterations, then
    // the smallest worst case, then the smaller rho (grid order).
    let mut best: Option<(u32, f64, f64)> = None;
    for (rho, errs) in &evals {
        let k = match cfg.iterations {
            Some(k) => Some(k),
            None => settles(errs, kmax, limit),
        };
        let Some(k) = k else { continue };
        let w = worst(errs, k);
        if best.is_none_or(|(bk, bw, _)| (k, w) < (bk, bw)) {
            best = Some((k, w, *rho));
        }
    }
    if let (Some(k), Some((_, w, rho))) = (cfg.iterations, best) {
        if w > cfg.tolerance {
            return Err(MpcError::Tuning(format!(
                "with iterations = {k} the ADMM's worst-case first-input error is {w:.3e} \
                 (rho = {rho}), above the tolerance {}; raise mpc.admm.iterations or use \"auto\"",
                cfg.tolerance
            )));
        }
    }
    let Some((iterations, _, rho)) = best else {
        let (rho, errs) = evals
            .iter()
            .min_by(|a, b| worst(&a.1, kmax).total_cmp(&worst(&b.1, kmax)))
            .ok_or_else(|| MpcError::Settings("no rho candidate".into()))?;
        return Err(MpcError::Tuning(format!(
            "the ADMM does not reach the tolerance {} (with margin {MARGIN}: {limit:.3e}) within \
             max_iterations = {kmax}; best worst-case first-input error {:.3e} at rho = {rho}; \
             raise mpc.admm.max_iterations or the tolerance",
            cfg.tolerance,
            worst(errs, kmax)
        )));
    };
    let errs = &evals
        .iter()
        .find(|(r, _)| *r == rho)
        .ok_or_else(|| MpcError::Settings("lost the chosen rho".into()))?
        .1;
    let tuning = Tuning {
        rho,
        iterations,
        auto_rho: cfg.rho.is_none(),
        auto_iterations: cfg.iterations.is_none(),
        tolerance: cfg.tolerance,
        worst_error: worst(errs, iterations),
        median_error: median(errs, iterations),
        samples: states.len(),
        active,
    };
    let t = tables(
        inp.qp,
        rho,
        (cfg.alpha, cfg.momentum, cfg.start),
        iterations,
    )?;
    Ok((t, tuning))
}
