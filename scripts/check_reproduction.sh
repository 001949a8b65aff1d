#!/usr/bin/env bash
# Check the reproduction report generator (issue 8) end to end on synthetic results:
#   1. two seeded synthetic results sets (scripts/synthetic_results.py): A, the default grid
#      (k ∈ {0.05, 0.1} only, so orderings 2 and 3 lack noise levels), and B, the same generator on
#      the sweep's four noise levels k ∈ {0, 0.05, 0.1, 0.2}; `analysis table` on both, figures on B;
#   2. scripts/reproduction.py on A (bare) and on B (with a run list naming two runs without
#      results, a sweep file with its update cap, the figures);
#   3. each report exists, names every ordering with a verdict, contains no "nan", and a rerun gives
#      identical bytes; B's links resolve; B's headline SR, core-hours, status counts and late-training
#      validation SR (third and last quarter of the updates) equal an independent pandas computation
#      from the Parquet files; the study's numbers appear as typed;
#   4. a partial set (monolithic runs only, as a running sweep early on) still gives a report;
#   5. issue 14: B's capped companion (synthetic_results.write_capped_companion, the same runs at a
#      lower cap) gives "What the cap changed", whose pairs, means and updates equal pandas', also
#      for a partial converged set; table_lambda, table_reach16 and the energy range equal pandas
#      computations from metrics.parquet; the ten further claims (Table 1 rows, contribution 2, OOD)
#      each have a verdict, and hand-made tables send each claim each way;
#      hand-computed cases of the verdict rules, the stale-table and significance guards, the run
#      list of the real `trainer sweep --list` (configs/sweeps/reduced.toml: 96 runs, cap 2000), and
#      that reproduction.py and scripts/reproduction_report/ type no number (only 0, 1, 2 and named
#      module constants; no study number);
#   6. --verdicts: the verdicts as TSV, one line per ordering and claim, as the report states them,
#      deterministic, the report's bytes unchanged.
# Prints one line per check and "check_reproduction: N passed, N failed"; exits non-zero on a failure.
# Usage: bash scripts/check_reproduction.sh   (from anywhere; env FIGURES_VENV overrides the venv path)
set -euo pipefail
cd "$(dirname "$0")/.."

source scripts/lib/figures_venv.sh
ensure_figures_venv check_reproduction

TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

# The release binaries the check calls (already built by the workspace's release build).
cargo build --release --quiet -p analysis -p trainer
ANALYSIS=target/release/analysis
TRAINER=target/release/trainer

"$VENV/bin/python" - "$TMP" "$ANALYSIS" "$TRAINER" <<'PY'
import ast
import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

sys.path.insert(0, "scripts")
sys.path.insert(0, "scripts/lib")
import figures as fg
import reproduction_report as rp
import synthetic_results
import checks
from checks import check

TMP, ANALYSIS, TRAINER = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
PYTHON = sys.executable
STUDY = tomllib.loads(Path("docs/study_numbers.toml").read_text())
SWEEP_KS = (0.0, 0.05, 0.1, 0.2)  # the reduced sweep's noise levels (configs/sweeps/reduced.toml)
SYNTHETIC_CAP = 1000  # synthetic "done" runs have 21 validations, every 50 updates: last update 1000


def run(cmd):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


def report(results, out, *extra):
    code, _, err = run([PYTHON, "scripts/reproduction.py", "--results", results, "--out", out, *extra])
    assert code == 0, f"reproduction.py exited {code}: {err[-2000:]}"
    return out.read_text(encoding="utf-8")


def read(path):
    return pq.read_table(str(path), use_threads=False).to_pandas(use_threads=False)


# ---- inputs ------------------------------------------------------------------------------------
A, B, BC = TMP / "a", TMP / "b", TMP / "b_capped"
CAP_LOWER = 500  # B's companion: the same runs cut at this many updates
synthetic_results.write_synthetic(A, seed=0)
synthetic_results.NOISE_KS = SWEEP_KS  # the generator reads its grid at call time
synthetic_results.write_synthetic(B, seed=1)
synthetic_results.write_capped_companion(B, BC, CAP_LOWER, seed=3)
for d in (A, B):
    code, _, err = run([ANALYSIS, "table", d])
    assert code == 0, f"analysis table {d}: {err}"
code, _, err = run([PYTHON, "scripts/figures.py", "--results", B, "--out", B / "figures"])
assert code == 0, f"figures.py: {err[-2000:]}"

metrics_b = read(B / "metrics.parquet")
run_ids_b = sorted(metrics_b["run_id"].unique())
MISSING = [
    ("bilateral_cc-d5-lam0.01-k0.1-seed7-000000000000", 'model="bilateral_cc" delay_steps=5'),
    ("monolithic-lam0.01-k0.1-seed7-000000000001", 'model="monolithic"'),
]
lines = []
for i, rid in enumerate(run_ids_b):
    row = metrics_b[metrics_b["run_id"] == rid].iloc[0]
    delay = "" if pd.isna(row["delay_steps"]) else f" delay_steps={int(row['delay_steps'])}"
    lines.append(f'{i}\t{rid}\tmodel="{row["model"]}"{delay} seed={int(row["seed"])}')
for j, (rid, overrides) in enumerate(MISSING):
    lines.append(f"{len(run_ids_b) + j}\t{rid}\t{overrides}")
RUNS = TMP / "runs.tsv"
RUNS.write_text("\n".join(lines) + "\n")
SWEEP = TMP / "sweep.toml"
SWEEP.write_text(
    f'[set]\nmax_updates = {SYNTHETIC_CAP}\n\n[grid]\nseed = [0]\n\n[[variant]]\nmodel = "monolithic"\n'
)

