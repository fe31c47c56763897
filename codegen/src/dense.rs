//! Deterministic dense kernels for the design stage.
//!
//! Every number that ends up in a generated table (trim, Jacobians, ZOH,
//! Riccati solution, gains) is computed with the products and the LU
//! factorization in this file. They are plain loops in a fixed order, with no
//! runtime CPU-feature dispatch and no fused multiply-add, so the result is
//! bit-identical on every machine and thread count. faer's own kernels pick
//! AVX2/AVX-512/FMA paths at run time, which changes the last bits; we use faer
//! for its matrix type and for the decompositions that only *certify* a result
//! (singular values, symmetric eigenvalues), never for numbers that are
//! emitted. General spectra come from [`crate::design::eig`]; the models'
//! trigonometric functions from the portable `libm` crate, not the platform's
//! C library (see [`crate::model::Real`]).
//!
//! Matrices are faer's column-major [`Mat<f64>`]; the inner loops run down
//! contiguous columns so the compiler can vectorize them without reassociating.

use faer::{Mat, MatRef};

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

/// Kernels on square `n x n` column-major slices, for the hot loops where
/// faer's per-access checks cost more than the arithmetic (`n = 10`). The
/// order of operations is that of [`mul`], so results are bit-identical.
pub mod sq {
    /// `c = a * b`. Always inlined: called with a constant `n` (see
    /// `Size` in the Riccati solver) the compiler unrolls and vectorizes it
    /// without changing the order of the operations.
    #[inline(always)]
    pub fn mul(n: usize, a: &[f64], b: &[f64], c: &mut [f64]) {
        super::raw::mul(n, n, a, b, c);
    }

    /// [`mul`] for a size known at compile time, on arrays so that the
    /// compiler unrolls and vectorizes it: the same operations in the same
    /// order, so the same bits.
    pub fn mul_fixed<const N: usize>(a: &[f64], b: &[f64], c: &mut [f64]) {
        let (Some(a), Some(b)) = (a.as_chunks::<N>().0.get(..N), b.as_chunks::<N>().0.get(..N))
        else {
            return mul(N, a, b, c);
        };
        let Some(c) = c.as_chunks_mut::<N>().0.get_mut(..N) else {
            return;
        };
        for (cj, bj) in c.iter_mut().zip(b) {
            let mut acc = [0.0f64; N];
            let mut k = 0;
            while k + 4 <= N {
                for i in 0..N {
                    let mut t = acc[i];
                    t += a[k][i] * bj[k];
                    t += a[k + 1][i] * bj[k + 1];
                    t += a[k + 2][i] * bj[k + 2];
                    t += a[k + 3][i] * bj[k + 3];
                    acc[i] = t;
                }
                k += 4;
            }
            while k < N {
                for i in 0..N {
                    acc[i] += a[k][i] * bj[k];
                }
                k += 1;
            }
            *cj = acc;
        }
    }

    /// `out = a^T`.
    pub fn transpose(n: usize, a: &[f64], out: &mut [f64]) {
        super::raw::transpose(n, n, a, out);
    }

    /// `out = ((a + b) + (a + b)^T) / 2`, entry by entry as
    /// `0.5 * ((a_ij + b_ij) + (a_ji + b_ji))`; returns the sum of the
    /// squares of `out`'s entries, taken down the columns in order.
    pub fn sym_sum(n: usize, a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
        let mut s = 0.0;
        for j in 0..n {
            for i in 0..n {
                let (ij, ji) = (j * n + i, i * n + j);
                let v = 0.5 * ((a[ij] + b[ij]) + (a[ji] + b[ji]));
                out[ij] = v;
                s += v * v;
            }
        }
        s
    }

    /// The sum of the squares of the entries of `(d + d^T) / 2`, each
    /// `0.5 * (d_ij + d_ji)`, taken down the columns in order.
    pub fn sym_norm2(n: usize, d: &[f64]) -> f64 {
        let mut s = 0.0;
        for j in 0..n {
            for i in 0..n {
                let v = 0.5 * (d[j * n + i] + d[i * n + j]);
                s += v * v;
            }
        }
        s
    }

    /// `x` as an `N x N` array of columns, if it holds at least `N * N`
    /// entries.
    #[inline(always)]
    pub fn square<const N: usize>(x: &[f64]) -> Option<&[[f64; N]; N]> {
        x.as_chunks::<N>()
            .0
            .get(..N)
            .and_then(|c| <&[[f64; N]; N]>::try_from(c).ok())
    }

    /// [`square`] for a mutable slice.
    #[inline(always)]
    pub fn square_mut<const N: usize>(x: &mut [f64]) -> Option<&mut [[f64; N]; N]> {
        x.as_chunks_mut::<N>()
            .0
            .get_mut(..N)
            .and_then(|c| <&mut [[f64; N]; N]>::try_from(c).ok())
    }

    /// [`transpose`] for a size known at compile time.
    pub fn transpose_fixed<const N: usize>(a: &[f64], out: &mut [f64]) {
        let (Some(a), Some(o)) = (square::<N>(a), square_mut::<N>(out)) else {
            return transpose(N, a, out);
        };
        for j in 0..N {
            for i in 0..N {
                o[i][j] = a[j][i];
            }
        }
    }

