#!/usr/bin/env python3
"""Write ``docs/reproduction.md`` (issue 8): the study's headline numbers beside ours, the sweep's size,
status counts and compute, and a verdict with its evidence for each ordering the study reports.

Every number in the report is computed from the Parquet files of one results directory or read from
``docs/study_numbers.toml`` (the study's numbers, typed there once). Inputs, from ``--results DIR``:

* ``metrics.parquet``, ``curves.parquet`` (merged by ``analysis merge``; schemas in
  ``crates/analysis/README.md``);
* ``table1.parquet``, ``table_delta.parquet``, ``table_ci_ddi.parquet``, ``table_reach16.parquet``,
  ``table_hold2.parquet``, ``table_lambda.parquet`` (``analysis table DIR``): the means and the paired
  Wilcoxon p-values are read from these, never recomputed (this script implements no test);
* optionally ``--runs FILE``: the sweep's run list from ``trainer sweep --config FILE --list``
  (``index<TAB>run_id<TAB>overrides`` per line), so runs without results are counted as missing;
* optionally ``--sweep FILE``: the sweep TOML, only for its update cap (``[set] max_updates``, else its
  ``base`` config's, else the protocol's default);
* optionally ``--figures DIR`` (default ``DIR/figures``): figures from ``scripts/figures.py``, linked by
  path relative to the report;
* optionally ``--capped DIR``: the same runs trained to a lower update cap (``metrics.parquet``,
  ``curves.parquet``), for the section "What the cap changed": per variant, SR at the lower cap and
  here, paired by run on (model, δ, λ, k, seed) (run ids differ: their hash covers ``max_updates``),
  the mean paired difference, the number of pairs and the updates trained; descriptive. When only
  some runs have a counterpart (a sweep still running), the pairs that exist are used and counted.

The section "Energy and the energy cost λ" sets the measured energy (min–max over the runs' (id, none)
rows) beside the study's Table 1 range (``[table1] energy_min``/``energy_max`` of the study file) and
reports ``table_lambda``'s paired λ differences of energy and SR per variant, with their tests; it
states them and explains nothing.

The same inputs give the same bytes (no timestamps, no absolute paths unless given as such, sorted
iteration everywhere). Loading and aggregation come from ``scripts/figures.py`` (``load_results``,
``column_values``, ``STUDY_COLUMNS``, ``PER_DELTA_COLUMNS``, ``mean_sd``).

The orderings and their criteria (each part is judged on its own; an ordering is *reproduced* when every
part is, *not reproduced* when any part is not, *inconclusive* otherwise):

1. modular > monolithic in success: for each modular column, its mean SR in table1 exceeds the
   monolithic column's; for "Bi w/ CC, d>0" (the only pair table1 tests) the Bonferroni-adjusted paired
   Wilcoxon p must also be below the significance level.
2. monolithic fragile at intermediate noise, its high-noise rebound hold-driven (monolithic runs,
   (id, none) rows, means over λ and seed per k): at every intermediate k its SR is below its SR at the
   baseline k and below every modular column's SR at that k; its SR at the rebound k exceeds its SR at
   every intermediate k; from the mean of the intermediate k to the rebound k, the hold success
   p_hold rises, and by more than the reach success p_reach.
3. the rebound persists at hold1.5 and collapses at hold4: the rebound test of (2) holds at hold1.5
   and fails at hold4.
4. lowest CCI for "Bi w/ CC, d>0": every other column's mean CCI in table1 exceeds d>0's, each with a
   significant adjusted p (table1 tests each column against d>0).
5. CI and DDI larger with the channel at δ = 0: in table_ci_ddi, "Bi w/ CC, d=0" has the larger mean CI
   and the larger mean DDI than "Bi w/o CC", each with a significant p.

Then the study's further claims (issue 14), under the same rule:

6.–12. one per row of the study's Table 1 (``[table1] metrics`` of the study file): "Bi w/ CC, d>0" has
   the best mean in table1 (highest success_rate, lowest otherwise: the direction in which the tables
   mark the best, checked against their ``best`` flags), each other column's test against it
   significant (the study's asterisks read as our test being significant);
13. contribution 2: d>0 better than d=0 on every one of those rows, with table1's test of the d=0
   column against d>0;
14.–15. one per OOD condition (``[ood] conditions``): d>0 has the best mean ``[ood] metric`` in
   ``table_<condition>`` (Table 1 on the (condition, none) rows), each other column's test significant.

A tested part is *reproduced* when the means are in the study's order and the test is significant,
*not reproduced* when the means are not in that order, and *inconclusive* when they are but the test is
not significant. A descriptive part (no test in the tables) is *reproduced* or *not reproduced* by the
means alone. Missing data make a part *inconclusive*.

Usage: ``python scripts/reproduction.py --results DIR --out docs/reproduction.md [--runs FILE]
[--sweep FILE] [--figures DIR] [--trained-by FILE] [--capped DIR] [--study docs/study_numbers.toml]``
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import re
import sys
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
import figures as fg

SECONDS_PER_HOUR = 3600  # unit conversion: core-seconds to core-hours
PERCENT = 100  # fraction to percent
CONSISTENCY_REL_TOLERANCE = 1e-9  # table1 means vs means recomputed from metrics.parquet (float rounding)
HASH_HEX_DIGITS = 16  # length of the input-file fingerprints printed in the report
RUN_LIST_FIELDS = 3  # index, run_id, overrides: one line of `trainer sweep --list`
LEDGER_FIELDS = ("run_id", "commit")  # one line of the build ledger (--trained-by)
QUARTERS = 4  # a run's updates in quarters: the late-training windows are its third and its last
LATE_WINDOWS = {  # (from, to] as fractions of the run's last update
    "val_sr_q3": ((QUARTERS - 2) / QUARTERS, (QUARTERS - 1) / QUARTERS),
    "val_sr_q4": ((QUARTERS - 1) / QUARTERS, 1),
}

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_STUDY = REPO_ROOT / "docs" / "study_numbers.toml"
TABLE_FILES = ("table1", "table_delta", "table_ci_ddi", "table_reach16", "table_hold2", "table_lambda")
MARKS_BEST = ("table1", "table_delta", "table_reach16", "table_hold2")  # tables that bold a best mean
HIGHER_IS_BETTER = frozenset({"success_rate"})  # the tables' rule: highest SR best, lowest otherwise
PAIR_KEYS = ["model", "delay_steps", "energy_lambda", "noise_k", "seed"]  # one run across caps
NO_DELAY = -1  # delay_steps of the models without a channel, for pairing (null does not join)
STATUSES = ("done", "early_stopped", "diverged", "running")  # docs/protocol.md §3 run statuses, report order
MONOLITHIC_LABEL = fg.MONOLITHIC.label
DPOS_LABEL = fg.CC_DPOS.label
MODULAR_COLUMNS = tuple(c for c in fg.STUDY_COLUMNS if c.model != "monolithic")

LAT = ".4f"  # CI and DDI printed with the study's four decimals

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
INCONCLUSIVE = "inconclusive"


class ReportError(ValueError):
    """An input the report cannot be built from (names the file and what is wrong)."""


# ---- the study's numbers -----------------------------------------------------------------------
@dataclass(frozen=True)
class MeanSd:
    mean: float
    sd: float


@dataclass(frozen=True)
class Study:
    """docs/study_numbers.toml, checked. SR in percent; CI/DDI dimensionless."""

    source: dict
    design: dict
    success_rate: dict[str, MeanSd]
    mono_noise_k: tuple[float, ...]
    mono_sr_range: tuple[float, float]
    lateralization: dict[str, tuple[MeanSd, MeanSd]]  # metric -> (with CC, without CC)
    max_updates_default: int
    alpha: float
    baseline_k: float
    rebound_k: float
    persists_condition: str
    collapses_condition: str
    table1_metrics: tuple[str, ...]  # the study's Table 1 rows, in its order
    energy_range: tuple[float, float]  # the study's Table 1 energy row, lowest and highest
    ood_conditions: tuple[str, ...]  # where the study reports d>0 best out of distribution
    ood_metric: str
    sha: str
    path: Path


def _get(table: dict, key: str, where: str):
    if key not in table:
        raise ReportError(f"study numbers: [{where}] lacks `{key}`")
    return table[key]


def load_study(path: Path) -> Study:
    """Read and check the study numbers; raise :class:`ReportError` naming the missing key or bad label."""
    raw = path.read_bytes()
    data = tomllib.loads(raw.decode("utf-8"))
    labels = {c.label for c in fg.STUDY_COLUMNS}
    sr = {}
    for entry in _get(data, "success_rate", "top level"):
        label = _get(entry, "column", "success_rate")
        if label not in labels:
            raise ReportError(f"study numbers: unknown column {label!r}; known {sorted(labels)}")
        sr[label] = MeanSd(float(_get(entry, "mean_percent", label)), float(_get(entry, "sd_percent", label)))
    missing = labels - set(sr)
    if missing:
        raise ReportError(f"study numbers: no success_rate for {sorted(missing)}")
    lat = {}
    for entry in _get(data, "lateralization", "top level"):
        metric = _get(entry, "metric", "lateralization")
        lat[metric] = (
            MeanSd(float(_get(entry, "with_cc_mean", metric)), float(_get(entry, "with_cc_sd", metric))),
            MeanSd(
                float(_get(entry, "without_cc_mean", metric)), float(_get(entry, "without_cc_sd", metric))
            ),
        )
    for metric in ("ci", "ddi"):
        if metric not in lat:
            raise ReportError(f"study numbers: no lateralization entry for {metric}")
    mono = _get(data, "monolithic_intermediate_noise", "top level")
    protocol = _get(data, "protocol", "top level")
    orderings = _get(data, "orderings", "top level")
    table1 = _get(data, "table1", "top level")
    ood = _get(data, "ood", "top level")
    ood_conditions = tuple(str(c) for c in _get(ood, "conditions", "ood"))
    for condition in ood_conditions:
        if f"table_{condition}" not in TABLE_FILES:
            raise ReportError(
                f"study numbers: [ood] condition {condition!r} has no table (known: {sorted(TABLE_FILES)})"
            )
    return Study(
        source=_get(data, "source", "top level"),
        design=_get(data, "design", "top level"),
        success_rate=sr,
        mono_noise_k=tuple(float(k) for k in _get(mono, "noise_k", "monolithic_intermediate_noise")),
        mono_sr_range=(
            float(_get(mono, "sr_min_percent", "monolithic_intermediate_noise")),
            float(_get(mono, "sr_max_percent", "monolithic_intermediate_noise")),
        ),
        lateralization=lat,
        max_updates_default=int(_get(protocol, "max_updates", "protocol")),
        alpha=float(_get(protocol, "significance_level", "protocol")),
        baseline_k=float(_get(orderings, "baseline_noise_k", "orderings")),
        rebound_k=float(_get(orderings, "rebound_noise_k", "orderings")),
        persists_condition=str(_get(orderings, "rebound_persists_condition", "orderings")),
        collapses_condition=str(_get(orderings, "rebound_collapses_condition", "orderings")),
        table1_metrics=tuple(str(m) for m in _get(table1, "metrics", "table1")),
        energy_range=(float(_get(table1, "energy_min", "table1")), float(_get(table1, "energy_max", "table1"))),
        ood_conditions=ood_conditions,
        ood_metric=str(_get(ood, "metric", "ood")),
        sha=hashlib.sha256(raw).hexdigest()[:HASH_HEX_DIGITS],
        path=path,
    )


# ---- formatting --------------------------------------------------------------------------------
def _missing(x) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x)) or x is pd.NA


def num(x, spec: str = ".4g") -> str:
    """A number for the text; undefined values print as "n/a" (never "nan")."""
    if _missing(x):
        return "n/a"
    return format(float(x), spec)


def pct(x, spec: str = ".2f") -> str:
    """A fraction printed in percent (the study's unit for SR)."""
    return "n/a" if _missing(x) else f"{format(float(x) * PERCENT, spec)} %"


def pp(x) -> str:
    """A difference of fractions in percentage points, signed."""
    return "n/a" if _missing(x) else f"{format(float(x) * PERCENT, '+.2f')} pp"


def metric_text(metric: str, x) -> str:
    """A metric's value as the report prints it: SR in percent, CI/DDI with four decimals."""
    if metric == "success_rate":
        return pct(x)
    return num(x, LAT) if metric in ("ci", "ddi") else num(x)


def pval(x) -> str:
    return num(x, ".3g")


def kval(k: float) -> str:
    return fg.format_number(float(k))


def md_table(headers: Sequence[str], rows: Sequence[Sequence[str]], align: str | None = None) -> str:
    """A Markdown table; ``align`` has one letter per column, l or r (default: first l, rest r)."""
    align = align or "l" + "r" * (len(headers) - 1)
    rule = ["---:" if a == "r" else ":---" for a in align]
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(rule) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def sha_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:HASH_HEX_DIGITS]


