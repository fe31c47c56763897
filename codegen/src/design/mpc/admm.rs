//! The ADMM tables the target runs on, and host access to the runtime's
//! ADMM (the same code the firmware runs) over them.

use super::condense::CondensedQp;
use super::MpcError;
use crate::limits::{padded_rows, recognize_coupled, Coupled, FromF64, Limits};
use crate::linalg::dense;
use faer::Mat;
use gainsched_runtime::{
    AdmmMemory, AdmmParts, AdmmSettings, CoupledBox, InputConstraints, Mpc, MpcSolve, Piece,
    Scalar, Status,
};

/// The scaled problem and the precomputed splitting matrices (`f64`;
/// rounded to the table precision when emitted or run).
#[derive(Debug, Clone)]
pub struct AdmmTables {
    /// `D` per input: `du = D v`, chosen so that the scaled Hessian has a
    /// unit mean diagonal per input.
    pub input_scale: Vec<f64>,
    /// `E G D`, `nc x nu` (`E` per row: the scaled rows have unit Euclidean
    /// norm; see [`scaling`]).
    pub stage_rows: Mat<f64>,
    /// `E (h - G u_trim)`, `nc`.
    pub stage_bounds: Vec<f64>,
    /// The same stage set in closed form, when it has that structure.
    pub coupled: Option<Coupled>,
    /// `M = rho (H~ + rho I)^-1`, `N nu x N nu`, symmetric (stage-major, as
    /// the QP; the runtime's tables are input-major, see
    /// [`AdmmTables::kkt_blocks`]).
    pub kkt_inverse: Mat<f64>,
    /// The inputs in each diagonal block of `M` (consecutive inputs; `M` has
    /// exact zeros between blocks): see [`input_blocks`].
    pub input_blocks: Vec<usize>,
    /// `-(H~ + rho I)^-1 F~`, `N nu x nx`.
    pub state_gain: Mat<f64>,
    /// `-H~^-1 F~`, `N nu x nx`: the unconstrained optimum (cold start).
    pub unconstrained_gain: Mat<f64>,
    /// `rho`.
    pub rho: f64,
    /// `alpha`.
    pub alpha: f64,
    /// `beta`.
    pub momentum: f64,
    /// `b0`.
    pub start: f64,
    /// Iterations per solve.
    pub iterations: u32,
}

