//! Offline choice of `rho` and of the iteration count, by comparing the
//! runtime's ADMM (in the table precision) with Clarabel on sampled initial
//! states that test the solver.
//!
//! # Samples
//! Candidates come from [`super::predict::sample_states`]: random directions scaled
//! so that the LQR's own predicted trajectory uses 5 % to 20 times the slack
//! of its worst row. A candidate is *hard* when Clarabel's first input
//! differs from the projected LQR input (what a clipped LQR would send) by
//! more than the tolerance: on an easy state any solver looks right after
//! one iteration. Half of the samples are hard ones when the candidates
//! hold enough (at least [`MIN_HARD_SHARE`] is required, drawing more
//! candidates if needed), and the share is recorded.
//!
//! Candidates outside the region the exact penalty is designed for are
//! left out and counted: those from which no plan holds the state limits
//! (Clarabel's soft solution violates one), and those whose multipliers
//! exceed the penalty divided by its margin (the penalty's samples did not
//! reach that far; body rates of thousands of degrees per second, speeds
//! of metres per second for RoboFly). There the MPC's answer is safe (the
//! actuator limits hold) but not a test of the solver's accuracy, and the
//! dual needs many iterations to grow to the multipliers.
//!
//! # Choice
//! For every `rho` of [`RHO_GRID`] (or the spec's), the cold-started ADMM's
//! first-input error and its plan's excess state-row violation over
//! Clarabel's are tracked after every iteration; the iteration count is the
//! smallest from which both worst cases stay within the tolerances divided
//! by [`MARGIN`]. The `rho` with the fewest iterations wins, counted after
//! the verification on an independent set [`VERIFY`] times as large (on a
//! tie, the first in the screening's order: fewer screen iterations, then
//! the smaller screen error, then the smaller `rho`). To keep
//! generation fast, every `rho` is first run on a subset of [`SCREEN`]
//! samples; then, in the screening's order, on all of them and verified,
//! until the next one's screen count reaches the best verified count (a
//! subset settles no later than the whole set, so no later `rho` can need
//! fewer: the choice is the grid's minimum).

use super::admm::{runner, tables, tables_scaled, AdmmRunner, AdmmTables, Splitting};
use super::host::{HostSolver, HostStatus};
use super::predict::{sample_states, BlockedQp};
use super::MpcError;
use crate::limits::Limits;
use crate::spec::{AdmmConfig, Precision};
use faer::Mat;
use rayon::prelude::*;

/// `rho` candidates for `auto`: three per decade from `1e-3` to `1e3`
/// (written out, so that no power function's rounding enters the choice).
pub const RHO_GRID: [f64; 19] = [
    1e-3, 2.15e-3, 4.64e-3, 1e-2, 2.15e-2, 4.64e-2, 1e-1, 2.15e-1, 4.64e-1, 1e0, 2.15e0, 4.64e0,
    1e1, 2.15e1, 4.64e1, 1e2, 2.15e2, 4.64e2, 1e3,
];

/// Seed of the tuning samples (ASCII "gainschd").
pub const TUNING_SEED: u64 = 0x6761_696e_7363_6864;

/// The margin between the achieved worst case on the samples and the target
/// tolerance that `auto` demands (so that unseen states stay inside it).
pub const MARGIN: f64 = 2.0;

/// Least share of hard samples (see the module docs).
pub const MIN_HARD_SHARE: f64 = 0.3;

/// The verification set's size, in tuning sample sets.
pub const VERIFY: usize = 4;

