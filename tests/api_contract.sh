#!/bin/sh
# The API contract, checked by a tool we did not write: schemathesis against
# a daemon on the twin, reading the daemon's own /api/openapi.json.
#
# Usage: sh tests/api_contract.sh [extra schemathesis options]
# Needs target/release/mwr (tests/run.sh builds it). schemathesis is
# installed into target/venv on first use; if PyPI cannot be reached the
# check is SKIPPED with a message saying so.
set -eu
cd "$(dirname "$0")/.."

venv=target/venv
if [ ! -x "$venv/bin/st" ]; then
    echo "tests/api_contract.sh: installing schemathesis into $venv"
    if ! { python3 -m venv "$venv" && "$venv/bin/pip" install -q schemathesis; }; then
        echo "tests/api_contract.sh: SKIPPED the API contract check: schemathesis could not be installed"
        exit 0
    fi
fi

data=$(mktemp -d)
out="$data/stdout"
# PUT /api/robot writes the description: into this run's own file.
: >"$data/robot.toml"
./target/release/mwr serve --bind 127.0.0.1:0 --data "$data" --robot "$data/robot.toml" --stale-ms 250 \
    >"$out" 2>"$data/stderr" &
pid=$!
trap 'kill -TERM $pid 2>/dev/null; wait $pid 2>/dev/null; rm -rf "$data"' EXIT
addr=""
for _ in $(seq 1 100); do
    addr=$(sed -n 's|^mwr listening on http://\(.*\)/$|\1|p' "$out")
    [ -n "$addr" ] && break
    sleep 0.1
done
[ -n "$addr" ] || { echo "the daemon did not start:"; cat "$data/stderr"; exit 1; }

"$venv/bin/st" --config-file tests/schemathesis.toml run "http://$addr/api/openapi.json" --checks all "$@"
