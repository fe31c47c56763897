//! The MPC's products: dense and block-causal matrix-vector products, in a
//! fixed order (the same bits on every target).

use crate::scalar::Scalar;

/// `out = g x` for `g` row-major with `x.len()` columns.
pub(super) fn mat_vec<T: Scalar>(g: &[T], x: &[T], out: &mut [T]) {
    if x.is_empty() {
        return;
    }
    for (o, row) in out.iter_mut().zip(g.chunks_exact(x.len())) {
        let mut acc = T::ZERO;
        for (a, b) in row.iter().zip(x) {
            acc += *a * *b;
        }
        *o = acc;
    }
}

/// `out_j = S_j x` for the block-causal `s` (block `j`: `ny` rows over the
/// first `(j + 1) nu` entries of `x`), `out` of `N ny`.
pub(super) fn causal<T: Scalar>(s: &[T], x: &[T], ny: usize, nu: usize, out: &mut [T]) {
    let mut rest = s;
    for (j, out_j) in out.chunks_exact_mut(ny.max(1)).enumerate() {
        let width = (j + 1) * nu;
        let Some(xp) = x.get(..width) else {
            return;
        };
        for o in out_j {
            let Some((row, tail)) = rest.split_at_checked(width) else {
                return;
            };
            let mut acc = T::ZERO;
            for (a, b) in row.iter().zip(xp) {
                acc += *a * *b;
            }
            *o = acc;
            rest = tail;
        }
    }
}

/// `out += S' t` (the transpose of [`causal`]).
pub(super) fn causal_transposed<T: Scalar>(s: &[T], t: &[T], ny: usize, nu: usize, out: &mut [T]) {
    let mut rest = s;
    for (j, t_j) in t.chunks_exact(ny.max(1)).enumerate() {
        let width = (j + 1) * nu;
        let Some(op) = out.get_mut(..width) else {
            return;
        };
        for ti in t_j {
            let Some((row, tail)) = rest.split_at_checked(width) else {
                return;
            };
            for (o, a) in op.iter_mut().zip(row) {
                *o += *a * *ti;
            }
            rest = tail;
        }
    }
}

// Test code: indexing and panics are how a failed check reports.
#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::panic, clippy::needless_range_loop)]
mod tests {
    use super::*;

    /// Reference: the block-causal products written out with indices.
    #[test]
    fn the_causal_products_are_the_block_triangular_ones() {
        let (n, ny, nu) = (3usize, 2usize, 2usize);
        let full = |r: usize, c: usize| -> f64 {
            if c < (r / ny + 1) * nu {
                (r * 5 + c * 3) as f64 % 7.0 - 3.0
            } else {
                0.0
            }
        };
        let mut s = [0.0f64; 64];
        let mut at = 0;
        for r in 0..n * ny {
            for c in 0..(r / ny + 1) * nu {
                s[at] = full(r, c);
                at += 1;
            }
        }
        let x: [f64; 6] = core::array::from_fn(|i| i as f64 - 2.0);
        let mut out = [0.0f64; 6];
        causal(&s[..at], &x, ny, nu, &mut out);
        for r in 0..n * ny {
            let want: f64 = (0..n * nu).map(|c| full(r, c) * x[c]).sum();
            assert_eq!(out[r], want);
        }
        let t: [f64; 6] = core::array::from_fn(|i| 0.5 * i as f64);
        let mut back = [1.0f64; 6];
        causal_transposed(&s[..at], &t, ny, nu, &mut back);
        for c in 0..n * nu {
            let want: f64 = 1.0 + (0..n * ny).map(|r| full(r, c) * t[r]).sum::<f64>();
            assert_eq!(back[c], want);
        }
    }
}
