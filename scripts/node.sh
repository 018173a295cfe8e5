#!/usr/bin/env bash
# Start one SMART node alone, with its shipped parameters file, e.g. on
# another machine of a distributed set-up (same ROS_DOMAIN_ID everywhere):
#   scripts/node.sh vision [--ros-args -p stale_after:=1.0 ...]
#   scripts/node.sh arena --scenario example2 --robots config/robots.yaml
# Nodes: arena camera vision planner supervisor bt_bridge gateway dashboard recorder replay foxglove
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[ $# -ge 1 ] || { sed -n '2,7p' "$0" >&2; exit 2; }
name="$1"; shift
case "$name" in
  arena|camera|vision|planner|supervisor|bt_bridge|gateway|dashboard|recorder|replay|foxglove) ;;
  *) echo "node.sh: unknown node '$name' (arena camera vision planner supervisor bt_bridge gateway dashboard recorder replay foxglove)" >&2; exit 2 ;;
esac
"$ROOT/scripts/setup.sh" > /dev/null || { echo "node.sh: set-up failed (run scripts/setup.sh to see why)" >&2; exit 1; }
set +u
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
set -u
if [ "$name" = arena ]; then
  exec arena "$@"
fi
params=()
[ -f "$ROOT/config/$name.yaml" ] && params=(--params-file "$ROOT/config/$name.yaml")
defaults=(-p "robots_file:=$ROOT/config/robots.yaml" -p "arena_file:=$ROOT/config/arena.yaml")
if [ $# -gt 0 ] && [ "$1" = "--ros-args" ]; then
  shift
  exec "$name" --ros-args "${params[@]}" "${defaults[@]}" "$@"
fi
exec "$name" "$@" --ros-args "${params[@]}" "${defaults[@]}"
