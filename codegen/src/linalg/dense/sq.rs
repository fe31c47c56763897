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
    let (Some(a), Some(b)) = (a.as_chunks::<N>().0.get(..N), b.as_chunks::<N>().0.get(..N)) else {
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
    let (Some(a), Some(b), Some(o)) = (square::<N>(a), square::<N>(b), square_mut::<N>(out)) else {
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
