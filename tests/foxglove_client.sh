#!/bin/sh
# The Foxglove server against Foxglove's own client: @foxglove/ws-protocol
# from npm (tests/node, installed by tests/tools.sh) connects to a daemon on the
# twin and subscribes to every channel: each JSON channel's schema through
# Lichtblick's parser rules and a message decoded with it, each protobuf
# channel decoded from its advertised descriptor; during a run it receives
# every tick of the run (counted against its telemetry rows) and poses
# matching /api/ws within 0.01 mm. Schemas and messages are left in
# target/foxglove-schemas/live/. Needs node and npm (tests/run.sh installs them from apt), and
# target/release/mwr (tests/run.sh builds it);
# SKIPPED with a message if npm cannot install the client.
set -eu
cd "$(dirname "$0")/.."
modules=$(pwd)/tests/node/node_modules
[ -d "$modules/@foxglove/ws-protocol" ] || sh tests/tools.sh
if [ ! -d "$modules/@foxglove/ws-protocol" ]; then
    echo "tests/foxglove_client.sh: SKIPPED the Foxglove client check: npm could not install @foxglove/ws-protocol"
    exit 0
fi

. tests/start_daemon.sh
start_daemon
fx=$(curl -sf "http://$addr/api/status" | python3 -c 'import json, sys; print(json.load(sys.stdin)["foxglove_url"])')
NODE_PATH="$modules" node tests/foxglove_client.cjs "$fx" "http://$addr" target/foxglove-schemas/live
