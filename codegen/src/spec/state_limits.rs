//! `[mpc.state_limits]`: limits on the predicted states, `G_x x <= h_x`.
//!
//! ```toml
//! [mpc.state_limits]
//! units = { phi = "deg", theta = "deg", p = "deg/s" }  # default: SI
//! box = { p = [-2000, 2000] }                  # lower < upper, either may be +-inf
//! linear = [{ states = ["phi", "theta"], G = [[1, 0], [0.7071, 0.7071]], h = [30, 30] }]
//! hard = false                                 # default: soft (exact penalty)
//! penalty = "auto"                             # or a weight > 0 (cost per unit
//!                                              # of violation, SI)
//! ```
//!
//! Every row is converted to SI: a row `g' x <= h` written in the units
//! above is `sum_i (g_i / f_i) x_i <= h` with `f_i` the SI value of one unit
//! of state `i`. The rows' lines in the spec are kept in their labels, so
//! that a design error (a limit that excludes the trim) names them.

use super::ctx::Ctx;
use super::line_col;
use super::raw::RawStateLimits;
use super::units::{accepted, si_factor, Quantity};
use super::SpecError;
use super::{box_rows, BoxError};
use faer::Mat;
use toml::Spanned;

/// The state limits, SI, rows over all the model's states.
#[derive(Debug, Clone, PartialEq)]
pub struct StateLimits {
    /// `G_x`, `rows x nx`, SI.
    pub g: Mat<f64>,
    /// `h_x`, SI.
    pub h: Vec<f64>,
    /// One description per row, with its spec line (e.g.
    /// `0.924 phi + 0.383 theta <= 27.7 deg (line 61)`).
    pub labels: Vec<String>,
    /// `true`: hard rows (an infeasible problem is a solver status);
    /// `false` (default): soft rows with an exact penalty.
    pub hard: bool,
    /// The penalty weight (cost per SI unit of violation of a row
    /// normalized to unit norm); `None`: chosen by the generator.
    pub penalty: Option<f64>,
}

impl StateLimits {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.h.len()
    }

    /// Soft box limits `lower <= x_i <= upper` (SI) on the states of
    /// `bounds`, `(state index, lower, upper)`, for a model of `nx` states,
    /// with the automatic penalty: per entry a lower row then an upper row,
    /// an infinite side skipped. Labels read `x3 <= 0.5`. Set `hard` or
    /// `penalty` on the result to change the defaults.
    ///
    /// Fails when an index is `>= nx` or given twice, when a bound is NaN
    /// or `lower >= upper`, or when no side is finite (no row).
    pub fn boxes(nx: usize, bounds: &[(usize, f64, f64)]) -> Result<Self, BoxError> {
        let rows = box_rows(nx, bounds, "x")?;
        if rows.h.is_empty() {
            return Err(BoxError::NoRows);
        }
        Ok(Self {
            g: rows.g,
            h: rows.h,
            labels: rows.labels,
            hard: false,
            penalty: None,
        })
    }

    /// The states any row involves, in state order.
    pub fn involved(&self) -> Vec<usize> {
        (0..self.g.ncols())
            .filter(|&j| (0..self.g.nrows()).any(|i| self.g[(i, j)] != 0.0))
            .collect()
    }
}

