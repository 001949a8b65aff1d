#!/usr/bin/env bash
# The channel analyses of the runs under RUNS_DIR and their report:
#   1. `trainer channel RUNS_DIR --out DIR` (evaluation only; per-run rows kept in DIR/runs, so a
#      stopped call resumes): DIR/channel.parquet, DIR/channel_probe.parquet;
#   2. scripts/channel_figures.py DIR: DIR/figures/channel_{cut,delay,noise,probe}.png, or for the
#      narrow channels (DIR = results/channel_bottleneck) DIR/figures/channel_width.png beside the
#      W = 64 runs of results/channel_5000;
#   3. the page: for the committed results (results/channel_5000, results/channel_bottleneck)
#      `analysis report`, which renders docs/channel.md from both; for any other DIR
#      `analysis channel-report DIR --out DIR/channel.md`.
# `cargo test -p analysis --test pages` checks that the committed docs/channel.md is what step 3
# renders from the committed files.
# Usage: scripts/channel_report.sh RUNS_DIR DIR
#   e.g. scripts/channel_report.sh results/reduced_5000/runs results/channel_5000
#        scripts/channel_report.sh results/bottleneck/runs results/channel_bottleneck
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 2 ] || { echo "usage: $0 RUNS_DIR DIR" >&2; exit 2; }
RUNS="$1"; DIR="${2%/}"
source scripts/lib/figures_venv.sh
ensure_figures_venv channel_report
cargo build --release -p trainer -p analysis
target/release/trainer channel "$RUNS" --out "$DIR"
case "$DIR" in
results/channel_bottleneck)
    "$VENV/bin/python" scripts/channel_figures.py "$DIR" --widths-from "$RUNS" --wide results/channel_5000 ;;
*)
    "$VENV/bin/python" scripts/channel_figures.py "$DIR" ;;
esac
case "$DIR" in
results/channel_5000 | results/channel_bottleneck)
    target/release/analysis report ;;
*)
    NOTE=()
    [ -f "$DIR/NOTE.md" ] && NOTE=(--note "$DIR/NOTE.md")
    target/release/analysis channel-report "$DIR" --out "$DIR/channel.md" "${NOTE[@]}" --figures figures ;;
esac
