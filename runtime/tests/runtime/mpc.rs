//! `Mpc::solve`, the OSQP-style ADMM over the blocked MPC's tables, against
//! closed forms and enumerated KKT points of small QPs. The tables are built
//! here, in f64, from a small model (the prediction `y = S c + T dx` of the
//! pre-stabilized loop over move blocks, the cost `H`, the stage polytopes,
//! scalings `D` and `e`, and `(H~ + sigma I + rho A~'A~)^-1` by Gaussian
//! elimination), then rounded to f32 or kept; the references solve the
//! unscaled QP in the corrections `c` by enumerating active sets. Also:
//! infeasible hard rows, fallbacks, invalid tables and memory, `apply`,
//! `planned_correction`, determinism, property tests of the constraint
//! guarantee, and the shipped RoboFly MPC.

#![allow(clippy::needless_range_loop)]

use std::array::from_fn;

use gainsched_runtime::{
    AdmmMemory, AdmmParts, AdmmSettings, AdmmWorkspace, InputConstraints, Mpc, MpcDims, MpcSolve,
    Scalar, Status, FORMAT_VERSION,
};
use proptest::prelude::*;

use crate::support::{brute_force_projection, dot, leak, Rng};

/// The generated RoboFly module, MPC included.
#[allow(dead_code)]
mod envelope {
    include!("../../../schedules/robofly_envelope.rs");
}

type Mat = Vec<Vec<f64>>;

/// `f32` or `f64`, printable.
trait Num: Scalar + std::fmt::Debug {}
impl<T: Scalar + std::fmt::Debug> Num for T {}

/// Solves `a X = b` (`n x n`, `n x m`) by Gaussian elimination with partial
/// pivoting; `None` if a pivot is below `1e-12` times the largest entry.
fn gauss(mut a: Mat, mut b: Mat) -> Option<Mat> {
    let n = a.len();
    let scale = a.iter().flatten().fold(1e-300f64, |m, x| m.max(x.abs()));
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-12 * scale {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        let (pa, pb) = (a[c].clone(), b[c].clone());
        for (ar, br) in a.iter_mut().zip(b.iter_mut()).skip(c + 1) {
            let f = ar[c] / pa[c];
            ar.iter_mut().zip(&pa).for_each(|(x, y)| *x -= f * y);
            br.iter_mut().zip(&pb).for_each(|(x, y)| *x -= f * y);
        }
    }
    for c in (0..n).rev() {
        let mut row = b[c].clone();
        for (akc, bk) in a[c].iter().zip(&b).skip(c + 1) {
            row.iter_mut().zip(bk).for_each(|(x, y)| *x -= akc * y);
        }
        b[c] = row.iter().map(|x| x / a[c][c]).collect();
    }
    Some(b)
}

/// The `n x m` matrix of `f(i, j)`.
fn mat(n: usize, m: usize, mut f: impl FnMut(usize, usize) -> f64) -> Mat {
    (0..n).map(|i| (0..m).map(|j| f(i, j)).collect()).collect()
}

fn identity(n: usize) -> Mat {
    mat(n, n, |i, j| f64::from(u8::from(i == j)))
}

/// `a b`.
fn mul(a: &Mat, b: &Mat) -> Mat {
    let m = b.first().map_or(0, Vec::len);
    mat(a.len(), m, |i, j| {
        a[i].iter().zip(b).map(|(x, bk)| x * bk[j]).sum::<f64>()
    })
}

fn max_err(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

fn to_f64<T: Scalar>(v: &[T]) -> Vec<f64> {
    v.iter().map(|x| x.to_f64()).collect()
}

const FELL_BACK: Status = Status::NON_FINITE_STATE.union(Status::FALLBACK);
const INFEASIBLE: Status = Status::INFEASIBLE.union(Status::FALLBACK);

const fn solved(status: Status, iterations: u32) -> MpcSolve {
    MpcSolve { status, iterations }
}

/// One call; `u` starts as NaN, so the call must write it.
fn run<T: Scalar, W: AdmmMemory<T> + ?Sized, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NU, NC>,
    x: &[T],
    x_ref: &[T],
    mem: &mut W,
) -> (MpcSolve, [T; NU]) {
    let mut u = [T::from_f32(f32::NAN); NU];
    (t.solve(x, x_ref, mem, &mut u), u)
}

/// One `apply`; `u` starts as NaN.
fn apply<T: Scalar, W: AdmmMemory<T> + ?Sized, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NU, NC>,
    x: &[T],
    x_ref: &[T],
    mem: &mut W,
) -> (Status, [T; NU]) {
    let mut u = [T::from_f32(f32::NAN); NU];
    (t.apply(x, x_ref, mem, &mut u), u)
}

/// The bit patterns of a call's input (f32 or f64 as f64 bits).
fn bits<T: Scalar>(u: &[T]) -> Vec<u64> {
    u.iter().map(|x| x.to_f64().to_bits()).collect()
}

/// The corrections of every block, `None` where there is no plan.
fn plan<T: Scalar, W: AdmmMemory<T> + ?Sized, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NU, NC>,
    mem: &mut W,
) -> Option<Vec<f64>> {
    let mut out = Vec::new();
    for j in 0..t.horizon {
        out.extend(to_f64(&t.planned_correction(mem, j)?));
    }
    Some(out)
}

/// The model a table set is built from: `x+ = A x + B du` per tick, the loop
/// `du = c_j - K dx` over blocks of `blocks[j]` ticks, the cost `1/2 c'Hc`
/// with `H = 2 blkdiag(m_j W)`, stage polytopes over the limited states
/// (`state_rows x <= state_bounds`, absolute) and the inputs (`G u <= h`).
struct Model<const NU: usize, const NC: usize> {
    a: Mat,
    b: Mat,
    k: Mat,
    w: Mat,
    blocks: Vec<usize>,
    limited: Vec<u8>,
    state_rows: Mat,
    state_bounds: Vec<f64>,
    /// Penalty per unit violation of every state row (unscaled); `None`: hard.
    soft: Option<f64>,
    g: [[f64; NU]; NC],
    h: [f64; NC],
    input_rows: usize,
    u_trim: [f64; NU],
}

/// An MPC's QP in f64, in the unscaled corrections `c` (`NV`, stage-major),
/// with the scaling and ADMM settings of its tables.
#[derive(Clone)]
struct Problem<const NU: usize, const NC: usize> {
    blocks: usize,
    x_trim: Vec<f64>,
    u_trim: [f64; NU],
    g: [[f64; NU]; NC],
    h: [f64; NC],
    input_rows: usize,
    /// `K`, `NU x nx`.
    gain: Mat,
    limited: Vec<u8>,
    /// `rs x ns`.
    state_rows: Mat,
    state_bounds: Vec<f64>,
    /// Penalty per unit violation (unscaled) of each soft state row, `N rs`
    /// block-major; `None` for hard rows.
    penalty: Option<Vec<f64>>,
    /// `S`, `N ny x NV`, in `c` (unscaled).
    signal_c: Mat,
    /// `T`, `N ny x nx`.
    signal_x: Mat,
    /// `H` in `c`.
    hess: Mat,
    /// `D`.
    scale: Vec<f64>,
    /// `e`, `NR`.
    row_scale: Vec<f64>,
    rho: f64,
    sigma: f64,
    alpha: f64,
    iterations: u32,
    infeasibility: f64,
}

/// The enumerated optimum: `c`, and per row its kind (0 inactive / below,
/// 1 at the bound, 2 beyond: soft rows only), multiplier and `a'c - b`.
#[derive(Debug)]
struct Optimum {
    c: Vec<f64>,
    kind: Vec<u8>,
    mult: Vec<f64>,
    resid: Vec<f64>,
}

impl<const NU: usize, const NC: usize> Problem<NU, NC> {
    fn nx(&self) -> usize {
        self.x_trim.len()
    }
    fn ns(&self) -> usize {
        self.limited.len()
    }
    fn rs(&self) -> usize {
        self.state_bounds.len()
    }
    fn ny(&self) -> usize {
        self.ns() + NU
    }
    fn rpb(&self) -> usize {
        self.rs() + self.input_rows
    }
    fn nv(&self) -> usize {
        self.blocks * NU
    }
    fn nr(&self) -> usize {
        self.blocks * self.rpb()
    }

    /// The prediction by simulating the loop block by block (state at a
    /// block's start `Phi dx0 + Gam c`), `H = 2 blkdiag(m_j W)`, `D =
    /// diag(H)^(-1/2)`, rows of unit norm in the scaled variables, `rho =
    /// 1`, `sigma = 1e-6`, `alpha = 1.6`.
    fn from_model(m: &Model<NU, NC>) -> Self {
        let nx = m.a.len();
        let n = m.blocks.len();
        let nv = n * NU;
        let ns = m.limited.len();
        let ny = ns + NU;
        let bk = mul(&m.b, &m.k);
        let acl = mat(nx, nx, |i, j| m.a[i][j] - bk[i][j]);
        let mut phi = identity(nx);
        let mut gam = vec![vec![0.0; nv]; nx];
        let mut s = vec![vec![0.0; nv]; n * ny];
        let mut t = vec![vec![0.0; nx]; n * ny];
        for (j, &len) in m.blocks.iter().enumerate() {
            let kg = mul(&m.k, &gam);
            let kp = mul(&m.k, &phi);
            for l in 0..NU {
                let r = j * ny + ns + l;
                s[r] = (0..nv)
                    .map(|c| f64::from(u8::from(c == j * NU + l)) - kg[l][c])
                    .collect();
                t[r] = kp[l].iter().map(|v| -v).collect();
            }
            for _ in 0..len {
                phi = mul(&acl, &phi);
                gam = mul(&acl, &gam);
                for i in 0..nx {
                    for l in 0..NU {
                        gam[i][j * NU + l] += m.b[i][l];
                    }
                }
            }
            for (q, &li) in m.limited.iter().enumerate() {
                s[j * ny + q] = gam[usize::from(li)].clone();
                t[j * ny + q] = phi[usize::from(li)].clone();
            }
        }
        let hess = mat(nv, nv, |r, c| {
            if r / NU == c / NU {
                2.0 * m.blocks[r / NU] as f64 * m.w[r % NU][c % NU]
            } else {
                0.0
            }
        });
        let rs = m.state_bounds.len();
        let mut p = Problem {
            blocks: n,
            x_trim: vec![0.0; nx],
            u_trim: m.u_trim,
            g: m.g,
            h: m.h,
            input_rows: m.input_rows,
            gain: m.k.clone(),
            limited: m.limited.clone(),
            state_rows: m.state_rows.clone(),
            state_bounds: m.state_bounds.clone(),
            penalty: m.soft.map(|mu| vec![mu; n * rs]),
            signal_c: s,
            signal_x: t,
            scale: (0..nv).map(|i| 1.0 / hess[i][i].sqrt()).collect(),
            hess,
            row_scale: vec![],
            rho: 1.0,
            sigma: 1e-6,
            alpha: 1.6,
            iterations: 1000,
            infeasibility: 1e-6,
        };
        p.row_scale = p
            .rows_c()
            .iter()
            .map(|r| {
                let norm = r
                    .iter()
                    .zip(&p.scale)
                    .map(|(a, d)| (a * d) * (a * d))
                    .sum::<f64>()
                    .sqrt();
                if norm > 0.0 {
                    1.0 / norm
                } else {
                    1.0
                }
            })
            .collect();
        p
    }

