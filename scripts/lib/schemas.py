"""The Parquet files' column lists, read from ``crates/analysis/schemas.json``, the one place the
scripts take them from.

That file is rendered from the Rust schemas (``crates/analysis/src/schema/*.rs``,
``crates/analysis/src/table/``) by ``crates/analysis/tests/schemas.rs``, which fails when the
committed file differs from them; no script retypes a column list. Per file stem (``metrics``,
``evaluation_draws``, ``curves``, ``trajectories``, ``channel``, ``channel_probe``, ``table1``,
``table_lambda``): each column's name, type (``utf8``, ``int64``, ``uint64``, ``float64``,
``bool``, each a ``pyarrow.type_for_alias`` alias) and nullability, in file order.

* :data:`RUN_KEYS`: the identity columns every per-run file begins with;
* :func:`columns`: a file's column names;
* :func:`arrow_schema`: a file's Arrow schema, field for field as the analysis crate writes it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa

SCHEMAS_JSON = Path(__file__).resolve().parents[2] / "crates" / "analysis" / "schemas.json"

_SCHEMAS = json.loads(SCHEMAS_JSON.read_text(encoding="utf-8"))

RUN_KEYS: list[str] = list(_SCHEMAS["run_key"])
"""``run_id, model, delay_steps, energy_lambda, noise_k, seed``: the first columns of every per-run file."""

FILES: tuple[str, ...] = tuple(_SCHEMAS["files"])
"""The file stems the schema file describes, in its order."""


def _fields(stem: str) -> list[dict]:
    if stem not in _SCHEMAS["files"]:
        raise KeyError(f"{SCHEMAS_JSON} has no schema {stem!r}; it has {list(FILES)}")
    return _SCHEMAS["files"][stem]


def columns(stem: str) -> list[str]:
    """The column names of ``stem``.parquet, in file order (a new list each call)."""
    return [field["name"] for field in _fields(stem)]


def arrow_schema(stem: str) -> pa.Schema:
    """The Arrow schema of ``stem``.parquet: names, types and nullability as the Rust writer's."""
    return pa.schema(
        [pa.field(f["name"], pa.type_for_alias(f["type"]), nullable=f["nullable"]) for f in _fields(stem)]
    )
