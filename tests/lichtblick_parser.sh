#!/bin/sh
# Lichtblick's own JSON Schema parser over every JSON channel the other
# checks dumped (target/foxglove-schemas/live and .../recording, written by
# tests/foxglove_client.sh and tests/mcap_reader.sh): it parses each schema
# as the app does when it opens the channel, and post-processes the dumped
# message with what it returns. Its source is not in this repository (it is
# Lichtblick's, under the MPL-2.0); point LICHTBLICK_SRC at a checkout:
#
#   git clone --depth 1 https://github.com/lichtblick-suite/lichtblick
#   LICHTBLICK_SRC=$PWD/lichtblick sh tests/run.sh
#
# and this compiles packages/mcap-support/src/parseJsonSchema.ts with
# esbuild (from npm, into target/lichtblick) and runs it. Without it, the
# same rules are checked by tests/lichtblick_rules.cjs in the Foxglove and
# MCAP checks, and this prints SKIPPED.
set -eu
cd "$(dirname "$0")/.."
src=${LICHTBLICK_SRC:-}
if [ -z "$src" ]; then
    echo "tests/lichtblick_parser.sh: SKIPPED Lichtblick's own parser: set LICHTBLICK_SRC to a Lichtblick checkout to run it (its rules ran in foxglove_client and mcap_reader)"
    exit 0
fi
parser="$src/packages/mcap-support/src/parseJsonSchema.ts"
[ -f "$parser" ] || { echo "tests/lichtblick_parser.sh: $parser not found (LICHTBLICK_SRC=$src is not a Lichtblick checkout)"; exit 1; }
out=$(pwd)/target/lichtblick
mkdir -p "$out"
if [ ! -x "$out/node_modules/.bin/esbuild" ]; then
    npm install --silent --no-audit --no-fund --prefix "$out" esbuild@0.25.12 @protobufjs/base64@1.1.2 >/dev/null
fi
# Only its value imports are bundled (@protobufjs/base64); the others are types.
"$out/node_modules/.bin/esbuild" "$parser" --bundle --platform=node --format=cjs --log-level=warning \
    --tsconfig-raw='{}' --external:@lichtblick/* --outfile="$out/parseJsonSchema.cjs" \
    --alias:@protobufjs/base64="$out/node_modules/@protobufjs/base64"
for d in target/foxglove-schemas/live target/foxglove-schemas/recording; do
    [ -d "$d" ] || { echo "tests/lichtblick_parser.sh: $d missing: run tests/foxglove_client.sh and tests/mcap_reader.sh first"; exit 1; }
done
echo "tests/lichtblick_parser.sh: Lichtblick's parser from $src ($(git -C "$src" log -1 --format='%h %cs' 2>/dev/null || echo 'not a git checkout'))"
node tests/lichtblick_parser.cjs "$out/parseJsonSchema.cjs" target/foxglove-schemas/live target/foxglove-schemas/recording
