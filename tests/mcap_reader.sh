#!/bin/sh
# A run's recording read by a reader we did not write: the Python `mcap`
# package (installed into target/venv-mcap) checks the channels, schemas,
# counts and attachments of a recorded run against what the run itself
# recorded (its telemetry rows, its samples lost); the MCAP project's own
# JavaScript reader opens it as the dashboard apps do (every channel's
# schema parsed by Lichtblick's rules, a message of each decoded); then
# `mwr replay` reproduces its poses. Needs target/release/mwr (tests/run.sh builds it).
set -eu
cd "$(dirname "$0")/.."
venv=target/venv-mcap
has_mcap() { [ -x "$venv/bin/python" ] && "$venv/bin/python" -c 'import mcap' 2>/dev/null; }
has_mcap || sh tests/tools.sh
if ! has_mcap; then
    echo "tests/mcap_reader.sh: SKIPPED the Python mcap reader check: the mcap package could not be installed"
    exit 0
fi

. tests/start_daemon.sh
start_daemon
J="Content-Type: application/json"
field() { python3 -c "import json, sys; print(json.load(sys.stdin)$1)"; }
path=$(curl -sf -H "$J" "http://$addr/api/paths" -d '{"name":"eight","preset":{"kind":"eight","size_mm":100}}' | field '["id"]')
run=$(curl -sf -H "$J" "http://$addr/api/runs" -d "{\"path_id\":$path,\"speed_mm_s\":30}" | field '["id"]')
state=running
for _ in $(seq 1 600); do
    state=$(curl -sf "http://$addr/api/runs/$run" | field '["state"]')
    [ "$state" = running ] || break
    sleep 0.2
done
[ "$state" = completed ] || { echo "mcap reader: run $run $state"; exit 1; }
curl -sf "http://$addr/api/runs/$run" >"$data/run.json"
curl -sf "http://$addr/api/runs/$run/telemetry?format=ndjson" >"$data/rows.ndjson"
curl -sf -o "$data/run.mcap" "http://$addr/api/runs/$run/recording.mcap"
curl -sf "http://$addr/api/status" >"$data/status.json"
"$venv/bin/python" tests/mcap_reader.py "$data/run.mcap" "$data/run.json" "$data/rows.ndjson"
# The same file as the dashboard apps open it (schemas and a message of
# every channel; left in target/foxglove-schemas/recording/).
modules=$(pwd)/tests/node/node_modules
if [ -d "$modules/@mcap/core" ]; then
    NODE_PATH="$modules" node tests/mcap_channels.cjs "$data/run.mcap" target/foxglove-schemas/recording "$data/status.json"
else
    echo "tests/mcap_reader.sh: SKIPPED the recorded channels' schema check: npm could not install @mcap/core"
fi
./target/release/mwr replay "$data/run.mcap" | tee "$data/replay.log"
grep -q "(reproduced)" "$data/replay.log" || { echo "mcap reader: mwr replay did not reproduce the poses"; exit 1; }
grep -q "the same on every tick" "$data/replay.log" || { echo "mcap reader: mwr replay did not reproduce the commands"; exit 1; }
grep -q "ends as the recorded run did" "$data/replay.log" || { echo "mcap reader: mwr replay did not end as the run did"; exit 1; }
