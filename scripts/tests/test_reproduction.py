import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[2]
os.chdir(ROOT)
sys.path.insert(0, str(ROOT / "scripts"))
import synthetic_results  # noqa: E402
from figures import format_number  # noqa: E402  (grid values as the pages and the figures print them)

TMP = Path(tempfile.mkdtemp(prefix="test_reproduction-"))
ANALYSIS = os.environ.get("ANALYSIS", str(ROOT / "target/release/analysis"))
PYTHON = sys.executable
# The results tables `analysis table` writes, and the figures the page links.
TABLE_FILES = ("table1", "table_delta", "table_ci_ddi", "table_reach16", "table_hold2", "table_lambda")
FIGURES = {
    "learning_curves",
    "sr_box",
    "sr_heatmap_id",
    "sr_heatmap_hold1.5",
    "sr_heatmap_hold4",
    "mono_reach_hold_by_k",
    "mono_sr_maps",
    "bars_by_k",
    "ci_ddi_delta0",
}


def teardown_module():
    shutil.rmtree(TMP, ignore_errors=True)
STUDY = tomllib.loads(Path("docs/study_numbers.toml").read_text())
SWEEP_KS = (0.0, 0.05, 0.1, 0.2)  # the reduced sweep's noise levels (configs/sweeps/reduced.toml)
SYNTHETIC_CAP = 1000  # synthetic "done" runs have 21 validations, every 50 updates: last update 1000


def run(cmd):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


def report(results, out, *extra):
    """The reproduction page of ``results`` rendered by ``analysis reproduction-report`` into ``out``."""
    code, _, err = run([ANALYSIS, "reproduction-report", results, "--out", out, *extra])
    assert code == 0, f"analysis reproduction-report exited {code}: {err[-2000:]}"
    return out.read_text(encoding="utf-8")


def read(path):
    return pq.read_table(str(path), use_threads=False).to_pandas(use_threads=False)


# ---- inputs ------------------------------------------------------------------------------------
A, B, BC = TMP / "a", TMP / "b", TMP / "b_capped"
CAP_LOWER = 500  # B's companion: the same runs cut at this many updates
synthetic_results.write_synthetic(A, seed=0)
DEFAULT_KS = synthetic_results.NOISE_KS
synthetic_results.NOISE_KS = SWEEP_KS  # the generator reads its grid at call time
synthetic_results.write_synthetic(B, seed=1)
synthetic_results.write_capped_companion(B, BC, CAP_LOWER, seed=3)
synthetic_results.NOISE_KS = DEFAULT_KS  # the module is shared with the other test files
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
# The further claims, numbered after the five orderings, from the study file's lists.
for metric in STUDY["table1"]["metrics"]:
    TITLES[len(TITLES) + 1] = f"Table 1, {metric}: Bi w/ CC, d>0 is best, with asterisks where significant"
TITLES[len(TITLES) + 1] = "Contribution 2: Bi w/ CC, d>0 beats Bi w/ CC, d=0 on every row of Table 1"
for condition in STUDY["ood"]["conditions"]:
    TITLES[len(TITLES) + 1] = f"Out of distribution, {condition}: Bi w/ CC, d>0 is best"
VERDICT = r"(reproduced|not reproduced|inconclusive)"


# ---- the reports -------------------------------------------------------------------------------
TEXTS = {"A": text_a, "B": text_b}


@pytest.mark.parametrize("label", ["A", "B"])
def test_every_claim_has_a_heading_a_summary_row_and_a_criterion(label):
    """Every ordering and claim has a heading with a verdict, a summary row and a criterion."""
    text = TEXTS[label]
    for n, title in TITLES.items():
        assert re.search(rf"^### \({n}\) {re.escape(title)}: {VERDICT}$", text, re.M), f"no heading ({n})"
        assert re.search(rf"^\| \({n}\) \| {re.escape(title)} \| \*\*{VERDICT}\*\* \|", text, re.M), (
            f"no summary row ({n})"
        )
    assert text.count("Criterion. ") == len(TITLES)


@pytest.mark.parametrize("label", ["A", "B"])
def test_no_nan_and_no_inf(label):
    """No "nan" (any case) and no "inf" in the page."""
    text = TEXTS[label]
    assert "nan" not in text.lower(), text[max(0, text.lower().find("nan") - 80) :][:160]
    assert not re.search(r"\binf\b", text, re.I)