/// The diagonal scalings `(D, E)` of a QP (see [`AdmmTables`]).
pub fn scaling(qp: &CondensedQp) -> (Vec<f64>, Vec<f64>) {
    let d: Vec<f64> = (0..qp.nu)
        .map(|j| {
            let mean = (0..qp.horizon)
                .map(|k| qp.h[(k * qp.nu + j, k * qp.nu + j)])
                .sum::<f64>()
                / qp.horizon as f64;
            1.0 / mean.sqrt()
        })
        .collect();
    let e = (0..qp.nc)
        .map(|i| {
            let n2: f64 = (0..qp.nu)
                .map(|j| (qp.stage_g[(i, j)] * d[j]).powi(2))
                .sum();
            if n2 > 0.0 {
                1.0 / n2.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    (d, e)
}

/// Builds the tables for `rho`, `alpha`, `momentum`, `start` and
/// `iterations`.
pub fn tables(
    qp: &CondensedQp,
    rho: f64,
    (alpha, momentum, start): (f64, f64, f64),
    iterations: u32,
) -> Result<AdmmTables, MpcError> {
    let ok = rho.is_finite()
        && rho > 0.0
        && alpha > 0.0
        && alpha < 2.0
        && (0.0..1.0).contains(&momentum)
        && start.is_finite()
        && start >= 0.0;
    if !ok {
        return Err(MpcError::Settings(format!(
            "rho = {rho}, alpha = {alpha}, momentum = {momentum}, start = {start}: need rho > 0, \
             0 < alpha < 2, 0 <= momentum < 1, start >= 0"
        )));
    }
    let (d, e) = scaling(qp);
    let (nu, nc, nv) = (qp.nu, qp.nc, qp.nv());
    let dv = |i: usize| d[i % nu];
    let stage_rows = Mat::from_fn(nc, nu, |i, j| e[i] * qp.stage_g[(i, j)] * d[j]);
    let stage_bounds: Vec<f64> = (0..nc).map(|i| e[i] * qp.stage_upper[i]).collect();
    let h_scaled = Mat::from_fn(nv, nv, |r, c| dv(r) * qp.h[(r, c)] * dv(c));
    let shifted = Mat::from_fn(nv, nv, |r, c| {
        h_scaled[(r, c)] + if r == c { rho } else { 0.0 }
    });
    let lu = dense::Lu::new(shifted.as_ref()).map_err(|_| MpcError::NotPositiveDefinite)?;
    let inv = dense::symmetrize(lu.inverse().as_ref());
    let kkt_inverse = dense::scale(inv.as_ref(), rho);
    let f_scaled = Mat::from_fn(nv, qp.nx, |r, c| dv(r) * qp.f[(r, c)]);
    let state_gain = dense::scale(dense::mul(inv.as_ref(), f_scaled.as_ref()).as_ref(), -1.0);
    let hlu = dense::Lu::new(h_scaled.as_ref()).map_err(|_| MpcError::NotPositiveDefinite)?;
    let unconstrained_gain = dense::scale(hlu.solve(f_scaled.as_ref()).as_ref(), -1.0);
    if !(dense::all_finite(kkt_inverse.as_ref())
        && dense::all_finite(state_gain.as_ref())
        && dense::all_finite(unconstrained_gain.as_ref()))
    {
        return Err(MpcError::NonFinite {
            matrix: "ADMM tables",
        });
    }
    let coupled = recognize_coupled(&stage_rows, &stage_bounds);
    let input_blocks = input_blocks(&kkt_inverse, nu);
    Ok(AdmmTables {
        input_scale: d,
        stage_rows,
        stage_bounds,
        coupled,
        kkt_inverse,
        input_blocks,
        state_gain,
        unconstrained_gain,
        rho,
        alpha,
        momentum,
        start,
        iterations,
    })
}

/// The finest split of the inputs into consecutive groups that the
/// stage-major `m` (`N nu x N nu`) does not couple: a split between inputs
/// `b - 1` and `b` is made when every entry of `m` between an input below
/// `b` and one at or above it (any stages) is exactly zero. At a hover point
/// the RoboFly's `M` splits into its three inputs: its `H` does not couple
/// them, and the inverse of a matrix that is block diagonal under a
/// permutation keeps the exact zeros (elimination never mixes the blocks).
pub fn input_blocks(m: &Mat<f64>, nu: usize) -> Vec<usize> {
    if nu == 0 {
        return Vec::new();
    }
    let mut coupled = vec![vec![false; nu]; nu];
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            if m[(r, c)] != 0.0 {
                coupled[r % nu][c % nu] = true;
            }
        }
    }
    let mut blocks = Vec::new();
    let mut start = 0;
    for b in 1..=nu {
        let split = b == nu || (0..b).all(|i| (b..nu).all(|j| !coupled[i][j] && !coupled[j][i]));
        if split {
            blocks.push(b - start);
            start = b;
        }
    }
    blocks
}

/// Rows per panel of the runtime's blocks of `M`.
pub const PANEL_ROWS: usize = 4;

impl AdmmTables {
    /// Inputs `nu` and horizon `N` of the tables.
    fn dims(&self) -> (usize, usize) {
        let nu = self.input_scale.len();
        (nu, self.kkt_inverse.nrows().checked_div(nu).unwrap_or(0))
    }

    /// Stage-major index of input-major entry `p` (`p = j N + k` is input
    /// `j` at stage `k`, the runtime's order).
    fn stage_major(&self, p: usize) -> usize {
        let (nu, n) = self.dims();
        (p % n) * nu + p / n
    }

    /// `M`'s diagonal blocks as the runtime stores them (see
    /// `gainsched_runtime::Mpc::kkt_inverse`): input-major, one block after
    /// another, each as panels of [`PANEL_ROWS`] rows (the last one the
    /// remaining rows), each panel column by column.
    pub fn kkt_blocks(&self) -> Vec<f64> {
        let (_, n) = self.dims();
        let mut out = Vec::with_capacity(self.macs_per_iteration());
        let mut at = 0;
        for &n_b in &self.input_blocks {
            let side = n_b * n;
            let mut p0 = 0;
            while p0 < side {
                let k = PANEL_ROWS.min(side - p0);
                for c in 0..side {
                    for q in 0..k {
                        let (row, col) = (at + p0 + q, at + c);
                        out.push(self.kkt_inverse[(self.stage_major(row), self.stage_major(col))]);
                    }
                }
                p0 += k;
            }
            at += side;
        }
        out
    }

    /// The rows of the stage-major `m` (`N nu` rows) in input-major order.
    pub fn input_major_rows(&self, m: &Mat<f64>) -> Mat<f64> {
        Mat::from_fn(m.nrows(), m.ncols(), |p, c| m[(self.stage_major(p), c)])
    }

    /// Multiply-adds of `M`'s product per iteration: `sum_b (n_b N)^2`.
    pub fn macs_per_iteration(&self) -> usize {
        let (_, n) = self.dims();
        self.input_blocks.iter().map(|b| (b * n) * (b * n)).sum()
    }
}

/// Runtime tables built in memory: what the generated module holds, in the
/// same precision. `NX` may exceed the model's state count (zero padding,
/// which changes no result bit: the padded terms add `+0`).
#[derive(Debug, Clone)]
pub struct OwnedMpc<T, const NX: usize, const NU: usize, const NC: usize> {
    x_trim: [T; NX],
    u_trim: [T; NU],
    constraints: InputConstraints<T, NU, NC>,
    input_scale: [T; NU],
    scaled_limits: InputConstraints<T, NU, NC>,
    coupled: Option<CoupledParts<T, NU>>,
    input_blocks: Vec<u8>,
    kkt_inverse: Vec<T>,
    state_gain: Vec<T>,
    unconstrained_gain: Vec<T>,
    settings: AdmmSettings<T>,
    horizon: usize,
    nx: usize,
}

/// A [`Coupled`] in the table precision, owning its pieces.
#[derive(Debug, Clone)]
struct CoupledParts<T, const NU: usize> {
    reflected: [bool; NU],
    centre: [T; NU],
    lower: [T; NU],
    weight: [T; NU],
    pieces: Vec<Piece<T>>,
}

impl<T: FromF64, const NX: usize, const NU: usize, const NC: usize> OwnedMpc<T, NX, NU, NC> {
    /// Rounds the tables to `T`. Fails when the dimensions do not fit
    /// (`nx > NX`, `nu` other than `NU`, `nc > NC`).
    ///
    /// Rows past `nc` are padded as `0 u <= 1` in both the absolute and the
    /// scaled limits: such a row is never violated by a finite point, so the
    /// projections never pick it and perform the same operations on the
    /// other rows as with exactly `nc` rows (the results are the same bits
    /// as the generated module's, whose row count is exact). One compiled
    /// instance then serves every row count, as the padding of the states
    /// to `NX` does for the state count.
    pub fn new(
        qp: &CondensedQp,
        t: &AdmmTables,
        x_trim: &[f64],
        u_trim: &[f64],
        limits: Limits<'_>,
    ) -> Result<Self, MpcError> {
        if qp.nx > NX || qp.nu != NU || qp.nc > NC || x_trim.len() != qp.nx {
            return Err(MpcError::Settings(format!(
                "runtime tables of {NX} states, {NU} inputs, {NC} rows cannot hold {} x {} x {}",
                qp.nx, qp.nu, qp.nc
            )));
        }
        let c = T::from_f64;
        let mut xt = [T::ZERO; NX];
        for (o, v) in xt.iter_mut().zip(x_trim) {
            *o = c(*v);
        }
        let arr = |v: &dyn Fn(usize) -> f64| -> [T; NU] { core::array::from_fn(|j| c(v(j))) };
        let nv = qp.nv();
        let padded = |m: &Mat<f64>| {
            let m = t.input_major_rows(m);
            let mut out = vec![T::ZERO; nv * NX];
            for r in 0..nv {
                for j in 0..qp.nx {
                    out[r * NX + j] = c(m[(r, j)]);
                }
            }
            out
        };
        let input_blocks = t
            .input_blocks
            .iter()
            .map(|&b| u8::try_from(b))
            .collect::<Result<Vec<u8>, _>>()
            .map_err(|_| MpcError::Settings(format!("{NU} inputs: at most 255 per block")))?;
        Ok(Self {
            x_trim: xt,
            u_trim: arr(&|j| u_trim[j]),
            constraints: padded_rows(limits.g, limits.h),
            input_scale: arr(&|j| t.input_scale[j]),
            scaled_limits: padded_rows(&t.stage_rows, &t.stage_bounds),
            coupled: t.coupled.as_ref().map(|k| CoupledParts {
                reflected: core::array::from_fn(|j| k.reflected[j]),
                centre: arr(&|j| k.centre[j]),
                lower: arr(&|j| k.lower[j]),
                weight: arr(&|j| k.weight[j]),
                pieces: k.pieces_in(),
            }),
            input_blocks,
            kkt_inverse: t.kkt_blocks().into_iter().map(c).collect(),
            state_gain: padded(&t.state_gain),
            unconstrained_gain: padded(&t.unconstrained_gain),
            settings: AdmmSettings {
                rho: c(t.rho),
                alpha: c(t.alpha),
                momentum: c(t.momentum),
                start: c(t.start),
                iterations: t.iterations,
            },
            horizon: qp.horizon,
            nx: qp.nx,
        })
    }

    /// The runtime's view of these tables.
    pub fn mpc(&self) -> Mpc<'_, T, NX, NU, NC> {
        Mpc {
            format_version: gainsched_runtime::FORMAT_VERSION,
            horizon: self.horizon,
            x_trim: self.x_trim,
            u_trim: self.u_trim,
            constraints: self.constraints,
            input_scale: self.input_scale,
            scaled_limits: self.scaled_limits,
            coupled: self.coupled.as_ref().map(|k| CoupledBox {
                reflected: k.reflected,
                centre: k.centre,
                lower: k.lower,
                weight: k.weight,
                pieces: &k.pieces,
            }),
            input_blocks: &self.input_blocks,
            kkt_inverse: &self.kkt_inverse,
            state_gain: &self.state_gain,
            unconstrained_gain: &self.unconstrained_gain,
            settings: self.settings,
        }
    }

    /// Changes the iteration count (tuning).
    pub fn set_iterations(&mut self, iterations: u32) {
        self.settings.iterations = iterations;
    }

    /// The exact projection the runtime applies to the first input, in `T`.
    fn project(&self, du0: &[T; NU]) -> [T; NU] {
        let mut cand = self.u_trim;
        for (ci, di) in cand.iter_mut().zip(du0) {
            *ci += *di;
        }
        let mut u = self.u_trim;
        let _ = self.constraints.project(&cand, &self.u_trim, &mut u);
        u
    }
}

