#!/usr/bin/env python3
"""The study's figures (docs/protocol.md §6) from the merged results.

Reads, from one results directory (default ``results/``):

* ``metrics.parquet``: one row per (run, condition, lesion), written by ``analysis merge``;
* ``curves.parquet``: one row per validation of a run;
* ``trajectories.parquet``: a few evaluation trials of trained runs (world frame, metres).

and writes every figure as PNG and SVG into ``--out`` (default ``DIR/figures``). Each figure is an
importable function that takes data frames and returns a :class:`matplotlib.figure.Figure` (no
pyplot state), so ``notebooks/figures.ipynb`` calls the same code. :func:`manifest` lists the
files :func:`make_figures` promises for a given results set; a figure whose inputs are missing
(no trajectories, a model absent, no rows at a condition) is left out of both, with a printed note.

The study's columns (docs/protocol.md §6), on the (``id``, ``none``) rows unless a figure says otherwise:

* ``Bi w/ CC, d>0``: bilateral_cc averaged over delta in {5, 10, 20} steps within each matched
  setting (energy_lambda, noise_k, seed), over the deltas present (a setting with fewer than three
  is *partial* and flagged with a dagger);
* ``Bi w/ CC, d=0``, ``Bi w/o CC`` (bilateral), ``Monolithic``.

"Every figure again per individual delta" uses the column set :data:`PER_DELTA_COLUMNS`: one column
per delta (0, 5, 10, 20 steps = 0-200 ms) beside Bi w/o CC and Monolithic; those files end in
``_per_delta``. The monolithic diagnostics and the task layout have no delta and exist once.

Usage: ``python scripts/figures.py [--results DIR] [--out DIR]``
"""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
from matplotlib.figure import Figure  # figures are built without pyplot: no backend, no global state
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

sys.path.insert(0, str(Path(__file__).resolve().parent / "lib"))
import schemas  # noqa: E402  the column lists, one place

# ---- published constants used by the drawings --------------------------------------------------
TARGET_RADIUS_M = 0.08  # reach targets 0.08 m from the start [paper, docs/protocol.md §3]
OOD_TARGET_RADIUS_M = 0.16  # reach16 condition: targets at 0.16 m [docs/protocol.md §5]
N_TARGETS = 8  # eight targets evenly spaced on the circle [paper, docs/protocol.md §3]
REACH_TOLERANCE_M = 0.02  # reach success: final distance < 0.02 m [paper, docs/protocol.md §5]
HOLD_VARIANCE_THRESHOLD_M2 = 2.5e-5  # hold success: Var_t(x) + Var_t(y) < 2.5e-5 m² [docs/protocol.md §5]
DELTAS_POSITIVE = (5, 10, 20)  # delays averaged into "Bi w/ CC, d>0" (steps of 10 ms) [paper]
ALL_DELTAS = (0, 5, 10, 20)  # delays of the sweep (steps of 10 ms) [paper, docs/protocol.md §4]
STEP_MS = 10  # one step is dt = 0.01 s [docs/protocol.md §1]

FIGURE_FORMATS = ("png", "svg")
PNG_DPI = 130

# ---- schemas (every column of the Rust writer's files, from crates/analysis/schemas.json via
# scripts/lib/schemas.py; extra columns are allowed) ---------------------------------------------
RUN_KEYS = schemas.RUN_KEYS
METRICS_COLUMNS = schemas.columns("metrics")
CURVES_COLUMNS = schemas.columns("curves")
TRAJECTORIES_COLUMNS = schemas.columns("trajectories")
SCHEMAS = {
    "metrics": METRICS_COLUMNS,
    "curves": CURVES_COLUMNS,
    "trajectories": TRAJECTORIES_COLUMNS,
}

# Axis labels with units, one place.
LABELS = {
    "success_rate": "success rate SR (fraction)",
    "energy": "energy (Σ over 12 muscles of u², mean over steps)",
    "cci": "co-contraction index CCI (0–1)",
    "ci": "contralaterality index CI (−1…1)",
    "ddi": "double-dissociation index DDI (−1…1)",
    "hold_variance_m2": "hold variance Var(x)+Var(y) (m²)",
    "noise_k": "motor-noise scale k (dimensionless)",
    "energy_lambda": "energy weight λ (m)",
    "update": "update (one reach + one hold batch)",
    "val_loss": "validation loss L_reach + L_hold (m)",
    "val_success_rate": "validation SR (fraction)",
}


class SchemaError(ValueError):
    """A results file lacks columns the figures need."""


# ---- the study's columns -----------------------------------------------------------------------
@dataclass(frozen=True)
class Column:
    """One column of the study: a model and, for bilateral_cc, the delays it averages.

    ``deltas`` is None for the models without a channel. With several deltas, every metric is
    averaged over them within each matched setting (energy_lambda, noise_k, seed)."""

    label: str
    model: str
    deltas: tuple[int, ...] | None
    color: str

    @property
    def wrapped(self) -> str:
        """The label on two lines, for crowded tick labels."""
        return self.label.replace(", ", ",\n")

    def select(self, frame: pd.DataFrame) -> pd.DataFrame:
        """The rows of ``frame`` (any table with ``model`` and ``delay_steps``) of this column."""
        rows = frame["model"] == self.model
        if self.deltas is not None:
            rows &= frame["delay_steps"].isin(self.deltas)
        return frame[rows]


MONOLITHIC = Column("Monolithic", "monolithic", None, "#7f7f7f")
BILATERAL = Column("Bi w/o CC", "bilateral", None, "#1f77b4")
CC_D0 = Column("Bi w/ CC, d=0", "bilateral_cc", (0,), "#ff7f0e")
CC_DPOS = Column("Bi w/ CC, d>0", "bilateral_cc", DELTAS_POSITIVE, "#2ca02c")
STUDY_COLUMNS = (CC_DPOS, CC_D0, BILATERAL, MONOLITHIC)
"""The study's four columns, in the study's order (docs/protocol.md §6)."""

