//! `gainsched generate`: the schedule module of a spec, its report, and
//! optionally every grid point as JSON; or, with `--check`, whether the
//! module on disk is current.

use crate::error::CliError;
use gainsched_codegen::generate::{generate_file, write_if_changed};
use std::path::Path;

/// `gainsched generate SPEC --out DIR [--json FILE] [--check] [--timings]`.
pub fn run(
    spec: &Path,
    out: &Path,
    json_out: Option<&Path>,
    check: bool,
    timings: bool,
) -> Result<(), CliError> {
    let g = generate_file(spec)?;
    if timings {
        eprintln!("timings: {}", g.timings.describe());
    }
    let target = out.join(&g.file_name);
    if check {
        let current = std::fs::read_to_string(&target).unwrap_or_default();
        if current != g.source {
            return Err(CliError::OutOfDate {
                target,
                spec: spec.to_path_buf(),
                out: out.to_path_buf(),
            });
        }
        print!("{}", g.report);
        println!("{} is up to date", target.display());
        return Ok(());
    }
    std::fs::create_dir_all(out).map_err(|source| CliError::CreateDir {
        path: out.to_path_buf(),
        source,
    })?;
    if let Some(path) = json_out {
        let doc = g.grid.to_json(&spec.display().to_string());
        write_if_changed(path, &format!("{doc}\n"))?;
    }
    write_if_changed(&target, &g.source)?;
    print!("{}", g.report);
    println!("wrote {}", target.display());
    Ok(())
}
