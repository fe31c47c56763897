//! Eigenvalues of a small dense real matrix: balancing, Householder
//! reduction to upper Hessenberg form, and the Francis double-shift QR
//! iteration (the EISPACK `balanc` / `orthes` / `hqr` sequence; Wilkinson &
//! Reinsch, *Handbook for Automatic Computation* II, 1971; the `hqr` loop as
//! in Press et al., *Numerical Recipes*, 3rd ed., section 11.6).
//!
//! Why not faer's: the design stage asks for the spectrum of a 6 x 6 and a
//! 4 x 4 closed loop at every grid node and cell midpoint (841 spectra on a
//! 21 x 21 grid). At those sizes faer's general eigenvalue solver spends
//! most of its time setting up workspaces and allocating (88 k instructions
//! per RoboFly closed loop, split into its two blocks, callgrind); this
//! routine works in one buffer and takes 38 k. It is also plain scalar code
//! in a fixed order, so the reported eigenvalues are the same bits on every
//! machine, which faer's runtime-dispatched kernels do not promise.
//!
//! Accuracy: the steps are backward stable (balancing scales by powers of
//! two, which is exact; Householder reflections and QR sweeps are
//! orthogonal), so each computed eigenvalue is exact for a matrix within a
//! few units of rounding of `|A|`. The tests compare against closed forms and
//! against faer.

use faer::MatRef;

/// The eigenvalues of the square matrix `a` as `(re, im)` pairs (a complex
/// pair adjacent, in the order the QR iteration deflates them). `None` if
/// `a` is not square, an entry is not finite, or the iteration does not
/// converge (more than [`MAX_SWEEPS`] sweeps for one eigenvalue).
pub fn eigenvalues(a: MatRef<'_, f64>) -> Option<Vec<(f64, f64)>> {
    let n = a.nrows();
    if a.ncols() != n {
        return None;
    }
    // row-major working copy, then the reflector's scratch column
    let mut h = crate::linalg::dense::pool::take(n * n + n);
    for i in 0..n {
        for j in 0..n {
            let v = a[(i, j)];
            if !v.is_finite() {
                crate::linalg::dense::pool::give(h);
                return None;
            }
            h[i * n + j] = v;
        }
    }
    let eig = crate::linalg::dense::by_size!(n, sized(&mut h));
    crate::linalg::dense::pool::give(h);
    eig
}

/// The three steps with the size a compile-time constant for small `n`
/// (see [`crate::linalg::dense::Size`]): the loops unroll and lose their bounds
/// checks; the operations and their order do not depend on the instance.
fn sized<S: crate::linalg::dense::Size>(size: S, h: &mut [f64]) -> Option<Vec<(f64, f64)>> {
    let n = size.get();
    let (h, v) = h.split_at_mut(n * n);
    balance(n, h);
    hessenberg(n, h, v);
    hqr(n, h)
}

/// Sweeps of the QR iteration allowed for one eigenvalue (or pair) before
/// the iteration is declared not convergent. EISPACK allows 30; exceptional
/// shifts every 10 sweeps make more of them useful on hard cases.
pub const MAX_SWEEPS: usize = 60;

/// Diagonal similarity by powers of two that makes each row and column of
/// the off-diagonal part comparable in 1-norm (EISPACK `balanc` without the
/// permutation step). Scaling by powers of two is exact.
#[inline(always)]
fn balance(n: usize, a: &mut [f64]) {
    const RADIX: f64 = 2.0;
    const SQRDX: f64 = RADIX * RADIX;
    let mut done = false;
    // every pass that changes something reduces the sum of the norms by at
    // least 5%, so the loop ends; the bound is only a guard
    let mut passes = 0;
    while !done && passes < 100 {
        done = true;
        passes += 1;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += a[j * n + i].abs();
                    r += a[i * n + j].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut g = r / RADIX;
            while c < g {
                f *= RADIX;
                c *= SQRDX;
            }
            g = r * RADIX;
            while c > g {
                f /= RADIX;
                c /= SQRDX;
            }
            if (c + r) / f < 0.95 * s {
                done = false;
                let g = 1.0 / f;
                for j in 0..n {
                    a[i * n + j] *= g;
                }
                for j in 0..n {
                    a[j * n + i] *= f;
                }
            }
        }
    }
}