/// Samples every `rho` is screened on.
pub const SCREEN: usize = 40;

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
    /// The tolerance the first input is held to (SI input units).
    pub tolerance: f64,
    /// The tolerance on the plan's excess state-row violation (normalized
    /// rows, SI).
    pub state_tolerance: f64,
    /// Worst `|u0_admm - u0_clarabel|_inf` over the samples.
    pub worst_error: f64,
    /// Median of the same.
    pub median_error: f64,
    /// Worst excess of the ADMM plan's largest state-row violation over
    /// Clarabel's (0 without state rows).
    pub worst_state_excess: f64,
    /// Number of samples.
    pub samples: usize,
    /// Samples whose Clarabel solution has an active row.
    pub active: usize,
    /// Samples whose Clarabel solution has an active state row.
    pub state_active: usize,
    /// Samples where Clarabel's first input is farther than the tolerance
    /// from the projected LQR input.
    pub hard: usize,
    /// Candidates left out: outside the region the penalty is designed for
    /// (see the module docs).
    pub excluded: usize,
}

/// Clarabel's answer to one sample.
#[derive(Debug, Clone)]
pub struct Reference {
    /// The deviation `dx0` (reference: the trim).
    pub dx: Vec<f64>,
    /// The absolute first input.
    pub u0: Vec<f64>,
    /// Any row active.
    pub active: bool,
    /// Any state row active.
    pub state_active: bool,
    /// Clarabel's largest state-row violation.
    pub violation: f64,
    /// Clarabel's largest multiplier.
    pub multiplier: f64,
    /// Clarabel's first input is farther than the tolerance from the
    /// projected LQR input (set by [`samples`]).
    pub hard: bool,
}

/// The inputs the tuning needs besides the QP.
pub struct TuneInput<'a> {
    /// The QP.
    pub qp: &'a BlockedQp,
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
    /// The diagonal scalings `(D, e)` to use instead of the QP's own (a
    /// scheduled MPC's nodes share its centre's; see
    /// [`super::admm::tables_scaled`]).
    pub scale: Option<(&'a [f64], &'a [f64])>,
}

impl TuneInput<'_> {
    fn tables(&self, rho: f64, split: Splitting, k: u32) -> Result<AdmmTables, MpcError> {
        tables_scaled(self.qp, rho, split, k, self.scale)
    }

    fn runner(&self, t: &AdmmTables) -> Result<Box<dyn AdmmRunner>, MpcError> {
        match self.precision {
            Precision::F32 => runner::<f32>(self.qp, t, self.x_trim, self.u_trim, self.limits),
            Precision::F64 => runner::<f64>(self.qp, t, self.x_trim, self.u_trim, self.limits),
        }
    }
}

/// Clarabel's solutions of `states`.
pub fn references(inp: &TuneInput<'_>, states: &[Vec<f64>]) -> Result<Vec<Reference>, MpcError> {
    let host = HostSolver::new(inp.qp);
    states
        .par_iter()
        .enumerate()
        .map(|(i, dx)| {
            let sol = host.solve(dx, inp.x_trim)?;
            if !matches!(sol.status, HostStatus::Solved | HostStatus::AlmostSolved) {
                return Err(MpcError::Reference {
                    sample: i,
                    status: sol.detail,
                });
            }
            Ok(Reference {
                dx: dx.clone(),
                u0: (0..inp.qp.nu).map(|j| inp.u_trim[j] + sol.du0[j]).collect(),
                active: !sol.active.is_empty(),
                state_active: sol
                    .active
                    .iter()
                    .any(|&r| inp.qp.kind(r) == super::predict::RowKind::State),
                violation: sol.state_violation,
                multiplier: sol.multipliers.iter().fold(0.0f64, |m, v| m.max(*v)),
                hard: false,
            })
        })
        .collect()
}

fn inf_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

/// Largest state-row violation (normalized rows, SI) of Clarabel's soft
/// solution for a candidate to count as one whose limits can be held.
pub const VIOLATION_EPS: f64 = 1e-6;

/// The samples: hard and easy candidates mixed (see the module docs), and
/// the number of candidates left out (outside the penalty's region).
pub fn samples(
    inp: &TuneInput<'_>,
    count: usize,
    tolerance: f64,
    seed: u64,
) -> Result<(Vec<Reference>, usize), MpcError> {
    draw(inp, count, tolerance, seed, false)
}

