#!/usr/bin/env python3
"""Keep in a results directory's ``trajectories.parquet`` only the runs a figure draws.

A merged sweep's trajectories hold every run's evaluation trials (~0.13 MB a run); the figures draw
a handful of them (``figures.figure_trajectory_runs``: the task layout's run and each column's
hand-path run). This rewrites the file with just those runs' rows, schema unchanged, atomically
(temporary file, then rename), so a committed results set stays small and still regenerates every
figure. Prints the runs kept and the sizes.

Usage: python scripts/trim_trajectories.py --results DIR
Exit status: 0 on success, 2 on a missing or unreadable file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parent))
import figures as fg


def trim(results: Path) -> list[str]:
    """Rewrite ``results/trajectories.parquet`` with the figures' runs only; return their ids."""
    path = results / "trajectories.parquet"
    table = pq.read_table(path, use_threads=False)
    frame = fg.read_parquet(path)  # validated against the schema the figures expect
    keep = fg.figure_trajectory_runs(frame)
    kept = table.filter(pc.is_in(table["run_id"], value_set=pa.array(keep, type=table.schema.field("run_id").type)))
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(kept, tmp, compression="snappy")
    tmp.replace(path)
    return keep


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Keep only the trajectories the figures draw.")
    parser.add_argument("--results", type=Path, required=True, help="merged results directory")
    args = parser.parse_args(argv)
    path = args.results / "trajectories.parquet"
    try:
        before = path.stat().st_size
        keep = trim(args.results)
    except (OSError, fg.SchemaError, pa.ArrowInvalid) as error:
        print(f"error: {path}: {error}", file=sys.stderr)
        return 2
    after = path.stat().st_size
    print(f"kept {len(keep)} run(s) of trajectories, {before} -> {after} bytes:", file=sys.stderr)
    for run in keep:
        print(run)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
