//! The description of a trim problem in the model's names: what a model
//! declares about its own operating points ([`super::Robofly::hover_trim_spec`])
//! and what a spec's `[trim]` section resolves to; [`crate::trim`] solves it.

use std::collections::BTreeMap;

/// What to trim: fixed values, free variables and the derivatives that must
/// vanish. Names are the model's state and input names.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrimSpec {
    /// Values of states and inputs. Variables not listed are 0; for a free
    /// variable the value is the initial guess.
    pub values: BTreeMap<String, f64>,
    /// Variables solved for.
    pub free: Vec<String>,
    /// States whose derivative must vanish.
    pub targets: Vec<String>,
    /// Convergence tolerance on `max |f_target|`, in the targets' units per second.
    pub tolerance: f64,
    /// Iteration limit.
    pub max_iterations: usize,
}

impl TrimSpec {
    /// A spec with the default tolerance (1e-9) and iteration limit (100).
    pub fn new(values: BTreeMap<String, f64>, free: &[&str], targets: &[&str]) -> Self {
        Self {
            values,
            free: free.iter().map(|s| s.to_string()).collect(),
            targets: targets.iter().map(|s| s.to_string()).collect(),
            tolerance: 1e-9,
            max_iterations: 100,
        }
    }
}
