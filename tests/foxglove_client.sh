#!/bin/sh
# The Foxglove server against Foxglove's own client: @foxglove/ws-protocol
# from npm (installed in a temporary directory) connects to a daemon on the
# twin, checks the advertised channels and schemas, and during a run
# receives the pose at >= 60 messages a second, matching /api/ws within
# 0.01 mm. Needs node and npm, and target/release/mwr (tests/run.sh builds it);
# SKIPPED with a message if npm cannot install the client.
set -eu
cd "$(dirname "$0")/.."
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
    echo "tests/foxglove_client.sh: installing nodejs and npm"
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq nodejs npm >/dev/null
fi
modules=$(mktemp -d)
if ! (cd "$modules" && npm install --silent --no-audit --no-fund --no-package-lock \
    @foxglove/ws-protocol@0.8 ws@8 protobufjs@7 >/dev/null); then
    rm -rf "$modules"
    echo "tests/foxglove_client.sh: SKIPPED the Foxglove client check: npm could not install @foxglove/ws-protocol"
    exit 0
fi
cleanup="$modules"

. tests/start_daemon.sh
start_daemon
fx=$(curl -sf "http://$addr/api/status" | python3 -c 'import json, sys; print(json.load(sys.stdin)["foxglove_url"])')
NODE_PATH="$modules/node_modules" node tests/foxglove_client.cjs "$fx" "http://$addr"
