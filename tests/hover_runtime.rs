//! End to end: the host designs the RoboFly hover LQR, the `no_std` runtime
//! applies it in `f32`, and the two agree to single-precision rounding.

use gainsched_codegen::design::lqr::design_at;
use gainsched_codegen::model::Robofly;
use gainsched_e2e::to_f32_rows;
use gainsched_runtime::lqr_law;

#[test]
fn runtime_law_matches_host_law_in_single_precision() {
    let d = design_at(
        &Robofly::default(),
        &Robofly::hover_trim_spec(),
        "hover",
        &Robofly::paper_q(),
        &Robofly::paper_r(),
        Some(1000.0),
    )
    .expect("hover design");
    let k: [[f32; 10]; 3] = to_f32_rows(d.lqr.k.as_ref());
    let u_trim: [f32; 3] = core::array::from_fn(|i| d.trim.u[i] as f32);
    let x_ref = [0.0f32; 10];
    // a few deviations of realistic size: cm, cm/s, degrees, deg/s
    let cases: [[f64; 10]; 3] = [
        [0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-0.02, 0.03, 0.01, 0.1, -0.2, 0.05, 0.1, -0.05, 1.0, -0.5],
        [0.0, 0.0, -0.04, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0],
    ];
    for x in cases {
        let xf: [f32; 10] = core::array::from_fn(|i| x[i] as f32);
        let mut u = [0.0f32; 3];
        assert!(lqr_law(&k, &u_trim, &xf, &x_ref, &mut u));
        for (i, ui) in u.iter().enumerate() {
            let host: f64 = d.trim.u[i] - (0..10).map(|j| d.lqr.k[(i, j)] * x[j]).sum::<f64>();
            // f32 carries ~7 digits of the ~130 V amplitude
            assert!(
                (f64::from(*ui) - host).abs() <= 1e-5 * host.abs().max(1.0),
                "input {i}: runtime {ui} vs host {host}"
            );
        }
    }
    let mut u = [0.0f32; 3];
    let nan = [f32::NAN; 10];
    assert!(!lqr_law(&k, &u_trim, &nan, &x_ref, &mut u));
    assert_eq!(u, u_trim, "a NaN state must give the trim input");
}
