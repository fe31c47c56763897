//! The structure-preserving doubling iteration of the Riccati solver (see
//! [`super`] for the method), block by block when the problem
//! decouples.

use super::error::RiccatiError;
use crate::linalg::dense::{self, Lu};
use faer::{Mat, MatRef};

/// Doubling: `W = I + G H`, `A <- A W^-1 A`, `G <- G + A W^-1 G A'`,
/// `H <- H + A' H W^-1 A`; `H` converges to the stabilizing solution.
///
/// All buffers are allocated once: at RoboFly size (`n = 10`) allocation
/// and copying cost more than the arithmetic, and a gain schedule runs this
/// loop at every grid node.
///
/// When `(A, G, H)` decouple into blocks of states (see
/// [`crate::linalg::blocks`]; RoboFly at zero roll: 6 longitudinal and 4 lateral
/// states), every iterate keeps that block-diagonal pattern and the blocks
/// are iterated side by side, in lockstep, under the stopping rule of the
/// whole matrix: `216 + 64` instead of `1000` multiply-adds per product at
/// RoboFly size, and the same operations on every in-block entry as the
/// undivided iteration.
pub(super) fn doubling(
    a: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    h: MatRef<'_, f64>,
    max_steps: usize,
) -> Result<(Mat<f64>, usize), RiccatiError> {
    let blocks = crate::linalg::blocks::of_matrices(&[a, g, h]);
    doubling_blocks(a, g, h, &blocks, max_steps)
}

/// [`doubling`] over given blocks of states (a partition of `0..n` that
/// decouples `A`, `G` and `H`).
fn doubling_blocks(
    a: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    h: MatRef<'_, f64>,
    blocks: &[Vec<usize>],
    max_steps: usize,
) -> Result<(Mat<f64>, usize), RiccatiError> {
    let n = a.nrows();
    // Small sizes get their own instance with the size a compile-time
    // constant: the inlined kernels then unroll and vectorize (2.4x fewer
    // instructions at n = 10) while performing the same operations in the
    // same order, so the result does not depend on which instance ran.
    let mut steppers: Vec<Box<dyn Step>> = blocks
        .iter()
        .map(|b| dense::by_size!(b.len(), stepper(a, g, h, b)))
        .collect();
    let breakdown = |e: dense::Singular| RiccatiError::Breakdown {
        what: "I + G H in the doubling step",
        pivot_ratio: e.pivot_ratio,
    };
    let mut change = f64::INFINITY;
    for k in 1..=max_steps {
        let (mut dh2, mut h2, mut finite) = (0.0, 0.0, true);
        for s in &mut steppers {
            let (d, hh, f) = s.step().map_err(breakdown)?;
            dh2 += d;
            h2 += hh;
            finite &= f;
        }
        if !(dh2.is_finite() && h2.is_finite() && finite) {
            return Err(RiccatiError::NoConvergence {
                iterations: k,
                change,
            });
        }
        change = dh2.sqrt() / h2.sqrt().max(f64::MIN_POSITIVE);
        if change <= 1e-13 {
            let mut p = Mat::<f64>::zeros(n, n);
            for (b, s) in blocks.iter().zip(&steppers) {
                crate::linalg::blocks::scatter(&mut p, b, s.h());
            }
            return Ok((p, k));
        }
    }
    Err(RiccatiError::NoConvergence {
        iterations: max_steps,
        change,
    })
}

/// One block of the doubling iteration.
trait Step {
    /// One doubling step; returns `(|dH|_F^2, |H|_F^2, A finite)`.
    fn step(&mut self) -> Result<(f64, f64, bool), dense::Singular>;
    /// The current `H`, column-major.
    fn h(&self) -> &[f64];
}

/// The `n x n` matrices a block iterates on, in the order of [`Doubler::buf`]:
/// the iterate `(A, G, H)`, eight work matrices, the next iterate.
const MATRICES: usize = 12;

/// The stepper of the block `idx` of `(a, g, h)`.
fn stepper<S: dense::Size + 'static>(
    size: S,
    a: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    h: MatRef<'_, f64>,
    idx: &[usize],
) -> Box<dyn Step> {
    let n = size.get();
    let nn = n * n;
    let mut buf = dense::pool::take(MATRICES * nn + n);
    for (k, m) in [a, g, h].into_iter().enumerate() {
        for (jj, &j) in idx.iter().enumerate() {
            for (ii, &i) in idx.iter().enumerate() {
                buf[k * nn + jj * n + ii] = m[(i, j)];
            }
        }
    }
    Box::new(Doubler {
        size,
        buf,
        next_first: false,
        lu: dense::Lu::identity(n),
    })
}

