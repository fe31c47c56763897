//! The runtime's scheduled MPC (`gainsched_runtime::ScheduledMpc`) over
//! in-memory tables, in the table precision, with its law from the gain
//! schedule's tables through the runtime's own interpolation: the code and
//! the numbers the firmware runs.
//!
//! The host pads the scheduling point to 4 axes with constant axes (one
//! breakpoint each): a constant axis adds no corner and no weight factor,
//! so the interpolation's operations, and its bits, are those of the
//! firmware's exact axis count.

use super::admm::{AdmmRun, HostMemory, MemoryOf, OwnedMpc, MAX_NC, MAX_NU};
use super::{MpcDesign, MpcError};
use crate::limits::FromF64;
use faer::Mat;
use gainsched_runtime::{interpolate, Law, MpcSolve, ScheduledMpc, Status, Varies};

/// The gain schedule the scheduled MPC corrects: its axes (SI) and, per
/// node (last axis fastest), `K`, the trim state and the trim input.
#[derive(Debug, Clone)]
pub struct LawTable {
    /// Breakpoints per axis, SI.
    pub axes: Vec<Vec<f64>>,
    /// `K` per node, `nu x nx`.
    pub gain: Vec<Mat<f64>>,
    /// Trim state per node.
    pub x_trim: Vec<Vec<f64>>,
    /// Trim input per node.
    pub u_trim: Vec<Vec<f64>>,
}

/// What the runner is built from: a scheduled MPC's tables.
pub struct RunnerInput<'a> {
    /// The centre node's design (the shared tables and settings).
    pub centre: &'a MpcDesign,
    /// The tables stored per node.
    pub varies: Varies,
    /// The MPC grid's breakpoints per axis, SI.
    pub axes: &'a [Vec<f64>],
    /// Every node's varying tables, node-major.
    pub nodes: Vec<f64>,
    /// The law.
    pub law: &'a LawTable,
}

/// Axes the host runner interpolates over (the runtime's maximum).
pub const HOST_AXES: usize = 4;

/// The scheduled MPC on the host, for any supported size.
pub trait ScheduledRunner: Send + Sync {
    /// A solve at scheduling point `s` (one value per axis, SI).
    fn run(&self, s: &[f64], x: &[f64], x_ref: &[f64], mem: &mut ScheduledMemory) -> AdmmRun;
    /// The input between solves at `s` (the law there, the last plan).
    fn apply(&self, s: &[f64], x: &[f64], x_ref: &[f64], mem: &mut ScheduledMemory) -> AdmmRun;
    /// Cold memory: the ADMM's and the interpolation buffer.
    fn memory(&self) -> ScheduledMemory;
}

/// The memory of a [`ScheduledRunner`].
#[derive(Debug, Clone)]
pub struct ScheduledMemory {
    /// The ADMM's.
    pub admm: HostMemory,
    blend32: Vec<f32>,
    blend64: Vec<f64>,
}

/// A precision whose interpolation buffer [`ScheduledMemory`] holds.
pub trait BlendOf: MemoryOf {
    /// The buffer of this precision.
    fn blend(m: &mut ScheduledMemory) -> (&mut HostMemory, &mut Vec<Self>);
}
impl BlendOf for f32 {
    fn blend(m: &mut ScheduledMemory) -> (&mut HostMemory, &mut Vec<f32>) {
        (&mut m.admm, &mut m.blend32)
    }
}
impl BlendOf for f64 {
    fn blend(m: &mut ScheduledMemory) -> (&mut HostMemory, &mut Vec<f64>) {
        (&mut m.admm, &mut m.blend64)
    }
}

/// The law's tables in `T`, padded to [`HOST_AXES`].
struct OwnedLaw<T> {
    axes: Vec<Vec<T>>,
    gain: Vec<T>,
    x_trim: Vec<T>,
    u_trim: Vec<T>,
    nx: usize,
}

