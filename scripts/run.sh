#!/usr/bin/env bash
# Start the whole SMART graph: on the simulated arena by default, or on real
# hardware with --hardware LAB.yaml. Sets up first if needed. Ctrl-C stops it.
#   scripts/run.sh [--scenario example2]
#   scripts/run.sh --hardware config/my_lab.yaml
#   scripts/run.sh --help
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh" > /dev/null || { echo "run.sh: set-up failed (run scripts/setup.sh to see why)" >&2; exit 1; }
set +u
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
set -u
exec python "$ROOT/scripts/smart_run.py" "$@"
