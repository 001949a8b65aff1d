#!/usr/bin/env bash
# Check that the committed reduced-sweep results (issue 8) are what their files say they are:
#   1. issue 8's proof: `analysis table` on the committed Parquet results regenerates the six
#      committed table files (table1, table_delta, table_ci_ddi; .md and .parquet) byte for byte
#      (run on a copy of results/reduced, so the checkout is not touched);
#   2. the command docs/reproduction.md gives for itself regenerates it byte for byte from the
#      committed files (so no number in the report is stale or typed by hand).
# Prints one line per check and "check_reduced_results: N passed, N failed"; exits non-zero on a
# failure. Without committed results (results/reduced/metrics.parquet) it says so and passes.
# Usage: bash scripts/check_reduced_results.sh   (from anywhere; env FIGURES_VENV overrides the venv;
# RESULTS and REPORT, paths from the repository root, check another results set, e.g. a preview)
set -euo pipefail
cd "$(dirname "$0")/.."
results=${RESULTS:-results/reduced}
report=${REPORT:-docs/reproduction.md}

if [ ! -e "$results/metrics.parquet" ]; then
    echo "check_reduced_results: no committed results in $results; nothing to check"
    exit 0
fi

source scripts/lib/figures_venv.sh
ensure_figures_venv check_reduced_results

TMP="$(mktemp -d)"
cp "$report" "$TMP/committed-report.md"
# The report is regenerated in place (its links are relative to where it lives); put it back.
trap 'cp "$TMP/committed-report.md" "$report"; rm -rf "$TMP"' EXIT

passed=0
failed=0
check() { # check NAME CONDITION-EXIT-CODE
    if [ "$2" -eq 0 ]; then
        echo "ok: $1"
        passed=$((passed + 1))
    else
        echo "FAILED: $1"
        failed=$((failed + 1))
    fi
}

# 1. The tables.
cp -r "$results" "$TMP/reduced"
cargo run --release --quiet -p analysis -- table "$TMP/reduced" > /dev/null
for table in table1 table_delta table_ci_ddi; do
    for ext in md parquet; do
        status=0
        cmp -s "$results/$table.$ext" "$TMP/reduced/$table.$ext" || status=1
        check "analysis table $results regenerates $table.$ext byte for byte" "$status"
    done
done

# 2. The report, by the command it names (with this venv's python).
command=$(grep -m1 '^\.venv-figures/bin/python scripts/reproduction.py ' "$report" || true)
status=0
[ -n "$command" ] || status=1
check "$report names the command that generates it" "$status"
if [ -n "$command" ]; then
    read -r -a args <<< "${command#.venv-figures/bin/python }"
    status=0
    "$VENV/bin/python" "${args[@]}" > "$TMP/report.log" 2>&1 || status=1
    [ "$status" -eq 0 ] || cat "$TMP/report.log"
    check "that command runs" "$status"
    status=0
    cmp -s "$TMP/committed-report.md" "$report" || status=1
    [ "$status" -eq 0 ] || diff "$TMP/committed-report.md" "$report" | head -20 || true
    check "it regenerates $report byte for byte" "$status"
fi

echo "check_reduced_results: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