def rel(path: Path, start: Path) -> str:
    """``path`` relative to ``start`` with forward slashes (stable across runs from the same layout)."""
    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()


# ---- inputs ------------------------------------------------------------------------------------
@dataclass
class Inputs:
    results_dir: Path
    metrics: pd.DataFrame
    curves: pd.DataFrame | None
    tables: dict[str, pd.DataFrame]
    run_list: pd.DataFrame | None  # index, run_id, model, delay_steps
    runs_path: Path | None
    sweep_path: Path | None
    sweep_cap: tuple[int, str] | None  # (cap, where it came from)
    files: list[Path]
    trained_by: pd.DataFrame | None = None  # run_id, commit: the build that trained each run (--trained-by)
    trained_by_path: Path | None = None
    capped: Capped | None = None  # the same runs at a lower update cap (--capped)


@dataclass
class Capped:
    """A results directory of the same runs at a lower update cap (``--capped DIR``)."""

    results_dir: Path
    metrics: pd.DataFrame
    curves: pd.DataFrame | None


def load_capped(path: Path) -> Capped:
    """Read ``path``'s metrics.parquet (required) and curves.parquet (optional)."""
    loaded = fg.load_results(path)
    if loaded.metrics is None:
        raise ReportError(f"--capped {path}: no {path / 'metrics.parquet'}")
    return Capped(path, loaded.metrics, loaded.curves)


