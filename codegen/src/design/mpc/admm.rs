//! The ADMM tables the target runs on, and host access to the runtime's
//! ADMM (the same code the firmware runs) over them.

use super::predict::BlockedQp;
use super::MpcError;
use crate::limits::{padded_rows, FromF64, Limits};
use crate::linalg::dense;
use faer::Mat;
use gainsched_runtime::{
    AdmmMemory, AdmmParts, AdmmSettings, InputConstraints, Mpc, MpcSolve, Scalar, Status,
};

/// The scaled problem and the splitting matrix (`f64`; rounded to the
/// table precision when emitted or run). See `gainsched_runtime::Mpc` for
/// the iteration and the storage.
#[derive(Debug, Clone)]
pub struct AdmmTables {
    /// `D` per variable (`N nu`): `c = D c~`, so that `H~ = D H D` has a
    /// unit diagonal.
    pub input_scale: Vec<f64>,
    /// `e_r` per row (`NR`): the scaled rows `e_r a_r' D` have unit
    /// Euclidean norm (a zero row keeps `e_r = 1`).
    pub row_scale: Vec<f64>,
    /// `S~ = S D`, `N ny x N nu` (block-causal: block `j`'s rows vanish past
    /// its first `(j + 1) nu` columns).
    pub signal_gain: Mat<f64>,
    /// `K = (H~ + sigma I + rho A~'A~)^-1`, symmetric.
    pub kkt_inverse: Mat<f64>,
    /// `L` with `H~_j^-1 = L L'` per block (lower triangular, `N` blocks of
    /// `nu x nu`, row-major): the polish's metric.
    pub hessian_factor: Vec<f64>,
    /// `mu~_r = mu / e_r` of the soft state rows (`N rs`, block-major);
    /// empty when the state rows are hard.
    pub penalty: Vec<f64>,
    /// `rho`.
    pub rho: f64,
    /// `sigma`.
    pub sigma: f64,
    /// `alpha`.
    pub alpha: f64,
    /// Iterations per solve.
    pub iterations: u32,
    /// Largest hard state-row violation (scaled units) of a feasible plan.
    pub infeasibility: f64,
}

/// The ADMM's fixed parameters besides `rho` and the iteration count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Splitting {
    /// `sigma > 0`.
    pub sigma: f64,
    /// `alpha` in `(0, 2)`.
    pub alpha: f64,
}

/// Builds the tables for `rho`, `split` and `iterations`.
pub fn tables(
    qp: &BlockedQp,
    rho: f64,
    split: Splitting,
    iterations: u32,
) -> Result<AdmmTables, MpcError> {
    tables_scaled(qp, rho, split, iterations, None)
}

