import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

ROOT = Path(__file__).resolve().parents[2]
os.chdir(ROOT)
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "scripts/lib"))
import figures  # noqa: E402
import schemas  # noqa: E402
import synthetic_results  # noqa: E402

TMP = Path(tempfile.mkdtemp(prefix="test_figures-"))


def teardown_module():
    shutil.rmtree(TMP, ignore_errors=True)
PYTHON = sys.executable
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SVG_ROOT = "{http://www.w3.org/2000/svg}svg"


def run_figures(results_dir, out_dir):
    proc = subprocess.run([PYTHON, "scripts/figures.py", "--results", str(results_dir), "--out", str(out_dir)],
                          capture_output=True, text=True)
    return proc.returncode, [Path(line) for line in proc.stdout.splitlines() if line.strip()], proc.stderr


def validate_image(path):
    """Raise unless ``path`` is a non-empty valid PNG or SVG."""
    data = path.read_bytes()
    assert data, f"{path} is empty"
    if path.suffix == ".png":
        assert data.startswith(PNG_SIGNATURE), f"{path} lacks the PNG signature"
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            image.load()
            assert image.width > 100 and image.height > 100, f"{path} is {image.size}"
    elif path.suffix == ".svg":
        root = ET.fromstring(data)
        assert root.tag == SVG_ROOT, f"{path}: root element {root.tag}"
        assert len(list(root.iter())) > 50, f"{path} has almost no elements"
    else:
        raise AssertionError(f"unexpected file {path}")


def check_output(results_dir, out_dir, expected_names):
    code, written, stderr = run_figures(results_dir, out_dir)
    assert code == 0, f"figures.py exited {code}: {stderr[-2000:]}"
    promised = figures.manifest(results_dir, out_dir)
    assert written == promised, f"written {len(written)} != promised {len(promised)}"
    names = sorted({p.stem for p in promised})
    assert names == sorted(expected_names), f"promised {names}, expected {sorted(expected_names)}"
    for path in promised:
        validate_image(path)
    on_disk = sorted(out_dir.iterdir())
    assert on_disk == sorted(promised), f"extra files: {set(on_disk) - set(promised)}"
    return stderr


ALL_NAMES = [spec.name for spec in figures.catalogue()]
FULL = TMP / "synthetic"
synthetic_results.write_synthetic(FULL, seed=0)


def test_catalogue_24_figures_the_14_of_docs_protocol_md_and_10_per_delta():
    """catalogue: 24 figures, the 14 of docs/protocol.md §6 plus 10 per-delta variants"""
    required = {"task_layout", "hand_paths", "sr_box", "sr_heatmap_id", "sr_heatmap_hold1.5", "sr_heatmap_hold4",
                "bars_by_k", "bars_by_lambda", "ood_bars", "mono_reach_hold_by_k", "mono_energy_vs_hold_variance",
                "mono_sr_maps", "ci_ddi_delta0", "learning_curves"}
    per_delta = {"hand_paths", "sr_box", "sr_heatmap_id", "sr_heatmap_hold1.5", "sr_heatmap_hold4", "bars_by_k",
                 "bars_by_lambda", "ood_bars", "learning_curves"}
    expected = required | {f"{n}_per_delta" for n in per_delta} | {"ci_ddi_per_delta"}
    assert set(ALL_NAMES) == expected, set(ALL_NAMES) ^ expected
    assert len(ALL_NAMES) == len(set(ALL_NAMES)) == 24


def test_synthetic_set_deterministic_for_a_seed_different_for_another():
    """synthetic set: deterministic for a seed, different for another"""
    again, other = TMP / "again", TMP / "other"
    synthetic_results.write_synthetic(again, seed=0)
    synthetic_results.write_synthetic(other, seed=1)
    for name in ("metrics", "curves", "trajectories"):
        a = pq.read_table(str(FULL / f"{name}.parquet"), use_threads=False)
        assert a.equals(pq.read_table(str(again / f"{name}.parquet"), use_threads=False)), f"{name} differs between two runs"
    metrics = [pq.read_table(str(d / "metrics.parquet"), use_threads=False) for d in (FULL, other)]
    assert not metrics[0].equals(metrics[1])


