//! Generates the RoboFly envelope schedule into `OUT_DIR` with the codegen
//! library (as `examples/firmware-build` does).

use std::path::PathBuf;

fn main() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let spec = dir.join("../../../schedules/robofly-envelope.toml");
    if let Err(e) = gainsched_codegen::generate::build_rs(&spec) {
        eprintln!("gainsched: {e}");
        std::process::exit(1);
    }
}
