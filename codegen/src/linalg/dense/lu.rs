//! The LU factorization with partial pivoting ([`Lu`]) and its forward and
//! back substitutions, with the unrolled fixed-size variants.

use faer::{Mat, MatRef};

use super::{pool, sq};

/// Runs `$body` once for each `$k` in `0..$n` (ascending, or descending
/// with `rev`), `$k` a `const` in each copy, for `$n <= 16` (every
/// [`Fixed`](super::Fixed) size). Loops whose bounds depend on `$k` then
/// have constant trip counts and unroll; the operations and their order are
/// those of the plain `for` loop.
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
    // `lu`, `perm` and `col` are visible in `dense` for its unit tests
    pub(super) lu: Vec<f64>,
    pub(super) perm: Vec<usize>,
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
    /// into ([`Size::factor`](super::Size::factor)) without a first
    /// elimination.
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

    pub(super) fn col(&self, k: usize) -> &[f64] {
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