def read_run_list(path: Path) -> pd.DataFrame:
    """Parse ``trainer sweep --list`` output: ``index<TAB>run_id<TAB>key=value ...`` (TOML values)."""
    rows = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) != RUN_LIST_FIELDS:
            raise ReportError(f"{path}:{number}: expected index<TAB>run_id<TAB>overrides, got {line!r}")
        overrides = {}
        for key, value in re.findall(r"(\w+)=(\S+)", parts[2]):
            overrides[key] = tomllib.loads(f"v = {value}")["v"]
        if "model" not in overrides:
            raise ReportError(f"{path}:{number}: the overrides name no model: {parts[2]!r}")
        rows.append(
            {
                "index": int(parts[0]),
                "run_id": parts[1],
                "model": overrides["model"],
                "delay_steps": overrides.get("delay_steps"),
            }
        )
    frame = pd.DataFrame(rows, columns=["index", "run_id", "model", "delay_steps"])
    if frame["run_id"].duplicated().any():
        raise ReportError(
            f"{path}: duplicate run ids {sorted(frame.loc[frame['run_id'].duplicated(), 'run_id'])}"
        )
    return frame


def read_trained_by(path: Path) -> pd.DataFrame:
    """Parse a build ledger: ``run_id<TAB>commit`` per line (``scripts/long_sweep.sh`` writes it), one
    line per run, commits as git hashes."""
    rows = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) != len(LEDGER_FIELDS) or not re.fullmatch(r"[0-9a-f]{7,40}", parts[1]):
            raise ReportError(f"{path}:{number}: expected run_id<TAB>commit (a git hash), got {line!r}")
        rows.append(dict(zip(LEDGER_FIELDS, parts, strict=True)))
    frame = pd.DataFrame(rows, columns=list(LEDGER_FIELDS))
    if frame["run_id"].duplicated().any():
        raise ReportError(f"{path}: runs listed twice {sorted(frame.loc[frame['run_id'].duplicated(), 'run_id'])}")
    return frame


def sweep_cap(path: Path, default: int) -> tuple[int, str]:
    """The sweep's update cap: ``[set] max_updates``, else its ``base`` config's, else the protocol
    default, with a note on where it came from."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    if "max_updates" in data.get("set", {}):
        return int(data["set"]["max_updates"]), f"`[set] max_updates` of `{path.name}`"
    if "base" in data:
        base = (path.parent / data["base"]).resolve()
        base_data = tomllib.loads(base.read_text(encoding="utf-8"))
        if "max_updates" in base_data:
            return int(base_data["max_updates"]), f"`max_updates` of its base config `{base.name}`"
    return default, "the protocol's default (the sweep file sets none)"


def load_inputs(results: Path, runs: Path | None, sweep: Path | None, study: Study) -> Inputs:
    loaded = fg.load_results(results)
    if loaded.metrics is None:
        raise ReportError(f"no {results / 'metrics.parquet'}: merge the runs first (analysis merge)")
    tables = {}
    for name in TABLE_FILES:
        path = results / f"{name}.parquet"
        if not path.exists():
            raise ReportError(f"no {path}: run `cargo run --release -p analysis -- table {results}` first")
        tables[name] = fg.read_parquet(path)
    files = [results / f"{n}.parquet" for n in ("metrics", "curves", *TABLE_FILES)]
    files = [p for p in files if p.exists()]
    run_list = read_run_list(runs) if runs is not None else None
    if runs is not None:
        files.append(runs)
    cap = sweep_cap(sweep, study.max_updates_default) if sweep is not None else None
    if sweep is not None:
        files.append(sweep)
    return Inputs(results, loaded.metrics, loaded.curves, tables, run_list, runs, sweep, cap, files)


# ---- table lookups -----------------------------------------------------------------------------
def comparisons(table: pd.DataFrame) -> int:
    """The table's Bonferroni multiplicity (its `comparisons` column, one value per table)."""
    values = set(int(v) for v in table["comparisons"])
    if len(values) != 1:
        raise ReportError(
            f"{table['table'].iloc[0]}.parquet: several Bonferroni multiplicities {sorted(values)}"
        )
    return values.pop()


def table_row(table: pd.DataFrame, metric: str, column: str) -> pd.Series | None:
    rows = table[(table["metric"] == metric) & (table["column"] == column)]
    if rows.empty:
        return None
    if len(rows) > 1:
        raise ReportError(f"{rows['table'].iloc[0]}: {len(rows)} rows for ({metric}, {column})")
    return rows.iloc[0]


def check_significance(tables: dict[str, pd.DataFrame], alpha: float) -> None:
    """The tables' ``significant`` flag must be adjusted p < alpha (the report states that rule)."""
    for name, table in tables.items():
        tested = table[table["p_adjusted"].notna()]
        flagged = tested["significant"].astype(bool)
        if not (flagged == (tested["p_adjusted"] < alpha)).all():
            raise ReportError(f"{name}.parquet: `significant` is not p_adjusted < {alpha}")


def check_best_direction(tables: dict[str, pd.DataFrame]) -> None:
    """The tables' ``best`` flag must mark the highest mean of success_rate and the lowest of every
    other metric (the direction the verdicts use, :data:`HIGHER_IS_BETTER`)."""
    for name in MARKS_BEST:
        table = tables[name]
        for metric, rows in table.groupby("metric", sort=True):
            means = rows["mean"].dropna()
            if means.empty:
                continue
            best = means.max() if metric in HIGHER_IS_BETTER else means.min()
            if not (rows["best"].astype(bool) == (rows["mean"] == best)).all():
                raise ReportError(
                    f"{name}.parquet: `best` of {metric} is not the {_direction(metric)} mean, the "
                    "direction this report judges by"
                )


def check_table1_matches_metrics(inputs: Inputs) -> None:
    """table1's SR means must equal the means recomputed from metrics.parquet (stale tables fail)."""
    table = inputs.tables["table1"]
    for column in fg.STUDY_COLUMNS:
        values = fg.column_values(inputs.metrics, column)
        row = table_row(table, "success_rate", column.label)
        if row is not None and int(row["n"]) == 0:
            row = None  # `analysis table` lists every column; one without runs has n = 0
        if values.empty and row is None:
            continue
        if values.empty or row is None:
            raise ReportError(f"table1.parquet and metrics.parquet disagree on whether {column.label} exists")
        mean, _ = fg.mean_sd(values["success_rate"])
        if not math.isclose(mean, float(row["mean"]), rel_tol=CONSISTENCY_REL_TOLERANCE):
            raise ReportError(
                f"table1.parquet is stale: {column.label} SR mean {row['mean']!r} there, {mean!r} from "
                f"metrics.parquet; rerun `analysis table {inputs.results_dir}`"
            )


# ---- verdicts ----------------------------------------------------------------------------------
@dataclass
class Part:
    claim: str
    evidence: str
    verdict: str


@dataclass
class Ordering:
    title: str
    criterion: str
    parts: list[Part] = field(default_factory=list)
    detail: str = ""  # extra Markdown (an evidence table) shown under the parts
    number: int = 0  # position in the issue's list, set by `orderings`

    @property
    def verdict(self) -> str:
        return combine([p.verdict for p in self.parts])


def combine(verdicts: Sequence[str]) -> str:
    """Reproduced if every part is, not reproduced if any part is not, else inconclusive."""
    if not verdicts:
        return INCONCLUSIVE
    if NOT_REPRODUCED in verdicts:
        return NOT_REPRODUCED
    if all(v == REPRODUCED for v in verdicts):
        return REPRODUCED
    return INCONCLUSIVE


