//! `Mpc::solve`, the fixed-iteration ADMM of the condensed MPC, against
//! closed-form and enumerated QP solutions (tables built here in f64 from the
//! scaled QP, then rounded); cold and warm starts, fallbacks, invalid tables,
//! and property tests of the constraint guarantee and of determinism.

use std::array::from_fn;
use std::sync::OnceLock;

use gainsched_runtime::{
    AdmmMemory, AdmmParts, AdmmSettings, AdmmWorkspace, InputConstraints, Mpc, MpcSolve, Scalar,
    Status, FORMAT_VERSION,
};
use proptest::prelude::*;

use crate::support::{dot, leak, Rng};

type Mat = Vec<Vec<f64>>;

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

/// `-a b`.
fn neg_mul(a: &Mat, b: &Mat) -> Mat {
    mat(a.len(), b[0].len(), |i, j| {
        -a[i].iter().zip(b).map(|(x, bk)| x * bk[j]).sum::<f64>()
    })
}

fn max_err(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

const FELL_BACK: Status = Status::NON_FINITE_STATE.union(Status::FALLBACK);

const fn solved(status: Status, iterations: u32) -> MpcSolve {
    MpcSolve { status, iterations }
}

/// A call's outcome with the input's bit patterns.
fn bits((r, u): (MpcSolve, [f32; 2])) -> (MpcSolve, [u32; 2]) {
    (r, u.map(f32::to_bits))
}

/// One call; `u` starts as NaN, so the call must write it.
fn run<T: Scalar, W: AdmmMemory<T> + ?Sized, const NX: usize, const NU: usize, const NC: usize>(
    t: &Mpc<'_, T, NX, NU, NC>,
    x: &[T; NX],
    x_ref: &[T; NX],
    mem: &mut W,
) -> (MpcSolve, [T; NU]) {
    let mut u = [T::from_f32(f32::NAN); NU];
    (t.solve(x, x_ref, mem, &mut u), u)
}

/// An MPC's QP in the scaled variables `v` (`du = D v`), in f64: minimize
/// `1/2 v' H v + (F dx)' v` subject to `E G D v_k <= E (h - G u_trim)` at
/// every stage `k`; the tables use `rho`, `alpha = 1.6`, no momentum and a
/// cold start at the unconstrained optimum (`start = 1`).
#[derive(Clone)]
struct Qp<const NX: usize, const NU: usize, const NC: usize> {
    horizon: usize,
    hess: Mat,
    lin: Mat,
    g: [[f64; NU]; NC],
    h: [f64; NC],
    scale: [f64; NU],
    row_scale: [f64; NC],
    u_trim: [f64; NU],
    rho: f64,
}

impl<const NX: usize, const NU: usize, const NC: usize> Qp<NX, NU, NC> {
    fn nv(&self) -> usize {
        self.horizon * NU
    }
    fn rows(&self) -> [[f64; NU]; NC] {
        from_fn(|i| from_fn(|j| self.row_scale[i] * self.g[i][j] * self.scale[j]))
    }
    fn bounds(&self) -> [f64; NC] {
        from_fn(|i| self.row_scale[i] * (self.h[i] - dot(&self.g[i], &self.u_trim)))
    }
    /// All rows `C` (block diagonal, `NZ x NV`) and bounds `b`.
    fn stacked(&self) -> (Mat, Vec<f64>) {
        let mut c = vec![vec![0.0; self.nv()]; self.horizon * NC];
        for (n, row) in c.iter_mut().enumerate() {
            let k = n / NC;
            row[k * NU..(k + 1) * NU].copy_from_slice(&self.rows()[n % NC]);
        }
        (c, self.bounds().repeat(self.horizon))
    }
    fn q(&self, dx: &[f64; NX]) -> Vec<f64> {
        self.lin.iter().map(|r| dot(r, dx)).collect()
    }
    /// `u_trim + D v_k` for every stage.
    fn inputs(&self, v: &[f64]) -> Vec<[f64; NU]> {
        let input = |vk: &[f64]| from_fn(|j| self.u_trim[j] + self.scale[j] * vk[j]);
        v.chunks(NU).map(input).collect()
    }

    /// Stage-major index (this file's order, `k NU + j`) of the runtime's
    /// input-major entry `p = j N + k`.
    fn stage_major(&self, p: usize) -> usize {
        (p % self.horizon) * NU + p / self.horizon
    }

    /// The stage-major vector of the runtime's input-major `v`.
    fn stage_major_vec(&self, v: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; v.len()];
        for (p, x) in v.iter().enumerate() {
            out[self.stage_major(p)] = *x;
        }
        out
    }

    /// The runtime tables, rounded by `conv`: `M = rho (H + rho I)^-1` by
    /// inversion, `-(H + rho I)^-1 F` and `-H^-1 F`, reordered input-major
    /// (`M` as one block: the runtime's split into blocks is tested with the
    /// generator's tables).
    fn table<T: Copy + 'static>(
        &self,
        iterations: u32,
        conv: impl Fn(f64) -> T,
    ) -> Mpc<'static, T, NX, NU, NC> {
        let (nv, eye) = (self.nv(), identity(self.nv()));
        let kkt = mat(nv, nv, |r, s| self.hess[r][s] + self.rho * eye[r][s]);
        let m = gauss(kkt, identity(nv)).expect("regular KKT matrix");
        let rm = mat(nv, nv, |r, s| {
            self.rho * m[self.stage_major(r)][self.stage_major(s)]
        });
        let h_inv = gauss(self.hess.clone(), identity(nv)).expect("regular Hessian");
        let rows = |a: Mat| (0..nv).map(|p| a[self.stage_major(p)].clone()).collect();
        // one block of side nv, as panels of four rows, each column by column
        let panels = |a: &Mat| -> Mat {
            let mut out = Vec::new();
            for p0 in (0..nv).step_by(4) {
                let k = 4.min(nv - p0);
                let panel = &a[p0..p0 + k];
                out.extend((0..nv).map(|c| panel.iter().map(|row| row[c]).collect::<Vec<_>>()));
            }
            out
        };
        let flat = |a: &Mat| leak(a.iter().flatten().map(|x| conv(*x)).collect());
        Mpc {
            format_version: FORMAT_VERSION,
            horizon: self.horizon,
            x_trim: [0.0; NX].map(&conv),
            u_trim: self.u_trim.map(&conv),
            constraints: InputConstraints {
                g: self.g.map(|r| r.map(&conv)),
                h: self.h.map(&conv),
            },
            input_scale: self.scale.map(&conv),
            scaled_limits: InputConstraints {
                g: self.rows().map(|r| r.map(&conv)),
                h: self.bounds().map(&conv),
            },
            coupled: None,
            input_blocks: leak(vec![NU as u8]),
            kkt_inverse: flat(&panels(&rm)),
            state_gain: flat(&rows(neg_mul(&m, &self.lin))),
            unconstrained_gain: flat(&rows(neg_mul(&h_inv, &self.lin))),
            settings: AdmmSettings {
                rho: conv(self.rho),
                alpha: conv(1.6),
                momentum: conv(0.0),
                start: conv(1.0),
                iterations,
            },
        }
    }

    /// The exact solution by enumerating active sets: the KKT point (feasible,
    /// multipliers >= 0), unique since `H` is positive definite.
    fn enumerate(&self, dx: &[f64; NX]) -> Vec<f64> {
        let ((c, b), q, nv) = (self.stacked(), self.q(dx), self.nv());
        for mask in 0u64..1 << c.len() {
            let act: Vec<usize> = (0..c.len()).filter(|i| (mask >> i) & 1 == 1).collect();
            if act.len() > nv {
                continue;
            }
            let n = nv + act.len();
            let mut a = vec![vec![0.0; n]; n];
            let mut rhs: Mat = q.iter().map(|qi| vec![-qi]).collect();
            for (r, hr) in self.hess.iter().enumerate() {
                a[r][..nv].copy_from_slice(hr);
            }
            for (k, &i) in act.iter().enumerate() {
                for j in 0..nv {
                    (a[nv + k][j], a[j][nv + k]) = (c[i][j], c[i][j]);
                }
                rhs.push(vec![b[i]]);
            }
            let Some(sol) = gauss(a, rhs) else { continue };
            let v: Vec<f64> = sol[..nv].iter().map(|s| s[0]).collect();
            let tol = 1e-9 * (1.0 + v.iter().fold(0.0f64, |m, x| m.max(x.abs())));
            if sol[nv..].iter().all(|l| l[0] >= -tol)
                && c.iter().zip(&b).all(|(ci, bi)| dot(ci, &v) <= bi + tol)
            {
                return v;
            }
        }
        panic!("no KKT point");
    }
}