/// [`samples`]; with `early`, the candidates are solved a quarter of
/// `count` at a time and the drawing stops once both halves are full: the
/// same samples for fewer Clarabel solves, but fewer candidates seen, so
/// the count left out is not comparable (the verification does not record
/// it).
fn draw(
    inp: &TuneInput<'_>,
    count: usize,
    tolerance: f64,
    seed: u64,
    early: bool,
) -> Result<(Vec<Reference>, usize), MpcError> {
    // the projected LQR input is the runtime's `apply` without a plan
    let lqr_tables = tables(
        inp.qp,
        1.0,
        Splitting {
            sigma: 1e-6,
            alpha: 1.6,
        },
        1,
    )?;
    let lqr = inp.runner(&lqr_tables)?;
    let (mut hard, mut easy) = (Vec::new(), Vec::new());
    let mut excluded = 0usize;
    let want_hard = count.div_ceil(2);
    let full = |h: usize, e: usize| early && h >= want_hard && e >= count - want_hard;
    'rounds: for round in 0..4u64 {
        let states = sample_states(inp.qp, inp.p, 2 * count, seed.wrapping_add(round));
        let chunk = if early { count.div_ceil(4) } else { 2 * count };
        for part in states.chunks(chunk.max(1)) {
            for mut r in references(inp, part)? {
                let beyond = !inp.qp.hard
                    && !inp.qp.state_h.is_empty()
                    && r.multiplier > inp.qp.penalty / super::PENALTY_MARGIN;
                if r.violation > VIOLATION_EPS || beyond {
                    excluded += 1;
                    continue;
                }
                let x: Vec<f64> = inp.x_trim.iter().zip(&r.dx).map(|(a, b)| a + b).collect();
                let clipped = lqr.apply(&x, inp.x_trim, &mut lqr.memory()).u0;
                if inf_dist(&clipped, &r.u0) > tolerance {
                    r.hard = true;
                    hard.push(r);
                } else {
                    easy.push(r);
                }
            }
            // the first halves of both kinds are what the full round
            // would select
            if full(hard.len(), easy.len()) {
                break 'rounds;
            }
        }
        if hard.len() >= want_hard && hard.len() + easy.len() >= count {
            break;
        }
    }
    let n_hard = hard
        .len()
        .min(want_hard.max(count.saturating_sub(easy.len())));
    let mut out: Vec<Reference> = hard.into_iter().take(n_hard).collect();
    out.extend(easy.into_iter().take(count - out.len().min(count)));
    out.truncate(count);
    Ok((out, excluded))
}

/// The largest state-row violation of the plan `c` (`N nu`, input units)
/// from `dx0` with the reference at the trim.
fn violation(qp: &BlockedQp, rows: &(Mat<f64>, Mat<f64>), b: &[f64], c: &[f64], dx: &[f64]) -> f64 {
    let (a, e) = rows;
    let mut worst: f64 = 0.0;
    for r in 0..qp.nr() {
        if qp.kind(r) != super::predict::RowKind::State {
            continue;
        }
        let v: f64 = (0..qp.nv()).map(|j| a[(r, j)] * c[j]).sum::<f64>()
            + (0..qp.nx).map(|j| e[(r, j)] * dx[j]).sum::<f64>();
        worst = worst.max(v - b[r]);
    }
    worst
}

/// Per sample, per iteration `k = 1..=kmax`: (first-input error, excess
/// state violation) of the cold-started ADMM.
type Curves = Vec<Vec<(f64, f64)>>;

