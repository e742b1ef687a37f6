#!/bin/sh
# The API contract, checked by a tool we did not write: schemathesis against
# a daemon on the twin, reading the daemon's own /api/openapi.json.
#
# Usage: sh tests/api_contract.sh [extra schemathesis options]
# Needs target/release/mwr (tests/run.sh builds it). schemathesis is
# installed into target/venv on first use; if PyPI cannot be reached the
# check is SKIPPED with a message saying so (tests/tools.sh installs it).
set -eu
cd "$(dirname "$0")/.."

venv=target/venv
[ -x "$venv/bin/st" ] || sh tests/tools.sh
if [ ! -x "$venv/bin/st" ]; then
    echo "tests/api_contract.sh: SKIPPED the API contract check: schemathesis could not be installed"
    exit 0
fi

. tests/start_daemon.sh
# PUT /api/robot writes the description: into this run's own file.
robot=$(mktemp)
cleanup=$robot
start_daemon --robot "$robot"

"$venv/bin/st" --config-file tests/schemathesis.toml run "http://$addr/api/openapi.json" --checks all "$@"