def test_rerun_gives_identical_bytes_a_bare_b_with_run_list_sweep_fil():
    """rerun gives identical bytes (A bare, B with run list, sweep file, figures, ledger and --capped)"""
    first_a, first_b = REPORT_A.read_bytes(), REPORT_B.read_bytes()
    report(A, REPORT_A)
    report(B, REPORT_B, *OPTIONS_B)
    assert REPORT_A.read_bytes() == first_a and REPORT_B.read_bytes() == first_b


def test_a_orderings_2_and_3_inconclusive_for_want_of_k_0_and_k_0_2_1():
    """A: orderings 2 and 3 inconclusive for want of k = 0 and k = 0.2; 1, 4, 5 decided from the tables"""
    assert re.search(r"^### \(2\) .*: inconclusive$", text_a, re.M)
    assert re.search(r"^### \(3\) .*: inconclusive$", text_a, re.M)
    assert "(a noise level has no runs)" in text_a
    assert "No run list was given" in text_a


def test_b_every_noise_level_present_so_no_part_lacks_data_figures_li():
    """B: every noise level present, so no part lacks data; figures linked and every relative link resolves"""
    assert "a noise level has no runs" not in text_b
    assert "Not generated yet" not in text_b
    links = re.findall(r"\]\(([^)]+)\)", text_b)
    pngs = {Path(x).stem for x in links if x.endswith(".png")}
    assert pngs == FIGURES, pngs
    for link in links:
        assert (REPORT_B.parent / link).exists(), f"broken link {link}"


def setting_means(metrics, metric):
    """Independently of the tables: per study column, ``metric`` on the (id, none) rows averaged
    within each matched setting (λ, k, seed), d>0 over δ ∈ {5, 10, 20}."""
    rows = metrics[(metrics["condition"] == "id") & (metrics["lesion"] == "none")]
    columns = {
        "Bi w/ CC, d>0": rows[(rows["model"] == "bilateral_cc") & rows["delay_steps"].isin([5, 10, 20])],
        "Bi w/ CC, d=0": rows[(rows["model"] == "bilateral_cc") & (rows["delay_steps"] == 0)],
        "Bi w/o CC": rows[rows["model"] == "bilateral"],
        "Monolithic": rows[rows["model"] == "monolithic"],
    }
    return {
        label: sel.groupby(["energy_lambda", "noise_k", "seed"])[metric].mean() for label, sel in columns.items()
    }


def test_b_headline_sr_per_column_equals_an_independent_pandas_comput():
    """B: headline SR per column equals an independent pandas computation from metrics.parquet"""
    for label, per_setting in setting_means(metrics_b, "success_rate").items():
        cell = f"{per_setting.mean() * 100:.2f} % ± {per_setting.std(ddof=1) * 100:.2f}"
        study = next(e for e in STUDY["success_rate"] if e["column"] == label)
        typed = f"{study['mean_percent']:.2f} % ± {study['sd_percent']:.2f}"
        assert re.search(
            rf"^\| {re.escape(label)} \| {re.escape(typed)} \| {re.escape(cell)} \|", text_b, re.M
        ), (
            label,
            cell,
        )


def test_b_status_counts_the_two_missing_runs_the_cap_from_the_sweep():
    """B: status counts, the two missing runs, the cap from the sweep file, core-hours from the curves"""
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


def test_b_mean_validation_sr_over_the_third_and_the_last_quarter_of():
    """B: mean validation SR over the third and the last quarter of the updates, per variant and for the capped runs"""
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


def test_a_run_with_curves_but_no_results_is_reported_apart_as_unfini():
    """a run with curves but no results is reported apart as unfinished, with its core-hours"""
    c = TMP / "c"
    c.mkdir()
    for name in ("metrics", *TABLE_FILES):
        (c / f"{name}.parquet").write_bytes((B / f"{name}.parquet").read_bytes())
    curves = read(B / "curves.parquet")
    extra = curves[curves["run_id"] == curves["run_id"].iloc[0]].copy()
    extra["run_id"] = "monolithic-unfinished-000000000000"
    extra["wall_seconds"] = [900.0 * (i + 1) for i in range(len(extra))]  # last: 900 s × rows
    # Written in curves.parquet's own schema (the Rust reader checks it, nullability included).
    schema = pq.read_schema(str(B / "curves.parquet"))
    both = pa.Table.from_pandas(pd.concat([curves, extra]), schema=schema, preserve_index=False)
    pq.write_table(both, str(c / "curves.parquet"))
    text = report(c, DOCS / "c.md")
    hours = 900.0 * len(extra) / 3600
    assert f"1 run(s) with curves but no results (unfinished), {hours:.2f} core-hours so far" in text, hours
    # the finished runs' total is unchanged
    total = curves.groupby("run_id")["wall_seconds"].max().sum() / 3600
    assert f"**{total:.2f} core-hours**" in text