_DELTA_COLORS = {0: "#ff7f0e", 5: "#2ca02c", 10: "#17becf", 20: "#9467bd"}
PER_DELTA_COLUMNS = tuple(
    Column(f"Bi w/ CC, δ={d} ({d * STEP_MS} ms)", "bilateral_cc", (d,), _DELTA_COLORS[d]) for d in ALL_DELTAS
) + (BILATERAL, MONOLITHIC)
"""One column per delay beside the two channel-less models ("every figure per individual δ")."""

COLUMN_SETS = {"study": STUDY_COLUMNS, "per_delta": PER_DELTA_COLUMNS}


# ---- loading -----------------------------------------------------------------------------------
@dataclass
class Results:
    """The merged results; a table is None when its file is absent."""

    metrics: pd.DataFrame | None
    curves: pd.DataFrame | None
    trajectories: pd.DataFrame | None
    notes: list[str]


def check_schema(name: str, frame: pd.DataFrame) -> None:
    """Raise :class:`SchemaError` naming the table and the missing columns, if any."""
    missing = [c for c in SCHEMAS[name] if c not in frame.columns]
    if missing:
        raise SchemaError(f"{name}.parquet lacks columns {missing}; has {list(frame.columns)}")


def read_parquet(path: str | Path) -> pd.DataFrame:
    """One Parquet file as a data frame, read and converted on the calling thread only.

    pyarrow's thread pools can abort the interpreter at exit ("terminate called without an active
    exception", apache/arrow#34314; seen here once in seven runs with ``pandas.read_parquet``); the
    results are small, so no threads are used."""
    return pq.read_table(str(path), use_threads=False).to_pandas(use_threads=False)


def load_results(directory: str | Path) -> Results:
    """Read the three Parquet files of a results directory (absent files become None + a note).

    Nullable integer columns (``delay_steps``, ``target_index``) arrive as float with NaN for null.

    Raises :class:`SchemaError` when a present file lacks a needed column."""
    directory = Path(directory)
    tables: dict[str, pd.DataFrame | None] = {}
    notes: list[str] = []
    for name in SCHEMAS:
        path = directory / f"{name}.parquet"
        if not path.exists():
            tables[name] = None
            notes.append(f"no {path}: the figures that need {name} are skipped")
            continue
        frame = read_parquet(path)
        check_schema(name, frame)
        tables[name] = frame
    return Results(tables["metrics"], tables["curves"], tables["trajectories"], notes)


# Metrics that are fractions of trials: their axes always span [0, 1] (plus a little headroom for
# error bars), so a figure of all-zero rates does not zoom into ±0.04.
RATE_METRICS = frozenset(
    {"success_rate", "val_success_rate", "p_reach_left", "p_reach_right", "p_hold_left", "p_hold_right"}
)


def keep_rate_on_unit_interval(ax, metric: str) -> None:
    """Set the y-axis of a rate metric (:data:`RATE_METRICS`) to [0, 1.05]; others are left alone."""
    if metric in RATE_METRICS:
        ax.set_ylim(0.0, 1.05)


# ---- aggregation (pure functions, checked by hand-computed cases in scripts/tests/test_figures.py) ----------
def column_values(
    metrics: pd.DataFrame,
    column: Column,
    condition: str = "id",
    lesion: str = "none",
    metric_names: Sequence[str] = ("success_rate",),
) -> pd.DataFrame:
    """Per matched setting, the column's metric values on the (condition, lesion) rows.

    Returns one row per (energy_lambda, noise_k, seed) with the requested metrics (means over the
    column's deltas, nulls skipped), ``n_delta`` (how many of the column's variants had a row) and
    ``partial`` (True when a multi-delta column is missing some delta in that setting); sorted by
    the setting. Empty when the column has no such rows."""
    rows = column.select(metrics)
    rows = rows[(rows["condition"] == condition) & (rows["lesion"] == lesion)]
    keys = ["energy_lambda", "noise_k", "seed"]
    if rows.empty:
        return pd.DataFrame(columns=keys + list(metric_names) + ["n_delta", "partial"])
    grouped = rows.groupby(keys, sort=True)
    out = grouped[list(metric_names)].mean()
    out["n_delta"] = grouped.size()
    expected = 1 if column.deltas is None else len(column.deltas)
    out["partial"] = out["n_delta"] < expected
    return out.reset_index()


def cell_means(values: pd.DataFrame, metric: str = "success_rate") -> pd.DataFrame:
    """The λ×k table of means over seeds: index energy_lambda (ascending), columns noise_k."""
    return values.pivot_table(
        index="energy_lambda", columns="noise_k", values=metric, aggfunc="mean"
    ).sort_index()


def mean_sd(values: pd.Series) -> tuple[float, float]:
    """Mean and sample standard deviation (n − 1, docs/protocol.md §6); nulls skipped; sd NaN if n < 2."""
    v = values.dropna().astype(float)
    if v.empty:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else math.nan


def status_counts(metrics: pd.DataFrame, column: Column) -> dict[str, int]:
    """Number of distinct runs of the column per status (a diverged run is counted, §5)."""
    runs = column.select(metrics).drop_duplicates("run_id")
    return {str(k): int(v) for k, v in runs["status"].value_counts().sort_index().items()}


def format_number(v: float) -> str:
    """Axis-tick text for grid values: 0 → "0", 1e-4 → "1e-4", 0.05 → "0.05"."""
    if v == 0:
        return "0"
    if abs(v) < 0.01:
        mantissa, exponent = f"{v:.0e}".split("e")
        return f"{mantissa}e{int(exponent)}"
    return f"{v:g}"


def _present(metrics: pd.DataFrame, columns: Sequence[Column], condition: str = "id") -> list[Column]:
    return [c for c in columns if not column_values(metrics, c, condition).empty]


