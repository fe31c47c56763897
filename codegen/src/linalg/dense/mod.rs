//! Deterministic dense kernels for the design stage.
//!
//! Every number that ends up in a generated table (trim, Jacobians, ZOH,
//! Riccati solution, gains) is computed with the products and the LU
//! factorization here. They are plain loops in a fixed order, with no
//! runtime CPU-feature dispatch and no fused multiply-add, so the result is
//! bit-identical on every machine and thread count. faer's own kernels pick
//! AVX2/AVX-512/FMA paths at run time, which changes the last bits; we use faer
//! for its matrix type and for the decompositions that only *certify* a result
//! (singular values, symmetric eigenvalues), never for numbers that are
//! emitted. General spectra come from [`crate::linalg::eig`]; the models'
//! trigonometric functions from the portable `libm` crate, not the platform's
//! C library (see [`crate::model::Real`]).
//!
//! Matrices are faer's column-major [`Mat<f64>`]; the inner loops run down
//! contiguous columns so the compiler can vectorize them without reassociating.

use faer::{Mat, MatRef};

mod lu;
mod size;

pub use lu::{Lu, Singular};
pub(crate) use size::by_size;
pub use size::{Dyn, Fixed, Size};

/// An owned, contiguous column-major copy (views may be transposed/strided).
fn owned(m: MatRef<'_, f64>) -> Mat<f64> {
    m.to_owned()
}

/// `A * B`: for each column `j` of `C`, `c_j += a_k * b_kj` over `k` in
/// increasing order. Four `k` are taken per pass over `c_j` (one load and
/// store of `c_ij` per four products) without changing the order of the
/// additions, so the result is the same as the plain loop, bit for bit.
pub fn mul(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    assert_eq!(a.ncols(), b.nrows(), "mul: inner dimensions");
    let a = owned(a);
    let mut c = Mat::<f64>::zeros(a.nrows(), b.ncols());
    mul_into(&mut c, &a, b);
    c
}

/// `C = A * B` into an existing `C` of the right shape.
fn mul_into(c: &mut Mat<f64>, a: &Mat<f64>, b: MatRef<'_, f64>) {
    assert_eq!(a.ncols(), b.nrows(), "mul_into: inner dimensions");
    assert_eq!(
        (c.nrows(), c.ncols()),
        (a.nrows(), b.ncols()),
        "mul_into: output shape"
    );
    let (n, p, m) = (a.nrows(), a.ncols(), b.ncols());
    for j in 0..m {
        column(
            &mut c.col_as_slice_mut(j)[..n],
            p,
            |k| &a.col_as_slice(k)[..n],
            |k| b[(k, j)],
        );
    }
}

/// One column of a product, `c_j = sum_k a_k b_kj` with `k` increasing,
/// four `k` per pass over `c_j` (the order of the plain loop): the kernel
/// of [`mul`] and [`raw::mul`], so both give the same bits.
#[inline(always)]
fn column<'a>(cj: &mut [f64], p: usize, a: impl Fn(usize) -> &'a [f64], b: impl Fn(usize) -> f64) {
    let n = cj.len();
    cj.fill(0.0);
    let mut k = 0;
    while k + 4 <= p {
        let (b0, b1, b2, b3) = (b(k), b(k + 1), b(k + 2), b(k + 3));
        let (a0, a1, a2, a3) = (&a(k)[..n], &a(k + 1)[..n], &a(k + 2)[..n], &a(k + 3)[..n]);
        for i in 0..n {
            let mut t = cj[i];
            t += a0[i] * b0;
            t += a1[i] * b1;
            t += a2[i] * b2;
            t += a3[i] * b3;
            cj[i] = t;
        }
        k += 4;
    }
    while k < p {
        let bk = b(k);
        for (ci, x) in cj.iter_mut().zip(a(k)) {
            *ci += x * bk;
        }
        k += 1;
    }
}

