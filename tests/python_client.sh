#!/bin/sh
# The scripting example, as a user runs it: examples/python/mwr_client.py
# (standard library only) against a daemon on the twin uploads a path, runs
# it, follows the live pose over the WebSocket, and saves the telemetry CSV
# and a plot. Needs target/release/mwr (tests/run.sh builds it).
set -eu
cd "$(dirname "$0")/.."
. tests/start_daemon.sh
start_daemon

result="$data/client"
python3 examples/python/mwr_client.py --url "http://$addr" --preset line --size-mm 150 \
    --controller lag_plus --out "$result" | tee "$data/client.log"
grep -q "^run 1: completed" "$data/client.log" || { echo "python client: the run did not complete"; exit 1; }
rows=$(($(wc -l <"$result/run-1.csv") - 1))
live=$(sed -n 's/^live: \([0-9]*\) pose messages.*/\1/p' "$data/client.log")
[ "$rows" -gt 100 ] || { echo "python client: only $rows telemetry rows"; exit 1; }
# The live stream carries every tick of the run (a few may be lost: a slow
# client loses messages rather than slowing the loop).
[ "$live" -gt $((rows * 9 / 10)) ] || { echo "python client: $live live poses for $rows ticks"; exit 1; }
grep -q "<polyline" "$result/run-1.svg" || { echo "python client: no plot"; exit 1; }
echo "python client: run completed, $live live poses, $rows telemetry rows, plot written"