    /// The rows `a_r` (in `c`, unscaled), block-major: block `j`'s state
    /// rows `g_r' S_j` (limited-state signals), then its input rows.
    fn rows_c(&self) -> Mat {
        let (nv, ns, ny) = (self.nv(), self.ns(), self.ny());
        let s = &self.signal_c;
        let mut a = Vec::new();
        for j in 0..self.blocks {
            for g in &self.state_rows {
                a.push(
                    (0..nv)
                        .map(|c| (0..ns).map(|q| g[q] * s[j * ny + q][c]).sum())
                        .collect(),
                );
            }
            for g in &self.g[..self.input_rows] {
                a.push(
                    (0..nv)
                        .map(|c| (0..NU).map(|l| g[l] * s[j * ny + ns + l][c]).sum())
                        .collect(),
                );
            }
        }
        a
    }

    /// The bounds `b_r` of [`Problem::rows_c`] at `x`, `x_ref`: the state
    /// limit less `g_r' (x_ref + T_j dx)` at the limited states, or `h -
    /// G u_trim` less `g_r' T_j dx` at the input signals.
    fn bounds_c(&self, x: &[f64], x_ref: &[f64]) -> Vec<f64> {
        let (ns, ny) = (self.ns(), self.ny());
        let dx: Vec<f64> = x.iter().zip(x_ref).map(|(a, b)| a - b).collect();
        let td: Vec<f64> = self.signal_x.iter().map(|r| dot(r, &dx)).collect();
        let mut b = Vec::new();
        for j in 0..self.blocks {
            for (g, hb) in self.state_rows.iter().zip(&self.state_bounds) {
                let gx: f64 = (0..ns)
                    .map(|q| g[q] * (x_ref[usize::from(self.limited[q])] + td[j * ny + q]))
                    .sum();
                b.push(hb - gx);
            }
            for (g, hb) in self.g[..self.input_rows].iter().zip(&self.h) {
                let gu: f64 = (0..NU).map(|l| g[l] * td[j * ny + ns + l]).sum();
                b.push(hb - dot(g, &self.u_trim) - gu);
            }
        }
        b
    }

    /// `u_trim - K dx`.
    fn lqr(&self, x: &[f64], x_ref: &[f64]) -> [f64; NU] {
        let dx: Vec<f64> = x.iter().zip(x_ref).map(|(a, b)| a - b).collect();
        from_fn(|l| self.u_trim[l] - dot(&self.gain[l], &dx))
    }

    /// The first input of the corrections `c`, unprojected.
    fn first_input(&self, c: &[f64], x: &[f64], x_ref: &[f64]) -> [f64; NU] {
        let lqr = self.lqr(x, x_ref);
        from_fn(|l| lqr[l] + c[l])
    }

    /// The Euclidean projection onto all `NC` rows of `G u <= h`, by
    /// enumeration (`support::brute_force_projection`).
    fn project(&self, v: &[f64; NU]) -> [f64; NU] {
        let g: Vec<Vec<f64>> = self.g.iter().map(|r| r.to_vec()).collect();
        let p = brute_force_projection(&g, &self.h, v).expect("non-empty polytope");
        from_fn(|l| p[l])
    }

    /// The tables in `T` (rounded by `conv`), exactly as documented in
    /// `runtime/src/mpc.rs`.
    fn table<T: Copy + 'static>(&self, conv: impl Fn(f64) -> T) -> Mpc<'static, T, NU, NC> {
        let (nv, nr, ny, rs, rpb) = (self.nv(), self.nr(), self.ny(), self.rs(), self.rpb());
        let a = self.rows_c();
        let at = mat(nr, nv, |r, c| self.row_scale[r] * a[r][c] * self.scale[c]);
        let kkt = mat(nv, nv, |i, j| {
            let h = self.scale[i] * self.hess[i][j] * self.scale[j];
            let ata: f64 = (0..nr).map(|r| at[r][i] * at[r][j]).sum();
            h + self.sigma * f64::from(u8::from(i == j)) + self.rho * ata
        });
        let inv = gauss(kkt, identity(nv)).expect("regular KKT matrix");
        // S~ by columns: column c (block c / NU) from row (c / NU) ny down
        let mut sg = Vec::new();
        for c in 0..nv {
            for r in 0..self.blocks * ny {
                let v = self.signal_c[r][c] * self.scale[c];
                if r >= (c / NU) * ny {
                    sg.push(conv(v));
                } else {
                    assert_eq!(v, 0.0, "S is block-causal");
                }
            }
        }
        let penalty: Vec<T> = match &self.penalty {
            None => vec![],
            Some(mu) => (0..self.blocks * rs)
                .map(|k| conv(mu[k] / self.row_scale[(k / rs) * rpb + k % rs]))
                .collect(),
        };
        // L with (D H D)_j^-1 = L L' per block (the polish's metric)
        let mut factor = Vec::new();
        for j in 0..self.blocks {
            let blk = mat(NU, NU, |r, c| {
                let (i, k) = (j * NU + r, j * NU + c);
                self.scale[i] * self.hess[i][k] * self.scale[k]
            });
            let inv = gauss(blk, identity(NU)).expect("regular Hessian block");
            let mut l = mat(NU, NU, |_, _| 0.0);
            for c in 0..NU {
                let d = inv[c][c] - (0..c).map(|k| l[c][k] * l[c][k]).sum::<f64>();
                l[c][c] = d.sqrt();
                for r in c + 1..NU {
                    let v = inv[r][c] - (0..c).map(|k| l[r][k] * l[c][k]).sum::<f64>();
                    l[r][c] = v / l[c][c];
                }
            }
            factor.extend(l.iter().flatten().copied());
        }
        let vec = |v: &[f64]| leak(v.iter().map(|x| conv(*x)).collect());
        let flat = |m: &Mat| leak(m.iter().flatten().map(|x| conv(*x)).collect());
        let slack: [f64; NC] = from_fn(|l| self.h[l] - dot(&self.g[l], &self.u_trim));
        Mpc {
            format_version: FORMAT_VERSION,
            horizon: self.blocks,
            x_trim: vec(&self.x_trim),
            u_trim: self.u_trim.map(&conv),
            constraints: InputConstraints {
                g: self.g.map(|r| r.map(&conv)),
                h: self.h.map(&conv),
            },
            input_rows: self.input_rows,
            gain: flat(&self.gain),
            input_scale: vec(&self.scale),
            limited: leak(self.limited.clone()),
            state_rows: flat(&self.state_rows),
            state_bounds: vec(&self.state_bounds),
            input_slack: slack.map(&conv),
            row_scale: vec(&self.row_scale),
            hessian_factor: vec(&factor),
            penalty: leak(penalty),
            signal_gain: leak(sg),
            signal_state: flat(&self.signal_x),
            kkt_inverse: flat(&inv),
            settings: AdmmSettings {
                rho: conv(self.rho),
                inv_rho: conv(1.0 / self.rho),
                sigma: conv(self.sigma),
                alpha: conv(self.alpha),
                iterations: self.iterations,
                infeasibility: conv(self.infeasibility),
            },
        }
    }

    /// The exact optimum of `1/2 c'Hc + sum_soft mu_r max(0, a_r'c - b_r)`
    /// subject to the hard rows, by enumerating every row's case (hard:
    /// inactive or active; soft: below, at or beyond its bound) with at most
    /// `NV` equalities, solving the KKT system of each and keeping the first
    /// point that satisfies all the conditions (multipliers `>= 0`, `<= mu_r`
    /// at a soft bound; unique `c` since `H` is positive definite). `None`:
    /// the hard rows cannot be met.
    fn enumerate(&self, x: &[f64], x_ref: &[f64]) -> Option<Optimum> {
        let (a, b) = (self.rows_c(), self.bounds_c(x, x_ref));
        let (nv, nr, rs, rpb) = (self.nv(), self.nr(), self.rs(), self.rpb());
        let mu: Vec<Option<f64>> = (0..nr)
            .map(|r| {
                let (j, i) = (r / rpb, r % rpb);
                match &self.penalty {
                    Some(p) if i < rs => Some(p[j * rs + i]),
                    _ => None,
                }
            })
            .collect();
        let cases: Vec<u8> = mu.iter().map(|m| if m.is_some() { 3 } else { 2 }).collect();
        let mut kind = vec![0u8; nr];
        loop {
            let eq: Vec<usize> = (0..nr).filter(|&r| kind[r] == 1).collect();
            if eq.len() <= nv {
                let n = nv + eq.len();
                let mut k = vec![vec![0.0; n]; n];
                let mut rhs = vec![vec![0.0]; n];
                for i in 0..nv {
                    k[i][..nv].copy_from_slice(&self.hess[i]);
                }
                for r in 0..nr {
                    if kind[r] == 2 {
                        let m = mu[r].unwrap_or(0.0);
                        for i in 0..nv {
                            rhs[i][0] -= m * a[r][i];
                        }
                    }
                }
                for (e, &r) in eq.iter().enumerate() {
                    for i in 0..nv {
                        k[nv + e][i] = a[r][i];
                        k[i][nv + e] = a[r][i];
                    }
                    rhs[nv + e][0] = b[r];
                }
                if let Some(sol) = gauss(k, rhs) {
                    let c: Vec<f64> = sol[..nv].iter().map(|s| s[0]).collect();
                    let tol = 1e-9 * (1.0 + max_abs(&c) + max_abs(&b));
                    let resid: Vec<f64> = (0..nr).map(|r| dot(&a[r], &c) - b[r]).collect();
                    let mut mult = vec![0.0; nr];
                    for (e, &r) in eq.iter().enumerate() {
                        mult[r] = sol[nv + e][0];
                    }
                    let ok = (0..nr).all(|r| match kind[r] {
                        0 => resid[r] <= tol,
                        2 => resid[r] >= -tol,
                        _ => mult[r] >= -tol && mu[r].is_none_or(|m| mult[r] <= m + tol),
                    });
                    if ok {
                        for r in 0..nr {
                            if kind[r] == 2 {
                                mult[r] = mu[r].unwrap_or(0.0);
                            }
                        }
                        return Some(Optimum {
                            c,
                            kind: kind.clone(),
                            mult,
                            resid,
                        });
                    }
                }
            }
            // next case vector
            let mut r = 0;
            loop {
                if r == nr {
                    return None;
                }
                kind[r] += 1;
                if kind[r] < cases[r] {
                    break;
                }
                kind[r] = 0;
                r += 1;
            }
        }
    }

