#!/usr/bin/env bash
# Runs the README's quickstart as a newcomer pastes it: the fenced block between the lines
# `<!-- quickstart:begin -->` and `<!-- quickstart:end -->` of README.md, extracted from the README
# (never copied here), run by bash from the repository root with -euo pipefail, so the first command
# that fails fails this script. Prints each command before it runs (set -x) and the block's time.
#
# The block writes into results/smoke/ and scratch/quickstart/; a second run skips the finished runs.
# Usage: bash scripts/quickstart.sh   (from anywhere)
set -euo pipefail
cd "$(dirname "$0")/.."

block=$(awk '
    /^<!-- quickstart:begin -->$/ { inside = 1; next }
    /^<!-- quickstart:end -->$/ { inside = 0 }
    inside && /^```/ { fence++; next }
    inside && fence == 1 { print }
' README.md)
if [ -z "$block" ]; then
    echo "quickstart: no fenced block between the quickstart markers of README.md" >&2
    exit 1
fi
start=$SECONDS
bash -euo pipefail -x -c "$block"
echo "quickstart: the README's block ran in $((SECONDS - start)) s"
