//! The MPC's products: dense and block-causal matrix-vector products, in a
//! fixed order (the same bits on every target).
//!
//! Every entry is one accumulator with its terms added in index order: the
//! inner product `acc += a_i b_i`, `i = 0, 1, ...` ([`dot`]), or, for the
//! transposed products, `out_i += a_i t` row after row ([`axpy`]). What
//! changes the instruction count, not the bits: loops unrolled by four
//! (`as_chunks`), short remainders written out, and rows taken two at a
//! time ([`dot2`], [`axpy2`]), so that a Cortex-M4F loads each entry of the
//! shared operand once per pair of rows and tests its loop once per four
//! columns (measured: 4-row panels cost more, their loops stay rolled).

use crate::scalar::Scalar;

/// `sum_i a_i b_i` over the common length, added in index order.
#[inline(always)]
pub(super) fn dot<T: Scalar>(a: &[T], b: &[T]) -> T {
    dot_from(T::ZERO, a, b)
}

/// `init + sum_i a_i b_i` over the common length, added in index order to
/// `init`.
#[inline(always)]
pub(super) fn dot_from<T: Scalar>(init: T, a: &[T], b: &[T]) -> T {
    let n = a.len().min(b.len());
    let (Some(a), Some(b)) = (a.get(..n), b.get(..n)) else {
        return init;
    };
    let (a4, a_rest) = a.as_chunks::<4>();
    let (b4, b_rest) = b.as_chunks::<4>();
    let mut acc = init;
    for ([a0, a1, a2, a3], [b0, b1, b2, b3]) in a4.iter().zip(b4) {
        acc += *a0 * *b0;
        acc += *a1 * *b1;
        acc += *a2 * *b2;
        acc += *a3 * *b3;
    }
    // the last one to three terms written out: opt-level "s" keeps short
    // loops rolled, at eight instructions per term on a Cortex-M4F
    match (a_rest, b_rest) {
        ([a0], [b0, ..]) => acc += *a0 * *b0,
        ([a0, a1], [b0, b1, ..]) => {
            acc += *a0 * *b0;
            acc += *a1 * *b1;
        }
        ([a0, a1, a2], [b0, b1, b2, ..]) => {
            acc += *a0 * *b0;
            acc += *a1 * *b1;
            acc += *a2 * *b2;
        }
        _ => {}
    }
    acc
}

/// `out_i += a_i t` over the common length.
#[inline(always)]
pub(super) fn axpy<T: Scalar>(a: &[T], t: T, out: &mut [T]) {
    let n = a.len().min(out.len());
    let (Some(a), Some(out)) = (a.get(..n), out.get_mut(..n)) else {
        return;
    };
    let (a4, a_rest) = a.as_chunks::<4>();
    let (o4, o_rest) = out.as_chunks_mut::<4>();
    for ([a0, a1, a2, a3], [o0, o1, o2, o3]) in a4.iter().zip(o4) {
        *o0 += *a0 * t;
        *o1 += *a1 * t;
        *o2 += *a2 * t;
        *o3 += *a3 * t;
    }
    match (a_rest, o_rest) {
        ([a0], [o0, ..]) => *o0 += *a0 * t,
        ([a0, a1], [o0, o1, ..]) => {
            *o0 += *a0 * t;
            *o1 += *a1 * t;
        }
        ([a0, a1, a2], [o0, o1, o2, ..]) => {
            *o0 += *a0 * t;
            *o1 += *a1 * t;
            *o2 += *a2 * t;
        }
        _ => {}
    }
}

/// `(dot_from(p, a, x), dot_from(q, b, x))` for `a`, `b` and `x` of one
/// length, with each `x_i` loaded once.
#[inline(always)]
fn dot2<T: Scalar>((mut p, mut q): (T, T), a: &[T], b: &[T], x: &[T]) -> (T, T) {
    let (a4, a_rest) = a.as_chunks::<4>();
    let (b4, b_rest) = b.as_chunks::<4>();
    let (x4, x_rest) = x.as_chunks::<4>();
    for (([a0, a1, a2, a3], [b0, b1, b2, b3]), [x0, x1, x2, x3]) in a4.iter().zip(b4).zip(x4) {
        p += *a0 * *x0;
        q += *b0 * *x0;
        p += *a1 * *x1;
        q += *b1 * *x1;
        p += *a2 * *x2;
        q += *b2 * *x2;
        p += *a3 * *x3;
        q += *b3 * *x3;
    }
    for ((ai, bi), xi) in a_rest.iter().zip(b_rest).zip(x_rest) {
        p += *ai * *xi;
        q += *bi * *xi;
    }
    (p, q)
}