def test_a_sweep_that_has_finished_only_monolithic_runs_as_the_reduce():
    """a sweep that has finished only monolithic runs (as the reduced sweep early on): a report, bilateral columns n/a"""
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


def test_trained_by_b_s_runs_per_build_table_ledger_order_and_the_led():
    """--trained-by: B's runs per build (table, ledger order) and the ledger in its regenerate command; one build → one sentence; a run missing from the ledger is named; a bad line or a run listed twice is refused"""
    n_mono = int((runs_b["model"] == "monolithic").sum())
    assert f"| `{BUILDS[0]}` | {n_mono} | Monolithic: {n_mono} |" in text_b
    assert re.search(rf"^\| `{BUILDS[1]}` \| {len(runs_b) - n_mono} \| Bi w/ CC", text_b, re.M)
    assert "2 builds trained these runs" in text_b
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
            [ANALYSIS, "reproduction-report", B, "--out", TMP / "x.md", "--trained-by", one]
        )
        assert code == 1 and ("run_id<TAB>commit" in err or "listed twice" in err), err


def test_b_the_study_s_ci_ddi_numbers_appear_as_typed_in_docs_study_n():
    """B: the study's CI/DDI numbers appear as typed in docs/study_numbers.toml"""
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


def test_cli_errors_no_tables_exits_naming_analysis_table_an_unknown():
    """CLI errors: no tables → exit 1 naming `analysis table`; an unknown study column → exit 1"""
    bare = TMP / "bare"
    synthetic_results.write_synthetic(bare, seed=2)
    code, _, err = run([ANALYSIS, "reproduction-report", bare, "--out", TMP / "x.md"])
    assert code == 1 and "analysis -- table" in err, err
    wrong = TMP / "study.toml"
    wrong.write_text(Path("docs/study_numbers.toml").read_text().replace('"Bi w/o CC"', '"Bi without"'))
    code, _, err = run(
        [ANALYSIS, "reproduction-report", B, "--out", TMP / "x.md", "--study", wrong]
    )
    assert code == 1 and "unknown column" in err, err


def test_verdicts_parquet_one_row_per_claim_as_the_page_says():
    """`analysis verdicts`: one row per ordering and claim, in number order, each verdict and its parts as
    the page's heading and summary row say; a rerun gives identical bytes."""
    code, _, err = run([ANALYSIS, "verdicts", B, "--label", "b"])
    assert code == 0, err
    first = (B / "verdicts.parquet").read_bytes()
    code, _, err = run([ANALYSIS, "verdicts", B, "--label", "b"])
    assert code == 0 and (B / "verdicts.parquet").read_bytes() == first, err
    rows = read(B / "verdicts.parquet")
    assert rows["number"].tolist() == sorted(TITLES) and set(rows["results"]) == {"b"}
    for number, title, verdict, parts in zip(rows["number"], rows["title"], rows["verdict"], rows["parts"], strict=True):
        assert title == TITLES[number], (number, title)
        assert re.search(rf"^### \({number}\) {re.escape(title)}: {re.escape(verdict)}$", text_b, re.M), number
        assert re.search(
            rf"^\| \({number}\) \| {re.escape(title)} \| \*\*{re.escape(verdict)}\*\* \| {re.escape(parts)} \|$",
            text_b,
            re.M,
        )
    code, _, err = run([ANALYSIS, "verdicts", A])
    assert code == 0, err
    verdicts_a = dict(zip(read(A / "verdicts.parquet")["number"], read(A / "verdicts.parquet")["verdict"], strict=True))
    assert verdicts_a[2] == verdicts_a[3] == "inconclusive", verdicts_a


# ---- the new tables, energy and λ, the cap, the further claims ----------------------------------
RUST_VARIANT = {("bilateral_cc", d): f"Bi w/ CC, d={d}" for d in (0, 5, 10, 20)}
RUST_VARIANT |= {("bilateral", None): "Bi w/o CC", ("monolithic", None): "Monolithic"}


def headline(frame, condition="id"):
    rows = frame[(frame["condition"] == condition) & (frame["lesion"] == "none")].copy()
    rows["variant"] = [
        RUST_VARIANT[(m, None if pd.isna(d) else int(d))] for m, d in zip(rows["model"], rows["delay_steps"])
    ]
    return rows