/// Box rows: `u_j <= hi_j` (row `2j`) and `-u_j <= -lo_j` (row `2j + 1`).
fn boxes<const NU: usize, const NC: usize>(lo: [f64; NU], hi: [f64; NU]) -> Qp<3, NU, NC> {
    assert_eq!(NC, 2 * NU);
    let sign = |i: usize| if i.is_multiple_of(2) { 1.0 } else { -1.0 };
    Qp {
        horizon: 1,
        hess: vec![],
        lin: vec![],
        g: from_fn(|i| from_fn(|j| if j == i / 2 { sign(i) } else { 0.0 })),
        h: from_fn(|i| sign(i) * [hi, lo][i % 2][i / 2]),
        scale: [1.0; NU],
        row_scale: [1.0; NC],
        u_trim: [0.0; NU],
        rho: 1.0,
    }
}

/// Diagonal `H` with the box rows of `boxes(lo, hi)`: the QP separates into
/// `v_i = clip(-(F dx)_i / H_ii, (lo_j - u_trim_j) / D_j, (hi_j - u_trim_j) / D_j)`.
fn clipped<const NU: usize, const NC: usize>(
    qp: &Qp<3, NU, NC>,
    (lo, hi): ([f64; NU], [f64; NU]),
    dx: &[f64; 3],
) -> Vec<f64> {
    let q = qp.q(dx);
    let clip = |i: usize| {
        let (j, d, ut) = (i % NU, qp.scale[i % NU], qp.u_trim[i % NU]);
        (-q[i] / qp.hess[i][i]).clamp((lo[j] - ut) / d, (hi[j] - ut) / d)
    };
    (0..qp.nv()).map(clip).collect()
}