/// [`Curves`] of one runner.
fn curves(inp: &TuneInput<'_>, run: &dyn AdmmRunner, refs: &[Reference], kmax: u32) -> Curves {
    let rows = inp.qp.rows();
    let b = inp.qp.bounds(inp.x_trim);
    let with_states = !inp.qp.state_h.is_empty();
    refs.par_iter()
        .map(|r| {
            let x: Vec<f64> = inp.x_trim.iter().zip(&r.dx).map(|(a, b)| a + b).collect();
            let mut mem = run.memory();
            let mut e = vec![(f64::INFINITY, f64::INFINITY); kmax as usize];
            let mut obs = |k: u32, u: &[f64], plan: &[f64]| {
                let err = inf_dist(u, &r.u0);
                let excess = if with_states {
                    (violation(inp.qp, &rows, &b, plan, &r.dx) - r.violation).max(0.0)
                } else {
                    0.0
                };
                if let Some(slot) = e.get_mut(k as usize - 1) {
                    let fin = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
                    *slot = (fin(err), fin(excess));
                }
            };
            run.run(&x, inp.x_trim, &mut mem, Some(&mut obs));
            e
        })
        .collect()
}

fn worst(c: &[Vec<(f64, f64)>], k: u32) -> (f64, f64) {
    c.iter()
        .map(|e| e[k as usize - 1])
        .fold((0.0, 0.0), |(a, b), (x, y)| {
            (f64::max(a, x), f64::max(b, y))
        })
}

/// The rows and bounds a complete solve is checked against.
struct Check<'a> {
    inp: &'a TuneInput<'a>,
    rows: (Mat<f64>, Mat<f64>),
    b: Vec<f64>,
}

impl<'a> Check<'a> {
    fn new(inp: &'a TuneInput<'a>) -> Self {
        Self {
            inp,
            rows: inp.qp.rows(),
            b: inp.qp.bounds(inp.x_trim),
        }
    }

    /// The first-input error and the excess state violation (infinite
    /// where not finite) of one complete solve from sample `r`.
    fn errors(&self, run: &dyn AdmmRunner, r: &Reference) -> (f64, f64) {
        let inp = self.inp;
        let x: Vec<f64> = inp.x_trim.iter().zip(&r.dx).map(|(a, b)| a + b).collect();
        let a = run.run(&x, inp.x_trim, &mut run.memory(), None);
        let err = inf_dist(&a.u0, &r.u0);
        let excess = if inp.qp.state_h.is_empty() {
            0.0
        } else {
            let plan: Vec<f64> = a.plan.concat();
            (violation(inp.qp, &self.rows, &self.b, &plan, &r.dx) - r.violation).max(0.0)
        };
        let fin = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
        (fin(err), fin(excess))
    }
}

/// [`Curves`] with the complete solves of `kmax` iterations only (the
/// entries before are infinite): what a given count is checked on.
fn finals(inp: &TuneInput<'_>, run: &dyn AdmmRunner, refs: &[Reference], kmax: u32) -> Curves {
    let check = Check::new(inp);
    refs.par_iter()
        .map(|r| {
            let mut e = vec![(f64::INFINITY, f64::INFINITY); kmax as usize];
            if let Some(last) = e.last_mut() {
                *last = check.errors(run, r);
            }
            e
        })
        .collect()
}

/// Per sample of `refs`, the first-input error and the excess state
/// violation of the complete solve over the tables `t` (for the scheduled
/// MPC's joint choice of `rho` and the count, `super::joint`).
pub(crate) fn errors_at(
    inp: &TuneInput<'_>,
    t: &AdmmTables,
    refs: &[Reference],
) -> Result<Vec<(f64, f64)>, MpcError> {
    let run = inp.runner(t)?;
    Ok(finals(inp, run.as_ref(), refs, t.iterations.max(1))
        .into_iter()
        .map(|e| e.last().copied().unwrap_or((f64::INFINITY, f64::INFINITY)))
        .collect())
}

