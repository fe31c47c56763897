//! The `[mpc]` section of a spec.
//!
//! ```toml
//! [mpc]
//! horizon = 10                        # stages N (1 to 100) of one control tick,
//! # blocks = [4, 4, 8, 16, 32, 64]    # or: ticks per stage (move blocks)
//! # every = 4                         # ticks between solves (default blocks[0])
//! point = { u = 0.0, theta = 0.0 }    # operating point, in the axes' units;
//!                                     # default: the grid's centre node
//! # Q = { diag = [...] }              # default: [weights] (same syntax and units)
//! # R = { diag = [...] }
//!
//! [mpc.schedule]                     # optional: the MPC on a sub-grid, interpolated
//! nodes = { theta = [-22.5, 0.0, 22.5] } # per axis, breakpoints of the schedule's
//!                                     # (its unit); an axis not named: all of them
//! tolerance = 5.0                     # worst first-input error at the cell midpoints
//!                                     # against their own QP (SI input units);
//!                                     # default 2 % of the narrowest input range
//!
//! [mpc.admm]
//! rho = "auto"                        # or a number > 0 (scaled coordinates)
//! iterations = "auto"                 # or a count >= 1
//! tolerance = 0.05                    # auto target on the first input, SI input
//!                                     # units, infinity norm; default: 0.1 % of
//!                                     # the narrowest input range (see
//!                                     # `AdmmConfig::tolerance`)
//! samples = 200                       # sampled initial states for auto
//! max_iterations = 200                # largest count auto may choose
//! state_tolerance = 0.005             # auto target on the plan's excess
//!                                     # state-row violation over Clarabel's
//!                                     # (normalized rows, SI); default: 1 % of
//!                                     # the smallest state-row slack at the trim
//! alpha = 1.6                         # relaxation, in (0, 2)
//! sigma = 1e-6                        # proximal weight, > 0
//! ```

use super::ctx::Ctx;
use super::raw::RawMpc;
use super::state_limits::StateLimits;
use super::Spec;
use super::SpecError;
use crate::spec::ModelSpec;
use faer::Mat;
use toml::Spanned;

/// Largest horizon accepted (the condensed Hessian grows as `(N nu)^2`).
pub const MAX_HORIZON: usize = 100;

/// Largest block accepted, in control ticks.
pub const MAX_BLOCK: i64 = 100_000;

/// The `[mpc]` section, validated, SI units.
#[derive(Debug, Clone)]
pub struct MpcConfig {
    /// Horizon `N`: the number of move blocks (stages).
    pub horizon: usize,
    /// Control ticks per block (`N` entries, each `>= 1`): the correction to
    /// the LQR is held over a block (see `crate::design::mpc`).
    pub blocks: Vec<usize>,
    /// Control ticks between solves, `1 ..= blocks[0]` (default
    /// `blocks[0]`); the ticks in between apply the LQR plus the first
    /// block's correction.
    pub every: usize,
    /// Limits on the predicted states, if any.
    pub state_limits: Option<StateLimits>,
    /// Scheduling values of the operating point, one per axis, SI.
    pub point: Vec<f64>,
    /// The grid node at the operating point, if it is one (flat index, last
    /// axis fastest).
    pub node: Option<usize>,
    /// Stage state weight, SI.
    pub q: Mat<f64>,
    /// Stage input weight, SI.
    pub r: Mat<f64>,
    /// ADMM settings.
    pub admm: AdmmConfig,
    /// `[mpc.schedule]`: the MPC designed at the nodes of a sub-grid and
    /// interpolated; `None`: at [`MpcConfig::point`] only.
    pub schedule: Option<MpcSchedule>,
}

/// `[mpc.schedule]`, validated: the MPC grid, a sub-grid of the schedule's.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcSchedule {
    /// Per axis, the indices of the schedule's breakpoints that are MPC
    /// nodes (strictly increasing, at least one).
    pub nodes: Vec<Vec<usize>>,
    /// The largest first-input error at the cell midpoints against their
    /// own QP (SI input units); `None`: [`MpcSchedule::DEFAULT_SHARE`] of the narrowest input range.
    pub tolerance: Option<f64>,
    /// Where the section is, for messages (`file:line`).
    pub at: String,
}