DOCS = TMP / "docs"
REPORT_A = DOCS / "reproduction_a.md"
REPORT_B = DOCS / "reproduction_b.md"
# A build ledger for B: two made-up commits, the monolithic runs by the first, the others by the second.
BUILDS = ("0123abc", "4567def")
runs_b = metrics_b.drop_duplicates("run_id").set_index("run_id")
LEDGER = TMP / "trained_by.tsv"
LEDGER.write_text(
    "".join(f"{rid}\t{BUILDS[0] if runs_b.at[rid, 'model'] == 'monolithic' else BUILDS[1]}\n" for rid in run_ids_b)
)
OPTIONS_B = ["--runs", RUNS, "--sweep", SWEEP, "--figures", B / "figures", "--trained-by", LEDGER, "--capped", BC]
text_a = report(A, REPORT_A)
text_b = report(B, REPORT_B, *OPTIONS_B)
TITLES = {
    1: "Modular controllers succeed more often than the monolithic one",
    2: "The monolithic controller is fragile at intermediate noise, and its high-noise rebound is "
    "hold-driven",
    3: "The monolithic rebound persists at hold1.5 and collapses at hold4",
    4: "Bi w/ CC, d>0 has the lowest co-contraction (CCI)",
    5: "CI and DDI are larger with the channel at δ = 0",
}
# The further claims (issue 14), numbered after the five orderings, from the study file's lists.
for metric in STUDY["table1"]["metrics"]:
    TITLES[len(TITLES) + 1] = f"Table 1, {metric}: Bi w/ CC, d>0 is best, with asterisks where significant"
TITLES[len(TITLES) + 1] = "Contribution 2: Bi w/ CC, d>0 beats Bi w/ CC, d=0 on every row of Table 1"
for condition in STUDY["ood"]["conditions"]:
    TITLES[len(TITLES) + 1] = f"Out of distribution, {condition}: Bi w/ CC, d>0 is best"
VERDICT = r"(reproduced|not reproduced|inconclusive)"


# ---- the reports -------------------------------------------------------------------------------
for label, text in (("A", text_a), ("B", text_b)):

    @check(f"report {label}: every ordering and claim ({len(TITLES)}) has a heading with a verdict, a summary row and a criterion")
    def _(text=text):
        for n, title in TITLES.items():
            assert re.search(rf"^### \({n}\) {re.escape(title)}: {VERDICT}$", text, re.M), f"no heading ({n})"
            assert re.search(rf"^\| \({n}\) \| {re.escape(title)} \| \*\*{VERDICT}\*\* \|", text, re.M), (
                f"no summary row ({n})"
            )
        assert text.count("Criterion. ") == len(TITLES)

    @check(f'report {label}: no "nan" (any case) and no "inf"')
    def _(text=text):
        assert "nan" not in text.lower(), text[max(0, text.lower().find("nan") - 80) :][:160]
        assert not re.search(r"\binf\b", text, re.I)


@check("rerun gives identical bytes (A bare, B with run list, sweep file, figures, ledger and --capped)")
def _():
    first_a, first_b = REPORT_A.read_bytes(), REPORT_B.read_bytes()
    report(A, REPORT_A)
    report(B, REPORT_B, *OPTIONS_B)
    assert REPORT_A.read_bytes() == first_a and REPORT_B.read_bytes() == first_b


@check("A: orderings 2 and 3 inconclusive for want of k = 0 and k = 0.2; 1, 4, 5 decided from the tables")
def _():
    assert re.search(r"^### \(2\) .*: inconclusive$", text_a, re.M)
    assert re.search(r"^### \(3\) .*: inconclusive$", text_a, re.M)
    assert "(a noise level has no runs)" in text_a
    assert "No run list was given" in text_a


@check("B: every noise level present, so no part lacks data; figures linked and every relative link resolves")
def _():
    assert "a noise level has no runs" not in text_b
    assert "Not generated yet" not in text_b
    links = re.findall(r"\]\(([^)]+)\)", text_b)
    pngs = {Path(x).stem for x in links if x.endswith(".png")}
    assert pngs == {name for name, _ in rp.FIGURES}, pngs
    for link in links:
        assert (REPORT_B.parent / link).exists(), f"broken link {link}"


@check("B: headline SR per column equals an independent pandas computation from metrics.parquet")
def _():
    rows = metrics_b[(metrics_b["condition"] == "id") & (metrics_b["lesion"] == "none")].copy()
    keys = ["energy_lambda", "noise_k", "seed"]
    columns = {
        "Bi w/ CC, d>0": rows[(rows["model"] == "bilateral_cc") & rows["delay_steps"].isin([5, 10, 20])],
        "Bi w/ CC, d=0": rows[(rows["model"] == "bilateral_cc") & (rows["delay_steps"] == 0)],
        "Bi w/o CC": rows[rows["model"] == "bilateral"],
        "Monolithic": rows[rows["model"] == "monolithic"],
    }
    for label, sel in columns.items():
        per_setting = sel.groupby(keys)["success_rate"].mean()
        cell = f"{per_setting.mean() * 100:.2f} % ± {per_setting.std(ddof=1) * 100:.2f}"
        study = next(e for e in STUDY["success_rate"] if e["column"] == label)
        typed = f"{study['mean_percent']:.2f} % ± {study['sd_percent']:.2f}"
        assert re.search(
            rf"^\| {re.escape(label)} \| {re.escape(typed)} \| {re.escape(cell)} \|", text_b, re.M
        ), (
            label,
            cell,
        )


@check("B: status counts, the two missing runs, the cap from the sweep file, core-hours from the curves")
def _():
    runs = metrics_b.drop_duplicates("run_id")
    counts = runs["status"].value_counts()
    total = len(runs) + len(MISSING)
    cells = [counts.get(s, 0) for s in ("done", "early_stopped", "diverged")] + [len(MISSING), total]
    row = "| all | " + " | ".join(str(c) for c in cells) + " |"
    assert row in text_b, row
    for rid, _ in MISSING:
        assert f"`{rid}`" in text_b, rid
    assert f"Cap: {SYNTHETIC_CAP} updates (`[set] max_updates` of `sweep.toml`)" in text_b
    curves = read(B / "curves.parquet")
    hours = curves.groupby("run_id")["wall_seconds"].max().sum() / 3600
    assert f"{hours:.2f} core-hours" in text_b, f"{hours:.2f}"