/// Whether every sample of `refs` is within `(tolerance, state_tolerance)`
/// after the complete solve over `t`; stops at the first that is not.
pub(crate) fn all_within(
    inp: &TuneInput<'_>,
    t: &AdmmTables,
    refs: &[Reference],
    (tolerance, state_tolerance): (f64, f64),
) -> Result<bool, MpcError> {
    let run = inp.runner(t)?;
    let check = Check::new(inp);
    Ok(refs.par_iter().all(|r| {
        let (err, excess) = check.errors(run.as_ref(), r);
        err <= tolerance && excess <= state_tolerance
    }))
}

/// The worst first-input error and excess state violation of complete
/// solves (iterations and polish) over `refs`.
fn final_errors(inp: &TuneInput<'_>, run: &dyn AdmmRunner, refs: &[Reference]) -> (f64, f64) {
    let check = Check::new(inp);
    refs.par_iter()
        .map(|r| check.errors(run, r))
        .reduce(|| (0.0, 0.0), |a, b| (a.0.max(b.0), a.1.max(b.1)))
}

/// The smallest `k` from which both worst cases stay within the limits.
fn settles(c: &[Vec<(f64, f64)>], kmax: u32, limit: (f64, f64)) -> Option<u32> {
    let mut best = None;
    for k in (1..=kmax).rev() {
        let (e, s) = worst(c, k);
        if e <= limit.0 && s <= limit.1 {
            best = Some(k);
        } else {
            break;
        }
    }
    best
}

/// The state tolerance a spec gets by default: 1 % of the smallest
/// positive slack of a state row at the trim (normalized rows, SI).
pub fn default_state_tolerance(qp: &BlockedQp) -> f64 {
    let s = qp
        .state_slack
        .iter()
        .copied()
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    if s.is_finite() {
        1e-2 * s
    } else {
        1e-3
    }
}

/// The share of an input's range that the default tolerance is.
pub const TOLERANCE_SHARE: f64 = 1e-3;

/// The first-input tolerance a spec gets by default: [`TOLERANCE_SHARE`]
/// of the narrowest range an input has over the polytope `G u <= h` (its
/// extent along that input's axis, by a linear program; RoboFly: 0.25 V,
/// of `A`'s 250 V), rounded to three significant digits. Inputs the limits
/// leave unbounded on a side are skipped; when every input is, the share
/// of the largest `|h_i| / max_j |G_ij|` (`1e-3` when all `h` vanish).
pub fn default_tolerance(limits: Limits<'_>) -> f64 {
    let nu = limits.g.ncols();
    let width = (0..nu)
        .filter_map(|j| {
            let hi = extent(limits, j, 1.0)?;
            let lo = -extent(limits, j, -1.0)?;
            (hi - lo > 0.0).then_some(hi - lo)
        })
        .fold(f64::INFINITY, f64::min);
    let scale = if width.is_finite() {
        width
    } else {
        (0..limits.h.len())
            .filter_map(|i| {
                let gmax = (0..nu).fold(0.0f64, |a, j| a.max(limits.g[(i, j)].abs()));
                (gmax > 0.0).then(|| limits.h[i].abs() / gmax)
            })
            .fold(0.0f64, f64::max)
    };
    if scale > 0.0 && scale.is_finite() {
        significant(TOLERANCE_SHARE * scale, 3)
    } else {
        TOLERANCE_SHARE
    }
}

/// `v > 0` rounded to `digits` significant digits, through Rust's exact
/// decimal formatting (correctly rounded, no `log10` or `powi` from the
/// platform's libm: the same bits on every machine).
fn significant(v: f64, digits: usize) -> f64 {
    format!("{:.*e}", digits.saturating_sub(1), v)
        .parse()
        .unwrap_or(v)
}