    /// [`sym_sum`] for a size known at compile time (same operations, same
    /// order, same bits).
    pub fn sym_sum_fixed<const N: usize>(a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
        let (Some(a), Some(b), Some(o)) = (square::<N>(a), square::<N>(b), square_mut::<N>(out))
        else {
            return sym_sum(N, a, b, out);
        };
        let mut s = 0.0;
        for j in 0..N {
            for i in 0..N {
                let v = 0.5 * ((a[j][i] + b[j][i]) + (a[i][j] + b[i][j]));
                o[j][i] = v;
                s += v * v;
            }
        }
        s
    }

    /// [`sym_norm2`] for a size known at compile time (same bits).
    pub fn sym_norm2_fixed<const N: usize>(d: &[f64]) -> f64 {
        let Some(d) = square::<N>(d) else {
            return sym_norm2(N, d);
        };
        let mut s = 0.0;
        for (j, col) in d.iter().enumerate() {
            for (i, x) in col.iter().enumerate() {
                let v = 0.5 * (x + d[i][j]);
                s += v * v;
            }
        }
        s
    }
}

/// Kernels on contiguous column-major slices of any shape, with the
/// operations of the matrix functions above in the same order (the same
/// bits), for the per-node code of the design stage: a faer matrix is an
/// aligned allocation (`posix_memalign` under glibc, about a thousand
/// instructions), and a Riccati check made of matrix expressions allocated
/// dozens of them per grid node.
pub mod raw {
    /// `c = a * b` for `a` with `n` rows and `p` columns and `b` with `p`
    /// rows (`c` has `n` rows and as many columns as `b`): the order of
    /// [`super::mul`].
    #[inline(always)]
    pub fn mul(n: usize, p: usize, a: &[f64], b: &[f64], c: &mut [f64]) {
        if n == 0 || p == 0 {
            c.fill(0.0);
            return;
        }
        for (cj, bj) in c.chunks_exact_mut(n).zip(b.chunks_exact(p)) {
            super::column(cj, p, |k| &a[k * n..(k + 1) * n], |k| bj[k]);
        }
    }

    /// `out = a^T` for `a` with `rows` rows and `cols` columns.
    pub fn transpose(rows: usize, cols: usize, a: &[f64], out: &mut [f64]) {
        for j in 0..cols {
            for i in 0..rows {
                out[i * cols + j] = a[j * rows + i];
            }
        }
    }

    /// `x <- (x + x^T) / 2` for square `x` with `n` rows: the order of
    /// [`super::symmetrize`].
    pub fn symmetrize(n: usize, x: &mut [f64]) {
        for j in 0..n {
            for i in 0..j {
                let v = 0.5 * (x[j * n + i] + x[i * n + j]);
                x[j * n + i] = v;
                x[i * n + j] = v;
            }
        }
    }

    /// The Frobenius norm, summed in storage (column-major) order like
    /// [`super::fro`].
    pub fn fro(x: &[f64]) -> f64 {
        x.iter().fold(0.0, |s, v| s + v * v).sqrt()
    }

    /// A contiguous column-major copy of `m`.
    pub fn copy(m: faer::MatRef<'_, f64>, out: &mut [f64]) {
        let r = m.nrows();
        for j in 0..m.ncols() {
            for i in 0..r {
                out[j * r + i] = m[(i, j)];
            }
        }
    }

    /// Splits `buf` into consecutive pieces of the given lengths.
    pub fn carve<const K: usize>(mut buf: &mut [f64], lens: [usize; K]) -> [&mut [f64]; K] {
        lens.map(|len| {
            let (head, tail) = std::mem::take(&mut buf).split_at_mut(len);
            buf = tail;
            head
        })
    }
}

/// Reusable buffers for the design stage's per-node temporaries.
///
/// A grid node's trim, ZOH, Riccati solve and checks need a few dozen small
/// work buffers; taking them from the system allocator (glibc's `calloc`
/// and `free`, a few hundred instructions each) cost about a fifth of the
/// pipeline. [`take`](pool::take) hands out a zeroed buffer, reusing one
/// that [`give`](pool::give) returned on the same thread (each rayon worker
/// keeps its own), so the contents never depend on the thread or on earlier
/// work.
pub mod pool {
    use std::cell::RefCell;

    /// Buffers kept per thread at most.
    const KEEP: usize = 64;

    thread_local! {
        static FREE: RefCell<Vec<Vec<f64>>> = const { RefCell::new(Vec::new()) };
    }

    /// A buffer of `len` zeros: the most recently given buffer that holds
    /// `len` without growing (a smaller one would be reallocated and copied),
    /// else a new one.
    pub fn take(len: usize) -> Vec<f64> {
        let mut v = FREE
            .with(|f| {
                let mut f = f.borrow_mut();
                let fit = f.iter().rposition(|v| v.capacity() >= len)?;
                Some(f.swap_remove(fit))
            })
            .unwrap_or_else(|| Vec::with_capacity(len));
        v.clear();
        v.resize(len, 0.0);
        v
    }

    /// Returns `v` for reuse by [`take`] on this thread.
    pub fn give(v: Vec<f64>) {
        FREE.with(|f| {
            let mut f = f.borrow_mut();
            if f.len() < KEEP {
                f.push(v);
            }
        });
    }
}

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

