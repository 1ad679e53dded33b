#!/usr/bin/env bash
# Runs the replay ring under Miri (nightly Rust's interpreter that detects undefined
# behaviour and data races): crates/dirl-replay/tests/miri.rs (small versions of the ring's
# tests, real threads included) and the crate's doctest. The crate's only `unsafe` (a prefetch
# hint and madvise, #![deny(unsafe_code)] elsewhere) is compiled out under Miri; Miri checks
# the rest, what it is built on (atomics, bytemuck casts, rayon) and the protocol's use of them. Each test runs with $DIRL_MIRI_SEEDS schedules
# (default 0..4: Miri's thread scheduler and weak-memory emulation are seeded).
#
# Flags: Tree Borrows, because crossbeam-epoch (under rayon) breaks the stricter Stacked
# Borrows rules (crossbeam-rs/crossbeam#545; crossbeam itself is checked with Tree Borrows);
# no isolation (the save/load test uses the file system); leaks ignored (rayon's global pool
# threads outlive main).
#
# Installs the nightly toolchain and its miri and rust-src components when missing; where
# they cannot be installed it says so and skips, except under CI=true, where it fails.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
log() { printf '[test-miri] %s\n' "$*"; }
in_ci() { [ "${CI:-}" = "true" ] || [ "${CI:-}" = "1" ]; }

unavailable() {
    if in_ci; then
        echo "[test-miri] $1 (CI must not skip Miri)" >&2
        exit 1
    fi
    log "SKIP: $1"
    exit 0
}

if ! rustup toolchain list | grep '^nightly' >/dev/null; then
    log "installing the nightly toolchain (minimal profile)"
    rustup toolchain install nightly --profile minimal || unavailable "cannot install the nightly toolchain"
fi
if ! cargo +nightly miri --version >/dev/null 2>&1 \
    || ! rustup component list --toolchain nightly --installed 2>/dev/null | grep '^rust-src' >/dev/null; then
    log "installing miri and rust-src for nightly"
    rustup component add --toolchain nightly miri rust-src \
        || unavailable "rustup cannot install miri and rust-src for nightly (this nightly may lack miri, or the component server is unreachable)"
fi
if ! out="$(cargo +nightly miri setup 2>&1)"; then
    echo "$out" >&2
    unavailable "cargo miri setup (building Miri's standard library) failed"
fi

SEEDS="${DIRL_MIRI_SEEDS:-0..4}"
export MIRIFLAGS="-Zmiri-tree-borrows -Zmiri-disable-isolation -Zmiri-ignore-leaks -Zmiri-permissive-provenance -Zmiri-many-seeds=$SEEDS ${MIRIFLAGS:-}"
log "cargo +nightly miri test -p dirl-replay --test miri (seeds $SEEDS)"
cargo +nightly miri test -q -p dirl-replay --test miri "$@"
log "cargo +nightly miri test -p dirl-replay --doc"
cargo +nightly miri test -q -p dirl-replay --doc
