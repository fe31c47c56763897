//! Linearization at an operating point and exact zero-order-hold discretization.

use crate::linalg::dense::{self, Lu};
use crate::model::{jacobians, Dynamics};
use faer::{Mat, MatRef};

/// A linearization `dx' = A dx + B du` about `(x, u)`.
#[derive(Debug, Clone)]
pub struct Linearization {
    /// `df/dx`.
    pub a: Mat<f64>,
    /// `df/du`.
    pub b: Mat<f64>,
}

/// Exact Jacobians of the model at `(x, u)` (forward-mode dual numbers).
pub fn linearize<M: Dynamics + ?Sized>(model: &M, x: &[f64], u: &[f64]) -> Linearization {
    let (a, b) = jacobians(model, x, u);
    Linearization { a, b }
}

/// Why a discretization failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiscretizeError {
    /// The rate is not a positive finite number.
    #[error("controller rate must be a positive finite number of Hz, got {0}")]
    BadRate(f64),
    /// `A` or `B` has NaN or infinite entries.
    #[error("cannot discretize: the continuous-time matrices are not finite")]
    NonFinite,
    /// The Pade denominator was singular (cannot happen for finite input; kept
    /// as a typed error rather than a panic).
    #[error("matrix exponential: singular Pade denominator")]
    Singular,
}

/// Exact zero-order hold of `(A, B)` with period `1 / rate_hz`:
/// `exp([[A, B], [0, 0]] T) = [[A_d, B_d], [0, I]]`.
pub fn zoh(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    rate_hz: f64,
) -> Result<(Mat<f64>, Mat<f64>), DiscretizeError> {
    let (n, m) = (a.nrows(), b.ncols());
    let e = zoh_exp(a, b, rate_hz)?;
    let (ad, bd) = zoh_parts(&e, n, m);
    let ad = ad.to_owned();
    let bd = bd.to_owned();
    dense::pool::give(e);
    Ok((ad, bd))
}

/// `A_d` and `B_d` as views of the exponential returned by [`zoh_exp`].
pub fn zoh_parts(e: &[f64], n: usize, m: usize) -> (MatRef<'_, f64>, MatRef<'_, f64>) {
    let nn = n + m;
    (
        MatRef::from_column_major_slice_with_stride(e, n, n, nn),
        MatRef::from_column_major_slice_with_stride(&e[n * nn..], n, m, nn),
    )
}

/// The column-major `(n + m) x (n + m)` exponential of [`zoh`], from the
/// buffer pool (give it back when done): the same bits as `zoh`'s
/// matrices, without their allocations.
pub fn zoh_exp(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    rate_hz: f64,
) -> Result<Vec<f64>, DiscretizeError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(DiscretizeError::BadRate(rate_hz));
    }
    if !dense::all_finite(a) || !dense::all_finite(b) {
        return Err(DiscretizeError::NonFinite);
    }
    let (n, m) = (a.nrows(), b.ncols());
    let t = 1.0 / rate_hz;
    // [[A T, B T], [0, 0]], column-major
    let nn = n + m;
    let mut aug = dense::pool::take(nn * nn);
    for (j, col) in aug.chunks_exact_mut(nn).enumerate() {
        for (i, v) in col[..n].iter_mut().enumerate() {
            *v = if j < n { a[(i, j)] } else { b[(i, j - n)] } * t;
        }
    }
    let e = expm_raw(&aug, nn);
    dense::pool::give(aug);
    e
}

/// Pade coefficients `b_0..b_m` for `m = 3, 5, 7, 9, 13` and the largest
/// 1-norm `theta_m` for which the [m/m] approximant reaches unit roundoff
/// without scaling (Higham 2005, "The scaling and squaring method for the
/// matrix exponential revisited", Table 2.3 and Algorithm 2.3).
const PADE3: [f64; 4] = [120.0, 60.0, 12.0, 1.0];
const PADE5: [f64; 6] = [30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0];
const PADE7: [f64; 8] = [
    17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0,
];
const PADE9: [f64; 10] = [
    17643225600.0,
    8821612800.0,
    2075673600.0,
    302702400.0,
    30270240.0,
    2162160.0,
    110880.0,
    3960.0,
    90.0,
    1.0,
];
const PADE13: [f64; 14] = [
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
];
const THETA: [(f64, &[f64]); 4] = [
    (1.495585217958292e-2, &PADE3),
    (2.53939833006323e-1, &PADE5),
    (9.504178996162932e-1, &PADE7),
    (2.097847961257068e0, &PADE9),
];
const THETA13: f64 = 5.371920351148152;

