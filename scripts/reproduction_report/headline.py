"""The section "The study's headline numbers beside ours": SR per column, the monolithic SR at the
intermediate noise levels, CI and DDI at δ = 0, SR per δ."""

from __future__ import annotations

import figures as fg

from .claims import DPOS_LABEL
from .inputs import Inputs
from .metrics_rows import at_k, by_k
from .study import Study
from .tables import TABLE_FILES, comparisons, table_row
from .text import LAT, PERCENT, klist, kval, md_table, num, pct, pval


def section_headline(inputs: Inputs, study: Study, results_rel: str) -> str:
    table1 = inputs.tables["table1"]
    lines = ["## The study's headline numbers beside ours", ""]
    lines.append(
        "Success rate SR (docs/protocol.md §5), mean ± sample sd over matched settings (λ, k, seed), (id, none) "
        f"rows; {DPOS_LABEL} averages δ ∈ {klist(fg.DELTAS_POSITIVE)} within each setting. Ours from "
        f"`table1.parquet`; the study's from `{study.path.name}` "
        f"({study.design['matched_settings_per_column']} settings per column). p: our paired Wilcoxon "
        f"against {DPOS_LABEL}, Bonferroni ×{comparisons(table1)}."
    )
    lines.append("")
    rows = []
    for column in fg.STUDY_COLUMNS:
        s = study.success_rate[column.label]
        row = table_row(table1, "success_rate", column.label)
        if row is None:
            rows.append([column.label, f"{num(s.mean, '.2f')} % ± {num(s.sd, '.2f')}", "no runs", "", "", ""])
            continue
        diff = float(row["mean"]) * PERCENT - s.mean
        rows.append(
            [
                column.label,
                f"{num(s.mean, '.2f')} % ± {num(s.sd, '.2f')}",
                f"{pct(row['mean'])} ± {num(row['sd'] * PERCENT, '.2f')}",
                num(diff, "+.2f"),
                str(int(row["n"])),
                "reference" if row["column"] == row["reference"] else pval(row["p_adjusted"]),
            ]
        )
    lines.append(
        md_table(
            ["column", "study SR", "our SR", "ours − study (pp)", "settings", f"p×{comparisons(table1)}"],
            rows,
        )
    )
    lines.append("")
    mono = by_k(inputs.metrics, fg.MONOLITHIC)
    per_k = [(k, at_k(mono, k, "success_rate")) for k in study.mono_noise_k]
    lo, hi = study.mono_sr_range
    lines.append(
        f"Monolithic SR at k ∈ {klist(study.mono_noise_k)}: study {num(lo, 'g')}–{num(hi, 'g')} %; ours "
        + ", ".join(f"{pct(v)} at k = {kval(k)}" for k, v in per_k)
        + " (means over λ and seed)."
    )
    lines.append("")
    table = inputs.tables["table_ci_ddi"]
    rows = []
    for metric in ("ci", "ddi"):
        with_cc, without_cc = study.lateralization[metric]
        ours_with = table_row(table, metric, fg.CC_D0.label)
        ours_without = table_row(table, metric, fg.BILATERAL.label)
        test = ours_with if ours_with is not None else None
        rows.append(
            [
                metric.upper(),
                f"{num(with_cc.mean, LAT)} ± {num(with_cc.sd, LAT)}",
                f"{num(without_cc.mean, LAT)} ± {num(without_cc.sd, LAT)}",
                "n/a"
                if ours_with is None
                else f"{num(ours_with['mean'], LAT)} ± {num(ours_with['sd'], LAT)}",
                "n/a"
                if ours_without is None
                else f"{num(ours_without['mean'], LAT)} ± {num(ours_without['sd'], LAT)}",
                "n/a" if test is None else str(int(test["n_paired"])),
                "n/a" if test is None else pval(test["p_value"]),
            ]
        )
    lines.append(
        "CI and DDI at δ = 0 (docs/protocol.md §5), mean ± sd over matched settings; ours from "
        f"`table_ci_ddi.parquet`, p: paired Wilcoxon {fg.CC_D0.label} vs {fg.BILATERAL.label}."
    )
    lines.append("")
    lines.append(
        md_table(
            ["metric", "study w/ CC", "study w/o CC", "our w/ CC", "our w/o CC", "pairs", "p"],
            rows,
        )
    )
    lines.append("")
    delta = inputs.tables["table_delta"]
    rows = []
    for _, row in delta[delta["metric"] == "success_rate"].iterrows():
        rows.append(
            [
                str(row["column"]),
                f"{pct(row['mean'])} ± {num(row['sd'] * PERCENT, '.2f')}",
                str(int(row["n"])),
                "reference" if row["column"] == row["reference"] else pval(row["p_adjusted"]),
            ]
        )
    if rows:
        lines.append(
            f"Beyond the study, SR per δ (`table_delta.parquet`; p: paired Wilcoxon against "
            f"{fg.BILATERAL.label}, Bonferroni ×{comparisons(delta)}):"
        )
        lines.append("")
        lines.append(md_table(["column", "our SR", "settings", f"p×{comparisons(delta)}"], rows))
        lines.append("")
    lines.append("Full tables: " + ", ".join(f"[`{n}.md`]({results_rel}/{n}.md)" for n in TABLE_FILES) + ".")
    lines.append("")
    return "\n".join(lines)
