#!/usr/bin/env bash
# Fuzzes the TORCS track parser for a bounded time: the cargo-fuzz targets in fuzz/ (libFuzzer,
# nightly Rust), each for $DIRL_FUZZ_SECONDS (default 60) seconds, with at most 2 GiB of
# memory and 5 s per input. Any panic, hang, out-of-memory or failed invariant fails the run;
# the input that did it is written to fuzz/artifacts/<target>/ (keep it as a regression test:
# crates/dirl-sim/tests/fuzz-regressions/, see crates/dirl-sim/tests/fuzz_corpus.rs).
#
# Seeds: the committed corpus fuzz/corpus/<target>/ (read only: the inputs the fuzzer finds
# go to a temporary folder), plus for track_xml the built-in tracks and, when present, the real
# TORCS tracks in ../shared/tracks or $DIRL_SHARED_TRACKS (which must not be copied into the repo).
#
# Installs what it needs when missing: the nightly toolchain (minimal profile) and cargo-fuzz.
# The targets are built without a sanitizer (`-s none`): the code under test has no `unsafe`,
# so AddressSanitizer would only halve the speed; DIRL_FUZZ_SANITIZER=address turns it on.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT/fuzz"
SECS="${DIRL_FUZZ_SECONDS:-60}"
SAN="${DIRL_FUZZ_SANITIZER:-none}"
TARGET_DIR="${DIRL_FUZZ_TARGET_DIR:-$ROOT/fuzz/target}"
log() { printf '[test-fuzz] %s\n' "$*"; }

if ! rustup toolchain list | grep '^nightly' >/dev/null; then
    log "installing the nightly toolchain (minimal profile)"
    rustup toolchain install nightly --profile minimal
fi
if ! command -v cargo-fuzz >/dev/null 2>&1; then
    log "installing cargo-fuzz"
    cargo install cargo-fuzz --locked
fi

log "building the fuzz targets (sanitizer: $SAN)"
cargo +nightly fuzz build -s "$SAN" --target-dir "$TARGET_DIR"

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
status=0
for target in track_xml track_segments; do
    seeds=("corpus/$target")
    extra=()
    if [ "$target" = track_xml ]; then
        seeds+=("../crates/dirl-sim/src/track/builtin")
        for d in "$ROOT/../shared/tracks" "${DIRL_SHARED_TRACKS:-}"; do
            [ -n "$d" ] && [ -d "$d" ] && seeds+=("$d")
        done
        extra=(-dict=track_xml.dict -max_len=100000)
    fi
    mkdir -p "$work/$target"
    log "$target: ${SECS} s from ${seeds[*]}"
    if cargo +nightly fuzz run -s "$SAN" --target-dir "$TARGET_DIR" "$target" "$work/$target" "${seeds[@]}" -- \
        -max_total_time="$SECS" -rss_limit_mb=2048 -timeout=5 -print_final_stats=1 "${extra[@]}" \
        >"$work/$target.log" 2>&1; then
        runs=$(grep -oE '^stat::number_of_executed_units: *[0-9]+' "$work/$target.log" | grep -oE '[0-9]+$' || echo '?')
        rate=$(grep -oE '^stat::average_exec_per_sec: *[0-9]+' "$work/$target.log" | grep -oE '[0-9]+$' || echo '?')
        cov=$(grep -oE 'cov: [0-9]+' "$work/$target.log" | tail -n 1 || true)
        log "$target: ok, $runs inputs ($rate/s), $cov"
    else
        status=1
        # The fuzzer's report: the panic message and the top of the stack, what kind of
        # failure it was (deadly signal, timeout, out-of-memory), where the input went.
        grep -A 12 -E "panicked at|ERROR: libFuzzer|memory allocation of" "$work/$target.log" | cut -c1-400 | head -n 40 >&2 || true
        grep -E "^SUMMARY|Test unit written to" "$work/$target.log" | cut -c1-400 >&2 || true
        log "$target: FAILED (input saved under fuzz/artifacts/$target/)" >&2
    fi
done
exit $status