/// `max sign u_j` over `G u <= h` (Clarabel, as a linear program); `None`
/// when unbounded or not solved.
fn extent(limits: Limits<'_>, j: usize, sign: f64) -> Option<f64> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    };
    let (nc, nu) = (limits.h.len(), limits.g.ncols());
    if nc == 0 || !limits.h.iter().all(|v| v.is_finite()) {
        return None;
    }
    let p = CscMatrix::new(nu, nu, vec![0; nu + 1], Vec::new(), Vec::new());
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for c in 0..nu {
        for r in 0..nc {
            let v = limits.g[(r, c)];
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(nc, nu, colptr, rowval, nzval);
    let q: Vec<f64> = (0..nu).map(|c| if c == j { -sign } else { 0.0 }).collect();
    let settings = DefaultSettingsBuilder::<f64>::default()
        .verbose(false)
        .max_threads(1)
        .build()
        .ok()?;
    let cones = [SupportedConeT::NonnegativeConeT(nc)];
    let mut solver = DefaultSolver::new(&p, &q, &a, limits.h, &cones, settings).ok()?;
    solver.solve();
    let s = &solver.solution;
    let v = sign * s.x.get(j).copied()?;
    (s.status == SolverStatus::Solved && v.is_finite()).then_some(v)
}

/// Rejects settings the tuning cannot work with (the spec parser's ranges;
/// `rho`, `sigma` and `alpha` are checked with the tables).
fn check(cfg: &AdmmConfig) -> Result<(), MpcError> {
    let positive = |v: Option<f64>| v.is_none_or(|x| x.is_finite() && x > 0.0);
    let problem = if cfg.samples < 10 {
        Some(format!("samples = {}: need at least 10", cfg.samples))
    } else if cfg.max_iterations == 0 || cfg.iterations == Some(0) {
        Some("iterations and max_iterations must be at least 1".into())
    } else if !positive(cfg.tolerance) || !positive(cfg.state_tolerance) {
        Some(format!(
            "tolerance = {:?}, state_tolerance = {:?}: need finite values > 0",
            cfg.tolerance, cfg.state_tolerance
        ))
    } else {
        None
    };
    problem.map_or(Ok(()), |p| Err(MpcError::Settings(p)))
}

/// Verification on an independent sample set, [`VERIFY`] times as large
/// as the tuning's: the polish makes the error discrete (a right guess of
/// the active set is exact, a wrong one may be volts off), and a
/// sample-based worst case sees rare wrong guesses only with many samples.
/// From `k`, the count doubles (up to `kmax`) while a verified state is
/// beyond the tolerances; the count that passes gets half again as margin
/// (the verification estimates a discrete tail from a finite sample;
/// measured on the shipped envelope: 44 iterations verified on 800 states
/// still left 1 of 1000 fresh ones 0.42 V off; 50 and 80 left none), and
/// every count from the verified one to the final one must pass too (the
/// polish's outcome is not monotone in the count: a state polished right
/// after 60 iterations may not be after 90, when the ADMM holds one row
/// too many at its bound). `Ok(final count)` when one passes, else the
/// worst errors found.
fn verified(
    inp: &TuneInput<'_>,
    verify: &[Reference],
    (rho, split): (f64, Splitting),
    k: u32,
    kmax: u32,
    (tolerance, state_tolerance): (f64, f64),
) -> Result<Result<u32, (f64, f64)>, MpcError> {
    let ok = |(e, s): (f64, f64)| e <= tolerance && s <= state_tolerance;
    let mut k = k;
    loop {
        let t = inp.tables(rho, split, k)?;
        let at_k = final_errors(inp, inp.runner(&t)?.as_ref(), verify);
        let mut found = at_k;
        if ok(at_k) {
            let last = (k + k.div_ceil(2)).min(kmax);
            let t = inp.tables(rho, split, last)?;
            let c = curves(inp, inp.runner(&t)?.as_ref(), verify, last);
            let window = (k..=last)
                .map(|j| worst(&c, j))
                .fold((0.0, 0.0), |a, b| (f64::max(a.0, b.0), f64::max(a.1, b.1)));
            if ok(window) {
                return Ok(Ok(last));
            }
            found = window;
        }
        if k >= kmax {
            return Ok(Err(found));
        }
        k = (2 * k).min(kmax);
    }
}

/// Chooses (or checks) `rho` and the iteration count per `cfg`, and returns
/// the tables and what was achieved.
pub fn tune(inp: &TuneInput<'_>, cfg: &AdmmConfig) -> Result<(AdmmTables, Tuning), MpcError> {
    check(cfg)?;
    let split = Splitting {
        sigma: cfg.sigma,
        alpha: cfg.alpha,
    };
    let state_tolerance = cfg
        .state_tolerance
        .unwrap_or_else(|| default_state_tolerance(inp.qp));
    let tolerance = cfg
        .tolerance
        .unwrap_or_else(|| default_tolerance(inp.limits));
    let (refs, excluded) = samples(inp, cfg.samples, tolerance, TUNING_SEED)?;
    if refs.is_empty() {
        return Err(MpcError::Tuning(format!(
            "all {excluded} sampled states were left out: from none of them does a plan \
             hold the state limits within the penalty's region (see tune's docs)"
        )));
    }
    let kmax = cfg.iterations.unwrap_or(cfg.max_iterations);
    let rhos: Vec<f64> = match cfg.rho {
        Some(r) => vec![r],
        None => RHO_GRID.to_vec(),
    };
    let limit = (tolerance / MARGIN, state_tolerance / MARGIN);
    let evaluate = |rho: f64, refs: &[Reference]| -> Result<Curves, MpcError> {
        let t = inp.tables(rho, split, kmax)?;
        let run = inp.runner(&t)?;
        Ok(if cfg.iterations.is_some() {
            // a given count is read at that count only: the complete
            // solves, without the per-iteration polish of the curves
            finals(inp, run.as_ref(), refs, kmax)
        } else {
            curves(inp, run.as_ref(), refs, kmax)
        })
    };
    let rank = |c: &[Vec<(f64, f64)>]| -> (u32, f64) {
        let k = match cfg.iterations {
            Some(k) => Some(k),
            None => settles(c, kmax, limit),
        };
        match k {
            Some(k) => (k, worst(c, k).0),
            None => (u32::MAX, worst(c, kmax).0),
        }
    };
    // screening on a subset, then the finalists on all samples
    let screen = &refs[..refs.len().min(SCREEN)];
    let mut screened: Vec<(u32, f64, f64)> = rhos
        .iter()
        .map(|&rho| {
            evaluate(rho, screen)
                .map(|c| rank(&c))
                .map(|(k, w)| (k, w, rho))
        })
        .collect::<Result<_, _>>()?;
    screened.sort_by(|a, b| {
        (a.0, a.1, a.2)
            .partial_cmp(&(b.0, b.1, b.2))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    // Then every `rho` on all samples in the screening's order, each that
    // settles there below the best count so far verified on an
    // independent set, until the next one's screen count reaches the
    // best: a screen's count is a lower bound of the full set's (a subset
    // settles no later), so no later `rho` can need fewer iterations, and
    // the choice is the minimum over the grid. (A screen of a few samples
    // misses rare states where a `rho` needs many iterations: with the
    // polish's bounded dual steps 13 of the 19 settle after one iteration
    // on the envelope's screen, and none does on all samples.)
    let mut verify: Option<Vec<Reference>> = None;
    let mut unsettled: Option<(f64, f64, f64)> = None;
    let mut unverified: Option<(f64, f64, f64, usize)> = None;
    let mut chosen: Option<(u32, f64, Curves)> = None;
    for &(screen_k, _, rho) in &screened {
        if chosen
            .as_ref()
            .is_some_and(|(best, _, _)| screen_k >= *best)
        {
            break;
        }
        let c = evaluate(rho, &refs)?;
        let k = match rank(&c) {
            (u32::MAX, e) => {
                if unsettled.is_none_or(|b| e < b.0) {
                    unsettled = Some((e, worst(&c, kmax).1, rho));
                }
                continue;
            }
            (k, _) => k,
        };
        if cfg.iterations.is_some() {
            chosen = Some((k, rho, c));
            break;
        }
        if chosen.as_ref().is_some_and(|(best, _, _)| k >= *best) {
            continue;
        }
        let v = match verify.take() {
            Some(v) => v,
            None => {
                draw(
                    inp,
                    VERIFY * cfg.samples,
                    tolerance,
                    TUNING_SEED ^ 0x7665_7269_6679,
                    true,
                )?
                .0
            }
        };
        let outcome = verified(inp, &v, (rho, split), k, kmax, (tolerance, state_tolerance))?;
        let n = v.len();
        verify = Some(v);
        match outcome {
            Ok(k) => {
                if chosen.as_ref().is_none_or(|(best, _, _)| k < *best) {
                    chosen = Some((k, rho, c));
                }
            }
            Err((e, s)) => {
                if unverified.is_none_or(|b| e < b.0) {
                    unverified = Some((e, s, rho, n));
                }
            }
        }
    }
    let Some((k, rho, c)) = chosen else {
        return Err(match (unverified, unsettled) {
            (Some((e, s, rho, n)), _) => MpcError::Tuning(format!(
                "the ADMM meets the tolerances on the {} tuning samples but not on {n} independent \
                 ones within max_iterations = {kmax} (best: rho = {rho}, worst first-input error \
                 {e:.3e}, excess state violation {s:.3e}); raise mpc.admm.max_iterations or the \
                 tolerances",
                refs.len()
            )),
            (None, Some((e, s, rho))) => MpcError::Tuning(format!(
                "the ADMM does not reach the tolerances (first input {tolerance}, state rows \
                 {state_tolerance:.3e}, with margin {MARGIN}) within max_iterations = {kmax} at \
                 any rho; closest at rho = {rho}, worst errors {e:.3e} and {s:.3e}; raise \
                 mpc.admm.max_iterations or the tolerances"
            )),
            (None, None) => MpcError::Settings("no rho candidate".into()),
        });
    };
    // the finalist's curves run to max_iterations: read them at the count
    let (worst_error, worst_state_excess) = worst(&c, k);
    if cfg.iterations.is_some() && (worst_error > tolerance || worst_state_excess > state_tolerance)
    {
        return Err(MpcError::Tuning(format!(
            "with iterations = {k} the ADMM's worst first-input error is {worst_error:.3e} and \
             its worst excess state violation {worst_state_excess:.3e} (rho = {rho}), above the \
             tolerances {} and {state_tolerance:.3e}; raise mpc.admm.iterations or use \"auto\"",
            tolerance
        )));
    }
    let mut errs: Vec<f64> = c.iter().map(|e| e[k as usize - 1].0).collect();
    errs.sort_by(f64::total_cmp);
    let lqr_share = |f: &dyn Fn(&Reference) -> bool| refs.iter().filter(|r| f(r)).count();
    let hard = lqr_share(&|r| r.hard);
    let mut t = inp.tables(rho, split, k)?;
    t.infeasibility = if inp.qp.hard {
        // the state tolerance in the scaled rows' units (the largest row
        // scale of a state row), with margin: a plan beyond it is not a
        // converging feasible one
        let e = (0..inp.qp.nr())
            .filter(|&r| inp.qp.kind(r) == super::predict::RowKind::State)
            .fold(0.0f64, |m, r| m.max(t.row_scale[r]));
        MARGIN * e * state_tolerance.max(worst_state_excess)
    } else {
        0.0
    };
    let tuning = Tuning {
        rho,
        iterations: k,
        auto_rho: cfg.rho.is_none(),
        auto_iterations: cfg.iterations.is_none(),
        tolerance,
        state_tolerance,
        worst_error,
        median_error: errs[errs.len() / 2],
        worst_state_excess,
        samples: refs.len(),
        active: lqr_share(&|r| r.active),
        state_active: lqr_share(&|r| r.state_active),
        hard,
        excluded,
    };
    Ok((t, tuning))
}
