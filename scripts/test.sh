#!/usr/bin/env bash
# The test command: set up if needed, lint, then every test (core, node and
# whole-graph tiers). Extra arguments go to pytest (e.g. -k planner, -m "not graph").
# SMART_TEST_WORKERS=1 runs the tests one at a time.
# The soak (test/test_soak.py, marked soak) is left out unless a -m is given:
#   scripts/test.sh -m soak -n 1                      (SMART_SOAK_MINUTES=3 by default)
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
# pytest keeps only the last -m, so "not soak" is added only when the caller gives none (theirs
# decides then; the soak is marked graph too, so -m "not graph" leaves it out as well).
marker=(-m "not soak")
for arg in "$@"; do
  case "$arg" in -m|-m*|--markexpr|--markexpr=*) marker=() ;; esac
done
python -m pytest -n "${SMART_TEST_WORKERS:-2}" --dist loadfile --durations=25 "${marker[@]}" "$@"