@check("B: mean validation SR over the third and the last quarter of the updates, per variant and for the capped runs")
def _():
    curves = read(B / "curves.parquet").dropna(subset=["val_success_rate"])
    last = curves.groupby("run_id")["update"].transform("max")
    frac = curves["update"] / last
    curves["window"] = None
    curves.loc[(frac > 0.5) & (frac <= 0.75), "window"] = "q3"
    curves.loc[frac > 0.75, "window"] = "q4"
    per_run = curves.dropna(subset=["window"]).groupby(["run_id", "window"])["val_success_rate"].mean().unstack()
    runs = metrics_b.drop_duplicates("run_id").set_index("run_id")
    mono = per_run.loc[runs.index[runs["model"] == "monolithic"]]
    # the row of the per-variant updates table (its 8 columns), not the headline table's
    rows = [r.split(" | ") for r in re.findall(r"^\| Monolithic \| (.*) \|$", text_b, re.M)]
    (row,) = [r for r in rows if len(r) == 7]
    assert row[4:6] == [f"{100 * mono['q3'].mean():.1f} %", f"{100 * mono['q4'].mean():.1f} %"], row
    done = per_run.loc[runs.index[runs["status"] == "done"]]
    sentence = (
        f"Their mean validation SR was {100 * done['q3'].mean():.1f} % over the third quarter of their "
        f"updates and {100 * done['q4'].mean():.1f} % over the last (higher in "
        f"{int((done['q4'] > done['q3']).sum())} of {len(done)} runs)"
    )
    assert sentence in text_b, sentence


@check("a run with curves but no results is reported apart as unfinished, with its core-hours")
def _():
    c = TMP / "c"
    c.mkdir()
    for name in ("metrics", *rp.TABLE_FILES):
        (c / f"{name}.parquet").write_bytes((B / f"{name}.parquet").read_bytes())
    curves = read(B / "curves.parquet")
    extra = curves[curves["run_id"] == curves["run_id"].iloc[0]].copy()
    extra["run_id"] = "monolithic-unfinished-000000000000"
    extra["wall_seconds"] = [900.0 * (i + 1) for i in range(len(extra))]  # last: 900 s × rows
    pd.concat([curves, extra]).to_parquet(c / "curves.parquet", index=False)
    text = report(c, DOCS / "c.md")
    hours = 900.0 * len(extra) / 3600
    assert f"1 run(s) with curves but no results (unfinished), {hours:.2f} core-hours so far" in text, hours
    # the finished runs' total is unchanged
    total = curves.groupby("run_id")["wall_seconds"].max().sum() / 3600
    assert f"**{total:.2f} core-hours**" in text


@check("a sweep that has finished only monolithic runs (as the reduced sweep early on): a report, bilateral columns n/a")
def _():
    m = TMP / "mono_only"
    m.mkdir()
    for name in ("metrics", "curves"):  # filtered with pyarrow: the file's schema is kept as is
        rows = pq.read_table(str(B / f"{name}.parquet"), use_threads=False)
        pq.write_table(rows.filter(pc.equal(rows["model"], "monolithic")), str(m / f"{name}.parquet"))
    code, _, err = run([ANALYSIS, "table", m])
    assert code == 0, f"analysis table {m}: {err}"
    text = report(m, DOCS / "mono_only.md")
    assert "| Bi w/ CC, d>0 | " in text and "n/a ± n/a" in text
    assert "**inconclusive**" in text and "nan" not in text.lower().replace("n/a", "")


@check(
    "--trained-by: B's runs per build (table, ledger order) and the ledger in its regenerate command; one "
    "build → one sentence; a run missing from the ledger is named; a bad line or a run listed twice is refused"
)
def _():
    n_mono = int((runs_b["model"] == "monolithic").sum())
    assert f"| `{BUILDS[0]}` | {n_mono} | Monolithic: {n_mono} |" in text_b
    assert re.search(rf"^\| `{BUILDS[1]}` \| {len(runs_b) - n_mono} \| Bi w/ CC", text_b, re.M)
    assert "2 builds trained these runs" in text_b
    assert re.search(r"^\.venv-figures/bin/python scripts/reproduction\.py .* --trained-by \S*/trained_by\.tsv( |$)", text_b, re.M)
    one = TMP / "one_build.tsv"
    one.write_text("".join(f"{rid}\t{BUILDS[0]}\n" for rid in run_ids_b[1:]))
    text = report(B, DOCS / "one.md", "--trained-by", one)
    assert f"trained by one build, of commit `{BUILDS[0]}`" not in text  # one run is missing from it
    assert f"1 run(s) with results are not in the build ledger: `{run_ids_b[0]}`" in text
    one.write_text("".join(f"{rid}\t{BUILDS[0]}\n" for rid in run_ids_b))
    text = report(B, DOCS / "one.md", "--trained-by", one)
    assert f"Every run was trained by one build, of commit `{BUILDS[0]}`" in text
    for bad in (f"{run_ids_b[0]}\tmain\n", f"{run_ids_b[0]}\t{BUILDS[0]}\n{run_ids_b[0]}\t{BUILDS[1]}\n"):
        one.write_text(bad)
        code, _, err = run(
            [PYTHON, "scripts/reproduction.py", "--results", B, "--out", TMP / "x.md", "--trained-by", one]
        )
        assert code == 2 and ("run_id<TAB>commit" in err or "listed twice" in err), err


