#!/bin/sh
# The one command that runs every test: `sh tests/run.sh`.
# It installs what the tests need when it is missing, then builds once (release).
set -eu
cd "$(dirname "$0")/.."

# Headless browser for the web UI end-to-end test (Debian packages).
if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then
    echo "tests/run.sh: installing chromium and chromium-driver"
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium chromium-driver >/dev/null
fi

# The firmware core must build for the paper's MCU class (Cortex-M0), and
# the board firmware for the Raspberry Pi Pico (its own workspace).
if rustup target list --installed 2>/dev/null | grep -q thumbv6m-none-eabi \
    || rustup target add thumbv6m-none-eabi >/dev/null 2>&1; then
    cargo build -p firmware-proto --no-default-features --target thumbv6m-none-eabi --release
    (cd firmware-proto/rp2040 && cargo build --release)
    elf=firmware-proto/rp2040/target/thumbv6m-none-eabi/release/mwr-firmware-rp2040
    if command -v size >/dev/null 2>&1; then
        size "$elf" | awk 'NR == 2 { printf "RP2040 firmware: %d bytes of flash, %d bytes of static RAM\n", $1 + $2, $2 + $3 }'
    fi
else
    echo "tests/run.sh: SKIPPED the thumbv6m-none-eabi builds (firmware core, RP2040 firmware): rustup could not add the target"
fi

cargo test --workspace --release

# The API contract against a daemon on the twin (schemathesis, in a venv).
sh tests/api_contract.sh

# The scripting example against a daemon on the twin (standard library only).
sh tests/python_client.sh

# The Foxglove server against Foxglove's own client (@foxglove/ws-protocol from npm).
sh tests/foxglove_client.sh

# A run's MCAP file read by the Python mcap package, then replayed by `mwr replay`.
sh tests/mcap_reader.sh
