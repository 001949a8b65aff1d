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

``--verdicts FILE`` also writes the verdicts machine-readably (the report is the same bytes with or
without it): a header line ``number<TAB>title<TAB>verdict<TAB>parts``, then one line per ordering or
claim above, in number order, with its title as in the report, its verdict (``reproduced``, ``not
reproduced`` or ``inconclusive``) and its parts' counts ("2 reproduced, 1 inconclusive"). The same
inputs give the same bytes; comparing the files of two results sets (e.g. metrics from single
evaluation draws against the mean over several) says which verdicts change.

The code is the package ``scripts/reproduction_report/``, one module per part of the report; this
file is the command.

Usage: ``python scripts/reproduction.py --results DIR --out docs/reproduction.md [--runs FILE]
[--sweep FILE] [--figures DIR] [--trained-by FILE] [--capped DIR] [--study docs/study_numbers.toml]
[--verdicts FILE]``
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import figures as fg  # noqa: E402
import reproduction_report as rp  # noqa: E402


def write_atomically(path: Path, text: str) -> None:
    """``text`` to ``path`` (UTF-8) through a temporary file beside it, renamed over it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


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
    parser.add_argument("--study", type=Path, default=rp.DEFAULT_STUDY, help="the study's numbers (TOML)")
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
    parser.add_argument(
        "--verdicts",
        type=Path,
        default=None,
        help="also write the verdicts as TSV: number, title, verdict, parts (one line per ordering or claim)",
    )
    args = parser.parse_args(argv)
    try:
        study = rp.load_study(args.study)
        inputs = rp.load_inputs(args.results, args.runs, args.sweep, study)
        if args.trained_by is not None:
            inputs.trained_by = rp.read_trained_by(args.trained_by)
            inputs.trained_by_path = args.trained_by
            inputs.files.append(args.trained_by)
        if args.capped is not None:
            inputs.capped = rp.load_capped(args.capped)
            inputs.files += [args.capped / f"{n}.parquet" for n in ("metrics", "curves")]
            inputs.files = [f for f in inputs.files if f.exists()]
        text = rp.render(inputs, study, args.out, args.figures)
        verdicts = rp.verdicts_tsv(rp.orderings(inputs, study)) if args.verdicts is not None else None
    except (rp.ReportError, fg.SchemaError, OSError, tomllib.TOMLDecodeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    write_atomically(args.out, text)
    print(args.out)
    if verdicts is not None:
        write_atomically(args.verdicts, verdicts)
        print(args.verdicts)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