/// Case 1: one input, one stage, `-1 <= u <= 1.5`, `u_trim = 0.5`, `D = 2`,
/// `H = [1.5]`, `F = [0.8, -0.3, 0]`, rows scaled by `E = [2, 0.5]`.
fn scalar_qp() -> (Qp<3, 1, 2>, ([f64; 1], [f64; 1])) {
    let lim = ([-1.0], [1.5]);
    let (hess, lin) = (vec![vec![1.5]], vec![vec![0.8, -0.3, 0.0]]);
    let qp = Qp {
        hess,
        lin,
        scale: [2.0],
        row_scale: [2.0, 0.5],
        u_trim: [0.5],
        ..boxes(lim.0, lim.1)
    };
    (qp, lim)
}

/// Case 2: horizon 3, two inputs, diagonal `H`, box rows with uneven row
/// scales. `stationary`: every stage has the same `H` block and `F` rows, so
/// every stage has the same solution and the shifted plan is the plan.
fn separable_qp(stationary: bool) -> (Qp<3, 2, 4>, ([f64; 2], [f64; 2])) {
    let mut rng = Rng(7);
    let lim = ([-1.0, -40.0], [2.0, 25.0]);
    let diag = [0.6, 1.0, 1.4, 0.8, 1.2, 2.0];
    let rows = mat(6, 3, |_, _| rng.range(-2.0, 2.0));
    let stage = |i: usize| if stationary { i % 2 } else { i };
    let qp = Qp {
        horizon: 3,
        hess: mat(6, 6, |i, j| if i == j { diag[stage(i)] } else { 0.0 }),
        lin: (0..6).map(|i| rows[stage(i)].clone()).collect(),
        scale: [0.5, 8.0],
        row_scale: [4.0, 1.0, 0.5, 0.125],
        u_trim: [0.2, 3.0],
        ..boxes(lim.0, lim.1)
    };
    (qp, lim)
}

/// A coupled QP: dense `H = L L' / nv + I / 2`, random `F`, a bounded polytope
/// of 4 rows over 2 inputs (not a box), rows of unit norm as the generator
/// scales them.
fn coupled_qp(seed: u64, horizon: usize) -> Qp<3, 2, 4> {
    let mut rng = Rng(seed);
    let nv = 2 * horizon;
    let l = mat(nv, nv, |_, _| rng.range(-1.0, 1.0));
    let lin = mat(nv, 3, |_, _| rng.range(-1.0, 1.0));
    let eye = identity(nv);
    let g: [[f64; 2]; 4] = [[1.0, 1.0], [1.0, -1.0], [-1.0, 0.3], [-0.2, -1.0]];
    let scale: [f64; 2] = [0.7, 1.3];
    Qp {
        horizon,
        hess: mat(nv, nv, |i, j| {
            dot(&l[i], &l[j]) / nv as f64 + eye[i][j] / 2.0
        }),
        lin,
        row_scale: g.map(|r| 1.0 / (r[0] * scale[0]).hypot(r[1] * scale[1])),
        g,
        h: [2.0, 2.0, 1.5, 1.8],
        scale,
        u_trim: [0.3, -0.2],
        rho: 1.0,
    }
}

/// Memory over `Vec`s, as host tools implement it: `t, t_prev, z, r, vt, w`.
struct VecMemory<T>([Vec<T>; 6], bool);

impl<T: Scalar> VecMemory<T> {
    fn new(nv: usize) -> Self {
        Self([nv; 6].map(|n| vec![T::ZERO; n]), false)
    }
}

impl<T> AdmmMemory<T> for VecMemory<T> {
    fn parts(&mut self) -> AdmmParts<'_, T> {
        let [t, t_prev, z, r, vt, w] = &mut self.0;
        let warm = &mut self.1;
        AdmmParts {
            t,
            t_prev,
            z,
            r,
            vt,
            w,
            warm,
        }
    }
}

