//! Models, exact Jacobians and trim: checked against central finite
//! differences and against closed-form operating points derived from the
//! equations in `shared/MODEL.md`.

use gainsched_codegen::model::{
    derivative, jacobians, Drag, Dynamics, Linear, Robofly, RoboflyParams,
};
use gainsched_codegen::trim::{trim, TrimError, TrimSpec};
use std::collections::BTreeMap;

/// SplitMix64: a deterministic generator for test points.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// Central differences with a step relative to each variable's magnitude.
fn fd_jacobian<M: Dynamics>(model: &M, x: &[f64], u: &[f64]) -> Vec<Vec<f64>> {
    let (n, m) = (model.nx(), model.nu());
    let mut cols = Vec::new();
    for j in 0..n + m {
        let (mut xp, mut up, mut xm, mut um) = (x.to_vec(), u.to_vec(), x.to_vec(), u.to_vec());
        let v = if j < n { x[j] } else { u[j - n] };
        let h = 1e-5 * v.abs().max(1.0);
        if j < n {
            xp[j] += h;
            xm[j] -= h;
        } else {
            up[j - n] += h;
            um[j - n] -= h;
        }
        let fp = derivative(model, &xp, &up);
        let fm = derivative(model, &xm, &um);
        cols.push(
            fp.iter()
                .zip(&fm)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect::<Vec<_>>(),
        );
    }
    cols
}

/// Worst row-relative disagreement between the dual-number and the
/// finite-difference Jacobian: `max_i max_j |J_ij - FD_ij| / max_j |J_ij|`.
fn jacobian_disagreement<M: Dynamics>(model: &M, x: &[f64], u: &[f64]) -> f64 {
    let (a, b) = jacobians(model, x, u);
    let fd = fd_jacobian(model, x, u);
    let n = model.nx();
    let mut worst = 0.0f64;
    for i in 0..n {
        let exact: Vec<f64> = (0..n + model.nu())
            .map(|j| if j < n { a[(i, j)] } else { b[(i, j - n)] })
            .collect();
        let scale = exact.iter().fold(0.0f64, |s, v| s.max(v.abs())).max(1e-12);
        for (j, e) in exact.iter().enumerate() {
            worst = worst.max((e - fd[j][i]).abs() / scale);
        }
    }
    worst
}

fn random_point(rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
    let ranges = [
        (-0.1, 0.1),
        (-0.1, 0.1),
        (-0.1, 0.1),
        (-1.0, 1.0),
        (-1.0, 1.0),
        (-1.0, 1.0),
        (-0.6, 0.6),
        (-0.6, 0.6),
        (-5.0, 5.0),
        (-5.0, 5.0),
    ];
    let x = ranges.iter().map(|&(lo, hi)| rng.uniform(lo, hi)).collect();
    let u = vec![
        rng.uniform(80.0, 200.0),
        rng.uniform(-50.0, 50.0),
        rng.uniform(-50.0, 50.0),
    ];
    (x, u)
}

#[test]
fn robofly_jacobians_match_central_differences() {
    let mut rng = Rng(7);
    let with_drag = Robofly::new(RoboflyParams {
        yaw_rate: 2.0,
        drag: Some(Drag {
            b_w: 2e-4,
            r_w: 9e-3,
        }),
        ..RoboflyParams::default()
    });
    let plain = Robofly::default();
    let mut worst = 0.0f64;
    for _ in 0..50 {
        let (x, u) = random_point(&mut rng);
        worst = worst.max(jacobian_disagreement(&plain, &x, &u));
        worst = worst.max(jacobian_disagreement(&with_drag, &x, &u));
    }
    eprintln!("worst row-relative Jacobian disagreement: {worst:.3e}");
    assert!(worst < 1e-6, "worst row-relative disagreement {worst:.3e}");
}

#[test]
fn linear_model_jacobians_are_its_matrices() {
    let a = gainsched_codegen::linalg::dense::from_rows(&[&[0.0, 1.0], &[-2.0, -0.5]]);
    let b = gainsched_codegen::linalg::dense::from_rows(&[&[0.0], &[3.0]]);
    let model = Linear::new(a.clone(), b.clone(), None).unwrap();
    let (ja, jb) = jacobians(&model, &[0.3, -1.0], &[2.0]);
    assert_eq!(ja, a);
    assert_eq!(jb, b);
    assert_eq!(model.state_names(), ["x0", "x1"]);
}

#[test]
fn robofly_hover_input_gains_match_model_md() {
    // MODEL.md: dw'/dA = 0.17581 m/s^2/V, dp'/d(dA) = 153.85, dq'/dVo = 37.037 rad/s^2/V.
    let model = Robofly::default();
    let (_, b) = jacobians(&model, &[0.0; 10], &[129.19, 0.0, 0.0]);
    assert!((b[(5, 0)] - 0.17581).abs() < 5e-6);
    assert!((b[(8, 1)] - 153.85).abs() < 5e-3);
    assert!((b[(9, 2)] - 37.037).abs() < 5e-4);
}