@check("B: the study's CI/DDI numbers appear as typed in docs/study_numbers.toml")
def _():
    for entry in STUDY["lateralization"]:
        with_cc = f"{entry['with_cc_mean']:.4f} ± {entry['with_cc_sd']:.4f}"
        cell = f"{with_cc} | {entry['without_cc_mean']:.4f} ± {entry['without_cc_sd']:.4f}"
        assert f"| {entry['metric'].upper()} | {cell} |" in text_b, cell
    lo = STUDY["monolithic_intermediate_noise"]["sr_min_percent"]
    hi = STUDY["monolithic_intermediate_noise"]["sr_max_percent"]
    assert f"study {lo:g}–{hi:g} %" in text_b


# ---- hand-computed cases -----------------------------------------------------------------------
def table(rows, name="table1", reference="R"):
    """A table Parquet frame from (metric, column, mean, p_adjusted) tuples; the reference has no test."""
    out = []
    for metric, column, mean, p in rows:
        tested = column != reference
        out.append(
            {
                "table": name,
                "metric": metric,
                "column": column,
                "reference": reference,
                "n": 16,
                "mean": mean,
                "sd": 0.1,
                "n_paired": 16.0 if tested else math.nan,
                "n_excluded": 0.0 if tested else math.nan,
                "statistic": 3.0 if tested else math.nan,
                "p_value": p / 3 if tested else math.nan,
                "p_adjusted": p if tested else math.nan,
                "significant": (p < 0.05) if tested else None,
                "best": False,
                "comparisons": 3,
                "partial_cells": 0,
            }
        )
    return pd.DataFrame(out)


@check(
    "tested_greater: in order, p×3 = 0.01 → reproduced; p×3 = 0.2 → inconclusive; reversed → not reproduced"
)
def _():
    alpha = STUDY["protocol"]["significance_level"]
    t = table([("m", "R", 0.5, None), ("m", "X", 0.8, 0.01)])
    assert rp.tested_greater(t, "m", "X", "R", alpha).verdict == rp.REPRODUCED
    t = table([("m", "R", 0.5, None), ("m", "X", 0.8, 0.2)])
    assert rp.tested_greater(t, "m", "X", "R", alpha).verdict == rp.INCONCLUSIVE
    t = table([("m", "R", 0.5, None), ("m", "X", 0.4, 0.01)])
    part = rp.tested_greater(t, "m", "X", "R", alpha)
    assert part.verdict == rp.NOT_REPRODUCED and "other order" in part.evidence
    # the reference as the higher side: "R > X" with X's test row
    t = table([("m", "R", 0.9, None), ("m", "X", 0.4, 0.01)])
    assert rp.tested_greater(t, "m", "R", "X", alpha).verdict == rp.REPRODUCED
    # a pair the table does not test (neither is the reference) → inconclusive
    t = table([("m", "R", 0.9, None), ("m", "X", 0.4, 0.01), ("m", "Y", 0.3, 0.01)])
    assert rp.tested_greater(t, "m", "X", "Y", alpha).verdict == rp.INCONCLUSIVE
    assert rp.tested_greater(t, "m", "X", "Z", alpha).verdict == rp.INCONCLUSIVE


@check(
    "combine: all reproduced → reproduced; any not → not; reproduced + inconclusive → inconclusive; none → "
    "inconclusive"
)
def _():
    R, N, U = rp.REPRODUCED, rp.NOT_REPRODUCED, rp.INCONCLUSIVE
    assert rp.combine([R, R]) == R
    assert rp.combine([R, U, N]) == N
    assert rp.combine([R, U]) == U
    assert rp.combine([]) == U


def mono_metrics(levels):
    """Monolithic (id, none) rows: for each k, (SR, p_reach, p_hold) set on two seeds alike."""
    rows = []
    for k, (sr, reach, hold) in levels.items():
        for seed in (0, 1):
            rows.append(
                {
                    "run_id": f"m-{k}-{seed}",
                    "model": "monolithic",
                    "delay_steps": math.nan,
                    "energy_lambda": 0.0,
                    "noise_k": k,
                    "seed": seed,
                    "condition": "id",
                    "lesion": "none",
                    "status": "done",
                    "success_rate": sr,
                    "p_reach_left": reach,
                    "p_reach_right": reach,
                    "p_hold_left": hold,
                    "p_hold_right": hold,
                }
            )
    return pd.DataFrame(rows)


@check("rebound and hold-driven parts on hand-made monolithic rows (SR 0.9, 0.4, 0.5, 0.7 at k = 0 … 0.2)")
def _():
    study = rp.load_study(Path("docs/study_numbers.toml"))
    # p_hold rises 0.3 → 0.8 (mean of 0.3, 0.3 → 0.8: +50 points), p_reach 0.6 → 0.7 (+10 points)
    m = mono_metrics(
        {0.0: (0.9, 0.95, 0.95), 0.05: (0.4, 0.6, 0.3), 0.1: (0.5, 0.6, 0.3), 0.2: (0.7, 0.7, 0.8)}
    )
    mono = rp.by_k(m, fg.MONOLITHIC)
    assert rp.at_k(mono, 0.1, "success_rate") == 0.5 and rp.at_k(mono, 0.1, "n") == 2
    assert rp.rebound_part(mono, study, "id", expect=True).verdict == rp.REPRODUCED
    assert rp.rebound_part(mono, study, "hold4", expect=False).verdict == rp.NOT_REPRODUCED
    # SR at 0.2 equal to the one at 0.1: no rebound → persists fails, collapses holds
    flat = rp.by_k(
        mono_metrics({0.05: (0.4, 0.6, 0.3), 0.1: (0.5, 0.6, 0.3), 0.2: (0.5, 0.7, 0.8)}), fg.MONOLITHIC
    )
    assert rp.rebound_part(flat, study, "id", expect=True).verdict == rp.NOT_REPRODUCED
    assert rp.rebound_part(flat, study, "hold4", expect=False).verdict == rp.REPRODUCED
    # hold-driven: through ordering_fragile's last part on a minimal Inputs
    empty = table([("success_rate", "Bi w/ CC, d>0", 0.9, None)], reference="Bi w/ CC, d>0")
    inputs = rp.Inputs(Path("."), m, None, {"table1": empty}, None, None, None, None, [])
    part = rp.ordering_fragile(inputs, study).parts[-1]
    assert part.verdict == rp.REPRODUCED, part
    assert "Δp_hold = +50.00 pp, Δp_reach = +10.00 pp" in part.evidence, part.evidence
    # reach-driven rebound: p_reach +40 points, p_hold +10 → not reproduced
    m2 = mono_metrics(
        {0.0: (0.9, 0.9, 0.9), 0.05: (0.4, 0.5, 0.6), 0.1: (0.5, 0.5, 0.6), 0.2: (0.7, 0.9, 0.7)}
    )
    inputs2 = rp.Inputs(Path("."), m2, None, {"table1": empty}, None, None, None, None, [])
    assert rp.ordering_fragile(inputs2, study).parts[-1].verdict == rp.NOT_REPRODUCED


