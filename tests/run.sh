#!/bin/sh
# The one command that runs every test: `sh tests/run.sh`.
#
# It installs what the tests need when it is missing (Debian's chromium,
# chromium-driver, nodejs and npm; Rust's thumbv6m-none-eabi target; the npm
# and PyPI tools the checks run), builds everything once in release — the
# same feature set `cargo build --release` uses, so nothing it built is
# built again — and runs the tests. Downloads run beside the host build,
# the firmware build beside the tests, the checks against a daemon side by
# side; each step prints how long it took.
set -eu
cd "$(dirname "$0")/.."
mkdir -p target
t0=$(date +%s)
step() { printf 'tests/run.sh: %-44s %4d s\n' "$1" $(($(date +%s) - $2)); }

# Debian packages: the headless browser for the web UI test, node and npm
# for the Foxglove client, Mosquitto (and its clients) for the fleet check.
PATH="$PATH:/usr/sbin"
missing=""
for p in chromium:chromium chromedriver:chromium-driver node:nodejs npm:npm mosquitto:mosquitto mosquitto_pub:mosquitto-clients; do
    command -v "${p%%:*}" >/dev/null 2>&1 || missing="$missing ${p#*:}"
done
if [ -n "$missing" ]; then
    s=$(date +%s)
    echo "tests/run.sh: installing$missing"
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    # shellcheck disable=SC2086
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
    step "apt-get install$missing" "$s"
fi

# In the background while the host builds: the npm and PyPI tools (mostly
# downloads). Each background step writes a log; its result is read below.
fs=$(date +%s)
sh tests/tools.sh >target/tools.log 2>&1 &
tools=$!

# The host build gets both cores: it is the longest step.
s=$(date +%s)
cargo test --workspace --release --no-run
step "cargo test --no-run (host build)" "$s"

# The firmware for Cortex-M0 (the paper's MCU class) and for the Raspberry
# Pi Pico (its own workspace) builds beside the tests, which spend most of
# their time waiting on the twin's real-time runs.
fs=$(date +%s)
(
    if rustup target list --installed 2>/dev/null | grep -q thumbv6m-none-eabi \
        || rustup target add thumbv6m-none-eabi >/dev/null 2>&1; then
        # Its own target directory: cargo locks a build directory for the
        # whole of a command, and `cargo test` holds the host's meanwhile.
        CARGO_TARGET_DIR=target/firmware-core \
            cargo build -q -p firmware-proto --no-default-features --target thumbv6m-none-eabi --release \
            && (cd firmware-proto/rp2040 && cargo build -q --release) && echo built
    else
        echo "rustup could not add the target"
    fi
) >target/firmware-build.log 2>&1 &
firmware=$!

# Firmware in the loop, as soon as the RP2040 build and the npm tools are
# there: its emulated Pico runs in real time beside cargo test.
rm -f target/tools.done target/check-firmware_in_the_loop.result
(
    c0=$(date +%s)
    while kill -0 $firmware 2>/dev/null || [ ! -f target/tools.done ]; do sleep 1; done
    if [ "$(tail -n 1 target/firmware-build.log)" != built ]; then
        echo "tests/firmware_in_the_loop.sh: SKIPPED: the RP2040 firmware did not build" >target/check-firmware_in_the_loop.log
        r=ok
    elif sh tests/firmware_in_the_loop.sh >target/check-firmware_in_the_loop.log 2>&1; then r=ok; else r=FAILED; fi
    echo "$r $(($(date +%s) - c0))" >target/check-firmware_in_the_loop.result
) &

wait $tools || true
touch target/tools.done
cat target/tools.log
step "npm and PyPI tools (beside the host build)" "$t0"

# The checks against a daemon: each starts its own on free ports with its
# own data directory, so they run side by side, and beside `cargo test`,
# whose integration tests spend most of their time waiting on the twin's
# real-time runs. Their output is printed in order.
cs=$(date +%s)
rm -f target/check-*.result
checks="api_contract python_client readme_curl readme_fleet foxglove_client foxglove_control mcap_reader lichtblick_parser fleet"
for check in $checks; do
    (
        c0=$(date +%s)
        if sh "tests/$check.sh" >"target/check-$check.log" 2>&1; then r=ok; else r=FAILED; fi
        echo "$r $(($(date +%s) - c0))" >"target/check-$check.result"
    ) &
done

s=$(date +%s)
failed=""
cargo test --workspace --release || failed=" cargo-test"
step "cargo test (beside the checks)" "$s"

wait_checks() {
    for check in $checks; do
        while [ ! -f "target/check-$check.result" ]; do sleep 1; done
    done
}
s=$(date +%s)
wait_checks
for check in $checks; do
    cat "target/check-$check.log"
    read -r r took <"target/check-$check.result"
    printf 'tests/run.sh: %-44s %4d s %s\n' "$check" "$took" "$r"
    [ "$r" = ok ] || failed="$failed $check"
done
step "the checks (waited after cargo test)" "$s"
step "the checks (started after the host build)" "$cs"

s=$(date +%s)
wait $firmware || true
case "$(tail -n 1 target/firmware-build.log)" in
    built)
        elf=firmware-proto/rp2040/target/thumbv6m-none-eabi/release/mwr-firmware-rp2040
        if command -v size >/dev/null 2>&1; then
            size "$elf" | awk 'NR == 2 { printf "RP2040 firmware: %d bytes of flash, %d bytes of static RAM\n", $1 + $2, $2 + $3 }'
        fi
        ;;
    "rustup could not add the target")
        echo "tests/run.sh: SKIPPED the thumbv6m-none-eabi builds (firmware core, RP2040 firmware): rustup could not add the target"
        ;;
    *)
        cat target/firmware-build.log
        failed="$failed firmware-build"
        ;;
esac
step "firmware builds (beside the tests; waited)" "$s"
step "firmware builds (started after the host build)" "$fs"

s=$(date +%s)
while [ ! -f target/check-firmware_in_the_loop.result ]; do sleep 1; done
cat target/check-firmware_in_the_loop.log
read -r r took <target/check-firmware_in_the_loop.result
printf 'tests/run.sh: %-44s %4d s %s\n' "firmware_in_the_loop" "$took" "$r"
[ "$r" = ok ] || failed="$failed firmware_in_the_loop"
step "firmware in the loop (waited)" "$s"
if [ -n "$failed" ]; then
    echo "tests/run.sh: FAILED:$failed"
    exit 1
fi
step "all" "$t0"