def tested_greater(table: pd.DataFrame, metric: str, higher: str, lower: str, alpha: float) -> Part:
    """Part "mean(higher) > mean(lower)" judged with the table's paired test between the two columns
    (one of them must be the table's reference column)."""
    return tested_order(table, metric, higher, lower, alpha, greater=True)


def tested_better(table: pd.DataFrame, metric: str, better: str, other: str, alpha: float) -> Part:
    """Part "``better`` has the better mean than ``other``" in the tables' direction (higher
    success_rate, lower otherwise: :data:`HIGHER_IS_BETTER`), judged with the table's test."""
    return tested_order(table, metric, better, other, alpha, greater=metric in HIGHER_IS_BETTER)


def tested_order(
    table: pd.DataFrame, metric: str, first: str, second: str, alpha: float, greater: bool
) -> Part:
    """Part "mean(first) > mean(second)" (``greater``) or "<" (not ``greater``), judged with the
    table's paired test between the two columns (one of them must be the table's reference)."""
    higher, lower = first, second
    claim = f"{metric}: {first} {'>' if greater else '<'} {second}"
    a, b = table_row(table, metric, higher), table_row(table, metric, lower)
    if a is None or b is None:
        absent = higher if a is None else lower
        return Part(claim, f"no {absent} row in {table['table'].iloc[0]}.parquet", INCONCLUSIVE)
    test = a if pd.notna(a["p_adjusted"]) else b
    if pd.isna(test["p_adjusted"]) or test["reference"] not in (higher, lower):
        return Part(claim, f"{table['table'].iloc[0]} does not test {higher} against {lower}", INCONCLUSIVE)
    significant = float(test["p_adjusted"]) < alpha
    evidence = (
        f"{metric_text(metric, a['mean'])} vs {metric_text(metric, b['mean'])}; paired Wilcoxon "
        f"over {int(test['n_paired'])} matched settings: W = {num(test['statistic'])}, "
        f"p = {pval(test['p_value'])}, p×{int(test['comparisons'])} = {pval(test['p_adjusted'])} "
        f"({'significant' if significant else 'not significant'})"
    )
    if _missing(a["mean"]) or _missing(b["mean"]):
        return Part(claim, evidence, INCONCLUSIVE)
    in_order = float(a["mean"]) > float(b["mean"]) if greater else float(a["mean"]) < float(b["mean"])
    if not in_order:
        return Part(claim, evidence + "; the means are in the other order", NOT_REPRODUCED)
    return Part(claim, evidence, REPRODUCED if significant else INCONCLUSIVE)


def descriptive_greater(claim: str, higher: float, lower: float, evidence: str) -> Part:
    """Part judged by the means alone (no test in the tables)."""
    if _missing(higher) or _missing(lower):
        return Part(claim, evidence, INCONCLUSIVE)
    return Part(claim, evidence, REPRODUCED if higher > lower else NOT_REPRODUCED)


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


def _klist(ks: Sequence[float]) -> str:
    return "{" + ", ".join(kval(k) for k in ks) + "}"


def rebound_part(mono: pd.DataFrame, study: Study, condition: str, expect: bool) -> Part:
    """The rebound test: SR(rebound k) > SR(k) for every intermediate k, at ``condition``;
    ``expect`` False means the study reports the rebound gone (the part claims its absence)."""
    top = at_k(mono, study.rebound_k, "success_rate")
    mids = [at_k(mono, k, "success_rate") for k in study.mono_noise_k]
    evidence = f"SR at k = {kval(study.rebound_k)}: {pct(top)}; " + ", ".join(
        f"k = {kval(k)}: {pct(v)}" for k, v in zip(study.mono_noise_k, mids, strict=True)
    )
    word = "persists" if expect else "collapses"
    relation = "> SR at every" if expect else "≤ SR at some"
    claim = (
        f"{condition}: the rebound {word} (SR at k = {kval(study.rebound_k)} {relation} "
        f"k ∈ {_klist(study.mono_noise_k)})"
    )
    if _missing(top) or any(_missing(v) for v in mids):
        return Part(claim, evidence + " (a noise level has no runs)", INCONCLUSIVE)
    rebound = all(top > v for v in mids)
    return Part(claim, evidence, REPRODUCED if rebound == expect else NOT_REPRODUCED)


# ---- the orderings -----------------------------------------------------------------------------
def ordering_success(inputs: Inputs, study: Study) -> Ordering:
    table = inputs.tables["table1"]
    o = Ordering(
        "Modular controllers succeed more often than the monolithic one",
        "For each modular column (Bi w/ CC d>0, Bi w/ CC d=0, Bi w/o CC), its mean SR in "
        f"`table1.parquet` exceeds the Monolithic column's. For {DPOS_LABEL}, the pair table1 tests, "
        f"the two-sided paired Wilcoxon p after Bonferroni ×{comparisons(table)} must also be below "
        f"{num(study.alpha)}; the other two pairs are not tested in the tables and are judged by their "
        "means.",
    )
    o.parts.append(tested_greater(table, "success_rate", DPOS_LABEL, MONOLITHIC_LABEL, study.alpha))
    mono = table_row(table, "success_rate", MONOLITHIC_LABEL)
    for column in MODULAR_COLUMNS:
        if column.label == DPOS_LABEL:
            continue
        row = table_row(table, "success_rate", column.label)
        hi = math.nan if row is None else float(row["mean"])
        lo = math.nan if mono is None else float(mono["mean"])
        o.parts.append(
            descriptive_greater(
                f"success_rate: {column.label} > {MONOLITHIC_LABEL}",
                hi,
                lo,
                f"{pct(hi)} vs {pct(lo)} (means; not tested in the tables)",
            )
        )
    return o


def _mono_table(inputs: Inputs, study: Study) -> tuple[pd.DataFrame, str]:
    """Monolithic per k at id, the two hold conditions, and the modular columns' SR at id."""
    metrics = inputs.metrics
    mono = by_k(metrics, fg.MONOLITHIC)
    conditions = (study.persists_condition, study.collapses_condition)
    mono_hold = {c: by_k(metrics, fg.MONOLITHIC, c) for c in conditions}
    modular = {c.label: by_k(metrics, c) for c in MODULAR_COLUMNS}
    ks = sorted(set(mono.index) | set().union(*[set(f.index) for f in modular.values()]))
    headers = ["k", "runs", "SR", "p_reach", "p_hold"] + [f"SR {c}" for c in conditions]
    headers += [f"SR {label}" for label in modular]
    rows = []
    for k in ks:
        row = [kval(k), num(at_k(mono, k, "n"), ".0f")]
        row += [pct(at_k(mono, k, name)) for name in ("success_rate", "p_reach", "p_hold")]
        row += [pct(at_k(mono_hold[c], k, "success_rate")) for c in conditions]
        row += [pct(at_k(modular[label], k, "success_rate")) for label in modular]
        rows.append(row)
    text = (
        "Monolithic runs per k (means over λ and seed; (condition, none) rows; p_reach and p_hold are the "
        "active hand's success rates averaged over the left- and right-active trials), beside the modular "
        "columns' SR at id:\n\n" + md_table(headers, rows)
    )
    return mono, text


