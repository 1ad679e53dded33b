#!/usr/bin/env bash
# Sets up (scripts/setup.sh) and runs every test: the linters (clippy, ruff), the Rust crates'
# tests, loom, a bounded fuzzing run of the track parser, Miri on the replay ring, then pytest
# (docs/reliability.md). DIRL_FUZZ_SECONDS sets the fuzzing time per target (default 60).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
ci="${CI:-}"
# Under CI the tests of every torcs-data track must run, not skip: setup installs the package.
case "${ci,,}" in 1|true|yes) export DIRL_TORCS_DATA=1 ;; esac
# The tests of the Ray studies (tests/test_ray.py) need the `ray` extra; the main job does not.
export DIRL_EXTRAS="${DIRL_EXTRAS:-learn,test,ray}"
bash scripts/setup.sh
VENV="${DIRL_VENV:-$ROOT/.venv}"
echo "[test] cargo clippy (warnings are errors)"
cargo clippy --version >/dev/null 2>&1 || rustup component add clippy
cargo clippy -q --workspace --all-targets -- -D warnings -W clippy::undocumented_unsafe_blocks
echo "[test] ruff check"
"$VENV/bin/ruff" check -q .
echo "[test] cargo test"
cargo test --release -q --workspace --exclude dirl-py
echo "[test] loom model check of the replay ring"
bash scripts/test-loom.sh -q
echo "[test] fuzzing the track parser (cargo fuzz, ${DIRL_FUZZ_SECONDS:-60} s a target)"
bash scripts/test-fuzz.sh
echo "[test] Miri on the replay ring"
bash scripts/test-miri.sh
echo "[test] pytest"
"$VENV/bin/python" -m pytest -q "$@"
