//! Helpers shared by the end-to-end tests in `tests/`.

use std::path::PathBuf;
use std::process::{Command, Output};

/// Path of the `gainsched` binary built by cargo for this test run.
pub fn gainsched_bin() -> PathBuf {
    let mut p = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    p.push("target");
    p.push(if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    });
    p.push("gainsched");
    p
}

/// Runs `gainsched` with `args` (building it first if needed).
pub fn run(args: &[&str]) -> Output {
    let status = Command::new(env!("CARGO"))
        .args([
            "build",
            "-q",
            "-p",
            "gainsched-codegen",
            "--bin",
            "gainsched",
        ])
        .args(if cfg!(debug_assertions) {
            &[][..]
        } else {
            &["--release"][..]
        })
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .expect("cargo build");
    assert!(status.success(), "building gainsched failed");
    Command::new(gainsched_bin())
        .args(args)
        .output()
        .expect("run gainsched")
}