def test_a_and_b_analysis_table_wrote_table_reach16_table_hold2_and_t():
    """A and B: `analysis table` wrote table_reach16, table_hold2 and table_lambda (.md and .parquet)"""
    for d in (A, B):
        for name in ("table_reach16", "table_hold2", "table_lambda"):
            for ext in ("md", "parquet"):
                assert (d / f"{name}.{ext}").is_file(), d / f"{name}.{ext}"


def test_b_table_lambda_s_runs_means_and_mean_paired_differences_1e_3():
    """B: table_lambda's runs, means and mean paired differences (λ = 1e-3 − λ = 0, same variant, k and seed), per variant and pooled, equal pandas'"""
    table = read(B / "table_lambda.parquet")
    rows = headline(metrics_b)
    pooled = table["variant"] == "pooled"
    assert set(table[~pooled]["comparisons"]) == {6}, set(table["comparisons"])
    assert set(table[pooled]["comparisons"]) == {1}, "one λ tested: the pooled test is not corrected"
    tested = table[table["p_value"].notna()]
    assert (tested["p_adjusted"] == (tested["p_value"] * tested["comparisons"]).clip(upper=1.0)).all()
    for metric in ("success_rate", "energy"):
        for variant, sel in [*rows.groupby("variant"), ("pooled", rows)]:
            lo = sel[sel["energy_lambda"] == 0.0].set_index(["variant", "noise_k", "seed"])[metric]
            hi = sel[sel["energy_lambda"] == 1e-3].set_index(["variant", "noise_k", "seed"])[metric]
            pairs = (hi - lo).dropna()
            t = table[(table["metric"] == metric) & (table["variant"] == variant)].set_index("energy_lambda")
            assert int(t.at[0.0, "n"]) == len(lo) and math.isclose(t.at[0.0, "mean"], lo.mean(), rel_tol=1e-9)
            assert math.isclose(t.at[1e-3, "mean"], hi.mean(), rel_tol=1e-9), (metric, variant)
            assert int(t.at[1e-3, "n_paired"]) == len(pairs)
            assert math.isclose(t.at[1e-3, "mean_difference"], pairs.mean(), rel_tol=1e-9, abs_tol=1e-15)
            assert pd.isna(t.at[0.0, "p_value"]) and 0 < t.at[1e-3, "p_value"] <= 1


def test_b_table_reach16_and_table_hold2_hold_the_sr_means_of_the_con():
    """B: table_reach16 and table_hold2 hold the SR means of the (condition, none) rows, table1 those of id"""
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


def test_b_the_energy_range_over_runs_and_across_table1_s_means_the_s():
    """B: the energy range over runs and across table1's means, the study's range as typed, and the λ rows as in table_lambda"""
    energy = headline(metrics_b)["energy"]
    means = [e["mean"] for e in STUDY["table1"]["energy"]]
    lo, hi = min(means), max(means)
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
        assert "pooled" in rows, f"the {metric} table has a pooled row"
    tested = table[(table["metric"] == "energy") & table["p_adjusted"].notna()]
    per_variant, pooled = tested[tested["variant"] != "pooled"], tested[tested["variant"] == "pooled"]
    assert (
        f"Significant after correction: per variant (×6), {int(per_variant['significant'].sum())} of 6 energy differences"
        in text_b
    )
    assert f"pooled (×1), {int(pooled['significant'].sum())} of 1 energy differences" in text_b
    n = int(per_variant["n_paired"].max())
    assert f"With at most {n} pairs per variant the smallest possible two-sided p is 2/2^{n} = {2 / 2**n:.3g}" in text_b


def test_b_the_loss_s_energy_term_per_lambda_is_lambda_e_over_12_and_its_share_of_the_best_val_loss():
    """B: per λ > 0, λ·E/12 over the (id, none) rows and its ratio to each run's lowest validation loss, min–max, as pandas computes them"""
    rows = headline(metrics_b)
    curves = read(B / "curves.parquet")
    best_loss = curves.dropna(subset=["val_loss"]).groupby("run_id")["val_loss"].min()
    parts = []
    for lam in sorted(x for x in rows["energy_lambda"].unique() if x > 0):
        sel = rows[(rows["energy_lambda"] == lam) & rows["energy"].notna()]
        term = lam * sel["energy"] / 12
        share = (term / sel["run_id"].map(best_loss)).dropna()
        parts.append(
            f"at λ = {format_number(lam)}: {term.min():.3g}–{term.max():.3g} ({share.min():.3g}–{share.max():.3g} of the loss)"
        )
    assert parts, "B has runs at a λ above 0"
    assert f"of that run's lowest validation loss: {'; '.join(parts)}." in text_b