/// Matrix exponential by Higham's (2005) scaling and squaring: the lowest
/// Pade degree `m` in {3, 5, 7, 9} with `|M|_1 <= theta_m` (no scaling), else
/// the [13/13] approximant of `M / 2^s` with `s = max(0, ceil(log2(|M|_1 /
/// theta13)))`, squared `s` times. Every degree reaches unit roundoff in
/// backward error; low degrees just cost fewer products (at a 1 kHz rate the
/// augmented RoboFly matrix needs degree 5: three products instead of six).
///
/// A matrix whose pattern decouples into blocks (see
/// [`crate::linalg::blocks`]; RoboFly's augmented ZOH matrix at zero roll is
/// an 8 x 8 longitudinal and a 5 x 5 lateral block) is exponentiated block
/// by block, with the degree and scaling chosen from the 1-norm of the whole
/// matrix, so every block sees the same operations as in the undivided
/// computation.
pub fn expm(m: MatRef<'_, f64>) -> Result<Mat<f64>, DiscretizeError> {
    let n = m.nrows();
    let raw: Vec<f64> = (0..n)
        .flat_map(|j| (0..n).map(move |i| m[(i, j)]))
        .collect();
    let e = expm_raw(&raw, n)?;
    Ok(Mat::from_fn(n, n, |i, j| e[j * n + i]))
}

/// [`expm`] of the column-major `n x n` buffer `m`, block by block.
fn expm_raw(m: &[f64], n: usize) -> Result<Vec<f64>, DiscretizeError> {
    let parts = crate::linalg::blocks::of_matrix(MatRef::from_column_major_slice(m, n, n));
    expm_blocks(m, n, &parts)
}