/// `axpy(a, s, out)` then `axpy(b, t, out)`, for `a`, `b` and `out` of one
/// length, with each `out_i` loaded and stored once.
#[inline(always)]
fn axpy2<T: Scalar>(a: &[T], s: T, b: &[T], t: T, out: &mut [T]) {
    let (a4, a_rest) = a.as_chunks::<4>();
    let (b4, b_rest) = b.as_chunks::<4>();
    let (o4, o_rest) = out.as_chunks_mut::<4>();
    for (([a0, a1, a2, a3], [b0, b1, b2, b3]), [o0, o1, o2, o3]) in a4.iter().zip(b4).zip(o4) {
        *o0 = (*o0 + *a0 * s) + *b0 * t;
        *o1 = (*o1 + *a1 * s) + *b1 * t;
        *o2 = (*o2 + *a2 * s) + *b2 * t;
        *o3 = (*o3 + *a3 * s) + *b3 * t;
    }
    for ((ai, bi), o) in a_rest.iter().zip(b_rest).zip(o_rest) {
        *o = (*o + *ai * s) + *bi * t;
    }
}

/// `out_r = rows_r' x` for `rows` holding `out.len()` rows of `x.len()`
/// entries, row-major, two rows at a time.
#[inline(always)]
fn rows_times<T: Scalar>(rows: &[T], x: &[T], out: &mut [T]) {
    let w = x.len();
    let mut rest = rows;
    let mut outs = out.chunks_exact_mut(2);
    for pair in &mut outs {
        let Some((ab, tail)) = rest.split_at_checked(2 * w) else {
            return;
        };
        let (a, b) = ab.split_at(w);
        if let [p, q] = pair {
            (*p, *q) = dot2((T::ZERO, T::ZERO), a, b, x);
        }
        rest = tail;
    }
    if let [o] = outs.into_remainder() {
        *o = dot(rest, x);
    }
}

/// `out = g x` for `g` row-major with `x.len()` columns.
pub(super) fn mat_vec<T: Scalar>(g: &[T], x: &[T], out: &mut [T]) {
    if x.is_empty() {
        return;
    }
    let rows = out.len().min(g.len() / x.len());
    let (Some(g), Some(out)) = (g.get(..rows * x.len()), out.get_mut(..rows)) else {
        return;
    };
    rows_times(g, x, out);
}

/// `out = S x` for the block-causal `S` (`N ny x N nu`, block row `j`
/// zero beyond the first `(j + 1) nu` columns) stored by columns: column
/// `c`, of block `i = c / nu`, holds its rows `i ny .. N ny`, the columns
/// one after the other. Entry `r` accumulates its terms in column order, as
/// the row's inner product would; columns are taken two at a time.
pub(super) fn causal<T: Scalar>(s: &[T], x: &[T], ny: usize, nu: usize, out: &mut [T]) {
    out.fill(T::ZERO);
    let mut rest = s;
    for (i, xb) in x.chunks_exact(nu.max(1)).enumerate() {
        let Some(o) = out.get_mut(i * ny..) else {
            return;
        };
        let len = o.len();
        let Some((mut cols, tail)) = rest.split_at_checked(xb.len() * len) else {
            return;
        };
        rest = tail;
        let mut pairs = xb.chunks_exact(2);
        for pair in &mut pairs {
            let (Some((a, more)), [s0, s1]) = (cols.split_at_checked(len), pair) else {
                return;
            };
            let Some((b, more)) = more.split_at_checked(len) else {
                return;
            };
            axpy2(a, *s0, b, *s1, o);
            cols = more;
        }
        if let [s0] = pairs.remainder() {
            axpy(cols, *s0, o);
        }
    }
}

