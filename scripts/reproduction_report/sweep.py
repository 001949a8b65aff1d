"""The section "The sweep": size, run statuses (with the runs of the run list without results), the
update cap, whether the capped runs were still learning, the builds that trained them, the compute."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

import figures as fg

from .error import ReportError
from .inputs import Inputs
from .study import Study
from .tables import table_row
from .text import is_missing, klist, md_table, num, pct, rel


SECONDS_PER_HOUR = 3600  # unit conversion: core-seconds to core-hours
QUARTERS = 4  # a run's updates in quarters: the late-training windows are its third and its last
LATE_WINDOWS = {  # (from, to] as fractions of the run's last update
    "val_sr_q3": ((QUARTERS - 2) / QUARTERS, (QUARTERS - 1) / QUARTERS),
    "val_sr_q4": ((QUARTERS - 1) / QUARTERS, 1),
}
STATUSES = ("done", "early_stopped", "diverged", "running")  # docs/protocol.md §3 run statuses, report order


def variant_of(model: str, delay) -> str:
    """The per-variant label (figures' PER_DELTA_COLUMNS) of a run."""
    for column in fg.PER_DELTA_COLUMNS:
        if column.model == model and (
            column.deltas is None or (not is_missing(delay) and int(delay) in column.deltas)
        ):
            return column.label
    raise ReportError(f"a run of model {model!r}, delay {delay!r} fits no column")


def run_summary(inputs: Inputs) -> pd.DataFrame:
    """One row per run with results: variant, setting, status, and from the curves its last update,
    best update (lowest val_loss, first on ties), wall seconds (max over its rows), and the mean
    validation SR over the third and over the last quarter of its updates (`val_sr_q3`, `val_sr_q4`:
    validations with update in (½, ¾] and (¾, 1] of its last update; their difference says whether
    a run was still learning when it stopped)."""
    runs = inputs.metrics.drop_duplicates("run_id")[[*fg.RUN_KEYS, "status"]].copy()
    runs["variant"] = [variant_of(m, d) for m, d in zip(runs["model"], runs["delay_steps"], strict=True)]
    runs = runs.sort_values("run_id").set_index("run_id")
    for name in ("last_update", "best_update", "wall_seconds", "best_val_sr", *LATE_WINDOWS):
        runs[name] = math.nan
    if inputs.curves is not None:
        for run_id, rows in inputs.curves.groupby("run_id", sort=True):
            if run_id not in runs.index:
                continue
            rows = rows.sort_values("update")
            runs.at[run_id, "last_update"] = float(rows["update"].max())
            runs.at[run_id, "wall_seconds"] = float(rows["wall_seconds"].max())
            losses = rows["val_loss"]
            if losses.notna().any():
                best = rows.loc[losses.idxmin()]
                runs.at[run_id, "best_update"] = float(best["update"])
                runs.at[run_id, "best_val_sr"] = float(best["val_success_rate"])
            last = float(rows["update"].max())
            validated = rows.dropna(subset=["val_success_rate"])
            for name, (lo, hi) in LATE_WINDOWS.items():
                window = validated[(validated["update"] > lo * last) & (validated["update"] <= hi * last)]
                if len(window):
                    runs.at[run_id, name] = float(window["val_success_rate"].mean())
    return runs


def variant_order() -> list[str]:
    return [c.label for c in fg.PER_DELTA_COLUMNS]


def section_sweep(inputs: Inputs, study: Study, runs: pd.DataFrame, out_dir: Path, figures_dir: Path) -> str:
    """Size, status counts (with missing runs), the update cap and the compute of the sweep."""
    lines = _size_lines(inputs, study, runs, out_dir)
    lines += _status_lines(inputs, runs)
    lines += _cap_lines(inputs, study, runs, out_dir, figures_dir)
    lines += _compute_lines(inputs, runs)
    return "\n".join(lines)


def _size_lines(inputs: Inputs, study: Study, runs: pd.DataFrame, out_dir: Path) -> list[str]:
    """The heading, the builds (with ``--trained-by``), the grid and the runs per study column."""
    metrics = inputs.metrics
    lines = ["## The sweep", ""]
    grid = {
        "λ (energy_lambda)": sorted(metrics["energy_lambda"].unique()),
        "k (noise_k)": sorted(metrics["noise_k"].unique()),
        "seed": sorted(int(s) for s in metrics["seed"].unique()),
    }
    lines.append(
        f"{len(runs)} runs with results in `{rel(inputs.results_dir, out_dir)}`: "
        + "; ".join(f"{name} ∈ {klist(v)}" for name, v in grid.items())
        + f"; {len(variant_order())} model variants. Matched settings (λ, k, seed) per study column, as "
        "in table1:"
    )
    lines.append("")
    if inputs.trained_by is not None:
        lines.insert(2, _builds_text(inputs, runs, out_dir))
    table1 = inputs.tables["table1"]
    rows = []
    for column in fg.STUDY_COLUMNS:
        row = table_row(table1, "success_rate", column.label)
        col_runs = runs[runs["variant"].isin(_variant_labels(column))]
        rows.append(
            [
                column.label,
                str(len(col_runs)),
                "0" if row is None else str(int(row["n"])),
                "0" if row is None else str(int(row["partial_cells"])),
                str(study.design["matched_settings_per_column"]),
            ]
        )
    lines.append(md_table(["column", "runs", "matched settings", "partial d>0 cells", "study"], rows))
    lines.append("")
    return lines


def _status_lines(inputs: Inputs, runs: pd.DataFrame) -> list[str]:
    """Run statuses per variant, with the runs of the run list without results, and the diverged runs."""
    lines: list[str] = []
    missing = pd.DataFrame(columns=["run_id", "variant"])
    extra: list[str] = []
    if inputs.run_list is not None:
        listed = inputs.run_list.copy()
        listed["variant"] = [
            variant_of(m, d) for m, d in zip(listed["model"], listed["delay_steps"], strict=True)
        ]
        missing = listed[~listed["run_id"].isin(runs.index)].sort_values("index")
        extra = sorted(set(runs.index) - set(listed["run_id"]))
    present = set(runs["status"])  # `running` gets a column only when a run has it
    statuses = [s for s in STATUSES if s != "running" or s in present]
    statuses += sorted(present - set(statuses))
    headers = ["variant"] + [s.replace("_", " ") for s in statuses] + ["missing", "total"]
    rows = []
    for variant in [*variant_order(), "all"]:
        sel = runs if variant == "all" else runs[runs["variant"] == variant]
        miss = missing if variant == "all" else missing[missing["variant"] == variant]
        counts = sel["status"].value_counts()
        rows.append(
            [variant]
            + [str(int(counts.get(s, 0))) for s in statuses]
            + [str(len(miss)) if inputs.run_list is not None else "n/a", str(len(sel) + len(miss))]
        )
    lines.append("Run status (`status` column of metrics.parquet; `done` = stopped by the update cap):")
    lines.append("")
    lines.append(md_table(headers, rows))
    lines.append("")
    if inputs.run_list is None:
        lines.append(
            "No run list was given (`--runs`), so runs of the sweep without results are not counted."
        )
    else:
        lines.append(
            f"The sweep's run list ({inputs.run_list.shape[0]} runs, from "
            f"`trainer sweep --config FILE --list`) names {len(missing)} run(s) without results"
            + (":" if len(missing) else ".")
        )
        if len(missing):
            lines.append("")
            lines += [f"- {int(r['index'])}: `{r['run_id']}`" for _, r in missing.iterrows()]
        if extra:
            lines.append("")
            lines.append(
                f"{len(extra)} run(s) with results are not in the run list: "
                + ", ".join(f"`{r}`" for r in extra)
            )
    diverged = sorted(runs.index[runs["status"] == "diverged"])
    if diverged:
        lines.append("")
        lines.append(
            f"Diverged runs ({len(diverged)}; evaluated with their best parameters and kept, docs/protocol.md §5): "
            + ", ".join(f"`{r}`" for r in diverged)
        )
    lines.append("")
    return lines


def _cap_lines(inputs: Inputs, study: Study, runs: pd.DataFrame, out_dir: Path, figures_dir: Path) -> list[str]:
    """The subsection "Update cap": where the cap comes from, how the runs ended, whether the capped ones still improved."""
    lines: list[str] = []
    lines.append("### Update cap")
    lines.append("")
    done = runs[runs["status"] == "done"]
    observed = sorted({int(u) for u in done["last_update"].dropna()})
    cap, cap_text = update_cap(inputs, runs)
    n_stopped = int((runs["status"] == "early_stopped").sum())
    n_diverged = int((runs["status"] == "diverged").sum())
    lines.append(f"- Cap: {cap_text}; the protocol's default is {study.max_updates_default} (docs/protocol.md §3).")
    lines.append(
        f"- Of {len(runs)} runs, {len(done)} reached the cap (`done`), {n_stopped} stopped early "
        f"(patience exhausted) and {n_diverged} diverged."
    )
    if cap is not None and observed and observed != [cap]:
        lines.append(f"- Warning: the `done` runs' last updates {observed} differ from the cap {cap}.")
    if len(done) and inputs.curves is not None:
        improving = done[done["best_update"] == done["last_update"]]
        by_variant = "; ".join(f"{v}: {n}" for v, n in _count_by_variant(improving))
        lines.append(
            f"- {len(improving)} of the {len(done)} capped runs had their lowest validation loss at the cap "
            "itself, i.e. were still improving when stopped" + (f" ({by_variant})." if by_variant else ".")
        )
    stopped = runs[runs["status"] == "early_stopped"]
    if len(stopped) and stopped["last_update"].notna().any():
        ends = stopped["last_update"]
        lines.append(
            f"- Early-stopped runs ended after {num(ends.min(), '.0f')}–{num(ends.max(), '.0f')} updates "
            f"(median {num(ends.median(), '.0f')})."
        )
    curves_png = figures_dir / "learning_curves.png"
    if curves_png.exists():
        lines.append(
            f"- Learning curves (validation SR and loss against update, per column): "
            f"[`learning_curves.png`]({rel(curves_png, out_dir)})."
        )
    lines.append("")
    lines.append(_updates_table(runs))
    lines.append("")
    return lines


def _compute_lines(inputs: Inputs, runs: pd.DataFrame) -> list[str]:
    """The subsection "Compute": core-hours from the curves' wall times, and what they leave out."""
    lines: list[str] = []
    lines.append("### Compute")
    lines.append("")
    timed = runs.dropna(subset=["wall_seconds"])
    total_h = timed["wall_seconds"].sum() / SECONDS_PER_HOUR
    updates = timed["last_update"].sum()
    per_update = timed["wall_seconds"].sum() / updates if updates else math.nan
    lines.append(
        f"**{num(total_h, '.2f')} core-hours**: the sum over {len(timed)} runs of each run's training wall "
        "time (the largest `wall_seconds` in its curves, accumulated across resumes). Each run is "
        "single-threaded (`trainer sweep --jobs J` starts J worker processes, each with `--threads 1` "
        "unless told otherwise, assumed here), so a run's wall time is the time it held one core. Not "
        "included: the final evaluation after training, and work lost between a run's last checkpoint "
        "and an interruption; included: time the core was shared with other processes. "
        f"{num(updates, '.0f')} updates in all, {num(per_update, '.3g')} s per update on average. The "
        "sweep's wall time is not in the Parquet files (see the sweep log)."
    )
    if len(timed) < len(runs):
        lines.append("")
        lines.append(f"{len(runs) - len(timed)} run(s) with results have no curves and no recorded time.")
    if inputs.curves is not None:
        unfinished = inputs.curves[~inputs.curves["run_id"].isin(runs.index)]
        if not unfinished.empty:
            hours = unfinished.groupby("run_id")["wall_seconds"].max().sum() / SECONDS_PER_HOUR
            lines.append("")
            lines.append(
                f"Not counted above: {unfinished['run_id'].nunique()} run(s) with curves but no results "
                f"(unfinished), {num(hours, '.2f')} core-hours so far."
            )
    lines.append("")
    return lines


def _builds_text(inputs: Inputs, runs: pd.DataFrame, out_dir: Path) -> str:
    """Which build trained which runs, from the ledger; runs with results but no entry are named."""
    ledger = inputs.trained_by.set_index("run_id")["commit"]
    known = runs[runs.index.isin(ledger.index)].copy()
    known["commit"] = ledger.reindex(known.index)
    unlisted = sorted(runs.index[~runs.index.isin(ledger.index)])
    commits = list(dict.fromkeys(ledger[ledger.index.isin(runs.index)]))  # ledger order
    ledger_rel = rel(inputs.trained_by_path, out_dir)
    if len(commits) == 1 and not unlisted:
        text = (
            f"Every run was trained by one build, of commit `{commits[0]}` (`{ledger_rel}`), so no run "
            "mixes code versions.\n"
        )
    else:
        rows = []
        for commit in commits:
            sel = known[known["commit"] == commit]
            by_variant = ", ".join(f"{v}: {n}" for v, n in _count_by_variant(sel))
            rows.append([f"`{commit}`", str(len(sel)), by_variant])
        text = (
            f"{len(commits)} builds trained these runs, each run one build from its first update to its "
            f"last (`{ledger_rel}`). Builds of this project that differ only in speed compute the same "
            "training up to the order of float32 sums (docs/performance.md), so their runs are "
            "exchangeable, not bit-identical.\n\n" + md_table(["commit", "runs", "per variant"], rows, "lrl") + "\n"
        )
    if unlisted:
        text += (
            f"\n{len(unlisted)} run(s) with results are not in the build ledger: "
            + ", ".join(f"`{r}`" for r in unlisted)
            + "\n"
        )
    return text


def update_cap(inputs: Inputs, runs: pd.DataFrame) -> tuple[int | None, str]:
    """The sweep's update cap and where it comes from: the sweep file if given, else the last update
    of the `done` runs (they stop exactly at the cap) when they agree, else unknown."""
    if inputs.sweep_cap is not None:
        cap, where = inputs.sweep_cap
        return cap, f"{cap} updates ({where})"
    observed = sorted({int(u) for u in runs.loc[runs["status"] == "done", "last_update"].dropna()})
    if len(observed) == 1:
        return observed[
            0
        ], f"{observed[0]} updates (the last update of every run that reached it; no sweep file given)"
    return None, "unknown (no sweep file given and no single last update among the `done` runs)"


def _variant_labels(column: fg.Column) -> set[str]:
    if column.deltas is None:
        return {variant_of(column.model, None)}
    return {variant_of(column.model, d) for d in column.deltas}


def _count_by_variant(frame: pd.DataFrame) -> list[tuple[str, int]]:
    counts = frame["variant"].value_counts()
    return [(v, int(counts[v])) for v in variant_order() if v in counts]


def _updates_table(runs: pd.DataFrame) -> str:
    headers = [
        "variant",
        "runs",
        "mean updates",
        "mean best update",
        "mean val SR at best",
        "mean val SR, 3rd quarter",
        "mean val SR, last quarter",
        "core-hours",
    ]
    rows = []
    for variant in [*variant_order(), "all"]:
        sel = runs if variant == "all" else runs[runs["variant"] == variant]
        if sel.empty:
            continue
        rows.append(
            [
                variant,
                str(len(sel)),
                num(sel["last_update"].mean(), ".0f"),
                num(sel["best_update"].mean(), ".0f"),
                pct(sel["best_val_sr"].mean(), ".1f"),
                pct(sel["val_sr_q3"].mean(), ".1f"),
                pct(sel["val_sr_q4"].mean(), ".1f"),
                num(sel["wall_seconds"].sum(min_count=1) / SECONDS_PER_HOUR, ".2f"),
            ]
        )
    return (
        "Per variant, from curves.parquet (updates trained; the update with the lowest validation loss, "
        "whose parameters were evaluated; the validation SR there; the mean validation SR over the third "
        "and over the last quarter of each run's updates):\n\n" + md_table(headers, rows)
    )


def still_learning(runs: pd.DataFrame) -> str:
    """A sentence on whether the runs stopped by the cap were still learning, from their mean
    validation SR over the third and the last quarter of their updates; empty without curves."""
    done = runs[runs["status"] == "done"].dropna(subset=["val_sr_q3", "val_sr_q4"])
    if done.empty:
        return ""
    q3, q4 = done["val_sr_q3"].mean(), done["val_sr_q4"].mean()
    rising = int((done["val_sr_q4"] > done["val_sr_q3"]).sum())
    verdict = (
        "so they were still learning when stopped, and a higher cap could change the orderings "
        "(`trainer sweep --extend-from` continues these runs to a higher cap instead of training them again)"
        if q4 > q3
        else "so, by this measure, they had stopped improving"
    )
    return (
        f" Their mean validation SR was {pct(q3, '.1f')} over the third quarter of their updates and "
        f"{pct(q4, '.1f')} over the last (higher in {rising} of {len(done)} runs), {verdict}."
    )
