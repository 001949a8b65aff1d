"""The section "What the cap changed": the same runs at a lower update cap (``--capped``) paired
with the runs here; descriptive."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from .error import ReportError
from .inputs import Inputs
from .metrics_rows import headline_rows
from .sweep import variant_of, variant_order
from .text import md_table, num, pct, pp, rel


PAIR_KEYS = ["model", "delay_steps", "energy_lambda", "noise_k", "seed"]  # one run across caps
NO_DELAY = -1  # delay_steps of the models without a channel, for pairing (null does not join)


def _per_run(metrics: pd.DataFrame, curves: pd.DataFrame | None, where: str) -> pd.DataFrame:
    """One row per run: the pairing keys, run_id, status, SR of its (id, none) row, and its last
    update in ``curves`` (NaN without curves). Raises when two runs share the pairing keys."""
    rows = headline_rows(metrics)[[*PAIR_KEYS, "run_id", "status", "success_rate"]].copy()
    rows["delay_steps"] = rows["delay_steps"].fillna(NO_DELAY).astype(int)
    clash = rows[rows.duplicated(PAIR_KEYS, keep=False)]
    if not clash.empty:
        raise ReportError(f"{where}: runs share (model, δ, λ, k, seed): {sorted(clash['run_id'])}")
    last = curves.groupby("run_id")["update"].max() if curves is not None else pd.Series(dtype=float)
    rows["last_update"] = rows["run_id"].map(last).astype(float)
    return rows


def cap_pairs(inputs: Inputs) -> tuple[pd.DataFrame, int, int]:
    """The runs of ``inputs`` paired with the same runs of ``inputs.capped`` (matched on
    :data:`PAIR_KEYS`; run ids differ since the id's hash covers max_updates): columns
    ``*_capped`` and ``*_converged`` and ``variant``; plus the run counts of each side."""
    capped = _per_run(inputs.capped.metrics, inputs.capped.curves, str(inputs.capped.results_dir))
    here = _per_run(inputs.metrics, inputs.curves, str(inputs.results_dir))
    pairs = capped.merge(here, on=PAIR_KEYS, how="inner", suffixes=("_capped", "_converged"))
    pairs["variant"] = [
        variant_of(m, None if d == NO_DELAY else d) for m, d in zip(pairs["model"], pairs["delay_steps"], strict=True)
    ]
    return pairs.sort_values("run_id_converged"), len(capped), len(here)


def _cap_row(label: str, sel: pd.DataFrame) -> list[str]:
    diff = sel["success_rate_converged"] - sel["success_rate_capped"]
    return [
        label,
        str(len(sel)),
        pct(sel["success_rate_capped"].mean()),
        pct(sel["success_rate_converged"].mean()),
        pp(diff.mean()),
        f"{int((diff > 0).sum())} of {len(sel)}",
        num(sel["last_update_capped"].mean(), ".0f"),
        num(sel["last_update_converged"].mean(), ".0f"),
        str(int((sel["status_converged"] == "early_stopped").sum())),
    ]


def section_cap(inputs: Inputs, out_dir: Path) -> str:
    """SR at the lower cap (``--capped``) against SR here, paired by run, per variant; descriptive."""
    pairs, n_capped, n_here = cap_pairs(inputs)
    capped_rel = rel(inputs.capped.results_dir, out_dir)
    lines = ["## What the cap changed", ""]
    lines.append(
        f"The same runs at a lower update cap, in [`{capped_rel}`]({capped_rel}), and here, paired by run: "
        "matched on (model, δ, λ, k, seed), since the run ids differ (their hash covers `max_updates`). "
        "SR from each run's (id, none) row; updates trained: the last update in each run's curves. "
        "Means over the pairs; the difference is SR here minus SR at the lower cap. Descriptive: no test."
    )
    lines.append("")
    if len(pairs) < n_capped:
        lines.append(
            f"Partial: {len(pairs)} of the {n_capped} runs at the lower cap have a counterpart here "
            f"({n_here} runs here); the other {n_capped - len(pairs)} are not in these results yet."
        )
    else:
        lines.append(f"Every one of the {n_capped} runs at the lower cap has a counterpart here ({n_here} runs here).")
    lines.append("")
    if pairs.empty:
        return "\n".join(lines)
    headers = ["variant", "pairs", "SR, lower cap", "SR here", "mean paired difference", "higher here",
               "mean updates, lower cap", "mean updates here", "early stopped here"]
    rows = [_cap_row(v, pairs[pairs["variant"] == v]) for v in variant_order() if (pairs["variant"] == v).any()]
    rows.append(_cap_row("all", pairs))
    lines.append(md_table(headers, rows))
    lines.append("")
    return "\n".join(lines)