/// `t` with `iterations` per call.
fn with_iterations<T: Copy, const NX: usize, const NU: usize, const NC: usize>(
    t: &Mpc<'static, T, NX, NU, NC>,
    iterations: u32,
) -> Mpc<'static, T, NX, NU, NC> {
    let mut t = *t;
    t.settings.iterations = iterations;
    t
}

/// Workspace of `coupled32`.
type Ws4 = AdmmWorkspace<f32, 8>;

/// The coupled QP of horizon 4 as f32 tables, 30 iterations.
fn coupled32() -> &'static Mpc<'static, f32, 3, 2, 4> {
    static T: OnceLock<Mpc<'static, f32, 3, 2, 4>> = OnceLock::new();
    T.get_or_init(|| coupled_qp(11, 4).table(30, |x| x as f32))
}

/// Case 1. Reference: the scalar QP's solution is `clip(-F dx / H)` in `v`
/// (`clipped`), mapped back by `u = u_trim + D v`; f64 to 1e-12, f32 to 1e-5.
#[test]
fn scalar_qp_matches_the_clipped_closed_form() {
    let (qp, lim) = scalar_qp();
    let (t64, t32) = (qp.table(400, |x| x), qp.table(400, |x| x as f32));
    let x_ref = [0.25, -1.0, 3.0];
    // dx = [s, 0.5, 0]: v = (0.15 - 0.8 s) / 1.5 is 0.26 (inside [-0.75, 0.5]),
    // 1.7 (upper bound active) or -2.03 (lower bound active)
    let (free, limited) = (Status::EMPTY, Status::LIMITED);
    for (s, status) in [(-0.3, free), (-3.0, limited), (4.0, limited)] {
        let x = [x_ref[0] + s, x_ref[1] + 0.5, 3.0];
        let want = qp.inputs(&clipped(&qp, lim, &from_fn(|i| x[i] - x_ref[i])))[0][0];
        let (mut u, mut seen) = ([f64::NAN], Vec::new());
        let mut ws = AdmmWorkspace::<f64, 1>::new();
        let mut obs = |k: u32, du: &[f64; 1]| seen.push((k, du[0]));
        let r = t64.solve_observed(&x, &x_ref, &mut ws, &mut u, Some(&mut obs));
        assert_eq!(r, solved(status, 400), "s = {s}");
        assert!((u[0] - want).abs() <= 1e-12, "s = {s}: {u:?} vs {want}");
        // observed after every iteration; the last is the unprojected input
        assert!(seen.iter().map(|(k, _)| *k).eq(1..=400));
        let last = 0.5 + seen[399].1;
        assert!((last - want).abs() <= 1e-12, "s = {s}: {last} vs {want}");
        if status.is_empty() {
            assert_eq!(u, [last], "inside: passed unchanged");
        }
        let (x, x_ref) = (x.map(|v| v as f32), x_ref.map(|v| v as f32));
        let (r, u) = run(&t32, &x, &x_ref, &mut AdmmWorkspace::<f32, 1>::new());
        assert_eq!(r.status, status);
        let err = (f64::from(u[0]) - want).abs();
        assert!(err <= 1e-5 * (1.0 + want.abs()), "{u:?} vs {want}");
        assert!(t32.constraints.is_feasible(&u));
    }
}

/// Case 2. Reference: with diagonal `H` and box rows, `C'C` and `M` are
/// diagonal and the QP separates per coordinate into the clips of `clipped`,
/// at every stage (the first input and `predicted_input(k)`).
#[test]
fn separable_qp_matches_the_clips_at_every_stage() {
    let (qp, lim) = separable_qp(false);
    // the uneven row scales suit one rho badly: many iterations for 1e-9
    let t = qp.table(1500, |x| x);
    let mut rng = Rng(8);
    let (mut limited, mut free) = (0, 0);
    for n in 0..30 {
        let size = [0.3, 3.0, 30.0][n % 3];
        let x: [f64; 3] = from_fn(|_| rng.range(-size, size));
        let x_ref = [0.1, -0.2, 0.0];
        let dx = from_fn(|i| x[i] - x_ref[i]);
        let (v, q) = (clipped(&qp, lim, &dx), qp.q(&dx));
        let want = qp.inputs(&v);
        let active = (0..2).any(|i| (v[i] + q[i] / qp.hess[i][i]).abs() > 1e-9);
        let mut ws = AdmmWorkspace::<f64, 6>::new();
        let (r, u) = run(&t, &x, &x_ref, &mut ws);
        let tol = 1e-9 * (1.0 + size);
        assert!(max_err(&u, &want[0]) <= tol, "{u:?} vs {:?}", want[0]);
        for (k, wk) in want.iter().enumerate() {
            let p = t.predicted_input(&mut ws, k).expect("warm");
            assert!(max_err(&p, wk) <= tol, "stage {k}: {p:?} vs {wk:?}");
        }
        assert_eq!(t.predicted_input(&mut ws, 3), None, "past the horizon");
        assert_eq!(
            r.status,
            [Status::EMPTY, Status::LIMITED][usize::from(active)]
        );
        *if active { &mut limited } else { &mut free } += 1;
    }
    assert!(limited >= 5 && free >= 5, "limited {limited}, free {free}");
}