@check("guards: a stale table1 and a `significant` flag that is not p×3 < 0.05 are refused")
def _():
    study = rp.load_study(Path("docs/study_numbers.toml"))
    inputs = rp.load_inputs(B, None, None, study)
    rp.check_table1_matches_metrics(inputs)  # the real tables pass
    t1 = inputs.tables["table1"].copy()
    t1.loc[(t1["metric"] == "success_rate") & (t1["column"] == "Monolithic"), "mean"] += 1e-6
    inputs.tables["table1"] = t1
    try:
        rp.check_table1_matches_metrics(inputs)
        raise AssertionError("stale table1 accepted")
    except rp.ReportError as error:
        assert "stale" in str(error)
    bad = {"t": table([("m", "R", 0.5, None), ("m", "X", 0.8, 0.2)])}
    bad["t"].loc[1, "significant"] = True
    try:
        rp.check_significance(bad, study.alpha)
        raise AssertionError("inconsistent significance accepted")
    except rp.ReportError:
        pass


@check("CLI errors: no tables → exit 2 naming `analysis table`; an unknown study column → exit 2")
def _():
    bare = TMP / "bare"
    synthetic_results.write_synthetic(bare, seed=2)
    code, _, err = run([PYTHON, "scripts/reproduction.py", "--results", bare, "--out", TMP / "x.md"])
    assert code == 2 and "analysis -- table" in err, err
    wrong = TMP / "study.toml"
    wrong.write_text(Path("docs/study_numbers.toml").read_text().replace('"Bi w/o CC"', '"Bi without"'))
    code, _, err = run(
        [PYTHON, "scripts/reproduction.py", "--results", B, "--out", TMP / "x.md", "--study", wrong]
    )
    assert code == 2 and "unknown column" in err, err


@check(
    "the real run list: `trainer sweep --config configs/sweeps/reduced.toml --list` → 96 runs, 16 per "
    "variant, cap 2000"
)
def _():
    code, out, err = run([TRAINER, "sweep", "--config", "configs/sweeps/reduced.toml", "--list"])
    assert code == 0, err
    listed = TMP / "reduced_runs.tsv"
    listed.write_text(out)
    runs = rp.read_run_list(listed)
    assert len(runs) == 96 and runs["index"].tolist() == list(range(96))
    variants = [rp.variant_of(m, d) for m, d in zip(runs["model"], runs["delay_steps"], strict=True)]
    assert sorted(pd.Series(variants).value_counts().tolist()) == [16] * 6
    assert rp.sweep_cap(Path("configs/sweeps/reduced.toml"), 5000)[0] == 2000
    base = TMP / "base.toml"
    base.write_text('model = "monolithic"\nmax_updates = 300\n')
    (TMP / "with_base.toml").write_text('base = "base.toml"\n[grid]\nseed = [0]\n')
    assert rp.sweep_cap(TMP / "with_base.toml", 5000)[0] == 300
    (TMP / "plain.toml").write_text("[grid]\nseed = [0]\n")
    assert rp.sweep_cap(TMP / "plain.toml", 5000)[0] == 5000


REPORT_SOURCES = [Path("scripts/reproduction.py"), *sorted(Path("scripts/reproduction_report").glob("*.py"))]


def numbers_typed_in(path):
    """Raise unless ``path`` types only 0, 1, 2 and NAME = <number> module constants, and no study number
    in its text (every string constant but docstrings; section signs "§5" are references)."""
    tree = ast.parse(path.read_text())
    constants = set()
    for node in tree.body:  # NAME = <number> at module level, NAME in capitals
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
            if all(isinstance(t, ast.Name) and t.id.isupper() for t in node.targets):
                constants.add(id(node.value))
    bad = []
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Constant)
            and type(node.value) in (int, float)
            and not isinstance(node.value, bool)
        ):
            if node.value not in (0, 1, 2) and id(node) not in constants:
                bad.append((node.lineno, node.value))
    assert not bad, f"{path}: numeric literals outside named constants: {bad}"

    def numbers(value):
        if isinstance(value, dict):
            for v in value.values():
                yield from numbers(v)
        elif isinstance(value, list):
            for v in value:
                yield from numbers(v)
        elif isinstance(value, (int, float)) and not isinstance(value, bool) and value not in (0, 1, 2):
            yield value

    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef))
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    strings = [
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings
    ]
    typed = sorted({repr(v) for v in numbers(STUDY)} | {f"{v:g}" for v in numbers(STUDY)})
    found = [(t, s) for t in typed for s in strings if re.search(rf"(?<![\w.§]){re.escape(t)}(?![\w])", s)]
    assert not found, f"study numbers typed in {path}'s text: {found}"