/// [`tables`] with the scalings `(D, e)` given instead of computed from
/// `qp` (`D` per variable, `e` per row; the scaled Hessian then need not
/// have a unit diagonal, nor the rows unit norms).
pub fn tables_scaled(
    qp: &BlockedQp,
    rho: f64,
    split: Splitting,
    iterations: u32,
    scale: Option<(&[f64], &[f64])>,
) -> Result<AdmmTables, MpcError> {
    let Splitting { sigma, alpha } = split;
    let ok = rho.is_finite()
        && rho > 0.0
        && sigma.is_finite()
        && sigma > 0.0
        && alpha > 0.0
        && alpha < 2.0;
    if !ok {
        return Err(MpcError::Settings(format!(
            "rho = {rho}, sigma = {sigma}, alpha = {alpha}: need rho > 0, sigma > 0, 0 < alpha < 2"
        )));
    }
    let (nv, nr) = (qp.nv(), qp.nr());
    if let Some((d, e)) = scale {
        let ok =
            d.len() == nv && e.len() == nr && d.iter().chain(e).all(|v| v.is_finite() && *v > 0.0);
        if !ok {
            return Err(MpcError::Settings(format!(
                "scalings of {} and {} entries for {nv} variables and {nr} rows",
                d.len(),
                e.len()
            )));
        }
    }
    let d: Vec<f64> = (0..nv)
        .map(|i| {
            let hii = qp.h[(i, i)];
            if hii > 0.0 && hii.is_finite() {
                1.0 / hii.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let d = match scale {
        Some((given, _)) => given.to_vec(),
        None => d,
    };
    let (a, _) = qp.rows();
    let e: Vec<f64> = (0..nr)
        .map(|r| {
            let n2: f64 = (0..nv).map(|c| (a[(r, c)] * d[c]).powi(2)).sum();
            if n2 > 0.0 && n2.is_finite() {
                1.0 / n2.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let e = match scale {
        Some((_, given)) => given.to_vec(),
        None => e,
    };
    let a_s = Mat::from_fn(nr, nv, |r, c| e[r] * a[(r, c)] * d[c]);
    let h_s = Mat::from_fn(nv, nv, |r, c| d[r] * qp.h[(r, c)] * d[c]);
    let ata = dense::mul_tn(a_s.as_ref(), a_s.as_ref());
    let kkt = Mat::from_fn(nv, nv, |r, c| {
        h_s[(r, c)] + rho * ata[(r, c)] + if r == c { sigma } else { 0.0 }
    });
    let lu = dense::Lu::new(kkt.as_ref()).map_err(|_| MpcError::NotPositiveDefinite)?;
    let kkt_inverse = dense::symmetrize(lu.inverse().as_ref());
    let signal_gain = Mat::from_fn(qp.signal_c.nrows(), nv, |r, c| qp.signal_c[(r, c)] * d[c]);
    let nu = qp.nu;
    let mut hessian_factor = Vec::with_capacity(qp.horizon() * nu * nu);
    for j in 0..qp.horizon() {
        let blk = Mat::from_fn(nu, nu, |r, c| h_s[(j * nu + r, j * nu + c)]);
        let inv = dense::symmetrize(
            dense::Lu::new(blk.as_ref())
                .map_err(|_| MpcError::NotPositiveDefinite)?
                .inverse()
                .as_ref(),
        );
        let l = cholesky(&inv).ok_or(MpcError::NotPositiveDefinite)?;
        hessian_factor.extend((0..nu * nu).map(|k| l[(k / nu, k % nu)]));
    }
    if !(dense::all_finite(kkt_inverse.as_ref()) && dense::all_finite(signal_gain.as_ref())) {
        return Err(MpcError::NonFinite {
            matrix: "ADMM tables",
        });
    }
    let rs = qp.state_h.len();
    let penalty = if qp.hard || rs == 0 {
        Vec::new()
    } else {
        (0..qp.horizon())
            .flat_map(|j| (0..rs).map(move |i| j * qp.rows_per_block() + i))
            .map(|r| qp.penalty / e[r])
            .collect()
    };
    Ok(AdmmTables {
        input_scale: d,
        row_scale: e,
        signal_gain,
        kkt_inverse,
        hessian_factor,
        penalty,
        rho,
        sigma,
        alpha,
        iterations,
        infeasibility: 0.0,
    })
}

/// The lower Cholesky factor of the symmetric positive definite `m`.
fn cholesky(m: &Mat<f64>) -> Option<Mat<f64>> {
    let n = m.nrows();
    let mut l = Mat::<f64>::zeros(n, n);
    for j in 0..n {
        let d = m[(j, j)] - (0..j).map(|k| l[(j, k)] * l[(j, k)]).sum::<f64>();
        if !(d.is_finite() && d > 0.0) {
            return None;
        }
        l[(j, j)] = d.sqrt();
        for i in j + 1..n {
            let s = m[(i, j)] - (0..j).map(|k| l[(i, k)] * l[(j, k)]).sum::<f64>();
            l[(i, j)] = s / l[(j, j)];
        }
    }
    Some(l)
}

impl AdmmTables {
    /// `S~` packed block-causally by columns, as the runtime stores it:
    /// column `c` (of block `i = c / nu`) from row `i ny` to the last.
    pub fn signal_gain_packed(&self, qp: &BlockedQp) -> Vec<f64> {
        let (ny, nu) = (qp.ny(), qp.nu);
        let rows = self.signal_gain.nrows();
        let mut out = Vec::new();
        for c in 0..self.signal_gain.ncols() {
            out.extend(((c / nu) * ny..rows).map(|r| self.signal_gain[(r, c)]));
        }
        out
    }

    /// Multiply-adds per iteration (the splitting matrix, `S~` twice, the
    /// stage rows twice).
    pub fn macs_per_iteration(&self, qp: &BlockedQp) -> usize {
        let nv = qp.nv();
        let n = qp.horizon();
        let s = qp.ny() * qp.nu * n * (n + 1) / 2;
        let rows = n * (qp.state_h.len() * qp.ns() + qp.input_b.len() * qp.nu);
        nv * nv + 2 * s + 2 * rows
    }

    /// Table entries (numbers) the runtime stores for these tables.
    pub fn entries(&self, qp: &BlockedQp) -> usize {
        let (nv, nx) = (qp.nv(), qp.nx);
        nv * nv
            + self.signal_gain_packed(qp).len()
            + qp.signal_x.nrows() * nx
            + self.row_scale.len()
            + self.penalty.len()
            + nv
            + qp.nu * nx
            + qp.state_g.nrows() * qp.ns()
            + qp.state_h.len()
            + self.hessian_factor.len()
    }
}

/// Runtime tables built in memory: what the generated module holds, in the
/// same precision. The actuator rows are padded to `NC` as `0 u <= 1`
/// (never active, so the final projection picks the same rows) and the QP
/// reads only the first `nc` (`input_rows`).
#[derive(Debug, Clone)]
pub struct OwnedMpc<T, const NU: usize, const NC: usize> {
    horizon: usize,
    x_trim: Vec<T>,
    u_trim: [T; NU],
    constraints: InputConstraints<T, NU, NC>,
    input_rows: usize,
    gain: Vec<T>,
    input_scale: Vec<T>,
    limited: Vec<u8>,
    state_rows: Vec<T>,
    state_bounds: Vec<T>,
    input_slack: [T; NC],
    row_scale: Vec<T>,
    penalty: Vec<T>,
    signal_gain: Vec<T>,
    signal_state: Vec<T>,
    kkt_inverse: Vec<T>,
    hessian_factor: Vec<T>,
    settings: AdmmSettings<T>,
    dims: (usize, usize, usize, usize),
}

fn row_major<T: FromF64>(m: &Mat<f64>) -> Vec<T> {
    (0..m.nrows())
        .flat_map(|r| (0..m.ncols()).map(move |c| (r, c)))
        .map(|(r, c)| T::from_f64(m[(r, c)]))
        .collect()
}

impl<T: FromF64 + Scalar, const NU: usize, const NC: usize> OwnedMpc<T, NU, NC> {
    /// Rounds the tables to `T`. Fails when the dimensions do not fit
    /// (`nu` other than `NU`, more than `NC` actuator rows, more than 255
    /// states).
    pub fn new(
        qp: &BlockedQp,
        t: &AdmmTables,
        x_trim: &[f64],
        u_trim: &[f64],
        limits: Limits<'_>,
    ) -> Result<Self, MpcError> {
        let nc = qp.input_b.len();
        if qp.nu != NU || nc == 0 || nc > NC || qp.nx > 255 || x_trim.len() != qp.nx {
            return Err(MpcError::Settings(format!(
                "runtime tables of {NU} inputs and {NC} rows cannot hold {} x {} x {nc}",
                qp.nx, qp.nu
            )));
        }
        let c = T::from_f64;
        let mut input_slack = [T::ONE; NC];
        for (o, v) in input_slack.iter_mut().zip(&qp.input_b) {
            *o = c(*v);
        }
        let limited = qp
            .limited
            .iter()
            .map(|&i| u8::try_from(i))
            .collect::<Result<Vec<u8>, _>>()
            .map_err(|_| MpcError::Settings("a limited state index above 255".into()))?;
        Ok(Self {
            horizon: qp.horizon(),
            x_trim: x_trim.iter().map(|v| c(*v)).collect(),
            u_trim: core::array::from_fn(|j| c(u_trim[j])),
            constraints: padded_rows(limits.g, limits.h),
            input_rows: nc,
            gain: row_major(&qp.k),
            input_scale: t.input_scale.iter().map(|v| c(*v)).collect(),
            limited,
            state_rows: row_major(&qp.state_g),
            state_bounds: qp.state_h.iter().map(|v| c(*v)).collect(),
            input_slack,
            row_scale: t.row_scale.iter().map(|v| c(*v)).collect(),
            penalty: t.penalty.iter().map(|v| c(*v)).collect(),
            signal_gain: t.signal_gain_packed(qp).into_iter().map(c).collect(),
            signal_state: row_major(&qp.signal_x),
            kkt_inverse: row_major(&t.kkt_inverse),
            hessian_factor: t.hessian_factor.iter().map(|v| c(*v)).collect(),
            settings: AdmmSettings {
                rho: c(t.rho),
                inv_rho: c(1.0 / t.rho),
                sigma: c(t.sigma),
                alpha: c(t.alpha),
                iterations: t.iterations,
                infeasibility: c(t.infeasibility),
            },
            dims: (qp.nv(), qp.nr(), qp.horizon() * qp.ny(), qp.nx),
        })
    }

    /// The runtime's view of these tables.
    pub fn mpc(&self) -> Mpc<'_, T, NU, NC> {
        Mpc {
            format_version: gainsched_runtime::FORMAT_VERSION,
            horizon: self.horizon,
            x_trim: &self.x_trim,
            u_trim: self.u_trim,
            constraints: self.constraints,
            input_rows: self.input_rows,
            gain: &self.gain,
            input_scale: &self.input_scale,
            limited: &self.limited,
            state_rows: &self.state_rows,
            state_bounds: &self.state_bounds,
            input_slack: self.input_slack,
            row_scale: &self.row_scale,
            penalty: &self.penalty,
            signal_gain: &self.signal_gain,
            signal_state: &self.signal_state,
            kkt_inverse: &self.kkt_inverse,
            hessian_factor: &self.hessian_factor,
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

/// ADMM memory on the heap, for any size (host tools).
#[derive(Debug, Clone, Default)]
pub struct VecMemory<T> {
    x: Vec<T>,
    xt: Vec<T>,
    rhs: Vec<T>,
    z: Vec<T>,
    y: Vec<T>,
    zt: Vec<T>,
    upper: Vec<T>,
    signals: Vec<T>,
    back: Vec<T>,
    dx: Vec<T>,
    active: Vec<u16>,
    basis: Vec<T>,
    gram: Vec<T>,
    lambda: Vec<T>,
    dual: Vec<T>,
    warm: bool,
}

impl<T: Scalar> VecMemory<T> {
    /// Cold memory for `nv` variables, `nr` rows, `ns` signals, `nx` states.
    pub fn new(nv: usize, nr: usize, ns: usize, nx: usize) -> Self {
        let zeros = |n| vec![T::ZERO; n];
        Self {
            x: zeros(nv),
            xt: zeros(nv),
            rhs: zeros(nv),
            z: zeros(nr),
            y: zeros(nr),
            zt: zeros(nr),
            upper: zeros(nr),
            signals: zeros(ns),
            back: zeros(ns),
            dx: zeros(nx),
            active: vec![0; nv],
            basis: zeros(nv * nv),
            gram: zeros(nv * nv),
            lambda: zeros(nv),
            dual: zeros(nv),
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
            x: &mut self.x,
            xt: &mut self.xt,
            rhs: &mut self.rhs,
            z: &mut self.z,
            y: &mut self.y,
            zt: &mut self.zt,
            upper: &mut self.upper,
            signals: &mut self.signals,
            back: &mut self.back,
            dx: &mut self.dx,
            active: &mut self.active,
            basis: &mut self.basis,
            gram: &mut self.gram,
            lambda: &mut self.lambda,
            dual: &mut self.dual,
            warm: &mut self.warm,
        }
    }
}

/// Receives `(k, u0_k, c_k)`: the projected first input and the plan's
/// corrections (`N nu`, input units) after iteration `k`.
pub type Observer<'a> = &'a mut dyn FnMut(u32, &[f64], &[f64]);

/// One runtime ADMM call, seen from the host in `f64`.
#[derive(Debug, Clone)]
pub struct AdmmRun {
    /// The returned input (absolute, projected), input units.
    pub u0: Vec<f64>,
    /// The plan's corrections `D x`, `N` rows of `nu` (empty without a
    /// plan).
    pub plan: Vec<Vec<f64>>,
    /// The runtime's outcome (`iterations` 0 for [`AdmmRunner::apply`]).
    pub solve: MpcSolve,
}

/// The runtime's ADMM over in-memory tables, for any dimension the host
/// supports (object safe, so that tools can pick the size at run time).
pub trait AdmmRunner: Send + Sync {
    /// Solves from `x`, `x_ref` (model units) with `mem` (warm start
    /// carried); `observe` receives every iteration when given.
    fn run(
        &self,
        x: &[f64],
        x_ref: &[f64],
        mem: &mut HostMemory,
        observe: Option<Observer<'_>>,
    ) -> AdmmRun;
    /// The input between solves: the LQR plus the plan's first correction,
    /// projected (`Mpc::apply`).
    fn apply(&self, x: &[f64], x_ref: &[f64], mem: &mut HostMemory) -> AdmmRun;
    /// A cold memory of the right size and precision.
    fn memory(&self) -> HostMemory;
}

/// [`VecMemory`] of the table precision.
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
pub trait MemoryOf: FromF64 + Scalar {
    /// Cold memory of this precision.
    fn cold(nv: usize, nr: usize, ns: usize, nx: usize) -> HostMemory;
    /// The memory of this precision inside `m`, if it is one.
    fn of(m: &mut HostMemory) -> Option<&mut VecMemory<Self>>;
}
impl MemoryOf for f32 {
    fn cold(nv: usize, nr: usize, ns: usize, nx: usize) -> HostMemory {
        HostMemory::F32(VecMemory::new(nv, nr, ns, nx))
    }
    fn of(m: &mut HostMemory) -> Option<&mut VecMemory<f32>> {
        match m {
            HostMemory::F32(v) => Some(v),
            HostMemory::F64(_) => None,
        }
    }
}
impl MemoryOf for f64 {
    fn cold(nv: usize, nr: usize, ns: usize, nx: usize) -> HostMemory {
        HostMemory::F64(VecMemory::new(nv, nr, ns, nx))
    }
    fn of(m: &mut HostMemory) -> Option<&mut VecMemory<f64>> {
        match m {
            HostMemory::F64(v) => Some(v),
            HostMemory::F32(_) => None,
        }
    }
}

impl<T: MemoryOf, const NU: usize, const NC: usize> OwnedMpc<T, NU, NC> {
    fn inputs(x: &[f64], x_ref: &[f64]) -> (Vec<T>, Vec<T>) {
        (
            x.iter().map(|v| T::from_f64(*v)).collect(),
            x_ref.iter().map(|v| T::from_f64(*v)).collect(),
        )
    }

    fn plan(&self, mem: &mut VecMemory<T>) -> Vec<Vec<f64>> {
        let mpc = self.mpc();
        (0..self.horizon)
            .filter_map(|j| mpc.planned_correction(mem, j))
            .map(|c| c.iter().map(|v| v.to_f64()).collect())
            .collect()
    }
}

fn invalid(nu: usize) -> AdmmRun {
    AdmmRun {
        u0: vec![f64::NAN; nu],
        plan: Vec::new(),
        solve: MpcSolve {
            status: Status::INVALID_TABLE,
            iterations: 0,
        },
    }
}

impl<T: MemoryOf, const NU: usize, const NC: usize> AdmmRunner for OwnedMpc<T, NU, NC> {
    fn run(
        &self,
        x: &[f64],
        x_ref: &[f64],
        mem: &mut HostMemory,
        mut observe: Option<Observer<'_>>,
    ) -> AdmmRun {
        let mpc = self.mpc();
        let (xs, rs) = Self::inputs(x, x_ref);
        let Some(m) = T::of(mem) else {
            return invalid(NU);
        };
        let mut u = [T::ZERO; NU];
        let solve = match observe.as_mut() {
            None => mpc.solve(&xs, &rs, m, &mut u),
            Some(f) => {
                let d: Vec<f64> = self.input_scale.iter().map(|v| v.to_f64()).collect();
                let mut obs = |k: u32, du0: &[T; NU], plan: &[T]| {
                    let p = self.project(du0);
                    let p64: [f64; NU] = core::array::from_fn(|j| p[j].to_f64());
                    let c: Vec<f64> = plan.iter().zip(&d).map(|(x, s)| x.to_f64() * s).collect();
                    f(k, &p64, &c)
                };
                mpc.solve_observed(&xs, &rs, m, &mut u, Some(&mut obs))
            }
        };
        AdmmRun {
            u0: u.iter().map(|v| v.to_f64()).collect(),
            plan: self.plan(m),
            solve,
        }
    }

    fn apply(&self, x: &[f64], x_ref: &[f64], mem: &mut HostMemory) -> AdmmRun {
        let mpc = self.mpc();
        let (xs, rs) = Self::inputs(x, x_ref);
        let Some(m) = T::of(mem) else {
            return invalid(NU);
        };
        let mut u = [T::ZERO; NU];
        let status = mpc.apply(&xs, &rs, m, &mut u);
        AdmmRun {
            u0: u.iter().map(|v| v.to_f64()).collect(),
            plan: self.plan(m),
            solve: MpcSolve {
                status,
                iterations: 0,
            },
        }
    }

    fn memory(&self) -> HostMemory {
        let (nv, nr, ns, nx) = self.dims;
        T::cold(nv, nr, ns, nx)
    }
}

/// Largest input count the host runner supports.
pub const MAX_NU: usize = 8;
/// Largest actuator row count the host runner supports.
pub const MAX_NC: usize = 16;

/// The runtime's ADMM over `t`, in precision `T`, for the QP's dimensions
/// (any state count up to 255 and horizon; at most [`MAX_NU`] inputs and
/// [`MAX_NC`] actuator rows).
pub fn runner<T: MemoryOf>(
    qp: &BlockedQp,
    t: &AdmmTables,
    x_trim: &[f64],
    u_trim: &[f64],
    limits: Limits<'_>,
) -> Result<Box<dyn AdmmRunner>, MpcError> {
    let nc = qp.input_b.len();
    let too_large = || MpcError::TooLarge {
        nx: qp.nx,
        nu: qp.nu,
        nc,
    };
    if nc == 0 || nc > MAX_NC || qp.nx > 255 {
        return Err(too_large());
    }
    fn boxed<T: MemoryOf, const NU: usize>(
        qp: &BlockedQp,
        t: &AdmmTables,
        x_trim: &[f64],
        u_trim: &[f64],
        limits: Limits<'_>,
    ) -> Result<Box<dyn AdmmRunner>, MpcError> {
        Ok(Box::new(OwnedMpc::<T, NU, MAX_NC>::new(
            qp, t, x_trim, u_trim, limits,
        )?))
    }
    match qp.nu {
        1 => boxed::<T, 1>(qp, t, x_trim, u_trim, limits),
        2 => boxed::<T, 2>(qp, t, x_trim, u_trim, limits),
        3 => boxed::<T, 3>(qp, t, x_trim, u_trim, limits),
        4 => boxed::<T, 4>(qp, t, x_trim, u_trim, limits),
        5 => boxed::<T, 5>(qp, t, x_trim, u_trim, limits),
        6 => boxed::<T, 6>(qp, t, x_trim, u_trim, limits),
        7 => boxed::<T, 7>(qp, t, x_trim, u_trim, limits),
        8 => boxed::<T, 8>(qp, t, x_trim, u_trim, limits),
        _ => Err(too_large()),
    }
}
