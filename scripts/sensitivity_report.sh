#!/usr/bin/env bash
# The protocol-sensitivity report (issue 15, docs/sensitivity.md) from the sensitivity runs under
# SENS_RUNS and their default-protocol counterparts under DEFAULT_RUNS:
#   1. `analysis sensitivity SENS_RUNS DEFAULT_RUNS --draws DEFAULT_RUNS --sweep
#      configs/sweeps/sensitivity.toml --out OUT`: OUT/sensitivity_{runs,alternatives,noise}.parquet
#      (the noise table from the default runs' evaluation_draws.parquet, empty until
#      `trainer evaluate DEFAULT_RUNS --draws E` has run; this script does not run it);
#   2. when any run under DEFAULT_RUNS has evaluation draws: `analysis draw-means DEFAULT_RUNS
#      --out OUT/draw_means` (each run's metrics as the mean over its 1 + E draws, for the
#      reproduction generator's verdicts under the draw means);
#   3. when the draw means exist and DEFAULT_RESULTS (default: DEFAULT_RUNS's parent, the merged
#      results of `long_sweep.sh NAME collect`) holds curves.parquet: the draw means get those
#      curves and `analysis table`, the reproduction generator judges every claim on both
#      (`scripts/reproduction.py --verdicts`, same sweep and run list), and OUT/verdicts.tsv
#      sets the two verdicts side by side (id, claim, verdict_single_draw, verdict_draw_mean);
#   4. `analysis sensitivity-report OUT --out docs/sensitivity.md`, with `--verdicts
#      OUT/verdicts.tsv` when that file exists.
# SENS_RUNS may not exist yet: the report then says that no sensitivity run is there.
# Usage: scripts/sensitivity_report.sh SENS_RUNS DEFAULT_RUNS OUT
#   (e.g. results/sensitivity/runs results/reduced_5000/runs results/sensitivity)
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 3 ] || { echo "usage: $0 SENS_RUNS DEFAULT_RUNS OUT" >&2; exit 2; }
SENS="$1"; DEFAULTS="$2"; OUT="$3"
cargo build --release -q -p analysis
BIN=target/release/analysis
"$BIN" sensitivity "$SENS" "$DEFAULTS" --draws "$DEFAULTS" \
    --sweep configs/sweeps/sensitivity.toml --out "$OUT"
if [ -n "$(find "$DEFAULTS" -name evaluation_draws.parquet -print -quit)" ]; then
    "$BIN" draw-means "$DEFAULTS" --out "$OUT/draw_means"
else
    echo "no evaluation_draws.parquet under $DEFAULTS: no draw means written"
fi
DEFAULT_RESULTS="${DEFAULT_RESULTS:-$(dirname "$DEFAULTS")}"
if [ -f "$OUT/draw_means/metrics.parquet" ] && [ -f "$DEFAULT_RESULTS/curves.parquet" ]; then
    cp "$DEFAULT_RESULTS/curves.parquet" "$OUT/draw_means/curves.parquet"
    "$BIN" table "$OUT/draw_means"
    PYTHON="${PYTHON:-.venv-figures/bin/python}"
    SWEEP_TOML="configs/sweeps/$(basename "$DEFAULT_RESULTS").toml"
    judge() { # judge RESULTS TSV: every claim's verdict on RESULTS (the report itself discarded)
        local extra=()
        [ -f "$SWEEP_TOML" ] && extra+=(--sweep "$SWEEP_TOML")
        [ -f "$DEFAULT_RESULTS/runs.tsv" ] && extra+=(--runs "$DEFAULT_RESULTS/runs.tsv")
        "$PYTHON" scripts/reproduction.py --results "$1" --out "$OUT/draw_means/report_scratch.md" \
            --figures "$DEFAULT_RESULTS/figures" --verdicts "$2" "${extra[@]}" > /dev/null
    }
    judge "$DEFAULT_RESULTS" "$OUT/draw_means/verdicts_single_draw.tsv"
    judge "$OUT/draw_means" "$OUT/draw_means/verdicts_draw_mean.tsv"
    rm -f "$OUT/draw_means/report_scratch.md"
    # Join on the claim number; both files list the same claims in the same order.
    paste "$OUT/draw_means/verdicts_single_draw.tsv" "$OUT/draw_means/verdicts_draw_mean.tsv" |
        awk -F'\t' 'BEGIN { OFS = "\t" }
            NR == 1 { print "id", "claim", "verdict_single_draw", "verdict_draw_mean"; next }
            $1 != $5 { print "claims differ: " $1 " vs " $5 > "/dev/stderr"; exit 1 }
            { print $1, $2, $3, $7 }' > "$OUT/verdicts.tsv"
fi
VERDICTS=()
[ -f "$OUT/verdicts.tsv" ] && VERDICTS=(--verdicts "$OUT/verdicts.tsv")
"$BIN" sensitivity-report "$OUT" --out docs/sensitivity.md "${VERDICTS[@]}"
