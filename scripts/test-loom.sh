#!/usr/bin/env bash
# Model-checks the replay ring's lock-free insert/sample protocol with loom
# (crates/dirl-replay/tests/loom.rs). Uses its own target dir so that `--cfg loom` does not
# invalidate the normal build.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export CARGO_TARGET_DIR="${DIRL_LOOM_TARGET_DIR:-$ROOT/target/loom}"
export RUSTFLAGS="--cfg loom ${RUSTFLAGS:-}"
export LOOM_MAX_PREEMPTIONS="${LOOM_MAX_PREEMPTIONS:-2}"
echo "[test-loom] cargo test -p dirl-replay --release --test loom"
cargo test -p dirl-replay --release --test loom "$@"
