#!/bin/sh
# Builds the fuzz targets with libFuzzer instrumentation and AddressSanitizer,
# as `cargo fuzz build` does, on nightly, without needing cargo-fuzz installed.
set -e
cd "$(dirname "$0")"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 -Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table -Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Zsanitizer=address -Cdebug-assertions -Coverflow-checks -Cdebuginfo=1"
exec cargo +nightly build --release --target x86_64-unknown-linux-gnu "$@"