/// A coupled QP (dense `H`, polytope rows). Reference: the enumerated KKT
/// point (`Qp::enumerate`). Case 7b: a second, warm call on the same state
/// (whose shifted plan is not the solution) converges to it as well.
#[test]
fn coupled_qp_matches_the_enumerated_kkt_point() {
    let qp = coupled_qp(5, 2);
    let t = qp.table(3000, |x| x);
    let mut rng = Rng(6);
    let mut limited = 0;
    for n in 0..24 {
        let size = [0.2, 2.0, 8.0][n % 3];
        let x: [f64; 3] = from_fn(|_| rng.range(-size, size));
        let want = qp.inputs(&qp.enumerate(&x));
        let mut ws = AdmmWorkspace::<f64, 4>::new();
        for _call in 0..2 {
            let (r, u) = run(&t, &x, &[0.0; 3], &mut ws);
            let p1 = t.predicted_input(&mut ws, 1).expect("warm");
            assert!(max_err(&u, &want[0]) <= 1e-8, "{u:?} vs {:?}", want[0]);
            assert!(max_err(&p1, &want[1]) <= 1e-8, "{p1:?} vs {:?}", want[1]);
            assert!(!r.status.intersects(Status::INEXACT | Status::FALLBACK));
            limited += usize::from(r.status.contains(Status::LIMITED));
        }
    }
    assert!((8..40).contains(&limited), "limited {limited} of 48");
}

/// Case 3. Reference: with the limits far away the cold start
/// `v = unconstrained_gain dx` is the QP's solution and a fixed point of the
/// iteration (`M (sigma v + rho C'C v) - M F dx = v`), so `u = u_trim + D v_0`
/// to rounding after any number of iterations, and with 0 iterations exactly
/// (as computed here in the runtime's order).
#[test]
fn far_limits_give_the_unconstrained_optimum_at_once() {
    let mut qp = coupled_qp(12, 4);
    qp.h = [1e6; 4];
    let mut rng = Rng(13);
    for iterations in [0, 1, 7] {
        let t64 = qp.table(iterations, |x| x);
        let t32 = qp.table(iterations, |x| x as f32);
        for _ in 0..20 {
            let x: [f64; 3] = from_fn(|_| rng.range(-3.0, 3.0));
            let x_ref = [0.5, 0.0, -0.25];
            let dx: [f64; 3] = from_fn(|i| x[i] - x_ref[i]);
            let gain = t64.unconstrained_gain.chunks(3);
            let v: Vec<f64> = gain.map(|g| dot(g, &dx)).collect();
            let v = qp.stage_major_vec(&v);
            let mut ws = AdmmWorkspace::<f64, 8>::new();
            let (r, u) = run(&t64, &x, &x_ref, &mut ws);
            assert_eq!(r, solved(Status::EMPTY, iterations), "LIMITED is not set");
            assert!(max_err(&u, &qp.inputs(&v)[0]) <= 1e-12, "{u:?}");
            for (k, want) in qp.inputs(&v).iter().enumerate() {
                let p = t64.predicted_input(&mut ws, k).expect("warm");
                assert!(max_err(&p, want) <= 1e-12, "stage {k}");
            }

            let (x, x_ref) = (x.map(|v| v as f32), x_ref.map(|v| v as f32));
            let (r, u) = run(&t32, &x, &x_ref, &mut Ws4::new());
            assert_eq!(r.status, Status::EMPTY);
            let want: [f32; 2] = from_fn(|j| {
                let row = 3 * j * qp.horizon; // input j, stage 0
                let g = &t32.unconstrained_gain[row..row + 3];
                let v = (0..3).fold(0.0f32, |a, i| a + g[i] * (x[i] - x_ref[i]));
                t32.u_trim[j] + t32.input_scale[j] * v
            });
            if iterations == 0 {
                assert_eq!(u, want, "the cold start itself");
            }
            assert!(max_err(&u.map(f64::from), &want.map(f64::from)) <= 1e-5);
        }
    }
}