@check(
    "reproduction.py and scripts/reproduction_report/ type no number: literals only 0, 1, 2 or named module "
    "constants; no study number in them"
)
def _():
    assert len(REPORT_SOURCES) > 2, REPORT_SOURCES  # the command and the package's modules
    for path in REPORT_SOURCES:
        numbers_typed_in(path)


@check(
    "--verdicts: a header and one line per ordering and claim, in number order, each verdict as its report "
    "heading says; the report's bytes unchanged; a rerun gives identical bytes"
)
def _():
    tsv = TMP / "verdicts_b.tsv"
    again = TMP / "verdicts_b_again.tsv"
    with_verdicts = DOCS / "reproduction_b_verdicts.md"
    report(B, with_verdicts, *OPTIONS_B, "--verdicts", tsv)
    report(B, with_verdicts, *OPTIONS_B, "--verdicts", again)
    assert tsv.read_bytes() == again.read_bytes()
    assert with_verdicts.read_text(encoding="utf-8").replace("reproduction_b_verdicts.md", "reproduction_b.md") == text_b
    lines = tsv.read_text(encoding="utf-8").split("\n")
    assert lines[-1] == "" and lines[0] == "number\ttitle\tverdict\tparts", lines[0]
    rows = [line.split("\t") for line in lines[1:-1]]
    assert [int(r[0]) for r in rows] == sorted(TITLES) and all(len(r) == 4 for r in rows)
    for number, title, verdict, parts in rows:
        assert title == TITLES[int(number)], (number, title)
        assert re.search(rf"^### \({number}\) {re.escape(title)}: {re.escape(verdict)}$", text_b, re.M), number
        assert re.search(rf"^\| \({number}\) \| {re.escape(title)} \| \*\*{re.escape(verdict)}\*\* \| {re.escape(parts)} \|$", text_b, re.M)
    a = TMP / "verdicts_a.tsv"
    report(A, DOCS / "reproduction_a_verdicts.md", "--verdicts", a)
    verdicts_a = {r.split("\t")[0]: r.split("\t")[2] for r in a.read_text(encoding="utf-8").splitlines()[1:]}
    assert verdicts_a["2"] == verdicts_a["3"] == "inconclusive", verdicts_a


# ---- issue 14: the new tables, energy and λ, the cap, the further claims -------------------------
RUST_VARIANT = {("bilateral_cc", d): f"Bi w/ CC, d={d}" for d in (0, 5, 10, 20)}
RUST_VARIANT |= {("bilateral", None): "Bi w/o CC", ("monolithic", None): "Monolithic"}


def headline(frame, condition="id"):
    rows = frame[(frame["condition"] == condition) & (frame["lesion"] == "none")].copy()
    rows["variant"] = [
        RUST_VARIANT[(m, None if pd.isna(d) else int(d))] for m, d in zip(rows["model"], rows["delay_steps"])
    ]
    return rows


@check("A and B: `analysis table` wrote table_reach16, table_hold2 and table_lambda (.md and .parquet)")
def _():
    for d in (A, B):
        for name in ("table_reach16", "table_hold2", "table_lambda"):
            for ext in ("md", "parquet"):
                assert (d / f"{name}.{ext}").is_file(), d / f"{name}.{ext}"


@check("B: table_lambda's runs, means and mean paired differences (λ = 1e-3 − λ = 0, same k and seed) equal pandas'")
def _():
    table = read(B / "table_lambda.parquet")
    rows = headline(metrics_b)
    assert set(table["comparisons"]) == {6}, set(table["comparisons"])
    for metric in ("success_rate", "energy"):
        for variant, sel in rows.groupby("variant"):
            lo = sel[sel["energy_lambda"] == 0.0].set_index(["noise_k", "seed"])[metric]
            hi = sel[sel["energy_lambda"] == 1e-3].set_index(["noise_k", "seed"])[metric]
            pairs = (hi - lo).dropna()
            t = table[(table["metric"] == metric) & (table["variant"] == variant)].set_index("energy_lambda")
            assert int(t.at[0.0, "n"]) == len(lo) and math.isclose(t.at[0.0, "mean"], lo.mean(), rel_tol=1e-9)
            assert math.isclose(t.at[1e-3, "mean"], hi.mean(), rel_tol=1e-9), (metric, variant)
            assert int(t.at[1e-3, "n_paired"]) == len(pairs)
            assert math.isclose(t.at[1e-3, "mean_difference"], pairs.mean(), rel_tol=1e-9, abs_tol=1e-15)
            assert pd.isna(t.at[0.0, "p_value"]) and 0 < t.at[1e-3, "p_value"] <= 1


@check("B: table_reach16 and table_hold2 hold the SR means of the (condition, none) rows, table1 those of id")
def _():
    for name, condition in (("table_reach16", "reach16"), ("table_hold2", "hold2"), ("table1", "id")):
        table = read(B / f"{name}.parquet")
        rows = headline(metrics_b, condition)
        mono = rows[rows["variant"] == "Monolithic"]["success_rate"].mean()
        cell = table[(table["metric"] == "success_rate") & (table["column"] == "Monolithic")]["mean"].iloc[0]
        assert math.isclose(cell, mono, rel_tol=1e-9), (name, cell, mono)


def energy_rows(text, metric):
    """The rows of the report's λ table of ``metric`` (after its bold caption)."""
    block = text.split(f"**{metric}**\n\n", 1)[1].split("\n\n", 1)[0]
    return {r.split(" | ")[0].lstrip("| "): r for r in block.splitlines()[2:]}


