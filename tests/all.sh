#!/usr/bin/env bash
# The project's test command (README "Test"), run by CI as is. It installs
# what the tests need (the thumbv7em target, a Python venv with pinned
# SciPy), then runs every check: format, lints, docs, the no_std build,
# all Rust tests, the SciPy cross-check and the OSQP check of the MPC.
set -euo pipefail
cd "$(dirname "$0")/.."

# A cold build, as in CI: incremental caches (1.2 GB) and full debug info
# (most of the 2.9 GB of test dependencies) would only fill the disk; line
# tables keep file:line in backtraces. A CI run once failed for want of disk.
export CARGO_INCREMENTAL=0
export CARGO_PROFILE_DEV_DEBUG=line-tables-only

# each step prints the seconds since the start, to see where CI time goes
step() { printf '\n== %s (at %d s)\n' "$*" "$SECONDS"; }

step "toolchain: rustfmt, clippy, thumbv7em-none-eabihf, a C compiler"
rustup component add rustfmt clippy
rustup target add thumbv7em-none-eabihf
# the CLI's allocator (mimalloc) builds C sources through the `cc` crate
if ! command -v cc >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "no C compiler: installing gcc with apt-get"
        apt-get update -q >/dev/null
        DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends gcc libc6-dev >/dev/null
    else
        echo "error: no C compiler (cc); install one (Debian/Ubuntu: apt-get install gcc), or run this script as root on Debian to let it do so" >&2
        exit 1
    fi
fi

step "cargo fmt --check"
cargo fmt --all -- --check
cargo fmt --manifest-path examples/firmware-build/Cargo.toml -- --check

step "cargo clippy --all-targets -D warnings"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo doc (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet

step "the lean library: what a build.rs compiles, clean on its own"
# gainsched-codegen without features (a firmware build.rs's view of it) must
# not pull in the CLI's or the plots' crates, and must lint clean alone (the
# workspace steps above see it with the features the CLI enables)
lean=$(cargo tree --manifest-path codegen/Cargo.toml --no-default-features -e normal --prefix none)
if echo "$lean" | grep -E '^(clap|plotters|plotters-backend|png|ab_glyph|ttf-noto-sans|mimalloc) '; then
    echo "error: the lean gainsched-codegen depends on the crates above" >&2
    exit 1
fi
cargo clippy -p gainsched-codegen --lib -- -D warnings

step "gainsched-runtime for thumbv7em-none-eabihf (no_std)"
cargo build -p gainsched-runtime --target thumbv7em-none-eabihf --release

step "cargo test"
cargo test --workspace

# The CLI exactly as `cargo test` built it for the CLI tests (the codegen
# crate optimized, its dependencies not; ~1.5x the release binary's time on
# these jobs). A release build of the whole dependency tree, or even a
# `cargo build` in the dev profile (cargo keys its artifacts by profile, so
# that rebuilds the codegen crate), would cost minutes for seconds saved.
gainsched=target/debug/gainsched
if [ ! -x "$gainsched" ] || [ "$gainsched" -ot codegen/cli/src/main.rs ]; then
    echo "error: $gainsched is missing or older than codegen/cli/src/main.rs after cargo test" >&2
    exit 1
fi

step "checked-in generated schedules are up to date"
for spec in schedules/*.toml; do
    $gainsched generate "$spec" --out schedules --check
done

step "firmware build step (build.rs generates the envelope) for thumbv7em-none-eabihf"
cargo clippy --manifest-path examples/firmware-build/Cargo.toml --target thumbv7em-none-eabihf --release --target-dir target -- -D warnings
cargo build --manifest-path examples/firmware-build/Cargo.toml --target thumbv7em-none-eabihf --release --target-dir target
# --release: the build dependencies (the codegen library, built for the host
# by the two commands above) are reused instead of built again for the dev
# profile
cargo test --release --manifest-path examples/firmware-build/Cargo.toml --target-dir target

step "SciPy cross-check"
bash tests/python/venv.sh
target/py-venv/bin/python tests/python/check_scipy.py --bin $gainsched

step "MPC: OSQP cross-check of exported QP instances (the spec's 7 blocks, and 9 blocks)"
$gainsched mpc schedules/robofly-envelope.toml --export-qp target/mpc-qp-spec.json --samples 200
$gainsched mpc schedules/robofly-envelope.toml --blocks 4,4,8,16,32,64,128,256,512 --export-qp target/mpc-qp-b9.json --samples 200
target/py-venv/bin/python tests/python/check_osqp.py target/mpc-qp-spec.json target/mpc-qp-b9.json

step "Cortex-M4F in QEMU: firmware results bit-identical to the host, footprint and instruction counts"
bash tests/firmware/qemu.sh

step "all checks passed"