#[test]
fn hover_trim_gives_paper_amplitude() {
    let model = Robofly::default();
    let tp = trim(&model, &Robofly::hover_trim_spec(), "hover", None).unwrap();
    // closed form: A0 = ((m + m_M) g - Gamma_0) / k_A = 129.19 V (MODEL.md)
    let closed = (186e-6 * 9.81 + 0.0024) / 3.27e-5;
    assert!((tp.u[0] - 129.19).abs() < 5e-3, "A0 = {}", tp.u[0]);
    assert!((tp.u[0] - closed).abs() < 1e-9 * closed);
    assert_eq!(&tp.u[1..], &[0.0, 0.0]);
    assert!(tp.remaining.is_empty(), "{:?}", tp.remaining);
    assert!(tp.target_residual <= 1e-12);
}

#[test]
fn tilt_without_drag_reports_steady_acceleration() {
    let model = Robofly::default();
    let mut spec = Robofly::hover_trim_spec();
    spec.values.insert("theta".into(), 0.2);
    let tp = trim(&model, &spec, "theta=0.2", None).unwrap();
    // thrust balances the vertical body component: A = (M g cos(theta) - Gamma_0) / k_A
    let want_a = (186e-6 * 9.81 * 0.2f64.cos() + 0.0024) / 3.27e-5;
    assert!((tp.u[0] - want_a).abs() < 1e-9 * want_a);
    // and u' = g sin(theta) cannot vanish: it is reported, not hidden
    assert_eq!(tp.remaining.len(), 1, "{:?}", tp.remaining);
    assert_eq!(tp.remaining[0].0, "u");
    assert!((tp.remaining[0].1 - 9.81 * 0.2f64.sin()).abs() < 1e-12);
}

#[test]
fn forward_flight_with_drag_matches_closed_form() {
    let (b_w, r_w, speed) = (2e-4, 9e-3, 0.3);
    let model = Robofly::new(RoboflyParams {
        drag: Some(Drag { b_w, r_w }),
        ..RoboflyParams::default()
    });
    let mut values = BTreeMap::new();
    values.insert("u".to_string(), speed);
    values.insert("A".to_string(), 120.0);
    let spec = TrimSpec::new(values, &["theta", "A", "dA", "Vo"], &["u", "w", "p", "q"]);
    let tp = trim(&model, &spec, "u=0.3", None).unwrap();
    // u' = 0: g sin(theta) = b_w u / M; w' = 0: Gamma = M g cos(theta);
    // q' = 0: k_p Vo = r_w b_w u (drag torque r_w e_z x f_d); dA = 0.
    let mtot = 186e-6;
    let theta = (b_w * speed / (mtot * 9.81)).asin();
    let amp = (mtot * 9.81 * theta.cos() + 0.0024) / 3.27e-5;
    let vo = r_w * b_w * speed / 0.11e-6;
    assert!(
        (tp.x[7] - theta).abs() < 1e-12,
        "theta {} vs {theta}",
        tp.x[7]
    );
    assert!((tp.u[0] - amp).abs() < 1e-9 * amp);
    assert!(tp.u[1].abs() < 1e-9);
    assert!((tp.u[2] - vo).abs() < 1e-9 * vo.abs());
    // the moving reference shows up as position drift, reported by name
    let names: Vec<&str> = tp.remaining.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(names, ["dx", "dz"]);
}

#[test]
fn warm_start_from_the_solution_converges_at_once() {
    let model = Robofly::default();
    let spec = Robofly::hover_trim_spec();
    let cold = trim(&model, &spec, "hover", None).unwrap();
    let warm = trim(&model, &spec, "hover", Some(&cold.free_values)).unwrap();
    assert!(warm.iterations < cold.iterations);
    assert_eq!(warm.u, cold.u);
}

