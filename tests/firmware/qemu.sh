#!/usr/bin/env bash
# The Cortex-M4F check (issue 6), a step of tests/all.sh: builds
# examples/firmware for thumbv7em-none-eabihf (tables/build.rs generates the
# envelope schedule), runs it in QEMU's mps2-an386 twice (-icount shift=0 and
# shift=1), compares every result with the host's bit for bit
# (examples/firmware_compare.rs: the scheduled LQR, MPC solves cold and warm,
# MPC.apply between solves, the solve-every-MPC_EVERY-ticks loop), then
# prints the flash/RAM split, the instructions per call and the MPC's
# instructions per second of flight (tests/firmware/report.py). Fails on any
# differing result, on a QEMU failure or timeout, on an image over 64 KB of
# flash or 8 KB of RAM, on a scheduled LQR step over 1,500 instructions,
# and on an MPC over its budget (solves per second x a cold solve with
# limits active <= 100 M instructions per second).
set -euo pipefail
cd "$(dirname "$0")/../.."

tdir=${CARGO_TARGET_DIR:-target}
manifest=examples/firmware/Cargo.toml
elf=$tdir/thumbv7em-none-eabihf/release/gainsched-firmware
out=$tdir/firmware
mkdir -p "$out"

if ! command -v qemu-system-arm >/dev/null; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "qemu-system-arm is missing: installing Debian's package"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -q >/dev/null
        apt-get install -y -q --no-install-recommends qemu-system-arm >/dev/null
    else
        echo "error: qemu-system-arm is not installed; install it (Debian/Ubuntu: apt-get install qemu-system-arm), or run this script as root on Debian to let it do so" >&2
        exit 1
    fi
fi
qemu-system-arm --version | head -n 1
# tests/all.sh installs the target; run alone, this script does too
if command -v rustup >/dev/null && ! rustup target list --installed | grep -x thumbv7em-none-eabihf >/dev/null; then
    rustup target add thumbv7em-none-eabihf
fi

# the image and its member crates (tables, lqr, mpc); not `cargo fmt --all`,
# which takes in the path dependencies (runtime, codegen) too
cargo fmt --manifest-path "$manifest" -p gainsched-firmware -p gainsched-firmware-tables \
    -p gainsched-firmware-lqr -p gainsched-firmware-mpc -- --check
cargo clippy --manifest-path "$manifest" --workspace --target thumbv7em-none-eabihf --release --target-dir "$tdir" -- -D warnings
cargo build --manifest-path "$manifest" --target thumbv7em-none-eabihf --release --target-dir "$tdir"

for shift in 0 1; do
    log=$out/qemu-shift$shift.txt
    err=$out/qemu-shift$shift.err
    status=0
    timeout 120 qemu-system-arm -M mps2-an386 -cpu cortex-m4 -nographic \
        -semihosting-config enable=on,target=native -icount shift=$shift \
        -kernel "$elf" </dev/null >"$log" 2>"$err" || status=$?
    if [ "$status" -ne 0 ]; then
        echo "error: the firmware in QEMU (-icount shift=$shift) exited with status $status (124: timed out after 120 s); its output is in $log and $err:" >&2
        cat "$err" >&2
        tail -n 5 "$log" >&2
        exit 1
    fi
done
echo "QEMU runs: $out/qemu-shift0.txt, $out/qemu-shift1.txt"

cargo run --quiet --example firmware_compare -- "$out/qemu-shift0.txt" "$out/qemu-shift1.txt"
python3 tests/firmware/report.py "$elf" "$out/qemu-shift0.txt" "$out/qemu-shift1.txt"
