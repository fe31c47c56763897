//! The MPC's QP in the corrections of a pre-stabilized loop, held over move
//! blocks, with limits on the predicted inputs and states.
//!
//! # Prediction
//! In deviations from the operating point, the control tick's model is
//! `x+ = A x + B du`. The loop runs the LQR of the same weights plus a
//! correction, `du = c - K x`, and the MPC chooses the corrections, one per
//! block: `c_t = c_j` for the `m_j` ticks of block `j`, which starts at tick
//! `s_j` (the sum of the earlier blocks' lengths) and ends at `e_j = s_j +
//! m_j`. The closed loop `A_K = A - B K` carries a block's state to the next:
//!
//! ```text
//! x_(e_j) = A_K^(m_j) x_(s_j) + (I + A_K + ... + A_K^(m_j - 1)) B c_j.
//! ```
//!
//! # Cost
//! With `P` the DARE solution of `(A, B, Q, R)` and `K` its gain, every input
//! sequence satisfies `x'Qx + du'R du + x+'P x+ = x'Px + (du + Kx)' W (du +
//! Kx)`, `W = R + B'PB` (completing the square with the DARE). Summed over
//! the `T = e_(N-1)` ticks of the horizon, with the terminal cost `x_T' P
//! x_T`,
//!
//! ```text
//! sum_(t<T) (x_t'Q x_t + du_t'R du_t) + x_T'P x_T = x_0'P x_0 + sum_j m_j c_j' W c_j.
//! ```
//!
//! So the QP is `minimize 1/2 c'Hc` with `H = 2 blkdiag(m_j W)` and no
//! linear term: without an active limit its solution is `c = 0` and the
//! first input is exactly the LQR's, `u_trim - K dx0`, whatever the blocks
//! (the LQR the MPC reduces to is the design's own, at the control rate).
//! Blocking restricts only how the MPC may depart from the LQR; the LQR
//! keeps acting at every tick inside a block, so that long blocks late in
//! the horizon cost no stability (a held raw input would: the attitude is
//! open-loop unstable).
//!
//! # Limits
//! At the start `s_j` of every block, the input `u_trim + du_(s_j)`, `du =
//! -K x + c_j`, must satisfy the actuator limits `G u <= h` (hard rows:
//! they are always satisfiable, block by block, since `c_j` can cancel the
//! feedback). At the end `e_j` of every block, the state `x_ref + x_(e_j)`
//! must satisfy the state limits `G_x x <= h_x` (soft by default). Inside a
//! block, the limits are not checked: the first block is the one applied,
//! and later ones are checked again, block by block, as the horizon
//! recedes. Every limited quantity (the states some row involves and the
//! inputs) is a "signal", affine in `c` and `dx0`:
//!
//! ```text
//! y_j = S_j c + T_j dx0,   y_j = [x_(e_j) at the limited states; du_(s_j)].
//! ```
//!
//! The rows of block `j` are the stage polytopes applied to `y_j`.

use super::MpcError;
use crate::linalg::dense;
use crate::spec::StateLimits;
use faer::Mat;

/// The QP of the blocked, pre-stabilized MPC (see the module docs). Rows are
/// block-major: block `j`'s state rows, then its input rows.
#[derive(Debug, Clone)]
pub struct BlockedQp {
    /// States.
    pub nx: usize,
    /// Inputs.
    pub nu: usize,
    /// Control ticks per block.
    pub blocks: Vec<usize>,
    /// The LQR gain `K` (`nu x nx`) of the pre-stabilized loop.
    pub k: Mat<f64>,
    /// `W = R + B'PB` (`nu x nu`).
    pub w: Mat<f64>,
    /// `H = 2 blkdiag(m_j W)`, `N nu x N nu`.
    pub h: Mat<f64>,
    /// The states some state row involves, in state order.
    pub limited: Vec<usize>,
    /// `S`: signals per unit of `c`, `N (ns + nu) x N nu`.
    pub signal_c: Mat<f64>,
    /// `T`: signals per unit of `dx0`, `N (ns + nu) x nx`.
    pub signal_x: Mat<f64>,
    /// State rows over the limited states, each scaled to unit Euclidean
    /// norm (SI), `rs x ns`.
    pub state_g: Mat<f64>,
    /// Their bounds (absolute, scaled alike), `rs`.
    pub state_h: Vec<f64>,
    /// Their descriptions (spec text and line).
    pub state_labels: Vec<String>,
    /// Their slack at the trim state, `state_h - state_g x_trim` (`>= 0`).
    pub state_slack: Vec<f64>,
    /// The actuator rows `G`, `ru x nu`.
    pub input_g: Mat<f64>,
    /// `h - G u_trim` (`>= 0`), `ru`.
    pub input_b: Vec<f64>,
    /// `true` when the state rows are hard.
    pub hard: bool,
    /// The exact penalty per unit of violation of a (normalized) state row;
    /// meaningless when `hard`.
    pub penalty: f64,
}

