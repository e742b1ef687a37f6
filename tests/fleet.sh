#!/bin/sh
# The fleet check: five twin daemons as VDA 5050 vehicles on a Mosquitto
# broker of their own (a free loopback port), driven at once by
# vda-5050-lib's MasterController — a NURBS edge followed by lag_plus, GLOBAL
# node thetas, a cancel mid-edge, a pause and its resume, a REST run refused
# both ways, an e-stop — then the broker restarted mid-order, a daemon
# killed with -9 (its last will) and the rest stopped (OFFLINE). Every
# message the daemons publish is validated against the standard's JSON
# schemas (vda-5050-cli, version 2.0). See tests/fleet.cjs.
# SKIPPED with a message if Mosquitto or the npm packages are missing.
set -eu
cd "$(dirname "$0")/.."
PATH="$PATH:/usr/sbin"
modules=$(pwd)/tests/node/node_modules
[ -d "$modules/vda-5050-lib" ] || sh tests/tools.sh
if [ ! -d "$modules/vda-5050-lib" ] || [ ! -d "$modules/vda-5050-cli/schema/v2.0" ]; then
    echo "tests/fleet.sh: SKIPPED the fleet check: npm could not install vda-5050-lib and vda-5050-cli"
    exit 0
fi
if ! command -v mosquitto >/dev/null 2>&1; then
    echo "tests/fleet.sh: SKIPPED the fleet check: no mosquitto (apt-get install mosquitto mosquitto-clients)"
    exit 0
fi
NODE_PATH="$modules" node tests/fleet.cjs "$(pwd)/target/release/mwr" "$modules/vda-5050-cli/schema/v2.0"