/// A matrix dimension, known at compile time ([`Fixed`]) or not ([`Dyn`]).
///
/// The design loops are written once, generic over `Size`; `by_size!`
/// picks a [`Fixed`] instance for `n <= 16`, whose kernels work on arrays
/// that the compiler unrolls and vectorizes, and [`Dyn`] otherwise. Both
/// perform the same operations in the same order, so the result does not
/// depend on which instance ran.
pub trait Size: Copy {
    /// The dimension.
    fn get(self) -> usize;
    /// `c = a * b` (square, column-major).
    fn mul(self, a: &[f64], b: &[f64], c: &mut [f64]);
    /// `x <- A^-1 x` with the factorization of `A`.
    fn solve(self, lu: &Lu, x: &mut [f64], scratch: &mut [f64]);
    /// Refactorizes `lu` with the column-major matrix `a`.
    fn factor(self, lu: &mut Lu, a: &[f64]) -> Result<(), Singular>;
    /// `out = a^T`.
    fn transpose(self, a: &[f64], out: &mut [f64]);
    /// [`sq::sym_sum`].
    fn sym_sum(self, a: &[f64], b: &[f64], out: &mut [f64]) -> f64;
    /// [`sq::sym_norm2`].
    fn sym_norm2(self, d: &[f64]) -> f64;
}
/// A dimension known at compile time.
#[derive(Clone, Copy)]
pub struct Fixed<const N: usize>;
impl<const N: usize> Size for Fixed<N> {
    #[inline(always)]
    fn get(self) -> usize {
        N
    }
    fn mul(self, a: &[f64], b: &[f64], c: &mut [f64]) {
        sq::mul_fixed::<N>(a, b, c);
    }
    fn solve(self, lu: &Lu, x: &mut [f64], _scratch: &mut [f64]) {
        lu.solve_fixed::<N>(x);
    }
    fn factor(self, lu: &mut Lu, a: &[f64]) -> Result<(), Singular> {
        lu.refactor_fixed::<N>(a)
    }
    fn transpose(self, a: &[f64], out: &mut [f64]) {
        sq::transpose_fixed::<N>(a, out);
    }
    fn sym_sum(self, a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
        sq::sym_sum_fixed::<N>(a, b, out)
    }
    fn sym_norm2(self, d: &[f64]) -> f64 {
        sq::sym_norm2_fixed::<N>(d)
    }
}
/// A dimension known at run time.
#[derive(Clone, Copy)]
pub struct Dyn(pub usize);
impl Size for Dyn {
    #[inline(always)]
    fn get(self) -> usize {
        self.0
    }
    fn mul(self, a: &[f64], b: &[f64], c: &mut [f64]) {
        sq::mul(self.0, a, b, c);
    }
    fn solve(self, lu: &Lu, x: &mut [f64], scratch: &mut [f64]) {
        lu.solve_raw(self.0, x, scratch);
    }
    fn factor(self, lu: &mut Lu, a: &[f64]) -> Result<(), Singular> {
        lu.refactor_raw(a)
    }
    fn transpose(self, a: &[f64], out: &mut [f64]) {
        sq::transpose(self.0, a, out);
    }
    fn sym_sum(self, a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
        sq::sym_sum(self.0, a, b, out)
    }
    fn sym_norm2(self, d: &[f64]) -> f64 {
        sq::sym_norm2(self.0, d)
    }
}

/// Runs `$body` once for each `$k` in `0..$n` (ascending, or descending
/// with `rev`), `$k` a `const` in each copy, for `$n <= 16` (every
/// [`Fixed`] size). Loops whose bounds depend on `$k` then have constant trip
/// counts and unroll; the operations and their order are those of the plain
/// `for` loop.
macro_rules! for_const {
    ($k:ident in 0..$n:expr => $body:block) => {
        for_const!(@go $k, $n, $body; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15)
    };
    ($k:ident in rev 0..$n:expr => $body:block) => {
        for_const!(@go $k, $n, $body; 15 14 13 12 11 10 9 8 7 6 5 4 3 2 1 0)
    };
    (@go $k:ident, $n:expr, $body:block; $($v:literal)*) => {{
        // a range such as `0..K` is empty for `K = 0`, as in the loop
        // this replaces
        $(#[allow(clippy::reversed_empty_ranges)]
        {
            const $k: usize = $v;
            if $k < $n $body
        })*
    }};
}

/// Calls `f(size, args...)` with a [`Fixed`] size for `n <= 16`, else [`Dyn`].
macro_rules! by_size {
    ($n:expr, $f:ident($($arg:expr),* $(,)?)) => {{
        use $crate::dense::{Dyn, Fixed};
        match $n {
            1 => $f(Fixed::<1>, $($arg),*),
            2 => $f(Fixed::<2>, $($arg),*),
            3 => $f(Fixed::<3>, $($arg),*),
            4 => $f(Fixed::<4>, $($arg),*),
            5 => $f(Fixed::<5>, $($arg),*),
            6 => $f(Fixed::<6>, $($arg),*),
            7 => $f(Fixed::<7>, $($arg),*),
            8 => $f(Fixed::<8>, $($arg),*),
            9 => $f(Fixed::<9>, $($arg),*),
            10 => $f(Fixed::<10>, $($arg),*),
            11 => $f(Fixed::<11>, $($arg),*),
            12 => $f(Fixed::<12>, $($arg),*),
            13 => $f(Fixed::<13>, $($arg),*),
            14 => $f(Fixed::<14>, $($arg),*),
            15 => $f(Fixed::<15>, $($arg),*),
            16 => $f(Fixed::<16>, $($arg),*),
            n => $f(Dyn(n), $($arg),*),
        }
    }};
}
pub(crate) use by_size;

