#!/bin/bash
# The bring-up self-test against the simulated Mega, as on the robot with its wheels off the
# ground: starts `rosrun navbot mega_sim` (with any wiring-fault options given in FAULTS),
# runs `rosrun navbot selftest` on its pty with the remaining arguments, stops the simulator.
#   scripts/selftest_sim.sh _plot:=docs/selftest_step_response.png
#   FAULTS="--invert-motor left" scripts/selftest_sim.sh _quick:=true
# No roscore needed. Exit status: the self-test's.
set -eu
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
. scripts/env.sh
tmp="$(mktemp -d)"
link="$tmp/ttyMEGA"
# shellcheck disable=SC2086  # FAULTS is a list of options
rosrun navbot mega_sim --link "$link" --status-hz 0 ${FAULTS:-} > "$tmp/mega_sim.log" 2>&1 &
sim=$!
trap 'kill -TERM "$sim" 2>/dev/null; wait "$sim" 2>/dev/null; rm -rf "$tmp"' EXIT
for _ in $(seq 100); do [ -e "$link" ] && break; sleep 0.1; done
[ -e "$link" ] || { echo "selftest_sim: mega_sim did not start: $(cat "$tmp/mega_sim.log")" >&2; exit 2; }
status=0
rosrun navbot selftest "_port:=$link" "$@" || status=$?
exit "$status"
