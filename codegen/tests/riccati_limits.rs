//! The doubling-step limit: a solve that needs more steps than allowed is a
//! typed `NoConvergence` error whose message says how far it got.

use gainsched_codegen::design::lqr::design_at;
use gainsched_codegen::design::riccati::{solve_with, RiccatiError, RiccatiProblem, SolveOptions};
use gainsched_codegen::design::TimeDomain;
use gainsched_codegen::model::Robofly;

#[test]
fn too_few_doubling_steps_is_no_convergence() {
    let (q, r) = (Robofly::paper_q(), Robofly::paper_r());
    let d = design_at(
        &Robofly::default(),
        &Robofly::hover_trim_spec(),
        "hover",
        &q,
        &r,
        None,
    )
    .expect("hover design");
    // the RoboFly CARE needs ~15 steps (slow 12 s position mode); allow 3
    let problem = RiccatiProblem {
        domain: TimeDomain::Continuous,
        a: d.a.as_ref(),
        b: d.b.as_ref(),
        q: q.as_ref(),
        r: r.as_ref(),
        s: None,
    };
    let err = solve_with(
        &problem,
        &SolveOptions {
            max_doubling_steps: 3,
        },
    )
    .unwrap_err();
    assert!(
        matches!(err, RiccatiError::NoConvergence { iterations: 3, change } if change > 1e-13),
        "{err:?}"
    );
    let msg = err.to_string();
    assert!(
        msg.starts_with("no convergence: structure-preserving doubling stopped after 3 steps"),
        "{msg}"
    );
    // and with the default limit the same problem converges
    assert!(solve_with(&problem, &SolveOptions::default()).is_ok());
}
