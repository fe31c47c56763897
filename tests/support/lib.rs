//! Helpers shared by the end-to-end tests in `tests/` and the examples.

use faer::MatRef;

/// Copies an `M x N` matrix into a row-major `f32` array, the layout the
/// runtime's control law reads.
pub fn to_f32_rows<const M: usize, const N: usize>(m: MatRef<'_, f64>) -> [[f32; N]; M] {
    assert_eq!((m.nrows(), m.ncols()), (M, N), "matrix shape");
    core::array::from_fn(|i| core::array::from_fn(|j| m[(i, j)] as f32))
}
