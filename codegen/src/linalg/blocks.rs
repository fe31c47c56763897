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

/// The blocks of a square matrix: components of `a[i][j] != 0 || a[j][i] != 0`
/// (a matrix that is not square is read as the square one of its larger
/// dimension, zero outside its entries; see [`of_matrices`]).
pub fn of_matrix(a: MatRef<'_, f64>) -> Vec<Vec<usize>> {
    of_matrices(&[a])
}

/// The blocks of square matrices of one size taken together: components of
/// `m[i][j] != 0 || m[j][i] != 0` for any of them.
///
/// Up to 64 indices the graph is held as one bit mask of neighbours per
/// index, read in one pass over the entries, and each component grows by
/// whole masks (RoboFly's 14 x 14 discretization block: a tenth of the
/// instructions of the union-find in [`components`], which takes the larger
/// sizes). Both give the same lists in the same order.
///
/// Matrices of other shapes do not make it panic: the pattern then has the
/// largest dimension of them all, and an entry outside a matrix counts as
/// zero.
pub fn of_matrices(ms: &[MatRef<'_, f64>]) -> Vec<Vec<usize>> {
    let n = ms.first().map_or(0, |m| m.nrows());
    if n > 64 || ms.iter().any(|m| m.nrows() != n || m.ncols() != n) {
        let n = ms
            .iter()
            .map(|m| m.nrows().max(m.ncols()))
            .max()
            .unwrap_or(0);
        let nonzero = |m: &MatRef<'_, f64>, i: usize, j: usize| {
            i < m.nrows() && j < m.ncols() && m[(i, j)] != 0.0
        };
        return components(n, |i, j| {
            ms.iter().any(|m| nonzero(m, i, j) || nonzero(m, j, i))
        });
    }
    // rows and columns of the pattern, without a branch per entry (whether
    // an entry is zero is data the branch predictor cannot learn)
    let (mut rows, mut cols) = ([0u64; 64], [0u64; 64]);
    for m in ms {
        for j in 0..n {
            let mut col = 0u64;
            let mut put = |i: usize, v: f64| {
                let bit = u64::from(v != 0.0);
                col |= bit << i;
                rows[i] |= bit << j;
            };
            match m.col(j).try_as_col_major() {
                Some(c) => c
                    .as_slice()
                    .iter()
                    .enumerate()
                    .for_each(|(i, &v)| put(i, v)),
                None => (0..n).for_each(|i| put(i, m[(i, j)])),
            }
            cols[j] |= col;
        }
    }
    let mut adj = [0u64; 64];
    for (a, (r, c)) in adj.iter_mut().zip(rows.iter().zip(&cols)).take(n) {
        *a = r | c;
    }
    mask_components(&adj[..n])
}

/// The connected components of the graph whose index `i` has the neighbours
/// `adj[i]` (bit `j` set: an edge `i - j`; `adj.len() <= 64`), in the order
/// of [`components`].
fn mask_components(adj: &[u64]) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut seen = 0u64;
    for start in 0..adj.len() {
        if seen & (1 << start) != 0 {
            continue;
        }
        let mut comp = 1u64 << start;
        let mut todo = comp;
        while todo != 0 {
            let i = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            let new = adj[i] & !comp;
            comp |= new;
            todo |= new;
        }
        seen |= comp;
        let mut list = Vec::with_capacity(comp.count_ones() as usize);
        while comp != 0 {
            list.push(comp.trailing_zeros() as usize);
            comp &= comp - 1;
        }
        out.push(list);
    }
    out
}

/// The principal submatrix `a[idx, idx]` of the column-major `n x n` buffer
/// `a`, written column-major into `out` (`idx.len()^2` entries).
pub fn gather(a: &[f64], n: usize, idx: &[usize], out: &mut [f64]) {
    for (&j, col) in idx.iter().zip(out.chunks_exact_mut(idx.len().max(1))) {
        let src = &a[j * n..(j + 1) * n];
        for (o, &i) in col.iter_mut().zip(idx) {
            *o = src[i];
        }
    }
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
    fn the_bit_masks_find_the_components_of_the_union_find() {
        // patterns at sizes 1..=64 (the masks) and 65 (the union-find), each
        // entry nonzero with a probability that ranges from sparse to dense;
        // the reference is `components`, the general algorithm
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for n in (1..=65).chain([64, 64, 63, 17, 10, 3]) {
            for density in [0u64, 1, 3, 8, 20, 64] {
                let mats: Vec<Mat<f64>> = (0..2)
                    .map(|_| {
                        Mat::from_fn(n, n, |_, _| {
                            if next() % 1000 < density * 1000 / (8 * n as u64).max(1) {
                                -0.5
                            } else {
                                0.0
                            }
                        })
                    })
                    .collect();
                let refs: Vec<MatRef<'_, f64>> = mats.iter().map(|m| m.as_ref()).collect();
                let nz = |m: &Mat<f64>, i: usize, j: usize| m[(i, j)] != 0.0 || m[(j, i)] != 0.0;
                let want = components(n, |i, j| mats.iter().any(|m| nz(m, i, j)));
                assert_eq!(of_matrices(&refs), want, "n = {n}, density {density}");
                let want_one = components(n, |i, j| nz(&mats[0], i, j));
                assert_eq!(of_matrix(refs[0]), want_one, "n = {n}, density {density}");
                // a strided view (the pattern of the transpose has the same
                // components)
                assert_eq!(
                    of_matrix(refs[0].transpose()),
                    want_one,
                    "n = {n}, transposed"
                );
            }
        }
        assert_eq!(of_matrices(&[]), Vec::<Vec<usize>>::new());
    }

    #[test]
    fn other_shapes_are_read_as_zero_outside_their_entries() {
        // a 3 x 2 with the entry (2, 1), and a 2 x 2 coupling 0 and 1: the
        // pattern is 3 x 3 and connects all three indices
        let tall = Mat::from_fn(3, 2, |i, j| if (i, j) == (2, 1) { 1.0 } else { 0.0 });
        let small = Mat::from_fn(2, 2, |i, j| if i != j { 1.0 } else { 0.0 });
        assert_eq!(
            of_matrices(&[small.as_ref(), tall.as_ref()]),
            vec![vec![0, 1, 2]]
        );
        // alone, the 3 x 2 couples 1 and 2 and leaves 0 by itself
        assert_eq!(of_matrix(tall.as_ref()), vec![vec![0], vec![1, 2]]);
        assert_eq!(
            of_matrix(tall.as_ref().transpose()),
            vec![vec![0], vec![1, 2]]
        );
        let empty = Mat::<f64>::zeros(0, 4);
        assert_eq!(of_matrix(empty.as_ref()).len(), 4);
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
            let mut g = vec![0.0; b.len() * b.len()];
            let flat: Vec<f64> = (0..16).map(|e| a[(e % 4, e / 4)]).collect();
            gather(&flat, 4, b, &mut g);
            scatter(&mut back, b, &g);
            assert_eq!(sub(a.as_ref(), b)[(1, 0)], a[(b[1], b[0])]);
        }
        assert_eq!(back, a);
    }
}
