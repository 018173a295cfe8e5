#!/usr/bin/env bash
# The test command: set up if needed, lint, then every test (core, node and
# whole-graph tiers). Extra arguments go to pytest (e.g. -k planner, -m "not graph").
# SMART_TEST_WORKERS=1 runs the tests one at a time.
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
# Two workers: the whole-graph tests mostly wait for robots walking in real
# time, so they overlap well; --dist loadfile keeps each file on one worker.
python -m pytest -n "${SMART_TEST_WORKERS:-2}" --dist loadfile --durations=25 "$@"
