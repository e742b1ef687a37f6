#!/bin/sh
# The README's fleet session, as a newcomer pastes it: the block after the
# `readme-fleet` marker in README.md (read from the README itself), pasted
# twice into one shell — a Mosquitto, two daemons, an order sent with
# mosquitto_pub and its end read with mosquitto_sub. Each paste must see
# both vehicles ONLINE and robot-a's order end at node b. Needs
# target/release/mwr and Debian's mosquitto and mosquitto-clients.
set -eu
cd "$(dirname "$0")/.."
PATH="$(pwd)/target/release:$PATH:/usr/sbin"
if ! command -v mosquitto >/dev/null 2>&1 || ! command -v mosquitto_sub >/dev/null 2>&1; then
    echo "tests/readme_fleet.sh: SKIPPED the README's fleet session: no mosquitto or mosquitto-clients"
    exit 0
fi
block=$(awk '/<!-- readme-fleet:/ { want = 1; next } want && /^```sh/ { on = 1; next } on && /^```/ { exit } on { print }' README.md)
[ -n "$block" ] || { echo "readme fleet: no block after the readme-fleet marker in README.md"; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && timeout 300 sh -c "$block
$block") >"$work/pastes.log" 2>&1 || { cat "$work/pastes.log"; echo "readme fleet: the block failed"; exit 1; }
grep -v '^20[0-9][0-9]-' "$work/pastes.log" | cut -c 1-240
online=$(grep -c '"connectionState":"ONLINE"' "$work/pastes.log" || true)
ended=$(grep -c '^"lastNodeId":"b","lastNodeSequenceId":2$' "$work/pastes.log" || true)
links=$(grep -c '^{"state":"online".*"topic":"uagv/v2/mwr/robot-a"' "$work/pastes.log" || true)
[ "$online" -eq 4 ] && [ "$ended" -eq 2 ] && [ "$links" -eq 2 ] \
    || { echo "readme fleet: expected 4 ONLINE, 2 ends at b and 2 links online; got $online, $ended, $links"; exit 1; }
echo "readme fleet: both pastes saw both vehicles ONLINE and robot-a's order end at node b"