/// The LU factorization failed: a pivot was exactly zero or not finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Singular {
    /// Smallest pivot magnitude over largest.
    pub pivot_ratio: f64,
}

/// LU factorization with partial pivoting, `P A = L U`, stored column-major
/// in one buffer so the elimination runs down contiguous columns.
#[derive(Debug, Clone)]
pub struct Lu {
    n: usize,
    lu: Vec<f64>,
    perm: Vec<usize>,
    /// Smallest pivot magnitude over largest: a cheap conditioning warning.
    pub pivot_ratio: f64,
}

impl Drop for Lu {
    fn drop(&mut self) {
        pool::give(std::mem::take(&mut self.lu));
    }
}

impl Lu {
    /// Factorizes a square matrix.
    pub fn new(a: MatRef<'_, f64>) -> Result<Self, Singular> {
        assert_eq!(a.nrows(), a.ncols(), "Lu::new: square matrix");
        let n = a.nrows();
        let mut lu = Self {
            n,
            lu: pool::take(n * n),
            perm: (0..n).collect(),
            pivot_ratio: 1.0,
        };
        lu.refactor(a)?;
        Ok(lu)
    }

    /// The factorization of the `n x n` identity: buffers to refactorize
    /// into ([`Size::factor`]) without a first elimination.
    pub fn identity(n: usize) -> Self {
        let mut lu = pool::take(n * n);
        for i in 0..n {
            lu[i * n + i] = 1.0;
        }
        Self {
            n,
            lu,
            perm: (0..n).collect(),
            pivot_ratio: 1.0,
        }
    }

    /// Factorizes `a` (same size as before) into this factorization's
    /// buffers, without allocating.
    pub fn refactor(&mut self, a: MatRef<'_, f64>) -> Result<(), Singular> {
        let n = self.n;
        assert_eq!((a.nrows(), a.ncols()), (n, n), "Lu::refactor: same size");
        for j in 0..n {
            for i in 0..n {
                self.lu[j * n + i] = a[(i, j)];
            }
        }
        self.eliminate()
    }

    /// Gaussian elimination with partial pivoting of the matrix in `lu`.
    fn eliminate(&mut self) -> Result<(), Singular> {
        let n = self.n;
        let lu = &mut self.lu;
        for (i, p) in self.perm.iter_mut().enumerate() {
            *p = i;
        }
        let (mut pmin, mut pmax) = (f64::INFINITY, 0.0f64);
        for k in 0..n {
            let colk = &lu[k * n..(k + 1) * n];
            let mut p = k;
            let mut best = colk[k].abs();
            for (i, v) in colk.iter().enumerate().skip(k + 1) {
                if v.abs() > best {
                    best = v.abs();
                    p = i;
                }
            }
            pmin = pmin.min(best);
            pmax = pmax.max(best);
            if best == 0.0 || !best.is_finite() {
                return Err(Singular { pivot_ratio: 0.0 });
            }
            if p != k {
                self.perm.swap(p, k);
                for j in 0..n {
                    lu.swap(j * n + k, j * n + p);
                }
            }
            let pivot = lu[k * n + k];
            for v in &mut lu[k * n + k + 1..(k + 1) * n] {
                *v /= pivot;
            }
            let (left, right) = lu.split_at_mut((k + 1) * n);
            let lk = &left[k * n + k + 1..(k + 1) * n];
            for colj in right.chunks_exact_mut(n) {
                let ukj = colj[k];
                if ukj == 0.0 {
                    continue;
                }
                for (x, l) in colj[k + 1..].iter_mut().zip(lk) {
                    *x -= l * ukj;
                }
            }
        }
        // Only an exact zero (or non-finite) pivot is singular: badly scaled
        // but regular matrices have tiny pivot ratios too, and the callers
        // judge accuracy by residuals, not by this ratio.
        self.pivot_ratio = if n == 0 { 1.0 } else { pmin / pmax };
        Ok(())
    }

    /// Factorizes the `n x n` column-major matrix `a` into this
    /// factorization's buffers.
    pub fn refactor_raw(&mut self, a: &[f64]) -> Result<(), Singular> {
        let n = self.n;
        self.lu.copy_from_slice(&a[..n * n]);
        self.eliminate()
    }

