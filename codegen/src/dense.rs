//! Deterministic dense kernels for the design stage.
//!
//! Every number that ends up in a generated table (trim, Jacobians, ZOH,
//! Riccati solution, gains) is computed with the products and the LU
//! factorization in this file. They are plain loops in a fixed order, with no
//! runtime CPU-feature dispatch and no fused multiply-add, so the result is
//! bit-identical on every machine and thread count. faer's own kernels pick
//! AVX2/AVX-512/FMA paths at run time, which changes the last bits; we use faer
//! for its matrix type and for the decompositions that only *certify* a result
//! (eigenvalues, singular values), never for numbers that are emitted.
//!
//! Matrices are faer's column-major [`Mat<f64>`]; the inner loops run down
//! contiguous columns so the compiler can vectorize them without reassociating.

use faer::{Mat, MatRef};

/// `A * B`.
pub fn mul(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    assert_eq!(a.ncols(), b.nrows(), "mul: inner dimensions");
    let (n, p, m) = (a.nrows(), a.ncols(), b.ncols());
    let mut c = Mat::<f64>::zeros(n, m);
    for j in 0..m {
        let cj = c.col_as_slice_mut(j);
        for k in 0..p {
            let bkj = b[(k, j)];
            if bkj == 0.0 {
                continue;
            }
            let ak = a.col(k);
            for (i, ci) in cj.iter_mut().enumerate().take(n) {
                *ci += ak[i] * bkj;
            }
        }
    }
    c
}

/// `A^T * B`.
pub fn mul_tn(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    assert_eq!(a.nrows(), b.nrows(), "mul_tn: inner dimensions");
    let (n, m) = (a.ncols(), b.ncols());
    let p = a.nrows();
    Mat::from_fn(n, m, |i, j| {
        let mut s = 0.0;
        for k in 0..p {
            s += a[(k, i)] * b[(k, j)];
        }
        s
    })
}

/// `A * B^T`.
pub fn mul_nt(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    mul(a, b.transpose())
}

/// `(M + M^T) / 2`, restoring the symmetry that rounding erodes.
pub fn symmetrize(m: MatRef<'_, f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| 0.5 * (m[(i, j)] + m[(j, i)]))
}

/// Frobenius norm, accumulated in a fixed order.
pub fn fro(m: MatRef<'_, f64>) -> f64 {
    let mut s = 0.0;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            s += m[(i, j)] * m[(i, j)];
        }
    }
    s.sqrt()
}

/// Induced 1-norm (largest absolute column sum).
pub fn norm1(m: MatRef<'_, f64>) -> f64 {
    (0..m.ncols())
        .map(|j| (0..m.nrows()).map(|i| m[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// `M` scaled by `s`.
pub fn scale(m: MatRef<'_, f64>, s: f64) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| s * m[(i, j)])
}

/// `A + s * B`.
pub fn axpy(a: MatRef<'_, f64>, s: f64, b: MatRef<'_, f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] + s * b[(i, j)])
}

/// `A + c I` for square `A`.
pub fn add_diag(a: MatRef<'_, f64>, c: f64) -> Mat<f64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| {
        a[(i, j)] + if i == j { c } else { 0.0 }
    })
}

/// True when every entry is finite.
pub fn all_finite(m: MatRef<'_, f64>) -> bool {
    (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()))
}

/// A matrix built from rows (test and parsing helper).
pub fn from_rows(rows: &[&[f64]]) -> Mat<f64> {
    let n = rows.len();
    let m = rows.first().map_or(0, |r| r.len());
    Mat::from_fn(n, m, |i, j| rows[i][j])
}

/// The LU factorization failed: a pivot was exactly zero or the matrix is
/// numerically singular (reciprocal pivot growth below `1e-14`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Singular {
    /// Smallest pivot magnitude over largest.
    pub pivot_ratio: f64,
}

/// LU factorization with partial pivoting, `P A = L U`, stored in place.
#[derive(Debug, Clone)]
pub struct Lu {
    lu: Mat<f64>,
    perm: Vec<usize>,
    /// Smallest pivot magnitude over largest: a cheap conditioning warning.
    pub pivot_ratio: f64,
}

