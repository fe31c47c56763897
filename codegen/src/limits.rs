//! Input-limit geometry shared by the design, the emitter and the simulator:
//! the polytope `G u <= h` of the inputs, its rows padded to a compile-time
//! count for the runtime's projections, and its recognition as the
//! closed-form coupled box of `gainsched_runtime::CoupledBox` (lower bounds
//! plus one coupled row), checked against the exact projection.

use crate::rng::SplitMix;
use faer::Mat;
use gainsched_runtime::{InputConstraints, Piece, Scalar};

/// Most inputs the closed form's check is compiled for (and so the most
/// inputs [`recognize_coupled`] recognizes).
pub const MAX_NU: usize = 4;

/// The limits `G u <= h` of a QP's stage, absolute: `h = b + G u_trim` is
/// not stored, so the caller passes them.
#[derive(Debug, Clone, Copy)]
pub struct Limits<'a> {
    /// `G`, `nc x nu`.
    pub g: &'a Mat<f64>,
    /// `h`.
    pub h: &'a [f64],
}

/// Conversion from the design's `f64` to a table scalar (round to nearest).
pub trait FromF64: Scalar + Send + Sync {
    /// `v` rounded to `Self`.
    fn from_f64(v: f64) -> Self;
}
impl FromF64 for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}
impl FromF64 for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
}

/// The stage set as lower bounds plus one coupled row (the runtime's
/// `CoupledBox`, in `f64`).
#[derive(Debug, Clone, PartialEq)]
pub struct Coupled {
    /// Reflected inputs.
    pub reflected: Vec<bool>,
    /// Their centres.
    pub centre: Vec<f64>,
    /// Lower bounds of the linear inputs (0 for the reflected ones).
    pub lower: Vec<f64>,
    /// Row weights `a_j >= 0`.
    pub weight: Vec<f64>,
    /// `(mask, k_F, w_F)` per piece, masks increasing.
    pub pieces: Vec<(u32, f64, f64)>,
}

impl Coupled {
    /// The pieces in the table precision `T`.
    pub fn pieces_in<T: FromF64>(&self) -> Vec<Piece<T>> {
        self.pieces
            .iter()
            .map(|&(mask, constant, inv_weight)| Piece {
                mask,
                constant: T::from_f64(constant),
                inv_weight: T::from_f64(inv_weight),
            })
            .collect()
    }
}