/// Householder reduction to upper Hessenberg form, in place (row-major);
/// `v`: scratch of at least `n` entries.
#[inline(always)]
fn hessenberg(n: usize, a: &mut [f64], v: &mut [f64]) {
    if n < 3 {
        return;
    }
    for k in 0..n - 2 {
        // reflect x = a[k+1.., k] onto alpha e_1
        let m = n - k - 1;
        let scale: f64 = (k + 1..n).map(|i| a[i * n + k].abs()).sum();
        if scale == 0.0 {
            continue;
        }
        let mut norm2 = 0.0;
        for (t, i) in (k + 1..n).enumerate() {
            v[t] = a[i * n + k] / scale;
            norm2 += v[t] * v[t];
        }
        let x0 = v[0];
        let alpha = -x0.signum() * norm2.sqrt();
        // H = I - v v' / beta with v = x - alpha e_1, beta = alpha (alpha - x0)
        let beta = alpha * (alpha - x0);
        if beta == 0.0 {
            continue;
        }
        v[0] = x0 - alpha;
        let v = &v[..m];
        // from the left: rows k+1.., columns k+1.. (column k is set below)
        for j in k + 1..n {
            let mut s = 0.0;
            for (t, i) in (k + 1..n).enumerate() {
                s += v[t] * a[i * n + j];
            }
            let s = s / beta;
            for (t, i) in (k + 1..n).enumerate() {
                a[i * n + j] -= s * v[t];
            }
        }
        // from the right: all rows, columns k+1..
        for i in 0..n {
            let row = &mut a[i * n + k + 1..i * n + n];
            let mut s = 0.0;
            for (x, vt) in row.iter().zip(v) {
                s += x * vt;
            }
            let s = s / beta;
            for (x, vt) in row.iter_mut().zip(v) {
                *x -= s * vt;
            }
        }
        // the reflected column is alpha e_1 exactly
        a[(k + 1) * n + k] = alpha * scale;
        for i in k + 2..n {
            a[i * n + k] = 0.0;
        }
    }
}

