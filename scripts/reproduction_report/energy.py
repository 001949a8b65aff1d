"""The section "Energy and the energy cost λ": the measured energy beside the study's Table 1 range,
and ``table_lambda``'s paired λ differences per variant."""

from __future__ import annotations

import math

import pandas as pd

from .inputs import Inputs
from .metrics_rows import headline_rows
from .study import Study
from .tables import comparisons
from .text import kval, md_table, num, pct, pp, pval


def energy_scale_text(inputs: Inputs, study: Study) -> str:
    """The measured energy range (over runs, and over table1's column means) beside the study's
    Table 1 range; energy is the §5 energetic cost (dimensionless)."""
    energy = headline_rows(inputs.metrics)["energy"].dropna()
    t1 = inputs.tables["table1"]
    means = t1.loc[t1["metric"] == "energy", "mean"].dropna()
    lo, hi = study.energy_range
    ratio = lo / float(energy.max()) if len(energy) and float(energy.max()) > 0 else math.nan
    return (
        "Energy (docs/protocol.md §5: Σ over the 12 muscles of u², the command before the noise, mean "
        "over steps and trials; (id, none) rows): "
        f"{num(energy.min(), '.3g')}–{num(energy.max(), '.3g')} over the {len(energy)} runs here, "
        f"{num(means.min(), '.3g')}–{num(means.max(), '.3g')} across table1's column means; the study's "
        f"Table 1: {num(lo, 'g')}–{num(hi, 'g')} (`{study.path.name}`). The study's lowest value is "
        f"{num(ratio, '.3g')} times the highest here."
    )


def _lambda_value(metric: str, x, signed: bool = False) -> str:
    """A λ-table value: SR in percent (differences in percentage points), energy with 3 digits."""
    if metric == "success_rate":
        return pp(x) if signed else pct(x)
    return num(x, "+.3g" if signed else ".3g")


def lambda_rows(table: pd.DataFrame, metric: str) -> list[list[str]]:
    """Per (variant, λ above the reference) of the λ table: both means, the mean paired
    difference, pairs and the test, in the table's row order."""
    rows = table[table["metric"] == metric]
    out = []
    for _, row in rows[rows["n_paired"].notna()].iterrows():
        ref = rows[(rows["variant"] == row["variant"]) & (rows["energy_lambda"] == row["reference_lambda"])]
        ref_mean = ref["mean"].iloc[0] if len(ref) else math.nan
        significant = bool(row["significant"]) if pd.notna(row["significant"]) else False
        out.append(
            [
                str(row["variant"]),
                kval(row["energy_lambda"]),
                _lambda_value(metric, ref_mean),
                _lambda_value(metric, row["mean"]),
                _lambda_value(metric, row["mean_difference"], signed=True),
                str(int(row["n_paired"])),
                num(row["statistic"]),
                pval(row["p_value"]),
                pval(row["p_adjusted"]) + (" (significant)" if significant else ""),
            ]
        )
    return out


def _significant_count(table: pd.DataFrame, metric: str) -> tuple[int, int]:
    """(significant, tested) λ comparisons of ``metric`` in the λ table."""
    tested = table[(table["metric"] == metric) & table["p_adjusted"].notna()]
    return int(tested["significant"].astype(bool).sum()), len(tested)


def section_energy(inputs: Inputs, study: Study) -> str:
    """The energy scale beside the study's, and the measured effect of λ from `table_lambda`."""
    table = inputs.tables["table_lambda"]
    lines = ["## Energy and the energy cost λ", "", energy_scale_text(inputs, study), ""]
    tested = table[table["n_paired"].notna()]
    if tested.empty:
        lines += ["The runs have a single λ (or none), so `table_lambda.parquet` tests no effect of λ.", ""]
        return "\n".join(lines)
    reference = kval(tested["reference_lambda"].iloc[0])
    m = comparisons(table)
    lines.append(
        f"The effect of λ, from `table_lambda.parquet`: per variant, the runs at each λ against those at "
        f"λ = {reference} with the same (k, seed); the difference is the value at λ minus the value at "
        f"λ = {reference}, averaged over the pairs; two-sided paired Wilcoxon, Bonferroni ×{m}."
    )
    lines.append("")
    headers = ["variant", "λ", f"mean at λ = {reference}", "mean at λ", "mean paired difference", "pairs",
               "W", "p", f"p×{m}"]
    for metric in ("energy", "success_rate"):
        lines.append(f"**{metric}**")
        lines.append("")
        lines.append(md_table(headers, lambda_rows(table, metric)))
        lines.append("")
    energy_sig, energy_n = _significant_count(table, "energy")
    sr_sig, sr_n = _significant_count(table, "success_rate")
    lower = int((tested[tested["metric"] == "energy"]["mean_difference"] < 0).sum())
    lines.append(
        f"Significant after Bonferroni ×{m}: {energy_sig} of {energy_n} energy differences and {sr_sig} of "
        f"{sr_n} SR differences. The mean paired energy difference is negative (less energy at the higher "
        f"λ) in {lower} of {energy_n}."
    )
    lines.append("")
    return "\n".join(lines)