def ordering_fragile(inputs: Inputs, study: Study) -> Ordering:
    mids = _klist(study.mono_noise_k)
    o = Ordering(
        "The monolithic controller is fragile at intermediate noise, "
        "and its high-noise rebound is hold-driven",
        f"From the monolithic (id, none) rows, means over λ and seed per k: (a) at every k ∈ {mids} its SR "
        f"is below its SR at k = {kval(study.baseline_k)} and below every modular column's SR at that k; "
        f"(b) its SR at k = {kval(study.rebound_k)} exceeds its SR at every k ∈ {mids}; (c) from the mean "
        f"over k ∈ {mids} to k = {kval(study.rebound_k)}, p_hold rises, and by more than p_reach. "
        "Descriptive: the tables hold no per-k test. The study reports the monolithic SR at these k at "
        f"{num(study.mono_sr_range[0], 'g')}–{num(study.mono_sr_range[1], 'g')} %.",
    )
    mono, o.detail = _mono_table(inputs, study)
    modular = {c.label: by_k(inputs.metrics, c) for c in MODULAR_COLUMNS}
    base = at_k(mono, study.baseline_k, "success_rate")
    for k in study.mono_noise_k:
        sr = at_k(mono, k, "success_rate")
        o.parts.append(
            descriptive_greater(
                f"k = {kval(k)}: Monolithic SR < its SR at k = {kval(study.baseline_k)}",
                base,
                sr,
                f"{pct(sr)} vs {pct(base)} (study: {num(study.mono_sr_range[0], 'g')}–"
                f"{num(study.mono_sr_range[1], 'g')} %)",
            )
        )
        others = {label: at_k(frame, k, "success_rate") for label, frame in modular.items()}
        lowest = min(others.values(), default=math.nan) if others else math.nan
        if any(_missing(v) for v in others.values()):
            lowest = math.nan
        o.parts.append(
            descriptive_greater(
                f"k = {kval(k)}: Monolithic SR < every modular column's",
                lowest,
                sr,
                f"{pct(sr)} vs " + ", ".join(f"{label} {pct(v)}" for label, v in others.items()),
            )
        )
    rebound = rebound_part(mono, study, "id", expect=True)
    o.parts.append(rebound)
    mid = {name: [at_k(mono, k, name) for k in study.mono_noise_k] for name in ("p_reach", "p_hold")}
    top = {name: at_k(mono, study.rebound_k, name) for name in ("p_reach", "p_hold")}
    delta = {
        name: math.nan if any(_missing(v) for v in mid[name]) else top[name] - sum(mid[name]) / len(mid[name])
        for name in mid
    }
    evidence = (
        f"Δp_hold = {pp(delta['p_hold'])}, Δp_reach = {pp(delta['p_reach'])} "
        f"(k = {kval(study.rebound_k)} minus the mean over k ∈ {mids})"
    )
    claim = "the rebound is hold-driven: Δp_hold > 0 and Δp_hold > Δp_reach"
    if _missing(delta["p_hold"]) or _missing(delta["p_reach"]):
        o.parts.append(Part(claim, evidence, INCONCLUSIVE))
    else:
        ok = delta["p_hold"] > 0 and delta["p_hold"] > delta["p_reach"]
        o.parts.append(Part(claim, evidence, REPRODUCED if ok else NOT_REPRODUCED))
    return o


def ordering_rebound_conditions(inputs: Inputs, study: Study) -> Ordering:
    mids = _klist(study.mono_noise_k)
    o = Ordering(
        f"The monolithic rebound persists at {study.persists_condition} and collapses at "
        f"{study.collapses_condition}",
        f"The rebound test of the previous ordering, SR at k = {kval(study.rebound_k)} above the SR at "
        f"every k ∈ {mids} (monolithic, lesion none, means over λ and seed), holds at "
        f"{study.persists_condition} and fails at {study.collapses_condition}. Descriptive. The per-k SR at "
        "both conditions is in the previous ordering's table.",
    )
    for condition, expect in ((study.persists_condition, True), (study.collapses_condition, False)):
        o.parts.append(rebound_part(by_k(inputs.metrics, fg.MONOLITHIC, condition), study, condition, expect))
    return o


def ordering_cci(inputs: Inputs, study: Study) -> Ordering:
    table = inputs.tables["table1"]
    o = Ordering(
        f"{DPOS_LABEL} has the lowest co-contraction (CCI)",
        f"Every other column's mean CCI in `table1.parquet` exceeds {DPOS_LABEL}'s, each with a "
        f"two-sided paired Wilcoxon p after Bonferroni ×{comparisons(table)} below {num(study.alpha)} "
        f"(table1 tests each column against {DPOS_LABEL}).",
    )
    for column in fg.STUDY_COLUMNS:
        if column.label != DPOS_LABEL:
            o.parts.append(tested_greater(table, "cci", column.label, DPOS_LABEL, study.alpha))
    return o


def ordering_ci_ddi(inputs: Inputs, study: Study) -> Ordering:
    table = inputs.tables["table_ci_ddi"]
    o = Ordering(
        "CI and DDI are larger with the channel at δ = 0",
        f"In `table_ci_ddi.parquet`, {fg.CC_D0.label} has a larger mean CI and a larger mean DDI than "
        f"{fg.BILATERAL.label}, each with a two-sided paired Wilcoxon p below {num(study.alpha)} (one "
        "comparison per metric).",
    )
    for metric in ("ci", "ddi"):
        o.parts.append(tested_greater(table, metric, fg.CC_D0.label, fg.BILATERAL.label, study.alpha))
    return o


def _direction(metric: str) -> str:
    """ "highest" for a metric whose best mean is the highest (SR), else "lowest"."""
    return "highest" if metric in HIGHER_IS_BETTER else "lowest"


def claim_table1_row(inputs: Inputs, study: Study, metric: str) -> Ordering:
    """The study's Table 1 row ``metric``: Bi w/ CC, d>0 best, each other column significantly worse."""
    table = inputs.tables["table1"]
    o = Ordering(
        f"Table 1, {metric}: {DPOS_LABEL} is best, with asterisks where significant",
        f"In `table1.parquet`, {DPOS_LABEL} has the {_direction(metric)} mean {metric} of the four "
        "columns (the tables mark the highest success_rate and the lowest of every other metric as the "
        f"best), and each other column's two-sided paired Wilcoxon p against {DPOS_LABEL} after "
        f"Bonferroni ×{comparisons(table)} is below {num(study.alpha)} (the study's asterisks, read as "
        "our test being significant).",
    )
    for column in fg.STUDY_COLUMNS:
        if column.label != DPOS_LABEL:
            o.parts.append(tested_better(table, metric, DPOS_LABEL, column.label, study.alpha))
    return o


def claim_d_positive_beats_d0(inputs: Inputs, study: Study) -> Ordering:
    """The study's contribution 2: Bi w/ CC, d>0 better than d=0 on every Table 1 row."""
    table = inputs.tables["table1"]
    o = Ordering(
        f"Contribution 2: {DPOS_LABEL} beats {fg.CC_D0.label} on every row of Table 1",
        f"For each of the study's Table 1 rows ({', '.join(study.table1_metrics)}), {DPOS_LABEL}'s mean in "
        f"`table1.parquet` is better than {fg.CC_D0.label}'s (higher success_rate, lower otherwise), "
        f"with table1's paired Wilcoxon test of {fg.CC_D0.label} against {DPOS_LABEL} significant "
        f"after Bonferroni ×{comparisons(table)}.",
    )
    for metric in study.table1_metrics:
        o.parts.append(tested_better(table, metric, DPOS_LABEL, fg.CC_D0.label, study.alpha))
    return o


