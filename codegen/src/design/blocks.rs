//! Decoupled blocks: the connected components of a matrix's (or a set of
//! matrices') nonzero pattern.
//!
//! When the variables split into groups that no nonzero entry connects, a
//! symmetric permutation makes every matrix block diagonal, and products,
//! LU factorizations, matrix exponentials and Riccati iterations act on each
//! block on its own. RoboFly's trims at zero roll and lateral speed decouple
//! exactly (longitudinal: `dx, dz, u, w, theta, q` with `A, Vo`; lateral:
//! `dy, v, phi, p` with `dA`): the entries that connect the groups are exact
//! zeros of the dual-number Jacobians, not small numbers.
//!
//! Working on the blocks performs the same floating-point operations on
//! every in-block entry, in the same order, as working on the whole matrix:
//! the skipped terms are products with an exact zero (finite operands), which
//! leave a sum unchanged, and partial pivoting never picks a row of another
//! block (its entry in the pivot column is zero). So the in-block results are
//! the same bits, and the entries between blocks are exact zeros, as before
//! (a division in a substitution could make the undivided computation's
//! zeros negative; the blocked one writes `+0.0`). Only the grouping is
//! decided here, from exact zeros; no tolerance is involved.

use faer::{Mat, MatRef};

/// The connected components of the undirected graph on `0..n` with an edge
/// `i - j` whenever `coupled(i, j)`. Each component lists its indices in
/// increasing order; components are ordered by their smallest index.
pub fn components(n: usize, coupled: impl Fn(usize, usize) -> bool) -> Vec<Vec<usize>> {
    // union-find with path halving; the root of a set is its smallest index
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for i in 0..n {
        for j in 0..i {
            if coupled(i, j) {
                let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                if ri != rj {
                    let (lo, hi) = if ri < rj { (ri, rj) } else { (rj, ri) };
                    parent[hi] = lo;
                }
            }
        }
    }
    // sizes first, so that every list is allocated once at its length
    let mut size = vec![0usize; n];
    for i in 0..n {
        let r = root(&mut parent, i);
        parent[i] = r;
        size[r] += 1;
    }
    let mut out: Vec<Vec<usize>> = Vec::with_capacity(size.iter().filter(|&&s| s > 0).count());
    // reuse `size` as the slot of each root in `out`
    for i in 0..n {
        let r = parent[i];
        if r == i {
            let s = size[i];
            size[i] = out.len();
            out.push(Vec::with_capacity(s));
        }
        out[size[r]].push(i);
    }
    out
}

/// The blocks of a square matrix: components of `a[i][j] != 0 || a[j][i] != 0`.
pub fn of_matrix(a: MatRef<'_, f64>) -> Vec<Vec<usize>> {
    components(a.nrows(), |i, j| a[(i, j)] != 0.0 || a[(j, i)] != 0.0)
}

/// The principal submatrix `a[idx, idx]`, column-major.
pub fn gather(a: MatRef<'_, f64>, idx: &[usize]) -> Vec<f64> {
    // allocated once at its length (a collected `flat_map` grows step by step)
    let mut out = Vec::with_capacity(idx.len() * idx.len());
    for &j in idx {
        out.extend(idx.iter().map(|&i| a[(i, j)]));
    }
    out
}

/// The principal submatrix `a[idx, idx]` as a matrix.
pub fn sub(a: MatRef<'_, f64>, idx: &[usize]) -> Mat<f64> {
    Mat::from_fn(idx.len(), idx.len(), |i, j| a[(idx[i], idx[j])])
}

/// Writes the column-major block `b` into `out[idx, idx]`.
pub fn scatter(out: &mut Mat<f64>, idx: &[usize], b: &[f64]) {
    let k = idx.len();
    for (jj, &j) in idx.iter().enumerate() {
        for (ii, &i) in idx.iter().enumerate() {
            out[(i, j)] = b[jj * k + ii];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_of_an_interleaved_pattern() {
        // 0-2-4 and 1-3, 5 alone
        let edges = [(0, 2), (2, 4), (1, 3)];
        let c = components(6, |i, j| edges.contains(&(i, j)) || edges.contains(&(j, i)));
        assert_eq!(c, vec![vec![0, 2, 4], vec![1, 3], vec![5]]);
        assert_eq!(components(0, |_, _| true), Vec::<Vec<usize>>::new());
        assert_eq!(components(3, |_, _| true), vec![vec![0, 1, 2]]);
    }

    #[test]
    fn gather_and_scatter_round_trip() {
        let a = Mat::from_fn(4, 4, |i, j| {
            if (i + j) % 2 == 0 {
                (1 + i * 4 + j) as f64
            } else {
                0.0
            }
        });
        let blocks = of_matrix(a.as_ref());
        assert_eq!(blocks, vec![vec![0, 2], vec![1, 3]]);
        let mut back = Mat::<f64>::zeros(4, 4);
        for b in &blocks {
            scatter(&mut back, b, &gather(a.as_ref(), b));
            assert_eq!(sub(a.as_ref(), b)[(1, 0)], a[(b[1], b[0])]);
        }
        assert_eq!(back, a);
    }
}