    /// [`Lu::refactor_raw`] for a size known at compile time (the same
    /// elimination on arrays, unrolled by the compiler; same bits).
    // Index loops from `k + 1`: on the fixed arrays they compile to fewer
    // instructions than `skip(k + 1)` iterators (callgrind on a 21 x 21
    // schedule: 14.7 M against 18.1 M for the factorizations), and the
    // elimination steps unrolled by `for_const!` take 7.5 M against 17.8 M.
    #[allow(clippy::needless_range_loop)]
    pub fn refactor_fixed<const N: usize>(&mut self, a: &[f64]) -> Result<(), Singular> {
        if self.n != N || self.perm.len() != N || N > 16 {
            return self.refactor_raw(a);
        }
        let Some(src) = sq::square::<N>(a) else {
            return self.refactor_raw(a);
        };
        // work on a local array: every index below is in bounds by type,
        // so the loops unroll without checks
        let mut lu: [[f64; N]; N] = *src;
        let mut perm = [0usize; N];
        for (i, p) in perm.iter_mut().enumerate() {
            *p = i;
        }
        let (mut pmin, mut pmax) = (f64::INFINITY, 0.0f64);
        // `k` a constant in each unrolled step: the loops below it have
        // constant bounds
        for_const!(K in 0..N => {
            let mut p = K;
            let mut best = lu[K][K].abs();
            for i in K + 1..N {
                if lu[K][i].abs() > best {
                    best = lu[K][i].abs();
                    p = i;
                }
            }
            pmin = pmin.min(best);
            pmax = pmax.max(best);
            if best == 0.0 || !best.is_finite() {
                return Err(Singular { pivot_ratio: 0.0 });
            }
            if p != K {
                perm.swap(p, K);
                for col in lu.iter_mut() {
                    col.swap(K, p);
                }
            }
            let pivot = lu[K][K];
            for i in K + 1..N {
                lu[K][i] /= pivot;
            }
            let lk = lu[K];
            for col in lu.iter_mut().skip(K + 1) {
                let ukj = col[K];
                if ukj == 0.0 {
                    continue;
                }
                for i in K + 1..N {
                    col[i] -= lk[i] * ukj;
                }
            }
        });
        for (dst, col) in self.lu.chunks_exact_mut(N).zip(&lu) {
            dst.copy_from_slice(col);
        }
        self.perm.copy_from_slice(&perm);
        self.pivot_ratio = if N == 0 { 1.0 } else { pmin / pmax };
        Ok(())
    }

    /// Overwrites the `n x m` column-major `x` with `A^-1 x`; `scratch` holds
    /// one column. `n` must be this factorization's size; passing it as a
    /// constant lets the inlined substitutions unroll.
    #[inline(always)]
    pub fn solve_raw(&self, n: usize, x: &mut [f64], scratch: &mut [f64]) {
        assert_eq!(n, self.n, "Lu::solve_raw: size");
        for xj in x.chunks_exact_mut(n) {
            for (i, s) in scratch.iter_mut().enumerate().take(n) {
                *s = xj[self.perm[i]];
            }
            xj.copy_from_slice(&scratch[..n]);
            forward(n, &self.lu, xj);
            backward(n, &self.lu, xj);
        }
    }

    /// [`Lu::solve_raw`] for a size known at compile time: the textbook
    /// substitution order (which the blocked loops reproduce exactly), on
    /// arrays, so the compiler unrolls it. Same bits as `solve_raw`.
    pub fn solve_fixed<const N: usize>(&self, x: &mut [f64]) {
        let Some(lu) = sq::square::<N>(&self.lu) else {
            return;
        };
        let Some(perm) = self
            .perm
            .get(..N)
            .and_then(|p| <&[usize; N]>::try_from(p).ok())
        else {
            return;
        };
        if self.n != N || N == 0 {
            return;
        }
        if N > 16 {
            // beyond the unrolled sizes (not reached through `by_size!`)
            let mut scratch = vec![0.0; N];
            return self.solve_raw(N, x, &mut scratch);
        }
        // `N` right-hand sides at a time, held by rows (`rows[i][j]` is entry
        // `perm[i]` of column `j`): every update below is then one operation
        // on a row of `N` columns, which the compiler vectorizes, and each
        // entry still receives the textbook column's updates in its order. A
        // last group of fewer columns leaves the rest of each row at zero.
        for group in x.as_chunks_mut::<N>().0.chunks_mut(N) {
            let mut rows = [[0.0f64; N]; N];
            for (row, &p) in rows.iter_mut().zip(perm) {
                for (r, col) in row.iter_mut().zip(group.iter()) {
                    *r = col[p];
                }
            }
            for_const!(K in 0..N => {
                let rk = rows[K];
                for i in K + 1..N {
                    let l = lu[K][i];
                    for (r, v) in rows[i].iter_mut().zip(&rk) {
                        *r -= l * v;
                    }
                }
            });
            for_const!(K in rev 0..N => {
                let d = lu[K][K];
                for r in &mut rows[K] {
                    *r /= d;
                }
                let rk = rows[K];
                for i in 0..K {
                    let u = lu[K][i];
                    for (r, v) in rows[i].iter_mut().zip(&rk) {
                        *r -= u * v;
                    }
                }
            });
            for (j, col) in group.iter_mut().enumerate() {
                for (c, row) in col.iter_mut().zip(&rows) {
                    *c = row[j];
                }
            }
        }
    }

    fn col(&self, k: usize) -> &[f64] {
        &self.lu[k * self.n..(k + 1) * self.n]
    }

    /// Solves `A X = B`.
    ///
    /// Forward and back substitution take the columns of `L` and `U` four
    /// at a time: each element still receives its updates one by one in
    /// increasing (forward) or decreasing (back) column order, so the result
    /// equals the textbook loop bit for bit, with a quarter of the loop
    /// overhead that dominates at these sizes.
    pub fn solve(&self, b: MatRef<'_, f64>) -> Mat<f64> {
        let n = self.n;
        let mut x = Mat::<f64>::zeros(n, b.ncols());
        for j in 0..b.ncols() {
            let xj = x.col_as_slice_mut(j);
            for (i, xi) in xj.iter_mut().enumerate() {
                *xi = b[(self.perm[i], j)];
            }
            self.forward(xj);
            self.backward(xj);
        }
        x
    }

    /// `x <- L^-1 x` (unit lower triangular).
    fn forward(&self, x: &mut [f64]) {
        forward(self.n, &self.lu, x);
    }