fn fmt_num(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

pub(super) fn resolve(
    cx: &Ctx<'_>,
    raw: &Spanned<RawStateLimits>,
    states: &[String],
    state_units: &[String],
) -> Result<StateLimits, SpecError> {
    let l = raw.get_ref();
    let nx = states.len();
    let index = |what: &str, name: &str, span: std::ops::Range<usize>| {
        states.iter().position(|s| s == name).ok_or_else(|| {
            cx.err(
                span,
                format!(
                    "{what}: unknown state '{name}' (states: {})",
                    states.join(", ")
                ),
            )
        })
    };
    let line = |span: &std::ops::Range<usize>| line_col(cx.text, span.start).0;

    // SI per written unit, and the written unit's name, per state.
    let mut factor = vec![1.0; nx];
    let mut unit: Vec<String> = state_units.to_vec();
    if let Some(u) = &l.units {
        for (name, v) in u.get_ref() {
            let i = index("mpc.state_limits.units", name, u.span())?;
            let q = Quantity::of_si_unit(&state_units[i]);
            factor[i] = si_factor(v.get_ref(), q).ok_or_else(|| {
                cx.err(
                    v.span(),
                    format!(
                        "mpc.state_limits.units.{name}: unit '{}' does not fit '{name}' \
                         (accepted: {})",
                        v.get_ref(),
                        accepted(q)
                    ),
                )
            })?;
            unit[i] = v.get_ref().clone();
        }
    }

    let mut g_rows: Vec<Vec<f64>> = Vec::new();
    let mut h = Vec::new();
    let mut labels = Vec::new();
    if let Some(b) = &l.bounds {
        for (name, lim) in b.get_ref() {
            let i = index("mpc.state_limits.box", name, b.span())?;
            let [lo, hi] = *lim.get_ref();
            if lo.is_nan() || hi.is_nan() || lo >= hi {
                return Err(cx.err(
                    lim.span(),
                    format!("mpc.state_limits.box.{name}: need lower < upper, got [{lo}, {hi}]"),
                ));
            }
            let at = line(&lim.span());
            for (sign, bound, op) in [(-1.0, lo, ">="), (1.0, hi, "<=")] {
                if bound.is_finite() {
                    let mut row = vec![0.0; nx];
                    row[i] = sign;
                    g_rows.push(row);
                    // +0.0, never -0.0, for a bound at zero
                    h.push(0.0 + sign * bound * factor[i]);
                    labels.push(format!(
                        "{name} {op} {} {} (line {at})",
                        fmt_num(bound),
                        unit[i]
                    ));
                }
            }
        }
    }
    for (li, lin) in l.linear.iter().flatten().enumerate() {
        let what = format!("mpc.state_limits.linear[{li}]");
        let cols: Vec<usize> = lin
            .states
            .get_ref()
            .iter()
            .map(|n| index(&format!("{what}.states"), n, lin.states.span()))
            .collect::<Result<_, _>>()?;
        if let Some((a, _)) = cols
            .iter()
            .enumerate()
            .find(|(a, c)| cols[..*a].contains(c))
        {
            return Err(cx.err(
                lin.states.span(),
                format!("{what}.states names '{}' twice", lin.states.get_ref()[a]),
            ));
        }
        let g = cx.rows(&format!("{what}.G"), &lin.g, None)?;
        if g.ncols() != cols.len() {
            return Err(cx.err(
                lin.g.span(),
                format!(
                    "{what}.G has {} columns, expected {} (one per name in states)",
                    g.ncols(),
                    cols.len()
                ),
            ));
        }
        let hv = lin.h.get_ref();
        if hv.len() != g.nrows() {
            return Err(cx.err(
                lin.h.span(),
                format!(
                    "{what}.h has {} entries, G has {} rows",
                    hv.len(),
                    g.nrows()
                ),
            ));
        }
        if let Some(v) = hv.iter().find(|v| !v.is_finite()) {
            return Err(cx.err(
                lin.h.span(),
                format!("{what}.h has a non-finite entry ({v})"),
            ));
        }
        let at = line(&lin.g.span());
        // The row's unit: that of its states when they share one.
        let row_unit = {
            let first = &unit[cols[0]];
            if cols.iter().all(|&c| &unit[c] == first) {
                first.clone()
            } else {
                String::new()
            }
        };
        for r in 0..g.nrows() {
            if (0..g.ncols()).all(|c| g[(r, c)] == 0.0) {
                return Err(cx.err(lin.g.span(), format!("{what}.G row {} is zero", r + 1)));
            }
            let mut row = vec![0.0; nx];
            let mut text = String::new();
            for (c, &s) in cols.iter().enumerate() {
                let v = g[(r, c)];
                row[s] = v / factor[s];
                if v != 0.0 {
                    let sign = if v < 0.0 { "-" } else { "+" };
                    text = if text.is_empty() {
                        format!(
                            "{}{} {}",
                            if v < 0.0 { "-" } else { "" },
                            fmt_num(v.abs()),
                            states[s]
                        )
                    } else {
                        format!("{text} {sign} {} {}", fmt_num(v.abs()), states[s])
                    };
                }
            }
            g_rows.push(row);
            h.push(hv[r]);
            labels.push(format!(
                "{text} <= {} {row_unit} (line {at}, row {})",
                fmt_num(hv[r]),
                r + 1
            ));
        }
    }
    if h.is_empty() {
        return Err(cx.err(
            raw.span(),
            "[mpc.state_limits] has no rows: add `box` or `linear`, or remove the section",
        ));
    }
    let hard = l.hard.as_ref().is_some_and(|b| *b.get_ref());
    let penalty = match &l.penalty {
        None => None,
        Some(p) => match p.get_ref() {
            toml::Value::String(s) if s == "auto" => None,
            v => Some(
                v.as_float()
                    .or_else(|| v.as_integer().map(|i| i as f64))
                    .filter(|x| x.is_finite() && *x > 0.0)
                    .ok_or_else(|| {
                        cx.err(
                            p.span(),
                            "mpc.state_limits.penalty: expected \"auto\" or a number > 0",
                        )
                    })?,
            ),
        },
    };
    if hard && penalty.is_some() {
        return Err(cx.err(
            raw.span(),
            "mpc.state_limits: a penalty applies to soft limits only (remove it or hard = true)",
        ));
    }
    Ok(StateLimits {
        g: Mat::from_fn(h.len(), nx, |i, j| g_rows[i][j]),
        h,
        labels,
        hard,
        penalty,
    })
}
