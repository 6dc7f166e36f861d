#!/usr/bin/env bash
# Measures CI's cold time: a fresh clone of the committed HEAD in a temporary folder (no .venv, no target/),
# then `bash .ci/run` there, as CI does (the clone is removed afterwards; KEEP=1 keeps it). The pip and cargo download caches of the machine are kept, as on CI.
set -euo pipefail
src=$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)
dir=$(mktemp -d /tmp/fogvo-ci.XXXXXX)
# Each run leaves a 7 GB tree (.venv, target/); remove it afterwards unless KEEP=1.
[[ "${KEEP:-}" == 1 ]] || trap 'rm -rf "$dir"' EXIT
git clone -q "$src" "$dir/fogvo"
cd "$dir/fogvo"
echo "cold CI run of $(git rev-parse --short HEAD) in $dir/fogvo"
start=$(date +%s)
CI=true bash .ci/run < /dev/null
echo "cold CI wall time: $(( $(date +%s) - start )) s"