/// ADMM memory on the heap, for any horizon (host tools).
#[derive(Debug, Clone, Default)]
pub struct VecMemory<T> {
    t: Vec<T>,
    t_prev: Vec<T>,
    z: Vec<T>,
    r: Vec<T>,
    vt: Vec<T>,
    w: Vec<T>,
    warm: bool,
}

impl<T: Scalar> VecMemory<T> {
    /// Cold memory for `nv` variables.
    pub fn new(nv: usize) -> Self {
        let zeros = || vec![T::ZERO; nv];
        Self {
            t: zeros(),
            t_prev: zeros(),
            z: zeros(),
            r: zeros(),
            vt: zeros(),
            w: zeros(),
            warm: false,
        }
    }

    /// Forgets the warm start.
    pub fn reset(&mut self) {
        self.warm = false;
    }
}

impl<T> AdmmMemory<T> for VecMemory<T> {
    fn parts(&mut self) -> AdmmParts<'_, T> {
        AdmmParts {
            t: &mut self.t,
            t_prev: &mut self.t_prev,
            z: &mut self.z,
            r: &mut self.r,
            vt: &mut self.vt,
            w: &mut self.w,
            warm: &mut self.warm,
        }
    }
}

/// Receives `(k, u0_k)`: the projected first input after iteration `k`.
pub type Observer<'a> = &'a mut dyn FnMut(u32, &[f64]);