@check("B: the energy range over runs and across table1's means, the study's range as typed, and the λ rows as in table_lambda")
def _():
    energy = headline(metrics_b)["energy"]
    lo, hi = STUDY["table1"]["energy_min"], STUDY["table1"]["energy_max"]
    assert f"{energy.min():.3g}–{energy.max():.3g} over the {len(energy)} runs here" in text_b
    assert f"the study's Table 1: {lo:g}–{hi:g}" in text_b
    assert f"The study's lowest value is {lo / energy.max():.3g} times the highest here." in text_b
    table = read(B / "table_lambda.parquet")
    for metric in ("energy", "success_rate"):
        rows = energy_rows(text_b, metric)
        t = table[(table["metric"] == metric) & (table["variant"] == "Monolithic")].set_index("energy_lambda")
        diff = t.at[1e-3, "mean_difference"]
        shown = f"{diff * 100:+.2f} pp" if metric == "success_rate" else f"{diff:+.3g}"
        cells = rows["Monolithic"].split(" | ")
        assert cells[4] == shown and cells[5] == str(int(t.at[1e-3, "n_paired"])), (cells, shown)
        assert cells[8].startswith(f"{t.at[1e-3, 'p_adjusted']:.3g}"), cells
    sig = int(table[(table["metric"] == "energy") & table["p_adjusted"].notna()]["significant"].sum())
    assert f"Significant after Bonferroni ×6: {sig} of 6 energy differences" in text_b


def cap_expectation(converged_metrics, converged_curves, capped_metrics, capped_curves):
    """Independently: per variant label, (pairs, SR capped, SR here, mean diff, higher, updates capped, here, early)."""
    keys = ["model", "delay_steps", "energy_lambda", "noise_k", "seed"]

    def side(metrics, curves):
        rows = headline(metrics)[keys + ["run_id", "status", "success_rate"]].copy()
        rows["delay_steps"] = rows["delay_steps"].fillna(-1)
        rows["updates"] = rows["run_id"].map(curves.groupby("run_id")["update"].max())
        return rows

    pairs = side(capped_metrics, capped_curves).merge(side(converged_metrics, converged_curves), on=keys)
    pairs["label"] = [rp.variant_of(m, None if d == -1 else int(d)) for m, d in zip(pairs["model"], pairs["delay_steps"])]
    out = {}
    for label, sel in [*pairs.groupby("label"), ("all", pairs)]:
        diff = sel["success_rate_y"] - sel["success_rate_x"]
        out[label] = (
            f"| {label} | {len(sel)} | {sel['success_rate_x'].mean() * 100:.2f} % | "
            f"{sel['success_rate_y'].mean() * 100:.2f} % | {diff.mean() * 100:+.2f} pp | "
            f"{int((diff > 0).sum())} of {len(sel)} | {sel['updates_x'].mean():.0f} | "
            f"{sel['updates_y'].mean():.0f} | {int((sel['status_y'] == 'early_stopped').sum())} |"
        )
    return out, len(pairs)


@check("B with --capped: 'What the cap changed' pairs every run; per-variant SR, differences and updates equal pandas'")
def _():
    assert "## What the cap changed" in text_b and "## What the cap changed" not in text_a
    capped = read(BC / "metrics.parquet")
    assert not set(capped["run_id"]) & set(metrics_b["run_id"]), "run ids must differ across caps"
    rows, n = cap_expectation(metrics_b, read(B / "curves.parquet"), capped, read(BC / "curves.parquet"))
    assert n == metrics_b["run_id"].nunique()
    for label, row in rows.items():
        assert row in text_b, row
    assert f"Every one of the {n} runs at the lower cap has a counterpart here" in text_b
    assert re.search(r"--capped \S*b_capped$", text_b, re.M), "the regenerate command names --capped"


@check("a partial converged set (seed 0 only, as a sweep still running): pairs what exists and says how many")
def _():
    part = TMP / "partial"
    part.mkdir()
    for name in ("metrics", "curves"):
        rows = pq.read_table(str(B / f"{name}.parquet"), use_threads=False)
        pq.write_table(rows.filter(pc.equal(rows["seed"], 0)), str(part / f"{name}.parquet"))
    code, _, err = run([ANALYSIS, "table", part])
    assert code == 0, err
    text = report(part, DOCS / "partial.md", "--capped", BC)
    metrics = read(part / "metrics.parquet")
    capped = read(BC / "metrics.parquet")
    rows, n = cap_expectation(metrics, read(part / "curves.parquet"), capped, read(BC / "curves.parquet"))
    total = capped["run_id"].nunique()
    assert 0 < n < total
    assert f"Partial: {n} of the {total} runs at the lower cap have a counterpart here" in text, n
    for row in rows.values():
        assert row in text, row


@check("--capped errors: a directory without metrics.parquet → exit 2; two runs with one (model, δ, λ, k, seed) → exit 2")
def _():
    empty = TMP / "empty_capped"
    empty.mkdir()
    code, _, err = run([PYTHON, "scripts/reproduction.py", "--results", B, "--out", TMP / "x.md", "--capped", empty])
    assert code == 2 and "metrics.parquet" in err, err
    dup = TMP / "dup_capped"
    dup.mkdir()
    rows = pq.read_table(str(BC / "metrics.parquet"), use_threads=False)
    first = rows.slice(0, 1).to_pylist()[0]
    extra = [{**r, "run_id": "twin"} for r in rows.to_pylist() if r["run_id"] == first["run_id"]]
    pq.write_table(pa.concat_tables([rows, pa.Table.from_pylist(extra, schema=rows.schema)]), str(dup / "metrics.parquet"))
    code, _, err = run([PYTHON, "scripts/reproduction.py", "--results", B, "--out", TMP / "x.md", "--capped", dup])
    assert code == 2 and "share" in err, err


def study_table(name, metric, means, ps, reference="Bi w/ CC, d>0"):
    """A table frame of the four study columns for one metric: means in STUDY_COLUMNS order, p×3 of the
    three non-reference columns; `best` flags as `analysis table` sets them."""
    labels = [c.label for c in fg.STUDY_COLUMNS]
    rows = [(metric, label, mean, p) for label, mean, p in zip(labels, means, [None, *ps])]
    t = table(rows, name=name, reference=reference)
    best = max(means) if metric in rp.HIGHER_IS_BETTER else min(means)
    t["best"] = t["mean"] == best
    return t


