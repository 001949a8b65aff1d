"""Selections and per-noise-level means of ``metrics.parquet`` rows."""

from __future__ import annotations

import math

import pandas as pd

import figures as fg

from .tables import CONSISTENCY_REL_TOLERANCE


def headline_rows(metrics: pd.DataFrame) -> pd.DataFrame:
    """The (id, none) rows: one per run."""
    return metrics[(metrics["condition"] == "id") & (metrics["lesion"] == "none")]


def by_k(metrics: pd.DataFrame, column: fg.Column, condition: str = "id") -> pd.DataFrame:
    """Per noise_k: mean SR, p_reach (mean of left/right), p_hold and the number of matched settings,
    over λ and seed of ``column``'s (condition, none) rows; index noise_k ascending."""
    names = ("success_rate", "p_reach_left", "p_reach_right", "p_hold_left", "p_hold_right")
    values = fg.column_values(metrics, column, condition, metric_names=names)
    if values.empty:
        return pd.DataFrame(columns=["success_rate", "p_reach", "p_hold", "n"])
    values = values.assign(
        p_reach=(values["p_reach_left"] + values["p_reach_right"]) / 2,
        p_hold=(values["p_hold_left"] + values["p_hold_right"]) / 2,
    )
    grouped = values.groupby("noise_k", sort=True)
    out = grouped[["success_rate", "p_reach", "p_hold"]].mean()
    out["n"] = grouped.size()
    return out


def at_k(frame: pd.DataFrame, k: float, name: str) -> float:
    """``frame[name]`` at noise scale k (matched with a relative tolerance), NaN when absent."""
    for level in frame.index:
        if math.isclose(float(level), k, rel_tol=CONSISTENCY_REL_TOLERANCE, abs_tol=0.0) or level == k:
            return float(frame.at[level, name])
    return math.nan
