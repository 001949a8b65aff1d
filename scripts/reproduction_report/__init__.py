"""The reproduction report (``docs/reproduction.md``) that ``scripts/reproduction.py`` writes; the
verdict rules are in that command's module docstring. One module per part of the report:

* ``inputs``: the results directory, run list, sweep cap, build ledger and capped companion;
  ``study``: ``docs/study_numbers.toml``; ``error``: :class:`ReportError`;
* ``tables``: lookups in the ``analysis table`` files and the guards on them; ``metrics_rows``:
  per-noise-level means of ``metrics.parquet`` rows; ``text``: how numbers and tables print;
* ``verdicts``: the rules (a part, an ordering, how parts combine); ``claims``: the study's
  orderings and claims built from them;
* the sections in report order: ``summary`` (the verdicts, and their TSV for ``--verdicts``),
  ``headline``, ``energy``, ``cap``, ``sweep``, ``differences``; ``render`` puts them together
  with the header, the figures and the inputs' fingerprints.

The names below are the ones the command and ``scripts/check_reproduction.sh`` use. The modules
import ``figures`` (``scripts/figures.py``), so ``scripts/`` must be on ``sys.path``.
"""

from .claims import (
    claim_d_positive_beats_d0,
    claim_ood,
    claim_table1_row,
    ordering_fragile,
    orderings,
    rebound_part,
)
from .energy import section_energy
from .error import ReportError
from .inputs import Inputs, load_capped, load_inputs, read_run_list, read_trained_by, sweep_cap
from .metrics_rows import at_k, by_k
from .render import FIGURES, render
from .study import DEFAULT_STUDY, load_study
from .summary import verdicts_tsv
from .sweep import variant_of
from .tables import (
    HIGHER_IS_BETTER,
    TABLE_FILES,
    check_best_direction,
    check_significance,
    check_table1_matches_metrics,
)
from .verdicts import INCONCLUSIVE, NOT_REPRODUCED, REPRODUCED, combine, tested_greater

__all__ = [
    "DEFAULT_STUDY",
    "FIGURES",
    "HIGHER_IS_BETTER",
    "INCONCLUSIVE",
    "NOT_REPRODUCED",
    "REPRODUCED",
    "TABLE_FILES",
    "Inputs",
    "ReportError",
    "at_k",
    "by_k",
    "check_best_direction",
    "check_significance",
    "check_table1_matches_metrics",
    "claim_d_positive_beats_d0",
    "claim_ood",
    "claim_table1_row",
    "combine",
    "load_capped",
    "load_inputs",
    "load_study",
    "ordering_fragile",
    "orderings",
    "read_run_list",
    "read_trained_by",
    "rebound_part",
    "render",
    "section_energy",
    "sweep_cap",
    "tested_greater",
    "variant_of",
    "verdicts_tsv",
]
