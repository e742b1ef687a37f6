# Sourced by the test scripts that need a daemon on the twin: starts
# target/release/mwr on a free loopback port with its own data directory,
# sets $data and $addr (host:port), and stops it (and removes $data and any
# paths in $cleanup) on exit. Extra arguments go to `mwr serve`.
start_daemon() {
    data=$(mktemp -d)
    out="$data/stdout"
    # Made before the daemon starts: the first look for its address must
    # not race the shell's redirect (under `set -e` a missing file ends
    # the script; a busy fresh clone hit it).
    : >"$out"
    ./target/release/mwr serve --bind 127.0.0.1:0 --foxglove 127.0.0.1:0 --data "$data" --stale-ms 250 "$@" \
        >"$out" 2>"$data/stderr" &
    pid=$!
    trap 'kill -TERM $pid 2>/dev/null; wait $pid 2>/dev/null; rm -rf "$data" ${cleanup:-}' EXIT
    addr=""
    for _ in $(seq 1 100); do
        addr=$(sed -n 's|^mwr listening on http://\(.*\)/$|\1|p' "$out")
        [ -n "$addr" ] && break
        sleep 0.1
    done
    [ -n "$addr" ] || { echo "the daemon did not start:"; cat "$data/stderr"; exit 1; }
}
