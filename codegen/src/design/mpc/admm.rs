//! The ADMM tables the target runs on, and host access to the runtime's
//! ADMM (the same code the firmware runs) over them.

use super::condense::CondensedQp;
use super::MpcError;
use crate::dense;
use faer::Mat;
use gainsched_runtime::{
    AdmmMemory, AdmmParts, AdmmSettings, InputConstraints, Mpc, MpcSolve, Scalar, Status,
};

/// The scaled problem and the precomputed ADMM matrices (`f64`; rounded to
/// the table precision when emitted or run).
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
    /// `M = (H~ + sigma I + rho C~'C~)^-1`, `N nu x N nu`, symmetric.
    pub kkt_inverse: Mat<f64>,
    /// `-M F~`, `N nu x nx`.
    pub state_gain: Mat<f64>,
    /// `-H~^-1 F~`, `N nu x nx`: the unconstrained optimum (cold start).
    pub unconstrained_gain: Mat<f64>,
    /// `rho`.
    pub rho: f64,
    /// `sigma`.
    pub sigma: f64,
    /// `alpha`.
    pub alpha: f64,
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

/// Builds the tables for `rho`, `sigma`, `alpha` and `iterations`.
pub fn tables(
    qp: &CondensedQp,
    rho: f64,
    sigma: f64,
    alpha: f64,
    iterations: u32,
) -> Result<AdmmTables, MpcError> {
    if !(rho.is_finite() && rho > 0.0 && sigma >= 0.0 && alpha > 0.0 && alpha < 2.0) {
        return Err(MpcError::Settings(format!(
            "rho = {rho}, sigma = {sigma}, alpha = {alpha}: need rho > 0, sigma >= 0, 0 < alpha < 2"
        )));
    }
    let (d, e) = scaling(qp);
    let (nu, nc, nv) = (qp.nu, qp.nc, qp.nv());
    let dv = |i: usize| d[i % nu];
    let stage_rows = Mat::from_fn(nc, nu, |i, j| e[i] * qp.stage_g[(i, j)] * d[j]);
    let stage_bounds: Vec<f64> = (0..nc).map(|i| e[i] * qp.stage_upper[i]).collect();
    // C~'C~ per stage: nu x nu, the same on every diagonal block.
    let ctc = dense::mul_tn(stage_rows.as_ref(), stage_rows.as_ref());
    let kkt = Mat::from_fn(nv, nv, |r, c| {
        let mut v = dv(r) * qp.h[(r, c)] * dv(c);
        if r / nu == c / nu {
            v += rho * ctc[(r % nu, c % nu)];
        }
        if r == c {
            v += sigma;
        }
        v
    });
    let lu = dense::Lu::new(kkt.as_ref()).map_err(|_| MpcError::NotPositiveDefinite)?;
    let kkt_inverse = dense::symmetrize(lu.inverse().as_ref());
    let f_scaled = Mat::from_fn(nv, qp.nx, |r, c| dv(r) * qp.f[(r, c)]);
    let state_gain = dense::scale(
        dense::mul(kkt_inverse.as_ref(), f_scaled.as_ref()).as_ref(),
        -1.0,
    );
    let h_scaled = Mat::from_fn(nv, nv, |r, c| dv(r) * qp.h[(r, c)] * dv(c));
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
    Ok(AdmmTables {
        input_scale: d,
        stage_rows,
        stage_bounds,
        kkt_inverse,
        state_gain,
        unconstrained_gain,
        rho,
        sigma,
        alpha,
        iterations,
    })
}

/// Conversion from the design's `f64` to a table scalar (round to nearest).
pub trait FromF64: Scalar + Send + Sync {
    /// `v` rounded to `Self`.
    fn from_f64(v: f64) -> Self;
}
impl FromF64 for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}
impl FromF64 for f64 {
    fn from_f64(v: f64) -> Self {
        v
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
    stage_rows: [[T; NU]; NC],
    stage_bounds: [T; NC],
    kkt_inverse: Vec<T>,
    state_gain: Vec<T>,
    unconstrained_gain: Vec<T>,
    settings: AdmmSettings<T>,
    horizon: usize,
    nx: usize,
}

/// The limits `G u <= h` of a QP's stage, absolute: `h = b + G u_trim` is
/// not stored, so the caller passes them.
#[derive(Debug, Clone, Copy)]
pub struct Limits<'a> {
    /// `G`, `nc x nu`.
    pub g: &'a Mat<f64>,
    /// `h`.
    pub h: &'a [f64],
}