/// One allocation holds every matrix of a block (at RoboFly size,
/// allocation and copying cost more than the arithmetic, and a gain
/// schedule runs this loop at every grid node).
struct Doubler<S> {
    size: S,
    /// `A, G, H, W, W^-1 A, W^-1 G, T1, T2, A', A+, G+, H+` (`n x n` each,
    /// column-major), then one column of scratch. The iterate and the next
    /// one trade places after each step (`next_first`).
    buf: Vec<f64>,
    next_first: bool,
    lu: Lu,
}

impl<S> Drop for Doubler<S> {
    fn drop(&mut self) {
        dense::pool::give(std::mem::take(&mut self.buf));
    }
}

impl<S: dense::Size> Step for Doubler<S> {
    fn step(&mut self) -> Result<(f64, f64, bool), dense::Singular> {
        let (size, n) = (self.size, self.size.get());
        let nn = n * n;
        let [s0, s1, s2, w, wag, t1, t2, at, s9, s10, s11, scratch] = dense::raw::carve(
            &mut self.buf,
            [nn, nn, nn, nn, 2 * nn, nn, nn, nn, nn, nn, nn, n],
        );
        let (a, g, h, a_next, g_next, h_next) = if self.next_first {
            (s9, s10, s11, s0, s1, s2)
        } else {
            (s0, s1, s2, s9, s10, s11)
        };
        let lu = &mut self.lu;
        size.mul(g, h, w);
        for i in 0..n {
            w[i * n + i] += 1.0;
        }
        size.factor(lu, w)?;
        // W^-1 [A G] in one substitution over both
        let (wa, wg) = wag.split_at_mut(nn);
        wa.copy_from_slice(a);
        wg.copy_from_slice(g);
        size.solve(lu, wag, scratch);
        let (wa, wg) = wag.split_at_mut(nn);
        // A W^-1 A
        size.mul(a, wa, a_next);
        // G + (A W^-1 G) A'
        size.transpose(a, at);
        size.mul(a, wg, t1);
        size.mul(t1, at, t2);
        // H + A' (H W^-1 A); wg is free again and holds dH
        size.mul(h, wa, t1);
        size.mul(at, t1, wg);
        // G <- sym(G + dG), H <- sym(H + dH), and the norms of the stopping
        // rule
        size.sym_sum(g, t2, g_next);
        let h2 = size.sym_sum(h, wg, h_next);
        let dh2 = size.sym_norm2(wg);
        let finite = a_next.iter().all(|v| v.is_finite());
        self.next_first = !self.next_first;
        Ok((dh2, h2, finite))
    }

    fn h(&self) -> &[f64] {
        let nn = self.size.get() * self.size.get();
        let at = if self.next_first { 11 } else { 2 };
        &self.buf[at * nn..(at + 1) * nn]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A decoupled DARE in reduced form: states 0, 2, 4 and 1, 3 interleaved.
    fn interleaved() -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let n = 5;
        let same = |i: usize, j: usize| i % 2 == j % 2;
        let a = Mat::from_fn(n, n, |i, j| {
            if !same(i, j) {
                0.0
            } else if i == j {
                1.0 + 0.01 * i as f64
            } else {
                0.05 * (i as f64 - j as f64) + 0.02
            }
        });
        let g = Mat::from_fn(n, n, |i, j| {
            if same(i, j) {
                0.01 * (1.0 + (i == j) as u8 as f64) / (1.0 + (i + j) as f64)
            } else {
                0.0
            }
        });
        let h = Mat::from_fn(n, n, |i, j| if i == j { 1.0 + i as f64 } else { 0.0 });
        (a, g, h)
    }

    #[test]
    fn blocks_give_the_bits_of_the_undivided_iteration() {
        let (a, g, h) = interleaved();
        let blocks = crate::linalg::blocks::components(5, |i, j| i % 2 == j % 2);
        assert_eq!(blocks.len(), 2);
        let (a, g, h) = (a.as_ref(), g.as_ref(), h.as_ref());
        let (p_blocks, k_blocks) = doubling_blocks(a, g, h, &blocks, 80).unwrap();
        let (p_whole, k_whole) = doubling_blocks(a, g, h, &[(0..5).collect()], 80).unwrap();
        assert_eq!(k_blocks, k_whole);
        for i in 0..5 {
            for j in 0..5 {
                // same bits, up to the sign of an exact zero between blocks
                let (x, y) = (p_blocks[(i, j)], p_whole[(i, j)]);
                assert!(
                    x.to_bits() == y.to_bits() || (x == 0.0 && y == 0.0),
                    "({i}, {j})"
                );
            }
        }
        // and the public entry finds the blocks itself
        let (p, _) = doubling(a, g, h, 80).unwrap();
        assert_eq!(p, p_blocks);
    }
}
