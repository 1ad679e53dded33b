#!/usr/bin/env bash
# Sets up everything dirl needs on a fresh Debian machine, idempotently:
#   1. the Debian packages (only those missing; apt runs only when one is), and with
#      DIRL_TORCS_DATA=1 also torcs-data (the 38 TORCS tracks, about 330 MB; scripts/test.sh
#      asks for it under CI=true, where tests/test_tracks.py must check every one),
#   2. a Python virtual environment (default .venv, or $DIRL_VENV) with the Python packages
#      that pyproject.toml declares, with the extras `learn` and `test` (so that the main job,
#      `pytest`, `maturin develop`, `cargo test` and `cargo bench` all work after it), or those
#      of $DIRL_EXTRAS (scripts/test.sh adds `ray`, which the tests of the Ray studies need),
#   3. the Rust extension `dirl._core`, built by maturin in release mode into that venv
#      (cargo rebuilds only what changed; set CARGO_TARGET_DIR to share builds between clones).
# A second run on the same machine takes seconds.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${DIRL_VENV:-$ROOT/.venv}"
cd "$ROOT"

log() { printf '[setup] %s\n' "$*"; }

# --- 1. Debian packages -------------------------------------------------------------
APT_PACKAGES=$(grep -v '^\s*#' requirements/apt.txt | xargs || true)
[ "${DIRL_TORCS_DATA:-0}" = "1" ] && APT_PACKAGES="$APT_PACKAGES torcs-data"
missing=()
for p in $APT_PACKAGES; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    log "installing Debian packages: ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

command -v cargo >/dev/null || { echo "cargo not found: install Rust (rustup) first" >&2; exit 1; }

# --- 2. Python virtual environment and 3. the Rust extension ------------------------
# What Python needs is declared once, in pyproject.toml: the core's dependencies, the extras
# `learn` (main job) and `test` (test suite; small beside `learn`). maturin builds dirl._core into the venv and pip
# installs the dependencies of the extras asked for (pip skips those already satisfied).
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
    log "creating virtual environment $VENV"
    "$PY" -m venv "$VENV"
fi
EXTRAS="${DIRL_EXTRAS:-learn,test}"
if ! "$VENV/bin/python" -c "import maturin" 2>/dev/null; then
    mapfile -t build_requires < <("$VENV/bin/python" -c 'import tomllib
print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["build-system"]["requires"]))')
    log "installing ${build_requires[*]}"
    "$VENV/bin/python" -m pip install -q --upgrade pip
    "$VENV/bin/python" -m pip install -q "${build_requires[@]}"
fi
log "building dirl._core (maturin, release) with the extras [$EXTRAS]"
build_log="$VENV/maturin-build.log"
if ! VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" "$VENV/bin/maturin" develop --release --extras "$EXTRAS" >"$build_log" 2>&1; then
    tail -n 60 "$build_log" >&2
    echo "[setup] the maturin build failed (full log: $build_log)" >&2
    exit 1
fi
# The SCR tests drive an unmodified third-party client: snakeoil3, shipped by gym-torcs,
# installed without its declared gym/psutil, which the client does not use.
stamp="$VENV/.dirl-test-nodeps.sha256"
want=$(sha256sum requirements/test-nodeps.txt | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    "$VENV/bin/python" -m pip install -q --no-deps -r requirements/test-nodeps.txt
    echo "$want" > "$stamp"
fi
"$VENV/bin/python" -c "import dirl._core" || { echo "dirl._core failed to import" >&2; exit 1; }
log "ready: $VENV"