/// `out += S' t` (the transpose of [`causal`]): entry `c` accumulates onto
/// its value the terms of column `c` in row order; columns two at a time.
pub(super) fn causal_transposed<T: Scalar>(s: &[T], t: &[T], ny: usize, nu: usize, out: &mut [T]) {
    let mut rest = s;
    for (i, ob) in out.chunks_exact_mut(nu.max(1)).enumerate() {
        let Some(tb) = t.get(i * ny..) else {
            return;
        };
        let len = tb.len();
        let Some((mut cols, tail)) = rest.split_at_checked(ob.len() * len) else {
            return;
        };
        rest = tail;
        let mut pairs = ob.chunks_exact_mut(2);
        for pair in &mut pairs {
            let (Some((a, more)), [o0, o1]) = (cols.split_at_checked(len), pair) else {
                return;
            };
            let Some((b, more)) = more.split_at_checked(len) else {
                return;
            };
            (*o0, *o1) = dot2((*o0, *o1), a, b, tb);
            cols = more;
        }
        if let [o0] = pairs.into_remainder() {
            *o0 = dot_from(*o0, cols, tb);
        }
    }
}

// Test code: indexing and panics are how a failed check reports.
#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::panic, clippy::needless_range_loop)]
mod tests {
    extern crate std;
    use super::*;
    use std::{vec, vec::Vec};

    /// Reference: the block-causal products written out with indices, the
    /// terms added in the documented order (so the bits must match too).
    #[test]
    fn the_causal_products_are_the_block_triangular_ones() {
        for (n, ny, nu) in [(3usize, 2usize, 2usize), (4, 5, 3), (2, 1, 1), (3, 3, 5)] {
            let full = |r: usize, c: usize| -> f64 {
                if c < (r / ny + 1) * nu {
                    ((r * 5 + c * 3) % 7) as f64 - 3.1
                } else {
                    0.0
                }
            };
            // column layout: column c of block i holds rows i ny .. n ny
            let mut s = Vec::new();
            for c in 0..n * nu {
                for r in (c / nu) * ny..n * ny {
                    s.push(full(r, c));
                }
            }
            assert_eq!(s.len(), ny * nu * n * (n + 1) / 2);
            let x: Vec<f64> = (0..n * nu).map(|i| i as f64 * 0.3 - 2.0).collect();
            let mut out = vec![7.0f64; n * ny];
            causal(&s, &x, ny, nu, &mut out);
            for r in 0..n * ny {
                let mut want = 0.0;
                for c in 0..(r / ny + 1) * nu {
                    want += full(r, c) * x[c];
                }
                assert_eq!(out[r], want, "S x, row {r} of {n} x {ny} x {nu}");
            }
            let t: Vec<f64> = (0..n * ny).map(|i| 0.5 * i as f64 - 0.7).collect();
            let mut back = vec![1.0f64; n * nu];
            causal_transposed(&s, &t, ny, nu, &mut back);
            for c in 0..n * nu {
                let mut want = 1.0;
                for r in (c / nu) * ny..n * ny {
                    want += full(r, c) * t[r];
                }
                assert_eq!(back[c], want, "S' t, column {c} of {n} x {ny} x {nu}");
            }
        }
    }

    /// The unrolled products add their terms in index order: equal bits to
    /// the plain loops at every length (the remainders included).
    #[test]
    fn unrolled_products_keep_the_order_of_the_additions() {
        let a: Vec<f32> = (0..11).map(|i| 1.0 / (i as f32 + 0.7)).collect();
        // a deterministic spread of values of both signs
        let b: Vec<f32> = (0..11)
            .map(|i| ((i * 7) % 11) as f32 * 0.37 - 1.9)
            .collect();
        for n in 0..=11 {
            let mut want: f32 = 0.25;
            for i in 0..n {
                want += a[i] * b[i];
            }
            assert_eq!(dot_from(0.25, &a[..n], &b[..n]).to_bits(), want.to_bits());
            let mut o: Vec<f32> = b[..n].to_vec();
            axpy(&a[..n], 0.3, &mut o);
            for i in 0..n {
                assert_eq!(o[i].to_bits(), (b[i] + a[i] * 0.3).to_bits());
            }
            let mut m = vec![0.0f32; 2];
            mat_vec(&[&a[..n], &b[..n]].concat(), &a[..n], &mut m);
            if n > 0 {
                assert_eq!(m[0].to_bits(), dot(&a[..n], &a[..n]).to_bits());
                assert_eq!(m[1].to_bits(), dot(&b[..n], &a[..n]).to_bits());
            }
        }
    }
}