/// One runtime ADMM solve, seen from the host in `f64`.
#[derive(Debug, Clone)]
pub struct AdmmRun {
    /// The returned first input (absolute, projected), input units.
    pub u0: Vec<f64>,
    /// The predicted input sequence `u_trim + D v_k` (absolute, unprojected
    /// beyond the first stage), `N` rows of `nu`.
    pub sequence: Vec<Vec<f64>>,
    /// The runtime's outcome.
    pub solve: MpcSolve,
}

/// The runtime's ADMM over in-memory tables, for any dimension the host
/// supports (object safe, so that the CLI can pick the size at run time).
pub trait AdmmRunner: Send + Sync {
    /// Solves from `x`, `x_ref` (model units) with `mem` (warm start
    /// carried); `observe(k, u0_k)` receives the projected first input after
    /// every iteration `k` when given.
    fn run(
        &self,
        x: &[f64],
        x_ref: &[f64],
        mem: &mut HostMemory,
        observe: Option<Observer<'_>>,
    ) -> AdmmRun;
    /// A cold memory of the right size and precision.
    fn memory(&self) -> HostMemory;
}

/// [`VecMemory`] of the table precision, as a run-time-sized runner needs it.
#[derive(Debug, Clone)]
pub enum HostMemory {
    /// `f32` tables.
    F32(VecMemory<f32>),
    /// `f64` tables.
    F64(VecMemory<f64>),
}