/// Francis double-shift QR on an upper Hessenberg matrix (row-major),
/// eigenvalues only.
#[inline(always)]
fn hqr(n: usize, a: &mut [f64]) -> Option<Vec<(f64, f64)>> {
    let mut out = vec![(0.0, 0.0); n];
    if n == 0 {
        return Some(out);
    }
    let idx = |i: usize, j: usize| i * n + j;
    let eps = f64::EPSILON;
    let mut anorm = 0.0;
    for i in 0..n {
        for j in i.saturating_sub(1)..n {
            anorm += a[idx(i, j)].abs();
        }
    }
    // `nn` is the last row of the active block; `t` the accumulated
    // exceptional shift
    let mut nn = n as isize - 1;
    let mut t = 0.0;
    while nn >= 0 {
        let mut its = 0;
        loop {
            let nu = nn as usize;
            // look for a single small subdiagonal element
            let mut l = nu;
            while l > 0 {
                let mut s = a[idx(l - 1, l - 1)].abs() + a[idx(l, l)].abs();
                if s == 0.0 {
                    s = anorm;
                }
                if a[idx(l, l - 1)].abs() <= eps * s {
                    a[idx(l, l - 1)] = 0.0;
                    break;
                }
                l -= 1;
            }
            let mut x = a[idx(nu, nu)];
            if l == nu {
                // one root found
                out[nu] = (x + t, 0.0);
                nn -= 1;
                break;
            }
            let mut y = a[idx(nu - 1, nu - 1)];
            let mut w = a[idx(nu, nu - 1)] * a[idx(nu - 1, nu)];
            if l + 1 == nu {
                // two roots found
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let z = q.abs().sqrt();
                x += t;
                if q >= 0.0 {
                    let z = p + z.copysign(p);
                    out[nu - 1] = (x + z, 0.0);
                    out[nu] = (if z != 0.0 { x - w / z } else { x + z }, 0.0);
                } else {
                    out[nu - 1] = (x + p, z);
                    out[nu] = (x + p, -z);
                }
                nn -= 2;
                break;
            }
            if its == MAX_SWEEPS {
                return None;
            }
            if its > 0 && its % 10 == 0 {
                // exceptional shift
                t += x;
                for i in 0..=nu {
                    a[idx(i, i)] -= x;
                }
                let s = a[idx(nu, nu - 1)].abs() + a[idx(nu - 1, nu - 2)].abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            its += 1;
            // form the shift and look for two consecutive small subdiagonal
            // elements
            let mut m = nu - 2;
            let (mut p, mut q, mut r);
            loop {
                let z = a[idx(m, m)];
                let rr = x - z;
                let ss = y - z;
                p = (rr * ss - w) / a[idx(m + 1, m)] + a[idx(m, m + 1)];
                q = a[idx(m + 1, m + 1)] - z - rr - ss;
                r = a[idx(m + 2, m + 1)];
                let s = p.abs() + q.abs() + r.abs();
                p /= s;
                q /= s;
                r /= s;
                if m == l {
                    break;
                }
                let u = a[idx(m, m - 1)].abs() * (q.abs() + r.abs());
                let v =
                    p.abs() * (a[idx(m - 1, m - 1)].abs() + z.abs() + a[idx(m + 1, m + 1)].abs());
                if u <= eps * v {
                    break;
                }
                m -= 1;
            }
            for i in m..nu - 1 {
                a[idx(i + 2, i)] = 0.0;
                if i != m {
                    a[idx(i + 2, i - 1)] = 0.0;
                }
            }
            // double QR step on rows l..=nu and columns m..=nu
            for k in m..nu {
                if k != m {
                    p = a[idx(k, k - 1)];
                    q = a[idx(k + 1, k - 1)];
                    r = if k + 1 != nu {
                        a[idx(k + 2, k - 1)]
                    } else {
                        0.0
                    };
                    x = p.abs() + q.abs() + r.abs();
                    if x != 0.0 {
                        p /= x;
                        q /= x;
                        r /= x;
                    }
                }
                let s = (p * p + q * q + r * r).sqrt().copysign(p);
                if s == 0.0 {
                    continue;
                }
                if k == m {
                    if l != m {
                        a[idx(k, k - 1)] = -a[idx(k, k - 1)];
                    }
                } else {
                    a[idx(k, k - 1)] = -s * x;
                }
                p += s;
                let (xx, yy, zz) = (p / s, q / s, r / s);
                q /= p;
                r /= p;
                // row modification
                for j in k..=nu {
                    let mut pp = a[idx(k, j)] + q * a[idx(k + 1, j)];
                    if k + 1 != nu {
                        pp += r * a[idx(k + 2, j)];
                        a[idx(k + 2, j)] -= pp * zz;
                    }
                    a[idx(k + 1, j)] -= pp * yy;
                    a[idx(k, j)] -= pp * xx;
                }
                // column modification
                let last = nu.min(k + 3);
                for i in l..=last {
                    let mut pp = xx * a[idx(i, k)] + yy * a[idx(i, k + 1)];
                    if k + 1 != nu {
                        pp += zz * a[idx(i, k + 2)];
                        a[idx(i, k + 2)] -= pp * r;
                    }
                    a[idx(i, k + 1)] -= pp * q;
                    a[idx(i, k)] -= pp;
                }
            }
        }
    }
    if out.iter().all(|z| z.0.is_finite() && z.1.is_finite()) {
        Some(out)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::DenseSolveCore;
    use faer::Mat;

    fn sorted(mut v: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
        v.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
        v
    }

    /// Largest distance from each eigenvalue to its counterpart (both sorted).
    fn distance(a: &[(f64, f64)], b: &[(f64, f64)]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x.0 - y.0).hypot(x.1 - y.1))
            .fold(0.0, f64::max)
    }

    /// A deterministic stream in [-1, 1) (the design's SplitMix64).
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut g = crate::rng::SplitMix::new(seed);
        move || g.symmetric()
    }

    #[test]
    fn closed_forms() {
        // triangular: the diagonal
        let t = Mat::from_fn(
            5,
            5,
            |i, j| if i <= j { (1 + i + 2 * j) as f64 } else { 0.0 },
        );
        let got = sorted(eigenvalues(t.as_ref()).unwrap());
        let want: Vec<(f64, f64)> = (0..5).map(|i| ((1 + 3 * i) as f64, 0.0)).collect();
        assert!(distance(&got, &want) <= 1e-13, "{got:?}");
        // rotation by w scaled by r: r e^{+-i w}
        let (r, w) = (0.9977f64, 0.3f64);
        let rot = Mat::from_fn(2, 2, |i, j| {
            r * match (i, j) {
                (0, 0) | (1, 1) => w.cos(),
                (0, 1) => -w.sin(),
                _ => w.sin(),
            }
        });
        let got = sorted(eigenvalues(rot.as_ref()).unwrap());
        let want = vec![(r * w.cos(), -r * w.sin()), (r * w.cos(), r * w.sin())];
        assert!(distance(&got, &want) <= 1e-15, "{got:?}");
        // companion matrix of (s - 1)(s - 2)(s - 3)(s^2 + 2 s + 5): roots
        // 1, 2, 3, -1 +- 2i
        let roots = [
            (1.0, 0.0),
            (2.0, 0.0),
            (3.0, 0.0),
            (-1.0, 2.0),
            (-1.0, -2.0),
        ];
        let mut c = vec![(1.0f64, 0.0f64)]; // coefficients, highest first
        for &(zr, zi) in &roots {
            let mut next = c.clone();
            next.push((0.0, 0.0));
            for k in 0..c.len() {
                // next[k+1] -= z c[k]
                next[k + 1].0 -= zr * c[k].0 - zi * c[k].1;
                next[k + 1].1 -= zr * c[k].1 + zi * c[k].0;
            }
            c = next;
        }
        let coeff: Vec<f64> = c.iter().map(|z| z.0).collect();
        let comp = Mat::from_fn(5, 5, |i, j| {
            if i == 0 {
                -coeff[j + 1]
            } else if i == j + 1 {
                1.0
            } else {
                0.0
            }
        });
        let got = sorted(eigenvalues(comp.as_ref()).unwrap());
        let want = sorted(roots.to_vec());
        assert!(distance(&got, &want) <= 1e-12, "{got:?}");
        // 1 x 1 and empty
        let one = Mat::from_fn(1, 1, |_, _| -4.5);
        assert_eq!(eigenvalues(one.as_ref()).unwrap(), vec![(-4.5, 0.0)]);
        let none = Mat::<f64>::zeros(0, 0);
        assert!(eigenvalues(none.as_ref()).unwrap().is_empty());
    }

    #[test]
    fn similar_matrices_from_known_spectra() {
        // V diag(blocks) V^-1 with a known spectrum, V well conditioned
        // (identity plus a small random part), sizes 2 to 10, and 17 and 24
        // (the general instance, past the sized ones)
        let mut rnd = uniform(7);
        for n in (2..=10).chain([17, 24]) {
            let mut want = Vec::new();
            let mut d = Mat::<f64>::zeros(n, n);
            let mut i = 0;
            while i < n {
                if i + 1 < n && rnd() > 0.0 {
                    let (re, im) = (rnd(), 0.5 + rnd().abs());
                    d[(i, i)] = re;
                    d[(i + 1, i + 1)] = re;
                    d[(i, i + 1)] = im;
                    d[(i + 1, i)] = -im;
                    want.push((re, im));
                    want.push((re, -im));
                    i += 2;
                } else {
                    let re = 2.0 * rnd();
                    d[(i, i)] = re;
                    want.push((re, 0.0));
                    i += 1;
                }
            }
            let v = Mat::from_fn(n, n, |i, j| (i == j) as u8 as f64 + 0.2 * rnd());
            let vinv = v.as_ref().partial_piv_lu().inverse();
            let a = &v * &d * &vinv;
            let got = sorted(eigenvalues(a.as_ref()).unwrap());
            let err = distance(&got, &sorted(want));
            // observed: at most 1.8e-15 up to 10, 3.3e-15 at 17
            assert!(err <= 1e-13, "n = {n}: error {err:.3e}");
        }
    }

    #[test]
    fn agrees_with_faer_on_random_and_badly_scaled_matrices() {
        let mut rnd = uniform(11);
        for trial in 0..300 {
            let n = 1 + trial % 12;
            // graded scaling over ten orders of magnitude on some trials
            let graded = trial % 3 == 0;
            let a = Mat::from_fn(n, n, |i, j| {
                let s = if graded {
                    10f64.powi(i as i32 - j as i32)
                } else {
                    1.0
                };
                s * rnd()
            });
            let got = sorted(eigenvalues(a.as_ref()).unwrap());
            let want = sorted(
                a.eigenvalues()
                    .unwrap()
                    .iter()
                    .map(|z| (z.re, z.im))
                    .collect(),
            );
            // both are backward stable; eigenvalues of a random matrix are
            // well conditioned, graded ones less so
            let norm = crate::linalg::dense::fro(a.as_ref()).max(1.0);
            // (observed: 1.7e-15 and 2.5e-8 relative to |A|_F)
            let tol = if graded { 1e-7 } else { 1e-13 } * norm;
            let err = distance(&got, &want);
            assert!(err <= tol, "trial {trial} (n = {n}): {err:.3e}");
        }
    }

    #[test]
    fn not_square_or_not_finite_is_none() {
        assert!(eigenvalues(Mat::<f64>::zeros(2, 3).as_ref()).is_none());
        let mut a = Mat::from_fn(3, 3, |i, j| (i + j) as f64);
        a[(1, 2)] = f64::NAN;
        assert!(eigenvalues(a.as_ref()).is_none());
        a[(1, 2)] = f64::INFINITY;
        assert!(eigenvalues(a.as_ref()).is_none());
    }
}