impl MpcSchedule {
    /// The default midpoint tolerance: 2 % of the narrowest input range
    /// (5 V for RoboFly's 250 V), twenty times the ADMM's default (see
    /// `crate::design::mpc::schedule`).
    pub const DEFAULT_SHARE: f64 = 2e-2;
}

/// `[mpc.admm]`, validated: the settings of the target's ADMM and of its
/// offline tuning. [`AdmmConfig::default`] holds the defaults of every key
/// (the spec parser takes them from there).
#[derive(Debug, Clone, PartialEq)]
pub struct AdmmConfig {
    /// `None` (default): chosen by the generator from
    /// `crate::design::mpc::tune::RHO_GRID`.
    pub rho: Option<f64>,
    /// `None` (default): chosen by the generator.
    pub iterations: Option<u32>,
    /// Relaxation in `(0, 2)`; default [`AdmmConfig::ALPHA`].
    pub alpha: f64,
    /// The proximal weight `sigma > 0`; default [`AdmmConfig::SIGMA`].
    pub sigma: f64,
    /// Target of the plan's excess state-row violation for `auto`
    /// (normalized rows, SI); `None` (default): 1 % of the smallest
    /// state-row slack at the trim
    /// (`crate::design::mpc::tune::default_state_tolerance`).
    pub state_tolerance: Option<f64>,
    /// Target error of the first input for `auto` (SI input units, infinity
    /// norm); `None` (default): 0.1 % of the narrowest range an input has
    /// over the input limits (`crate::design::mpc::tune::default_tolerance`;
    /// 0.25 V for RoboFly's 250 V). One number holds all inputs: with
    /// inputs of very different ranges, give it explicitly.
    pub tolerance: Option<f64>,
    /// Number of sampled initial states for `auto` and for the recorded
    /// errors; default [`AdmmConfig::SAMPLES`].
    pub samples: usize,
    /// Largest iteration count `auto` may choose; default
    /// [`AdmmConfig::MAX_ITERATIONS`].
    pub max_iterations: u32,
}

impl AdmmConfig {
    /// Default relaxation `alpha` (OSQP's).
    pub const ALPHA: f64 = 1.6;
    /// Default proximal weight `sigma` (OSQP's).
    pub const SIGMA: f64 = 1e-6;
    /// Default number of tuning samples.
    pub const SAMPLES: usize = 200;
    /// Default largest iteration count `auto` may choose. With 100, 4 of
    /// the 30 random systems of `codegen/tests/mpc_generality.rs` were
    /// refused, three of them for want of iterations; with 200, one.
    pub const MAX_ITERATIONS: u32 = 200;
}

impl Default for AdmmConfig {
    /// `rho` and the iteration count chosen by the tuning, OSQP's `alpha`
    /// and `sigma`, tolerances relative to the limits (see the fields), 200
    /// samples, at most 200 iterations.
    fn default() -> Self {
        Self {
            rho: None,
            iterations: None,
            alpha: Self::ALPHA,
            sigma: Self::SIGMA,
            state_tolerance: None,
            tolerance: None,
            samples: Self::SAMPLES,
            max_iterations: Self::MAX_ITERATIONS,
        }
    }
}

fn positive_int(
    cx: &Ctx<'_>,
    what: &str,
    v: &Spanned<i64>,
    lo: i64,
    hi: i64,
) -> Result<i64, SpecError> {
    let n = *v.get_ref();
    if (lo..=hi).contains(&n) {
        Ok(n)
    } else {
        Err(cx.err(v.span(), format!("{what} = {n}: must be {lo} to {hi}")))
    }
}

/// `"auto"` or a value accepted by `parse`.
fn auto_or<T>(
    cx: &Ctx<'_>,
    what: &str,
    v: Option<&Spanned<toml::Value>>,
    parse: impl Fn(&toml::Value) -> Option<T>,
    expected: &str,
) -> Result<Option<T>, SpecError> {
    match v {
        None => Ok(None),
        Some(s) => match s.get_ref() {
            toml::Value::String(a) if a == "auto" => Ok(None),
            other => parse(other).map(Some).ok_or_else(|| {
                cx.err(s.span(), format!("{what}: expected \"auto\" or {expected}"))
            }),
        },
    }
}

