"""How the report prints numbers, sets of noise levels, Markdown tables and paths."""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

import figures as fg


PERCENT = 100  # fraction to percent
LAT = ".4f"  # CI and DDI printed with the study's four decimals
HASH_HEX_DIGITS = 16  # length of the input-file fingerprints printed in the report


def is_missing(x) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x)) or x is pd.NA


def num(x, spec: str = ".4g") -> str:
    """A number for the text; undefined values print as "n/a" (never "nan")."""
    if is_missing(x):
        return "n/a"
    return format(float(x), spec)


def pct(x, spec: str = ".2f") -> str:
    """A fraction printed in percent (the study's unit for SR)."""
    return "n/a" if is_missing(x) else f"{format(float(x) * PERCENT, spec)} %"


def pp(x) -> str:
    """A difference of fractions in percentage points, signed."""
    return "n/a" if is_missing(x) else f"{format(float(x) * PERCENT, '+.2f')} pp"


def metric_text(metric: str, x) -> str:
    """A metric's value as the report prints it: SR in percent, CI/DDI with four decimals."""
    if metric == "success_rate":
        return pct(x)
    return num(x, LAT) if metric in ("ci", "ddi") else num(x)


def pval(x) -> str:
    return num(x, ".3g")


def kval(k: float) -> str:
    return fg.format_number(float(k))


def klist(ks: Sequence[float]) -> str:
    return "{" + ", ".join(kval(k) for k in ks) + "}"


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
