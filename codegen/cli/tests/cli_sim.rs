//! `gainsched simulate` and `gainsched report` as a user runs them: the
//! metrics table, the JSON keyed by controller, the files of `--out`, and
//! one-line errors that write nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn gainsched(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gainsched"))
        .args(args)
        .output()
        .expect("run gainsched")
}

fn schedules(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../schedules")
        .join(name)
        .display()
        .to_string()
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("cli-sim")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn failure(o: &Output) -> String {
    assert!(!o.status.success(), "expected a failure");
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    let lines: Vec<&str> = e.lines().filter(|l| !l.starts_with("flying ")).collect();
    assert_eq!(lines.len(), 1, "one line: {e}");
    assert!(
        !e.contains("panicked") && !e.contains("RUST_BACKTRACE"),
        "{e}"
    );
    lines[0].to_string()
}

#[test]
fn simulate_prints_metrics_and_json_keyed_by_controller() {
    let spec = schedules("robofly-envelope.toml");
    let o = gainsched(&[
        "simulate",
        &spec,
        "--scenario",
        "hover",
        "--controller",
        "hover-lqr",
        "--controller",
        "mpc-admm",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    for key in [
        "RMS position error",
        "settled",
        "hover-lqr",
        "mpc-admm",
        "violations sent",
    ] {
        assert!(table.contains(key), "missing {key}: {table}");
    }
    assert!(!table.contains("scheduled-lqr"), "{table}");
    let o = gainsched(&[
        "simulate",
        &spec,
        "--scenario",
        "hover",
        "--json",
        "--controller",
        "scheduled-lqr",
    ]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let m = &v["scheduled-lqr"];
    assert!(m["rms_position"].as_f64().unwrap() > 0.0);
    assert_eq!(m["settled"], serde_json::Value::Bool(true));
    assert_eq!(v.as_object().unwrap().len(), 1);
}

#[test]
fn simulate_out_writes_csv_and_pngs() {
    let out = scratch("out");
    let o = gainsched(&[
        "simulate",
        &schedules("robofly-hover.toml"),
        "--scenario",
        "circle",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // the hover spec has no [mpc]: the MPC controllers are skipped with a note
    assert!(String::from_utf8_lossy(&o.stderr).contains("no [mpc] section"));
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "circle-hover-lqr.csv",
            "circle-inputs.png",
            "circle-position.png",
            "circle-scheduled-lqr.csv",
            "circle-xy.png"
        ]
    );
    let csv = std::fs::read_to_string(out.join("circle-hover-lqr.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().starts_with("t_s,x_m,y_m,z_m,"));
    // 4.5 s at 1 kHz (the continuous design flies at 1000 Hz)
    assert_eq!(lines.count(), 4500);
    let png = std::fs::read(out.join("circle-xy.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn bad_inputs_are_one_located_line_and_write_nothing() {
    let spec = schedules("robofly-envelope.toml");
    let out = scratch("bad");
    let e = failure(&gainsched(&[
        "simulate",
        &spec,
        "--scenario",
        "loop",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(
        e.contains("scenario 'loop'") && e.contains("known: circle, dash"),
        "{e}"
    );
    let bad = scratch("bad-scenario").with_extension("toml");
    std::fs::create_dir_all(bad.parent().unwrap()).unwrap();
    std::fs::write(
        &bad,
        "name = \"x\"\nduration = 1.0\nreference = { kind = \"hold\" }\n[realism]\ndelay = -1.0\n",
    )
    .unwrap();
    let e = failure(&gainsched(&[
        "simulate",
        &spec,
        "--scenario",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(
        e.contains("bad-scenario.toml:5:9: realism.delay must be"),
        "{e}"
    );
    let e = failure(&gainsched(&[
        "simulate",
        &spec,
        "--scenario",
        "hover",
        "--controller",
        "pid",
    ]));
    assert!(e.contains("unknown controller 'pid'"), "{e}");
    let e = failure(&gainsched(&[
        "simulate",
        &schedules("robofly-hover.toml"),
        "--scenario",
        "hover",
        "--controller",
        "mpc-admm",
    ]));
    assert!(e.contains("no [mpc] section"), "{e}");
    let e = failure(&gainsched(&[
        "simulate",
        &spec,
        "--scenario",
        "hover",
        "--rate",
        "500",
    ]));
    assert!(e.contains("designed for 1000 Hz"), "{e}");
    assert!(!out.exists(), "nothing is written for bad input");
}

#[test]
fn report_writes_one_self_contained_page() {
    // a spec directory with one short scenario, so that the test stays quick
    let dir = scratch("report-spec");
    std::fs::create_dir_all(dir.join("scenarios")).unwrap();
    let spec = dir.join("hover.toml");
    std::fs::copy(schedules("robofly-hover.toml"), &spec).unwrap();
    std::fs::write(
        dir.join("scenarios/short.toml"),
        "name = \"short\"\ndescription = \"a <short> hover\"\nduration = 0.5\n\
         reference = { kind = \"hold\" }\n[start]\nposition = [0.01, 0.0, 0.0]\n",
    )
    .unwrap();
    let out = scratch("report-out");
    let o = gainsched(&[
        "report",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let names: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
    assert_eq!(names.len(), 1);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("a &lt;short&gt; hover"));
    assert!(html.contains("data:image/png;base64,"));
    assert!(!html.contains("http://") && !html.contains("https://"));
}
