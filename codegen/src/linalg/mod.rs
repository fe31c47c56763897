//! The linear algebra every generated number goes through: deterministic
//! dense kernels ([`dense`]: the same operations in the same order on every
//! machine), the small real eigenvalue routine ([`eig`]) and the block
//! patterns of sparse matrices ([`blocks`]) that let the solvers work block
//! by block.

pub mod blocks;
pub mod dense;
pub mod eig;