pub(super) fn resolve(
    cx: &Ctx<'_>,
    raw: &Spanned<RawMpc>,
    spec: &Spec,
    fx: &[f64],
    fu: &[f64],
) -> Result<MpcConfig, SpecError> {
    let m = raw.get_ref();
    let blocks: Vec<usize> = match (&m.horizon, &m.blocks) {
        (Some(_), Some(b)) => {
            return Err(cx.err(
                b.span(),
                "mpc: give either horizon (N blocks of one tick) or blocks, not both",
            ))
        }
        (None, None) => {
            return Err(cx.err(
                raw.span(),
                "[mpc] needs horizon = N (stages of one control tick) or blocks = [...]",
            ))
        }
        (Some(h), None) => {
            let n = positive_int(cx, "mpc.horizon", h, 1, MAX_HORIZON as i64)? as usize;
            vec![1; n]
        }
        (None, Some(b)) => {
            let v = b.get_ref();
            if v.is_empty() || v.len() > MAX_HORIZON {
                return Err(cx.err(
                    b.span(),
                    format!(
                        "mpc.blocks has {} entries: must be 1 to {MAX_HORIZON}",
                        v.len()
                    ),
                ));
            }
            if let Some((i, t)) = v
                .iter()
                .enumerate()
                .find(|(_, t)| !(1..=MAX_BLOCK).contains(*t))
            {
                return Err(cx.err(
                    b.span(),
                    format!("mpc.blocks[{i}] = {t}: must be 1 to {MAX_BLOCK} control ticks"),
                ));
            }
            v.iter().map(|t| *t as usize).collect()
        }
    };
    let horizon = blocks.len();
    let every = match &m.every {
        None => blocks[0],
        Some(e) => positive_int(cx, "mpc.every", e, 1, blocks[0] as i64)? as usize,
    };
    let state_limits = match &m.state_limits {
        None => None,
        Some(l) => Some(super::state_limits::resolve(
            cx,
            l,
            &spec.states,
            &spec.state_units,
        )?),
    };
    if spec.rate_hz.is_none() {
        return Err(cx.err(
            raw.span(),
            "[mpc] needs a discrete-time design: set rate to the controller rate in Hz",
        ));
    }
    if spec.constraints.h.is_empty() {
        return Err(cx.err(
            raw.span(),
            "[mpc] needs input constraints ([constraints]); without them the MPC is the LQR",
        ));
    }

    // Operating point: every axis, in its written unit, inside the grid.
    let (point, node) = match &m.point {
        None => {
            let idx: Vec<usize> = spec
                .axes
                .iter()
                .map(|a| (a.breakpoints.len() - 1) / 2)
                .collect();
            let values = spec
                .axes
                .iter()
                .zip(&idx)
                .map(|(a, &i)| a.breakpoints[i])
                .collect();
            (values, Some(flat_index(spec, &idx)))
        }
        Some(p) => {
            let given = p.get_ref();
            if let Some(k) = given
                .keys()
                .find(|k| !spec.axes.iter().any(|a| &a.variable == *k))
            {
                let names: Vec<&str> = spec.axes.iter().map(|a| a.variable.as_str()).collect();
                return Err(cx.err(
                    p.span(),
                    format!(
                        "mpc.point: '{k}' is not a scheduling variable (axes: {})",
                        names.join(", ")
                    ),
                ));
            }
            let mut values = Vec::new();
            let mut idx = Vec::new();
            for a in &spec.axes {
                let Some(v) = given.get(&a.variable) else {
                    return Err(cx.err(
                        p.span(),
                        format!("mpc.point: missing a value for axis '{}'", a.variable),
                    ));
                };
                let written = *v.get_ref();
                let si = written * a.factor;
                let (lo, hi) = (a.breakpoints[0], a.breakpoints[a.breakpoints.len() - 1]);
                if !si.is_finite() || si < lo - 1e-12 * lo.abs() || si > hi + 1e-12 * hi.abs() {
                    return Err(cx.err(
                        v.span(),
                        format!(
                            "mpc.point.{} = {written} is outside the grid [{}, {}] {}",
                            a.variable,
                            lo / a.factor,
                            hi / a.factor,
                            a.unit
                        ),
                    ));
                }
                let tol = 1e-12 * (1.0 + si.abs());
                idx.push(a.breakpoints.iter().position(|b| (b - si).abs() <= tol));
                values.push(si);
            }
            let node: Option<Vec<usize>> = idx.into_iter().collect();
            if node.is_none() && matches!(spec.model, ModelSpec::Linear(_)) {
                return Err(cx.err(
                    p.span(),
                    "mpc.point must be a grid node for a linear model (its matrices are given only there)",
                ));
            }
            // At a node, use the breakpoints themselves (bit-equal to the grid).
            if let Some(ix) = &node {
                for ((v, a), &i) in values.iter_mut().zip(&spec.axes).zip(ix) {
                    *v = a.breakpoints[i];
                }
            }
            (values, node.map(|ix| flat_index(spec, &ix)))
        }
    };

    let schedule = match &m.schedule {
        None => None,
        Some(sc) => Some(schedule(cx, sc, spec, m)?),
    };
    // a scheduled MPC's operating point (its single-point variant): the
    // centre node of its grid
    let (point, node) = match &schedule {
        None => (point, node),
        Some(sc) => {
            let idx: Vec<usize> = sc.nodes.iter().map(|n| n[(n.len() - 1) / 2]).collect();
            let values = spec
                .axes
                .iter()
                .zip(&idx)
                .map(|(a, &i)| a.breakpoints[i])
                .collect();
            (values, Some(flat_index(spec, &idx)))
        }
    };

    let q = match &m.q {
        Some(v) => cx.weight("mpc.Q", v, fx)?,
        None => spec.q.clone(),
    };
    let r = match &m.r {
        Some(v) => cx.weight("mpc.R", v, fu)?,
        None => spec.r.clone(),
    };

    let defaults = AdmmConfig::default();
    let a = m.admm.as_ref();
    let rho = auto_or(
        cx,
        "mpc.admm.rho",
        a.and_then(|a| a.rho.as_ref()),
        |v| {
            v.as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .filter(|x| x.is_finite() && *x > 0.0)
        },
        "a positive number",
    )?;
    let iterations = auto_or(
        cx,
        "mpc.admm.iterations",
        a.and_then(|a| a.iterations.as_ref()),
        |v| {
            v.as_integer()
                .filter(|i| (1..=100_000).contains(i))
                .map(|i| i as u32)
        },
        "an integer from 1 to 100000",
    )?;
    let float = |v: Option<&Spanned<f64>>,
                 what: &str,
                 default: f64,
                 ok: &dyn Fn(f64) -> bool,
                 expected: &str|
     -> Result<f64, SpecError> {
        match v {
            None => Ok(default),
            Some(s) if ok(*s.get_ref()) => Ok(*s.get_ref()),
            Some(s) => Err(cx.err(
                s.span(),
                format!("{what} = {}: must be {expected}", s.get_ref()),
            )),
        }
    };
    let alpha = float(
        a.and_then(|a| a.alpha.as_ref()),
        "mpc.admm.alpha",
        defaults.alpha,
        &|x| x > 0.0 && x < 2.0,
        "in (0, 2)",
    )?;
    let sigma = float(
        a.and_then(|a| a.sigma.as_ref()),
        "mpc.admm.sigma",
        defaults.sigma,
        &|x| x.is_finite() && x > 0.0,
        "> 0",
    )?;
    let state_tolerance = match a.and_then(|a| a.state_tolerance.as_ref()) {
        None => defaults.state_tolerance,
        Some(s) => Some(float(
            Some(s),
            "mpc.admm.state_tolerance",
            0.0,
            &|x| x.is_finite() && x > 0.0,
            "> 0",
        )?),
    };
    let tolerance = match a.and_then(|a| a.tolerance.as_ref()) {
        None => defaults.tolerance,
        Some(s) => Some(float(
            Some(s),
            "mpc.admm.tolerance",
            0.0,
            &|x| x.is_finite() && x > 0.0,
            "> 0",
        )?),
    };
    let samples = match a.and_then(|a| a.samples.as_ref()) {
        None => defaults.samples,
        Some(s) => positive_int(cx, "mpc.admm.samples", s, 10, 100_000)? as usize,
    };
    let max_iterations = match a.and_then(|a| a.max_iterations.as_ref()) {
        None => defaults.max_iterations,
        Some(s) => positive_int(cx, "mpc.admm.max_iterations", s, 1, 100_000)? as u32,
    };
    Ok(MpcConfig {
        horizon,
        blocks,
        every,
        state_limits,
        point,
        node,
        q,
        r,
        admm: AdmmConfig {
            rho,
            iterations,
            alpha,
            sigma,
            state_tolerance,
            tolerance,
            samples,
            max_iterations,
        },
        schedule,
    })
}