impl HostMemory {
    /// Forgets the warm start.
    pub fn reset(&mut self) {
        match self {
            HostMemory::F32(m) => m.reset(),
            HostMemory::F64(m) => m.reset(),
        }
    }
}

/// A table precision the host runner supports.
pub trait MemoryOf: FromF64 {
    /// Cold memory of this precision.
    fn cold(nv: usize) -> HostMemory;
    /// The memory of this precision inside `m`, if it is one.
    fn of(m: &mut HostMemory) -> Option<&mut VecMemory<Self>>;
}
impl MemoryOf for f32 {
    fn cold(nv: usize) -> HostMemory {
        HostMemory::F32(VecMemory::new(nv))
    }
    fn of(m: &mut HostMemory) -> Option<&mut VecMemory<f32>> {
        match m {
            HostMemory::F32(v) => Some(v),
            HostMemory::F64(_) => None,
        }
    }
}
impl MemoryOf for f64 {
    fn cold(nv: usize) -> HostMemory {
        HostMemory::F64(VecMemory::new(nv))
    }
    fn of(m: &mut HostMemory) -> Option<&mut VecMemory<f64>> {
        match m {
            HostMemory::F64(v) => Some(v),
            HostMemory::F32(_) => None,
        }
    }
}

impl<T: MemoryOf, const NX: usize, const NU: usize, const NC: usize> AdmmRunner
    for OwnedMpc<T, NX, NU, NC>
{
    fn run(
        &self,
        x: &[f64],
        x_ref: &[f64],
        mem: &mut HostMemory,
        mut observe: Option<Observer<'_>>,
    ) -> AdmmRun {
        let mpc = self.mpc();
        let mut xs = [T::ZERO; NX];
        let mut rs = [T::ZERO; NX];
        for (o, v) in xs.iter_mut().zip(x.iter().take(self.nx)) {
            *o = T::from_f64(*v);
        }
        for (o, v) in rs.iter_mut().zip(x_ref.iter().take(self.nx)) {
            *o = T::from_f64(*v);
        }
        let mut u = [T::ZERO; NU];
        let Some(m) = T::of(mem) else {
            return AdmmRun {
                u0: vec![f64::NAN; NU],
                sequence: Vec::new(),
                solve: MpcSolve {
                    status: Status::INVALID_TABLE,
                    iterations: 0,
                },
            };
        };
        let solve = match observe.as_mut() {
            None => mpc.solve(&xs, &rs, m, &mut u),
            Some(f) => {
                let mut obs = |k: u32, du0: &[T; NU]| {
                    let p = self.project(du0);
                    let p64: [f64; NU] = core::array::from_fn(|j| p[j].to_f64());
                    f(k, &p64)
                };
                mpc.solve_observed(&xs, &rs, m, &mut u, Some(&mut obs))
            }
        };
        let sequence = (0..self.horizon)
            .filter_map(|k| mpc.predicted_input(m, k))
            .map(|s| s.iter().map(|v| v.to_f64()).collect())
            .collect();
        AdmmRun {
            u0: u.iter().map(|v| v.to_f64()).collect(),
            sequence,
            solve,
        }
    }

    fn memory(&self) -> HostMemory {
        T::cold(self.horizon * NU)
    }
}

