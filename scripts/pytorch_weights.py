#!/usr/bin/env python3
"""Replay a run's ``best.safetensors`` with PyTorch's documented ``GRUCell`` equations, in numpy.

This is what a PyTorch user of the weights computes; it shares no code with the project. For a run
directory it reads ``config.toml`` (model, delay_steps) and ``best.safetensors`` (with the
``safetensors`` package's numpy loader, no PyTorch), feeds the inputs recorded in the JSON written
by ``cargo run --release --example controller_outputs -- RUN_DIR OUT.json`` and compares the
commands with the ones the Rust controller wrote there.

PyTorch's ``torch.nn.GRUCell`` (gate order r, z, n in ``weight_ih`` / ``weight_hh`` rows)::

    r = σ(W_ir x + b_ir + W_hr h + b_hr)
    z = σ(W_iz x + b_iz + W_hz h + b_hz)
    n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
    h' = (1 − z) ⊙ n + z ⊙ h

The models (docs/protocol.md §2): monolithic u = σ(W h + b); bilateral u = σ(W_L h_L + W_R h_R + b);
with the channel each hemisphere's GRU reads [x(t); c(t)], c_L(t) = W_{R→L} h_R(t − ℓ) and
c_R(t) = W_{L→R} h_L(t − ℓ), ℓ = max(δ, 1), hidden states before t = 0 zero.

Usage: python scripts/pytorch_weights.py RUN_DIR OUTPUTS.json [--tolerance 1e-5]
Exit status: 0 when every command agrees within the tolerance (absolute), 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file


def sigmoid(v: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-v))


def gru_cell(w: dict[str, np.ndarray], prefix: str, x: np.ndarray, h: np.ndarray) -> np.ndarray:
    """One ``torch.nn.GRUCell`` step for a batch: x (B, in), h (B, H) -> h' (B, H)."""
    gi = x @ w[f"{prefix}.weight_ih"].T + w[f"{prefix}.bias_ih"]
    gh = h @ w[f"{prefix}.weight_hh"].T + w[f"{prefix}.bias_hh"]
    i_r, i_z, i_n = np.split(gi, 3, axis=1)
    h_r, h_z, h_n = np.split(gh, 3, axis=1)
    r = sigmoid(i_r + h_r)
    z = sigmoid(i_z + h_z)
    n = np.tanh(i_n + r * h_n)
    return (1.0 - z) * n + z * h


def commands(w: dict[str, np.ndarray], model: str, delay: int | None, inputs: np.ndarray) -> np.ndarray:
    """u(t) for inputs (T, B, 34) from the zero state: (T, B, 12)."""
    steps, batch, _ = inputs.shape
    out = []
    if model == "monolithic":
        h = np.zeros((batch, w["gru.weight_hh"].shape[1]))
        for x in inputs:
            h = gru_cell(w, "gru", x, h)
            out.append(sigmoid(h @ w["readout.weight"].T + w["readout.bias"]))
        return np.stack(out)
    hidden = w["gru_left.weight_hh"].shape[1]
    h_left = np.zeros((batch, hidden))
    h_right = np.zeros((batch, hidden))
    lag = None if delay is None else max(delay, 1)
    # history[k] = (h_L, h_R) after step k − 1; the first ℓ entries are the zero states before t = 0.
    history = [(h_left, h_right)] * (lag or 0)
    for t, x in enumerate(inputs):
        if lag is None:
            x_left = x_right = x
        else:
            old_left, old_right = history[t]  # the states of step t − ℓ
            x_left = np.concatenate([x, old_right @ w["channel_right_to_left.weight"].T], axis=1)
            x_right = np.concatenate([x, old_left @ w["channel_left_to_right.weight"].T], axis=1)
        h_left, h_right = gru_cell(w, "gru_left", x_left, h_left), gru_cell(w, "gru_right", x_right, h_right)
        history.append((h_left, h_right))
        logits = h_left @ w["readout_left.weight"].T + h_right @ w["readout_right.weight"].T + w["readout.bias"]
        out.append(sigmoid(logits))
    return np.stack(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Replay best.safetensors with PyTorch's GRUCell equations in numpy.")
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("outputs", type=Path, help="JSON written by the controller_outputs example")
    parser.add_argument("--tolerance", type=float, default=1e-5, help="absolute tolerance on u (default 1e-5)")
    args = parser.parse_args(argv)
    try:
        config = tomllib.loads((args.run_dir / "config.toml").read_text())
        weights = {k: v.astype(np.float64) for k, v in load_file(args.run_dir / "best.safetensors").items()}
        recorded = json.loads(args.outputs.read_text())
    except (OSError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    model, delay = config["model"], config.get("delay_steps")
    if (recorded["model"], recorded["delay_steps"]) != (model, delay):
        print(f"error: {args.outputs} is of {recorded['model']} δ={recorded['delay_steps']}, the run of {model} δ={delay}", file=sys.stderr)
        return 2
    inputs = np.asarray(recorded["inputs"], dtype=np.float32).astype(np.float64)
    ours = np.asarray(recorded["commands"], dtype=np.float64)
    theirs = commands(weights, model, delay, inputs)
    error = float(np.max(np.abs(ours - theirs)))
    verdict = "agree" if error <= args.tolerance else "DISAGREE"
    print(
        f"{args.run_dir.name}: {model}" + (f" δ={delay}" if delay is not None else "")
        + f", {len(weights)} tensors, {inputs.shape[0]} steps × {inputs.shape[1]} trials: "
        f"max |u_rust − u_numpy| = {error:.3g} ({verdict}, tolerance {args.tolerance:g})"
    )
    return 0 if error <= args.tolerance else 1


if __name__ == "__main__":
    raise SystemExit(main())
