#!/usr/bin/env python3
"""The channel analyses' figures (docs/channel.md) from ``trainer channel``'s output.

Reads ``DIR/channel.parquet`` and ``DIR/channel_probe.parquet`` and writes, as PNG into
``--out`` (default ``DIR/figures``), the four figures the report links
(``analysis::report::channel::FIGURES``):

* ``channel_cut``: SR of the ``id`` condition intact and under each channel lesion, per trained delta;
* ``channel_delay``: SR vs the delay delta' set at inference, one line per trained delta;
* ``channel_noise``: SR vs link-noise multiple (0 = intact), one line per trained delta;
* ``channel_probe``: held-out probe R^2 per quantity and direction, per trained delta.

With ``--widths-from RUNS --wide DIR64`` (the narrow-channel runs, their configs under RUNS, and the
analyses of the W = 64 runs in DIR64) it draws ``channel_width`` instead: SR intact and with the
channel cut against the channel width W, per trained delta.

Every point is the mean over runs, bars the sample SD where there are two runs or more. The column
names are those of the schema in ``crates/analysis/src/schema/channel.rs``.

Usage: ``python scripts/channel_figures.py DIR [--out DIR] [--widths-from RUNS --wide DIR64]``
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

PNG_DPI = 120
CHANNEL_LESIONS = ("none", "channel_cut", "channel_cut_left_to_right", "channel_cut_right_to_left")


def _trained_delay(frame: pd.DataFrame) -> pd.Series:
    return frame["delay_steps"].astype(int)


def _mean_sd(values: pd.Series) -> tuple[float, float]:
    v = values.dropna().to_numpy(dtype=float)
    if v.size == 0:
        return float("nan"), 0.0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def _finish_sr_figure(fig: Figure, ax, xlabel: str | None, title: str) -> Figure:
    """Label an SR panel (the x label unless None, SR on [0, 1], the legend, the title) and lay it out."""
    if xlabel is not None:
        ax.set_xlabel(xlabel)
    ax.set_ylabel("SR (id)")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def cut_figure(rows: pd.DataFrame) -> Figure:
    """SR per trained delta, intact and under each channel lesion (``id`` condition)."""
    fig = Figure(figsize=(7, 3.5))
    ax = fig.add_subplot()
    sel = rows[(rows["analysis"] == "lesion") & (rows["condition"] == "id")].copy()
    sel["trained"] = _trained_delay(sel)
    delays = sorted(sel["trained"].unique())
    width = 0.8 / len(CHANNEL_LESIONS)
    for i, lesion in enumerate(CHANNEL_LESIONS):
        stats = [_mean_sd(sel[(sel["trained"] == d) & (sel["lesion"] == lesion)]["success_rate"]) for d in delays]
        x = np.arange(len(delays)) + (i - (len(CHANNEL_LESIONS) - 1) / 2) * width
        ax.bar(x, [m for m, _ in stats], width, yerr=[s for _, s in stats], label=lesion)
    ax.set_xticks(np.arange(len(delays)), [f"δ = {d}" for d in delays])
    return _finish_sr_figure(fig, ax, None, "SR with the channel cut")


def _lines(ax, sel: pd.DataFrame, x_column: str, xs) -> None:
    for d in sorted(sel["trained"].unique()):
        of_d = sel[sel["trained"] == d]
        stats = [_mean_sd(of_d[of_d[x_column] == x]["success_rate"]) for x in xs]
        ax.errorbar(xs, [m for m, _ in stats], yerr=[s for _, s in stats], marker="o", capsize=3, label=f"trained δ = {d}")


def delay_figure(rows: pd.DataFrame) -> Figure:
    """SR vs delta' at inference, per trained delta (``id`` condition)."""
    fig = Figure(figsize=(5, 3.5))
    ax = fig.add_subplot()
    sel = rows[rows["analysis"] == "delay"].copy()
    sel["trained"] = _trained_delay(sel)
    xs = sorted(sel["eval_delay_steps"].unique())
    _lines(ax, sel, "eval_delay_steps", xs)
    return _finish_sr_figure(fig, ax, "δ' at inference (steps of 10 ms)", "Channel delay changed at inference")


def noise_figure(rows: pd.DataFrame) -> Figure:
    """SR vs link-noise multiple (0: the intact ``id`` row), per trained delta."""
    fig = Figure(figsize=(5, 3.5))
    ax = fig.add_subplot()
    noise = rows[rows["analysis"] == "link_noise"].copy()
    intact = rows[(rows["analysis"] == "lesion") & (rows["lesion"] == "none") & (rows["condition"] == "id")].copy()
    intact["link_noise_multiple"] = 0.0
    sel = pd.concat([intact, noise], ignore_index=True)
    sel["trained"] = _trained_delay(sel)
    xs = sorted(sel["link_noise_multiple"].unique())
    _lines(ax, sel, "link_noise_multiple", xs)
    return _finish_sr_figure(fig, ax, "link noise std / message RMS", "Noise on the link")