#[test]
fn impossible_trim_names_point_variables_and_residual() {
    let model = Robofly::default();
    let mut values = BTreeMap::new();
    values.insert("theta".to_string(), 0.3);
    values.insert("A".to_string(), 120.0);
    // only A is free, but u' = g sin(theta) does not depend on it
    let spec = TrimSpec::new(values, &["A"], &["u", "w"]);
    let err = trim(&model, &spec, "u=0, theta=0.3", None).unwrap_err();
    match &err {
        TrimError::NoConvergence { residual, .. } => {
            assert!((residual - 9.81 * 0.3f64.sin()).abs() < 1e-9)
        }
        other => panic!("wrong error {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("trim at u=0, theta=0.3"), "{msg}");
    assert!(msg.contains("solving for [A]"), "{msg}");
    assert!(msg.contains("2.899e0"), "{msg}");
}

#[test]
fn unknown_names_are_rejected_with_the_valid_ones() {
    let model = Robofly::default();
    let spec = TrimSpec::new(BTreeMap::new(), &["thrust"], &["w"]);
    let msg = trim(&model, &spec, "hover", None).unwrap_err().to_string();
    assert!(msg.contains("unknown variable 'thrust'"), "{msg}");
    assert!(
        msg.contains("dx, dy, dz, u, v, w, phi, theta, p, q, A, dA, Vo"),
        "{msg}"
    );
}

#[test]
fn vertical_acceleration_output_is_the_world_z_acceleration_with_exact_derivatives() {
    use gainsched_codegen::model::{extended_derivative, extended_jacobian_columns};
    // Reference: the 12-state simulator plant, whose world position is a
    // state: Z'' = d/dt (Z') along the flow, by central differences of Z'
    // over a tiny RK4 step (h = 1e-6 s: error ~1e-9 m/s^2)
    use gainsched_codegen::sim::plant::{idx, Plant};
    let model = Robofly::default();
    assert_eq!(model.output_names(), ["vertical_acceleration"]);
    let plant = Plant::new(model.params);
    let mut rng = Rng(11);
    for _ in 0..20 {
        let sigma: Vec<f64> = [0.0, 0.0, 0.0, 0.3, 0.3, 0.3, 0.5, 0.5, 3.0, 3.0]
            .iter()
            .map(|s| rng.uniform(-s, *s))
            .collect();
        let u = [
            rng.uniform(100.0, 160.0),
            rng.uniform(-5.0, 5.0),
            rng.uniform(-5.0, 5.0),
        ];
        let f = extended_derivative(&model, &sigma, &u);
        let mut x = [0.0; 12];
        x[idx::PHI] = sigma[6];
        x[idx::THETA] = sigma[7];
        x[idx::U] = sigma[3];
        x[idx::V] = sigma[4];
        x[idx::W] = sigma[5];
        x[idx::P] = sigma[8];
        x[idx::Q] = sigma[9];
        let h = 1e-6;
        let zdot = |x: &[f64; 12]| plant.derivative(x, &u, &[0.0; 3])[idx::Z];
        let fwd = plant.rk4(&x, &u, &[0.0; 3], h);
        // backwards: integrate with -h
        let bwd = plant.rk4(&x, &u, &[0.0; 3], -h);
        let want = (zdot(&fwd) - zdot(&bwd)) / (2.0 * h);
        assert!(
            (f[10] - want).abs() < 1e-6 * (1.0 + want.abs()),
            "{} vs {want}",
            f[10]
        );
        // exact Jacobian row of the output against central differences
        let vars: Vec<usize> = (0..13).collect();
        let j = extended_jacobian_columns(&model, &sigma, &u, &vars);
        for (c, &v) in vars.iter().enumerate() {
            let step = 1e-6
                * (1.0
                    + if v < 10 {
                        sigma[v].abs()
                    } else {
                        u[v - 10].abs()
                    });
            let (mut xp, mut xm, mut up, mut um) = (sigma.clone(), sigma.clone(), u, u);
            if v < 10 {
                xp[v] += step;
                xm[v] -= step;
            } else {
                up[v - 10] += step;
                um[v - 10] -= step;
            }
            let fd = (extended_derivative(&model, &xp, &up)[10]
                - extended_derivative(&model, &xm, &um)[10])
                / (2.0 * step);
            assert!(
                (j[(10, c)] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                "column {v}: {} vs {fd}",
                j[(10, c)]
            );
        }
    }
}

#[test]
fn level_accelerating_trim_at_a_tilt_matches_closed_form() {
    // targets: world vertical acceleration, p', q' at theta = 0.3 rad:
    // Gamma cos(theta) = M g, A = (M g / cos(theta) - Gamma_0) / k_A, and
    // the body accelerations u' = g sin(theta), w' = g sin^2 / cos remain
    let model = Robofly::default();
    let mut values = BTreeMap::new();
    values.insert("theta".to_string(), 0.3);
    values.insert("A".to_string(), 120.0);
    let spec = TrimSpec::new(
        values,
        &["A", "dA", "Vo"],
        &["vertical_acceleration", "p", "q"],
    );
    let tp = trim(&model, &spec, "theta=0.3", None).unwrap();
    let want = (186e-6 * 9.81 / 0.3f64.cos() + 0.0024) / 3.27e-5;
    assert!(
        (tp.u[0] - want).abs() < 1e-9 * want,
        "{} vs {want}",
        tp.u[0]
    );
    assert_eq!(tp.xdot.len(), 10);
    let g = 9.81;
    assert!((tp.xdot[3] - g * 0.3f64.sin()).abs() < 1e-10);
    assert!((tp.xdot[5] - g * 0.3f64.sin().powi(2) / 0.3f64.cos()).abs() < 1e-10);
    let names: Vec<&str> = tp.remaining.iter().map(|(s, _)| s.as_str()).collect();
    assert!(names.contains(&"u") && names.contains(&"w"), "{names:?}");
}
