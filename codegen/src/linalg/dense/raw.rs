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
