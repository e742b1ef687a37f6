#!/bin/sh
# The README's curl session, as a newcomer pastes it: the block after the
# `readme-curl` marker in README.md (read from the README itself, never a
# copy), pasted twice into one shell against one daemon on the twin. Each
# paste must report its own run, completed. Needs target/release/mwr.
set -eu
cd "$(dirname "$0")/.."
block=$(awk '/<!-- readme-curl:/ { want = 1; next } want && /^```sh/ { on = 1; next } on && /^```/ { exit } on { print }' README.md)
[ -n "$block" ] || { echo "readme curl: no block after the readme-curl marker in README.md"; exit 1; }
. tests/start_daemon.sh
start_daemon
work="$data/paste"
mkdir -p "$work"
# Both pastes in one shell, as a user at one terminal would.
(cd "$work" && MWR="$addr" sh -c "$block
$block") >"$data/pastes.log" 2>&1 || { cat "$data/pastes.log"; echo "readme curl: the block failed"; exit 1; }
cat "$data/pastes.log"
runs=$(sed -n 's/^path [0-9]*, run \([0-9]*\)$/\1/p' "$data/pastes.log" | tr '\n' ' ')
set -- $runs
[ $# -eq 2 ] && [ "$1" != "$2" ] || { echo "readme curl: expected two different runs, got: $runs"; exit 1; }
for run in "$1" "$2"; do
    grep -q "^{\"id\":$run,.*\"state\":\"completed\"" "$data/pastes.log" \
        || { echo "readme curl: run $run did not report completed"; exit 1; }
    [ -s "$work/run-$run.csv" ] || { echo "readme curl: no run-$run.csv"; exit 1; }
done
echo "readme curl: both pastes completed their own run ($1, $2)"
