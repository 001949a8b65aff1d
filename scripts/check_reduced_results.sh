#!/usr/bin/env bash
# Check that the command docs/reproduction.md gives for itself regenerates it byte for byte from the
# committed files (so no number in the report is stale or typed by hand). The committed table files
# are checked by `cargo test -p analysis --test pages`.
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

# The report, by the command it names (with this venv's python).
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
