"""The verdict rules (module docstring of ``scripts/reproduction.py``): a part is judged by a table's
test or by the means alone, an ordering combines its parts."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import pandas as pd

from .tables import HIGHER_IS_BETTER, table_row
from .text import is_missing, metric_text, num, pval


REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
INCONCLUSIVE = "inconclusive"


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
    number: int = 0  # position in the list, set by `orderings`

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


def part_counts(o: Ordering) -> str:
    """ "2 reproduced, 1 inconclusive" for an ordering's parts, in a fixed order."""
    verdicts = [p.verdict for p in o.parts]
    return ", ".join(
        f"{verdicts.count(v)} {v}" for v in (REPRODUCED, INCONCLUSIVE, NOT_REPRODUCED) if v in verdicts
    )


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
    if is_missing(a["mean"]) or is_missing(b["mean"]):
        return Part(claim, evidence, INCONCLUSIVE)
    in_order = float(a["mean"]) > float(b["mean"]) if greater else float(a["mean"]) < float(b["mean"])
    if not in_order:
        return Part(claim, evidence + "; the means are in the other order", NOT_REPRODUCED)
    return Part(claim, evidence, REPRODUCED if significant else INCONCLUSIVE)


def descriptive_greater(claim: str, higher: float, lower: float, evidence: str) -> Part:
    """Part judged by the means alone (no test in the tables)."""
    if is_missing(higher) or is_missing(lower):
        return Part(claim, evidence, INCONCLUSIVE)
    return Part(claim, evidence, REPRODUCED if higher > lower else NOT_REPRODUCED)