    /// The flags the optimum implies: `STATE_LIMITED` when a state row of
    /// any block is at or beyond its bound, `LIMITED` when an input row of
    /// block 0 is; `None` when a row is too close to call (weakly active or
    /// nearly active).
    fn flags(&self, o: &Optimum) -> Option<Status> {
        let (rs, rpb) = (self.rs(), self.rpb());
        let mut status = Status::EMPTY;
        for r in 0..self.nr() {
            let i = r % rpb;
            let active = match o.kind[r] {
                0 => false,
                1 => o.mult[r] > 1e-7,
                _ => o.resid[r] > 1e-7,
            };
            let inactive = o.kind[r] == 0 && o.resid[r] < -1e-6;
            if i < rs || r < rpb {
                if !(active || inactive) {
                    return None;
                }
                if active {
                    status |= if i < rs {
                        Status::STATE_LIMITED
                    } else {
                        Status::LIMITED
                    };
                }
            }
        }
        Some(status)
    }
}

/// Memory over `Vec`s, as host tools implement it: `x, xt, rhs, z, y, zt,
/// upper, signals, back, dx`, the polish's buffers and the warm flag.
struct VecMemory<T>([Vec<T>; 14], Vec<u16>, bool);

impl<T: Scalar> VecMemory<T> {
    fn new<const NU: usize, const NC: usize>(t: &Mpc<'_, T, NU, NC>) -> Self {
        let d = t.dims().expect("valid tables");
        let sizes = [
            d.nv,
            d.nv,
            d.nv,
            d.nr,
            d.nr,
            d.nr,
            d.nr,
            d.ns,
            d.ns,
            d.nx,
            d.nv * d.nv,
            d.nv * d.nv,
            d.nv,
            d.nv,
        ];
        Self(sizes.map(|n| vec![T::ZERO; n]), vec![0; d.nv], false)
    }
}

impl<T> AdmmMemory<T> for VecMemory<T> {
    fn parts(&mut self) -> AdmmParts<'_, T> {
        let [x, xt, rhs, z, y, zt, upper, signals, back, dx, basis, gram, lambda, dual] =
            &mut self.0;
        AdmmParts {
            x,
            xt,
            rhs,
            z,
            y,
            zt,
            upper,
            signals,
            back,
            dx,
            active: &mut self.1,
            basis,
            gram,
            lambda,
            dual,
            warm: &mut self.2,
        }
    }
}

/// One input, one block of one tick, no state row: `-1 <= u <= 1.5`,
/// `u_trim = 0.5`, `K = [0.8, -0.3]`, `H = [1.5]`, uneven `D = 2` and `e =
/// [2, 0.5]`.
fn scalar_box() -> Problem<1, 2> {
    let m = Model {
        a: vec![vec![1.0, 0.1], vec![0.0, 0.9]],
        b: vec![vec![0.0], vec![0.1]],
        k: vec![vec![0.8, -0.3]],
        w: vec![vec![0.75]],
        blocks: vec![1],
        limited: vec![],
        state_rows: vec![],
        state_bounds: vec![],
        soft: None,
        g: [[1.0], [-1.0]],
        h: [1.5, 1.0],
        input_rows: 2,
        u_trim: [0.5],
    };
    let mut p = Problem::from_model(&m);
    p.scale = vec![2.0];
    p.row_scale = vec![2.0, 0.5];
    p.iterations = 500;
    p
}

/// One state `x+ = 1.2 x + 0.5 du`, `K = 1` (closed loop 0.7), one block of
/// one tick, the state row `x <= 0.9` on the block's end (`soft`: penalty
/// `mu` per unit violation), `H = [2]`, input limits `|u| <= 3`, `u_trim =
/// 0`, uneven scales.
fn scalar_state(soft: Option<f64>) -> Problem<1, 2> {
    let m = Model {
        a: vec![vec![1.2]],
        b: vec![vec![0.5]],
        k: vec![vec![1.0]],
        w: vec![vec![1.0]],
        blocks: vec![1],
        limited: vec![0],
        state_rows: vec![vec![1.0]],
        state_bounds: vec![0.9],
        soft,
        g: [[1.0], [-1.0]],
        h: [3.0, 3.0],
        input_rows: 2,
        u_trim: [0.0],
    };
    let mut p = Problem::from_model(&m);
    p.scale = vec![0.5];
    p.row_scale = vec![4.0, 0.25, 0.5];
    p.iterations = 500;
    p
}

/// Three states, two inputs, blocks of 1 and 2 ticks, two state rows over
/// the limited states `[2, 0]` (in that order), three coupled input rows
/// plus one padding row far away (`input_rows = 3`, `NC = 4`).
fn coupled_model(soft: Option<f64>) -> Model<2, 4> {
    Model {
        a: vec![
            vec![1.0, 0.1, 0.0],
            vec![0.0, 1.0, 0.1],
            vec![0.05, 0.0, 0.9],
        ],
        b: vec![vec![0.0, 0.02], vec![0.1, 0.0], vec![0.05, 0.1]],
        k: vec![vec![0.5, 1.0, 0.2], vec![0.1, 0.3, 0.8]],
        w: vec![vec![1.0, 0.3], vec![0.3, 0.5]],
        blocks: vec![1, 2],
        limited: vec![2, 0],
        state_rows: vec![vec![1.0, 0.0], vec![0.6, -0.8]],
        state_bounds: vec![0.5, 0.4],
        soft,
        g: [[1.0, 1.0], [-1.0, 0.5], [0.2, -1.0], [1.0, 0.0]],
        h: [2.0, 1.5, 1.2, 1e3],
        input_rows: 3,
        u_trim: [0.2, -0.1],
    }
}

fn coupled(soft: Option<f64>) -> Problem<2, 4> {
    let mut p = Problem::from_model(&coupled_model(soft));
    p.iterations = 4000;
    p
}

/// Two states, one input, three blocks of 1, 1 and 2 ticks, one state row
/// on the velocity, `|u - 0.1| <= 3`.
fn chain(soft: Option<f64>) -> Problem<1, 2> {
    let m = Model {
        a: vec![vec![1.0, 0.2], vec![0.0, 1.0]],
        b: vec![vec![0.02], vec![0.2]],
        k: vec![vec![1.0, 1.5]],
        w: vec![vec![1.0]],
        blocks: vec![1, 1, 2],
        limited: vec![1],
        state_rows: vec![vec![1.0]],
        state_bounds: vec![0.8],
        soft,
        g: [[1.0], [-1.0]],
        h: [3.1, 2.9],
        input_rows: 2,
        u_trim: [0.1],
    };
    let mut p = Problem::from_model(&m);
    p.x_trim = vec![0.05, -0.02];
    p.iterations = 4000;
    p
}

/// The dims of `coupled`, by hand: `nx = 3`, `NV = 2 * 2`, `rpb = 2 + 3`,
/// `NR = 2 * 5`, `ny = 2 + 2`, signals `2 * 4`.
const COUPLED_DIMS: MpcDims = MpcDims {
    nx: 3,
    nv: 4,
    nr: 10,
    ns: 8,
    ny: 4,
    rs: 2,
    rpb: 5,
};

/// The workspace of `coupled`.
type CoupledWs<T> = AdmmWorkspace<T, 4, 10, 8, 3, 16>;
/// The workspace of `chain`.
type ChainWs<T> = AdmmWorkspace<T, 3, 9, 6, 2, 9>;
/// The workspace of the scalar problems (with and without a state row).
type ScalarWs<T> = AdmmWorkspace<T, 1, 2, 1, 2, 1>;
type StateWs<T> = AdmmWorkspace<T, 1, 3, 2, 1, 1>;

/// `-K dx` in `T`, summed in state order (the order of the runtime's
/// `lqr_deviation`), so that calls can be checked bit for bit.
fn lqr_dev<T: Scalar, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NU, NC>,
    x: &[T],
    x_ref: &[T],
) -> [T; NU] {
    let nx = x.len();
    from_fn(|l| {
        let mut acc = T::ZERO;
        for i in 0..nx {
            acc += t.gain[l * nx + i] * (x[i] - x_ref[i]);
        }
        -acc
    })
}

/// `u_trim - K dx` in `T` (see [`lqr_dev`]).
fn lqr_in<T: Scalar, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NU, NC>,
    x: &[T],
    x_ref: &[T],
) -> [T; NU] {
    let dev = lqr_dev(t, x, x_ref);
    from_fn(|l| t.u_trim[l] + dev[l])
}

/// Reference: with one block and only actuator rows, `min 1/2 w c^2` subject
/// to `lo <= u_lqr + c <= hi` has `c = clip(u_lqr) - u_lqr`: the first input
/// is the clipped LQR input. The final projection alone would give that, so
/// the ADMM's own answer is checked too: the observed input before the
/// projection and the planned correction `D_0 x_0`, f64 to 1e-9 after 500
/// iterations, f32 to 1e-5.
#[test]
fn scalar_box_qp_converges_to_the_clipped_lqr() {
    let p = scalar_box();
    let (t64, t32) = (p.table(|v| v), p.table(|v| v as f32));
    let x_ref = [0.25, -1.0];
    // u_lqr = 0.5 - 0.8 s + 0.3 * 0.5: 0.41 (inside), 3.05 (above 1.5),
    // -2.55 (below -1)
    for (s, limited) in [(0.3, false), (-3.0, true), (4.0, true)] {
        let x = [x_ref[0] + s, x_ref[1] + 0.5];
        let lqr = p.lqr(&x, &x_ref)[0];
        let want = lqr.clamp(-1.0, 1.5);
        let status = [Status::EMPTY, Status::LIMITED][usize::from(limited)];
        let mut seen: Vec<(u32, f64, Vec<f64>)> = Vec::new();
        let mut obs = |k: u32, du: &[f64; 1], xs: &[f64]| seen.push((k, du[0], xs.to_vec()));
        let (mut ws, mut u) = (ScalarWs::new(), [f64::NAN]);
        let r = t64.solve_observed(&x, &x_ref, &mut ws, &mut u, Some(&mut obs));
        assert_eq!(r, solved(status, 500), "s = {s}");
        assert!((u[0] - want).abs() <= 1e-9, "s = {s}: {u:?} vs {want}");
        // observed after every iteration; the last is the unprojected input
        assert!(seen.iter().map(|o| o.0).eq(1..=500));
        let (_, du, xs) = seen.last().expect("observed");
        let before = 0.5 + du;
        assert!((before - want).abs() <= 1e-9, "s = {s}: {before} vs {want}");
        let c = t64.planned_correction(&mut ws, 0).expect("a plan");
        assert!((c[0] - (want - lqr)).abs() <= 1e-9, "{c:?}");
        assert_eq!(c[0], 2.0 * xs[0], "D_0 x_0 of the last iterate");
        if !limited {
            assert_eq!(u, [before], "inside: passed unchanged");
        }
        let (x, x_ref) = (x.map(|v| v as f32), x_ref.map(|v| v as f32));
        let (r, u) = run(&t32, &x, &x_ref, &mut ScalarWs::new());
        assert_eq!(r, solved(status, 500));
        let err = (f64::from(u[0]) - want).abs();
        assert!(err <= 1e-5 * (1.0 + want.abs()), "{u:?} vs {want}");
        assert!(t32.constraints.is_feasible(&u));
    }
}

