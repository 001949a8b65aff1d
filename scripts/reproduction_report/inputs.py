"""The report's inputs: the results directory's Parquet files and tables, the run list
(``--runs``), the sweep file's update cap (``--sweep``), the build ledger (``--trained-by``) and the
same runs at a lower cap (``--capped``)."""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

import figures as fg

from .error import ReportError
from .study import Study
from .tables import TABLE_FILES


RUN_LIST_FIELDS = 3  # index, run_id, overrides: one line of `trainer sweep --list`
LEDGER_FIELDS = ("run_id", "commit")  # one line of the build ledger (--trained-by)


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