/// Recognizes `{v : rows v <= bounds}` as lower bounds plus one coupled row
/// `sum_j a_j phi_j(v_j) <= c` (see `gainsched_runtime::CoupledBox`): single
/// rows `-v_j <= -l_j` give lower bounds, the other rows must be the `2^r`
/// sign patterns of the reflected inputs over a common `|coefficient|`
/// pattern (positive on the linear inputs), upper bounds must be implied.
/// The result is then checked against the exact active-set projection on
/// sampled points; `None` when anything does not fit, and for more than
/// [`MAX_NU`] inputs or [`CHECK_ROWS`] rows (the sizes the check is compiled
/// for: such limits keep the active-set projection).
pub fn recognize_coupled(rows: &Mat<f64>, bounds: &[f64]) -> Option<Coupled> {
    let (nc, nu) = (rows.nrows(), rows.ncols());
    if nu == 0 || nu > MAX_NU || nc > CHECK_ROWS {
        return None;
    }
    let support = |i: usize| (0..nu).filter(|&j| rows[(i, j)] != 0.0).collect::<Vec<_>>();
    let mut lower = vec![f64::NEG_INFINITY; nu];
    let mut upper = vec![f64::INFINITY; nu];
    let mut multi = Vec::new();
    for i in 0..nc {
        match support(i).as_slice() {
            [] => {
                if bounds[i] < 0.0 {
                    return None;
                }
            }
            [j] => {
                let (g, j) = (rows[(i, *j)], *j);
                if g < 0.0 {
                    lower[j] = lower[j].max(bounds[i] / g);
                } else {
                    upper[j] = upper[j].min(bounds[i] / g);
                }
            }
            _ => multi.push(i),
        }
    }
    let first = *multi.first()?;
    let norm = |i: usize| (0..nu).map(|j| rows[(i, j)].powi(2)).sum::<f64>().sqrt();
    let weight: Vec<f64> = (0..nu)
        .map(|j| rows[(first, j)].abs() / norm(first))
        .collect();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()));
    let reflected: Vec<bool> = (0..nu)
        .map(|j| multi.iter().any(|&i| rows[(i, j)] * rows[(first, j)] < 0.0))
        .collect();
    let r: Vec<usize> = (0..nu).filter(|&j| reflected[j]).collect();
    if multi.len() != 1 << r.len() {
        return None;
    }
    let mut seen = vec![false; multi.len()];
    let mut nb = Vec::new(); // bounds of the normalized rows, with their signs
    for &i in &multi {
        let n = norm(i);
        let mut pattern = 0usize;
        for j in 0..nu {
            let g = rows[(i, j)] / n;
            if !close(g.abs(), weight[j]) {
                return None;
            }
            if !reflected[j] && g < 0.0 {
                return None; // a linear input must enter with a positive sign
            }
        }
        for (bit, &j) in r.iter().enumerate() {
            if rows[(i, j)] < 0.0 {
                pattern |= 1 << bit;
            }
        }
        if std::mem::replace(&mut seen[pattern], true) {
            return None;
        }
        nb.push((pattern, bounds[i] / n));
    }
    // b_i = c + sum_{j in R} s_ij a_j m_j (sign patterns are orthogonal)
    let count = multi.len() as f64;
    let c = nb.iter().map(|(_, b)| b).sum::<f64>() / count;
    let sign = |pattern: usize, bit: usize| if pattern >> bit & 1 == 1 { -1.0 } else { 1.0 };
    let mut centre = vec![0.0; nu];
    for (bit, &j) in r.iter().enumerate() {
        centre[j] = nb.iter().map(|(p, b)| sign(*p, bit) * b).sum::<f64>() / (count * weight[j]);
    }
    for (p, b) in &nb {
        let model: f64 = c + r
            .iter()
            .enumerate()
            .map(|(bit, &j)| sign(*p, bit) * weight[j] * centre[j])
            .sum::<f64>();
        if !close(model, *b) {
            return None;
        }
    }
    // linear inputs in the row need finite lower bounds
    let mut low = vec![0.0; nu];
    for j in 0..nu {
        if !reflected[j] {
            if !lower[j].is_finite() {
                return None;
            }
            low[j] = lower[j] + 0.0; // no -0 in the tables
        }
    }
    let slack = c - (0..nu).map(|j| weight[j] * low[j]).sum::<f64>();
    if slack.is_nan() || slack < 0.0 {
        return None;
    }
    // the other bounds must be implied by the coupled row
    for j in 0..nu {
        let reach = if weight[j] > 0.0 {
            slack / weight[j]
        } else {
            f64::INFINITY
        };
        let (lo, hi) = if reflected[j] {
            (centre[j] - reach, centre[j] + reach)
        } else {
            (low[j], low[j] + reach)
        };
        let tol = 1e-9 * (1.0 + lo.abs().max(hi.abs()));
        if hi > upper[j] + tol || (reflected[j] && lo < lower[j] - tol) {
            return None;
        }
    }
    let pieces = (1u32..1 << nu)
        .filter_map(|mask| {
            let inside = |j: usize| mask >> j & 1 == 1;
            let w2: f64 = (0..nu)
                .filter(|&j| inside(j))
                .map(|j| weight[j].powi(2))
                .sum();
            (w2 > 0.0).then(|| {
                let k: f64 = (0..nu)
                    .filter(|&j| !inside(j))
                    .map(|j| weight[j] * low[j])
                    .sum::<f64>()
                    - c;
                (mask, k, 1.0 / w2)
            })
        })
        .collect();
    let coupled = Coupled {
        reflected,
        centre,
        lower: low,
        weight,
        pieces,
    };
    check_coupled(&coupled, rows, bounds).then_some(coupled)
}

