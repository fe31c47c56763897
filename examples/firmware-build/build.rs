//! Generates the RoboFly envelope schedule into `OUT_DIR` at build time.
//! The file is rewritten only when its content changes, and cargo reruns this
//! script only when the spec changes.

fn main() {
    let spec = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../schedules/robofly-envelope.toml"
    );
    if let Err(e) = gainsched_codegen::generate::build_rs(spec) {
        // one line, and the build stops
        eprintln!("gainsched: {e}");
        std::process::exit(1);
    }
}