/// Largest state count the run-time-sized host runner supports.
pub const MAX_NX: usize = 16;
/// Largest input count the host runner supports (that of the closed form's
/// check, [`crate::limits::MAX_NU`]).
pub const MAX_NU: usize = crate::limits::MAX_NU;
/// Largest constraint row count the host runner supports.
pub const MAX_NC: usize = 10;

fn for_nu<T: MemoryOf, const NU: usize>(
    qp: &CondensedQp,
    t: &AdmmTables,
    x_trim: &[f64],
    u_trim: &[f64],
    limits: Limits<'_>,
) -> Result<Box<dyn AdmmRunner>, MpcError> {
    // no rows: the runtime refuses such tables (`INVALID_TABLE`), so the
    // host refuses them too rather than run padded ones
    if qp.nc == 0 || qp.nc > MAX_NC {
        return Err(MpcError::TooLarge {
            nx: qp.nx,
            nu: qp.nu,
            nc: qp.nc,
        });
    }
    Ok(Box::new(OwnedMpc::<T, MAX_NX, NU, MAX_NC>::new(
        qp, t, x_trim, u_trim, limits,
    )?))
}

/// The runtime's ADMM over `t`, in precision `T`, for the QP's dimensions
/// (at most [`MAX_NX`] states, [`MAX_NU`] inputs, [`MAX_NC`] rows).
pub fn runner<T: MemoryOf>(
    qp: &CondensedQp,
    t: &AdmmTables,
    x_trim: &[f64],
    u_trim: &[f64],
    limits: Limits<'_>,
) -> Result<Box<dyn AdmmRunner>, MpcError> {
    if qp.nx > MAX_NX {
        return Err(MpcError::TooLarge {
            nx: qp.nx,
            nu: qp.nu,
            nc: qp.nc,
        });
    }
    match qp.nu {
        1 => for_nu::<T, 1>(qp, t, x_trim, u_trim, limits),
        2 => for_nu::<T, 2>(qp, t, x_trim, u_trim, limits),
        3 => for_nu::<T, 3>(qp, t, x_trim, u_trim, limits),
        4 => for_nu::<T, 4>(qp, t, x_trim, u_trim, limits),
        _ => Err(MpcError::TooLarge {
            nx: qp.nx,
            nu: qp.nu,
            nc: qp.nc,
        }),
    }
}