/// Case 4. Reference: the documented fallback: `u = u_trim` exactly, no
/// iteration, the warm start dropped (the next call equals a fresh one).
#[test]
fn non_finite_states_give_the_trim_and_a_cold_restart() {
    let t = coupled32();
    let (x, x_ref) = ([0.4f32, -1.5, 2.0], [0.1f32, 0.0, 0.2]);
    let mut ws = Ws4::new();
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        for (i, in_ref) in [(0, false), (2, false), (1, true)] {
            run(t, &[1.0, 1.0, 1.0], &x_ref, &mut ws);
            assert!(t.predicted_input(&mut ws, 0).is_some());
            let (mut xb, mut rb) = (x, x_ref);
            *if in_ref { &mut rb[i] } else { &mut xb[i] } = bad;
            assert_eq!(run(t, &xb, &rb, &mut ws), (solved(FELL_BACK, 0), t.u_trim));
            assert_eq!(t.predicted_input(&mut ws, 0), None, "warm start dropped");
            let cold = run(t, &x, &x_ref, &mut Ws4::new());
            let next = run(t, &x, &x_ref, &mut ws);
            assert_eq!(bits(next), bits(cold));
        }
    }
    // x - x_ref overflows although both are finite
    let r = run(t, &[3e38, 0.0, 0.0], &[-3e38, 0.0, 0.0], &mut ws);
    assert_eq!(r, (solved(FELL_BACK, 0), t.u_trim));
}

/// Case 5. Reference: the guarantee alone (finite, `is_feasible`), by a
/// limited solve or by the trim-input fallback.
#[test]
fn huge_finite_states_stay_inside_the_limits() {
    let t = coupled32();
    let mut rng = Rng(14);
    let (mut solved_n, mut fell_back) = (0, 0);
    let mut ws = Ws4::new();
    let (big, max) = (3e38f32, f32::MAX);
    let fixed = [
        [1e30, 1e30, 1e30],
        [-big, 0.0, 0.0],
        [big, -big, 1.0],
        [max, 0.0, -1e20],
    ];
    let scales = [1e10, 1e20, 1e30, 3e38];
    let random = (0..200).map(|n| from_fn(|_| (rng.range(-1.0, 1.0) * scales[n % 4]) as f32));
    for (n, x) in fixed.into_iter().chain(random).enumerate() {
        if n % 2 == 0 {
            ws.reset();
        }
        let (r, u) = run(t, &x, &[0.0; 3], &mut ws);
        assert!(t.constraints.is_feasible(&u), "x {x:?}: {u:?} {r:?}");
        if r.status.contains(Status::FALLBACK) {
            assert_eq!(u, t.u_trim, "{r:?}");
            assert!(!r.status.contains(Status::INVALID_TABLE));
            fell_back += 1;
        } else {
            // LIMITED; INEXACT when a stage projection of a huge point hit
            // its step limit
            assert!(r.status.contains(Status::LIMITED), "x {x:?}: {r:?}");
            assert!(!r
                .status
                .intersects(Status::INVALID_TABLE | Status::NON_FINITE_STATE));
            assert_eq!(r.iterations, 30);
            solved_n += 1;
        }
    }
    assert!(
        solved_n > 50 && fell_back > 0,
        "{solved_n} solved, {fell_back} not"
    );
}

/// Case 6. Reference: the documented `INVALID_TABLE` answer: no iteration,
/// `u_trim` when it is feasible, else zeros, and the memory left cold.
#[test]
fn inconsistent_tables_and_memory_are_invalid() {
    let good = *coupled32();
    let x = [0.3f32, 0.2, -0.1];
    let check = |t: &Mpc<'_, f32, 3, 2, 4>, mem: &mut dyn AdmmMemory<f32>, u: [f32; 2]| {
        let invalid = (solved(Status::INVALID_TABLE, 0), u);
        assert_eq!(run(t, &x, &[0.0; 3], mem), invalid);
        assert_eq!(good.predicted_input(mem, 0), None);
    };
    let with = |f: &dyn Fn(&mut Mpc<'static, f32, 3, 2, 4>)| {
        let mut t = good;
        f(&mut t);
        t
    };
    let bad_layout = [
        with(&|t| t.format_version = FORMAT_VERSION + 1),
        with(&|t| t.horizon = 0),
        with(&|t| t.horizon = 5),
        with(&|t| t.horizon = usize::MAX),
        with(&|t| t.kkt_inverse = &good.kkt_inverse[1..]),
        with(&|t| t.state_gain = &good.state_gain[1..]),
        with(&|t| t.unconstrained_gain = &[]),
        // blocks that do not cover the inputs, or not M's length
        with(&|t| t.input_blocks = &[]),
        with(&|t| t.input_blocks = &[1]),
        with(&|t| t.input_blocks = &[0, 2]),
        with(&|t| t.input_blocks = &[2, 1]),
        with(&|t| t.input_blocks = &[1, 1]),
    ];
    for t in &bad_layout {
        assert!(!t.layout_ok());
        check(t, &mut Ws4::new(), good.u_trim);
    }
    assert_eq!((bad_layout[1].dims(), bad_layout[3].dims()), (None, None));
    assert_eq!(good.dims(), Some((8, 16)));
    assert!(good.layout_ok());
    // memory of the wrong size (NV, a scratch vector)
    check(&good, &mut AdmmWorkspace::<f32, 6>::new(), good.u_trim);
    check(&good, &mut AdmmWorkspace::<f32, 9>::new(), good.u_trim);
    let mut short = VecMemory::new(8);
    short.0[3].pop(); // r
    check(&good, &mut short, good.u_trim);
    // a trim outside the limits: zeros, feasible or not (h_2 = -1 excludes 0)
    let mut outside = with(&|t| t.u_trim = [3.0, 0.0]);
    assert!(outside.layout_ok());
    check(&outside, &mut Ws4::new(), [0.0; 2]);
    outside.constraints.h[2] = -1.0;
    check(&outside, &mut Ws4::new(), [0.0; 2]);
}

