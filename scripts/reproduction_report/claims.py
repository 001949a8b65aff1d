"""The study's five orderings and its further claims (issue 14), each as an :class:`Ordering` of
judged parts, numbered by :func:`orderings`."""

from __future__ import annotations

import math

import pandas as pd

import figures as fg

from .inputs import Inputs
from .metrics_rows import at_k, by_k
from .study import Study
from .tables import comparisons, direction, table_row
from .text import is_missing, klist, kval, md_table, num, pct, pp
from .verdicts import (
    INCONCLUSIVE,
    NOT_REPRODUCED,
    REPRODUCED,
    Ordering,
    Part,
    descriptive_greater,
    tested_better,
    tested_greater,
)


MONOLITHIC_LABEL = fg.MONOLITHIC.label
DPOS_LABEL = fg.CC_DPOS.label
MODULAR_COLUMNS = tuple(c for c in fg.STUDY_COLUMNS if c.model != "monolithic")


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
        f"k ∈ {klist(study.mono_noise_k)})"
    )
    if is_missing(top) or any(is_missing(v) for v in mids):
        return Part(claim, evidence + " (a noise level has no runs)", INCONCLUSIVE)
    rebound = all(top > v for v in mids)
    return Part(claim, evidence, REPRODUCED if rebound == expect else NOT_REPRODUCED)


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
    mids = klist(study.mono_noise_k)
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
        if any(is_missing(v) for v in others.values()):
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
        name: math.nan if any(is_missing(v) for v in mid[name]) else top[name] - sum(mid[name]) / len(mid[name])
        for name in mid
    }
    evidence = (
        f"Δp_hold = {pp(delta['p_hold'])}, Δp_reach = {pp(delta['p_reach'])} "
        f"(k = {kval(study.rebound_k)} minus the mean over k ∈ {mids})"
    )
    claim = "the rebound is hold-driven: Δp_hold > 0 and Δp_hold > Δp_reach"
    if is_missing(delta["p_hold"]) or is_missing(delta["p_reach"]):
        o.parts.append(Part(claim, evidence, INCONCLUSIVE))
    else:
        ok = delta["p_hold"] > 0 and delta["p_hold"] > delta["p_reach"]
        o.parts.append(Part(claim, evidence, REPRODUCED if ok else NOT_REPRODUCED))
    return o


def ordering_rebound_conditions(inputs: Inputs, study: Study) -> Ordering:
    mids = klist(study.mono_noise_k)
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


def d_positive_best(table: pd.DataFrame, metric: str, alpha: float) -> list[Part]:
    """One part per other study column: d>0 has the better mean ``metric`` in ``table`` (higher
    success_rate, lower otherwise), judged with the table's test of that column against d>0."""
    return [
        tested_better(table, metric, DPOS_LABEL, column.label, alpha)
        for column in fg.STUDY_COLUMNS
        if column.label != DPOS_LABEL
    ]


def claim_table1_row(inputs: Inputs, study: Study, metric: str) -> Ordering:
    """The study's Table 1 row ``metric``: Bi w/ CC, d>0 best, each other column significantly worse."""
    table = inputs.tables["table1"]
    o = Ordering(
        f"Table 1, {metric}: {DPOS_LABEL} is best, with asterisks where significant",
        f"In `table1.parquet`, {DPOS_LABEL} has the {direction(metric)} mean {metric} of the four "
        "columns (the tables mark the highest success_rate and the lowest of every other metric as the "
        f"best), and each other column's two-sided paired Wilcoxon p against {DPOS_LABEL} after "
        f"Bonferroni ×{comparisons(table)} is below {num(study.alpha)} (the study's asterisks, read as "
        "our test being significant).",
    )
    o.parts += d_positive_best(table, metric, study.alpha)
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
        f"{DPOS_LABEL} has the {direction(metric)} mean {metric}, each other column's paired Wilcoxon "
        f"p against it after Bonferroni ×{comparisons(table)} below {num(study.alpha)}.",
    )
    o.parts += d_positive_best(table, metric, study.alpha)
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
