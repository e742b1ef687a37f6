#!/bin/sh
# Installs the tools the checks run against the daemon, each where its
# check looks for it: schemathesis (target/venv), the Python mcap package
# (target/venv-mcap), and the npm packages of tests/node (Foxglove's client,
# the fleet check's vda-5050-lib, vda-5050-cli and ajv; from
# tests/node/package-lock.json, into tests/node/node_modules). What
# cannot be installed (no network) is reported; its check then says SKIPPED.
# Run by tests/run.sh beside the host build; safe to run again.
cd "$(dirname "$0")/.."
venv() {
    dir=$1
    shift
    if [ -x "$dir/bin/python" ] && "$dir/bin/python" -c "import $1" 2>/dev/null; then
        return 0
    fi
    python3 -m venv "$dir" && "$dir/bin/pip" install -q "$2" \
        && echo "tests/tools.sh: installed $2 into $dir" \
        || echo "tests/tools.sh: could not install $2 into $dir"
}
venv target/venv schemathesis schemathesis
venv target/venv-mcap mcap mcap
if [ -d tests/node/node_modules/@foxglove/ws-protocol ] && [ -d tests/node/node_modules/vda-5050-lib ] && [ tests/node/node_modules/.package-lock.json -nt tests/node/package-lock.json ]; then
    :
elif (cd tests/node && npm ci --silent --no-audit --no-fund >/dev/null 2>&1); then
    echo "tests/tools.sh: installed tests/node's npm packages"
else
    echo "tests/tools.sh: could not install tests/node's npm packages"
fi