impl<T: FromF64 + Copy> OwnedLaw<T> {
    fn new(l: &LawTable) -> Self {
        let c = T::from_f64;
        let mut axes: Vec<Vec<T>> = l
            .axes
            .iter()
            .map(|a| a.iter().map(|v| c(*v)).collect())
            .collect();
        axes.resize(HOST_AXES, vec![c(0.0)]);
        let nx = l.x_trim.first().map_or(0, Vec::len);
        Self {
            axes,
            gain: l
                .gain
                .iter()
                .flat_map(|k| {
                    (0..k.nrows())
                        .flat_map(move |i| (0..k.ncols()).map(move |j| k[(i, j)]))
                        .collect::<Vec<_>>()
                })
                .map(c)
                .collect(),
            x_trim: l.x_trim.iter().flatten().map(|v| c(*v)).collect(),
            u_trim: l.u_trim.iter().flatten().map(|v| c(*v)).collect(),
            nx,
        }
    }
}

fn pad<T: FromF64 + Copy>(s: &[f64]) -> [T; HOST_AXES] {
    core::array::from_fn(|i| T::from_f64(s.get(i).copied().unwrap_or(0.0)))
}

fn axes_ref<T>(a: &[Vec<T>]) -> [&[T]; HOST_AXES] {
    core::array::from_fn(|i| a.get(i).map_or(&[][..], |v| v.as_slice()))
}

/// The runtime's scheduled MPC over owned tables.
struct Owned<T, const NU: usize> {
    /// The centre node's full tables; the shared part is these with the
    /// varying tables emptied.
    base: OwnedMpc<T, NU, MAX_NC>,
    varies: Varies,
    axes: Vec<Vec<T>>,
    nodes: Vec<T>,
    law: OwnedLaw<T>,
    node_len: usize,
}

impl<T: BlendOf, const NU: usize> Owned<T, NU> {
    fn mpc(&self) -> ScheduledMpc<'_, T, NU, MAX_NC, HOST_AXES> {
        let mut shared = self.base.mpc();
        let empty: &[T] = &[];
        for i in 0..7 {
            if self.varies.has(i) {
                match i {
                    0 => shared.input_scale = empty,
                    1 => shared.row_scale = empty,
                    2 => shared.penalty = empty,
                    3 => shared.signal_gain = empty,
                    4 => shared.signal_state = empty,
                    5 => shared.kkt_inverse = empty,
                    _ => shared.hessian_factor = empty,
                }
            }
        }
        ScheduledMpc {
            format_version: gainsched_runtime::FORMAT_VERSION,
            axes: axes_ref(&self.axes),
            varies: self.varies,
            nodes: &self.nodes,
            shared,
        }
    }

    /// The law at `s`: gain, trims (the runtime's interpolation).
    fn law_at(&self, s: &[T; HOST_AXES]) -> (Vec<T>, Vec<T>, [T; NU], Status) {
        let l = &self.law;
        let axes = axes_ref(&l.axes);
        let mut gain = vec![T::from_f64(0.0); NU * l.nx];
        let mut xt = vec![T::from_f64(0.0); l.nx];
        let mut ut = vec![T::from_f64(0.0); NU];
        let st = interpolate(&axes, s, &l.gain, &mut gain)
            | interpolate(&axes, s, &l.x_trim, &mut xt)
            | interpolate(&axes, s, &l.u_trim, &mut ut);
        let u: [T; NU] = core::array::from_fn(|j| ut[j]);
        (gain, xt, u, st)
    }

    fn finish(&self, u: [T; NU], solve: MpcSolve, mem: &mut HostMemory, blend: &[T]) -> AdmmRun {
        let m = self.mpc();
        let (gain, xt) = (
            vec![T::from_f64(0.0); NU * self.law.nx],
            vec![T::from_f64(0.0); self.law.nx],
        );
        let law = Law {
            gain: &gain,
            x_trim: &xt,
            u_trim: u,
        };
        let plan = match (T::of(mem), m.with_law(&law, blend)) {
            (Some(v), Some(mpc)) => (0..mpc.horizon)
                .filter_map(|j| mpc.planned_correction(v, j))
                .map(|c| c.iter().map(|x| x.to_f64()).collect())
                .collect(),
            _ => Vec::new(),
        };
        AdmmRun {
            u0: u.iter().map(|v| v.to_f64()).collect(),
            plan,
            solve,
        }
    }

    fn call(
        &self,
        s: &[f64],
        x: &[f64],
        x_ref: &[f64],
        mem: &mut ScheduledMemory,
        solve: bool,
    ) -> AdmmRun {
        let sv: [T; HOST_AXES] = pad(s);
        let (gain, xt, ut, law_status) = self.law_at(&sv);
        let law = Law {
            gain: &gain,
            x_trim: &xt,
            u_trim: ut,
        };
        let xs: Vec<T> = x.iter().map(|v| T::from_f64(*v)).collect();
        let rs: Vec<T> = x_ref.iter().map(|v| T::from_f64(*v)).collect();
        let (admm, blend) = T::blend(mem);
        if blend.len() != self.node_len {
            *blend = vec![T::from_f64(0.0); self.node_len];
        }
        let Some(m) = T::of(admm) else {
            return AdmmRun {
                u0: vec![f64::NAN; NU],
                plan: Vec::new(),
                solve: MpcSolve {
                    status: Status::INVALID_TABLE,
                    iterations: 0,
                },
            };
        };
        let mpc = self.mpc();
        let mut u = [T::from_f64(0.0); NU];
        let project = gainsched_runtime::InputConstraints::<T, NU, MAX_NC>::project;
        let mut r = if solve {
            mpc.solve_with(&sv, &law, &xs, &rs, m, blend, &mut u, project)
        } else {
            MpcSolve {
                status: mpc.apply_with(&law, &xs, &rs, m, blend, &mut u, project),
                iterations: 0,
            }
        };
        r.status |= law_status;
        self.finish(u, r, admm, blend)
    }
}