/// Case 7a. Reference: in `separable_qp(true)` every stage has the same
/// solution (`clipped`), so the shifted plan is the solution and one warm
/// iteration keeps it.
#[test]
fn a_warm_start_from_a_stationary_plan_is_kept() {
    let (qp, lim) = separable_qp(true);
    let t = qp.table(3000, |x| x);
    let t1 = with_iterations(&t, 1);
    let x = [9.0, -14.0, 20.0];
    let want = qp.inputs(&clipped(&qp, lim, &x))[0];
    let mut ws = AdmmWorkspace::<f64, 6>::new();
    let (r, u1) = run(&t, &x, &[0.0; 3], &mut ws);
    assert_eq!(r.status, Status::LIMITED, "a first-stage limit binds");
    assert!(max_err(&u1, &want) <= 1e-9, "{u1:?} vs {want:?}");
    let (r, u2) = run(&t1, &x, &[0.0; 3], &mut ws);
    assert_eq!(r, solved(Status::LIMITED, 1));
    assert!(max_err(&u2, &u1) <= 1e-9, "warm: {u2:?} vs {u1:?}");
    // cold, the start P(v_u) already solves this separable QP (diagonal H:
    // the solution is the clip of the unconstrained optimum)
    let (_, cold) = run(&t1, &x, &[0.0; 3], &mut AdmmWorkspace::<f64, 6>::new());
    assert!(max_err(&cold, &want) <= 1e-9, "cold: {cold:?} vs {want:?}");
}

/// Case 7c. Reference: the documented semantics. With 0 iterations a call is
/// well-defined: the projection of the start, i.e. of the shifted plan when
/// warm (new stage `k` = old stage `k + 1`, the last stage kept) or of the
/// unconstrained optimum when cold; `LIMITED` when the stage projection
/// moved the (shifted) first stage or the final projection moved the input.
#[test]
fn zero_iterations_project_the_start() {
    let t = coupled32();
    let t0 = with_iterations(t, 0);
    let mut rng = Rng(15);
    let mut mem = VecMemory::new(8);
    let (mut limited, mut moved) = (0, 0);
    for n in 0..60 {
        let mut x = || -> [f32; 3] { from_fn(|_| rng.range(-4.0, 4.0) as f32) };
        match n % 3 {
            0 => mem.1 = false,
            1 => {
                run(t, &x(), &[0.0; 3], &mut mem);
            }
            _ => {} // warm from the previous 0-iteration call
        }
        let old: Option<Vec<_>> = (0..4).map(|k| t.predicted_input(&mut mem, k)).collect();
        let x2 = x();
        let (r, u) = run(&t0, &x2, &[0.0; 3], &mut mem);
        assert_eq!(r.iterations, 0);
        assert!(!r
            .status
            .intersects(Status::FALLBACK | Status::INVALID_TABLE));
        let new: Option<Vec<_>> = (0..4).map(|k| t.predicted_input(&mut mem, k)).collect();
        let new = new.expect("warm");
        if let Some(old) = old {
            assert_eq!(new[..3], old[1..], "shifted by one stage");
            assert_eq!(new[3], old[3], "the last stage kept");
        } else {
            let g = &t.unconstrained_gain;
            let n = t.horizon; // input i at stage 0 is row i n
            let v: [f32; 2] = from_fn(|i| (0..3).fold(0.0, |a, j| a + g[3 * i * n + j] * x2[j]));
            let mut pv = [0.0f32; 2];
            t.scaled_limits.project(&v, &[0.0; 2], &mut pv);
            assert_eq!(new[0], from_fn(|j| t.u_trim[j] + t.input_scale[j] * pv[j]));
            let t_0 = [mem.0[0][0], mem.0[0][n]];
            assert_eq!(t_0, v, "cold: t = the unconstrained optimum");
        }
        let mut p = [0.0f32; 2];
        let projected = t.constraints.project(&new[0], &t.u_trim, &mut p).iterations > 0;
        assert_eq!(u, p, "the projection of the start");
        let t0 = [mem.0[0][0], mem.0[0][t.horizon]];
        let mut pt = [0.0f32; 2];
        let y_pos = t.scaled_limits.project(&t0, &[0.0; 2], &mut pt).iterations > 0;
        assert_eq!(r.status.contains(Status::LIMITED), y_pos || projected);
        limited += usize::from(y_pos);
        moved += usize::from(projected);
    }
    // the stage projection already puts the input inside: the final one
    // only ever corrects rounding
    assert!(
        limited > 3 && limited < 60,
        "limited {limited}, moved {moved}"
    );
}