def test_synthetic_set_the_schemas_and_the_protocol_s_null_rules():
    """synthetic set: the schemas and the protocol's null rules"""
    m = figures.read_parquet(FULL / "metrics.parquet")
    c = figures.read_parquet(FULL / "curves.parquet")
    t = figures.read_parquet(FULL / "trajectories.parquet")
    assert list(m.columns) == figures.METRICS_COLUMNS
    assert list(c.columns) == figures.CURVES_COLUMNS
    assert list(t.columns) == figures.TRAJECTORIES_COLUMNS
    for name in ("metrics", "curves", "trajectories"):  # types and nullability as the Rust writer's
        written = pq.read_schema(FULL / f"{name}.parquet").remove_metadata()
        assert written.equals(schemas.arrow_schema(name)), (name, written)
    # 3 seeds x 2 lambda x 2 k = 12 settings; monolithic 5 conditions x 1 lesion, 5 bilateral variants x 15.
    assert len(m) == 12 * 5 + 5 * 12 * 15 == 960, len(m)
    assert m["run_id"].nunique() == 72
    assert (m["delay_steps"].isna() == (m["model"] != "bilateral_cc")).all()
    assert set(m.loc[m["model"] == "monolithic", "lesion"]) == {"none"}
    assert set(m["condition"]) == {"id", "reach16", "hold1.5", "hold2", "hold4"}
    on_ci_row = (m["condition"] == "id") & (m["lesion"] == "none") & (m["model"] != "monolithic")
    assert (m["ci"].notna() == on_ci_row).all() and (m["ddi"].notna() == on_ci_row).all()
    # SR = 1/2 (p_reach^L p_hold^R + p_reach^R p_hold^L), docs/protocol.md §5, recomputed on every
    # row.
    sr = 0.5 * (m.p_reach_left * m.p_hold_right + m.p_reach_right * m.p_hold_left)
    assert (sr - m.success_rate).abs().max() < 1e-12
    # reach16 rows take their hold rates from id; hold rows their reach rates from id.
    key = ["run_id", "lesion"]
    ident = m[m.condition == "id"].set_index(key)
    r16 = m[m.condition == "reach16"].set_index(key).loc[ident.index]
    h4 = m[m.condition == "hold4"].set_index(key).loc[ident.index]
    assert (r16.p_hold_left == ident.p_hold_left).all() and (h4.p_reach_right == ident.p_reach_right).all()
    assert set(m.drop_duplicates("run_id").status) == {"done", "early_stopped", "diverged"}
    # trajectories: step 0 is the start posture; right hand at (0.1830, 0.4540) m
    # (docs/protocol.md §1.5)
    start = t[(t.step == 0) & (t.hand == "right")]
    assert (start.hand_x_m - 0.1830).abs().max() < 5e-5 and (start.hand_y_m - 0.4540).abs().max() < 5e-5
    reach = t[(t.task == "reach") & (t.step == 0) & (t.hand == "left") & t.left_active]
    distance = ((reach.target_x_m - reach.hand_x_m) ** 2 + (reach.target_y_m - reach.hand_y_m) ** 2) ** 0.5
    assert (distance - 0.08).abs().max() < 1e-12 and set(reach.target_index) == set(range(8))
    assert t.loc[t.task == "hold", "target_index"].isna().all()
    # arm segment lengths stay L1 = 0.309 m and L2 = 0.333 m on every row
    upper = ((t.elbow_x_m - t.shoulder_x_m) ** 2 + (t.elbow_y_m - t.shoulder_y_m) ** 2) ** 0.5
    fore = ((t.hand_x_m - t.elbow_x_m) ** 2 + (t.hand_y_m - t.elbow_y_m) ** 2) ** 0.5
    assert (upper - 0.309).abs().max() < 1e-9 and (fore - 0.333).abs().max() < 1e-9