def _column_tick(metrics: pd.DataFrame, column: Column, values: pd.DataFrame) -> str:
    counts = status_counts(metrics, column)
    diverged = counts.get("diverged", 0)
    text = f"{column.wrapped}\nn={len(values)}"
    if diverged:
        text += f", {diverged} run(s) diverged"
    n_partial = int(values["partial"].sum()) if "partial" in values else 0
    if n_partial:
        text += f"\n{n_partial} partial†"
    return text


def _new_figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), layout="constrained")


# ---- figures: geometry -------------------------------------------------------------------------
def _start_rows(trajectories: pd.DataFrame) -> pd.DataFrame:
    """Step-0 rows (state after reset) of the first trial of the first run: one row per hand."""
    first_run = min(trajectories["run_id"].unique())
    rows = trajectories[(trajectories["run_id"] == first_run) & (trajectories["step"] == 0)]
    first_trial = rows["trial"].min()
    return rows[rows["trial"] == first_trial].sort_values("hand")


def fig_task_layout(trajectories: pd.DataFrame) -> Figure:
    """Both arms at the start posture (from the trajectories' step-0 shoulder, elbow and hand points),
    the 8 targets at 0.08 m around each start with their 0.02 m tolerance circles, and (dashed) the
    0.16 m ring of the reach16 condition. World frame, metres."""
    fig = _new_figure(8.0, 5.6)
    ax = fig.add_subplot()
    start = _start_rows(trajectories)
    for _, row in start.iterrows():
        color = "#1f77b4" if row["hand"] == "left" else "#d62728"
        xs = [row["shoulder_x_m"], row["elbow_x_m"], row["hand_x_m"]]
        ys = [row["shoulder_y_m"], row["elbow_y_m"], row["hand_y_m"]]
        ax.plot(xs, ys, "-", color=color, lw=4, solid_capstyle="round", label=f"{row['hand']} arm")
        ax.plot(xs[:2], ys[:2], "o", color="k", ms=6)
        ax.plot(xs[2], ys[2], "s", color=color, ms=7, mec="k")
        cx, cy = row["hand_x_m"], row["hand_y_m"]
        ax.add_patch(Circle((cx, cy), OOD_TARGET_RADIUS_M, fill=False, ls="--", lw=0.8, ec="0.6"))
        for i in range(N_TARGETS):
            angle = 2 * math.pi * i / N_TARGETS
            tx = cx + TARGET_RADIUS_M * math.cos(angle)
            ty = cy + TARGET_RADIUS_M * math.sin(angle)
            ax.add_patch(Circle((tx, ty), REACH_TOLERANCE_M, fill=True, fc=color, alpha=0.15, ec=color))
            ax.plot(tx, ty, "+", color=color, ms=6)
        ax.add_patch(Circle((cx, cy), REACH_TOLERANCE_M, fill=False, ec="k", lw=0.8, ls=":"))
    ax.plot([], [], "o", color="k", label="shoulder, elbow joints")
    ax.plot([], [], "+", color="k", label=f"{N_TARGETS} targets at {TARGET_RADIUS_M} m")
    ax.add_patch(
        Circle((math.nan, math.nan), 0.01, fc="0.7", alpha=0.4, label=f"tolerance r = {REACH_TOLERANCE_M} m")
    )
    ax.plot([], [], "--", color="0.6", lw=0.8, label=f"reach16 ring ({OOD_TARGET_RADIUS_M} m)")
    ax.set_aspect("equal")
    ax.set_xlim(-0.65, 0.65)
    ax.set_ylim(-0.05, 0.7)
    ax.set_xlabel("x (m, world frame)")
    ax.set_ylabel("y (m, world frame)")
    ax.set_title("Task layout: both arms at the start posture θ = (π/4, π/2)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=8, ncol=3)
    ax.grid(alpha=0.3)
    return fig


def _pick_run(trajectories: pd.DataFrame, column: Column) -> str | None:
    rows = column.select(trajectories)
    if rows.empty:
        return None
    order = rows.drop_duplicates("run_id").sort_values(
        ["energy_lambda", "noise_k", "seed", "delay_steps", "run_id"]
    )
    return str(order["run_id"].iloc[0])


def hand_path_runs(trajectories: pd.DataFrame, columns: Sequence[Column]) -> list[tuple[Column, str]]:
    """(column, run_id) for every column with trajectories: the first run by (λ, k, seed, δ, id)."""
    picked = []
    for column in columns:
        run = _pick_run(trajectories, column)
        if run is not None:
            picked.append((column, run))
    return picked


def figure_trajectory_runs(trajectories: pd.DataFrame) -> list[str]:
    """The runs whose trajectories a figure draws: the first run (the task layout's start posture)
    and every study and per-δ column's hand-path run. Drawn from these runs' rows alone, every figure
    is the one drawn from all rows (``scripts/trim_trajectories.py`` keeps just them)."""
    if trajectories.empty:
        return []
    runs = {str(min(trajectories["run_id"].unique()))}
    for columns in (STUDY_COLUMNS, PER_DELTA_COLUMNS):
        runs.update(run for _, run in hand_path_runs(trajectories, columns))
    return sorted(runs)


def fig_hand_paths(trajectories: pd.DataFrame, columns: Sequence[Column] = STUDY_COLUMNS) -> Figure:
    """Hand paths of one trained run per column (figure columns) and arm (rows: left hand, right
    hand): every reach trial in which that hand is active, coloured by target index, with the
    target's 0.02 m tolerance circle and a dot at the final position; in grey the same hand's path
    while it rests (trials of the other hand). World frame, metres, each panel centred on the
    hand's start (step-0 position)."""
    picked = hand_path_runs(trajectories, columns)
    if not picked:
        raise ValueError("no trajectories of any requested column")
    fig = _new_figure(2.9 * len(picked) + 0.8, 6.6)
    axes = fig.subplots(2, len(picked), squeeze=False)
    cmap = matplotlib.colormaps["hsv"]
    half_width = TARGET_RADIUS_M + 1.6 * REACH_TOLERANCE_M
    for j, (column, run) in enumerate(picked):
        run_rows = trajectories[(trajectories["run_id"] == run) & (trajectories["task"] == "reach")]
        key = run_rows.iloc[0]
        for i, hand in enumerate(("left", "right")):
            ax = axes[i, j]
            rows = run_rows[run_rows["hand"] == hand]
            start = rows[rows["step"] == 0].iloc[0]
            for _, trial_rows in rows.groupby("trial"):
                trial_rows = trial_rows.sort_values("step")
                active = (hand == "left") == bool(trial_rows["left_active"].iloc[0])
                if not active:
                    ax.plot(trial_rows["hand_x_m"], trial_rows["hand_y_m"], "-", color="0.5", lw=0.6)
                    continue
                color = cmap(int(trial_rows["target_index"].iloc[0]) / N_TARGETS)
                ax.plot(trial_rows["hand_x_m"], trial_rows["hand_y_m"], "-", color=color, lw=1.2)
                ax.plot(
                    trial_rows["hand_x_m"].iloc[-1], trial_rows["hand_y_m"].iloc[-1], "o", color=color, ms=3
                )
                target = (trial_rows["target_x_m"].iloc[0], trial_rows["target_y_m"].iloc[0])
                ax.add_patch(Circle(target, REACH_TOLERANCE_M, fill=False, ec=color, lw=0.8))
            ax.set_xlim(start["hand_x_m"] - half_width, start["hand_x_m"] + half_width)
            ax.set_ylim(start["hand_y_m"] - half_width, start["hand_y_m"] + half_width)
            ax.set_aspect("equal")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            ax.set_xlabel("x (m)", fontsize=8)
            if j == 0:
                ax.set_ylabel(f"{hand} hand\ny (m)", fontsize=8)
        delay = key["delay_steps"]
        delay_text = "" if pd.isna(delay) else f"δ={int(delay)}, "
        axes[0, j].set_title(
            f"{column.wrapped}\n{delay_text}λ={format_number(key['energy_lambda'])}, "
            f"k={format_number(key['noise_k'])}, seed {int(key['seed'])}",
            fontsize=8,
        )
    handles = [Line2D([], [], color=cmap(i / N_TARGETS), label=f"target {i}") for i in range(N_TARGETS)]
    handles.append(Line2D([], [], color="0.5", lw=0.6, label="same hand at rest"))
    fig.legend(handles=handles, loc="outside lower center", ncol=9, fontsize=7)
    fig.suptitle(
        f"Hand paths of a trained run per target (reach; circles: {REACH_TOLERANCE_M} m "
        "tolerance; dots: final position)"
    )
    return fig


# ---- figures: success rates --------------------------------------------------------------------
def _box_with_dots(ax, x: int, values: np.ndarray, color: str, jitter: np.random.Generator, **dot_style) -> None:
    """A box plot of ``values`` at ``x`` (no fliers, filled in ``color``) and every value as a dot,
    jittered by ``jitter``; ``dot_style`` goes to the dots' ``plot``."""
    ax.boxplot(
        [values],
        positions=[x],
        widths=0.5,
        showfliers=False,
        patch_artist=True,
        boxprops={"facecolor": color, "alpha": 0.35},
        medianprops={"color": "k"},
    )
    ax.plot(x + jitter.uniform(-0.15, 0.15, values.size), values, ".", color=color, ms=4, **dot_style)


def fig_sr_box(metrics: pd.DataFrame, columns: Sequence[Column] = STUDY_COLUMNS) -> Figure:
    """Box plot of the per-setting success rate of each column on the (id, none) rows, with every
    setting's value as a dot (deterministic jitter) and the mean as a diamond."""
    present = _present(metrics, columns)
    fig = _new_figure(1.9 * len(present) + 2.0, 4.8)
    ax = fig.add_subplot()
    jitter = np.random.default_rng(0)
    ticks = []
    for i, column in enumerate(present):
        values = column_values(metrics, column)
        sr = values["success_rate"].dropna().to_numpy()
        _box_with_dots(ax, i, sr, column.color, jitter, alpha=0.8)
        mean, sd = mean_sd(values["success_rate"])
        ax.plot(i, mean, "D", color="k", ms=5)
        ax.annotate(f"{mean:.2f}±{sd:.2f}", (i, 1.02), ha="center", fontsize=8)
        ticks.append(_column_tick(metrics, column, values))
    ax.set_xticks(range(len(present)), ticks, fontsize=8)
    ax.set_ylim(-0.02, 1.08)
    ax.set_ylabel(LABELS["success_rate"])
    ax.set_title("Success rate per column (condition id, no lesion; ◆ mean, text mean ± sd)")
    ax.grid(axis="y", alpha=0.3)
    return fig


def _heatmap(
    ax,
    table: pd.DataFrame,
    title: str,
    vmin: float = 0.0,
    vmax: float = 1.0,
    flags: pd.DataFrame | None = None,
):
    image = ax.imshow(
        table.to_numpy(dtype=float), origin="lower", cmap="viridis", vmin=vmin, vmax=vmax, aspect="auto"
    )
    ax.set_xticks(range(table.shape[1]), [format_number(v) for v in table.columns])
    ax.set_yticks(range(table.shape[0]), [format_number(v) for v in table.index])
    for r in range(table.shape[0]):
        for c in range(table.shape[1]):
            value = table.iat[r, c]
            if pd.isna(value):
                text, color = "–", "k"
            else:
                text = f"{value:.2f}"
                color = "k" if value > 0.6 * (vmax - vmin) + vmin else "w"
                if flags is not None and bool(flags.iat[r, c]):
                    text += "†"
            ax.text(c, r, text, ha="center", va="center", color=color, fontsize=9)
    ax.set_xlabel(LABELS["noise_k"])
    ax.set_ylabel(LABELS["energy_lambda"])
    ax.set_title(title, fontsize=9)
    return image


def _per_row(n: int) -> int:
    """Panels per row for ``n`` panels: all on one row up to 4, else rows of 3."""
    return n if n <= 4 else 3


def _panel_grid(fig: Figure, n: int) -> list:
    """``n`` axes on rows of :func:`_per_row` panels; unused trailing axes are removed."""
    per_row = _per_row(n)
    axes = list(fig.subplots(math.ceil(n / per_row), per_row, squeeze=False).ravel())
    for ax in axes[n:]:
        ax.remove()
    return axes[:n]


def fig_sr_heatmaps(
    metrics: pd.DataFrame, columns: Sequence[Column] = STUDY_COLUMNS, condition: str = "id"
) -> Figure:
    """λ×k heat maps, one per column: the mean SR over seeds per cell at ``condition``, lesion none,
    annotated; † marks a cell with a partial δ average."""
    present = _present(metrics, columns, condition)
    n = len(present)
    per_row = _per_row(n)
    fig = _new_figure(3.2 * per_row + 1.0, 3.3 * math.ceil(n / per_row) + 0.4)
    axes = _panel_grid(fig, n)
    image = None
    any_partial = False
    for ax, column in zip(axes, present):
        values = column_values(metrics, column, condition)
        any_partial |= bool(values["partial"].any())
        table = cell_means(values)
        flags = values.pivot_table(
            index="energy_lambda", columns="noise_k", values="partial", aggfunc="max"
        ).reindex(index=table.index, columns=table.columns)
        image = _heatmap(ax, table, column.label, flags=flags.eq(True))  # an absent cell: no flag
    fig.colorbar(image, ax=axes, label=f"mean {LABELS['success_rate']}", shrink=0.9)
    footnote = "; † a setting lacks some δ of the average" if any_partial else ""
    fig.suptitle(
        f"Mean success rate per (λ, k) cell, condition {condition}, no lesion (over seeds){footnote}"
    )
    return fig


def fig_metric_bars(
    metrics: pd.DataFrame, columns: Sequence[Column] = STUDY_COLUMNS, factor: str = "noise_k"
) -> Figure:
    """Energy, CCI and SR (rows) per value of ``factor`` (noise_k or energy_lambda), one bar per
    column: mean ± sample sd over the matched settings sharing that value; (id, none) rows."""
    names = ("energy", "cci", "success_rate")
    present = _present(metrics, columns)
    per_column = {c.label: column_values(metrics, c, metric_names=names) for c in present}
    levels = sorted(set().union(*[set(v[factor]) for v in per_column.values()]))
    fig = _new_figure(2.0 + 1.3 * len(levels) * max(1, len(present)) / 2.0, 8.0)
    axes = fig.subplots(len(names), 1, sharex=True)
    width = 0.8 / max(1, len(present))
    for ax, name in zip(axes, names):
        for j, column in enumerate(present):
            values = per_column[column.label]
            stats = [mean_sd(values.loc[values[factor] == level, name]) for level in levels]
            x = np.arange(len(levels)) + (j - (len(present) - 1) / 2) * width
            ax.bar(
                x,
                [s[0] for s in stats],
                width,
                yerr=[0 if math.isnan(s[1]) else s[1] for s in stats],
                color=column.color,
                capsize=2,
                label=column.label,
            )
        # Wrapped: a panel is a third of the figure's height, shorter than the energy label.
        ax.set_ylabel(textwrap.fill(LABELS[name], 30), fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        keep_rate_on_unit_interval(ax, name)
    axes[-1].set_xticks(range(len(levels)), [format_number(v) for v in levels])
    axes[-1].set_xlabel(LABELS[factor])
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="outside lower center",
        fontsize=8,
        ncol=min(6, len(present)),
    )
    other = "λ and seed" if factor == "noise_k" else "k and seed"
    fig.suptitle(
        f"Energy, CCI and SR per {'k' if factor == 'noise_k' else 'λ'} "
        f"(mean ± sd over {other}; condition id, no lesion)"
    )
    return fig


OOD_CONDITIONS = ("id", "reach16", "hold2")
_OOD_STYLE = {"id": (1.0, ""), "reach16": (0.65, "//"), "hold2": (0.35, "..")}  # (alpha, hatch)


def fig_ood_bars(metrics: pd.DataFrame, columns: Sequence[Column] = STUDY_COLUMNS) -> Figure:
    """SR per column at id, reach16 (targets at 0.16 m) and hold2 (σ = 2 N): mean ± sd over the
    matched settings, lesion none."""
    present = _present(metrics, columns)
    fig = _new_figure(2.0 + 1.6 * len(present), 4.6)
    ax = fig.add_subplot()
    width = 0.8 / len(OOD_CONDITIONS)
    for j, condition in enumerate(OOD_CONDITIONS):
        stats = [mean_sd(column_values(metrics, c, condition)["success_rate"]) for c in present]
        x = np.arange(len(present)) + (j - 1) * width
        bars = ax.bar(
            x,
            [s[0] for s in stats],
            width,
            yerr=[0 if math.isnan(s[1]) else s[1] for s in stats],
            capsize=2,
            color=[c.color for c in present],
            alpha=_OOD_STYLE[condition][0],
            edgecolor="k",
            hatch=_OOD_STYLE[condition][1],
        )
        for bar, (mean, sd) in zip(bars, stats):
            if not math.isnan(mean):
                top = mean + (0.0 if math.isnan(sd) else sd) + 0.01
                ax.text(
                    bar.get_x() + bar.get_width() / 2,
                    top,
                    f"{mean:.2f}",
                    ha="center",
                    va="bottom",
                    fontsize=7,
                )
    ax.set_xticks(range(len(present)), [c.wrapped for c in present], fontsize=8)
    ax.set_ylabel(LABELS["success_rate"])
    ax.set_ylim(0, 1.1)
    handles = [
        Patch(facecolor="0.45", alpha=_OOD_STYLE[c][0], edgecolor="k", hatch=_OOD_STYLE[c][1], label=c)
        for c in OOD_CONDITIONS
    ]
    ax.legend(handles=handles, title="condition", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title("Out-of-distribution SR: reach16 (0.16 m targets) and hold2 (σ = 2 N) vs id")
    return fig


# ---- figures: monolithic diagnostics -----------------------------------------------------------
def fig_mono_reach_hold_by_k(metrics: pd.DataFrame) -> Figure:
    """Monolithic: reach success (mean of p_reach_left/right), hold success (mean of p_hold) and SR
    per k, mean ± sd over λ and seed, (id, none) rows: which task fails as noise grows."""
    values = column_values(
        metrics,
        MONOLITHIC,
        metric_names=("p_reach_left", "p_reach_right", "p_hold_left", "p_hold_right", "success_rate"),
    )
    values["p_reach"] = 0.5 * (values["p_reach_left"] + values["p_reach_right"])
    values["p_hold"] = 0.5 * (values["p_hold_left"] + values["p_hold_right"])
    levels = sorted(values["noise_k"].unique())
    fig = _new_figure(max(6.4, 2.5 + 1.4 * len(levels)), 4.6)
    ax = fig.add_subplot()
    parts = (
        ("p_reach", "reach success (active hand)", "#1f77b4"),
        ("p_hold", "hold success (active hand)", "#d62728"),
        ("success_rate", "SR", "#7f7f7f"),
    )
    width = 0.8 / len(parts)
    for j, (name, label, color) in enumerate(parts):
        stats = [mean_sd(values.loc[values["noise_k"] == k, name]) for k in levels]
        x = np.arange(len(levels)) + (j - 1) * width
        ax.bar(
            x,
            [s[0] for s in stats],
            width,
            yerr=[0 if math.isnan(s[1]) else s[1] for s in stats],
            color=color,
            capsize=2,
            label=label,
        )
    ax.set_xticks(range(len(levels)), [format_number(k) for k in levels])
    ax.set_xlabel(LABELS["noise_k"])
    ax.set_ylabel("success (fraction of trials)")
    ax.set_ylim(0, 1.1)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(
        "Monolithic: reach vs hold success per k\n(mean ± sd over λ and seed; condition id, no lesion)"
    )
    return fig


def fig_mono_energy_vs_hold_variance(metrics: pd.DataFrame) -> Figure:
    """Monolithic: energy against hold variance per run, (id, none) rows; colour k, marker λ; the
    hold-success threshold 2.5e-5 m² dashed."""
    values = column_values(metrics, MONOLITHIC, metric_names=("energy", "hold_variance_m2"))
    fig = _new_figure(6.4, 4.6)
    ax = fig.add_subplot()
    ks = sorted(values["noise_k"].unique())
    lams = sorted(values["energy_lambda"].unique())
    cmap = matplotlib.colormaps["plasma"]
    markers = "osD^vP*X"
    k_colors = {k: cmap(0.1 + 0.8 * b / max(1, len(ks) - 1)) for b, k in enumerate(ks)}
    lam_markers = {lam: markers[a % len(markers)] for a, lam in enumerate(lams)}
    for lam in lams:
        for k in ks:
            sel = values[(values["energy_lambda"] == lam) & (values["noise_k"] == k)]
            ax.scatter(
                sel["energy"],
                sel["hold_variance_m2"],
                marker=lam_markers[lam],
                color=k_colors[k],
                s=28,
                edgecolor="k",
                lw=0.4,
            )
    threshold = ax.axhline(
        HOLD_VARIANCE_THRESHOLD_M2,
        ls="--",
        color="k",
        lw=0.8,
        label=f"hold threshold {HOLD_VARIANCE_THRESHOLD_M2:g} m²",
    )
    handles = [Patch(color=k_colors[k], label=f"k = {format_number(k)}") for k in ks]
    handles += [
        Line2D([], [], ls="", marker=lam_markers[lam], mfc="w", mec="k", label=f"λ = {format_number(lam)}")
        for lam in lams
    ]
    handles.append(threshold)
    ax.set_yscale("log")
    ax.set_xlabel(LABELS["energy"])
    ax.set_ylabel(LABELS["hold_variance_m2"])
    ax.legend(handles=handles, fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    ax.set_title("Monolithic: energy vs hold variance\n(one point per run; condition id, no lesion)")
    return fig


MONO_MAP_CONDITIONS = ("id", "hold1.5", "hold4")


def fig_mono_sr_maps(metrics: pd.DataFrame) -> Figure:
    """Monolithic: λ×k SR heat maps at id, hold1.5 and hold4 (conditions without rows are left out)."""
    conditions = [c for c in MONO_MAP_CONDITIONS if not column_values(metrics, MONOLITHIC, c).empty]
    fig = _new_figure(3.3 * len(conditions) + 1.0, 3.6)
    axes = fig.subplots(1, len(conditions), squeeze=False)[0]
    image = None
    for ax, condition in zip(axes, conditions):
        image = _heatmap(
            ax, cell_means(column_values(metrics, MONOLITHIC, condition)), f"condition {condition}"
        )
    fig.colorbar(image, ax=list(axes), label=f"mean {LABELS['success_rate']}", shrink=0.9)
    fig.suptitle("Monolithic: mean SR per (λ, k) cell under growing hold perturbations")
    return fig


# ---- figures: lateralisation -------------------------------------------------------------------
def fig_ci_ddi(metrics: pd.DataFrame, columns: Sequence[Column] = (CC_D0, BILATERAL)) -> Figure:
    """CI and DDI per column (default: δ = 0 w/ CC vs w/o CC, docs/protocol.md §6), from the (id, none)
    rows: box plot, one dot per matched setting, mean ± sd in the label."""
    present = [
        c
        for c in columns
        if c.model != "monolithic"
        and not column_values(metrics, c, metric_names=("ci", "ddi"))[["ci", "ddi"]].isna().all(axis=None)
    ]
    fig = _new_figure(2.0 + 2.2 * len(present), 4.4)
    axes = fig.subplots(1, 2)
    jitter = np.random.default_rng(1)
    for ax, name in zip(axes, ("ci", "ddi")):
        ticks = []
        for i, column in enumerate(present):
            values = column_values(metrics, column, metric_names=(name,))
            v = values[name].dropna().to_numpy()
            _box_with_dots(ax, i, v, column.color, jitter)
            mean, sd = mean_sd(values[name])
            ticks.append(f"{column.wrapped}\n{mean:.3f} ± {sd:.3f}\n(n={v.size})")
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xticks(range(len(present)), ticks, fontsize=7)
        ax.set_ylabel(LABELS[name])
        ax.grid(axis="y", alpha=0.3)
        ax.set_title(name.upper())
    fig.suptitle("Contralaterality (CI) and double dissociation (DDI), condition id, mean ± sd")
    return fig


# ---- figures: learning curves ------------------------------------------------------------------
def curve_summary(curves: pd.DataFrame, column: Column, name: str) -> pd.DataFrame:
    """Per update: mean, 25th and 75th percentile of ``name`` over the column's runs that validated
    at that update (runs that stopped earlier drop out; ``n`` counts the runs left)."""
    rows = column.select(curves)
    grouped = rows.groupby("update")[name]
    return pd.DataFrame(
        {
            "mean": grouped.mean(),
            "q25": grouped.quantile(0.25),
            "q75": grouped.quantile(0.75),
            "n": grouped.count(),
        }
    ).reset_index()


def fig_learning_curves(curves: pd.DataFrame, columns: Sequence[Column] = STUDY_COLUMNS) -> Figure:
    """Validation SR and validation loss against update per column: mean over runs and the
    interquartile band (d>0 pools the runs of δ = 5, 10, 20)."""
    present = [c for c in columns if not c.select(curves).empty]
    fig = _new_figure(7.5, 6.5)
    axes = fig.subplots(2, 1, sharex=True)
    for ax, name in zip(axes, ("val_success_rate", "val_loss")):
        for column in present:
            summary = curve_summary(curves, column, name)
            n_runs = column.select(curves)["run_id"].nunique()
            ax.plot(
                summary["update"],
                summary["mean"],
                "-",
                color=column.color,
                label=f"{column.label} ({n_runs} runs)",
            )
            ax.fill_between(
                summary["update"], summary["q25"], summary["q75"], color=column.color, alpha=0.2, lw=0
            )
        ax.set_ylabel(LABELS[name])
        ax.grid(alpha=0.3)
        keep_rate_on_unit_interval(ax, name)
    axes[1].set_yscale("log")
    axes[1].set_xlabel(LABELS["update"])
    axes[0].legend(fontsize=8)
    fig.suptitle("Learning curves: mean over runs, band 25–75 %")
    return fig


# ---- the catalogue -----------------------------------------------------------------------------
@dataclass(frozen=True)
class FigureSpec:
    """One output figure: its file stem, a check of its inputs (None when drawable, else the reason
    it is skipped) and the call that draws it."""

    name: str
    needs: Callable[[Results], str | None]
    draw: Callable[[Results], Figure]


def _need_metrics_columns(columns: Sequence[Column], condition: str = "id"):
    def needs(r: Results) -> str | None:
        if r.metrics is None:
            return "no metrics.parquet"
        if not _present(r.metrics, columns, condition):
            return f"no rows at ({condition}, none) for any of {[c.label for c in columns]}"
        return None

    return needs


def _need_model(column: Column, conditions: Sequence[str] = ("id",)):
    def needs(r: Results) -> str | None:
        if r.metrics is None:
            return "no metrics.parquet"
        for condition in conditions:
            if column_values(r.metrics, column, condition).empty:
                return f"no {column.label} rows at ({condition}, none)"
        return None

    return needs


def _need_ci_ddi(columns: Sequence[Column], all_required: bool):
    def needs(r: Results) -> str | None:
        if r.metrics is None:
            return "no metrics.parquet"
        have = [
            c for c in columns if not column_values(r.metrics, c, metric_names=("ci",))["ci"].dropna().empty
        ]
        if all_required and len(have) < len(columns):
            missing = [c.label for c in columns if c not in have]
            return f"no CI values for {missing}"
        if not have:
            return "no CI values for any bilateral column"
        return None

    return needs


def _need_trajectories(columns: Sequence[Column] | None = None):
    def needs(r: Results) -> str | None:
        if r.trajectories is None or r.trajectories.empty:
            return "no trajectories.parquet"
        if columns is not None and not hand_path_runs(r.trajectories, columns):
            return "no trajectories of any column"
        return None

    return needs


def _need_curves(columns: Sequence[Column]):
    def needs(r: Results) -> str | None:
        if r.curves is None or r.curves.empty:
            return "no curves.parquet"
        if all(c.select(r.curves).empty for c in columns):
            return "no curves of any column"
        return None

    return needs


def catalogue() -> list[FigureSpec]:
    """Every figure of docs/protocol.md §6, in drawing order; names are file stems."""
    specs = [FigureSpec("task_layout", _need_trajectories(), lambda r: fig_task_layout(r.trajectories))]
    bilateral_per_delta = [c for c in PER_DELTA_COLUMNS if c.model != "monolithic"]
    for suffix, cols in (("", STUDY_COLUMNS), ("_per_delta", PER_DELTA_COLUMNS)):
        specs += [
            FigureSpec(
                f"hand_paths{suffix}",
                _need_trajectories(cols),
                lambda r, cols=cols: fig_hand_paths(r.trajectories, cols),
            ),
            FigureSpec(
                f"sr_box{suffix}",
                _need_metrics_columns(cols),
                lambda r, cols=cols: fig_sr_box(r.metrics, cols),
            ),
        ]
        for condition in ("id", "hold1.5", "hold4"):
            specs.append(
                FigureSpec(
                    f"sr_heatmap_{condition}{suffix}",
                    _need_metrics_columns(cols, condition),
                    lambda r, cols=cols, condition=condition: fig_sr_heatmaps(r.metrics, cols, condition),
                )
            )
        specs += [
            FigureSpec(
                f"bars_by_k{suffix}",
                _need_metrics_columns(cols),
                lambda r, cols=cols: fig_metric_bars(r.metrics, cols, "noise_k"),
            ),
            FigureSpec(
                f"bars_by_lambda{suffix}",
                _need_metrics_columns(cols),
                lambda r, cols=cols: fig_metric_bars(r.metrics, cols, "energy_lambda"),
            ),
            FigureSpec(
                f"ood_bars{suffix}",
                _need_metrics_columns(cols),
                lambda r, cols=cols: fig_ood_bars(r.metrics, cols),
            ),
            FigureSpec(
                f"learning_curves{suffix}",
                _need_curves(cols),
                lambda r, cols=cols: fig_learning_curves(r.curves, cols),
            ),
        ]
    specs += [
        FigureSpec(
            "ci_ddi_delta0",
            _need_ci_ddi((CC_D0, BILATERAL), all_required=True),
            lambda r: fig_ci_ddi(r.metrics, (CC_D0, BILATERAL)),
        ),
        FigureSpec(
            "ci_ddi_per_delta",
            _need_ci_ddi(bilateral_per_delta, all_required=False),
            lambda r: fig_ci_ddi(r.metrics, bilateral_per_delta),
        ),
        FigureSpec(
            "mono_reach_hold_by_k", _need_model(MONOLITHIC), lambda r: fig_mono_reach_hold_by_k(r.metrics)
        ),
        FigureSpec(
            "mono_energy_vs_hold_variance",
            _need_model(MONOLITHIC),
            lambda r: fig_mono_energy_vs_hold_variance(r.metrics),
        ),
        FigureSpec("mono_sr_maps", _need_model(MONOLITHIC), lambda r: fig_mono_sr_maps(r.metrics)),
    ]
    return specs


def plan(results: Results) -> list[tuple[FigureSpec, str | None]]:
    """Every catalogue entry with the reason it is skipped for these results (None: drawn)."""
    return [(spec, spec.needs(results)) for spec in catalogue()]


def manifest(results: Results | str | Path, out: str | Path) -> list[Path]:
    """The files :func:`make_figures` promises for these results: ``out/NAME.png`` and ``.svg`` for
    every figure whose inputs are present, in drawing order."""
    if not isinstance(results, Results):
        results = load_results(results)
    out = Path(out)
    return [
        out / f"{spec.name}.{fmt}"
        for spec, reason in plan(results)
        if reason is None
        for fmt in FIGURE_FORMATS
    ]


def save(fig: Figure, out: Path, name: str) -> list[Path]:
    """Write ``fig`` as ``out/name.png`` and ``out/name.svg`` (SVG without a date, so reruns match)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in FIGURE_FORMATS:
        path = out / f"{name}.{fmt}"
        metadata = {"Date": None} if fmt == "svg" else None
        fig.savefig(path, format=fmt, dpi=PNG_DPI, metadata=metadata)
        paths.append(path)
    return paths


def make_figures(results: Results, out: str | Path, log=print) -> tuple[list[Path], list[str]]:
    """Draw every drawable figure into ``out``; return (files written, errors).

    A figure whose inputs are missing is skipped with a note; one whose drawing raises is reported
    in ``errors`` (with its traceback logged) and the others still drawn."""
    out = Path(out)
    written: list[Path] = []
    errors: list[str] = []
    for note in results.notes:
        log(f"note: {note}")
    matplotlib.rcParams["svg.hashsalt"] = "bilateral-motor"  # stable SVG ids across runs
    for spec, reason in plan(results):
        if reason is not None:
            log(f"note: skipping {spec.name}: {reason}")
            continue
        try:
            fig = spec.draw(results)
            written += save(fig, out, spec.name)
        except Exception as error:  # noqa: BLE001  (report every failing figure, then fail the run)
            errors.append(f"{spec.name}: {error!r}")
            log(traceback.format_exc())
    return written, errors


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Draw the study's figures from merged results.")
    parser.add_argument(
        "--results",
        type=Path,
        default=Path("results"),
        help="directory with metrics/curves/trajectories.parquet (default results/)",
    )
    parser.add_argument("--out", type=Path, default=None, help="output directory (default RESULTS/figures)")
    parser.add_argument(
        "--manifest",
        action="store_true",
        help="print the files that would be written, one per line, and draw nothing",
    )
    args = parser.parse_args(argv)
    out = args.out if args.out is not None else args.results / "figures"
    if not args.results.is_dir():
        print(f"error: --results {args.results}: no such directory", file=sys.stderr)
        return 2
    try:
        results = load_results(args.results)
    except SchemaError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if all(frame is None for frame in (results.metrics, results.curves, results.trajectories)):
        print(
            f"error: {args.results} holds none of "
            + ", ".join(f"{name}.parquet" for name in SCHEMAS)
            + " (merge a sweep's runs into it first: analysis merge RUNS --out DIR)",
            file=sys.stderr,
        )
        return 2
    if args.manifest:
        for path in manifest(results, out):
            print(path)
        return 0
    written, errors = make_figures(results, out, log=lambda text: print(text, file=sys.stderr))
    print(f"wrote {len(written)} files:", file=sys.stderr)
    for path in written:
        print(path)
    if errors:
        print(f"error: {len(errors)} figure(s) failed: {errors}", file=sys.stderr)
        return 1
    if not written:
        print(f"error: no figure could be drawn from {args.results}: {'; '.join(results.notes)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