/// Reference: one soft state row on `x_end = x_ref + 0.7 dx + 0.5 c <= 0.9`,
/// `minimize c^2 + mu max(0, 0.5 c + q)` with `q = 0.7 dx - (0.9 - x_ref)`
/// (input limits inactive). For `q <= 0`, `c = 0`; else at the bound, `c =
/// -2 q`, when its multiplier `w q / (a^2 mu) = 8 q / mu` is at most 1 (the
/// penalty is exact), else `c = -mu a / w = -mu / 4` (the violation left).
/// The enumeration reference agrees (a check of the reference itself).
#[test]
fn one_soft_state_row_matches_its_closed_form() {
    let x_ref = [0.3];
    for (mu, exact) in [(50.0, true), (0.2, false)] {
        let p = scalar_state(Some(mu));
        let (t64, t32) = (p.table(|v| v), p.table(|v| v as f32));
        for dx in [0.5, 1.0, 1.5] {
            let x = [x_ref[0] + dx];
            let q: f64 = 0.7 * dx - (0.9 - x_ref[0]);
            let want = if q <= 0.0 {
                0.0
            } else if 8.0 * q / mu <= 1.0 {
                assert!(exact);
                -2.0 * q
            } else {
                assert!(!exact);
                -mu / 4.0
            };
            let o = p
                .enumerate(&x, &x_ref)
                .expect("soft rows are always feasible");
            assert!((o.c[0] - want).abs() <= 1e-12, "reference {o:?} vs {want}");
            let status = if q <= 0.0 {
                Status::EMPTY
            } else {
                Status::STATE_LIMITED
            };
            let mut ws = StateWs::new();
            let (r, u) = run(&t64, &x, &x_ref, &mut ws);
            assert_eq!(r, solved(status, 500), "mu {mu}, dx {dx}");
            let c = t64.planned_correction(&mut ws, 0).expect("a plan")[0];
            assert!((c - want).abs() <= 1e-9, "mu {mu}, dx {dx}: {c} vs {want}");
            assert!((u[0] - (c - dx)).abs() <= 1e-15, "u = u_trim + c - K dx");
            let x_end = x_ref[0] + 0.7 * dx + 0.5 * c;
            if q > 0.0 && exact {
                assert!((x_end - 0.9).abs() <= 1e-9, "on the bound: {x_end}");
            } else if q > 0.0 {
                assert!(x_end > 0.9 + 0.1 * q, "beyond the bound: {x_end}");
            }
            let (x, x_ref) = (x.map(|v| v as f32), x_ref.map(|v| v as f32));
            let mut ws = StateWs::new();
            let (r, u) = run(&t32, &x, &x_ref, &mut ws);
            assert_eq!(r.status, status, "f32: mu {mu}, dx {dx}");
            let c = t32.planned_correction(&mut ws, 0).expect("a plan")[0];
            assert!((f64::from(c) - want).abs() <= 1e-5, "f32: {c} vs {want}");
            assert!(t32.constraints.is_feasible(&u));
        }
    }
}

/// Reference: the hard row `0.7 dx + 0.5 c <= 0.9 - x_ref` with `|u| <= 3`,
/// `u = c - dx`. `dx = 0.5`: met by the LQR (`c = 0`); `dx = 1.5`: met at
/// the bound, `c = -0.7`; `dx = 5`: `1.2 dx + 0.5 u <= 0.7` needs `u <=
/// -10.6`, outside the limits, so no plan exists (the enumeration finds no
/// KKT point either): the documented answer is the projected LQR input,
/// `clip(-5, -3, 3) = -3`, with `INFEASIBLE | FALLBACK` and a cold restart.
#[test]
fn hard_state_rows_are_met_or_reported_infeasible() {
    fn check<T: Num>(p: &Problem<1, 2>, conv: impl Fn(f64) -> T, tol: f64) {
        let t = p.table(&conv);
        let x_ref = [0.2];
        let mut ws = StateWs::<T>::new();
        for (dx, want) in [(0.5, Some(0.0)), (1.5, Some(-0.7)), (5.0, None)] {
            let x = [x_ref[0] + dx];
            let reference = p.enumerate(&x, &x_ref).map(|o| o.c[0]);
            assert_eq!(reference.is_some(), want.is_some(), "dx {dx}");
            if let (Some(r), Some(w)) = (reference, want) {
                assert!((r - w).abs() <= 1e-12, "reference {r} vs {w}");
            }
            let (x, x_ref) = (x.map(&conv), x_ref.map(&conv));
            let (r, u) = run(&t, &x, &x_ref, &mut ws);
            assert_eq!(r.iterations, 500);
            assert!(t.constraints.is_feasible(&u));
            match want {
                Some(c) => {
                    let status = if c == 0.0 {
                        Status::EMPTY
                    } else {
                        Status::STATE_LIMITED
                    };
                    assert_eq!(r.status, status, "dx {dx}");
                    let got = t.planned_correction(&mut ws, 0).expect("a plan")[0];
                    assert!(
                        (got.to_f64() - c).abs() <= tol,
                        "dx {dx}: {:?}",
                        got.to_f64()
                    );
                    assert!((u[0].to_f64() - (c - dx)).abs() <= tol * 4.0);
                }
                None => {
                    assert!(r.status.contains(INFEASIBLE), "{:?}", r.status);
                    assert!(!r.status.contains(Status::NON_FINITE_STATE));
                    assert_eq!(u[0].to_f64(), -3.0, "the projected LQR input");
                    assert_eq!(t.planned_correction(&mut ws, 0), None, "no plan kept");
                    // the next call starts cold
                    let x2 = [conv(1.7)];
                    let (r1, u1) = run(&t, &x2, &x_ref, &mut ws);
                    let (r2, u2) = run(&t, &x2, &x_ref, &mut StateWs::<T>::new());
                    assert_eq!((r1, bits(&u1)), (r2, bits(&u2)));
                }
            }
        }
    }
    let p = scalar_state(None);
    check(&p, |v| v, 1e-9);
    check(&p, |v| v as f32, 2e-5);
}

/// Counts of what [`check_against_enumeration`] saw.
#[derive(Debug, Default)]
struct Seen {
    free: usize,
    limited: usize,
    state_limited: usize,
    beyond: usize,
    infeasible: usize,
    flags_checked: usize,
}

/// Solves `p` at `samples` random states (cold, then warm from the previous
/// state) and compares with the enumerated optimum: the first input, every
/// block's correction (tolerance `tol` relative to the state's size), the
/// flags when the optimum decides them, and `INFEASIBLE` exactly when the
/// enumeration finds no point.
fn check_against_enumeration<T: Num, const NU: usize, const NC: usize>(
    p: &Problem<NU, NC>,
    conv: impl Fn(f64) -> T,
    tol: f64,
    seed: u64,
    (samples, sizes): (usize, [f64; 3]),
) -> Seen {
    let t = p.table(&conv);
    let mut rng = Rng(seed);
    let mut seen = Seen::default();
    let x_ref: Vec<f64> = (0..p.nx()).map(|i| 0.1 - 0.07 * i as f64).collect();
    let mut mem = VecMemory::new(&t);
    for n in 0..samples {
        let size = sizes[n % 3];
        let x: Vec<f64> = x_ref.iter().map(|r| r + rng.range(-size, size)).collect();
        if n % 2 == 0 {
            mem.2 = false;
        }
        let (xt, rt): (Vec<T>, Vec<T>) = (
            x.iter().map(|v| conv(*v)).collect(),
            x_ref.iter().map(|v| conv(*v)).collect(),
        );
        // the reference at the rounded state
        let (x, x_ref) = (to_f64(&xt), to_f64(&rt));
        let (r, u) = run(&t, &xt, &rt, &mut mem);
        assert!(t.constraints.is_feasible(&u), "{u:?}");
        assert_eq!(r.iterations, p.iterations);
        let scale = 1.0 + max_abs(&x);
        match p.enumerate(&x, &x_ref) {
            None => {
                assert!(p.penalty.is_none());
                assert!(r.status.contains(INFEASIBLE), "n {n}: {:?}", r.status);
                let want = p.project(&p.lqr(&x, &x_ref));
                let err = max_err(&to_f64(&u), &want);
                assert!(err <= tol * scale, "n {n}: {u:?} vs {want:?}");
                assert_eq!(plan(&t, &mut mem), None);
                seen.infeasible += 1;
            }
            Some(o) => {
                assert!(
                    !r.status.intersects(Status::FALLBACK | Status::INEXACT),
                    "n {n}: {:?}",
                    r.status
                );
                let want = p.first_input(&o.c, &x, &x_ref);
                let err = max_err(&to_f64(&u), &want);
                assert!(err <= tol * scale, "n {n}: u {u:?} vs {want:?} ({err:e})");
                let got = plan(&t, &mut mem).expect("a plan");
                let err = max_err(&got, &o.c);
                assert!(
                    err <= tol * scale,
                    "n {n}: plan {got:?} vs {:?} ({err:e})",
                    o.c
                );
                if let Some(flags) = p.flags(&o) {
                    assert_eq!(r.status, flags, "n {n}: {o:?}");
                    seen.flags_checked += 1;
                }
                let first = r.status.contains(Status::LIMITED);
                let state = r.status.contains(Status::STATE_LIMITED);
                seen.limited += usize::from(first);
                seen.state_limited += usize::from(state);
                seen.free += usize::from(!first && !state);
                seen.beyond += usize::from(o.kind.contains(&2));
            }
        }
    }
    seen
}

