//! The closed loop flown through the runtime (`f32`, the firmware's code)
//! against the linear prediction of the design.
//!
//! Reference: near hover the nonlinear plant under the paper's single gain
//! (`schedules/robofly-hover-si.toml`, CARE design, Q and R read in SI) run at 1 kHz must follow
//! `x_{k+1} = (A_d - B_d K) x_k`, with `(A_d, B_d)` the zero-order hold of
//! the hover linearization, up to second-order terms in the deviation and
//! the `f32` rounding of the runtime. Order of magnitude of the latter: half
//! an `f32` ulp of the ~129 V amplitude is 7.6e-6 V, i.e. 1.3e-6 m/s^2 of
//! vertical acceleration (0.1758 m/s^2/V, MODEL.md), a few micrometres when
//! held for 2 s. The test allows 2e-5 m (measured: 5.5e-6 m).

use gainsched_codegen::linearize::zoh;
use gainsched_codegen::sim::plant::{controller_state, idx};
use gainsched_codegen::sim::scenario::{ControllerKind, Scenario};
use gainsched_codegen::sim::Simulation;
use gainsched_codegen::spec::Spec;
use std::path::Path;

#[test]
fn hover_from_5_cm_follows_the_linear_closed_loop() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/robofly-hover-si.toml");
    let spec = Spec::read(&path).unwrap();
    let sim = Simulation::new(spec, Some(1000.0)).unwrap();
    let scenario = Scenario::parse(
        Path::new("offset.toml"),
        "name = \"offset\"\nduration = 2.0\nstep = 1e-4\n\
         [start]\nposition = [0.03, -0.02, 0.05]\n[reference]\nkind = \"hold\"\n",
    )
    .unwrap();
    let flight = sim
        .fly(&scenario, ControllerKind::HoverLqr, &mut |_| {})
        .unwrap();
    let run = &flight.records;
    assert_eq!(run.len(), 2000);
    let grid = &sim.generated.grid;
    let hz = 1000.0;
    let mut x0 = [0.0; 12];
    x0[idx::X] = 0.03;
    x0[idx::Y] = -0.02;
    x0[idx::Z] = 0.05;

    let node = &grid.nodes[0];
    let (a, b) = zoh(node.a.as_ref(), node.b.as_ref(), hz).unwrap();
    let (a, b, k) = (&a, &b, &node.lqr.k);
    let mut sigma = controller_state(&x0, &[0.0; 3]).to_vec();
    let mut worst: f64 = 0.0;
    for s in run {
        let sim = controller_state(&s.x, &[0.0; 3]);
        for i in 0..10 {
            worst = worst.max((sim[i] - sigma[i]).abs());
        }
        assert!(s.status.is_ok(), "{:?} at t = {}", s.status, s.t);
        let du: Vec<f64> = (0..3)
            .map(|i| -(0..10).map(|j| k[(i, j)] * sigma[j]).sum::<f64>())
            .collect();
        sigma = (0..10)
            .map(|i| {
                (0..10).map(|j| a[(i, j)] * sigma[j]).sum::<f64>()
                    + (0..3).map(|j| b[(i, j)] * du[j]).sum::<f64>()
            })
            .collect();
    }
    eprintln!("worst deviation from the linear closed loop over 2 s: {worst:.3e}");
    assert!(worst <= 2e-5, "{worst:.3e}");
    // the paper's weights read in SI: after 2 s the height error has barely
    // moved (the ~12 s position loop of MODEL.md), which the simulator shows
    let z_end = run.last().unwrap().x[idx::Z];
    assert!(z_end > 0.02 && z_end < 0.05, "{z_end}");
}
