//! The structure-preserving doubling iteration of the Riccati solver (see
//! [`super::riccati`] for the method), block by block when the problem
//! decouples.

use super::riccati::RiccatiError;
use crate::dense::{self, Lu};
use faer::Mat;

/// Doubling: `W = I + G H`, `A <- A W^-1 A`, `G <- G + A W^-1 G A'`,
/// `H <- H + A' H W^-1 A`; `H` converges to the stabilizing solution.
///
/// All buffers are allocated once: at RoboFly size (`n = 10`) allocation
/// and copying cost more than the arithmetic, and a gain schedule runs this
/// loop at every grid node.
///
/// When `(A, G, H)` decouple into blocks of states (see
/// [`super::blocks`]; RoboFly at zero roll: 6 longitudinal and 4 lateral
/// states), every iterate keeps that block-diagonal pattern and the blocks
/// are iterated side by side, in lockstep, under the stopping rule of the
/// whole matrix: `216 + 64` instead of `1000` multiply-adds per product at
/// RoboFly size, and the same operations on every in-block entry as the
/// undivided iteration.
pub(super) fn doubling(
    a: Mat<f64>,
    g: Mat<f64>,
    h: Mat<f64>,
    max_steps: usize,
) -> Result<(Mat<f64>, usize), RiccatiError> {
    let n = a.nrows();
    let nz = |m: &Mat<f64>, i: usize, j: usize| m[(i, j)] != 0.0 || m[(j, i)] != 0.0;
    let blocks = super::blocks::components(n, |i, j| nz(&a, i, j) || nz(&g, i, j) || nz(&h, i, j));
    doubling_blocks(&a, &g, &h, &blocks, max_steps)
}

/// [`doubling`] over given blocks of states (a partition of `0..n` that
/// decouples `A`, `G` and `H`).
fn doubling_blocks(
    a: &Mat<f64>,
    g: &Mat<f64>,
    h: &Mat<f64>,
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
        .map(|b| {
            let (ab, gb, hb) = (
                super::blocks::gather(a.as_ref(), b),
                super::blocks::gather(g.as_ref(), b),
                super::blocks::gather(h.as_ref(), b),
            );
            dense::by_size!(b.len(), stepper(ab, gb, hb))
        })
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
                super::blocks::scatter(&mut p, b, s.h());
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

fn stepper<S: dense::Size + 'static>(
    size: S,
    a: Vec<f64>,
    g: Vec<f64>,
    h: Vec<f64>,
) -> Box<dyn Step> {
    let n = size.get();
    let z = || vec![0.0; n * n];
    let lu = dense::Lu::identity(n);
    Box::new(Doubler {
        size,
        a,
        g,
        h,
        w: z(),
        wa: z(),
        wg: z(),
        t1: z(),
        t2: z(),
        at: z(),
        a_next: z(),
        g_next: z(),
        h_next: z(),
        scratch: vec![0.0; n],
        lu,
    })
}

struct Doubler<S> {
    size: S,
    a: Vec<f64>,
    g: Vec<f64>,
    h: Vec<f64>,
    w: Vec<f64>,
    wa: Vec<f64>,
    wg: Vec<f64>,
    t1: Vec<f64>,
    t2: Vec<f64>,
    at: Vec<f64>,
    a_next: Vec<f64>,
    g_next: Vec<f64>,
    h_next: Vec<f64>,
    scratch: Vec<f64>,
    lu: Lu,
}

impl<S: dense::Size> Step for Doubler<S> {
    fn step(&mut self) -> Result<(f64, f64, bool), dense::Singular> {
        let (size, n) = (self.size, self.size.get());
        let lu = &mut self.lu;
        size.mul(&self.g, &self.h, &mut self.w);
        for i in 0..n {
            self.w[i * n + i] += 1.0;
        }
        size.factor(lu, &self.w)?;
        self.wa.copy_from_slice(&self.a);
        size.solve(lu, &mut self.wa, &mut self.scratch);
        self.wg.copy_from_slice(&self.g);
        size.solve(lu, &mut self.wg, &mut self.scratch);
        // A W^-1 A
        size.mul(&self.a, &self.wa, &mut self.a_next);
        // G + (A W^-1 G) A'
        size.transpose(&self.a, &mut self.at);
        size.mul(&self.a, &self.wg, &mut self.t1);
        size.mul(&self.t1, &self.at, &mut self.t2);
        // H + A' (H W^-1 A); wg is free again and holds dH
        size.mul(&self.h, &self.wa, &mut self.t1);
        size.mul(&self.at, &self.t1, &mut self.wg);
        // G <- sym(G + dG), H <- sym(H + dH), and the norms of the stopping
        // rule
        size.sym_sum(&self.g, &self.t2, &mut self.g_next);
        let h2 = size.sym_sum(&self.h, &self.wg, &mut self.h_next);
        let dh2 = size.sym_norm2(&self.wg);
        let finite = self.a_next.iter().all(|v| v.is_finite());
        std::mem::swap(&mut self.a, &mut self.a_next);
        std::mem::swap(&mut self.g, &mut self.g_next);
        std::mem::swap(&mut self.h, &mut self.h_next);
        Ok((dh2, h2, finite))
    }

    fn h(&self) -> &[f64] {
        &self.h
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
        let blocks = crate::design::blocks::components(5, |i, j| i % 2 == j % 2);
        assert_eq!(blocks.len(), 2);
        let (p_blocks, k_blocks) = doubling_blocks(&a, &g, &h, &blocks, 80).unwrap();
        let (p_whole, k_whole) = doubling_blocks(&a, &g, &h, &[(0..5).collect()], 80).unwrap();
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