/// Reference: the enumerated KKT point (`Problem::enumerate`, in the
/// unscaled corrections, so the tables' scaling is checked too) of four
/// small MPCs: two inputs over two blocks with coupled input rows and two
/// state rows, one input over three blocks; soft and hard state rows. f64
/// after 4000 iterations to 1e-8, f32 to 1e-4 (same flags). Every case
/// occurs: free, limited, state-limited, beyond a soft bound, infeasible.
#[test]
fn small_mpcs_match_the_enumerated_kkt_point() {
    let sizes = |soft: bool, big: [f64; 3]| {
        if soft {
            (36, [0.3, 1.0, 3.0])
        } else {
            (48, big)
        }
    };
    for soft in [true, false] {
        let p = coupled(soft.then_some(3.0));
        let s = sizes(soft, [0.5, 0.8, 1.2]);
        let mut seen = vec![
            check_against_enumeration(&p, |v| v, 1e-8, 21, s),
            check_against_enumeration(&p, |v| v as f32, 1e-4, 21, s),
        ];
        let p = chain(soft.then_some(0.5));
        let s = sizes(soft, [1.0, 2.0, 4.0]);
        seen.push(check_against_enumeration(&p, |v| v, 1e-8, 22, s));
        seen.push(check_against_enumeration(&p, |v| v as f32, 1e-4, 22, s));
        for s in &seen {
            assert!(s.free >= 5 && s.limited >= 3, "{soft}: {s:?}");
            assert!(
                s.state_limited >= 3 && s.flags_checked >= 30,
                "{soft}: {s:?}"
            );
            if soft {
                assert!(s.beyond >= 3 && s.infeasible == 0, "{soft}: {s:?}");
            } else {
                assert!(s.infeasible >= 3, "{soft}: {s:?}");
            }
        }
    }
}

/// Reference: the enumerated optimum. Every solve starts cold, so the
/// answer does not depend on what the memory held: after a solve at another
/// state, the same state gives the same bits as in a fresh workspace, and
/// the enumerated optimum.
#[test]
fn every_solve_starts_cold_whatever_the_memory_held() {
    let p = coupled(Some(3.0));
    let t = p.table(|v| v);
    let x_ref = [0.1, -0.2, 0.05];
    let mut rng = Rng(31);
    let mut limited = 0;
    for _ in 0..12 {
        let x: Vec<f64> = x_ref.iter().map(|r| r + rng.range(-2.0, 2.0)).collect();
        let o = p.enumerate(&x, &x_ref).expect("soft");
        let mut fresh = AdmmWorkspace::<f64, 4, 10, 8, 3, 16>::new();
        let (r, u) = run(&t, &x, &x_ref, &mut fresh);
        let first = plan(&t, &mut fresh).expect("a plan");
        assert!(max_err(&first, &o.c) <= 1e-8, "{first:?} vs {:?}", o.c);
        let mut used = AdmmWorkspace::<f64, 4, 10, 8, 3, 16>::new();
        let x2: Vec<f64> = x.iter().map(|v| v + rng.range(-0.5, 0.5)).collect();
        run(&t, &x2, &x_ref, &mut used);
        let (r2, u2) = run(&t, &x, &x_ref, &mut used);
        assert_eq!(r2, r);
        assert_eq!(u2.map(f64::to_bits), u.map(f64::to_bits));
        assert_eq!(plan(&t, &mut used), Some(first));
        limited += usize::from(!r.status.is_empty());
    }
    assert!(limited >= 3, "{limited} of 12 with an active limit");
}

/// `coupled_model` with every limit far away (`1e6`).
fn far(soft: Option<f64>) -> Problem<2, 4> {
    let mut m = coupled_model(soft);
    m.state_bounds = vec![1e6; 2];
    m.h = [1e6; 4];
    let mut p = Problem::from_model(&m);
    p.iterations = 25;
    p
}

/// Reference: with every limit inactive the optimum is `c = 0` (no linear
/// term) and the first input is the LQR's, `u_trim - K dx`, computed here
/// in `T` in state order: bit for bit, cold and warm (from a zero start
/// every iterate is exactly zero), no flag, every planned correction zero.
#[test]
fn far_limits_give_the_lqr_exactly() {
    fn check<T: Num>(p: &Problem<2, 4>, conv: impl Fn(f64) -> T, tol: f64) {
        let t = p.table(&conv);
        let mut rng = Rng(32);
        let mut ws = AdmmWorkspace::<T, 4, 10, 8, 3, 16>::new();
        for n in 0..20 {
            if n % 5 == 0 {
                ws.reset();
            }
            let x: [T; 3] = from_fn(|_| conv(rng.range(-30.0, 30.0)));
            let x_ref: [T; 3] = from_fn(|_| conv(rng.range(-1.0, 1.0)));
            let (r, u) = run(&t, &x, &x_ref, &mut ws);
            assert_eq!(r, solved(Status::EMPTY, 25), "no LIMITED, no STATE_LIMITED");
            assert_eq!(bits(&u), bits(&lqr_in(&t, &x, &x_ref)), "{u:?}");
            let want = p.lqr(&to_f64(&x), &to_f64(&x_ref));
            assert!(max_err(&to_f64(&u), &want) <= tol * (1.0 + max_abs(&want)));
            assert_eq!(plan(&t, &mut ws), Some(vec![0.0; 4]));
        }
    }
    for soft in [Some(3.0), None] {
        let p = far(soft);
        check(&p, |v| v, 1e-14);
        check(&p, |v| v as f32, 1e-6);
    }
}

/// Reference: the documented semantics of a call without iterations: cold,
/// the plan is zero and the input the projected LQR input (brute-force
/// projection), also after a solve that left a plan (every solve starts
/// cold).
#[test]
fn zero_iterations_keep_the_start() {
    let p = coupled(Some(3.0));
    let t = p.table(|v| v);
    let mut t0 = t;
    t0.settings.iterations = 0;
    let x_ref = [0.1, -0.2, 0.05];
    let mut rng = Rng(33);
    let mut moved = 0;
    for _ in 0..20 {
        let x: Vec<f64> = x_ref.iter().map(|r| r + rng.range(-4.0, 4.0)).collect();
        let mut ws = AdmmWorkspace::<f64, 4, 10, 8, 3, 16>::new();
        let (r, u) = run(&t0, &x, &x_ref, &mut ws);
        assert_eq!(r.iterations, 0);
        assert!(!r.status.intersects(Status::FALLBACK | Status::INEXACT));
        let lqr = p.lqr(&x, &x_ref);
        let want = p.project(&lqr);
        assert!(max_err(&u, &want) <= 1e-12, "{u:?} vs {want:?}");
        assert_eq!(plan(&t, &mut ws), Some(vec![0.0; 4]));
        moved += usize::from(max_err(&want, &lqr) > 1e-9);
        // after a plan of another state: still the zero plan
        let x1: Vec<f64> = x.iter().map(|v| v + rng.range(-1.0, 1.0)).collect();
        run(&t, &x1, &x_ref, &mut ws);
        let (r, u) = run(&t0, &x, &x_ref, &mut ws);
        assert_eq!(r.iterations, 0);
        assert_eq!(plan(&t, &mut ws), Some(vec![0.0; 4]));
        assert!(max_err(&u, &want) <= 1e-12, "{u:?} vs {want:?}");
    }
    assert!(
        (3..20).contains(&moved),
        "{moved} of 20 LQR inputs projected"
    );
}

/// Reference: the documented fallback: `u = u_trim` exactly, no iteration,
/// the plan dropped (the next call equals a fresh one, bit for bit), for a
/// NaN or infinity anywhere in `x` or `x_ref` and for `x - x_ref`
/// overflowing; `apply` alike.
#[test]
fn non_finite_states_give_the_trim_and_a_cold_restart() {
    fn check<T: Num>(p: &Problem<2, 4>, conv: impl Fn(f64) -> T, big: T) {
        let t = p.table(&conv);
        let (x, x_ref) = ([0.5, -0.4, 0.3].map(&conv), [0.1, 0.0, 0.2].map(&conv));
        let mut ws = AdmmWorkspace::<T, 4, 10, 8, 3, 16>::new();
        let bad_values = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY].map(&conv);
        for bad in bad_values {
            for (i, in_ref) in [(0, false), (2, false), (1, true), (2, true)] {
                let (r, _) = run(&t, &[conv(0.2); 3], &x_ref, &mut ws);
                assert!(t.planned_correction(&mut ws, 0).is_some(), "{r:?}");
                let (mut xb, mut rb) = (x, x_ref);
                *if in_ref { &mut rb[i] } else { &mut xb[i] } = bad;
                let (r, u) = run(&t, &xb, &rb, &mut ws);
                assert_eq!((r, bits(&u)), (solved(FELL_BACK, 0), bits(&t.u_trim)));
                assert_eq!(t.planned_correction(&mut ws, 0), None, "plan dropped");
                let cold = run(
                    &t,
                    &x,
                    &x_ref,
                    &mut AdmmWorkspace::<T, 4, 10, 8, 3, 16>::new(),
                );
                let next = run(&t, &x, &x_ref, &mut ws);
                assert_eq!((next.0, bits(&next.1)), (cold.0, bits(&cold.1)));
                let (s, u) = apply(&t, &xb, &rb, &mut ws);
                assert_eq!((s, bits(&u)), (FELL_BACK, bits(&t.u_trim)));
                assert_eq!(t.planned_correction(&mut ws, 0), None, "plan dropped");
            }
        }
        // x - x_ref overflows although both are finite
        let (xo, ro) = ([big, conv(0.0), conv(0.0)], [-big, conv(0.0), conv(0.0)]);
        let (r, u) = run(&t, &xo, &ro, &mut ws);
        assert_eq!((r, bits(&u)), (solved(FELL_BACK, 0), bits(&t.u_trim)));
        let (s, u) = apply(&t, &xo, &ro, &mut ws);
        assert_eq!((s, bits(&u)), (FELL_BACK, bits(&t.u_trim)));
    }
    for soft in [Some(3.0), None] {
        let p = coupled(soft);
        check(&p, |v| v, 1.7e308);
        check(&p, |v| v as f32, 3e38);
    }
}

