//! `gainsched mpc` as a user runs it on the shipped envelope spec: the three
//! answers side by side, the JSON field names of the issue, the QP export,
//! and one-line errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn gainsched(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gainsched"))
        .args(args)
        .output()
        .expect("run gainsched")
}

fn envelope() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../schedules/robofly-envelope.toml")
        .display()
        .to_string()
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = gainsched(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn vec_of(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

fn one_line_failure(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(out.stdout.is_empty());
    assert_eq!(stderr.lines().count(), 1, "not one line: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

#[test]
fn small_state_gives_three_equal_answers() {
    let spec = envelope();
    let v = json(&["mpc", &spec, "--x0", "0.01,0,0,0,0,0,0,0,0,0", "--json"]);
    let (c, a, l) = (
        vec_of(&v["clarabel"]["u0"]),
        vec_of(&v["admm"]["u0"]),
        vec_of(&v["lqr"]["u0"]),
    );
    assert_eq!(v["clarabel"]["status"], "solved");
    assert_eq!(v["clarabel"]["C"].as_array().unwrap().len(), 7);
    assert_eq!(v["admm"]["C"].as_array().unwrap().len(), 7);
    assert!(v["admm"]["iterations"].as_u64().unwrap() >= 1);
    assert_eq!(v["lqr"]["within_limits"], true);
    assert!(max_diff(&c, &l) <= 1e-8 * 130.0, "{c:?} vs {l:?}");
    assert!(max_diff(&a, &l) <= 1e-4 * 130.0, "{a:?} vs {l:?}");
}

#[test]
fn large_step_saturates_and_both_solvers_keep_the_limits() {
    let spec = envelope();
    // 1 m low, sinking at 2 m/s, rolled 0.3 rad (inside the 30 deg tilt
    // limit): the LQR asks for more than the 250 V polytope allows
    let v = json(&["mpc", &spec, "--x0", "0,0,-1,0,0,-2,0.3,0,0,0", "--json"]);
    assert_eq!(v["lqr"]["within_limits"], false, "{v}");
    let tol = v["admm"]["tolerance"].as_f64().unwrap();
    let (c, a) = (vec_of(&v["clarabel"]["u0"]), vec_of(&v["admm"]["u0"]));
    assert!(max_diff(&c, &a) <= tol, "{c:?} vs {a:?}");
    for u in [&c, &a] {
        // A + |dA| + |Vo| <= 250 and A >= 0, up to f32 rounding
        assert!(u[0] + u[1].abs() + u[2].abs() <= 250.0 + 3e-3, "{u:?}");
        assert!(u[0] >= -1e-3, "{u:?}");
    }
    assert!(v["admm"]["status"].as_str().unwrap().contains("LIMITED"));
}

#[test]
fn text_report_shows_the_three_solutions() {
    let out = gainsched(&["mpc", &envelope(), "--x0", "0,0,0.02,0,0,0,0,0,0,0"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for word in ["clarabel", "admm", "lqr", "corrections", "rho ="] {
        assert!(text.contains(word), "{word} missing from\n{text}");
    }
}

#[test]
fn export_writes_instances_with_both_solutions() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_mpc");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("qp.json");
    let out = gainsched(&[
        "mpc",
        &envelope(),
        "--export-qp",
        file.to_str().unwrap(),
        "--samples",
        "7",
        "--blocks",
        "8,16,32",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(v["format"], "gainsched-mpc-qp/3");
    // the one-tick plant: 10 states, 3 inputs
    for (key, rows, cols) in [
        ("A_d", 10, 10),
        ("B_d", 10, 3),
        ("Q", 10, 10),
        ("R", 3, 3),
        ("P", 10, 10),
    ] {
        let m = v["plant"][key].as_array().unwrap();
        assert_eq!(m.len(), rows, "plant.{key}");
        assert!(
            m.iter().all(|r| r.as_array().unwrap().len() == cols),
            "plant.{key}"
        );
    }
    assert_eq!(v["blocks"], serde_json::json!([8, 16, 32]));
    assert_eq!(v["H"].as_array().unwrap().len(), 9);
    // 8 tilt rows and 6 actuator rows per block
    assert_eq!(v["A"].as_array().unwrap().len(), 42);
    assert_eq!(v["soft"].as_array().unwrap().len(), 24);
    let inst = v["instances"].as_array().unwrap();
    assert_eq!(inst.len(), 7);
    for i in inst {
        assert_eq!(vec_of(&i["b"]).len(), 42);
        assert_eq!(vec_of(&i["clarabel"]["c"]).len(), 9);
        assert_eq!(i["admm"]["plan"].as_array().unwrap().len(), 3);
        assert_eq!(vec_of(&i["admm"]["u0"]).len(), 3);
    }
}

#[test]
fn bad_arguments_are_one_line_errors() {
    let spec = envelope();
    let e = one_line_failure(&gainsched(&["mpc", &spec, "--x0", "1,2,3"]));
    assert!(e.contains("3 values but the model has 10 states"), "{e}");
    let e = one_line_failure(&gainsched(&["mpc", &spec, "--x0", "0,0,0,0,0,0,0,x,0,0"]));
    assert!(e.contains("'x' (state theta) is not a number"), "{e}");
    let e = one_line_failure(&gainsched(&[
        "mpc",
        &spec,
        "--x0",
        "0,0,0,0,0,0,0,0,0,0",
        "--horizon",
        "0",
    ]));
    assert!(e.contains("--horizon"), "{e}");
    let hover = spec.replace("robofly-envelope.toml", "robofly-hover.toml");
    let e = one_line_failure(&gainsched(&["mpc", &hover, "--x0", "0,0,0,0,0,0,0,0,0,0"]));
    assert!(e.contains("no [mpc] section"), "{e}");
}