def variant_of(model, delay):
    """The page's per-variant label of a run."""
    if model == "bilateral_cc":
        return f"Bi w/ CC, δ={delay} ({delay * 10} ms)"
    return "Bi w/o CC" if model == "bilateral" else "Monolithic"


def cap_expectation(converged_metrics, converged_curves, capped_metrics, capped_curves):
    """Independently: per variant label, (pairs, SR capped, SR here, mean diff, higher, updates capped, here, early)."""
    keys = ["model", "delay_steps", "energy_lambda", "noise_k", "seed"]

    def side(metrics, curves):
        rows = headline(metrics)[keys + ["run_id", "status", "success_rate"]].copy()
        rows["delay_steps"] = rows["delay_steps"].fillna(-1)
        rows["updates"] = rows["run_id"].map(curves.groupby("run_id")["update"].max())
        return rows

    pairs = side(capped_metrics, capped_curves).merge(side(converged_metrics, converged_curves), on=keys)
    pairs["label"] = [variant_of(m, None if d == -1 else int(d)) for m, d in zip(pairs["model"], pairs["delay_steps"])]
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


def test_b_with_capped_what_the_cap_changed_pairs_every_run_per_varia():
    """B with --capped: 'What the cap changed' pairs every run; per-variant SR, differences and updates equal pandas'"""
    assert "## What the cap changed" in text_b and "## What the cap changed" not in text_a
    capped = read(BC / "metrics.parquet")
    assert not set(capped["run_id"]) & set(metrics_b["run_id"]), "run ids must differ across caps"
    rows, n = cap_expectation(metrics_b, read(B / "curves.parquet"), capped, read(BC / "curves.parquet"))
    assert n == metrics_b["run_id"].nunique()
    for label, row in rows.items():
        assert row in text_b, row
    assert f"Every one of the {n} runs at the lower cap has a counterpart here" in text_b


def test_a_partial_converged_set_seed_0_only_as_a_sweep_still_running():
    """a partial converged set (seed 0 only, as a sweep still running): pairs what exists and says how many"""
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


def test_capped_errors_a_directory_without_metrics_parquet_exits_two():
    """--capped errors: a directory without metrics.parquet → exit 1; two runs with one (model, δ, λ, k, seed) → exit 1"""
    empty = TMP / "empty_capped"
    empty.mkdir()
    code, _, err = run([ANALYSIS, "reproduction-report", B, "--out", TMP / "x.md", "--capped", empty])
    assert code == 1 and "metrics.parquet" in err, err
    dup = TMP / "dup_capped"
    dup.mkdir()
    rows = pq.read_table(str(BC / "metrics.parquet"), use_threads=False)
    first = rows.slice(0, 1).to_pylist()[0]
    extra = [{**r, "run_id": "twin"} for r in rows.to_pylist() if r["run_id"] == first["run_id"]]
    pq.write_table(pa.concat_tables([rows, pa.Table.from_pylist(extra, schema=rows.schema)]), str(dup / "metrics.parquet"))
    code, _, err = run([ANALYSIS, "reproduction-report", B, "--out", TMP / "x.md", "--capped", dup])
    assert code == 1 and "share" in err, err


# ---- a part of the runs beside them ("What the grid changed") -----------------------------------
def part_of(src, out, keep):
    """``src``'s metrics and curves rows that ``keep`` (a pyarrow mask of a table) selects, into ``out``,
    with its tables."""
    out.mkdir()
    for name in ("metrics", "curves"):
        rows = pq.read_table(str(src / f"{name}.parquet"), use_threads=False)
        pq.write_table(rows.filter(keep(rows)), str(out / f"{name}.parquet"))
    code, _, err = run([ANALYSIS, "table", out])
    assert code == 0, err