/// Reference: the guarantee alone (finite, `is_feasible`), whether by a
/// limited solve, the projected LQR input (`INFEASIBLE`) or the trim input
/// (an overflow).
#[test]
fn huge_finite_states_stay_inside_the_limits() {
    let mut rng = Rng(34);
    let (big, max) = (3e38f32, f32::MAX);
    let fixed = [
        [1e30, 1e30, 1e30],
        [-big, 0.0, 0.0],
        [big, -big, 1.0],
        [max, 0.0, -1e20],
        [0.0, 1e-30, -max],
    ];
    let scales = [1e3, 1e10, 1e20, 1e30, 3e38];
    let states: Vec<[f32; 3]> = fixed
        .into_iter()
        .chain((0..200).map(|n| from_fn(|_| (rng.range(-1.0, 1.0) * scales[n % 5]) as f32)))
        .collect();
    for soft in [Some(3.0), None] {
        let mut p = coupled(soft);
        p.iterations = 60;
        let t = p.table(|v| v as f32);
        let (mut solved_n, mut fell_back) = (0, 0);
        let mut ws = AdmmWorkspace::<f32, 4, 10, 8, 3, 16>::new();
        for (n, x) in states.iter().enumerate() {
            if n % 2 == 0 {
                ws.reset();
            }
            let (r, u) = run(&t, x, &[0.0; 3], &mut ws);
            assert!(t.constraints.is_feasible(&u), "x {x:?}: {u:?} {r:?}");
            assert!(!r.status.contains(Status::INVALID_TABLE));
            if r.status.contains(Status::NON_FINITE_STATE) {
                assert_eq!(r.status, FELL_BACK);
                assert_eq!(u, t.u_trim);
                fell_back += 1;
            } else {
                assert_eq!(r.iterations, 60);
                if r.status.contains(Status::FALLBACK) && !r.status.contains(Status::INFEASIBLE) {
                    // the final projection broke down: the trim input
                    assert_eq!(u, t.u_trim, "{r:?}");
                }
                assert!(soft.is_none() || !r.status.contains(Status::INFEASIBLE));
                solved_n += 1;
            }
            let (s, ua) = apply(&t, x, &[0.0; 3], &mut ws);
            assert!(
                t.constraints.is_feasible(&ua),
                "apply x {x:?}: {ua:?} {s:?}"
            );
        }
        assert!(
            solved_n > 20 && fell_back > 20,
            "{soft:?}: {solved_n} solved, {fell_back} not"
        );
    }
}

/// One input, one upper limit, no state row: the smallest table set.
fn one_row() -> Problem<1, 1> {
    let m = Model {
        a: vec![vec![0.9]],
        b: vec![vec![0.1]],
        k: vec![vec![2.0]],
        w: vec![vec![1.0]],
        blocks: vec![1],
        limited: vec![],
        state_rows: vec![],
        state_bounds: vec![],
        soft: None,
        g: [[1.0]],
        h: [1.0],
        input_rows: 1,
        u_trim: [0.0],
    };
    Problem::from_model(&m)
}

/// `s` without its last entry.
fn shorter<T>(s: &'static [T]) -> &'static [T] {
    &s[..s.len() - 1]
}

/// `s` with one more entry.
fn longer<T: Copy + Default>(s: &'static [T]) -> &'static [T] {
    leak([s, &[T::default()]].concat())
}

/// Reference: the documented `INVALID_TABLE` answer, from `solve` and
/// `apply`: no iteration (the observer is never called), `u_trim` when it
/// is feasible, else zeros, the memory left cold; for every table length
/// off by one either way, a wrong format version or horizon, `input_rows`
/// 0 or above `NC`, a limited index out of range, memory of a wrong size
/// (every part), states of a wrong length, and a trim outside the limits.
#[test]
fn inconsistent_tables_and_memory_are_invalid() {
    let good = coupled(Some(3.0)).table(|v| v as f32);
    assert_eq!(good.dims(), Some(COUPLED_DIMS));
    let hard = Mpc {
        penalty: &[],
        ..good
    };
    assert_eq!(hard.dims(), Some(COUPLED_DIMS), "no penalty: hard rows");
    let (x, x_ref) = ([0.3f32, 0.2, -0.1], [0.0f32; 3]);
    let check = |t: &Mpc<'_, f32, 2, 4>,
                 mem: &mut dyn AdmmMemory<f32>,
                 (x, x_ref): (&[f32], &[f32]),
                 want: [f32; 2],
                 apply_checks: bool| {
        let mut calls = 0;
        let mut u = [f32::NAN; 2];
        let mut obs = |_: u32, _: &[f32; 2], _: &[f32]| calls += 1;
        let r = t.solve_observed(x, x_ref, mem, &mut u, Some(&mut obs));
        assert_eq!((r, u), (solved(Status::INVALID_TABLE, 0), want));
        assert_eq!(calls, 0);
        let (s, ua) = apply(t, x, x_ref, mem);
        if apply_checks {
            assert_eq!((s, ua), (Status::INVALID_TABLE, want));
        } else {
            // `apply` reads only `x` and `dx` of the memory
            assert!(s.is_ok() && t.constraints.is_feasible(&ua), "{s:?}");
        }
        assert_eq!(good.planned_correction(mem, 0), None, "still cold");
    };
    let with = |f: &dyn Fn(&mut Mpc<'static, f32, 2, 4>)| {
        let mut t = good;
        f(&mut t);
        t
    };
    let bad = [
        with(&|t| t.format_version = FORMAT_VERSION + 1),
        with(&|t| t.format_version = FORMAT_VERSION - 1),
        with(&|t| t.horizon = 0),
        with(&|t| t.horizon = 1),
        with(&|t| t.horizon = 3),
        with(&|t| t.horizon = usize::MAX),
        with(&|t| t.x_trim = shorter(good.x_trim)),
        with(&|t| t.x_trim = longer(good.x_trim)),
        with(&|t| t.gain = shorter(good.gain)),
        with(&|t| t.gain = longer(good.gain)),
        with(&|t| t.input_scale = shorter(good.input_scale)),
        with(&|t| t.input_scale = longer(good.input_scale)),
        with(&|t| t.limited = shorter(good.limited)),
        with(&|t| t.limited = longer(good.limited)),
        with(&|t| t.state_rows = shorter(good.state_rows)),
        with(&|t| t.state_rows = longer(good.state_rows)),
        with(&|t| t.state_bounds = shorter(good.state_bounds)),
        with(&|t| t.state_bounds = longer(good.state_bounds)),
        with(&|t| t.row_scale = shorter(good.row_scale)),
        with(&|t| t.row_scale = longer(good.row_scale)),
        with(&|t| t.penalty = shorter(good.penalty)),
        with(&|t| t.penalty = longer(good.penalty)),
        with(&|t| t.signal_gain = shorter(good.signal_gain)),
        with(&|t| t.signal_gain = longer(good.signal_gain)),
        with(&|t| t.signal_state = shorter(good.signal_state)),
        with(&|t| t.signal_state = longer(good.signal_state)),
        with(&|t| t.kkt_inverse = shorter(good.kkt_inverse)),
        with(&|t| t.kkt_inverse = longer(good.kkt_inverse)),
        with(&|t| t.input_rows = 0),
        with(&|t| t.input_rows = 2),
        with(&|t| t.input_rows = 4),
        with(&|t| t.input_rows = 5),
        with(&|t| t.input_rows = usize::MAX),
        with(&|t| t.limited = &[2, 3]),
        with(&|t| t.limited = &[255, 0]),
    ];
    for (n, t) in bad.iter().enumerate() {
        assert!(!t.layout_ok(), "case {n}");
        assert_eq!(t.dims(), None, "case {n}");
        check(t, &mut CoupledWs::new(), (&x, &x_ref), good.u_trim, true);
        check(
            t,
            &mut VecMemory::new(&good),
            (&x, &x_ref),
            good.u_trim,
            true,
        );
    }
    // memory of a wrong size, each dimension
    let sizes: [&mut dyn AdmmMemory<f32>; 8] = [
        &mut AdmmWorkspace::<f32, 3, 10, 8, 3, 9>::new(),
        &mut AdmmWorkspace::<f32, 5, 10, 8, 3, 25>::new(),
        &mut AdmmWorkspace::<f32, 4, 9, 8, 3, 16>::new(),
        &mut AdmmWorkspace::<f32, 4, 11, 8, 3, 16>::new(),
        &mut AdmmWorkspace::<f32, 4, 10, 7, 3, 16>::new(),
        &mut AdmmWorkspace::<f32, 4, 10, 9, 3, 16>::new(),
        &mut AdmmWorkspace::<f32, 4, 10, 8, 2, 16>::new(),
        &mut AdmmWorkspace::<f32, 4, 10, 8, 4, 16>::new(),
    ];
    for (n, mem) in sizes.into_iter().enumerate() {
        let uses = [0, 1, 6, 7].contains(&n); // NV or NX
        check(&good, mem, (&x, &x_ref), good.u_trim, uses);
    }
    for part in 0..10 {
        for grow in [false, true] {
            let mut mem = VecMemory::new(&good);
            if grow {
                mem.0[part].push(0.0);
            } else {
                mem.0[part].pop();
            }
            // `solve` checks every part; `apply` only those it uses
            let mut u = [f32::NAN; 2];
            let r = good.solve(&x, &x_ref, &mut mem, &mut u);
            assert_eq!((r, u), (solved(Status::INVALID_TABLE, 0), good.u_trim));
            let (s, u) = apply(&good, &x, &x_ref, &mut mem);
            if part == 0 || part == 9 {
                // x and dx: the parts `apply` reads
                assert_eq!((s, u), (Status::INVALID_TABLE, good.u_trim));
            } else {
                assert!(good.constraints.is_feasible(&u) && !s.contains(Status::INVALID_TABLE));
            }
            // a plan claimed over memory of the wrong size: no panic
            mem.2 = true;
            for j in 0..3 {
                let _ = good.planned_correction(&mut mem, j);
            }
        }
    }
    // states of the wrong length
    for (xs, rs) in [
        (&x[..2], &x_ref[..2]),
        (&x[..2], &x_ref[..]),
        (&x[..], &x_ref[..2]),
    ] {
        check(&good, &mut CoupledWs::new(), (xs, rs), good.u_trim, true);
    }
    let (x4, r4) = ([0.0f32; 4], [0.0f32; 4]);
    check(&good, &mut CoupledWs::new(), (&x4, &r4), good.u_trim, true);
    check(&good, &mut CoupledWs::new(), (&x, &r4), good.u_trim, true);
    // a trim outside the limits: zeros, feasible or not (h_2 = -1 excludes 0)
    let mut outside = with(&|t| t.u_trim = [3.0, 0.0]);
    assert!(outside.layout_ok());
    check(
        &outside,
        &mut CoupledWs::new(),
        (&x, &x_ref),
        [0.0; 2],
        true,
    );
    outside.constraints.h[2] = -1.0;
    check(
        &outside,
        &mut CoupledWs::new(),
        (&x, &x_ref),
        [0.0; 2],
        true,
    );
}

/// Regression: tables without actuator rows (`NC = 0`) cannot be valid
/// (`input_rows` must be in `1..=NC`) and must not panic.
#[test]
fn tables_without_rows_are_invalid_not_a_panic() {
    let t1 = one_row().table(|v| v);
    let m: Mpc<'_, f64, 1, 0> = Mpc {
        format_version: FORMAT_VERSION,
        horizon: 1,
        x_trim: t1.x_trim,
        u_trim: [0.0],
        constraints: InputConstraints { g: [], h: [] },
        input_rows: 0,
        gain: t1.gain,
        input_scale: t1.input_scale,
        limited: &[],
        state_rows: &[],
        state_bounds: &[],
        input_slack: [],
        row_scale: &[],
        penalty: &[],
        signal_gain: t1.signal_gain,
        signal_state: t1.signal_state,
        kkt_inverse: t1.kkt_inverse,
        hessian_factor: t1.hessian_factor,
        settings: t1.settings,
    };
    for input_rows in [0, 1] {
        let m = Mpc { input_rows, ..m };
        assert!(!m.layout_ok());
        let mut ws = AdmmWorkspace::<f64, 1, 1, 1, 1, 1>::new();
        let (r, u) = run(&m, &[2.0], &[0.0], &mut ws);
        assert_eq!((r, u), (solved(Status::INVALID_TABLE, 0), [0.0]));
        assert_eq!(
            apply(&m, &[2.0], &[0.0], &mut ws),
            (Status::INVALID_TABLE, [0.0])
        );
    }
}

/// BUG (reported, not fixed here): `Mpc::dims` computes `horizon + 1`
/// unchecked; with `NU = 1`, one row and one signal per block, every
/// product before it passes `checked_mul` at `horizon = usize::MAX`, and
/// the addition overflows: a panic in builds with overflow checks (the
/// `dev` profile), where `INVALID_TABLE` is documented.
#[test]
fn the_largest_horizon_is_invalid_not_a_panic() {
    let mut t = one_row().table(|v| v);
    assert!(t.layout_ok());
    t.horizon = usize::MAX;
    assert_eq!(t.dims(), None);
    let mut ws = AdmmWorkspace::<f64, 1, 1, 1, 1, 1>::new();
    let (r, u) = run(&t, &[2.0], &[0.0], &mut ws);
    assert_eq!((r, u), (solved(Status::INVALID_TABLE, 0), [0.0]));
}

/// `Some(true)` when `u` is strictly inside `G u <= h` (every row by more
/// than `1e-9`), `Some(false)` when a row is violated by more than `1e-9`,
/// `None` in between.
fn strictly_inside<const NU: usize, const NC: usize>(
    p: &Problem<NU, NC>,
    u: &[f64; NU],
) -> Option<bool> {
    let worst =
        p.g.iter()
            .zip(&p.h)
            .map(|(g, h)| dot(g, u) - h)
            .fold(f64::NEG_INFINITY, f64::max);
    if worst < -1e-9 {
        Some(true)
    } else if worst > 1e-9 {
        Some(false)
    } else {
        None
    }
}

/// Reference: `apply` is the projection (brute force) of `u_trim - K dx +
/// c_0`, with `c_0` the enumerated optimum's first correction at the state
/// of the last solve, and bit for bit `u_trim + (-K dx + D_0 x_0)` when
/// that is inside the limits; without a plan, the projected LQR input. It
/// leaves the plan as it is.
#[test]
fn apply_adds_the_planned_first_correction_to_the_lqr() {
    let p = coupled(Some(3.0));
    let t = p.table(|v| v);
    let x_ref = [0.1, -0.2, 0.05];
    let mut rng = Rng(35);
    let (mut inside, mut limited, mut corrected) = (0, 0, 0);
    for _ in 0..24 {
        let x: Vec<f64> = x_ref.iter().map(|r| r + rng.range(-2.0, 2.0)).collect();
        let mut ws = CoupledWs::new();
        let lqr = p.lqr(&x, &x_ref);
        let (s, u) = apply(&t, &x, &x_ref, &mut ws);
        assert!(max_err(&u, &p.project(&lqr)) <= 1e-12, "no plan: the LQR");
        match strictly_inside(&p, &lqr) {
            Some(true) => {
                assert_eq!(s, Status::EMPTY);
                assert_eq!(bits(&u), bits(&lqr_in(&t, &x, &x_ref)));
            }
            Some(false) => assert_eq!(s, Status::LIMITED),
            None => {}
        }
        assert_eq!(plan(&t, &mut ws), None, "apply makes no plan");
        // the ticks after a solve at x
        let o = p.enumerate(&x, &x_ref).expect("soft");
        run(&t, &x, &x_ref, &mut ws);
        let before = plan(&t, &mut ws).expect("a plan");
        let pc = t.planned_correction(&mut ws, 0).expect("a plan");
        corrected += usize::from(max_abs(&o.c[..2]) > 1e-6);
        for _ in 0..3 {
            let x2: Vec<f64> = x.iter().map(|v| v + rng.range(-0.1, 0.1)).collect();
            let (s, u) = apply(&t, &x2, &x_ref, &mut ws);
            let v = p.first_input(&o.c, &x2, &x_ref);
            let want = p.project(&v);
            assert!(max_err(&u, &want) <= 1e-8, "{u:?} vs {want:?}");
            match strictly_inside(&p, &v) {
                Some(true) => {
                    assert_eq!(s, Status::EMPTY);
                    let dev = lqr_dev(&t, &x2, &x_ref);
                    let exact: [f64; 2] = from_fn(|l| t.u_trim[l] + (dev[l] + pc[l]));
                    assert_eq!(bits(&u), bits(&exact));
                    inside += 1;
                }
                Some(false) => {
                    assert_eq!(s, Status::LIMITED);
                    limited += 1;
                }
                None => {}
            }
            assert_eq!(plan(&t, &mut ws), Some(before.clone()), "plan kept");
        }
    }
    assert!(
        inside >= 10 && limited >= 5 && corrected >= 5,
        "{inside} {limited} {corrected}"
    );
}

/// Reference: the documented `None`s (no plan yet, after `reset`, after a
/// fallback or an infeasible call, past the horizon) and, with a plan, the
/// enumerated optimum's correction of every block.
#[test]
fn planned_corrections_need_a_plan_inside_the_horizon() {
    for soft in [Some(0.5), None] {
        let p = chain(soft);
        let t = p.table(|v| v);
        let mut ws = ChainWs::new();
        let none = |ws: &mut ChainWs<f64>| {
            for j in [0, 1, 2, 3, 4, usize::MAX] {
                assert_eq!(t.planned_correction(ws, j), None, "j {j}");
            }
        };
        none(&mut ws);
        let (x, x_ref) = ([-0.8, 1.2], [0.0, 0.1]);
        let o = p.enumerate(&x, &x_ref).expect("feasible");
        assert!(max_abs(&o.c) > 0.05, "a limit is active: {o:?}");
        run(&t, &x, &x_ref, &mut ws);
        for j in 0..3 {
            let c = t.planned_correction(&mut ws, j).expect("a plan");
            assert!(
                (c[0] - o.c[j]).abs() <= 1e-8,
                "block {j}: {c:?} vs {}",
                o.c[j]
            );
        }
        for j in [3, 4, usize::MAX] {
            assert_eq!(t.planned_correction(&mut ws, j), None, "past the horizon");
        }
        ws.reset();
        none(&mut ws);
        run(&t, &x, &x_ref, &mut ws);
        run(&t, &[f64::NAN, 0.0], &x_ref, &mut ws);
        none(&mut ws);
        if soft.is_none() {
            let far = [3.0, 6.0];
            assert!(p.enumerate(&far, &x_ref).is_none());
            run(&t, &x, &x_ref, &mut ws);
            let (r, _) = run(&t, &far, &x_ref, &mut ws);
            assert!(r.status.contains(INFEASIBLE));
            none(&mut ws);
        }
    }
}

/// One step of [`sequence`]: the solve, its input's bits, the plan's bits,
/// then `apply` at a nearby state.
type Step = (MpcSolve, Vec<u64>, Option<Vec<u64>>, Status, Vec<u64>);

/// Solves along `states` (warm), with one `apply` after every solve.
fn sequence<T: Num, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NU, NC>,
    mem: &mut dyn AdmmMemory<T>,
    states: &[(Vec<T>, Vec<T>)],
) -> Vec<Step> {
    states
        .iter()
        .map(|(x, x_ref)| {
            let (r, u) = run(t, x, x_ref, mem);
            let pl = plan(t, mem).map(|v| v.iter().map(|c| c.to_bits()).collect());
            let x2: Vec<T> = x.iter().map(|v| *v * T::from_f32(1.01)).collect();
            let (s, ua) = apply(t, &x2, x_ref, mem);
            (r, bits(&u), pl, s, bits(&ua))
        })
        .collect()
}

