#!/usr/bin/env bash
# Sets up (scripts/setup.sh) and runs the main job on the built-in default track: dirl.train with
# the defaults and configs/main-job.toml (the RL budget that fits 20 minutes on 2 CPU cores).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh
VENV="${DIRL_VENV:-$ROOT/.venv}"
exec "$VENV/bin/python" -m dirl.train --config configs/main-job.toml "$@"