impl<T: FromF64, const NX: usize, const NU: usize, const NC: usize> OwnedMpc<T, NX, NU, NC> {
    /// Rounds the tables to `T`. Fails when the dimensions do not fit
    /// (`nx > NX`, or `nu`, `nc` other than `NU`, `NC`).
    pub fn new(
        qp: &CondensedQp,
        t: &AdmmTables,
        x_trim: &[f64],
        u_trim: &[f64],
        limits: Limits<'_>,
    ) -> Result<Self, MpcError> {
        if qp.nx > NX || qp.nu != NU || qp.nc != NC || x_trim.len() != qp.nx {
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
            let mut out = vec![T::ZERO; nv * NX];
            for r in 0..nv {
                for j in 0..qp.nx {
                    out[r * NX + j] = c(m[(r, j)]);
                }
            }
            out
        };
        Ok(Self {
            x_trim: xt,
            u_trim: arr(&|j| u_trim[j]),
            constraints: InputConstraints {
                g: core::array::from_fn(|i| core::array::from_fn(|j| c(limits.g[(i, j)]))),
                h: core::array::from_fn(|i| c(limits.h[i])),
            },
            input_scale: arr(&|j| t.input_scale[j]),
            stage_rows: core::array::from_fn(|i| core::array::from_fn(|j| c(t.stage_rows[(i, j)]))),
            stage_bounds: core::array::from_fn(|i| c(t.stage_bounds[i])),
            kkt_inverse: (0..nv * nv)
                .map(|k| c(t.kkt_inverse[(k / nv, k % nv)]))
                .collect(),
            state_gain: padded(&t.state_gain),
            unconstrained_gain: padded(&t.unconstrained_gain),
            settings: AdmmSettings {
                rho: c(t.rho),
                rho_inv: c(1.0 / t.rho),
                sigma: c(t.sigma),
                alpha: c(t.alpha),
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
            stage_rows: self.stage_rows,
            stage_bounds: self.stage_bounds,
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
    v: Vec<T>,
    z: Vec<T>,
    y: Vec<T>,
    w: Vec<T>,
    rhs: Vec<T>,
    vt: Vec<T>,
    warm: bool,
}

impl<T: Scalar> VecMemory<T> {
    /// Cold memory for `nv` variables and `nz` rows.
    pub fn new(nv: usize, nz: usize) -> Self {
        Self {
            v: vec![T::ZERO; nv],
            z: vec![T::ZERO; nz],
            y: vec![T::ZERO; nz],
            w: vec![T::ZERO; nv],
            rhs: vec![T::ZERO; nv],
            vt: vec![T::ZERO; nv],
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
            v: &mut self.v,
            z: &mut self.z,
            y: &mut self.y,
            w: &mut self.w,
            rhs: &mut self.rhs,
            vt: &mut self.vt,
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
    fn cold(nv: usize, nz: usize) -> HostMemory;
    /// The memory of this precision inside `m`, if it is one.
    fn of(m: &mut HostMemory) -> Option<&mut VecMemory<Self>>;
}
impl MemoryOf for f32 {
    fn cold(nv: usize, nz: usize) -> HostMemory {
        HostMemory::F32(VecMemory::new(nv, nz))
    }
    fn of(m: &mut HostMemory) -> Option<&mut VecMemory<f32>> {
        match m {
            HostMemory::F32(v) => Some(v),
            HostMemory::F64(_) => None,
        }
    }
}
impl MemoryOf for f64 {
    fn cold(nv: usize, nz: usize) -> HostMemory {
        HostMemory::F64(VecMemory::new(nv, nz))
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
            Some(f) => mpc.solve_observed(&xs, &rs, m, &mut u, |k, du0| {
                let p = self.project(du0);
                let p64: [f64; NU] = core::array::from_fn(|j| p[j].to_f64());
                f(k, &p64)
            }),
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
        T::cold(self.horizon * NU, self.horizon * NC)
    }
}

/// Largest state count the run-time-sized host runner supports.
pub const MAX_NX: usize = 16;
/// Largest input count the host runner supports.
pub const MAX_NU: usize = 4;
/// Largest constraint row count the host runner supports.
pub const MAX_NC: usize = 10;

fn by_nc<T: MemoryOf, const NU: usize>(
    qp: &CondensedQp,
    t: &AdmmTables,
    x_trim: &[f64],
    u_trim: &[f64],
    limits: Limits<'_>,
) -> Result<Box<dyn AdmmRunner>, MpcError> {
    macro_rules! arms {
        ($($nc:literal),*) => {
            match qp.nc {
                $($nc => Ok(Box::new(OwnedMpc::<T, MAX_NX, NU, $nc>::new(qp, t, x_trim, u_trim, limits)?)),)*
                _ => Err(MpcError::TooLarge { nx: qp.nx, nu: qp.nu, nc: qp.nc }),
            }
        };
    }
    arms!(1, 2, 3, 4, 5, 6, 7, 8, 9, 10)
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
        1 => by_nc::<T, 1>(qp, t, x_trim, u_trim, limits),
        2 => by_nc::<T, 2>(qp, t, x_trim, u_trim, limits),
        3 => by_nc::<T, 3>(qp, t, x_trim, u_trim, limits),
        4 => by_nc::<T, 4>(qp, t, x_trim, u_trim, limits),
        _ => Err(MpcError::TooLarge {
            nx: qp.nx,
            nu: qp.nu,
            nc: qp.nc,
        }),
    }
}
