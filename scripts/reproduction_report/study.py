"""The study's numbers: ``docs/study_numbers.toml`` read and checked (the only hand-typed numbers)."""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass
from pathlib import Path

import figures as fg

from .error import ReportError
from .tables import TABLE_FILES
from .text import HASH_HEX_DIGITS


REPO_ROOT = Path(__file__).resolve().parents[2]  # scripts/reproduction_report/study.py → the repository
DEFAULT_STUDY = REPO_ROOT / "docs" / "study_numbers.toml"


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
