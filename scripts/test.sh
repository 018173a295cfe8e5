#!/usr/bin/env bash
# The test command: set up if needed, lint, then every test (core, node and
# whole-graph tiers). Extra arguments go to pytest (e.g. -k planner, -x).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
scripts/setup.sh
set +u
# shellcheck disable=SC1091
source scripts/env.sh
set -u
echo "== ruff check"
ruff check .
echo "== pytest"
mkdir -p artifacts
python -m pytest "$@"
