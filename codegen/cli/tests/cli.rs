//! `gainsched lqr` as a user runs it: reports, JSON, and one-line errors with
//! a non-zero exit for every kind of bad input.

use std::path::PathBuf;
use std::process::{Command, Output};

fn gainsched(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gainsched"))
        .args(args)
        .output()
        .expect("run gainsched")
}

/// A scratch file under the target directory, unique per test.
fn scratch(name: &str, text: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `lqr FILE` and returns the single stderr line; asserts exit code 1,
/// empty stdout, exactly one line, no panic.
fn lqr_error(name: &str, text: &str) -> String {
    let path = scratch(name, text);
    let out = gainsched(&["lqr", path.to_str().unwrap()]);
    one_line_failure(&out)
}

fn one_line_failure(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(
        out.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(stderr.lines().count(), 1, "not one line: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.starts_with("gainsched: error: "), "{stderr}");
    stderr
}

const DOUBLE_INTEGRATOR: &str = r#"kind = "continuous"
A = [[0.0, 1.0], [0.0, 0.0]]
B = [[0.0], [1.0]]
Q = [[1.0, 0.0], [0.0, 2.0]]
R = [[1.0]]
"#;

#[test]
fn file_problem_solves_and_prints_json() {
    let path = scratch("di.toml", DOUBLE_INTEGRATOR);
    let out = gainsched(&["lqr", path.to_str().unwrap(), "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // CAREX 1.1 closed form: P = [[2, 1], [1, 2]], K = B'P = [1, 2]
    let p = &v["P"];
    for (i, row) in [[2.0, 1.0], [1.0, 2.0]].iter().enumerate() {
        for (j, want) in row.iter().enumerate() {
            assert!((p[i][j].as_f64().unwrap() - want).abs() < 1e-12);
        }
    }
    assert!((v["K"][0][1].as_f64().unwrap() - 2.0).abs() < 1e-12);
    assert!(v["residual"].as_f64().unwrap() <= 1e-12);
    assert_eq!(v["closed_loop_eigenvalues"].as_array().unwrap().len(), 2);
}

#[test]
fn json_problem_file_is_accepted() {
    let path = scratch(
        "scalar.json",
        r#"{"kind": "discrete", "A": [[1.2]], "B": [[1.0]], "Q": [[1.0]], "R": [[1.0]]}"#,
    );
    let out = gainsched(&["lqr", path.to_str().unwrap(), "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // scalar DARE p = a^2 p - a^2 p^2/(1 + p) + 1  =>  p^2 - a^2 p - 1 = 0 (r = b = q = 1)
    let a2: f64 = 1.44;
    let p = (a2 + (a2 * a2 + 4.0).sqrt()) / 2.0;
    assert!((v["P"][0][0].as_f64().unwrap() - p).abs() < 1e-12 * p);
}

#[test]
fn robofly_json_has_the_paper_design() {
    let out = gainsched(&["lqr", "--model", "robofly", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let k = v["K"].as_array().unwrap();
    assert_eq!(k.len(), 3);
    assert!(k.iter().all(|r| r.as_array().unwrap().len() == 10));
    assert!((v["u_trim"][0].as_f64().unwrap() - 129.19).abs() < 5e-3);
    assert!(v["residual"].as_f64().unwrap() <= 1e-10);
    assert!(v["stability_margin"].as_f64().unwrap() < 0.0);
    for key in ["A", "B", "x_trim", "P", "Q", "R", "closed_loop_eigenvalues"] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let out = gainsched(&["lqr", "--model", "robofly", "--rate", "1000", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["kind"], "discrete");
    assert!(v["stability_margin"].as_f64().unwrap() < 1.0);
    assert!(v.get("A_d").is_some() && v.get("B_d").is_some());
}

#[test]
fn robofly_report_names_states_and_time_constants() {
    let out = gainsched(&["lqr", "--model", "robofly"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("A = 129.19"), "{text}");
    for name in [
        "dx",
        "theta",
        "Vo",
        "closed-loop time constants",
        "relative residual",
    ] {
        assert!(text.contains(name), "missing {name}: {text}");
    }
}

#[test]
fn missing_file() {
    let out = gainsched(&["lqr", "/nonexistent/problem.toml"]);
    let e = one_line_failure(&out);
    assert!(e.contains("/nonexistent/problem.toml: cannot read"), "{e}");
}

#[test]
fn toml_syntax_error_has_line_and_column() {
    let e = lqr_error(
        "syntax.toml",
        "kind = \"continuous\"\nA = [[0.0, 1.0], [0.0 0.0]]\n",
    );
    assert!(e.contains("syntax.toml:2:"), "{e}");
}

#[test]
fn json_syntax_error_has_line_and_column() {
    let e = lqr_error(
        "syntax.json",
        "{\n  \"kind\": \"continuous\",\n  \"A\": [[1.0,]]\n}",
    );
    assert!(e.contains("syntax.json:3:"), "{e}");
}

#[test]
fn unknown_key_is_rejected() {
    let e = lqr_error("unknown.toml", &format!("{DOUBLE_INTEGRATOR}N = [[1.0]]\n"));
    assert!(e.contains("unknown field `N`"), "{e}");
    assert!(e.contains("unknown.toml:6:"), "{e}");
}

#[test]
fn missing_matrix_is_named() {
    let e = lqr_error(
        "missing.toml",
        "kind = \"continuous\"\nA = [[1.0]]\nB = [[1.0]]\nQ = [[1.0]]\n",
    );
    assert!(e.contains("missing field `R`"), "{e}");
}

#[test]
fn bad_kind_is_rejected() {
    let e = lqr_error(
        "kind.toml",
        &DOUBLE_INTEGRATOR.replace("continuous", "sampled"),
    );
    assert!(e.contains("kind.toml:1:"), "{e}");
    assert!(e.contains("continuous") && e.contains("discrete"), "{e}");
}

#[test]
fn ragged_matrix_is_rejected() {
    let e = lqr_error(
        "ragged.toml",
        &DOUBLE_INTEGRATOR.replace("[[0.0, 1.0], [0.0, 0.0]]", "[[0.0, 1.0], [0.0]]"),
    );
    assert!(
        e.contains("matrix A: row 2 has 1 entries but row 1 has 2"),
        "{e}"
    );
}

#[test]
fn wrong_shape_is_rejected() {
    let e = lqr_error(
        "shape.toml",
        &DOUBLE_INTEGRATOR.replace("B = [[0.0], [1.0]]", "B = [[0.0], [1.0], [2.0]]"),
    );
    assert!(e.contains("B is 3x1 but must be 2x1"), "{e}");
}

#[test]
fn non_finite_entry_is_rejected() {
    let e = lqr_error("nan.toml", &DOUBLE_INTEGRATOR.replace("[[1.0]]", "[[nan]]"));
    assert!(e.contains("R[0][0] is not finite"), "{e}");
}

#[test]
fn indefinite_r_is_rejected() {
    let e = lqr_error(
        "r.toml",
        &DOUBLE_INTEGRATOR.replace("R = [[1.0]]", "R = [[-1.0]]"),
    );
    assert!(e.contains("R is not positive definite"), "{e}");
}

#[test]
fn indefinite_q_is_rejected() {
    let e = lqr_error(
        "q.toml",
        &DOUBLE_INTEGRATOR.replace("[0.0, 2.0]]", "[0.0, -2.0]]"),
    );
    assert!(e.contains("Q is not positive semidefinite"), "{e}");
}

#[test]
fn unstabilizable_is_rejected() {
    let e = lqr_error(
        "unstab.toml",
        "kind = \"continuous\"\nA = [[1.0, 0.0], [0.0, -1.0]]\nB = [[0.0], [1.0]]\nQ = [[1.0, 0.0], [0.0, 1.0]]\nR = [[1.0]]\n",
    );
    assert!(e.contains("(A, B) is not stabilizable"), "{e}");
}

#[test]
fn undetectable_boundary_mode_is_rejected() {
    // an undamped oscillator that Q does not see
    let e = lqr_error(
        "undet.toml",
        "kind = \"continuous\"\nA = [[0.0, 1.0], [-1.0, 0.0]]\nB = [[0.0], [1.0]]\nQ = [[0.0, 0.0], [0.0, 0.0]]\nR = [[1.0]]\n",
    );
    assert!(e.contains("(A, Q) is not detectable"), "{e}");
}

#[test]
fn unknown_extension_is_rejected() {
    let e = lqr_error("problem.txt", DOUBLE_INTEGRATOR);
    assert!(e.contains("unknown format"), "{e}");
}

#[test]
fn bad_rate_is_rejected() {
    for rate in ["--rate=0", "--rate=-5", "--rate=inf", "--rate=NaN"] {
        let e = one_line_failure(&gainsched(&["lqr", "--model", "robofly", rate]));
        assert!(
            e.contains("controller rate must be a positive finite number"),
            "{e}"
        );
    }
}

fn schedules(name: &str) -> String {
    format!("{}/../../schedules/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn generate_writes_module_json_and_report() {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gen-ok");
    let _ = std::fs::remove_dir_all(&out);
    let json = out.join("points.json");
    let o = gainsched(&[
        "generate",
        &schedules("robofly-hover.toml"),
        "--out",
        out.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = String::from_utf8(o.stdout).unwrap();
    for key in [
        "1 grid nodes",
        "worst closed-loop eigenvalue",
        // f32: axis 1 + K 30 + x_trim 10 + u_trim 3 + limits 6 x 4 = 68
        // numbers, plus the closed-form projection's 7 pieces x 2 and
        // 3 x 3 per-input numbers = 23: 91 x 4 bytes
        "tables: 364 bytes",
        "wrote ",
    ] {
        assert!(report.contains(key), "missing {key}: {report}");
    }
    let module = std::fs::read_to_string(out.join("robofly_hover.rs")).unwrap();
    assert_eq!(
        module,
        std::fs::read_to_string(schedules("robofly_hover.rs")).unwrap(),
        "CLI output equals the checked-in golden file"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let node = &v["nodes"][0];
    for key in [
        "scheduling_values",
        "x_trim",
        "u_trim",
        "A",
        "B",
        "K",
        "P",
        "closed_loop_eigenvalues",
        "trim_residual",
    ] {
        assert!(node.get(key).is_some(), "missing {key}");
    }
    // --check passes on what was just written and fails on a stale file
    let ok = gainsched(&[
        "generate",
        &schedules("robofly-hover.toml"),
        "--out",
        out.to_str().unwrap(),
        "--check",
    ]);
    assert!(ok.status.success());
    std::fs::write(out.join("robofly_hover.rs"), "// stale\n").unwrap();
    let e = one_line_failure(&gainsched(&[
        "generate",
        &schedules("robofly-hover.toml"),
        "--out",
        out.to_str().unwrap(),
        "--check",
    ]));
    assert!(e.contains("robofly_hover.rs is out of date"), "{e}");
}

#[test]
fn generate_timings_go_to_stderr_and_change_nothing_else() {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gen-timings");
    let _ = std::fs::remove_dir_all(&out);
    let spec = schedules("robofly-hover.toml");
    let dir = out.to_str().unwrap();
    let plain = gainsched(&["generate", &spec, "--out", dir]);
    assert!(plain.status.success());
    assert!(plain.stderr.is_empty(), "no timings unless asked");
    let module = std::fs::read_to_string(out.join("robofly_hover.rs")).unwrap();
    let timed = gainsched(&["generate", &spec, "--out", dir, "--timings"]);
    assert!(timed.status.success());
    assert_eq!(
        timed.stdout, plain.stdout,
        "the report does not carry timings"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("robofly_hover.rs")).unwrap(),
        module
    );
    let err = String::from_utf8(timed.stderr).unwrap();
    let line = err.trim_end();
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    // `timings: read X ms, pipeline X ms, MPC X ms, emission X ms`, each a
    // non-negative number of milliseconds
    let rest = line.strip_prefix("timings: ").expect(line);
    let stages: Vec<(&str, f64)> = rest
        .split(", ")
        .map(|part| {
            let (name, value) = part.split_once(' ').expect(part);
            let ms: f64 = value.strip_suffix(" ms").expect(part).parse().expect(part);
            (name, ms)
        })
        .collect();
    let names: Vec<&str> = stages.iter().map(|s| s.0).collect();
    assert_eq!(names, ["read", "pipeline", "MPC", "emission"]);
    assert!(
        stages.iter().all(|s| s.1 >= 0.0 && s.1.is_finite()),
        "{line}"
    );
}

#[test]
fn generate_bad_spec_is_one_located_line_and_writes_nothing() {
    let spec = scratch(
        "bad-spec.toml",
        &std::fs::read_to_string(schedules("robofly-hover-si.toml"))
            .unwrap()
            .replace("[0.0]", "[1.0, 0.0]"),
    );
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gen-bad");
    let _ = std::fs::remove_dir_all(&out);
    let e = one_line_failure(&gainsched(&[
        "generate",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(
        e.contains("bad-spec.toml:20:15: axis 'u': breakpoints must be strictly increasing"),
        "{e}"
    );
    assert!(!out.exists(), "nothing is written for a bad spec");
}
