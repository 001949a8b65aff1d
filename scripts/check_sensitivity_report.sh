#!/usr/bin/env bash
# Checks (issue 15) that docs/sensitivity.md is exactly what `analysis sensitivity-report` renders
# from the committed results/sensitivity/sensitivity_*.parquet (and verdicts.tsv, when committed).
# Without committed results it says so and passes. Prints one line per check and
# "check_sensitivity_report: N passed, N failed".
# Usage: bash scripts/check_sensitivity_report.sh   (builds the analysis binary if needed)
set -uo pipefail
cd "$(dirname "$0")/.."
source scripts/lib/checks.sh
DIR=results/sensitivity
if [ ! -e "$DIR/sensitivity_alternatives.parquet" ]; then
    echo "check_sensitivity_report: no committed results in $DIR; nothing to check"
    exit 0
fi
cargo build --release -q -p analysis || exit 1
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
VERDICTS=()
[ -f "$DIR/verdicts.tsv" ] && VERDICTS=(--verdicts "$DIR/verdicts.tsv")
target/release/analysis sensitivity-report "$DIR" --out "$TMP/sensitivity.md" "${VERDICTS[@]}" \
    > /dev/null
status=0
cmp -s "$TMP/sensitivity.md" docs/sensitivity.md || status=1
[ "$status" -eq 0 ] || diff "$TMP/sensitivity.md" docs/sensitivity.md | head -20
check "docs/sensitivity.md is rendered from $DIR byte for byte" "$status"
grep -q 'docs/sensitivity.md' README.md
check "README links docs/sensitivity.md" $?
grep -q 'sensitivity.md' docs/reproduction.md
check "docs/reproduction.md links sensitivity.md" $?
finish_checks check_sensitivity_report
