#!/bin/sh
# The scripting example, as a user runs it: examples/python/mwr_client.py
# (standard library only) against a daemon on the twin uploads a path, runs
# it, follows the live pose over the WebSocket, and saves the telemetry CSV,
# the live poses and a plot. Needs target/release/mwr (tests/run.sh builds it).
set -eu
cd "$(dirname "$0")/.."
. tests/start_daemon.sh
start_daemon

result="$data/client"
python3 examples/python/mwr_client.py --url "http://$addr" --preset line --size-mm 150 \
    --controller lag_plus --out "$result" | tee "$data/client.log"
grep -q "^run 1: completed" "$data/client.log" || { echo "python client: the run did not complete"; exit 1; }
rows=$(($(wc -l <"$result/run-1.csv") - 1))
live=$(($(wc -l <"$result/run-1-live.csv") - 1))
matched=$(sed -n 's/^live: [0-9]* pose messages, \([0-9]*\) of them.*/\1/p' "$data/client.log")
[ "$rows" -gt 100 ] || { echo "python client: only $rows telemetry rows"; exit 1; }
# The live stream carries the run's ticks: each live pose is one of its
# telemetry rows (a slow client may lose some, by design: the daemon never
# waits for a client, so how many arrive depends on the host, not on mwr).
[ "$live" -gt 0 ] || { echo "python client: no live pose"; exit 1; }
[ "$matched" = "$live" ] || { echo "python client: $live live poses, only $matched of them ticks of the run"; exit 1; }
grep -q "<polyline" "$result/run-1.svg" || { echo "python client: no plot"; exit 1; }
echo "python client: run completed, $live live poses (each a tick of the run's $rows), plot written"