impl<T: BlendOf, const NU: usize> ScheduledRunner for Owned<T, NU> {
    fn run(&self, s: &[f64], x: &[f64], x_ref: &[f64], mem: &mut ScheduledMemory) -> AdmmRun {
        self.call(s, x, x_ref, mem, true)
    }

    fn apply(&self, s: &[f64], x: &[f64], x_ref: &[f64], mem: &mut ScheduledMemory) -> AdmmRun {
        self.call(s, x, x_ref, mem, false)
    }

    fn memory(&self) -> ScheduledMemory {
        ScheduledMemory {
            admm: super::admm::AdmmRunner::memory(&self.base),
            blend32: Vec::new(),
            blend64: Vec::new(),
        }
    }
}

fn boxed<T: BlendOf, const NU: usize>(
    d: &RunnerInput<'_>,
) -> Result<Box<dyn ScheduledRunner>, MpcError> {
    let c = d.centre;
    let base = OwnedMpc::<T, NU, MAX_NC>::new(&c.qp, &c.admm, &c.x_trim, &c.u_trim, c.limits())?;
    let varies = d.varies;
    let nodes: Vec<T> = d.nodes.iter().map(|v| T::from_f64(*v)).collect();
    let mut axes: Vec<Vec<T>> = d
        .axes
        .iter()
        .map(|a| a.iter().map(|v| T::from_f64(*v)).collect())
        .collect();
    axes.resize(HOST_AXES, vec![T::from_f64(0.0)]);
    let o = Owned::<T, NU> {
        base,
        varies,
        axes,
        nodes,
        law: OwnedLaw::new(d.law),
        node_len: 0,
    };
    let node_len = o
        .mpc()
        .node_len()
        .ok_or_else(|| MpcError::Settings("the scheduled MPC's tables are inconsistent".into()))?;
    Ok(Box::new(Owned { node_len, ..o }))
}

/// The runtime's scheduled MPC over `d`'s tables in precision `T`.
pub fn scheduled_runner<T: BlendOf>(
    d: &RunnerInput<'_>,
) -> Result<Box<dyn ScheduledRunner>, MpcError> {
    let c = d.centre;
    let (nu, nc) = (c.qp.nu, c.qp.input_b.len());
    if nu == 0 || nu > MAX_NU || nc == 0 || nc > MAX_NC || d.axes.len() > HOST_AXES {
        return Err(MpcError::TooLarge {
            nx: c.qp.nx,
            nu,
            nc,
        });
    }
    match nu {
        1 => boxed::<T, 1>(d),
        2 => boxed::<T, 2>(d),
        3 => boxed::<T, 3>(d),
        4 => boxed::<T, 4>(d),
        5 => boxed::<T, 5>(d),
        6 => boxed::<T, 6>(d),
        7 => boxed::<T, 7>(d),
        _ => boxed::<T, 8>(d),
    }
}