def claim_inputs(tables):
    return rp.Inputs(Path("."), None, None, tables, None, None, None, None, [])


@check("Table 1 row claims, each way: SR (higher best) and endpoint error (lower best) → reproduced / inconclusive / not reproduced")
def _():
    study = rp.load_study(Path("docs/study_numbers.toml"))
    cases = [  # (metric, means d>0, d=0, w/o, mono; p×3 of the three) → verdict
        ("success_rate", (0.9, 0.5, 0.6, 0.4), (0.01, 0.01, 0.01), rp.REPRODUCED),
        ("success_rate", (0.9, 0.5, 0.6, 0.4), (0.01, 0.2, 0.01), rp.INCONCLUSIVE),
        ("success_rate", (0.9, 0.95, 0.6, 0.4), (0.01, 0.01, 0.01), rp.NOT_REPRODUCED),
        ("endpoint_error_m", (0.01, 0.02, 0.03, 0.04), (0.01, 0.01, 0.01), rp.REPRODUCED),
        ("endpoint_error_m", (0.01, 0.02, 0.03, 0.04), (0.01, 0.01, 0.3), rp.INCONCLUSIVE),
        ("endpoint_error_m", (0.05, 0.02, 0.03, 0.04), (0.01, 0.01, 0.01), rp.NOT_REPRODUCED),
    ]
    for metric, means, ps, want in cases:
        inputs = claim_inputs({"table1": study_table("table1", metric, means, ps)})
        claim = rp.claim_table1_row(inputs, study, metric)
        assert claim.verdict == want, (metric, means, ps, claim.verdict, claim.parts)
    part = rp.claim_table1_row(claim_inputs({"table1": study_table("table1", "cci", (0.1, 0.2, 0.3, 0.4), (0.01,) * 3)}), study, "cci").parts[0]
    assert part.claim == "cci: Bi w/ CC, d>0 < Bi w/ CC, d=0" and part.evidence.startswith("0.1 vs 0.2"), part


@check("contribution 2, each way: d>0 better than d=0 on every row → reproduced; one row not significant → inconclusive; one row reversed → not reproduced")
def _():
    study = rp.load_study(Path("docs/study_numbers.toml"))

    def verdict(overrides):
        frames = []
        for metric in study.table1_metrics:
            good = (0.9, 0.5, 0.5, 0.5) if metric in rp.HIGHER_IS_BETTER else (0.1, 0.5, 0.5, 0.5)
            means, p = overrides.get(metric, (good, 0.01))
            frames.append(study_table("table1", metric, means, (p, 0.5, 0.5)))
        return rp.claim_d_positive_beats_d0(claim_inputs({"table1": pd.concat(frames)}), study).verdict

    assert verdict({}) == rp.REPRODUCED
    assert verdict({"energy": ((0.1, 0.5, 0.5, 0.5), 0.2)}) == rp.INCONCLUSIVE
    assert verdict({"hold_variance_m2": ((0.6, 0.5, 0.5, 0.5), 0.01)}) == rp.NOT_REPRODUCED
    assert verdict({"success_rate": ((0.4, 0.5, 0.3, 0.3), 0.01)}) == rp.NOT_REPRODUCED


@check("OOD claims, each way, from hand-made table_reach16 / table_hold2 → reproduced / inconclusive / not reproduced")
def _():
    study = rp.load_study(Path("docs/study_numbers.toml"))
    for condition in study.ood_conditions:
        name = f"table_{condition}"
        for means, ps, want in (
            ((0.5, 0.2, 0.3, 0.1), (0.01, 0.01, 0.01), rp.REPRODUCED),
            ((0.5, 0.2, 0.3, 0.1), (0.01, 0.07, 0.01), rp.INCONCLUSIVE),
            ((0.5, 0.2, 0.6, 0.1), (0.01, 0.01, 0.01), rp.NOT_REPRODUCED),
        ):
            inputs = claim_inputs({name: study_table(name, study.ood_metric, means, ps)})
            assert rp.claim_ood(inputs, study, condition).verdict == want, (condition, means, ps)


@check("guards: a `best` flag in the other direction is refused; a study [ood] condition without a table is refused")
def _():
    study = rp.load_study(Path("docs/study_numbers.toml"))
    inputs = rp.load_inputs(B, None, None, study)
    rp.check_best_direction(inputs.tables)  # the real tables pass
    t1 = inputs.tables["table1"].copy()
    sr = t1["metric"] == "success_rate"
    t1.loc[sr, "best"] = t1.loc[sr, "mean"] == t1.loc[sr, "mean"].min()
    inputs.tables["table1"] = t1
    try:
        rp.check_best_direction(inputs.tables)
        raise AssertionError("best flags in the other direction accepted")
    except rp.ReportError as error:
        assert "direction" in str(error)
    wrong = TMP / "study_ood.toml"
    wrong.write_text(Path("docs/study_numbers.toml").read_text().replace('conditions = ["reach16", "hold2"]', 'conditions = ["reach32"]'))
    code, _, err = run([PYTHON, "scripts/reproduction.py", "--results", B, "--out", TMP / "x.md", "--study", wrong])
    assert code == 2 and "reach32" in err, err


@check("energy section with a single λ: says so instead of a λ table")
def _():
    study = rp.load_study(Path("docs/study_numbers.toml"))
    inputs = rp.load_inputs(B, None, None, study)
    lam = inputs.tables["table_lambda"]
    inputs.tables["table_lambda"] = lam[lam["energy_lambda"] == lam["reference_lambda"]]
    text = rp.section_energy(inputs, study)
    assert "single λ" in text and "**energy**" not in text, text


checks.finish("check_reproduction")
PY