/// Reference: itself. The same calls give the same bits: two runs of a warm
/// sequence, f32 and f64, soft and hard, on the fixed-size workspace and
/// on `Vec` memory behind `dyn`.
#[test]
fn solves_are_deterministic() {
    fn check<T: Num>(p: &Problem<2, 4>, conv: impl Fn(f64) -> T) {
        let t = p.table(&conv);
        let mut rng = Rng(36);
        let states: Vec<(Vec<T>, Vec<T>)> = (0..12)
            .map(|n| {
                let size = [0.3, 1.0, 3.0][n % 3];
                let x = (0..3).map(|_| conv(rng.range(-size, size))).collect();
                (x, vec![conv(0.1), conv(-0.2), conv(0.05)])
            })
            .collect();
        let a = sequence(&t, &mut CoupledWs::<T>::new(), &states);
        let b = sequence(&t, &mut CoupledWs::<T>::new(), &states);
        let c = sequence(&t, &mut VecMemory::new(&t), &states);
        assert_eq!(a, b);
        assert_eq!(a, c);
        assert!(
            a.iter().any(|s| !s.0.status.is_empty()),
            "a limit is active"
        );
    }
    for soft in [Some(3.0), None] {
        let mut p = coupled(soft);
        p.iterations = 200;
        check(&p, |v| v);
        check(&p, |v| v as f32);
    }
}