/// `[mpc.schedule]`: every named axis's values must be breakpoints of it.
fn schedule(
    cx: &Ctx<'_>,
    sc: &Spanned<super::raw::RawMpcSchedule>,
    spec: &Spec,
    m: &RawMpc,
) -> Result<MpcSchedule, SpecError> {
    let raw = sc.get_ref();
    if let Some(p) = &m.point {
        return Err(cx.err(
            p.span(),
            "mpc.point and [mpc.schedule] exclude each other: a scheduled MPC's point is the \
             scheduling variable's",
        ));
    }
    for (w, name) in [(&m.q, "Q"), (&m.r, "R")] {
        if let Some(v) = w {
            return Err(cx.err(
                v.span(),
                format!(
                    "mpc.{name} with [mpc.schedule]: a scheduled MPC corrects the schedule's \
                     LQR, so it uses [weights]; remove mpc.{name}"
                ),
            ));
        }
    }
    let mut nodes: Vec<Vec<usize>> = spec
        .axes
        .iter()
        .map(|a| (0..a.breakpoints.len()).collect())
        .collect();
    if let Some(given) = &raw.nodes {
        if let Some(k) = given
            .get_ref()
            .keys()
            .find(|k| !spec.axes.iter().any(|a| &a.variable == *k))
        {
            let names: Vec<&str> = spec.axes.iter().map(|a| a.variable.as_str()).collect();
            return Err(cx.err(
                given.span(),
                format!(
                    "mpc.schedule.nodes: '{k}' is not a scheduling variable (axes: {})",
                    names.join(", ")
                ),
            ));
        }
        for (a, out) in spec.axes.iter().zip(nodes.iter_mut()) {
            let Some(v) = given.get_ref().get(&a.variable) else {
                continue;
            };
            let mut idx = Vec::new();
            for w in v.get_ref() {
                let si = w * a.factor;
                let tol = 1e-9 * (1.0 + si.abs());
                let Some(i) = a.breakpoints.iter().position(|b| (b - si).abs() <= tol) else {
                    return Err(cx.err(
                        v.span(),
                        format!(
                            "mpc.schedule.nodes.{} = {w} {} is not a breakpoint of axis '{}'",
                            a.variable, a.unit, a.variable
                        ),
                    ));
                };
                if idx.last().is_some_and(|l| *l >= i) {
                    return Err(cx.err(
                        v.span(),
                        format!(
                            "mpc.schedule.nodes.{}: the values must be strictly increasing",
                            a.variable
                        ),
                    ));
                }
                idx.push(i);
            }
            if idx.is_empty() {
                return Err(cx.err(
                    v.span(),
                    format!(
                        "mpc.schedule.nodes.{}: give at least one breakpoint",
                        a.variable
                    ),
                ));
            }
            *out = idx;
        }
    }
    let tolerance = match &raw.tolerance {
        None => None,
        Some(t) if t.get_ref().is_finite() && *t.get_ref() > 0.0 => Some(*t.get_ref()),
        Some(t) => {
            return Err(cx.err(
                t.span(),
                format!("mpc.schedule.tolerance = {}: must be > 0", t.get_ref()),
            ))
        }
    };
    Ok(MpcSchedule {
        nodes,
        tolerance,
        at: cx.location(sc.span()),
    })
}

fn flat_index(spec: &Spec, idx: &[usize]) -> usize {
    spec.axes
        .iter()
        .zip(idx)
        .fold(0, |acc, (a, &i)| acc * a.breakpoints.len() + i)
}