/// `A^T * B`.
pub fn mul_tn(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    assert_eq!(a.nrows(), b.nrows(), "mul_tn: inner dimensions");
    mul(a.transpose(), b)
}

/// Applies `f` to every entry of an owned copy.
fn map(m: MatRef<'_, f64>, f: impl Fn(f64) -> f64) -> Mat<f64> {
    let mut c = owned(m);
    for j in 0..c.ncols() {
        for v in c.col_as_slice_mut(j) {
            *v = f(*v);
        }
    }
    c
}

/// `(M + M^T) / 2`, restoring the symmetry that rounding erodes.
pub fn symmetrize(m: MatRef<'_, f64>) -> Mat<f64> {
    let mut c = owned(m);
    for j in 0..c.ncols() {
        for i in 0..j {
            let v = 0.5 * (c[(i, j)] + c[(j, i)]);
            c[(i, j)] = v;
            c[(j, i)] = v;
        }
    }
    c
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

/// `M` scaled by `s`.
pub fn scale(m: MatRef<'_, f64>, s: f64) -> Mat<f64> {
    map(m, |v| s * v)
}

/// `A + s * B`.
pub fn axpy(a: MatRef<'_, f64>, s: f64, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut c = owned(a);
    let b = owned(b);
    for j in 0..c.ncols() {
        for (ci, bi) in c.col_as_slice_mut(j).iter_mut().zip(b.col_as_slice(j)) {
            *ci += s * bi;
        }
    }
    c
}

/// `A + c I` for square `A`.
pub fn add_diag(a: MatRef<'_, f64>, c: f64) -> Mat<f64> {
    let mut m = owned(a);
    for i in 0..m.nrows().min(m.ncols()) {
        m[(i, i)] += c;
    }
    m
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

/// The rows of a matrix, for the JSON documents (arrays of rows).
pub fn to_rows(m: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Kernels on square `n x n` column-major slices, for the hot loops where
/// faer's per-access checks cost more than the arithmetic (`n = 10`). The
/// order of operations is that of [`mul`], so results are bit-identical.
pub mod sq;

/// Kernels on contiguous column-major slices of any shape, with the
/// operations of the matrix functions above in the same order (the same
/// bits), for the per-node code of the design stage: a faer matrix is an
/// aligned allocation (`posix_memalign` under glibc, about a thousand
/// instructions), and a Riccati check made of matrix expressions allocated
/// dozens of them per grid node.
pub mod raw;

/// Reusable buffers for the design stage's per-node temporaries.
///
/// A grid node's trim, ZOH, Riccati solve and checks need a few dozen small
/// work buffers; taking them from the system allocator (glibc's `calloc`
/// and `free`, a few hundred instructions each) cost about a fifth of the
/// pipeline. [`take`](pool::take) hands out a zeroed buffer, reusing one
/// that [`give`](pool::give) returned on the same thread (each rayon worker
/// keeps its own), so the contents never depend on the thread or on earlier
/// work.
pub mod pool;

/// `A - B K` as a contiguous column-major `n x n` buffer: the bits of
/// `&a.to_owned() - &mul(b, k)`. The buffer comes from [`pool`]; give it
/// back when done.
pub fn closed_loop(a: MatRef<'_, f64>, b: MatRef<'_, f64>, k: MatRef<'_, f64>) -> Vec<f64> {
    let (n, m) = (a.nrows(), b.ncols());
    let mut acl = pool::take(n * n);
    let mut buf = pool::take(n * n + 2 * n * m);
    let [bc, kc, bk] = raw::carve(&mut buf, [n * m, m * n, n * n]);
    raw::copy(b, bc);
    raw::copy(k, kc);
    raw::mul(n, m, bc, kc, bk);
    raw::copy(a, &mut acl);
    for (x, y) in acl.iter_mut().zip(bk.iter()) {
        *x -= y;
    }
    pool::give(buf);
    acl
}

#[cfg(test)]
mod tests;