/// What a row limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// A state row (soft unless the spec says hard).
    State,
    /// An actuator row (always hard).
    Input,
}

impl BlockedQp {
    /// Blocks `N`.
    pub fn horizon(&self) -> usize {
        self.blocks.len()
    }
    /// Decision variables `N nu`.
    pub fn nv(&self) -> usize {
        self.horizon() * self.nu
    }
    /// Limited states `ns`.
    pub fn ns(&self) -> usize {
        self.limited.len()
    }
    /// Signals per block `ns + nu`.
    pub fn ny(&self) -> usize {
        self.ns() + self.nu
    }
    /// Rows per block.
    pub fn rows_per_block(&self) -> usize {
        self.state_h.len() + self.input_b.len()
    }
    /// All rows `N (rs + ru)`.
    pub fn nr(&self) -> usize {
        self.horizon() * self.rows_per_block()
    }
    /// Ticks covered by the horizon.
    pub fn ticks(&self) -> usize {
        self.blocks.iter().sum()
    }

    /// The kind of row `r`.
    pub fn kind(&self, r: usize) -> RowKind {
        if r % self.rows_per_block() < self.state_h.len() {
            RowKind::State
        } else {
            RowKind::Input
        }
    }

    /// `true` when row `r` is soft.
    pub fn soft(&self, r: usize) -> bool {
        !self.hard && self.kind(r) == RowKind::State
    }

    /// The rows as a dense `A c + E dx0 <= b(x_ref)`: `(A, E)`,
    /// `nr x nv` and `nr x nx`.
    pub fn rows(&self) -> (Mat<f64>, Mat<f64>) {
        let (ns, ny, rpb) = (self.ns(), self.ny(), self.rows_per_block());
        let rs = self.state_h.len();
        let row = |r: usize, sig: &Mat<f64>, col: usize| -> f64 {
            let (j, i) = (r / rpb, r % rpb);
            if i < rs {
                (0..ns)
                    .map(|s| self.state_g[(i, s)] * sig[(j * ny + s, col)])
                    .sum()
            } else {
                (0..self.nu)
                    .map(|a| self.input_g[(i - rs, a)] * sig[(j * ny + ns + a, col)])
                    .sum()
            }
        };
        let a = Mat::from_fn(self.nr(), self.nv(), |r, c| row(r, &self.signal_c, c));
        let e = Mat::from_fn(self.nr(), self.nx, |r, c| row(r, &self.signal_x, c));
        (a, e)
    }

    /// The bounds with the reference at the trim: the slack of every row
    /// at the operating point (`>= 0`).
    pub fn bounds_at_trim(&self) -> Vec<f64> {
        (0..self.horizon())
            .flat_map(|_| self.state_slack.iter().chain(&self.input_b).copied())
            .collect()
    }

    /// The bounds `b(x_ref)` of [`BlockedQp::rows`] (absolute reference
    /// state `x_ref`).
    pub fn bounds(&self, x_ref: &[f64]) -> Vec<f64> {
        let state: Vec<f64> = (0..self.state_h.len())
            .map(|i| {
                self.state_h[i]
                    - self
                        .limited
                        .iter()
                        .enumerate()
                        .map(|(s, &x)| self.state_g[(i, s)] * x_ref[x])
                        .sum::<f64>()
            })
            .collect();
        (0..self.horizon())
            .flat_map(|_| state.iter().chain(&self.input_b).copied())
            .collect()
    }
}

/// What the blocked QP is built from.
#[derive(Debug, Clone, Copy)]
pub struct BlockedData<'a> {
    /// The control tick's `A_d`.
    pub a: &'a Mat<f64>,
    /// The control tick's `B_d`.
    pub b: &'a Mat<f64>,
    /// `R`.
    pub r: &'a Mat<f64>,
    /// The DARE solution `P` for `(A_d, B_d, Q, R)`.
    pub p: &'a Mat<f64>,
    /// Its gain `K`.
    pub k: &'a Mat<f64>,
    /// Ticks per block.
    pub blocks: &'a [usize],
    /// Actuator rows `G u <= h`.
    pub g: &'a Mat<f64>,
    /// Their bounds.
    pub h: &'a [f64],
    /// Trim input.
    pub u_trim: &'a [f64],
    /// Trim state (the state limits must hold there).
    pub x_trim: &'a [f64],
    /// State limits, if any.
    pub state_limits: Option<&'a StateLimits>,
    /// The penalty of soft state rows.
    pub penalty: f64,
}