/// The closed form against the exact active-set projection at sampled
/// points of many scales (`f64`).
fn check_coupled(c: &Coupled, rows: &Mat<f64>, bounds: &[f64]) -> bool {
    macro_rules! with_dims {
        ($($nu:literal),*) => {
            match c.weight.len() {
                $($nu => check_dims::<$nu>(c, rows, bounds),)*
                _ => false,
            }
        };
    }
    with_dims!(1, 2, 3, 4)
}

fn check_dims<const NU: usize>(c: &Coupled, rows: &Mat<f64>, bounds: &[f64]) -> bool {
    // the exact projection with the rows padded to 8 when they fit (half
    // the work of 16 per sample; RoboFly has 6)
    let nc = rows.nrows();
    if nc <= CHECK_ROWS_FEW {
        check_padded::<NU, CHECK_ROWS_FEW>(c, rows, bounds)
    } else if nc <= CHECK_ROWS {
        check_padded::<NU, CHECK_ROWS>(c, rows, bounds)
    } else {
        false
    }
}

fn check_padded<const NU: usize, const NC: usize>(
    c: &Coupled,
    rows: &Mat<f64>,
    bounds: &[f64],
) -> bool {
    use gainsched_runtime::{CoupledBox, ProjectionOutcome};
    let pieces = c.pieces_in::<f64>();
    let fast = CoupledBox::<f64, NU> {
        reflected: core::array::from_fn(|j| c.reflected[j]),
        centre: core::array::from_fn(|j| c.centre[j]),
        lower: core::array::from_fn(|j| c.lower[j]),
        weight: core::array::from_fn(|j| c.weight[j]),
        pieces: &pieces,
    };
    // the exact active-set projection onto `{v : rows v <= bounds}`, the
    // rows padded as `0 v <= 1` (which no finite point violates)
    let exact: InputConstraints<f64, NU, NC> = padded_rows(rows, bounds);
    let mut rng = SplitMix::new(0x636f_7570_6c65_6421);
    let scale = bounds.iter().fold(1.0f64, |m, b| m.max(b.abs()));
    for n in 0..4000 {
        let size = scale * [0.1, 1.0, 3.0, 30.0, 1e3][n % 5];
        let v: [f64; NU] = core::array::from_fn(|_| size * rng.symmetric());
        let (mut a, mut b) = ([0.0; NU], [0.0; NU]);
        fast.project(&v, &mut a);
        let ok = (0..rows.nrows()).all(|i| {
            let g: f64 = (0..NU).map(|j| rows[(i, j)] * a[j]).sum();
            g <= bounds[i] + 1e-9 * (1.0 + size)
        });
        let outcome = exact.project(&v, &[0.0; NU], &mut b).outcome;
        if !ok || outcome == ProjectionOutcome::Failed {
            return false;
        }
        let err = (0..NU).fold(0.0f64, |m, j| m.max((a[j] - b[j]).abs()));
        if err > 1e-8 * (1.0 + size) {
            return false;
        }
    }
    true
}

/// Most rows the closed-form check of [`recognize_coupled`] verifies
/// against (the coupled row of four inputs, three reflected, is 8 rows,
/// plus 8 bounds).
pub const CHECK_ROWS: usize = 16;

/// Up to this many rows the check pads to this size instead of
/// [`CHECK_ROWS`].
const CHECK_ROWS_FEW: usize = 8;

/// `g u <= h` in `T`, its rows padded to `NC` with `0 u <= 1`: no finite
/// point violates such a row, so the runtime's projections never pick one
/// and do the same operations on the real rows as with their exact count
/// (the MPC's host runner relies on it). Rows past `NC` are dropped: callers check the
/// count first.
pub fn padded_rows<T: FromF64, const NU: usize, const NC: usize>(
    g: &Mat<f64>,
    h: &[f64],
) -> InputConstraints<T, NU, NC> {
    let mut out = InputConstraints {
        g: [[T::ZERO; NU]; NC],
        h: [T::ONE; NC],
    };
    for (i, (row, hi)) in out
        .g
        .iter_mut()
        .zip(out.h.iter_mut())
        .enumerate()
        .take(h.len())
    {
        for (j, gij) in row.iter_mut().enumerate() {
            *gij = T::from_f64(g[(i, j)]);
        }
        *hi = T::from_f64(h[i]);
    }
    out
}
