#!/usr/bin/env bash
# Sets up (scripts/setup.sh) and runs the main job on the built-in default track.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh
VENV="${DIRL_VENV:-$ROOT/.venv}"
exec "$VENV/bin/python" -m dirl.train "$@"