def test_subset_what_the_grid_changed_sets_each_verdict_beside_its_part():
    """--subset: every claim's verdict and parts on the part (B at λ = 0) beside those on B, as `analysis
    verdicts` judges each set; the changed count; table1's SR and energy per column of both"""
    part = TMP / "part_lambda0"
    part_of(B, part, lambda t: pc.equal(t["energy_lambda"], 0.0))
    text = report(B, DOCS / "grid.md", *OPTIONS_B, "--subset", part)
    assert "## What the grid changed" in text and "## What the grid changed" not in text_b
    verdicts = {}
    for d, label in ((part, "p"), (B, "b")):
        code, _, err = run([ANALYSIS, "verdicts", d, "--label", label])
        assert code == 0, err
        verdicts[label] = read(d / "verdicts.parquet").set_index("number")
    p, b = verdicts["p"], verdicts["b"]
    assert sorted(p.index) == sorted(b.index) == sorted(TITLES)
    changed = 0
    for number in sorted(TITLES):
        moved = p.at[number, "verdict"] != b.at[number, "verdict"]
        changed += moved
        row = (
            f"| ({number}) | {TITLES[number]} | {p.at[number, 'verdict']} ({p.at[number, 'parts']}) | "
            f"**{b.at[number, 'verdict']}** ({b.at[number, 'parts']}) | {'**yes**' if moved else 'no'} |"
        )
        assert row in text, row
    assert f"The verdict changes for {changed} of {len(TITLES)} claims." in text
    # Table 1's SR and energy per column, computed from each set's metrics by pandas.
    metrics_part = read(part / "metrics.parquet")
    sr = [setting_means(m, "success_rate") for m in (metrics_part, metrics_b)]
    energy = [setting_means(m, "energy") for m in (metrics_part, metrics_b)]
    n_part, n_b = len(sr[0]["Bi w/ CC, d>0"]), len(sr[1]["Bi w/ CC, d>0"])
    assert 0 < n_part < n_b
    runs_part = metrics_part["run_id"].nunique()
    assert f"{runs_part} of these runs, λ ∈ {{0}} ({n_part} matched settings per column)" in text
    for column in sr[0]:
        row = (
            f"| {column} | {sr[0][column].mean() * 100:.2f} % | {sr[1][column].mean() * 100:.2f} % | "
            f"{energy[0][column].mean():.3g} | {energy[1][column].mean():.3g} |"
        )
        assert row in text, row


def test_subset_errors_a_set_that_is_not_a_part_of_the_runs():
    """--subset: a set with a run the page's results lack (one of B's runs renamed) → exit 1, naming it"""
    foreign = TMP / "foreign_part"
    foreign.mkdir()
    for name in ("metrics", "curves"):
        rows = pq.read_table(str(B / f"{name}.parquet"), use_threads=False)
        ids = [("foreign-run" if r == run_ids_b[0] else r) for r in rows["run_id"].to_pylist()]
        i = rows.schema.get_field_index("run_id")
        rows = rows.set_column(i, rows.schema.field(i), pa.array(ids, rows["run_id"].type))
        pq.write_table(rows, str(foreign / f"{name}.parquet"))
    code, _, err = run([ANALYSIS, "table", foreign])
    assert code == 0, err
    code, _, err = run([ANALYSIS, "reproduction-report", B, "--out", TMP / "x.md", "--subset", foreign])
    assert code == 1 and "not a part of" in err and "foreign-run" in err, err


def test_the_committed_pages_name_the_runs_the_sensitivity_page_measured():
    """docs/reproduction.md and docs/sensitivity.md name one set as the sensitivity page's default
    runs, and it is: every paired counterpart and every run with evaluation draws is a landed run of
    that set, and the set is a part of the reproduction page's results."""
    reproduction = Path("docs/reproduction.md").read_text(encoding="utf-8")
    sensitivity = Path("docs/sensitivity.md").read_text(encoding="utf-8")
    named = re.search(r"How far the verdicts of \[`\.\./([^`]+)`\]", reproduction)
    assert named, "the reproduction page does not name the sensitivity page's runs"
    measured = named.group(1)
    assert f"are those of `{measured}`" in sensitivity
    results = re.search(r"from the Parquet files in \[`\.\./([^`]+)`\]", reproduction).group(1)
    assert results != measured
    landed = {p.name for p in (Path(measured) / "runs").iterdir() if p.is_dir()}
    sens = read("results/sensitivity/sensitivity_runs.parquet")
    counterparts = set(sens.loc[sens["counterpart_found"], "counterpart_run_id"])
    assert counterparts and counterparts <= landed, sorted(counterparts - landed)[:3]
    drawn = set(read(f"{measured}/evaluation_draws.parquet")["run_id"])
    assert drawn <= landed
    assert set(read(f"{measured}/metrics.parquet")["run_id"]) <= set(read(f"{results}/metrics.parquet")["run_id"])