/// [`expm_raw`] over given blocks (a partition of the indices that
/// decouples `m`).
fn expm_blocks(m: &[f64], n: usize, parts: &[Vec<usize>]) -> Result<Vec<f64>, DiscretizeError> {
    use crate::linalg::blocks;
    let norm = m
        .chunks_exact(n.max(1))
        .map(|col| col.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut out = dense::pool::take(n * n);
    for b in parts {
        let k = b.len();
        let mut raw = dense::pool::take(k * k);
        blocks::gather(m, n, b, &mut raw);
        let r = dense::by_size!(k, expm_sized(&raw, norm));
        dense::pool::give(raw);
        let r = r?;
        for (jj, &j) in b.iter().enumerate() {
            for (ii, &i) in b.iter().enumerate() {
                out[j * n + i] = r[jj * k + ii];
            }
        }
        dense::pool::give(r);
    }
    Ok(out)
}

/// [`expm`] on a column-major buffer, for a dimension `size` (see
/// [`dense::Size`]: small sizes run unrolled kernels, same arithmetic);
/// `norm` is the 1-norm that picks the degree and the scaling.
fn expm_sized<S: dense::Size>(size: S, m: &[f64], norm: f64) -> Result<Vec<f64>, DiscretizeError> {
    use dense::pool;
    let n = size.get();
    let mut id = pool::take(n * n);
    for i in 0..n {
        id[i * n + i] = 1.0;
    }
    let mul = |a: &[f64], b: &[f64]| {
        let mut c = pool::take(n * n);
        size.mul(a, b, &mut c);
        c
    };
    // (V - U)^-1 (V + U); gives back u and v
    let rational = |u: Vec<f64>, v: Vec<f64>| -> Result<Vec<f64>, DiscretizeError> {
        let mut p = pool::take(n * n);
        let mut q = pool::take(n * n);
        for (((p, q), v), u) in p.iter_mut().zip(q.iter_mut()).zip(&v).zip(&u) {
            *p = v + u;
            *q = v - u;
        }
        pool::give(u);
        pool::give(v);
        let mut lu = Lu::identity(n);
        let factored = size.factor(&mut lu, &q);
        pool::give(q);
        if factored.is_err() {
            pool::give(p);
            return Err(DiscretizeError::Singular);
        }
        let mut scratch = pool::take(n);
        size.solve(&lu, &mut p, &mut scratch);
        pool::give(scratch);
        Ok(p)
    };
    if let Some((_, b)) = THETA.iter().find(|(theta, _)| norm <= *theta) {
        // powers I, A^2, A^4, ... (A^2 is not multiplied by I: the same bits
        // for an n^3 product); U = A sum_odd b_k A^(k-1), V = sum_even b_k A^k
        let a2 = mul(m, m);
        let mut powers = Vec::with_capacity(b.len() / 2);
        powers.push(id);
        for k in 1..b.len() / 2 {
            let next = if k == 1 {
                let mut c = pool::take(n * n);
                c.copy_from_slice(&a2);
                c
            } else {
                mul(&powers[k - 1], &a2)
            };
            powers.push(next);
        }
        pool::give(a2);
        let mut u_even = pool::take(n * n);
        let mut v = pool::take(n * n);
        for (k, pk) in powers.iter().enumerate() {
            for ((ue, ve), x) in u_even.iter_mut().zip(v.iter_mut()).zip(pk) {
                *ue += b[2 * k + 1] * x;
                *ve += b[2 * k] * x;
            }
        }
        powers.into_iter().for_each(pool::give);
        let u = mul(m, &u_even);
        pool::give(u_even);
        return rational(u, v);
    }
    // s = ceil(log2(norm / theta13)), found by doubling in exact arithmetic
    // (a platform's log2 may round either way at a power of two)
    let ratio = norm / THETA13;
    let (mut s, mut pow) = (0i32, 1.0f64);
    while ratio > pow {
        s += 1;
        pow *= 2.0;
    }
    let scale = 0.5f64.powi(s);
    let a: Vec<f64> = m.iter().map(|v| scale * v).collect();
    let a2 = mul(&a, &a);
    let a4 = mul(&a2, &a2);
    let a6 = mul(&a4, &a2);
    let b = &PADE13;
    let lin = |c6: f64, c4: f64, c2: f64, c0: f64| -> Vec<f64> {
        (0..n * n)
            .map(|e| c6 * a6[e] + c4 * a4[e] + c2 * a2[e] + c0 * id[e])
            .collect()
    };
    // U = A [A6 (b13 A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I]
    let u_inner = mul(&a6, &lin(b[13], b[11], b[9], 0.0));
    let u_poly: Vec<f64> = u_inner
        .iter()
        .zip(lin(b[7], b[5], b[3], b[1]))
        .map(|(x, y)| x + y)
        .collect();
    let u = mul(&a, &u_poly);
    // V = A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I
    let v_inner = mul(&a6, &lin(b[12], b[10], b[8], 0.0));
    let v: Vec<f64> = v_inner
        .iter()
        .zip(lin(b[6], b[4], b[2], b[0]))
        .map(|(x, y)| x + y)
        .collect();
    let mut r = rational(u, v)?;
    for _ in 0..s {
        r = mul(&r, &r);
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::dense::from_rows;

    #[test]
    fn scalar_system_closed_form() {
        // x' = a x + b u: A_d = e^{aT}, B_d = (e^{aT} - 1) b / a.
        for (a, b, rate) in [(-2.0, 3.0, 10.0), (0.7, -1.5, 1.0), (-50.0, 2.0, 3.0)] {
            let (ad, bd) = zoh(
                from_rows(&[&[a]]).as_ref(),
                from_rows(&[&[b]]).as_ref(),
                rate,
            )
            .unwrap();
            let t = 1.0 / rate;
            let ead = f64::exp(a * t);
            assert!((ad[(0, 0)] - ead).abs() <= 1e-15 * ead.max(1.0));
            let ebd = (ead - 1.0) * b / a;
            assert!(
                (bd[(0, 0)] - ebd).abs() <= 2e-15 * ebd.abs(),
                "{} vs {ebd}",
                bd[(0, 0)]
            );
        }
    }

    #[test]
    fn double_integrator_closed_form() {
        // x'' = u: A_d = [[1, T], [0, 1]], B_d = [T^2/2, T].
        let a = from_rows(&[&[0.0, 1.0], &[0.0, 0.0]]);
        let b = from_rows(&[&[0.0], &[1.0]]);
        for rate in [1000.0, 50.0, 0.1] {
            let t = 1.0 / rate;
            let (ad, bd) = zoh(a.as_ref(), b.as_ref(), rate).unwrap();
            let want_a = from_rows(&[&[1.0, t], &[0.0, 1.0]]);
            let want_b = from_rows(&[&[t * t / 2.0], &[t]]);
            assert!(dense::fro((&ad - &want_a).as_ref()) <= 1e-15 * (1.0 + t));
            assert!(dense::fro((&bd - &want_b).as_ref()) <= 1e-15 * (t + t * t));
        }
    }

    #[test]
    fn expm_of_rotation_generator_needs_scaling() {
        // exp([[0, w], [-w, 0]]) = [[cos w, sin w], [-sin w, cos w]]; |M|_1 = w = 40
        // forces several squarings.
        let w = 40.0;
        let e = expm(from_rows(&[&[0.0, w], &[-w, 0.0]]).as_ref()).unwrap();
        let want = from_rows(&[&[w.cos(), w.sin()], &[-w.sin(), w.cos()]]);
        assert!(dense::fro((&e - &want).as_ref()) < 1e-12);
    }

    #[test]
    fn every_pade_degree_matches_the_rotation_closed_form() {
        // |M|_1 = w picks degree 3, 5, 7, 9 and 13 (with and without scaling)
        for w in [0.01, 0.2, 0.9, 2.0, 5.0, 40.0] {
            let e = expm(from_rows(&[&[0.0, w], &[-w, 0.0]]).as_ref()).unwrap();
            let want = from_rows(&[&[w.cos(), w.sin()], &[-w.sin(), w.cos()]]);
            let err = dense::fro((&e - &want).as_ref());
            assert!(err < 1e-15 * (1.0 + w * w), "w = {w}: error {err:.3e}");
        }
    }

    #[test]
    fn blocks_give_the_bits_of_the_undivided_exponential() {
        // an interleaved ZOH-like pattern (0, 2, 4 | 1, 3), at several norms
        // (every Pade degree, with and without scaling)
        for s in [0.01, 0.2, 0.9, 2.0, 5.0, 40.0] {
            let m = Mat::from_fn(5, 5, |i, j| {
                if i % 2 != j % 2 || i == 4 {
                    0.0
                } else {
                    s * (((3 * i + 7 * j) % 5) as f64 - 2.0) / 4.0
                }
            });
            let parts = crate::linalg::blocks::of_matrix(m.as_ref());
            assert_eq!(parts.len(), 2);
            let mr = m.as_ref();
            let raw: Vec<f64> = (0..5)
                .flat_map(|j| (0..5).map(move |i| mr[(i, j)]))
                .collect();
            let split = expm_blocks(&raw, 5, &parts).unwrap();
            let whole = expm_blocks(&raw, 5, &[(0..5).collect()]).unwrap();
            assert_eq!(
                expm(m.as_ref()).unwrap(),
                Mat::from_fn(5, 5, |i, j| split[j * 5 + i])
            );
            for i in 0..5 {
                for j in 0..5 {
                    // same bits, up to the sign of an exact zero between blocks
                    let (x, y) = (split[j * 5 + i], whole[j * 5 + i]);
                    assert!(
                        x.to_bits() == y.to_bits() || (x == 0.0 && y == 0.0),
                        "s = {s}"
                    );
                }
            }
        }
    }

    #[test]
    fn bad_rate_is_rejected() {
        let a = from_rows(&[&[0.0]]);
        assert_eq!(
            zoh(a.as_ref(), a.as_ref(), 0.0).unwrap_err(),
            DiscretizeError::BadRate(0.0)
        );
        assert!(zoh(a.as_ref(), a.as_ref(), f64::NAN).is_err());
    }
}
