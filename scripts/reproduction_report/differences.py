"""The section "What differs from the study": grid, update cap, hardware, the project's choices."""

from __future__ import annotations

import pandas as pd

from .claims import DPOS_LABEL
from .inputs import Inputs
from .study import Study
from .sweep import still_learning, update_cap
from .tables import table_row
from .text import klist


def section_differences(inputs: Inputs, study: Study, runs: pd.DataFrame) -> str:
    metrics = inputs.metrics
    lams = sorted(metrics["energy_lambda"].unique())
    ks = sorted(metrics["noise_k"].unique())
    seeds = metrics["seed"].nunique()
    design = study.design
    cap, _ = update_cap(inputs, runs)
    table1 = inputs.tables["table1"]
    row = table_row(table1, "success_rate", DPOS_LABEL)
    settings = 0 if row is None else int(row["n"])
    lines = ["## What differs from the study", ""]
    cap_text = f"{cap} updates" if cap is not None else "unknown"
    lines += [
        (
            f"- Grid: λ ∈ {klist(lams)} here, {klist(design['energy_lambda'])} in the study; "
            f"k ∈ {klist(ks)} here, {klist(design['noise_k'])} in the study; {seeds} seed(s) here, "
            f"{design['seeds']} in the study. {len(runs)} runs here against {design['runs']}; {settings} "
            f"matched settings per column against {design['matched_settings_per_column']}, so the paired "
            "tests have less power and each cell of a heat map is a mean over few seeds."
        ),
        (
            f"- Update cap: {cap_text} here; the protocol's default is {study.max_updates_default} "
            "(docs/protocol.md §3, this project's choice). Runs stopped by the cap were evaluated with the best "
            "parameters found until then." + still_learning(runs)
        ),
        (
            "- Hardware: CPUs here, single-threaded runs in float32 (candle); the study trained on "
            f"{study.source['hardware']}."
        ),
        (
            "- Where the study is silent, this project's documented choices apply (docs/protocol.md, marked "
            "**choice**): trial lengths, hold-force sampling, sensory delays, the resting hand's loss term, "
            "loss normalisation, gradient clipping, truncation at the controller, early-stopping values, "
            "the δ = 0 lag of one step."
        ),
        "- The study's numbers are compared as published; no number here was tuned toward them.",
    ]
    lines.append("")
    return "\n".join(lines)