def claim_ood(inputs: Inputs, study: Study, condition: str) -> Ordering:
    """The study's OOD section at ``condition``: Bi w/ CC, d>0 best, tested as in Table 1."""
    name = f"table_{condition}"
    table = inputs.tables[name]
    metric = study.ood_metric
    o = Ordering(
        f"Out of distribution, {condition}: {DPOS_LABEL} is best",
        f"In `{name}.parquet` (Table 1's columns and tests on the ({condition}, none) rows), "
        f"{DPOS_LABEL} has the {_direction(metric)} mean {metric}, each other column's paired Wilcoxon "
        f"p against it after Bonferroni ×{comparisons(table)} below {num(study.alpha)}.",
    )
    for column in fg.STUDY_COLUMNS:
        if column.label != DPOS_LABEL:
            o.parts.append(tested_better(table, metric, DPOS_LABEL, column.label, study.alpha))
    return o


def orderings(inputs: Inputs, study: Study) -> list[Ordering]:
    """The issue's five orderings, then the study's further claims (issue 14): one per Table 1 row,
    contribution 2, and one per OOD condition; numbered from 1 in that order."""
    items = [
        ordering_success(inputs, study),
        ordering_fragile(inputs, study),
        ordering_rebound_conditions(inputs, study),
        ordering_cci(inputs, study),
        ordering_ci_ddi(inputs, study),
    ]
    items += [claim_table1_row(inputs, study, metric) for metric in study.table1_metrics]
    items.append(claim_d_positive_beats_d0(inputs, study))
    items += [claim_ood(inputs, study, condition) for condition in study.ood_conditions]
    for number, item in enumerate(items, start=1):
        item.number = number
    return items


