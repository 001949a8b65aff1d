"""Lookups in the ``analysis table`` files and the guards that refuse tables the report cannot
trust: a stale table1, a ``significant`` or ``best`` flag that breaks the rules the report states."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import pandas as pd

import figures as fg

from .error import ReportError

if TYPE_CHECKING:
    from .inputs import Inputs


TABLE_FILES = ("table1", "table_delta", "table_ci_ddi", "table_reach16", "table_hold2", "table_lambda")
MARKS_BEST = ("table1", "table_delta", "table_reach16", "table_hold2")  # tables that bold a best mean
HIGHER_IS_BETTER = frozenset({"success_rate"})  # the tables' rule: highest SR best, lowest otherwise
CONSISTENCY_REL_TOLERANCE = 1e-9  # table1 means vs means recomputed from metrics.parquet (float rounding)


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


def direction(metric: str) -> str:
    """ "highest" for a metric whose best mean is the highest (SR), else "lowest"."""
    return "highest" if metric in HIGHER_IS_BETTER else "lowest"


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
                    f"{name}.parquet: `best` of {metric} is not the {direction(metric)} mean, the "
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
