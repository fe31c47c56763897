//! Property tests: whatever the inputs (NaN, infinities, huge, subnormal),
//! `control` returns a finite input inside the limits and a coherent status.

use std::sync::OnceLock;

use gainsched_runtime::{lqr_law, Schedule, Status};
use proptest::prelude::*;

use crate::control::robofly_schedule;
use crate::support::{dot, rel_violation, robofly_g};

fn sched32() -> &'static Schedule<f32, 10, 3, 2, 10> {
    static S: OnceLock<Schedule<f32, 10, 3, 2, 10>> = OnceLock::new();
    S.get_or_init(|| robofly_schedule(51, |x| x as f32))
}

fn sched64() -> &'static Schedule<f64, 10, 3, 2, 10> {
    static S: OnceLock<Schedule<f64, 10, 3, 2, 10>> = OnceLock::new();
    S.get_or_init(|| robofly_schedule(52, |x| x))
}

/// Any f32 at all, or a "realistic" value, or a huge one.
fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => -1.0f32..1.0,
        2 => -1e3f32..1e3,
        2 => proptest::num::f32::ANY,
        1 => prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(f32::MAX), Just(-f32::MAX)],
        1 => -1e30f32..1e30,
    ]
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -1.0f64..1.0,
        2 => -1e6f64..1e6,
        2 => proptest::num::f64::ANY,
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::MAX)],
    ]
}

fn check_output(u: &[f64], st: Status) -> Result<(), TestCaseError> {
    let (g, h) = robofly_g();
    let g: Vec<Vec<f64>> = g.iter().map(|r| r.to_vec()).collect();
    prop_assert!(
        u.iter().all(|x| x.is_finite()),
        "non-finite u {u:?} ({st:?})"
    );
    prop_assert!(!st.contains(Status::INVALID_TABLE));
    prop_assert!(
        rel_violation(&g, &h, u) <= 1e-5,
        "u {u:?} violates the limits ({st:?})"
    );
    for (row, hi) in g.iter().zip(&h) {
        prop_assert!(
            dot(row, u) - hi <= 1e-4 * (1.0 + hi.abs()),
            "row {row:?}, u {u:?}"
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn control_f32_is_always_finite_and_feasible(
        s in proptest::array::uniform2(any_f32()),
        x in proptest::array::uniform10(any_f32()),
        x_ref in proptest::array::uniform10(any_f32()),
    ) {
        let sch = sched32();
        let mut u = [0.0f32; 3];
        let st = sch.control(&s, &x, &x_ref, &mut u);
        let u64: Vec<f64> = u.iter().map(|v| f64::from(*v)).collect();
        check_output(&u64, st)?;
        let finite = s.iter().chain(&x).chain(&x_ref).all(|v| v.is_finite());
        prop_assert_eq!(st.intersects(Status::NON_FINITE_SCHEDULE), s.iter().any(|v| !v.is_finite()));
        if !finite {
            prop_assert!(st.contains(Status::FALLBACK));
        }
        if x.iter().chain(&x_ref).any(|v| !v.is_finite()) {
            prop_assert!(st.contains(Status::NON_FINITE_STATE));
        }
        if st.is_ok() && !st.contains(Status::LIMITED) {
            // the unconstrained law, exactly
            let (mut k, mut xt, mut ut) = ([[0.0f32; 10]; 3], [0.0f32; 10], [0.0f32; 3]);
            sch.lookup(&s, &mut k, &mut xt, &mut ut);
            let mut law = [0.0f32; 3];
            prop_assert!(lqr_law(&k, &ut, &x, &x_ref, &mut law));
            prop_assert_eq!(u, law);
        }
    }

    #[test]
    fn control_f64_is_always_finite_and_feasible(
        s in proptest::array::uniform2(any_f64()),
        x in proptest::array::uniform10(any_f64()),
    ) {
        let mut u = [0.0f64; 3];
        let st = sched64().control(&s, &x, &[0.0; 10], &mut u);
        check_output(&u, st)?;
    }
}
