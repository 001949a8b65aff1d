#!/usr/bin/env bash
# Check that the committed sweep results (issue 8, issue 14) are what their files say they are:
#   1. issue 8's proof, for each results directory with a merged metrics.parquet (results/reduced,
#      the 2000-update sweep, and results/reduced_5000, the converged one, once collected):
#      `analysis table` on its committed metrics.parquet regenerates every committed table file
#      (table1, table_delta, table_ci_ddi, table_reach16, table_hold2, table_lambda; .md and
#      .parquet) byte for byte, and writes none that is not committed (run on a copy of the
#      metrics in a temporary directory, so the checkout is not touched);
#   2. once: the command docs/reproduction.md gives for itself regenerates it byte for byte from the
#      committed files (so no number in the report is stale or typed by hand).
# Prints one line per check and "check_reduced_results: N passed, N failed"; exits non-zero on a
# failure. Without committed results (no metrics.parquet in any of the directories) it says so and
# passes.
# Usage: bash scripts/check_reduced_results.sh   (from anywhere; env FIGURES_VENV overrides the venv;
# RESULTS, space-separated directories, and REPORT, paths from the repository root, check other
# results sets, e.g. a preview)
set -euo pipefail
cd "$(dirname "$0")/.."
report=${REPORT:-docs/reproduction.md}
results_dirs=()
for dir in ${RESULTS:-results/reduced results/reduced_5000}; do
    [ -e "$dir/metrics.parquet" ] && results_dirs+=("$dir")
done

if [ "${#results_dirs[@]}" -eq 0 ]; then
    echo "check_reduced_results: no committed results in ${RESULTS:-results/reduced results/reduced_5000}; nothing to check"
    exit 0
fi

source scripts/lib/figures_venv.sh
ensure_figures_venv check_reduced_results

TMP="$(mktemp -d)"
cp "$report" "$TMP/committed-report.md"
# The report is regenerated in place (its links are relative to where it lives); put it back.
trap 'cp "$TMP/committed-report.md" "$report"; rm -rf "$TMP"' EXIT

source scripts/lib/checks.sh

# 1. The tables of each results directory: every file `analysis table` writes, and every committed
# table file, must exist on both sides with the same bytes.
for results in "${results_dirs[@]}"; do
    copy="$TMP/tables/$results"
    mkdir -p "$copy"
    cp "$results/metrics.parquet" "$copy/metrics.parquet"
    cargo run --release --quiet -p analysis -- table "$copy" > /dev/null
    names=$({ ls "$copy"; ls "$results"; } | grep -E '^table.*\.(md|parquet)$' | sort -u)
    for name in $names; do
        status=0
        cmp -s "$results/$name" "$copy/$name" || status=1
        check "analysis table $results regenerates $name byte for byte" "$status"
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

finish_checks check_reduced_results
