#!/usr/bin/env bash
# Checks (issue 19) that docs/channel.md is exactly what `analysis channel-report` renders from the
# committed results/channel_5000/{channel,channel_probe}.parquet (and its NOTE.md), and that the
# figures it links exist. Prints one line per check and "check_channel_report: N passed, N failed".
# Usage: bash scripts/check_channel_report.sh   (builds the analysis binary if needed)
set -uo pipefail
cd "$(dirname "$0")/.."
source scripts/lib/checks.sh
DIR=results/channel_5000
cargo build --release -q -p analysis || exit 1
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
target/release/analysis channel-report "$DIR" --out "$TMP/channel.md" --note "$DIR/NOTE.md" \
    --figures "../$DIR/figures" >/dev/null
cmp -s "$TMP/channel.md" docs/channel.md
check "docs/channel.md is rendered from $DIR byte for byte" $?
for f in cut delay noise probe; do
    head -c 4 "$DIR/figures/channel_$f.png" 2>/dev/null | od -An -tx1 | grep -q '89 50 4e 47'
    check "$DIR/figures/channel_$f.png exists and is a PNG" $?
    grep -q "figures/channel_$f.png" docs/channel.md
    check "docs/channel.md links channel_$f.png" $?
done
grep -q 'docs/channel.md' README.md
check "README links docs/channel.md" $?
finish_checks check_channel_report