def probe_figure(probes: pd.DataFrame) -> Figure:
    """Held-out R^2 per quantity (groups) and direction x trained delta (bars)."""
    fig = Figure(figsize=(8, 3.5))
    ax = fig.add_subplot()
    probes = probes.copy()
    probes["trained"] = _trained_delay(probes)
    quantities = list(dict.fromkeys(probes["quantity"]))
    series = [(d, direction) for d in sorted(probes["trained"].unique()) for direction in ("to_left", "to_right")]
    width = 0.8 / max(len(series), 1)
    for i, (d, direction) in enumerate(series):
        of = probes[(probes["trained"] == d) & (probes["direction"] == direction)]
        stats = [_mean_sd(of[of["quantity"] == q]["r2"]) for q in quantities]
        x = np.arange(len(quantities)) + (i - (len(series) - 1) / 2) * width
        ax.bar(x, [m for m, _ in stats], width, yerr=[s for _, s in stats], label=f"δ = {d}, {direction}")
    ax.set_xticks(np.arange(len(quantities)), quantities, fontsize=7)
    ax.set_ylabel("held-out R²")
    ax.set_ylim(min(0.0, float(np.nanmin(probes["r2"])) if len(probes) else 0.0), 1.02)
    ax.legend(fontsize=6, ncol=2)
    ax.set_title("What crosses the channel (linear probe)")
    fig.tight_layout()
    return fig


DEFAULT_CHANNEL_WIDTH = 64
SETTING = ["model", "delay_steps", "energy_lambda", "noise_k", "seed"]


def channel_widths(runs: Path) -> dict[str, int]:
    """Each run's ``channel_width`` (64 when its resolved config does not name it), by run id."""
    widths = {}
    for config in sorted(runs.glob("*/config.toml")):
        with config.open("rb") as f:
            widths[config.parent.name] = int(tomllib.load(f).get("channel_width", DEFAULT_CHANNEL_WIDTH))
    return widths


def width_figure(narrow: pd.DataFrame, widths: dict[str, int], wide: pd.DataFrame) -> Figure:
    """SR (``id``) intact and with the channel cut against W, per trained delta; the W = 64 points
    are the wide runs of the narrow runs' settings."""
    narrow = narrow.assign(width=narrow["run_id"].map(widths))
    narrow = narrow[narrow["width"].notna()]
    settings = narrow[SETTING].drop_duplicates()
    wide = wide.merge(settings, on=SETTING).assign(width=DEFAULT_CHANNEL_WIDTH)
    rows = pd.concat([narrow, wide], ignore_index=True)
    rows = rows[(rows["analysis"] == "lesion") & (rows["condition"] == "id")]
    rows = rows.assign(trained=_trained_delay(rows), width=rows["width"].astype(int))
    fig = Figure(figsize=(6, 3.5))
    ax = fig.add_subplot()
    ws = sorted(rows["width"].unique())
    for d in sorted(rows["trained"].unique()):
        for lesion, style in (("none", "-"), ("channel_cut", "--")):
            sel = rows[(rows["trained"] == d) & (rows["lesion"] == lesion)]
            stats = [_mean_sd(sel[sel["width"] == w]["success_rate"]) for w in ws]
            label = f"δ = {d}, " + ("intact" if lesion == "none" else "channel cut")
            ax.errorbar(ws, [m for m, _ in stats], yerr=[s for _, s in stats], marker="o", ls=style, capsize=3,
                        label=label)
    ax.set_xscale("log", base=2)
    ax.set_xticks(ws, [str(w) for w in ws])
    return _finish_sr_figure(fig, ax, "channel width W (values per direction)", "SR against the channel's width")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", type=Path)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--widths-from", type=Path, help="the analysed runs' directory (their config.toml "
                        "names channel_width): draw only the width figure, with --wide")
    parser.add_argument("--wide", type=Path, help="the channel analyses of the W = 64 runs (with --widths-from)")
    args = parser.parse_args()
    matplotlib.rcParams["svg.hashsalt"] = "bilateral-motor"
    out = args.out or args.dir / "figures"
    out.mkdir(parents=True, exist_ok=True)
    rows = pd.read_parquet(args.dir / "channel.parquet")
    probes = pd.read_parquet(args.dir / "channel_probe.parquet")
    if args.widths_from is not None:
        if args.wide is None:
            parser.error("--widths-from needs --wide")
        wide = pd.read_parquet(args.wide / "channel.parquet")
        figures = {"channel_width": width_figure(rows, channel_widths(args.widths_from), wide)}
    else:
        figures = {
            "channel_cut": cut_figure(rows),
            "channel_delay": delay_figure(rows),
            "channel_noise": noise_figure(rows),
            "channel_probe": probe_figure(probes),
        }
    for name, fig in figures.items():
        path = out / f"{name}.png"
        fig.savefig(path, format="png", dpi=PNG_DPI)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