/// Builds the blocked QP. Fails with a typed error when a dimension is
/// wrong, a value is not finite, the trim input violates an actuator row or
/// the trim state a state row, or the matrices overflow over the horizon.
pub fn blocked(d: &BlockedData<'_>) -> Result<BlockedQp, MpcError> {
    let (nx, nu) = (d.a.nrows(), d.b.ncols());
    let n = d.blocks.len();
    if n == 0 || d.blocks.contains(&0) {
        return Err(MpcError::Horizon);
    }
    for (name, m, rows, cols) in [
        ("A_d", d.a, nx, nx),
        ("B_d", d.b, nx, nu),
        ("R", d.r, nu, nu),
        ("P", d.p, nx, nx),
        ("K", d.k, nu, nx),
        ("G", d.g, d.h.len(), nu),
    ] {
        if (m.nrows(), m.ncols()) != (rows, cols) {
            return Err(MpcError::Shape {
                matrix: name,
                expected: (rows, cols),
                got: (m.nrows(), m.ncols()),
            });
        }
        if !dense::all_finite(m.as_ref()) {
            return Err(MpcError::NonFinite { matrix: name });
        }
    }
    if d.u_trim.len() != nu || d.x_trim.len() != nx {
        return Err(MpcError::Shape {
            matrix: "trim",
            expected: (nx, nu),
            got: (d.x_trim.len(), d.u_trim.len()),
        });
    }
    // Actuator rows around the trim.
    let input_b: Vec<f64> = (0..d.h.len())
        .map(|i| d.h[i] - (0..nu).map(|j| d.g[(i, j)] * d.u_trim[j]).sum::<f64>())
        .collect();
    if let Some(i) = (0..d.h.len()).find(|&i| input_b[i] < -1e-9 * (1.0 + d.h[i].abs())) {
        return Err(MpcError::TrimInfeasible { row: i });
    }
    let input_b: Vec<f64> = input_b.into_iter().map(|s| s.max(0.0)).collect();

    // State rows over the limited states, normalized.
    let (limited, state_g, state_h, state_labels, hard) = match d.state_limits {
        None => (Vec::new(), Mat::zeros(0, 0), Vec::new(), Vec::new(), false),
        Some(l) => {
            if l.g.ncols() != nx {
                return Err(MpcError::Shape {
                    matrix: "G_x",
                    expected: (l.rows(), nx),
                    got: (l.g.nrows(), l.g.ncols()),
                });
            }
            let limited = l.involved();
            let mut g = Mat::zeros(l.rows(), limited.len());
            let mut h = vec![0.0; l.rows()];
            for i in 0..l.rows() {
                let norm = (0..nx).map(|j| l.g[(i, j)].powi(2)).sum::<f64>().sqrt();
                let at: f64 = (0..nx).map(|j| l.g[(i, j)] * d.x_trim[j]).sum();
                if at > l.h[i] + 1e-9 * (1.0 + l.h[i].abs()) {
                    return Err(MpcError::TrimExcluded {
                        row: l.labels[i].clone(),
                    });
                }
                for (s, &j) in limited.iter().enumerate() {
                    g[(i, s)] = l.g[(i, j)] / norm;
                }
                h[i] = l.h[i] / norm;
            }
            (limited, g, h, l.labels.clone(), l.hard)
        }
    };

    let state_slack: Vec<f64> = (0..state_h.len())
        .map(|i| {
            let at: f64 = limited
                .iter()
                .enumerate()
                .map(|(s, &j)| state_g[(i, s)] * d.x_trim[j])
                .sum();
            (state_h[i] - at).max(0.0)
        })
        .collect();

    // Block transitions of the closed loop.
    let a_k = {
        let bk = dense::mul(d.b.as_ref(), d.k.as_ref());
        dense::axpy(d.a.as_ref(), -1.0, bk.as_ref())
    };
    let (ns, nv) = (limited.len(), n * nu);
    let ny = ns + nu;
    let mut signal_c = Mat::<f64>::zeros(n * ny, nv);
    let mut signal_x = Mat::<f64>::zeros(n * ny, nx);
    // The state at the current block's start: x = X_c c + X_x dx0.
    let mut x_c = Mat::<f64>::zeros(nx, nv);
    let mut x_x = Mat::<f64>::identity(nx, nx);
    for (j, &m) in d.blocks.iter().enumerate() {
        // du at the block's start: -K x + c_j.
        let kc = dense::mul(d.k.as_ref(), x_c.as_ref());
        let kx = dense::mul(d.k.as_ref(), x_x.as_ref());
        for a in 0..nu {
            let r = j * ny + ns + a;
            for c in 0..nv {
                signal_c[(r, c)] = -kc[(a, c)];
            }
            signal_c[(r, j * nu + a)] += 1.0;
            for c in 0..nx {
                signal_x[(r, c)] = -kx[(a, c)];
            }
        }
        // Over the block: A_K^m and (sum_t A_K^t) B.
        let mut power = Mat::<f64>::identity(nx, nx);
        let mut sum = Mat::<f64>::zeros(nx, nx);
        for _ in 0..m {
            sum = dense::axpy(sum.as_ref(), 1.0, power.as_ref());
            power = dense::mul(a_k.as_ref(), power.as_ref());
        }
        let sum_b = dense::mul(sum.as_ref(), d.b.as_ref());
        x_c = dense::mul(power.as_ref(), x_c.as_ref());
        for i in 0..nx {
            for a in 0..nu {
                x_c[(i, j * nu + a)] += sum_b[(i, a)];
            }
        }
        x_x = dense::mul(power.as_ref(), x_x.as_ref());
        if !(dense::all_finite(x_c.as_ref()) && dense::all_finite(x_x.as_ref())) {
            return Err(MpcError::NonFinite {
                matrix: "the prediction over the horizon",
            });
        }
        for (s, &i) in limited.iter().enumerate() {
            let r = j * ny + s;
            for c in 0..nv {
                signal_c[(r, c)] = x_c[(i, c)];
            }
            for c in 0..nx {
                signal_x[(r, c)] = x_x[(i, c)];
            }
        }
    }

    let bpb = dense::mul_tn(
        d.b.as_ref(),
        dense::mul(d.p.as_ref(), d.b.as_ref()).as_ref(),
    );
    let w = dense::symmetrize(Mat::from_fn(nu, nu, |i, j| d.r[(i, j)] + bpb[(i, j)]).as_ref());
    let h = Mat::from_fn(nv, nv, |r, c| {
        let (j, a) = (r / nu, r % nu);
        if c / nu == j {
            2.0 * d.blocks[j] as f64 * w[(a, c % nu)]
        } else {
            0.0
        }
    });
    Ok(BlockedQp {
        nx,
        nu,
        blocks: d.blocks.to_vec(),
        k: d.k.clone(),
        w,
        h,
        limited,
        signal_c,
        signal_x,
        state_g,
        state_h,
        state_labels,
        state_slack,
        input_g: d.g.clone(),
        input_b,
        hard,
        penalty: d.penalty,
    })
}

