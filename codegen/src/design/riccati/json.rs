//! A Riccati solution as JSON (`gainsched lqr --json`), and the time
//! constants of its closed loop.

use super::RiccatiSolution;
use crate::design::TimeDomain;
use faer::MatRef;
use serde_json::{json, Map, Value};

/// A matrix as a JSON array of rows.
fn rows(m: MatRef<'_, f64>) -> Value {
    json!(crate::linalg::dense::to_rows(m))
}

impl RiccatiSolution {
    /// The solution as a JSON object: `kind` (the time domain it was solved
    /// in), `K` and `P` (arrays of rows), `closed_loop_eigenvalues`
    /// (`[re, im]` pairs), `residual`, `stability_margin`, `iterations` and
    /// `refinements`. Callers add their own keys to the map.
    pub fn to_json(&self, kind: TimeDomain) -> Map<String, Value> {
        let mut o = Map::new();
        o.insert("kind".into(), json!(kind));
        o.insert("K".into(), rows(self.k.as_ref()));
        o.insert("P".into(), rows(self.p.as_ref()));
        o.insert(
            "closed_loop_eigenvalues".into(),
            json!(self
                .closed_loop_eigenvalues
                .iter()
                .map(|e| [e.0, e.1])
                .collect::<Vec<_>>()),
        );
        o.insert("residual".into(), json!(self.residual));
        o.insert("stability_margin".into(), json!(self.stability_margin));
        o.insert("iterations".into(), json!(self.iterations));
        o.insert("refinements".into(), json!(self.refinements));
        o
    }

    /// The time constant of each closed-loop mode, s: `-1/Re(l)` in
    /// continuous time, `-T/ln|l|` in discrete time with `T = 1/rate` (`rate`
    /// in Hz; 1 when not given). Slowest first, modes of equal time constant
    /// (complex pairs) once.
    pub fn time_constants(&self, kind: TimeDomain, rate: Option<f64>) -> Vec<f64> {
        let mut t: Vec<f64> = self
            .closed_loop_eigenvalues
            .iter()
            .map(|&(re, im)| match kind {
                TimeDomain::Continuous => -1.0 / re,
                TimeDomain::Discrete => -1.0 / (rate.unwrap_or(1.0) * re.hypot(im).ln()),
            })
            .collect();
        t.sort_by(|a, b| b.total_cmp(a));
        t.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * a.abs());
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    fn solution(eig: &[(f64, f64)]) -> RiccatiSolution {
        RiccatiSolution {
            p: Mat::identity(2, 2),
            k: Mat::from_fn(1, 2, |_, j| j as f64),
            residual: 1e-15,
            closed_loop_eigenvalues: eig.to_vec(),
            stability_margin: -0.5,
            iterations: 3,
            refinements: 0,
        }
    }

    #[test]
    fn time_constants_are_slowest_first_and_pairs_count_once() {
        let s = solution(&[(-2.0, 1.0), (-0.5, 0.0), (-2.0, -1.0)]);
        assert_eq!(s.time_constants(TimeDomain::Continuous, None), [2.0, 0.5]);
        let d = solution(&[(0.5, 0.0)]);
        let t = d.time_constants(TimeDomain::Discrete, Some(100.0));
        assert!((t[0] - 0.01 / 2f64.ln()).abs() < 1e-15, "{t:?}");
    }

    #[test]
    fn json_has_the_solution_and_its_certificate() {
        let o = solution(&[(-1.0, 0.0)]).to_json(TimeDomain::Continuous);
        assert_eq!(
            Value::Object(o).to_string(),
            r#"{"K":[[0.0,1.0]],"P":[[1.0,0.0],[0.0,1.0]],"closed_loop_eigenvalues":[[-1.0,0.0]],"iterations":3,"kind":"continuous","refinements":0,"residual":1e-15,"stability_margin":-0.5}"#
        );
    }
}