# ---- the sweep: size, statuses, compute ---------------------------------------------------------
def variant_of(model: str, delay) -> str:
    """The per-variant label (figures' PER_DELTA_COLUMNS) of a run."""
    for column in fg.PER_DELTA_COLUMNS:
        if column.model == model and (
            column.deltas is None or (not _missing(delay) and int(delay) in column.deltas)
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
    metrics = inputs.metrics
    lines = ["## The sweep", ""]
    grid = {
        "λ (energy_lambda)": sorted(metrics["energy_lambda"].unique()),
        "k (noise_k)": sorted(metrics["noise_k"].unique()),
        "seed": sorted(int(s) for s in metrics["seed"].unique()),
    }
    lines.append(
        f"{len(runs)} runs with results in `{rel(inputs.results_dir, out_dir)}`: "
        + "; ".join(f"{name} ∈ {_klist(v)}" for name, v in grid.items())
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

    # statuses per variant, with missing runs from the run list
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

    # update cap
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

    # compute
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
    return "\n".join(lines)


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


def _still_learning(runs: pd.DataFrame) -> str:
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


# ---- headline numbers --------------------------------------------------------------------------
def section_headline(inputs: Inputs, study: Study, results_rel: str) -> str:
    table1 = inputs.tables["table1"]
    lines = ["## The study's headline numbers beside ours", ""]
    lines.append(
        "Success rate SR (docs/protocol.md §5), mean ± sample sd over matched settings (λ, k, seed), (id, none) "
        f"rows; {DPOS_LABEL} averages δ ∈ {_klist(fg.DELTAS_POSITIVE)} within each setting. Ours from "
        f"`table1.parquet`; the study's from `{study.path.name}` "
        f"({study.design['matched_settings_per_column']} settings per column). p: our paired Wilcoxon "
        f"against {DPOS_LABEL}, Bonferroni ×{comparisons(table1)}."
    )
    lines.append("")
    rows = []
    for column in fg.STUDY_COLUMNS:
        s = study.success_rate[column.label]
        row = table_row(table1, "success_rate", column.label)
        if row is None:
            rows.append([column.label, f"{num(s.mean, '.2f')} % ± {num(s.sd, '.2f')}", "no runs", "", "", ""])
            continue
        diff = float(row["mean"]) * PERCENT - s.mean
        rows.append(
            [
                column.label,
                f"{num(s.mean, '.2f')} % ± {num(s.sd, '.2f')}",
                f"{pct(row['mean'])} ± {num(row['sd'] * PERCENT, '.2f')}",
                num(diff, "+.2f"),
                str(int(row["n"])),
                "reference" if row["column"] == row["reference"] else pval(row["p_adjusted"]),
            ]
        )
    lines.append(
        md_table(
            ["column", "study SR", "our SR", "ours − study (pp)", "settings", f"p×{comparisons(table1)}"],
            rows,
        )
    )
    lines.append("")
    mono = by_k(inputs.metrics, fg.MONOLITHIC)
    per_k = [(k, at_k(mono, k, "success_rate")) for k in study.mono_noise_k]
    lo, hi = study.mono_sr_range
    lines.append(
        f"Monolithic SR at k ∈ {_klist(study.mono_noise_k)}: study {num(lo, 'g')}–{num(hi, 'g')} %; ours "
        + ", ".join(f"{pct(v)} at k = {kval(k)}" for k, v in per_k)
        + " (means over λ and seed)."
    )
    lines.append("")
    table = inputs.tables["table_ci_ddi"]
    rows = []
    for metric in ("ci", "ddi"):
        with_cc, without_cc = study.lateralization[metric]
        ours_with = table_row(table, metric, fg.CC_D0.label)
        ours_without = table_row(table, metric, fg.BILATERAL.label)
        test = ours_with if ours_with is not None else None
        rows.append(
            [
                metric.upper(),
                f"{num(with_cc.mean, LAT)} ± {num(with_cc.sd, LAT)}",
                f"{num(without_cc.mean, LAT)} ± {num(without_cc.sd, LAT)}",
                "n/a"
                if ours_with is None
                else f"{num(ours_with['mean'], LAT)} ± {num(ours_with['sd'], LAT)}",
                "n/a"
                if ours_without is None
                else f"{num(ours_without['mean'], LAT)} ± {num(ours_without['sd'], LAT)}",
                "n/a" if test is None else str(int(test["n_paired"])),
                "n/a" if test is None else pval(test["p_value"]),
            ]
        )
    lines.append(
        "CI and DDI at δ = 0 (docs/protocol.md §5), mean ± sd over matched settings; ours from "
        f"`table_ci_ddi.parquet`, p: paired Wilcoxon {fg.CC_D0.label} vs {fg.BILATERAL.label}."
    )
    lines.append("")
    lines.append(
        md_table(
            ["metric", "study w/ CC", "study w/o CC", "our w/ CC", "our w/o CC", "pairs", "p"],
            rows,
        )
    )
    lines.append("")
    delta = inputs.tables["table_delta"]
    rows = []
    for _, row in delta[delta["metric"] == "success_rate"].iterrows():
        rows.append(
            [
                str(row["column"]),
                f"{pct(row['mean'])} ± {num(row['sd'] * PERCENT, '.2f')}",
                str(int(row["n"])),
                "reference" if row["column"] == row["reference"] else pval(row["p_adjusted"]),
            ]
        )
    if rows:
        lines.append(
            f"Beyond the study, SR per δ (`table_delta.parquet`; p: paired Wilcoxon against "
            f"{fg.BILATERAL.label}, Bonferroni ×{comparisons(delta)}):"
        )
        lines.append("")
        lines.append(md_table(["column", "our SR", "settings", f"p×{comparisons(delta)}"], rows))
        lines.append("")
    lines.append("Full tables: " + ", ".join(f"[`{n}.md`]({results_rel}/{n}.md)" for n in TABLE_FILES) + ".")
    lines.append("")
    return "\n".join(lines)


# ---- orderings section -------------------------------------------------------------------------
def part_counts(o: Ordering) -> str:
    """ "2 reproduced, 1 inconclusive" for an ordering's parts, in a fixed order."""
    verdicts = [p.verdict for p in o.parts]
    return ", ".join(
        f"{verdicts.count(v)} {v}" for v in (REPRODUCED, INCONCLUSIVE, NOT_REPRODUCED) if v in verdicts
    )


def section_summary(items: list[Ordering]) -> str:
    rows = [[f"({o.number})", o.title, f"**{o.verdict}**", part_counts(o)] for o in items]
    return "\n".join(
        [
            "## Verdicts",
            "",
            md_table(["", "ordering or claim (study)", "verdict here", "parts"], rows, "llll"),
            "",
            (
                "Each ordering or claim is split into parts. A part with a test in the committed tables is "
                "*reproduced* when the means are in the study's order and the test is significant, *not "
                "reproduced* when the means are in the other order, *inconclusive* when they are in order "
                "but the test is not significant. A part without a test is judged by the means alone. "
                "Missing data make a part inconclusive. An ordering is reproduced when all its parts are, "
                "not reproduced when any part is not, inconclusive otherwise. Definitions: "
                "`scripts/reproduction.py` (module docstring)."
            ),
            "",
        ]
    )


def section_orderings(items: list[Ordering]) -> str:
    lines = ["## The orderings and claims, with their evidence", ""]
    for o in items:
        lines.append(f"### ({o.number}) {o.title}: {o.verdict}")
        lines.append("")
        lines.append(f"Criterion. {o.criterion}")
        lines.append("")
        lines.append(
            md_table(
                ["part", "evidence", "verdict"], [[p.claim, p.evidence, p.verdict] for p in o.parts], "lll"
            )
        )
        lines.append("")
        if o.detail:
            lines.append(o.detail)
            lines.append("")
    return "\n".join(lines)


# ---- figures -----------------------------------------------------------------------------------
FIGURES = (
    ("learning_curves", "Learning curves: validation SR and loss per column (justifies the update cap)"),
    ("sr_box", "Success rate per column, one dot per matched setting"),
    ("sr_heatmap_id", "Mean SR per (λ, k) cell, condition id"),
    ("sr_heatmap_hold1.5", "Mean SR per (λ, k) cell, condition hold1.5"),
    ("sr_heatmap_hold4", "Mean SR per (λ, k) cell, condition hold4"),
    ("mono_reach_hold_by_k", "Monolithic: reach vs hold success per k"),
    ("mono_sr_maps", "Monolithic: SR maps at id, hold1.5 and hold4"),
    ("bars_by_k", "Energy, CCI and SR per k"),
    ("ci_ddi_delta0", "CI and DDI at δ = 0, Bi w/ CC vs Bi w/o CC"),
)


def section_figures(figures_dir: Path, out_dir: Path) -> str:
    known = {spec.name for spec in fg.catalogue()}
    lines = ["## Figures", ""]
    lines.append(
        f"From `scripts/figures.py`, in `{rel(figures_dir, out_dir)}` (every figure also per δ there)."
    )
    lines.append("")
    absent = []
    for name, caption in FIGURES:
        if name not in known:
            raise ReportError(f"figure {name!r} is not in scripts/figures.py's catalogue")
        path = figures_dir / f"{name}.png"
        if path.exists():
            lines.append(f"**{caption}** ([svg]({rel(figures_dir / (name + '.svg'), out_dir)}))")
            lines.append("")
            lines.append(f"![{caption}]({rel(path, out_dir)})")
            lines.append("")
        else:
            absent.append(name)
    if absent:
        lines.append(
            "Not generated yet (run `scripts/figures.py --results DIR`): "
            + ", ".join(f"`{n}`" for n in absent)
            + "."
        )
        lines.append("")
    return "\n".join(lines)


# ---- differences -------------------------------------------------------------------------------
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
            f"- Grid: λ ∈ {_klist(lams)} here, {_klist(design['energy_lambda'])} in the study; "
            f"k ∈ {_klist(ks)} here, {_klist(design['noise_k'])} in the study; {seeds} seed(s) here, "
            f"{design['seeds']} in the study. {len(runs)} runs here against {design['runs']}; {settings} "
            f"matched settings per column against {design['matched_settings_per_column']}, so the paired "
            "tests have less power and each cell of a heat map is a mean over few seeds."
        ),
        (
            f"- Update cap: {cap_text} here; the protocol's default is {study.max_updates_default} "
            "(docs/protocol.md §3, this project's choice). Runs stopped by the cap were evaluated with the best "
            "parameters found until then." + _still_learning(runs)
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



# ---- energy and λ ------------------------------------------------------------------------------
def headline_rows(metrics: pd.DataFrame) -> pd.DataFrame:
    """The (id, none) rows: one per run."""
    return metrics[(metrics["condition"] == "id") & (metrics["lesion"] == "none")]


def energy_scale_text(inputs: Inputs, study: Study) -> str:
    """The measured energy range (over runs, and over table1's column means) beside the study's
    Table 1 range; energy is the §5 energetic cost (dimensionless)."""
    energy = headline_rows(inputs.metrics)["energy"].dropna()
    t1 = inputs.tables["table1"]
    means = t1.loc[t1["metric"] == "energy", "mean"].dropna()
    lo, hi = study.energy_range
    ratio = lo / float(energy.max()) if len(energy) and float(energy.max()) > 0 else math.nan
    return (
        "Energy (docs/protocol.md §5: Σ over the 12 muscles of u², the command before the noise, mean "
        "over steps and trials; (id, none) rows): "
        f"{num(energy.min(), '.3g')}–{num(energy.max(), '.3g')} over the {len(energy)} runs here, "
        f"{num(means.min(), '.3g')}–{num(means.max(), '.3g')} across table1's column means; the study's "
        f"Table 1: {num(lo, 'g')}–{num(hi, 'g')} (`{study.path.name}`). The study's lowest value is "
        f"{num(ratio, '.3g')} times the highest here."
    )


def _lambda_value(metric: str, x, signed: bool = False) -> str:
    """A λ-table value: SR in percent (differences in percentage points), energy with 3 digits."""
    if metric == "success_rate":
        return pp(x) if signed else pct(x)
    return num(x, "+.3g" if signed else ".3g")


def lambda_rows(table: pd.DataFrame, metric: str) -> list[list[str]]:
    """Per (variant, λ above the reference) of the λ table: both means, the mean paired
    difference, pairs and the test, in the table's row order."""
    rows = table[table["metric"] == metric]
    out = []
    for _, row in rows[rows["n_paired"].notna()].iterrows():
        ref = rows[(rows["variant"] == row["variant"]) & (rows["energy_lambda"] == row["reference_lambda"])]
        ref_mean = ref["mean"].iloc[0] if len(ref) else math.nan
        significant = bool(row["significant"]) if pd.notna(row["significant"]) else False
        out.append(
            [
                str(row["variant"]),
                kval(row["energy_lambda"]),
                _lambda_value(metric, ref_mean),
                _lambda_value(metric, row["mean"]),
                _lambda_value(metric, row["mean_difference"], signed=True),
                str(int(row["n_paired"])),
                num(row["statistic"]),
                pval(row["p_value"]),
                pval(row["p_adjusted"]) + (" (significant)" if significant else ""),
            ]
        )
    return out


def _significant_count(table: pd.DataFrame, metric: str) -> tuple[int, int]:
    """(significant, tested) λ comparisons of ``metric`` in the λ table."""
    tested = table[(table["metric"] == metric) & table["p_adjusted"].notna()]
    return int(tested["significant"].astype(bool).sum()), len(tested)


def section_energy(inputs: Inputs, study: Study) -> str:
    """The energy scale beside the study's, and the measured effect of λ from `table_lambda`."""
    table = inputs.tables["table_lambda"]
    lines = ["## Energy and the energy cost λ", "", energy_scale_text(inputs, study), ""]
    tested = table[table["n_paired"].notna()]
    if tested.empty:
        lines += ["The runs have a single λ (or none), so `table_lambda.parquet` tests no effect of λ.", ""]
        return "\n".join(lines)
    reference = kval(tested["reference_lambda"].iloc[0])
    m = comparisons(table)
    lines.append(
        f"The effect of λ, from `table_lambda.parquet`: per variant, the runs at each λ against those at "
        f"λ = {reference} with the same (k, seed); the difference is the value at λ minus the value at "
        f"λ = {reference}, averaged over the pairs; two-sided paired Wilcoxon, Bonferroni ×{m}."
    )
    lines.append("")
    headers = ["variant", "λ", f"mean at λ = {reference}", "mean at λ", "mean paired difference", "pairs",
               "W", "p", f"p×{m}"]
    for metric in ("energy", "success_rate"):
        lines.append(f"**{metric}**")
        lines.append("")
        lines.append(md_table(headers, lambda_rows(table, metric)))
        lines.append("")
    energy_sig, energy_n = _significant_count(table, "energy")
    sr_sig, sr_n = _significant_count(table, "success_rate")
    lower = int((tested[tested["metric"] == "energy"]["mean_difference"] < 0).sum())
    lines.append(
        f"Significant after Bonferroni ×{m}: {energy_sig} of {energy_n} energy differences and {sr_sig} of "
        f"{sr_n} SR differences. The mean paired energy difference is negative (less energy at the higher "
        f"λ) in {lower} of {energy_n}."
    )
    lines.append("")
    return "\n".join(lines)


# ---- what the cap changed ----------------------------------------------------------------------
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


# ---- the report --------------------------------------------------------------------------------
def render(inputs: Inputs, study: Study, out: Path, figures_arg: Path | None) -> str:
    """The whole report (Markdown). ``figures_arg`` is the ``--figures`` option (None: RESULTS/figures).

    Raises :class:`ReportError` when the tables are stale or inconsistent with the stated rules."""
    figures_dir = figures_arg if figures_arg is not None else inputs.results_dir / "figures"
    out_dir = out.parent
    check_significance(inputs.tables, study.alpha)
    check_best_direction(inputs.tables)
    check_table1_matches_metrics(inputs)
    runs = run_summary(inputs)
    items = orderings(inputs, study)
    results_rel = rel(inputs.results_dir, out_dir)
    cwd = Path.cwd()
    command = (
        f".venv-figures/bin/python scripts/reproduction.py --results {rel(inputs.results_dir, cwd)} "
        f"--out {rel(out, cwd)}"
    )
    if inputs.runs_path is not None:
        command += f" --runs {rel(inputs.runs_path, cwd)}"
    if inputs.sweep_path is not None:
        command += f" --sweep {rel(inputs.sweep_path, cwd)}"
    if figures_arg is not None:
        command += f" --figures {rel(figures_arg, cwd)}"
    if inputs.trained_by_path is not None:
        command += f" --trained-by {rel(inputs.trained_by_path, cwd)}"
    if inputs.capped is not None:
        command += f" --capped {rel(inputs.capped.results_dir, cwd)}"
    header = [
        "# Reproduction: our reduced sweep beside the study",
        "",
        (
            f'Study: "{study.source["study"]}". Generated by `scripts/reproduction.py` from the Parquet '
            f"files in [`{results_rel}`]({results_rel}) and the study's numbers in "
            f"`{rel(study.path, out_dir)}` (the only hand-typed numbers); do not edit by hand. "
            "Regenerate with:"
        ),
        "",
        "```sh",
        f"cargo run --release -p analysis -- table {rel(inputs.results_dir, cwd)}",
        command,
        "```",
        "",
    ]
    parts = [
        "\n".join(header),
        section_summary(items),
        section_headline(inputs, study, results_rel),
        section_energy(inputs, study),
        *([section_cap(inputs, out_dir)] if inputs.capped is not None else []),
        section_sweep(inputs, study, runs, out_dir, figures_dir),
        section_orderings(items),
        section_figures(figures_dir, out_dir),
        section_differences(inputs, study, runs),
        section_provenance(inputs, study, out_dir),
    ]
    text = "\n".join(p.rstrip("\n") + "\n" for p in parts)
    return text


def section_provenance(inputs: Inputs, study: Study, out_dir: Path) -> str:
    rows = [[f"`{rel(p, out_dir)}`", f"`{sha_of(p)}`"] for p in inputs.files]
    rows.append([f"`{rel(study.path, out_dir)}`", f"`{study.sha}`"])
    return "\n".join(
        [
            "## Inputs",
            "",
            "SHA-256 prefixes of the files this report was generated from:",
            "",
            md_table(["file", "sha256"], rows, "ll"),
            "",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write the reproduction report from a results directory.")
    parser.add_argument("--results", type=Path, required=True, help="merged results with the analysis tables")
    parser.add_argument("--out", type=Path, required=True, help="the Markdown file to write")
    parser.add_argument(
        "--runs", type=Path, default=None, help="run list from `trainer sweep --config FILE --list`"
    )
    parser.add_argument("--sweep", type=Path, default=None, help="the sweep TOML (for its update cap)")
    parser.add_argument(
        "--figures", type=Path, default=None, help="figures directory (default RESULTS/figures)"
    )
    parser.add_argument("--study", type=Path, default=DEFAULT_STUDY, help="the study's numbers (TOML)")
    parser.add_argument(
        "--trained-by",
        type=Path,
        default=None,
        help="build ledger: run_id<TAB>commit per line, the build that trained each run (stated in the report)",
    )
    parser.add_argument(
        "--capped",
        type=Path,
        default=None,
        help="results of the same runs at a lower update cap (section 'What the cap changed')",
    )
    args = parser.parse_args(argv)
    try:
        study = load_study(args.study)
        inputs = load_inputs(args.results, args.runs, args.sweep, study)
        if args.trained_by is not None:
            inputs.trained_by = read_trained_by(args.trained_by)
            inputs.trained_by_path = args.trained_by
            inputs.files.append(args.trained_by)
        if args.capped is not None:
            inputs.capped = load_capped(args.capped)
            inputs.files += [args.capped / f"{n}.parquet" for n in ("metrics", "curves")]
            inputs.files = [f for f in inputs.files if f.exists()]
        text = render(inputs, study, args.out, args.figures)
    except (ReportError, fg.SchemaError, OSError, tomllib.TOMLDecodeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(args.out)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
