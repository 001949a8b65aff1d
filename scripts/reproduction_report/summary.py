"""The sections "Verdicts" (one row per ordering or claim) and "The orderings and claims, with their
evidence" (each part's evidence and verdict), and the verdicts as a TSV file (``--verdicts``)."""

from __future__ import annotations

from .error import ReportError
from .text import md_table
from .verdicts import Ordering, part_counts

VERDICT_COLUMNS = ("number", "title", "verdict", "parts")  # the header of the --verdicts file


def section_summary(items: list[Ordering]) -> str:
    rows = [[f"({o.number})", o.title, f"**{o.verdict}**", part_counts(o)] for o in items]
    return "\n".join(
        [
            "## Verdicts",
            "",
            md_table(["", "ordering or claim (study)", "verdict here", "parts"], rows, "llll"),
            "",
            (
                "Each ordering or claim is split into parts. A part with a test in the committed tables is "
                "*reproduced* when the means are in the study's order and the test is significant, *not "
                "reproduced* when the means are in the other order, *inconclusive* when they are in order "
                "but the test is not significant. A part without a test is judged by the means alone. "
                "Missing data make a part inconclusive. An ordering is reproduced when all its parts are, "
                "not reproduced when any part is not, inconclusive otherwise. Definitions: "
                "`scripts/reproduction.py` (module docstring)."
            ),
            "",
        ]
    )


def section_orderings(items: list[Ordering]) -> str:
    lines = ["## The orderings and claims, with their evidence", ""]
    for o in items:
        lines.append(f"### ({o.number}) {o.title}: {o.verdict}")
        lines.append("")
        lines.append(f"Criterion. {o.criterion}")
        lines.append("")
        lines.append(
            md_table(
                ["part", "evidence", "verdict"], [[p.claim, p.evidence, p.verdict] for p in o.parts], "lll"
            )
        )
        lines.append("")
        if o.detail:
            lines.append(o.detail)
            lines.append("")
    return "\n".join(lines)


def verdicts_tsv(items: list[Ordering]) -> str:
    """The verdicts machine-readably: a header line (:data:`VERDICT_COLUMNS`), then one line per
    ordering or claim in number order: its number, title, verdict (``reproduced``, ``not
    reproduced``, ``inconclusive``) and its parts' counts, tab-separated. Raises
    :class:`ReportError` if a title holds a tab or a line break."""
    lines = ["\t".join(VERDICT_COLUMNS)]
    for o in sorted(items, key=lambda o: o.number):
        fields = [str(o.number), o.title, o.verdict, part_counts(o)]
        if any(("\t" in f) or ("\n" in f) for f in fields):
            raise ReportError(f"ordering ({o.number}): a tab or line break in {fields!r}")
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"