def test_aggregation_d_0_average_partial_flag_condition_lesion_filter():
    """aggregation: d>0 average, partial flag, condition/lesion filter, cell means, sd (hand-computed)"""
    def row(model, delay, lam, k, seed, sr, condition="id", lesion="none"):
        return {"run_id": f"{model}{delay}-{lam}-{k}-{seed}", "model": model, "delay_steps": delay,
                "energy_lambda": lam, "noise_k": k, "seed": seed, "condition": condition, "lesion": lesion,
                "status": "done", "success_rate": sr}
    m = pd.DataFrame([
        row("bilateral_cc", 5, 0.0, 0.1, 0, 0.5), row("bilateral_cc", 10, 0.0, 0.1, 0, 0.7),  # no d=20
        row("bilateral_cc", 0, 0.0, 0.1, 0, 0.2),
        row("bilateral_cc", 5, 0.0, 0.1, 1, 0.9), row("bilateral_cc", 10, 0.0, 0.1, 1, 0.8),
        row("bilateral_cc", 20, 0.0, 0.1, 1, 1.0),
        row("bilateral_cc", 5, 0.0, 0.1, 0, 0.0, condition="hold4"),
        row("bilateral_cc", 5, 0.0, 0.1, 0, 0.1, lesion="left"),
        row("bilateral_cc", 5, 1e-3, 0.1, 0, None), row("bilateral_cc", 10, 1e-3, 0.1, 0, 0.4),
        row("monolithic", None, 0.0, 0.1, 0, 0.3),
    ])
    v = figures.column_values(m, figures.CC_DPOS)
    got = {(r.energy_lambda, r.seed): (round(r.success_rate, 12), r.n_delta, bool(r.partial)) for r in v.itertuples()}
    assert got == {(0.0, 0): (0.6, 2, True), (0.0, 1): (0.9, 3, False), (1e-3, 0): (0.4, 2, True)}, got
    d0 = figures.column_values(m, figures.CC_D0)
    assert d0.success_rate.tolist() == [0.2] and not d0.partial.any()
    assert figures.column_values(m, figures.CC_DPOS, "hold4").success_rate.tolist() == [0.0]
    assert figures.column_values(m, figures.CC_DPOS, lesion="left").success_rate.tolist() == [0.1]
    assert figures.column_values(m, figures.BILATERAL).empty
    cells = figures.cell_means(v)
    assert abs(cells.loc[0.0, 0.1] - 0.75) < 1e-12 and abs(cells.loc[1e-3, 0.1] - 0.4) < 1e-12
    mean, sd = figures.mean_sd(pd.Series([0.6, 0.9, None]))
    assert abs(mean - 0.75) < 1e-12 and abs(sd - 0.21213203435596426) < 1e-12
    assert [figures.format_number(x) for x in (0.0, 1e-4, 1e-3, 0.05, 0.1)] == ["0", "1e-4", "1e-3", "0.05", "0.1"]
    assert figures.status_counts(m, figures.MONOLITHIC) == {"done": 1}


def test_figures_py_on_the_complete_synthetic_set_all_48_promised_fil():
    """figures.py on the complete synthetic set: all 48 promised files written and valid, none skipped"""
    stderr = check_output(FULL, FULL / "figures", ALL_NAMES)
    assert "skipping" not in stderr, stderr


def test_figures_py_manifest_prints_exactly_the_promised_files():
    """figures.py --manifest prints exactly the promised files"""
    out = subprocess.run([PYTHON, "scripts/figures.py", "--results", str(FULL), "--manifest"],
                         capture_output=True, text=True, check=True).stdout.split()
    assert [Path(p) for p in out] == figures.manifest(FULL, FULL / "figures")


def test_figures_py_on_a_degraded_set_no_trajectories_no_monolithic_a():
    """figures.py on a degraded set (no trajectories, no monolithic, a partial cell): skips, no crash"""
    degraded = TMP / "degraded"
    degraded.mkdir()
    m = figures.read_parquet(FULL / "metrics.parquet")
    m = m[m.model != "monolithic"]
    m = m[~((m.delay_steps == 20) & (m.seed == 0) & (m.energy_lambda == 0.0) & (m.noise_k == 0.05))]
    m.to_parquet(degraded / "metrics.parquet")
    shutil.copy(FULL / "curves.parquet", degraded / "curves.parquet")
    skipped = {"task_layout", "hand_paths", "hand_paths_per_delta", "mono_reach_hold_by_k",
               "mono_energy_vs_hold_variance", "mono_sr_maps"}
    stderr = check_output(degraded, degraded / "figures", [n for n in ALL_NAMES if n not in skipped])
    for name in skipped:
        assert f"skipping {name}:" in stderr, f"no note for {name}"
    assert "no " + str(degraded / "trajectories.parquet") in stderr
    values = figures.column_values(figures.read_parquet(degraded / "metrics.parquet"), figures.CC_DPOS)
    assert int(values.partial.sum()) == 1


