#!/bin/sh
# Foxglove as a remote control against Foxglove's own npm client
# (@foxglove/ws-protocol, tests/node): with --foxglove-control a Twist
# channel drives the twin and stops at the lease, a parameter is read,
# written (GET /api/config shows it) and an out-of-range one refused, and
# the e-stop service stops the moving robot; without the flag every one of
# them is refused and the daemon logs each kind of refusal once.
# SKIPPED with a message if npm cannot install the client.
set -eu
cd "$(dirname "$0")/.."
modules=$(pwd)/tests/node/node_modules
[ -d "$modules/@foxglove/ws-protocol" ] || sh tests/tools.sh
if [ ! -d "$modules/@foxglove/ws-protocol" ]; then
    echo "tests/foxglove_control.sh: SKIPPED the Foxglove control check: npm could not install @foxglove/ws-protocol"
    exit 0
fi

. tests/start_daemon.sh
foxglove_url() {
    curl -sf "http://$addr/api/status" | python3 -c 'import json, sys; print(json.load(sys.stdin)["foxglove_url"])'
}

start_daemon --foxglove-control
NODE_PATH="$modules" node tests/foxglove_control.cjs on "$(foxglove_url)" "http://$addr"
kill -TERM "$pid"; wait "$pid" 2>/dev/null || true; rm -rf "$data"

start_daemon
NODE_PATH="$modules" node tests/foxglove_control.cjs off "$(foxglove_url)" "http://$addr"
n=$(grep -c 'refused a teleop publish from a Foxglove client' "$data/stderr" || true)
if [ "$n" != 1 ]; then
    echo "foxglove control off: FAIL: the refused publishes were logged $n times, not once"
    exit 1
fi
echo "foxglove control off: the daemon logged the refused publishes once"