/// Reference: the QP over the first `input_rows` rows only. `coupled` with
/// its padding row (`NC = 4`, far away) gives the same bits as the same
/// problem with `NC = 3` and no padding.
#[test]
fn padding_rows_do_not_enter_the_qp() {
    let m = coupled_model(Some(3.0));
    let m3: Model<2, 3> = Model {
        g: [m.g[0], m.g[1], m.g[2]],
        h: [m.h[0], m.h[1], m.h[2]],
        a: m.a.clone(),
        b: m.b.clone(),
        k: m.k.clone(),
        w: m.w.clone(),
        blocks: m.blocks.clone(),
        limited: m.limited.clone(),
        state_rows: m.state_rows.clone(),
        state_bounds: m.state_bounds.clone(),
        soft: m.soft,
        input_rows: 3,
        u_trim: m.u_trim,
    };
    let (mut p4, mut p3) = (Problem::from_model(&m), Problem::from_model(&m3));
    p4.iterations = 300;
    p3.iterations = 300;
    let (t4, t3) = (p4.table(|v| v), p3.table(|v| v));
    let mut rng = Rng(37);
    let states: Vec<(Vec<f64>, Vec<f64>)> = (0..12)
        .map(|_| ((0..3).map(|_| rng.range(-2.0, 2.0)).collect(), vec![0.0; 3]))
        .collect();
    let a = sequence(&t4, &mut CoupledWs::new(), &states);
    let b = sequence(&t3, &mut CoupledWs::new(), &states);
    assert_eq!(a, b);
}
/// BUG (reported, not fixed here): with `iterations = 0`, the hard-row
/// infeasibility test reads `zt`, which the call does not write: the rows
/// `A~ x~` of the previous call's last iteration. After a feasible solve
/// and `reset`, a 0-iteration call whose (cold, zero) plan meets every row
/// reports `INFEASIBLE | FALLBACK`; on a fresh workspace the same call is
/// `EMPTY`. Reference: the plan `c = 0` at `dx = 1.2` gives the row value
/// `0.7 * 1.2 = 0.84 <= 0.9`.
#[test]
fn zero_iterations_do_not_read_the_previous_call() {
    let mut p = scalar_state(None);
    p.state_rows = vec![vec![1.0], vec![-1.0]];
    p.state_bounds = vec![0.9, 0.9];
    p.row_scale = vec![1.0; 4];
    let t = p.table(|v| v);
    let mut t0 = t;
    t0.settings.iterations = 0;
    let mut ws = AdmmWorkspace::<f64, 1, 4, 2, 1, 1>::new();
    let (r, _) = run(&t, &[-1.8], &[0.0], &mut ws);
    assert_eq!(r.status, Status::STATE_LIMITED);
    ws.reset();
    let fresh = run(
        &t0,
        &[1.2],
        &[0.0],
        &mut AdmmWorkspace::<f64, 1, 4, 2, 1, 1>::new(),
    );
    assert_eq!(fresh, (solved(Status::EMPTY, 0), [-1.2]));
    assert_eq!(run(&t0, &[1.2], &[0.0], &mut ws), fresh);
}

/// Reference: closed forms on the shipped RoboFly tables. At the trim
/// (`x = x_ref = x_trim`) the LQR input is `u_trim` and no limit binds, so
/// `u = u_trim` exactly; the documented sizes; and along a sequence of
/// states (a solve every `MPC_EVERY` ticks, `apply` between, as the
/// firmware runs it) every input passes `is_feasible`, with no fallback
/// (soft state rows, finite states); the benchmark's saturated state too.
#[test]
fn the_shipped_mpc_stays_inside_its_limits() {
    let mpc = &envelope::MPC;
    let d = mpc.dims().expect("valid tables");
    assert_eq!(
        (d.nx, d.nv, d.nr, d.ns),
        (
            envelope::NX,
            envelope::MPC_NV,
            envelope::MPC_NR,
            envelope::MPC_NS
        )
    );
    assert_eq!(mpc.horizon, envelope::MPC_HORIZON);
    let xt = envelope::MPC_X_TRIM;
    let mut ws = envelope::MpcWorkspace::new();
    let (r, u) = run(mpc, &xt, &xt, &mut ws);
    assert_eq!(u, mpc.u_trim);
    assert_eq!(r.iterations, mpc.settings.iterations);
    assert!(!r
        .status
        .intersects(Status::FALLBACK | Status::INVALID_TABLE));
    let mut rng = Rng(38);
    let (mut solves, mut limited) = (0, 0);
    for tick in 0..40 * envelope::MPC_EVERY {
        let size = [0.01, 0.1, 1.0][(tick / 64) % 3];
        let x: Vec<f32> = xt
            .iter()
            .map(|v| v + rng.range(-size, size) as f32)
            .collect();
        let (status, u) = if tick % envelope::MPC_EVERY == 0 {
            let (r, u) = run(mpc, &x, &xt, &mut ws);
            assert_eq!(r.iterations, mpc.settings.iterations);
            solves += 1;
            (r.status, u)
        } else {
            apply(mpc, &x, &xt, &mut ws)
        };
        assert!(mpc.constraints.is_feasible(&u), "tick {tick}: {u:?}");
        assert!(status.is_ok(), "tick {tick}: {status:?}");
        limited += usize::from(!status.is_empty());
    }
    assert!(
        solves == 40 && limited > 0,
        "{solves} solves, {limited} limited"
    );
    // the benchmark's `saturate-high` state: w = -150 m/s, phi = 2 rad
    let mut x = xt;
    x[5] -= 150.0;
    x[6] = 2.0;
    ws.reset();
    let (r, u) = run(mpc, &x, &xt, &mut ws);
    assert!(mpc.constraints.is_feasible(&u), "{u:?}");
    assert!(
        r.status.contains(Status::LIMITED) && r.status.is_ok(),
        "{r:?}"
    );
}

/// The f32 tables of `coupled` (soft or hard), cached.
fn coupled32(hard: bool) -> &'static Mpc<'static, f32, 2, 4> {
    static T: std::sync::OnceLock<[Mpc<'static, f32, 2, 4>; 2]> = std::sync::OnceLock::new();
    &T.get_or_init(|| [false, true].map(|h| coupled((!h).then_some(3.0)).table(|v| v as f32)))
        [usize::from(hard)]
}

/// The f64 tables of `chain` (soft or hard), cached.
fn chain64(hard: bool) -> &'static Mpc<'static, f64, 1, 2> {
    static T: std::sync::OnceLock<[Mpc<'static, f64, 1, 2>; 2]> = std::sync::OnceLock::new();
    &T.get_or_init(|| [false, true].map(|h| chain((!h).then_some(0.5)).table(|v| v)))
        [usize::from(hard)]
}

/// Any f32: realistic, huge, or not finite.
fn any_f32() -> impl Strategy<Value = f32> {
    let (inf, max) = (f32::INFINITY, f32::MAX);
    let special = vec![f32::NAN, inf, -inf, max, -max, 0.0];
    prop_oneof![
        3 => -5.0f32..5.0,
        2 => proptest::num::f32::ANY,
        1 => proptest::sample::select(special),
        1 => -1e30f32..1e30,
    ]
}

/// Any f64: realistic, huge, or not finite.
fn any_f64() -> impl Strategy<Value = f64> {
    let (inf, max) = (f64::INFINITY, f64::MAX);
    let special = vec![f64::NAN, inf, -inf, max, -max, 0.0];
    prop_oneof![
        3 => -5.0f64..5.0,
        2 => proptest::num::f64::ANY,
        1 => proptest::sample::select(special),
        1 => -1e300f64..1e300,
    ]
}

/// The guarantee of one call (`solve` or `apply`) at `x`, `x_ref`.
fn check_guarantee<T: Num, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NU, NC>,
    (x, x_ref): (&[T], &[T]),
    (r, u): (MpcSolve, [T; NU]),
    iterations: Option<u32>,
) -> Result<(), TestCaseError> {
    prop_assert!(!r.status.contains(Status::INVALID_TABLE), "{:?}", r);
    prop_assert!(t.constraints.is_feasible(&u), "{:?} {:?}", u, r);
    let non_finite = x.iter().chain(x_ref).any(|v| !v.is_finite());
    if non_finite {
        prop_assert_eq!(r, solved(FELL_BACK, 0));
    }
    if r.status.contains(Status::NON_FINITE_STATE) {
        // a non-finite input, or an overflow before or after the loop
        prop_assert_eq!(r.status, FELL_BACK);
        prop_assert_eq!(bits(&u), bits(&t.u_trim));
        if let Some(k) = iterations {
            prop_assert!(r.iterations == 0 || r.iterations == k);
        }
    } else {
        if let Some(k) = iterations {
            prop_assert_eq!(r.iterations, k);
        }
        if r.status.contains(Status::INFEASIBLE) {
            prop_assert!(r.status.contains(Status::FALLBACK));
            prop_assert!(t.penalty.is_empty(), "soft rows are never infeasible");
        } else if r.status.contains(Status::FALLBACK) {
            // the final projection broke down (a huge input): the trim
            prop_assert_eq!(bits(&u), bits(&t.u_trim));
        }
    }
    Ok(())
}

/// Two solves and two `apply`s, on a fixed-size workspace and on `Vec`
/// memory behind `dyn`: the same bits, and the guarantee each time.
fn check_calls<T: Num, W: AdmmMemory<T>, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NU, NC>,
    mut ws: W,
    states: [&[T]; 3],
) -> Result<(), TestCaseError> {
    let [x, x_ref, x2] = states;
    let mut vm = VecMemory::new(t);
    for x in [x, x2] {
        let a = run(t, x, x_ref, &mut ws);
        let b = run(t, x, x_ref, &mut vm as &mut dyn AdmmMemory<T>);
        prop_assert_eq!((a.0, bits(&a.1)), (b.0, bits(&b.1)));
        check_guarantee(t, (x, x_ref), a, Some(t.settings.iterations))?;
        let (s, u) = apply(t, x2, x_ref, &mut ws);
        let (sb, ub) = apply(t, x2, x_ref, &mut vm);
        prop_assert_eq!((s, bits(&u)), (sb, bits(&ub)));
        check_guarantee(t, (x2, x_ref), (solved(s, 0), u), None)?;
        prop_assert!(!s.contains(Status::INFEASIBLE));
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Reference: the guarantee of `Mpc::solve` and `Mpc::apply` (never a
    /// panic; finite, `is_feasible`; the trim input and `NON_FINITE_STATE |
    /// FALLBACK` for a non-finite state or an overflow; otherwise `FALLBACK`
    /// with `INFEASIBLE`, only for hard rows, or alone with the trim input
    /// when the final projection breaks down), and determinism across
    /// memory types; f32 tables.
    #[test]
    fn f32_calls_never_panic_and_stay_feasible(
        x in proptest::array::uniform3(any_f32()),
        x_ref in proptest::array::uniform3(any_f32()),
        x2 in proptest::array::uniform3(any_f32()),
        iterations in 0u32..40,
        hard in any::<bool>(),
    ) {
        let mut t = *coupled32(hard);
        t.settings.iterations = iterations;
        check_calls(&t, CoupledWs::<f32>::new(), [&x, &x_ref, &x2])?;
    }

    /// As above, f64 tables.
    #[test]
    fn f64_calls_never_panic_and_stay_feasible(
        x in proptest::array::uniform2(any_f64()),
        x_ref in proptest::array::uniform2(any_f64()),
        x2 in proptest::array::uniform2(any_f64()),
        iterations in 0u32..40,
        hard in any::<bool>(),
    ) {
        let mut t = *chain64(hard);
        t.settings.iterations = iterations;
        check_calls(&t, ChainWs::<f64>::new(), [&x, &x_ref, &x2])?;
    }

    /// As above, the shipped RoboFly tables (f32, 10 states).
    #[test]
    fn shipped_calls_never_panic_and_stay_feasible(
        x in proptest::array::uniform10(any_f32()),
        x_ref in proptest::array::uniform10(any_f32()),
        x2 in proptest::array::uniform10(any_f32()),
    ) {
        check_calls(&envelope::MPC, envelope::MpcWorkspace::new(), [&x, &x_ref, &x2])?;
    }
}
