//! The spec's text and file name, for errors located at a key's span, and
//! the readers of values that every section shares.

use super::raw::Rows;
use super::units::{accepted, si_factor, Quantity};
use super::{line_col, SpecError};
use faer::Mat;
use std::ops::Range;
use std::path::Path;
use toml::Spanned;

pub(super) struct Ctx<'a> {
    pub(super) file: &'a Path,
    pub(super) text: &'a str,
}

impl Ctx<'_> {
    pub(super) fn err(&self, span: Range<usize>, message: impl Into<String>) -> SpecError {
        let (line, column) = line_col(self.text, span.start);
        SpecError {
            file: self.file.to_path_buf(),
            line,
            column,
            message: message.into(),
        }
    }

    /// `file:line` of a span, for messages raised after parsing.
    pub(super) fn location(&self, span: Range<usize>) -> String {
        let (line, _) = line_col(self.text, span.start);
        format!("{}:{line}", self.file.display())
    }

    pub(super) fn rows(
        &self,
        what: &str,
        m: &Rows,
        shape: Option<(usize, usize)>,
    ) -> Result<Mat<f64>, SpecError> {
        let rows = m.get_ref();
        let ncols = rows.first().map_or(0, Vec::len);
        if rows.is_empty() || ncols == 0 {
            return Err(self.err(m.span(), format!("{what} is empty")));
        }
        if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != ncols) {
            return Err(self.err(
                m.span(),
                format!(
                    "{what}: row {} has {} entries but row 1 has {ncols}",
                    i + 1,
                    r.len()
                ),
            ));
        }
        if let Some((nr, nc)) = shape {
            if (rows.len(), ncols) != (nr, nc) {
                return Err(self.err(
                    m.span(),
                    format!("{what} is {}x{ncols} but must be {nr}x{nc}", rows.len()),
                ));
            }
        }
        for (i, r) in rows.iter().enumerate() {
            for (j, v) in r.iter().enumerate() {
                if !v.is_finite() {
                    return Err(self.err(m.span(), format!("{what}[{i}][{j}] is not finite ({v})")));
                }
            }
        }
        Ok(Mat::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
    }

    pub(super) fn numbers(
        &self,
        what: &str,
        v: &toml::Value,
        span: Range<usize>,
    ) -> Result<Vec<f64>, SpecError> {
        let arr = v
            .as_array()
            .ok_or_else(|| self.err(span.clone(), format!("{what} must be an array of numbers")))?;
        arr.iter()
            .enumerate()
            .map(|(i, x)| {
                let f = x
                    .as_float()
                    .or_else(|| x.as_integer().map(|i| i as f64))
                    .ok_or_else(|| {
                        self.err(span.clone(), format!("{what}[{i}] is not a number"))
                    })?;
                if f.is_finite() {
                    Ok(f)
                } else {
                    Err(self.err(span.clone(), format!("{what}[{i}] is not finite ({f})")))
                }
            })
            .collect()
    }

    /// Per-variable SI factors from `"si"` or an array of unit names.
    pub(super) fn units(
        &self,
        what: &str,
        v: &Spanned<toml::Value>,
        names: &[String],
        si: &[String],
    ) -> Result<Vec<f64>, SpecError> {
        let span = v.span();
        let list: Vec<String> = match v.get_ref() {
            toml::Value::String(s) if s == "si" => return Ok(vec![1.0; names.len()]),
            toml::Value::Array(a) => a
                .iter()
                .map(|x| x.as_str().map(str::to_string))
                .collect::<Option<_>>()
                .ok_or_else(|| {
                    self.err(
                        span.clone(),
                        format!("{what} must be \"si\" or an array of unit names"),
                    )
                })?,
            _ => {
                return Err(self.err(
                    span,
                    format!("{what} must be \"si\" or an array of unit names"),
                ))
            }
        };
        if list.len() != names.len() {
            return Err(self.err(
                span,
                format!(
                    "{what} has {} entries but the model has {} ({})",
                    list.len(),
                    names.len(),
                    names.join(", ")
                ),
            ));
        }
        list.iter()
            .zip(names.iter().zip(si))
            .map(|(unit, (name, si_unit))| {
                let q = Quantity::of_si_unit(si_unit);
                si_factor(unit, q).ok_or_else(|| {
                    self.err(
                        span.clone(),
                        format!(
                            "{what}: unit '{unit}' does not fit '{name}' (accepted: {})",
                            accepted(q)
                        ),
                    )
                })
            })
            .collect()
    }

    /// A weight: `{ diag = [...] }`, `{ bryson = [...] }` or a full matrix,
    /// converted to SI with the per-variable factors.
    pub(super) fn weight(
        &self,
        what: &str,
        v: &Spanned<toml::Value>,
        factors: &[f64],
    ) -> Result<Mat<f64>, SpecError> {
        let n = factors.len();
        let span = v.span();
        let written: Mat<f64> = match v.get_ref() {
            toml::Value::Table(t) if t.len() == 1 && t.contains_key("diag") => {
                let d = self.numbers(&format!("{what}.diag"), &t["diag"], span.clone())?;
                if d.len() != n {
                    return Err(self.err(
                        span,
                        format!("{what}.diag has {} entries, expected {n}", d.len()),
                    ));
                }
                Mat::from_fn(n, n, |i, j| if i == j { d[i] } else { 0.0 })
            }
            toml::Value::Table(t) if t.len() == 1 && t.contains_key("bryson") => {
                let d = self.numbers(&format!("{what}.bryson"), &t["bryson"], span.clone())?;
                if d.len() != n {
                    return Err(self.err(
                        span,
                        format!("{what}.bryson has {} entries, expected {n}", d.len()),
                    ));
                }
                if let Some(i) = d.iter().position(|x| *x <= 0.0) {
                    return Err(self.err(
                        span,
                        format!("{what}.bryson[{i}] must be a positive maximum deviation"),
                    ));
                }
                Mat::from_fn(n, n, |i, j| if i == j { 1.0 / (d[i] * d[i]) } else { 0.0 })
            }
            toml::Value::Array(rows) => {
                let rows: Option<Vec<Vec<f64>>> = rows
                    .iter()
                    .map(|r| {
                        r.as_array()?
                            .iter()
                            .map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
                            .collect()
                    })
                    .collect();
                let rows = rows.ok_or_else(|| {
                    self.err(
                        span.clone(),
                        format!("{what} must be an array of rows of numbers"),
                    )
                })?;
                self.rows(what, &Spanned::new(span.clone(), rows), Some((n, n)))?
            }
            _ => {
                return Err(self.err(
                    span,
                    format!(
                    "{what} must be {{ diag = [...] }}, {{ bryson = [...] }} or an array of rows"
                ),
                ))
            }
        };
        Ok(Mat::from_fn(n, n, |i, j| {
            written[(i, j)] / (factors[i] * factors[j])
        }))
    }
}
