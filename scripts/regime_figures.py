#!/usr/bin/env python3
"""The energy-regime figures of docs/regime.md, from the committed Parquet files.

Reads ``RESULTS/metrics.parquet`` (the regime sweep, ``init = "pytorch"``), ``RESULTS/open_loop.parquet``
(``analysis open-loop``), ``DEFAULT/metrics.parquet`` (the default-init sweep) and the study's Table 1
energies from ``docs/study_numbers.toml``, and writes, as PNG into ``--out`` (default
``RESULTS/figures``), the two figures the page links (``analysis::report::regime::FIGURES``):

* ``energy_distributions``: every run's evaluated energy (log scale) per variant under each
  initialisation, with the study's mean and mean + SD per column (its mean − SD is below 0);
* ``hold_variance_energy``: hold variance against energy (log-log): the open-loop zero-torque
  commands per k (means over seeds), the trained runs of both initialisations, the hold threshold and
  the study's column energies.

Every run is its (``id``, ``none``) row. Usage:
``python scripts/regime_figures.py [--results results/regime] [--default results/reduced_5000] [--out DIR]``
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from figures import HOLD_VARIANCE_THRESHOLD_M2, PNG_DPI

# The variants in the pages' order, and the study column each stands beside.
VARIANTS = (
    ("bilateral_cc", 0, "Bi w/ CC, δ=0", "Bi w/ CC, d=0"),
    ("bilateral_cc", 5, "Bi w/ CC, δ=5", "Bi w/ CC, d>0"),
    ("bilateral_cc", 10, "Bi w/ CC, δ=10", "Bi w/ CC, d>0"),
    ("bilateral_cc", 20, "Bi w/ CC, δ=20", "Bi w/ CC, d>0"),
    ("bilateral", None, "Bi w/o CC", "Bi w/o CC"),
    ("monolithic", None, "Monolithic", "Monolithic"),
)
INITS = (("motornet (default)", "tab:blue", "o"), ("pytorch", "tab:red", "^"))


def headline(path: Path) -> pd.DataFrame:
    """The (``id``, ``none``) rows of a ``metrics.parquet``."""
    rows = pd.read_parquet(path)
    return rows[(rows["condition"] == "id") & (rows["lesion"] == "none")].copy()


def of_variant(rows: pd.DataFrame, model: str, delay: int | None) -> pd.DataFrame:
    sel = rows[rows["model"] == model]
    if delay is not None:
        sel = sel[sel["delay_steps"] == delay]
    return sel


def study_energies(path: Path) -> dict[str, tuple[float, float]]:
    """The study's Table 1 energy per column: (mean, sd)."""
    with path.open("rb") as f:
        table = tomllib.load(f)["table1"]["energy"]
    return {e["column"]: (float(e["mean"]), float(e["sd"])) for e in table}


def energy_figure(default: pd.DataFrame, regime: pd.DataFrame, study: dict[str, tuple[float, float]]) -> Figure:
    """Every run's energy per variant and initialisation, and the study's mean ± SD per column."""
    fig = Figure(figsize=(8, 4))
    ax = fig.add_subplot()
    rng = np.random.default_rng(0)
    labels = []
    for i, (model, delay, label, column) in enumerate(VARIANTS):
        labels.append(label)
        for j, (init, rows) in enumerate(zip(INITS, (default, regime), strict=True)):
            name, color, marker = init
            values = of_variant(rows, model, delay)["energy"].dropna().to_numpy(dtype=float)
            x = i + (j - 0.5) * 0.3 + rng.uniform(-0.06, 0.06, values.size)
            ax.scatter(x, values, s=12, color=color, marker=marker, alpha=0.7, label=name if i == 0 else None)
        mean, sd = study[column]
        # Every study column has SD > mean: a log axis cannot show mean − SD < 0, so the bar
        # goes up only.
        ax.errorbar([i + 0.35], [mean], yerr=[[0.0], [sd]], fmt="s", color="black",
                    capsize=3, label="study, mean and mean + SD (mean − SD < 0)" if i == 0 else None)
    ax.set_yscale("log")
    ax.set_xticks(range(len(labels)), labels, fontsize=8)
    ax.set_ylabel("energy (Σ over the 12 muscles of u², per step)")
    ax.set_title("Evaluated energy per run (id, intact)")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def hold_figure(default: pd.DataFrame, regime: pd.DataFrame, open_loop: pd.DataFrame,
                study: dict[str, tuple[float, float]]) -> Figure:
    """Hold variance against energy: open-loop per k, trained runs per initialisation, marks."""
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    cells = open_loop.groupby(["noise_k", "energy_target"], as_index=False)[["energy", "hold_variance_m2"]].mean()
    for k, of_k in cells.groupby("noise_k"):
        of_k = of_k.sort_values("energy")
        ax.plot(of_k["energy"], of_k["hold_variance_m2"], color="gray", lw=1,
                ls={0.0: "-", 0.1: "--", 0.2: ":"}.get(k, "-."), label=f"open-loop, k = {k:g}")
    for (name, color, marker), rows in zip(INITS, (default, regime), strict=True):
        ax.scatter(rows["energy"], rows["hold_variance_m2"], s=14, color=color, marker=marker, alpha=0.7,
                   label=f"trained, {name}")
    ax.axhline(HOLD_VARIANCE_THRESHOLD_M2, color="green", lw=1,
               label=f"hold threshold {HOLD_VARIANCE_THRESHOLD_M2:g} m²")
    for i, (mean, _) in enumerate(sorted(set(study.values()))):
        ax.axvline(mean, color="black", lw=0.6, alpha=0.5, label="study's column energies" if i == 0 else None)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("energy (Σ over the 12 muscles of u², per step)")
    ax.set_ylabel("hold variance (m²)")
    ax.set_title("Hold variance against energy (id, intact)")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("results/regime"))
    parser.add_argument("--default", type=Path, default=Path("results/reduced_5000"))
    parser.add_argument("--study", type=Path, default=Path("docs/study_numbers.toml"))
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    matplotlib.use("Agg")
    out = args.out or args.results / "figures"
    out.mkdir(parents=True, exist_ok=True)
    default = headline(args.default / "metrics.parquet")
    regime = headline(args.results / "metrics.parquet")
    open_loop = pd.read_parquet(args.results / "open_loop.parquet")
    study = study_energies(args.study)
    for stem, fig in (
        ("energy_distributions", energy_figure(default, regime, study)),
        ("hold_variance_energy", hold_figure(default, regime, open_loop, study)),
    ):
        path = out / f"{stem}.png"
        fig.savefig(path, format="png", dpi=PNG_DPI)
        print(path)


if __name__ == "__main__":
    main()
