//! Test helpers: a deterministic RNG, leaked tables, the RoboFly polytope,
//! and reference algorithms written independently of the runtime (linear
//! scans, brute-force enumeration, Gaussian elimination in f64).

use gainsched_runtime::InputConstraints;

/// SplitMix64: small, deterministic, good enough for test data.
pub struct Rng(pub u64);

impl Rng {
    /// Next raw 64-bit value.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// Uniform index in `0..n`.
    pub fn index(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// Leaks a vector into the `'static` slice a `Schedule` needs.
pub fn leak<T>(v: Vec<T>) -> &'static [T] {
    Box::leak(v.into_boxed_slice())
}

/// Strictly increasing, non-uniform breakpoints on `[lo, hi]`.
pub fn axis(rng: &mut Rng, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    if n == 1 {
        return vec![lo];
    }
    let mut gaps: Vec<f64> = (0..n - 1).map(|_| rng.range(0.2, 1.0)).collect();
    let total: f64 = gaps.iter().sum();
    for g in &mut gaps {
        *g *= (hi - lo) / total;
    }
    let mut b = vec![lo];
    for g in gaps {
        b.push(b.last().copied().unwrap_or(lo) + g);
    }
    b
}

/// Multilinear interpolation by the textbook formula: per axis a linear scan
/// for the bracket (clamped to the grid), then the sum over all `2^NS`
/// corners of `prod_j (t_j or 1 - t_j)` times the corner value.
pub fn multilinear(axes: &[&[f64]], s: &[f64], value: impl Fn(&[usize]) -> f64) -> f64 {
    let ns = axes.len();
    let mut lo = vec![0usize; ns];
    let mut t = vec![0.0f64; ns];
    for j in 0..ns {
        let b = axes[j];
        let x = s[j].clamp(b[0], b[b.len() - 1]);
        if b.len() == 1 {
            continue;
        }
        let mut i = 0;
        while i + 2 < b.len() && x >= b[i + 1] {
            i += 1;
        }
        lo[j] = i;
        t[j] = (x - b[i]) / (b[i + 1] - b[i]);
    }
    let mut sum = 0.0;
    for corner in 0..(1usize << ns) {
        let mut w = 1.0;
        let mut idx = vec![0usize; ns];
        for j in 0..ns {
            let up = (corner >> j) & 1 == 1;
            if axes[j].len() == 1 {
                if up {
                    w = 0.0;
                }
                continue;
            }
            idx[j] = lo[j] + usize::from(up);
            w *= if up { t[j] } else { 1.0 - t[j] };
        }
        if w != 0.0 {
            sum += w * value(&idx);
        }
    }
    sum
}

/// Row-major node index, last axis fastest.
pub fn node_index(lens: &[usize], idx: &[usize]) -> usize {
    idx.iter().zip(lens).fold(0, |acc, (i, n)| acc * n + i)
}

/// All multi-indices of a grid, in node order.
pub fn all_nodes(lens: &[usize]) -> Vec<Vec<usize>> {
    let mut out = vec![vec![]];
    for &n in lens {
        out = out
            .into_iter()
            .flat_map(|p| {
                (0..n).map(move |i| {
                    let mut q = p.clone();
                    q.push(i);
                    q
                })
            })
            .collect();
    }
    out
}

/// The RoboFly polytope of MODEL.md: `A ± dA ± Vo <= 250`, `A >= 0`, plus
/// a box `A <= 250`, `|dA| <= 150`, `|Vo| <= 150` (8 + 1 rows, volts).
pub fn robofly_g() -> (Vec<[f64; 3]>, Vec<f64>) {
    let g = vec![
        [1.0, 1.0, 1.0],
        [1.0, 1.0, -1.0],
        [1.0, -1.0, 1.0],
        [1.0, -1.0, -1.0],
        [-1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let h = vec![
        250.0, 250.0, 250.0, 250.0, 0.0, 250.0, 150.0, 150.0, 150.0, 150.0,
    ];
    (g, h)
}

/// The RoboFly polytope as runtime constraints in `T`.
pub fn robofly<T: Copy>(conv: impl Fn(f64) -> T) -> InputConstraints<T, 3, 10> {
    let (g, h) = robofly_g();
    InputConstraints {
        g: std::array::from_fn(|i| std::array::from_fn(|j| conv(g[i][j]))),
        h: std::array::from_fn(|i| conv(h[i])),
    }
}

/// Largest active set the brute force enumerates (= the largest NU tested).
const MAX_ACTIVE: usize = 6;

/// Solves `a x = b` (the leading `n x n` block) by Gaussian elimination with
/// partial pivoting; `None` if a pivot is below `1e-10` times the largest
/// entry.
pub fn solve(
    mut a: [[f64; MAX_ACTIVE]; MAX_ACTIVE],
    mut b: [f64; MAX_ACTIVE],
    n: usize,
) -> Option<[f64; MAX_ACTIVE]> {
    let scale = a[..n]
        .iter()
        .flat_map(|r| &r[..n])
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .max(1e-300);
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-10 * scale {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        let pivot_row = a[c];
        for r in c + 1..n {
            let f = a[r][c] / pivot_row[c];
            for (ark, ack) in a[r][c..n].iter_mut().zip(&pivot_row[c..n]) {
                *ark -= f * ack;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; MAX_ACTIVE];
    for c in (0..n).rev() {
        let s: f64 = (c + 1..n).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    Some(x)
}

/// The projection of `v` onto `{u : g u <= h}` by enumerating every active
/// set of at most `nu` rows: for each, the equality-constrained minimizer
/// and its multipliers; the KKT point (feasible, multipliers >= 0) of least
/// distance wins. Exponential, exact, independent of the runtime.
pub fn brute_force_projection(g: &[Vec<f64>], h: &[f64], v: &[f64]) -> Option<Vec<f64>> {
    let nc = g.len();
    let nu = v.len();
    assert!(nu <= MAX_ACTIVE);
    let scale = 1.0 + v.iter().chain(h).fold(0.0f64, |m, x| m.max(x.abs()));
    let tol = 1e-9 * scale;
    let gram: Vec<Vec<f64>> = g
        .iter()
        .map(|a| g.iter().map(|b| dot(a, b)).collect())
        .collect();
    let resid: Vec<f64> = g.iter().zip(h).map(|(a, hi)| dot(a, v) - hi).collect();
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut u = vec![0.0; nu];
    let mut visit = |s: &[usize]| {
        let m = s.len();
        let mut a = [[0.0; MAX_ACTIVE]; MAX_ACTIVE];
        let mut b = [0.0; MAX_ACTIVE];
        for (k, &i) in s.iter().enumerate() {
            for (l, &j) in s.iter().enumerate() {
                a[k][l] = gram[i][j];
            }
            b[k] = resid[i];
        }
        let Some(lambda) = solve(a, b, m) else { return };
        if lambda[..m].iter().any(|&l| l < -tol) {
            return;
        }
        u.copy_from_slice(v);
        for (k, &i) in s.iter().enumerate() {
            for j in 0..nu {
                u[j] -= lambda[k] * g[i][j];
            }
        }
        if (0..nc).any(|i| dot(&g[i], &u) - h[i] > tol) {
            return;
        }
        let dist: f64 = u.iter().zip(v).map(|(a, b)| (a - b) * (a - b)).sum();
        if best.as_ref().is_none_or(|(d, _)| dist < *d) {
            best = Some((dist, u.clone()));
        }
    };
    fn rec(
        start: usize,
        set: &mut Vec<usize>,
        nc: usize,
        nu: usize,
        visit: &mut dyn FnMut(&[usize]),
    ) {
        visit(set);
        if set.len() == nu {
            return;
        }
        for i in start..nc {
            set.push(i);
            rec(i + 1, set, nc, nu, visit);
            set.pop();
        }
    }
    rec(0, &mut Vec::new(), nc, nu, &mut visit);
    best.map(|(_, u)| u)
}

/// `sum_j a_j b_j` in f64.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Worst relative violation `max_i (G_i u - h_i) / (1 + |h_i| + sum_j |G_ij u_j|)`,
/// computed in f64 (exact for f32 data up to 1e-16).
pub fn rel_violation(g: &[Vec<f64>], h: &[f64], u: &[f64]) -> f64 {
    g.iter()
        .zip(h)
        .map(|(row, hi)| {
            let mag: f64 = row.iter().zip(u).map(|(a, b)| (a * b).abs()).sum();
            (dot(row, u) - hi) / (1.0 + hi.abs() + mag)
        })
        .fold(f64::NEG_INFINITY, f64::max)
}
