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
fn random(rng: &mut crate::rng::SplitMix, r: usize, c: usize) -> Mat<f64> {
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
    let mut rng = crate::rng::SplitMix::new(11);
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