    /// `x <- U^-1 x`.
    fn backward(&self, x: &mut [f64]) {
        backward(self.n, &self.lu, x);
    }

    /// Solves `A^T X = B`.
    pub fn solve_transpose(&self, b: MatRef<'_, f64>) -> Mat<f64> {
        let n = self.n;
        let mut y = b.to_owned();
        let mut x = Mat::<f64>::zeros(n, b.ncols());
        for j in 0..b.ncols() {
            let yj = y.col_as_slice_mut(j);
            // U^T z = b
            for k in 0..n {
                let ck = self.col(k);
                let mut s = yj[k];
                for (u, z) in ck[..k].iter().zip(&yj[..k]) {
                    s -= u * z;
                }
                yj[k] = s / ck[k];
            }
            // L^T w = z
            for k in (0..n).rev() {
                let ck = self.col(k);
                let mut s = yj[k];
                for (l, w) in ck[k + 1..].iter().zip(&yj[k + 1..]) {
                    s -= l * w;
                }
                yj[k] = s;
            }
            // undo the row permutation: x[perm[i]] = w[i]
            for i in 0..n {
                x[(self.perm[i], j)] = yj[i];
            }
        }
        x
    }

    /// `A^{-1}`.
    pub fn inverse(&self) -> Mat<f64> {
        self.solve(Mat::<f64>::identity(self.n, self.n).as_ref())
    }
}

/// `x <- L^-1 x` (unit lower triangular).
#[inline(always)]
fn forward(n: usize, lu: &[f64], x: &mut [f64]) {
    let col = |k: usize| &lu[k * n..(k + 1) * n];
    let mut k = 0;
    while k + 4 <= n {
        let (c0, c1, c2, c3) = (col(k), col(k + 1), col(k + 2), col(k + 3));
        // the 4x4 diagonal block, in order
        x[k + 1] -= c0[k + 1] * x[k];
        x[k + 2] -= c0[k + 2] * x[k];
        x[k + 3] -= c0[k + 3] * x[k];
        x[k + 2] -= c1[k + 2] * x[k + 1];
        x[k + 3] -= c1[k + 3] * x[k + 1];
        x[k + 3] -= c2[k + 3] * x[k + 2];
        let (v0, v1, v2, v3) = (x[k], x[k + 1], x[k + 2], x[k + 3]);
        for i in k + 4..n {
            let mut t = x[i];
            t -= c0[i] * v0;
            t -= c1[i] * v1;
            t -= c2[i] * v2;
            t -= c3[i] * v3;
            x[i] = t;
        }
        k += 4;
    }
    while k < n {
        let v = x[k];
        for (xi, l) in x[k + 1..].iter_mut().zip(&col(k)[k + 1..]) {
            *xi -= l * v;
        }
        k += 1;
    }
}

