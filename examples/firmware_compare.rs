//! The host side of the Cortex-M4F check: compares the results the firmware
//! (`examples/firmware`) printed in QEMU with the host's, bit for bit.
//!
//! ```text
//! cargo run --example firmware_compare -- QEMU_OUTPUT...
//! cargo run --example firmware_compare -- --print     # the host's report
//! ```
//!
//! Run by `tests/firmware/qemu.sh` (part of `bash tests/all.sh`) on the files
//! it captured from QEMU. The host runs the same report
//! (`examples/firmware/vectors.rs`) through the same `f32` runtime on the
//! checked-in tables (`schedules/robofly_envelope.rs`, which the test command
//! checks are what the firmware's build script generates; the report's first
//! line is a digest of the tables, so a difference there is named as such).
//! IEEE 754 single precision gives one correctly rounded result per operation
//! on both machines, and Rust never fuses a multiply and an add on its own,
//! so the expected difference is none: every line must be equal. A
//! difference is printed with the decoded values and their distance in units
//! in the last place, and fails the run.
//!
//! An example rather than a test: it needs the QEMU output, which only the
//! script produces, and a test that skipped without it would pass silently
//! under `cargo test`.

use std::process::ExitCode;

/// The RoboFly envelope tables, as checked in.
#[allow(dead_code)]
mod schedule {
    include!("../schedules/robofly_envelope.rs");
}

#[path = "firmware/vectors.rs"]
mod vectors;

/// The lines between the report's first and last line, inclusive.
fn results_block(text: &str) -> Option<Vec<&str>> {
    let lines: Vec<&str> = text.lines().map(str::trim_end).collect();
    let begin = lines.iter().position(|l| *l == vectors::BEGIN)?;
    let len = lines[begin..].iter().position(|l| *l == vectors::END)?;
    Some(lines[begin..=begin + len].to_vec())
}

/// The `f32` values of a line's `u=` field, if it has one.
fn inputs(line: &str) -> Option<Vec<f32>> {
    let field = line.split(' ').find_map(|w| w.strip_prefix("u="))?;
    field
        .split(',')
        .map(|h| u32::from_str_radix(h, 16).ok().map(f32::from_bits))
        .collect()
}

/// Distance in units in the last place between two finite `f32` of the
/// same sign (the ordered integer distance in general).
fn ulps(a: f32, b: f32) -> u64 {
    let key = |x: f32| {
        let i = x.to_bits() as i32;
        i64::from(if i < 0 { i32::MIN - i } else { i })
    };
    key(a).abs_diff(key(b))
}

/// Explains one differing line.
fn explain(expected: &str, actual: &str) {
    eprintln!("  host:   {expected}");
    eprintln!("  target: {actual}");
    if expected.starts_with("tables ") {
        eprintln!(
            "  the firmware was built from other tables than schedules/robofly_envelope.rs \
             (is the checked-in schedule up to date? `gainsched generate --check`)"
        );
        return;
    }
    if let (Some(e), Some(a)) = (inputs(expected), inputs(actual)) {
        for (i, (e, a)) in e.iter().zip(&a).enumerate() {
            if e.to_bits() != a.to_bits() {
                eprintln!(
                    "  u[{i}]: host {e:e}, target {a:e}, {} ulp apart",
                    ulps(*e, *a)
                );
            }
        }
    }
}

/// Compares one QEMU output file with the host's report; `Err` says why not.
fn compare(path: &str, expected: &[&str]) -> Result<usize, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let actual = results_block(&text).ok_or_else(|| {
        format!(
            "{path}: no complete results block (`{}` .. `{}`): the firmware did not run to its end",
            vectors::BEGIN,
            vectors::END
        )
    })?;
    let mut differing = 0;
    for (i, (e, a)) in expected.iter().zip(&actual).enumerate() {
        if e != a {
            if differing == 0 {
                eprintln!("{path}: results differ from the host's:");
            }
            eprintln!(" line {} of the block:", i + 1);
            explain(e, a);
            differing += 1;
        }
    }
    if expected.len() != actual.len() {
        return Err(format!(
            "{path}: {} result lines, the host has {}",
            actual.len(),
            expected.len()
        ));
    }
    if differing > 0 {
        return Err(format!(
            "{path}: {differing} of {} result lines differ",
            expected.len()
        ));
    }
    // the two marker lines are not results
    Ok(expected.len() - 2)
}

fn main() -> ExitCode {
    let files: Vec<String> = std::env::args().skip(1).collect();
    if files.is_empty() {
        eprintln!("usage: firmware_compare QEMU_OUTPUT... (see tests/firmware/qemu.sh)");
        return ExitCode::FAILURE;
    }
    let mut report = String::new();
    if vectors::report(&mut report).is_err() {
        eprintln!("firmware_compare: formatting the host report failed");
        return ExitCode::FAILURE;
    }
    if files.len() == 1 && files[0] == "--print" {
        print!("{report}");
        return ExitCode::SUCCESS;
    }
    let expected: Vec<&str> = report.lines().collect();
    let mut ok = true;
    for path in &files {
        match compare(path, &expected) {
            Ok(n) => println!("{path}: {n} results bit-identical to the host's"),
            Err(e) => {
                eprintln!("firmware_compare: {e}");
                ok = false;
            }
        }
    }
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
