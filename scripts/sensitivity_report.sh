#!/usr/bin/env bash
# The protocol-sensitivity report (docs/sensitivity.md) from the sensitivity runs under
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
#      curves, `analysis table` and `analysis verdicts` (OUT/draw_means/verdicts.parquet, every
#      claim of docs/reproduction.md judged on the draw means);
#   4. `analysis sensitivity-report OUT --out docs/sensitivity.md`, with `--verdicts
#      DEFAULT_RESULTS/verdicts.parquet OUT/draw_means/verdicts.parquet` when both exist.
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
    "$BIN" verdicts "$OUT/draw_means" --label "$OUT/draw_means"
fi
VERDICTS=()
[ -f "$DEFAULT_RESULTS/verdicts.parquet" ] && [ -f "$OUT/draw_means/verdicts.parquet" ] &&
    VERDICTS=(--verdicts "$DEFAULT_RESULTS/verdicts.parquet" "$OUT/draw_means/verdicts.parquet")
"$BIN" sensitivity-report "$OUT" --out docs/sensitivity.md "${VERDICTS[@]}"