impl Lu {
    /// Factorizes a square matrix.
    pub fn new(a: MatRef<'_, f64>) -> Result<Self, Singular> {
        assert_eq!(a.nrows(), a.ncols(), "Lu::new: square matrix");
        let n = a.nrows();
        let mut lu = a.to_owned();
        let mut perm: Vec<usize> = (0..n).collect();
        let (mut pmin, mut pmax) = (f64::INFINITY, 0.0f64);
        for k in 0..n {
            let mut p = k;
            let mut best = lu[(k, k)].abs();
            for i in k + 1..n {
                let v = lu[(i, k)].abs();
                if v > best {
                    best = v;
                    p = i;
                }
            }
            pmin = pmin.min(best);
            pmax = pmax.max(best);
            if best == 0.0 || !best.is_finite() {
                return Err(Singular { pivot_ratio: 0.0 });
            }
            if p != k {
                perm.swap(p, k);
                for j in 0..n {
                    let t = lu[(k, j)];
                    lu[(k, j)] = lu[(p, j)];
                    lu[(p, j)] = t;
                }
            }
            let pivot = lu[(k, k)];
            for i in k + 1..n {
                lu[(i, k)] /= pivot;
            }
            for j in k + 1..n {
                let ukj = lu[(k, j)];
                if ukj == 0.0 {
                    continue;
                }
                for i in k + 1..n {
                    let lik = lu[(i, k)];
                    lu[(i, j)] -= lik * ukj;
                }
            }
        }
        let pivot_ratio = if n == 0 { 1.0 } else { pmin / pmax };
        if pivot_ratio < 1e-14 {
            return Err(Singular { pivot_ratio });
        }
        Ok(Self {
            lu,
            perm,
            pivot_ratio,
        })
    }

    /// Solves `A X = B`.
    pub fn solve(&self, b: MatRef<'_, f64>) -> Mat<f64> {
        let n = self.lu.nrows();
        let mut x = Mat::from_fn(n, b.ncols(), |i, j| b[(self.perm[i], j)]);
        for j in 0..x.ncols() {
            let xj = x.col_as_slice_mut(j);
            for k in 0..n {
                let v = xj[k];
                if v != 0.0 {
                    for (i, xi) in xj.iter_mut().enumerate().skip(k + 1) {
                        *xi -= self.lu[(i, k)] * v;
                    }
                }
            }
            for k in (0..n).rev() {
                xj[k] /= self.lu[(k, k)];
                let v = xj[k];
                if v != 0.0 {
                    for (i, xi) in xj.iter_mut().enumerate().take(k) {
                        *xi -= self.lu[(i, k)] * v;
                    }
                }
            }
        }
        x
    }

    /// Solves `A^T X = B`.
    pub fn solve_transpose(&self, b: MatRef<'_, f64>) -> Mat<f64> {
        let n = self.lu.nrows();
        let mut y = b.to_owned();
        for j in 0..y.ncols() {
            let yj = y.col_as_slice_mut(j);
            // U^T z = b
            for k in 0..n {
                let mut s = yj[k];
                for (i, yi) in yj.iter().enumerate().take(k) {
                    s -= self.lu[(i, k)] * yi;
                }
                yj[k] = s / self.lu[(k, k)];
            }
            // L^T w = z
            for k in (0..n).rev() {
                let mut s = yj[k];
                for (i, yi) in yj.iter().enumerate().skip(k + 1) {
                    s -= self.lu[(i, k)] * yi;
                }
                yj[k] = s;
            }
        }
        // undo the row permutation: x[perm[i]] = w[i]
        let mut x = Mat::<f64>::zeros(n, b.ncols());
        for j in 0..b.ncols() {
            for i in 0..n {
                x[(self.perm[i], j)] = y[(i, j)];
            }
        }
        x
    }

    /// `A^{-1}`.
    pub fn inverse(&self) -> Mat<f64> {
        let n = self.lu.nrows();
        self.solve(Mat::<f64>::identity(n, n).as_ref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lu_solves_both_ways() {
        let a = from_rows(&[&[0.0, 2.0, 1.0], &[1.0, 1.0, 0.0], &[3.0, 0.0, 4.0]]);
        let b = from_rows(&[&[1.0, 0.0], &[2.0, 1.0], &[3.0, -1.0]]);
        let lu = Lu::new(a.as_ref()).unwrap();
        let x = lu.solve(b.as_ref());
        let r = &mul(a.as_ref(), x.as_ref()) - &b;
        assert!(fro(r.as_ref()) < 1e-14);
        let xt = lu.solve_transpose(b.as_ref());
        let rt = &mul_tn(a.as_ref(), xt.as_ref()) - &b;
        assert!(fro(rt.as_ref()) < 1e-14);
    }

    #[test]
    fn singular_matrix_is_reported() {
        let a = from_rows(&[&[1.0, 2.0], &[2.0, 4.0]]);
        assert!(Lu::new(a.as_ref()).is_err());
    }
}
