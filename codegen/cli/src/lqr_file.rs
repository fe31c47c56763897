//! The `gainsched lqr FILE` problem format (TOML or JSON, by extension):
//!
//! ```toml
//! kind = "continuous"          # or "discrete"
//! A = [[0.0, 1.0], [0.0, 0.0]] # arrays of rows
//! B = [[0.0], [1.0]]
//! Q = [[1.0, 0.0], [0.0, 2.0]]
//! R = [[1.0]]
//! # S = [[0.0], [0.0]]         # optional cross weight x'Su
//! ```

use faer::Mat;
use gainsched_codegen::design::TimeDomain;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A parsed problem file.
#[derive(Debug, Clone)]
pub struct LqrFile {
    /// Continuous or discrete.
    pub kind: TimeDomain,
    /// State matrix.
    pub a: Mat<f64>,
    /// Input matrix.
    pub b: Mat<f64>,
    /// State weight.
    pub q: Mat<f64>,
    /// Input weight.
    pub r: Mat<f64>,
    /// Optional cross weight.
    pub s: Option<Mat<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    kind: TimeDomain,
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    #[serde(rename = "B")]
    b: Vec<Vec<f64>>,
    #[serde(rename = "Q")]
    q: Vec<Vec<f64>>,
    #[serde(rename = "R")]
    r: Vec<Vec<f64>>,
    #[serde(rename = "S", default)]
    s: Option<Vec<Vec<f64>>>,
}

/// Why a problem file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LqrFileError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The extension is neither `.toml` nor `.json`.
    #[error("{path}: unknown format (use a .toml or .json file)")]
    Format {
        /// File.
        path: PathBuf,
    },
    /// Syntax or schema error.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// Parser message (one line).
        message: String,
    },
    /// A matrix is not rectangular or is empty.
    #[error("{path}: matrix {matrix}: {message}")]
    Shape {
        /// File.
        path: PathBuf,
        /// Matrix name.
        matrix: &'static str,
        /// What is wrong.
        message: String,
    },
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn to_mat(path: &Path, matrix: &'static str, rows: &[Vec<f64>]) -> Result<Mat<f64>, LqrFileError> {
    let shape = |message: String| LqrFileError::Shape {
        path: path.to_path_buf(),
        matrix,
        message,
    };
    let ncols = rows.first().map_or(0, Vec::len);
    if rows.is_empty() || ncols == 0 {
        return Err(shape("is empty".to_string()));
    }
    if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != ncols) {
        return Err(shape(format!(
            "row {} has {} entries but row 1 has {ncols}",
            i + 1,
            r.len()
        )));
    }
    Ok(Mat::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
}

impl LqrFile {
    /// Parses `text` as the format given by `path`'s extension.
    pub fn parse(path: &Path, text: &str) -> Result<Self, LqrFileError> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        let raw: Raw = match ext {
            "toml" => toml::from_str(text).map_err(|e| {
                let (line, column) = e.span().map_or((1, 1), |s| line_col(text, s.start));
                LqrFileError::Parse {
                    path: path.to_path_buf(),
                    line,
                    column,
                    message: one_line(e.message()),
                }
            })?,
            "json" => serde_json::from_str(text).map_err(|e| LqrFileError::Parse {
                path: path.to_path_buf(),
                line: e.line(),
                column: e.column(),
                message: one_line(e.to_string().split(" at line").next().unwrap_or("")),
            })?,
            _ => {
                return Err(LqrFileError::Format {
                    path: path.to_path_buf(),
                })
            }
        };
        Ok(Self {
            kind: raw.kind,
            a: to_mat(path, "A", &raw.a)?,
            b: to_mat(path, "B", &raw.b)?,
            q: to_mat(path, "Q", &raw.q)?,
            r: to_mat(path, "R", &raw.r)?,
            s: raw.s.as_deref().map(|s| to_mat(path, "S", s)).transpose()?,
        })
    }

    /// Reads and parses a file.
    pub fn read(path: &Path) -> Result<Self, LqrFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| LqrFileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }
}
