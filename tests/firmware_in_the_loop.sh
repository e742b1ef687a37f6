#!/bin/sh
# Firmware in the loop: the RP2040 release ELF runs in rp2040js (npm, from
# tests/node) wired at its pins to the twin's plant, and the unchanged mwr
# talks to it over a pty (tests/firmware/README.md). Needs the release
# build of mwr and of the firmware; prints SKIPPED only when rp2040js could
# not be installed (npm unreachable).
set -eu
cd "$(dirname "$0")/.."
elf=firmware-proto/rp2040/target/thumbv6m-none-eabi/release/mwr-firmware-rp2040
if [ ! -f tests/node/node_modules/rp2040js/package.json ]; then
    echo "tests/firmware_in_the_loop.sh: SKIPPED: rp2040js is not installed (npm unreachable: see tests/tools.sh's output)"
    exit 0
fi
exec python3 tests/firmware/check.py target/release/mwr "$elf"
