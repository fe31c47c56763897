//! Generates the RoboFly envelope schedule into `OUT_DIR` with the codegen
//! library (as `examples/firmware-build` does), and hands `memory.x` and
//! cortex-m-rt's `link.x` to the linker.
//!
//! The test vectors are embedded at build time too: `vectors.rs` is compiled
//! into the image (a `#[path]` module of `src/main.rs`), and the host
//! comparison includes the same file.

use std::path::PathBuf;

fn main() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let spec = dir.join("../../schedules/robofly-envelope.toml");
    if let Err(e) = gainsched_codegen::generate::build_rs(&spec) {
        eprintln!("gainsched: {e}");
        std::process::exit(1);
    }
    // cortex-m-rt's link.x includes memory.x from the linker search path
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    if let Err(e) = std::fs::copy(dir.join("memory.x"), out.join("memory.x")) {
        eprintln!("memory.x: {e}");
        std::process::exit(1);
    }
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
}