/// `x <- U^-1 x`.
#[inline(always)]
fn backward(n: usize, lu: &[f64], x: &mut [f64]) {
    let col = |k: usize| &lu[k * n..(k + 1) * n];
    let mut k = n;
    while k >= 4 {
        // columns k-1, k-2, k-3, k-4, in that order
        let (c0, c1, c2, c3) = (col(k - 1), col(k - 2), col(k - 3), col(k - 4));
        x[k - 1] /= c0[k - 1];
        let v0 = x[k - 1];
        x[k - 2] -= c0[k - 2] * v0;
        x[k - 3] -= c0[k - 3] * v0;
        x[k - 4] -= c0[k - 4] * v0;
        x[k - 2] /= c1[k - 2];
        let v1 = x[k - 2];
        x[k - 3] -= c1[k - 3] * v1;
        x[k - 4] -= c1[k - 4] * v1;
        x[k - 3] /= c2[k - 3];
        let v2 = x[k - 3];
        x[k - 4] -= c2[k - 4] * v2;
        x[k - 4] /= c3[k - 4];
        let v3 = x[k - 4];
        for i in 0..k - 4 {
            let mut t = x[i];
            t -= c0[i] * v0;
            t -= c1[i] * v1;
            t -= c2[i] * v2;
            t -= c3[i] * v3;
            x[i] = t;
        }
        k -= 4;
    }
    while k > 0 {
        k -= 1;
        x[k] /= col(k)[k];
        let v = x[k];
        for (xi, u) in x[..k].iter_mut().zip(&col(k)[..k]) {
            *xi -= u * v;
        }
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
    fn blocked_substitution_equals_the_textbook_loop_bit_for_bit() {
        // any fixed 11x11 (not a multiple of the block) with a dominant diagonal
        let n = 11;
        let a = Mat::from_fn(n, n, |i, j| {
            let v = ((i * 7 + j * 13) % 17) as f64 / 17.0 - 0.5;
            if i == j {
                v + 3.0
            } else {
                v
            }
        });
        let b = Mat::from_fn(n, 3, |i, j| ((i + 5 * j) % 7) as f64 - 3.0);
        let lu = Lu::new(a.as_ref()).unwrap();
        let x = lu.solve(b.as_ref());
        for j in 0..3 {
            let mut y: Vec<f64> = (0..n).map(|i| b[(lu.perm[i], j)]).collect();
            for k in 0..n {
                for i in k + 1..n {
                    y[i] -= lu.col(k)[i] * y[k];
                }
            }
            for k in (0..n).rev() {
                y[k] /= lu.col(k)[k];
                for i in 0..k {
                    y[i] -= lu.col(k)[i] * y[k];
                }
            }
            for i in 0..n {
                assert_eq!(x[(i, j)].to_bits(), y[i].to_bits());
            }
        }
    }

    /// A matrix of `SplitMix` entries, some of them exact zeros.
    fn random(rng: &mut crate::design::mpc::tune::SplitMix, r: usize, c: usize) -> Mat<f64> {
        Mat::from_fn(r, c, |_, _| {
            let v = rng.symmetric();
            if v.abs() < 0.2 {
                0.0
            } else {
                v * 1e3f64.powf(rng.symmetric())
            }
        })
    }

    fn raw_of(m: MatRef<'_, f64>) -> Vec<f64> {
        let mut v = vec![0.0; m.nrows() * m.ncols()];
        raw::copy(m, &mut v);
        v
    }

    fn same_bits(x: &[f64], m: MatRef<'_, f64>) {
        assert_eq!(x.len(), m.nrows() * m.ncols());
        for j in 0..m.ncols() {
            for i in 0..m.nrows() {
                let y = m[(i, j)];
                assert_eq!(x[j * m.nrows() + i].to_bits(), y.to_bits(), "({i}, {j})");
            }
        }
    }

    #[test]
    fn buffer_kernels_give_the_bits_of_the_matrix_functions() {
        let mut rng = crate::design::mpc::tune::SplitMix::new(11);
        for (n, p, m) in [(10, 10, 3), (3, 10, 10), (7, 5, 9), (1, 1, 1), (13, 4, 6)] {
            let (a, b) = (random(&mut rng, n, p), random(&mut rng, p, m));
            let mut c = vec![f64::NAN; n * m];
            raw::mul(n, p, &raw_of(a.as_ref()), &raw_of(b.as_ref()), &mut c);
            same_bits(&c, mul(a.as_ref(), b.as_ref()).as_ref());
            let mut t = vec![0.0; n * p];
            raw::transpose(n, p, &raw_of(a.as_ref()), &mut t);
            same_bits(&t, a.transpose().to_owned().as_ref());
            let sq = random(&mut rng, n, n);
            let mut x = raw_of(sq.as_ref());
            raw::symmetrize(n, &mut x);
            same_bits(&x, symmetrize(sq.as_ref()).as_ref());
            assert_eq!(
                raw::fro(&x).to_bits(),
                fro(symmetrize(sq.as_ref()).as_ref()).to_bits()
            );
            // A - B K with B n x m, K m x n
            let (bb, kk) = (random(&mut rng, n, m), random(&mut rng, m, n));
            let acl = closed_loop(sq.as_ref(), bb.as_ref(), kk.as_ref());
            same_bits(&acl, (&sq - &mul(bb.as_ref(), kk.as_ref())).as_ref());
            pool::give(acl);
        }
    }

    #[test]
    fn pool_buffers_come_back_zeroed() {
        let mut v = pool::take(5);
        v.iter_mut().for_each(|x| *x = 7.0);
        pool::give(v);
        assert_eq!(pool::take(8), vec![0.0; 8]);
    }

    #[test]
    fn blocked_product_equals_the_textbook_loop_bit_for_bit() {
        let a = Mat::from_fn(9, 7, |i, j| ((i * 3 + j * 5) % 11) as f64 / 7.0 - 0.6);
        let b = Mat::from_fn(7, 5, |i, j| ((i * 2 + j * 9) % 13) as f64 / 3.0 - 1.9);
        let c = mul(a.as_ref(), b.as_ref());
        for i in 0..9 {
            for j in 0..5 {
                let mut s = 0.0;
                for k in 0..7 {
                    s += a[(i, k)] * b[(k, j)];
                }
                assert_eq!(c[(i, j)].to_bits(), s.to_bits());
            }
        }
        // A^T B, from an owned A and from a strided (transposed) view, and
        // A B from a transposed view: the textbook sums, bit for bit
        let at = a.transpose().to_owned();
        let check = |x: MatRef<'_, f64>, y: MatRef<'_, f64>| {
            let tn = mul_tn(x, y);
            assert_eq!((tn.nrows(), tn.ncols()), (x.ncols(), y.ncols()));
            for i in 0..tn.nrows() {
                for j in 0..tn.ncols() {
                    let mut s = 0.0;
                    for k in 0..x.nrows() {
                        s += x[(k, i)] * y[(k, j)];
                    }
                    assert_eq!(tn[(i, j)].to_bits(), s.to_bits(), "({i}, {j})");
                }
            }
        };
        check(at.as_ref(), b.as_ref());
        check(a.transpose(), a.transpose());
        let c2 = mul(at.transpose(), b.as_ref());
        assert!((0..9).all(|i| (0..5).all(|j| c2[(i, j)].to_bits() == c[(i, j)].to_bits())));
        assert_eq!(
            mul_tn(
                Mat::<f64>::zeros(0, 3).as_ref(),
                Mat::<f64>::zeros(0, 2).as_ref()
            ),
            Mat::<f64>::zeros(3, 2)
        );
    }

    /// Equal bit for bit, entry by entry.
    fn bits_equal(x: &[f64], y: &[f64]) -> bool {
        x.len() == y.len() && x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    /// `2n + 3` right-hand sides of length `n` (two full groups of `n` for
    /// `Lu::solve_fixed` and one of 3), entries over eight decades.
    fn spread_rhs(n: usize) -> Vec<f64> {
        (0..n * (2 * n + 3))
            .map(|e| ((e * 29 % 31) as f64 - 15.0) * 10f64.powi((e % 9) as i32 - 4))
            .collect()
    }

    /// The unrolled LU and substitution of size `N` against the loops of
    /// `refactor_raw` / `solve_raw`, on a matrix whose largest entry in each
    /// column sits off the diagonal, so that every step pivots.
    fn unrolled_lu_matches<S: Size>(size: S) {
        let n = size.get();
        let a: Vec<f64> = (0..n * n)
            .map(|e| {
                let (i, j) = (e % n, e / n);
                let v = ((e * 37 % 23) as f64 - 11.0) / 7.0;
                if i == (j + 1) % n {
                    v + 9.0 * (1.0 + j as f64)
                } else {
                    v
                }
            })
            .collect();
        let mut raw = Lu::identity(n);
        let mut fixed = Lu::identity(n);
        raw.refactor_raw(&a).unwrap();
        size.factor(&mut fixed, &a).unwrap();
        let same = bits_equal;
        assert!(same(&raw.lu, &fixed.lu), "LU of size {n}");
        assert_eq!(raw.perm, fixed.perm, "pivots of size {n}");
        assert_eq!(raw.pivot_ratio.to_bits(), fixed.pivot_ratio.to_bits());
        if n > 1 {
            assert_ne!(raw.perm[0], 0, "size {n} pivots");
        }
        let rhs = spread_rhs(n);
        let (mut x1, mut x2) = (rhs.clone(), rhs.clone());
        raw.solve_raw(n, &mut x1, &mut vec![0.0; n]);
        size.solve(&fixed, &mut x2, &mut vec![0.0; n]);
        assert!(same(&x1, &x2), "solve of size {n}");
        // a zero column is singular in both
        let mut z = a.clone();
        z[..n].iter_mut().for_each(|v| *v = 0.0);
        assert_eq!(raw.refactor_raw(&z), size.factor(&mut fixed, &z));
    }

    #[test]
    fn unrolled_lu_of_every_fixed_size_equals_the_loops_bit_for_bit() {
        for n in 1..=16 {
            by_size!(n, unrolled_lu_matches());
        }
    }

    #[test]
    fn fixed_size_kernels_equal_the_dynamic_ones_bit_for_bit() {
        let n = 7;
        let a: Vec<f64> = (0..n * n)
            .map(|e| ((e * 37 % 23) as f64 - 11.0) / 7.0 + if e % (n + 1) == 0 { 4.0 } else { 0.0 })
            .collect();
        let b: Vec<f64> = (0..n * n)
            .map(|e| ((e * 13 % 17) as f64 - 8.0) / 3.0)
            .collect();
        let (mut c1, mut c2) = (vec![0.0; n * n], vec![0.0; n * n]);
        sq::mul(n, &a, &b, &mut c1);
        sq::mul_fixed::<7>(&a, &b, &mut c2);
        assert!(bits_equal(&c1, &c2));
        let mut l1 = Lu::new(Mat::<f64>::identity(n, n).as_ref()).unwrap();
        let mut l2 = l1.clone();
        l1.refactor_raw(&a).unwrap();
        l2.refactor_fixed::<7>(&a).unwrap();
        assert!(bits_equal(&l1.lu, &l2.lu));
        assert_eq!(l1.perm, l2.perm);
        let (mut x1, mut x2) = (b.clone(), b.clone());
        l1.solve_raw(n, &mut x1, &mut vec![0.0; n]);
        l2.solve_fixed::<7>(&mut x2);
        assert!(bits_equal(&x1, &x2));
        let wide = spread_rhs(n);
        let (mut x1, mut x2) = (wide.clone(), wide.clone());
        l1.solve_raw(n, &mut x1, &mut vec![0.0; n]);
        l2.solve_fixed::<7>(&mut x2);
        assert!(bits_equal(&x1, &x2));
        assert_ne!(x1, wide);
        let same = bits_equal;
        let (mut t1, mut t2) = (vec![0.0; n * n], vec![0.0; n * n]);
        sq::transpose(n, &a, &mut t1);
        sq::transpose_fixed::<7>(&a, &mut t2);
        assert!(same(&t1, &t2) && t1[1] == a[n]);
        let (mut s1, mut s2) = (vec![0.0; n * n], vec![0.0; n * n]);
        let n1 = sq::sym_sum(n, &a, &b, &mut s1);
        let n2 = sq::sym_sum_fixed::<7>(&a, &b, &mut s2);
        assert!(same(&s1, &s2) && n1.to_bits() == n2.to_bits());
        assert_eq!(s1[1], s1[n]);
        assert_eq!(s1[1], 0.5 * ((a[1] + b[1]) + (a[n] + b[n])));
        let want: f64 = s1.iter().map(|v| v * v).sum();
        assert!((n1 - want).abs() <= 1e-12 * want);
        let (d1, d2) = (sq::sym_norm2(n, &a), sq::sym_norm2_fixed::<7>(&a));
        assert_eq!(d1.to_bits(), d2.to_bits());
    }

    #[test]
    fn singular_matrix_is_reported() {
        let a = from_rows(&[&[1.0, 2.0], &[2.0, 4.0]]);
        assert!(Lu::new(a.as_ref()).is_err());
    }
}
