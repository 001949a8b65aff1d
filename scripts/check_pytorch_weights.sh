#!/usr/bin/env bash
# Check that best.safetensors is what the README says: PyTorch's names and layouts, so that the
# weights load into the PyTorch model unchanged.
# For a tiny trained run of each model family (monolithic, bilateral, bilateral_cc at δ = 0 and 5)
# and for every run landed under results/*/runs/ of a family not yet covered (the trained ones of
# the converged sweep, when present), the Rust controller's commands for a fixed input sequence
# (`cargo run --release --example controller_outputs`) must equal, within 1e-5, the commands that
# scripts/pytorch_weights.py computes in numpy from the file alone with PyTorch's documented
# GRUCell equations (no PyTorch needed, only numpy and the safetensors package).
# Prints one line per run and "check_pytorch_weights: N passed, N failed"; exits non-zero on a failure.
# Usage: bash scripts/check_pytorch_weights.sh   (from anywhere; env FIGURES_VENV overrides the venv)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib/figures_venv.sh
ensure_figures_venv check_pytorch_weights
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

cargo build --release --quiet -p trainer --bin trainer --example controller_outputs
target=${CARGO_TARGET_DIR:-target}
tiny=(--set max_updates=4 --set validate_every=2 --set batch_size=8 --set validation_trials=16
    --set reach_steps=20 --set hold_steps=20 --out "$TMP/runs")
runs=()
for args in "configs/monolithic.toml" "configs/bilateral.toml" \
    "configs/bilateral_cc.toml --set delay_steps=0" "configs/bilateral_cc.toml --set delay_steps=5"; do
    read -r -a extra <<< "$args"
    dir=$("$target/release/trainer" --config "${extra[@]}" "${tiny[@]}" 2> "$TMP/train.log") ||
        { cat "$TMP/train.log"; exit 1; }
    runs+=("$dir")
done
# One landed run per model family and delay, if any.
declare -A seen=()
for dir in results/*/runs/*/; do
    [ -e "$dir/best.safetensors" ] || continue
    family=$(basename "$dir" | sed 's/-lam.*//')
    [ -n "${seen[$family]:-}" ] && continue
    seen[$family]=1
    runs+=("${dir%/}")
done

passed=0
failed=0
for dir in "${runs[@]}"; do
    out="$TMP/$(basename "$dir").json"
    "$target/release/examples/controller_outputs" "$dir" "$out" 2> /dev/null
    if "$VENV/bin/python" scripts/pytorch_weights.py "$dir" "$out"; then
        passed=$((passed + 1))
    else
        failed=$((failed + 1))
    fi
done
echo "check_pytorch_weights: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