/// Saturation levels of the samples, cycled: the LQR's own predicted
/// trajectory (`c = 0`) uses this fraction of the nearest limit's slack at
/// its worst row (values above 1 violate a limit somewhere in the horizon).
pub const LEVELS: [f64; 16] = [
    0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0, 1.2, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0,
];

/// `count` initial deviations `dx0`: random directions (uniform per state,
/// scaled by `1/sqrt(P_ii)` so that every state carries comparable cost),
/// each scaled so that the LQR's predicted trajectory reaches one of the
/// [`LEVELS`] of the slack of its worst row (actuator or state, at the
/// trim), keeping those whose own state satisfies the state limits.
/// Deterministic for a seed.
pub fn sample_states(qp: &BlockedQp, p: &Mat<f64>, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = crate::rng::SplitMix::new(seed);
    let scale: Vec<f64> = (0..qp.nx)
        .map(|i| {
            let pii = p[(i, i)];
            if pii > 0.0 {
                1.0 / pii.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let (_, e) = qp.rows();
    // slack of every row at the trim (state rows: x_ref = trim, dx0 = 0)
    let mut out = Vec::with_capacity(count);
    let mut s = 0usize;
    let slack = qp.bounds_at_trim();
    while out.len() < count {
        let dir: Vec<f64> = scale.iter().map(|sc| sc * rng.symmetric()).collect();
        let mut t: f64 = 0.0;
        for (r, b) in slack.iter().enumerate() {
            let v: f64 = (0..qp.nx).map(|j| e[(r, j)] * dir[j]).sum();
            if *b > 1e-9 {
                t = t.max(v / b);
            }
        }
        if !(t.is_finite() && t > 1e-12) {
            continue;
        }
        let level = LEVELS[s % LEVELS.len()];
        let dx: Vec<f64> = dir.iter().map(|d| d * level / t).collect();
        // the state itself inside the state limits: the robot flies inside
        // the region the limits describe (a state outside is a recovery
        // that no plan avoids, not a test of the solver)
        let inside = (0..qp.state_h.len()).all(|i| {
            let v: f64 = qp
                .limited
                .iter()
                .enumerate()
                .map(|(k, &j)| qp.state_g[(i, k)] * dx[j])
                .sum();
            v <= qp.state_slack[i]
        });
        if !inside {
            continue;
        }
        s += 1;
        out.push(dx);
    }
    out
}
