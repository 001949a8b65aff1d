#!/usr/bin/env bash
# The channel analyses' report (docs/channel.md) of the runs under RUNS_DIR:
#   1. `trainer channel RUNS_DIR --out DIR` (evaluation only; per-run rows kept in DIR/runs, so a
#      stopped call resumes): DIR/channel.parquet, DIR/channel_probe.parquet;
#   2. scripts/channel_figures.py DIR: DIR/figures/channel_{cut,delay,noise,probe}.png;
#   3. `analysis channel-report DIR --out docs/channel.md --note DIR/NOTE.md --figures ...`.
# `cargo test -p analysis --test pages` checks that step 3 reproduces the committed docs/channel.md.
# Usage: scripts/channel_report.sh RUNS_DIR DIR   (e.g. results/channel_dev/trained results/channel_dev)
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 2 ] || { echo "usage: $0 RUNS_DIR DIR" >&2; exit 2; }
RUNS="$1"; DIR="$2"
source scripts/lib/figures_venv.sh
ensure_figures_venv channel_report
cargo build --release -p trainer -p analysis
target/release/trainer channel "$RUNS" --out "$DIR"
"$VENV/bin/python" scripts/channel_figures.py "$DIR"
NOTE=()
[ -f "$DIR/NOTE.md" ] && NOTE=(--note "$DIR/NOTE.md")
target/release/analysis channel-report "$DIR" --out docs/channel.md "${NOTE[@]}" --figures "../$DIR/figures"
