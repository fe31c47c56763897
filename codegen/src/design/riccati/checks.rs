//! The checks of a Riccati problem's data: shapes, finiteness, symmetry.

use super::error::RiccatiError;
use super::problem::RiccatiProblem;
use faer::MatRef;

fn check_shape(
    matrix: &'static str,
    m: MatRef<'_, f64>,
    want: (usize, usize),
    why: &'static str,
) -> Result<(), RiccatiError> {
    if (m.nrows(), m.ncols()) != want {
        return Err(RiccatiError::Dimension {
            matrix,
            rows: m.nrows(),
            cols: m.ncols(),
            want_rows: want.0,
            want_cols: want.1,
            why,
        });
    }
    Ok(())
}

pub(super) fn check_finite(matrix: &'static str, m: MatRef<'_, f64>) -> Result<(), RiccatiError> {
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            let value = m[(i, j)];
            if !value.is_finite() {
                return Err(RiccatiError::NonFinite {
                    matrix,
                    row: i,
                    col: j,
                    value,
                });
            }
        }
    }
    Ok(())
}

pub(super) fn check_symmetric(
    matrix: &'static str,
    m: MatRef<'_, f64>,
) -> Result<(), RiccatiError> {
    let scale = (0..m.ncols())
        .flat_map(|j| (0..m.nrows()).map(move |i| (i, j)))
        .fold(0.0f64, |s, (i, j)| s.max(m[(i, j)].abs()));
    let mut worst = (0.0, 0, 0);
    for i in 0..m.nrows() {
        for j in i + 1..m.ncols() {
            let gap = m[(i, j)] - m[(j, i)];
            if gap.abs() > worst.0 {
                worst = (gap.abs(), i, j);
            }
        }
    }
    if worst.0 > 1e-12 * scale.max(f64::MIN_POSITIVE) {
        let (i, j) = (worst.1, worst.2);
        return Err(RiccatiError::NotSymmetric {
            matrix,
            row: i,
            col: j,
            gap: m[(i, j)] - m[(j, i)],
        });
    }
    Ok(())
}

/// `Q` must be `n x n`, `R` `m x m` and `S` `n x m`.
pub(super) fn check_weight_shapes(
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
    s: Option<MatRef<'_, f64>>,
    n: usize,
    m: usize,
) -> Result<(), RiccatiError> {
    check_shape("Q", q, (n, n), "one row and column per state")?;
    check_shape("R", r, (m, m), "one row and column per input")?;
    if let Some(s) = s {
        check_shape("S", s, (n, m), "one row per state, one column per input")?;
    }
    Ok(())
}

/// The shapes of the problem and the finiteness of `A` and `B`: the checks
/// of [`solve`] that come before the weights'.
///
/// [`solve`]: super::solve::solve
pub(super) fn check_problem(pr: &RiccatiProblem<'_>) -> Result<(), RiccatiError> {
    let n = pr.a.nrows();
    check_shape("A", pr.a, (n, n), "A must be square")?;
    let m = pr.b.ncols();
    check_shape("B", pr.b, (n, m), "B needs one row per state")?;
    check_weight_shapes(pr.q, pr.r, pr.s, n, m)?;
    if m == 0 {
        return Err(RiccatiError::Dimension {
            matrix: "B",
            rows: n,
            cols: 0,
            want_rows: n,
            want_cols: 1,
            why: "at least one input is needed",
        });
    }
    check_finite("A", pr.a)?;
    check_finite("B", pr.b)
}