def test_trim_trajectories_py_keeps_only_the_figures_runs_same_picks():
    """trim_trajectories.py keeps only the figures' runs: same picks, same rows, same figures promised"""
    trimmed = TMP / "trimmed"
    shutil.copytree(FULL, trimmed, ignore=shutil.ignore_patterns("figures"))
    # the synthetic set's trajectories are all drawn: add two runs no figure picks (a later seed)
    table = pq.read_table(FULL / "trajectories.parquet")
    extras = [table]
    for n in range(2):
        extra = table.to_pandas()
        extra["run_id"] = extra["run_id"] + f"-extra{n}"
        extra["seed"] = extra["seed"] + 100 + n
        extras.append(pa.Table.from_pandas(extra, schema=table.schema, preserve_index=False))
    pq.write_table(pa.concat_tables(extras), trimmed / "trajectories.parquet")
    full = figures.read_parquet(trimmed / "trajectories.parquet")
    proc = subprocess.run([PYTHON, "scripts/trim_trajectories.py", "--results", str(trimmed)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    keep = figures.figure_trajectory_runs(full)
    assert proc.stdout.split() == keep
    assert 0 < len(keep) < full["run_id"].nunique(), (len(keep), full["run_id"].nunique())
    small = figures.read_parquet(trimmed / "trajectories.parquet")
    assert sorted(small["run_id"].unique()) == keep
    expected = full[full["run_id"].isin(keep)].reset_index(drop=True)
    pd.testing.assert_frame_equal(small.reset_index(drop=True), expected)
    assert pq.read_schema(trimmed / "trajectories.parquet").names == pq.read_schema(FULL / "trajectories.parquet").names
    for columns in (figures.STUDY_COLUMNS, figures.PER_DELTA_COLUMNS):
        picks = [(c.label, r) for c, r in figures.hand_path_runs(full, columns)]
        assert [(c.label, r) for c, r in figures.hand_path_runs(small, columns)] == picks
    pd.testing.assert_frame_equal(figures._start_rows(small).reset_index(drop=True),
                                  figures._start_rows(full).reset_index(drop=True))
    stderr = check_output(trimmed, trimmed / "figures", ALL_NAMES)
    assert "skipping" not in stderr, stderr
    missing = subprocess.run([PYTHON, "scripts/trim_trajectories.py", "--results", str(TMP / "nowhere")],
                             capture_output=True, text=True)
    assert missing.returncode == 2 and "trajectories.parquet" in missing.stderr, missing.stderr


def test_figures_py_on_metrics_lacking_a_column_exit_2_naming_the_col():
    """figures.py on metrics lacking a column: exit 2 naming the column"""
    broken = TMP / "broken"
    broken.mkdir()
    figures.read_parquet(FULL / "metrics.parquet").drop(columns=["success_rate"]).to_parquet(broken / "metrics.parquet")
    code, written, stderr = run_figures(broken, broken / "figures")
    assert code == 2 and "success_rate" in stderr and not written, (code, stderr)


def test_figures_py_on_a_missing_results_directory_and_on_one_without():
    """figures.py on a missing --results directory and on one without Parquet files: exit 2, nothing written"""
    code, written, stderr = run_figures(TMP / "no-such-dir", TMP / "no-such-dir-figures")
    assert code == 2 and "no such directory" in stderr and not written, (code, stderr)
    empty = TMP / "empty"
    empty.mkdir()
    code, written, stderr = run_figures(empty, empty / "figures")
    assert code == 2 and "metrics.parquet" in stderr and not written, (code, stderr)
    assert not (empty / "figures").exists() or not any((empty / "figures").iterdir())


def test_rate_axes_stay_on_0_1_when_every_sr_is_0_learning_curves_ene():
    """rate axes stay on [0, 1] when every SR is 0 (learning curves, energy/CCI/SR bars)"""
    import matplotlib.pyplot as plt

    results = figures.load_results(FULL)
    curves = results.curves.assign(val_success_rate=0.0)
    metrics = results.metrics.assign(success_rate=0.0)
    for fig, axis in (
        (figures.fig_learning_curves(curves), 0),
        (figures.fig_metric_bars(metrics), 2),
    ):
        assert fig.axes[axis].get_ylim() == (0.0, 1.05), fig.axes[axis].get_ylim()
        plt.close(fig)


def test_notebook_nbformat_4_json_no_outputs_its_code_cells_run_headl():
    """notebook: nbformat 4 JSON, no outputs, its code cells run headless on the synthetic set"""
    nb = json.loads(Path("notebooks/figures.ipynb").read_text())
    assert nb["nbformat"] == 4 and nb["nbformat_minor"] >= 4
    code_cells = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code_cells and all(c["outputs"] == [] and c["execution_count"] is None for c in code_cells)
    assert all(set(c) >= {"cell_type", "metadata", "source", "id"} for c in nb["cells"])
    os.environ["FIGURES_RESULTS"] = str(FULL)
    namespace = {"__name__": "__main__"}
    drawn = []
    for i, cell in enumerate(code_cells):
        source = "".join(cell["source"])
        with contextlib.redirect_stdout(io.StringIO()):  # the cells' printed tables are not the check's
            exec(compile(source, f"figures.ipynb cell {i}", "exec"), namespace)
        if i == 0:  # the setup cell defines draw(name): record every figure the notebook draws
            original = namespace["draw"]
            namespace["draw"] = lambda name, original=original: (drawn.append(name), original(name))[1]
    assert namespace["results"].metrics is not None
    assert set(drawn) == set(ALL_NAMES), set(ALL_NAMES) ^ set(drawn)
