//! Golden files: every `schedules/*.toml` must regenerate its checked-in
//! `schedules/<name>.rs` byte for byte. They change only on purpose:
//! `GAINSCHED_BLESS=1 cargo test -p gainsched-codegen --test golden`
//! rewrites them; otherwise a mismatch prints the differing lines and fails.
//! The benchmark specs of `tests/specs` must parse.

use gainsched_codegen::generate::{generate, write_if_changed};
use gainsched_codegen::spec::Spec;
use std::path::Path;

/// The differing lines of two texts, at most `limit`, as `-old` / `+new`.
fn diff(old: &str, new: &str, limit: usize) -> String {
    let (a, b): (Vec<&str>, Vec<&str>) = (old.lines().collect(), new.lines().collect());
    let mut out = Vec::new();
    for i in 0..a.len().max(b.len()) {
        let (x, y) = (a.get(i), b.get(i));
        if x != y {
            if let Some(x) = x {
                out.push(format!("{:>6} - {x}", i + 1));
            }
            if let Some(y) = y {
                out.push(format!("{:>6} + {y}", i + 1));
            }
        }
        if out.len() >= limit {
            out.push("   ...".to_string());
            break;
        }
    }
    out.join("\n")
}

#[test]
fn checked_in_schedules_match_their_specs() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules");
    let bless = std::env::var_os("GAINSCHED_BLESS").is_some_and(|v| v == "1");
    let mut specs: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    specs.sort();
    assert!(
        specs.len() >= 2,
        "expected the shipped specs in {}",
        dir.display()
    );
    let mut stale = Vec::new();
    for path in specs {
        let spec = Spec::read(&path).unwrap_or_else(|e| panic!("{e}"));
        let g = generate(&spec).unwrap_or_else(|e| panic!("{e}"));
        let target = dir.join(&g.file_name);
        let current = std::fs::read_to_string(&target).unwrap_or_default();
        if current == g.source {
            continue;
        }
        if bless {
            write_if_changed(&target, &g.source).unwrap();
            eprintln!("blessed {}", target.display());
        } else {
            stale.push(format!(
                "{} differs from what {} generates:\n{}",
                target.display(),
                path.display(),
                diff(&current, &g.source, 40)
            ));
        }
    }
    assert!(
        stale.is_empty(),
        "{}\n(if the change is intended: GAINSCHED_BLESS=1 cargo test -p gainsched-codegen --test golden)",
        stale.join("\n\n")
    );
}

/// The benchmark specs of `tests/specs` (not shipped, read by
/// `tests/python/bench_mpc_vs_osqp.py` through their exports) stay valid
/// specs with an MPC; designing them is the benchmark's cost, not the
/// tests'.
#[test]
fn benchmark_specs_parse() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/specs");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "toml") {
            let spec = Spec::read(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(spec.mpc.is_some(), "{} has no [mpc]", path.display());
            n += 1;
        }
    }
    assert!(n >= 1, "no spec in {}", dir.display());
}