/// Any f32: realistic, huge, or not finite.
fn any_f32() -> impl Strategy<Value = f32> {
    let (inf, max) = (f32::INFINITY, f32::MAX);
    let special = vec![f32::NAN, inf, -inf, max, -max];
    prop_oneof![
        3 => -5.0f32..5.0,
        2 => proptest::num::f32::ANY,
        1 => proptest::sample::select(special),
        1 => -1e30f32..1e30,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Cases 8 and 9. Reference: the guarantee of `Mpc::solve`, and
    /// determinism: a fresh, then a warm call on a fixed-size workspace and
    /// on `Vec` memory behind `dyn` give the same bits.
    #[test]
    fn solve_is_feasible_and_deterministic(
        x in proptest::array::uniform3(any_f32()),
        x_ref in proptest::array::uniform3(any_f32()),
        x2 in proptest::array::uniform3(any_f32()),
        iterations in 0u32..50,
    ) {
        let t = with_iterations(coupled32(), iterations);
        let (mut a, mut b) = (Ws4::new(), VecMemory::new(8));
        for x in [x, x2] {
            let (r, u) = run(&t, &x, &x_ref, &mut a);
            let (rb, ub) = run(&t, &x, &x_ref, &mut b as &mut dyn AdmmMemory<f32>);
            prop_assert_eq!(bits((r, u)), bits((rb, ub)));
            prop_assert!(t.constraints.is_feasible(&u), "{:?} {:?}", u, r);
            if r.status.contains(Status::FALLBACK) {
                prop_assert_eq!(u, t.u_trim);
            }
            if x.iter().chain(&x_ref).any(|v| !v.is_finite()) {
                prop_assert_eq!(r, solved(FELL_BACK, 0));
            } else if r.status.contains(Status::NON_FINITE_STATE) {
                // an overflow: before the loop (w) or after it
                prop_assert!(r.status == FELL_BACK && [0, iterations].contains(&r.iterations));
            } else {
                prop_assert_eq!(r.iterations, iterations);
                prop_assert!(!r.status.contains(Status::INVALID_TABLE));
            }
        }
    }
}

/// A first stage strictly inside the limits at the solution is not reported
/// as `LIMITED` (regression of the former row splitting, whose multiplier
/// kept a rounding residue): at the fixed point `t_0 = z_0`, inside.
#[test]
fn an_inactive_first_stage_is_not_limited() {
    let mut qp = coupled_qp(5, 2);
    qp.rho = 0.37;
    let x = [1.448873746846342, -1.0284633582554252, 0.006604302614751312];
    let ((c, b), v) = (qp.stacked(), qp.enumerate(&x));
    assert!((0..4).all(|i| dot(&c[i], &v) < b[i] - 1e-3), "no row binds");
    let mut mem = VecMemory::new(4);
    let (r, _) = run(&qp.table(20_000, |x| x), &x, &[0.0; 3], &mut mem);
    assert_eq!(r.status, Status::EMPTY); // was LIMITED
}

/// Regression: zero constraint rows (or states) made `chunks_exact(0)` panic;
/// such tables are now refused as invalid.
#[test]
fn tables_without_rows_are_invalid_not_a_panic() {
    let m: Mpc<'_, f64, 1, 1, 0> = Mpc {
        format_version: gainsched_runtime::FORMAT_VERSION,
        horizon: 1,
        x_trim: [0.0],
        u_trim: [0.0],
        constraints: InputConstraints { g: [], h: [] },
        input_scale: [1.0],
        scaled_limits: InputConstraints { g: [], h: [] },
        coupled: None,
        input_blocks: &[1],
        kkt_inverse: &[1.0],
        state_gain: &[-1.0],
        unconstrained_gain: &[-1.0],
        settings: AdmmSettings {
            rho: 1.0,
            alpha: 1.0,
            momentum: 0.0,
            start: 1.0,
            iterations: 3,
        },
    };
    assert!(!m.layout_ok());
    let mut ws = AdmmWorkspace::<f64, 1>::new();
    let mut u = [9.0];
    let r = m.solve(&[2.0], &[0.0], &mut ws, &mut u);
    assert_eq!(r.status, Status::INVALID_TABLE);
    assert_eq!(u, [0.0]);
}
