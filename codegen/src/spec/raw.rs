//! The spec as written (serde schema). Values that later checks may reject
//! keep their byte span so that errors point at them.

use crate::model::RoboflyParams;
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

pub(crate) type Rows = Spanned<Vec<Vec<f64>>>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSpec {
    pub name: Spanned<String>,
    #[serde(default)]
    #[allow(dead_code)] // documentation for humans; not emitted
    pub description: Option<String>,
    pub rate: Spanned<toml::Value>,
    pub model: RawModel,
    pub weights: RawWeights,
    pub axes: Spanned<Vec<RawAxis>>,
    #[serde(default)]
    pub trim: Option<RawTrim>,
    #[serde(default)]
    pub constraints: Option<RawConstraints>,
    #[serde(default)]
    pub output: Option<RawOutput>,
    #[serde(default)]
    pub mpc: Option<Spanned<RawMpc>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawModel {
    pub kind: Spanned<String>,
    #[serde(default)]
    pub params: Option<Spanned<RoboflyParams>>,
    #[serde(default, rename = "A")]
    pub a: Option<Rows>,
    #[serde(default, rename = "B")]
    pub b: Option<Rows>,
    #[serde(default)]
    pub points: Option<Spanned<Vec<RawPoint>>>,
    #[serde(default)]
    pub states: Option<Spanned<Vec<String>>>,
    #[serde(default)]
    pub inputs: Option<Spanned<Vec<String>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPoint {
    #[serde(rename = "A")]
    pub a: Rows,
    #[serde(rename = "B")]
    pub b: Rows,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawWeights {
    pub state_units: Spanned<toml::Value>,
    pub input_units: Spanned<toml::Value>,
    #[serde(rename = "Q")]
    pub q: Spanned<toml::Value>,
    #[serde(rename = "R")]
    pub r: Spanned<toml::Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawAxis {
    pub variable: Spanned<String>,
    pub breakpoints: Spanned<Vec<f64>>,
    #[serde(default)]
    pub unit: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTrim {
    pub free: Spanned<Vec<String>>,
    pub targets: Spanned<Vec<String>>,
    #[serde(default)]
    pub initial: Option<Spanned<BTreeMap<String, f64>>>,
    #[serde(default)]
    pub tolerance: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawConstraints {
    #[serde(default, rename = "box")]
    pub bounds: Option<Spanned<BTreeMap<String, Spanned<[f64; 2]>>>>,
    #[serde(default)]
    pub linear: Option<Vec<RawLinear>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawLinear {
    #[serde(rename = "G")]
    pub g: Rows,
    pub h: Spanned<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawOutput {
    #[serde(default)]
    pub precision: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMpc {
    #[serde(default)]
    pub horizon: Option<Spanned<i64>>,
    #[serde(default)]
    pub blocks: Option<Spanned<Vec<i64>>>,
    #[serde(default)]
    pub every: Option<Spanned<i64>>,
    #[serde(default)]
    pub state_limits: Option<Spanned<RawStateLimits>>,
    #[serde(default)]
    pub point: Option<Spanned<BTreeMap<String, Spanned<f64>>>>,
    #[serde(default, rename = "Q")]
    pub q: Option<Spanned<toml::Value>>,
    #[serde(default, rename = "R")]
    pub r: Option<Spanned<toml::Value>>,
    #[serde(default)]
    pub admm: Option<RawAdmm>,
    #[serde(default)]
    pub schedule: Option<Spanned<RawMpcSchedule>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMpcSchedule {
    #[serde(default)]
    pub nodes: Option<Spanned<BTreeMap<String, Spanned<Vec<f64>>>>>,
    #[serde(default)]
    pub tolerance: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawAdmm {
    #[serde(default)]
    pub rho: Option<Spanned<toml::Value>>,
    #[serde(default)]
    pub iterations: Option<Spanned<toml::Value>>,
    #[serde(default)]
    pub alpha: Option<Spanned<f64>>,
    #[serde(default)]
    pub sigma: Option<Spanned<f64>>,
    #[serde(default)]
    pub state_tolerance: Option<Spanned<f64>>,
    #[serde(default)]
    pub tolerance: Option<Spanned<f64>>,
    #[serde(default)]
    pub samples: Option<Spanned<i64>>,
    #[serde(default)]
    pub max_iterations: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawStateLimits {
    #[serde(default)]
    pub units: Option<Spanned<BTreeMap<String, Spanned<String>>>>,
    #[serde(default, rename = "box")]
    pub bounds: Option<Spanned<BTreeMap<String, Spanned<[f64; 2]>>>>,
    #[serde(default)]
    pub linear: Option<Vec<RawStateLinear>>,
    #[serde(default)]
    pub hard: Option<Spanned<bool>>,
    #[serde(default)]
    pub penalty: Option<Spanned<toml::Value>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawStateLinear {
    pub states: Spanned<Vec<String>>,
    #[serde(rename = "G")]
    pub g: Rows,
    pub h: Spanned<Vec<f64>>,
}
