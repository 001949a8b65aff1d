//! The `merge` and `table` commands on a small tree of synthetic per-run files.

use std::path::{Path, PathBuf};

use analysis::{
    load_metrics, merge, read_parquet, write_parquet, write_tables, CommandError, Condition,
    CurveRow, EvaluationDrawRow, MetricsRow, RunKey,
};
use controllers::{Lesion, ModelSpec};
use experiment::RunStatus;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("analysis-cmd-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// One (id, none) row and one (hold4, none) row per run; values vary with the seed so the tests
/// have something to rank.
fn run_rows(model: ModelSpec, seed: u64, status: RunStatus) -> Vec<MetricsRow> {
    let delay = model.delay_steps();
    let id = format!("{}-d{delay:?}-seed{seed}", model.name());
    let key = RunKey {
        run_id: id,
        model,
        energy_lambda: 1e-3,
        noise_k: 0.1,
        seed,
    };
    let base = MetricsRow {
        p_reach_left: Some(0.5),
        p_reach_right: Some(0.5),
        p_hold_left: Some(1.0),
        p_hold_right: Some(1.0),
        // Binary fractions, so every Monolithic difference is exactly −0.25 (six tied |d|).
        success_rate: Some(
            0.5 + seed as f64 / 64.0
                - if model == ModelSpec::Monolithic {
                    0.25
                } else {
                    0.0
                },
        ),
        endpoint_error_m: Some(0.01),
        energy: Some(0.1 * seed as f64),
        ci: (model != ModelSpec::Monolithic).then_some(0.01),
        ..MetricsRow::empty(key, Condition::Id, Lesion::None, status)
    };
    let hold4 = MetricsRow {
        condition: Condition::Hold4,
        ci: None,
        ..base.clone()
    };
    vec![base, hold4]
}

fn write_run(root: &Path, rows: &[MetricsRow]) -> String {
    let id = rows[0].key.run_id.clone();
    let dir = root.join("runs").join(&id);
    write_parquet(&dir.join("metrics.parquet"), rows).unwrap();
    let curve = CurveRow {
        key: rows[0].key.clone(),
        update: 0,
        train_reach_loss: None,
        train_hold_loss: None,
        val_reach_loss: Some(0.1),
        val_hold_loss: Some(0.1),
        val_loss: Some(0.2),
        val_success_rate: Some(0.0),
        energy: None,
        wall_seconds: 0.5,
    };
    write_parquet(&dir.join("curves.parquet"), &[curve]).unwrap();
    id
}

#[test]
fn merge_then_table_reproduces_bytes_and_counts_missing_and_diverged() {
    let root = tmp("merge");
    let mut ids = Vec::new();
    for seed in 0..6 {
        for model in [
            ModelSpec::BilateralCc { delay_steps: 0 },
            ModelSpec::BilateralCc { delay_steps: 5 },
            ModelSpec::Bilateral,
            ModelSpec::Monolithic,
        ] {
            let status = if seed == 2 && model == ModelSpec::Bilateral {
                RunStatus::Diverged
            } else {
                RunStatus::EarlyStopped
            };
            ids.push(write_run(&root, &run_rows(model, seed, status)));
        }
    }
    let mut expected = ids.clone();
    expected.push("not-run-yet".to_string());

    let out = root.join("merged");
    let report = merge(&[root.join("runs")], &out, Some(&expected), false).unwrap();
    assert_eq!(report.files, [24, 24, 0]);
    assert_eq!(report.rows, [48, 24, 0]);
    assert_eq!(report.runs, 24);
    assert_eq!(report.diverged, ["bilateral-dNone-seed2"]);
    assert_eq!(report.missing, Some(vec!["not-run-yet".to_string()]));
    assert!(report.without_curves.is_empty());
    // Merged rows are sorted by run id, each run's rows in file order.
    let merged: Vec<MetricsRow> = read_parquet(&out.join("metrics.parquet")).unwrap();
    assert!(merged
        .windows(2)
        .all(|w| w[0].key.run_id <= w[1].key.run_id));
    assert_eq!(
        read_parquet::<analysis::TrajectoryRow>(&out.join("trajectories.parquet")).unwrap(),
        []
    );

    // Merging again (outputs now under the source tree) gives the same bytes.
    let first = std::fs::read(out.join("metrics.parquet")).unwrap();
    merge(std::slice::from_ref(&root), &out, Some(&expected), false).unwrap();
    assert_eq!(std::fs::read(out.join("metrics.parquet")).unwrap(), first);

    // Tables from the merged file and from the per-run files are byte-identical.
    let (files, rows) = load_metrics(&out).unwrap();
    assert_eq!(files, [out.join("metrics.parquet")]);
    write_tables(&out, rows, Some(&expected)).unwrap();
    let (files, rows) = load_metrics(&root.join("runs")).unwrap();
    assert_eq!(files.len(), 24);
    let tables = write_tables(&root.join("runs"), rows, Some(&expected)).unwrap();
    for name in [
        "table1.md",
        "table1.parquet",
        "table_delta.md",
        "table_delta.parquet",
        "table_ci_ddi.md",
        "table_ci_ddi.parquet",
    ] {
        let a = std::fs::read(out.join(name)).unwrap();
        let b = std::fs::read(root.join("runs").join(name)).unwrap();
        assert_eq!(a, b, "{name}");
    }
    let md = std::fs::read_to_string(out.join("table1.md")).unwrap();
    assert!(md.contains("missing runs (of 25 the sweep expects): 1: not-run-yet"));
    assert!(md.contains(
        "diverged runs (evaluated with their best parameters, kept): 1: bilateral-dNone-seed2"
    ));
    // Monolithic is exactly 0.25 lower at all 6 settings: tied |d|, so the normal approximation:
    // R+ = 0, mean 6·7/4 = 10.5, σ² = 6·7·13/24 − (6³ − 6)/48 = 18.375, z = −10.5/√18.375 = −√6,
    // p = P(|Z| > √6) = 0.0143059 (normal table); ×3 = 0.0429 < 0.05: a star.
    let t1 = &tables[0];
    let mono = t1.cells[0][3].test.as_ref().unwrap();
    assert!(
        (mono.p_value.unwrap() - 0.014_305_9).abs() < 1e-7,
        "{:?}",
        mono.p_value
    );
    assert!(mono.significant);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_run_in_two_files_is_an_error() {
    let root = tmp("dup");
    let rows = run_rows(ModelSpec::Bilateral, 0, RunStatus::Done);
    write_parquet(&root.join("runs/a/metrics.parquet"), &rows).unwrap();
    write_parquet(&root.join("runs/b/metrics.parquet"), &rows).unwrap();
    let err = merge(&[root.join("runs")], &root.join("out"), None, false).unwrap_err();
    assert!(matches!(err, CommandError::DuplicateRun { .. }), "{err}");
    assert!(matches!(
        load_metrics(&root.join("empty-dir-missing")),
        Err(CommandError::Schema(_))
    ));
    std::fs::create_dir_all(root.join("empty")).unwrap();
    assert!(matches!(
        load_metrics(&root.join("empty")),
        Err(CommandError::NoMetrics(_))
    ));
    std::fs::remove_dir_all(&root).unwrap();
}

/// The bytes of the three merged files of `dir` (a missing one as empty).
fn merged_set(dir: &Path) -> Vec<Vec<u8>> {
    ["metrics.parquet", "curves.parquet", "trajectories.parquet"]
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap_or_default())
        .collect()
}

/// Entries of `dir` that a merge leaves only while it works (its staging folder, temporaries).
fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".merge.") || n.ends_with(".tmp"))
        .collect()
}

#[test]
fn a_failed_merge_leaves_the_previous_merged_set_untouched() {
    let root = tmp("half");
    for seed in 0..2 {
        write_run(
            &root,
            &run_rows(ModelSpec::Bilateral, seed, RunStatus::Done),
        );
    }
    let out = root.join("merged");
    merge(&[root.join("runs")], &out, None, false).unwrap();
    let before = merged_set(&out);
    assert!(before.iter().all(|b| !b.is_empty()));
    // A new run (its metrics would change the merged metrics), and a torn curves file in another
    // run: the merge fails on the second kind, after writing the new metrics.
    write_run(&root, &run_rows(ModelSpec::Monolithic, 7, RunStatus::Done));
    let torn = root.join("runs/bilateral-dNone-seed1/curves.parquet");
    std::fs::write(&torn, b"PAR1 torn").unwrap();
    let err = merge(&[root.join("runs")], &out, None, false).unwrap_err();
    assert!(err.to_string().contains("curves.parquet"), "{err}");
    assert_eq!(
        merged_set(&out),
        before,
        "a failed merge changed the merged set"
    );
    assert!(leftovers(&out).is_empty(), "{:?}", leftovers(&out));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn an_empty_source_is_refused_unless_asked_for_and_table_refuses_zero_runs() {
    let root = tmp("empty");
    write_run(&root, &run_rows(ModelSpec::Bilateral, 0, RunStatus::Done));
    let out = root.join("merged");
    merge(&[root.join("runs")], &out, None, false).unwrap();
    let before = merged_set(&out);
    std::fs::create_dir_all(root.join("nothing")).unwrap();
    let err = merge(&[root.join("nothing")], &out, None, false).unwrap_err();
    assert!(matches!(err, CommandError::EmptySource(_)), "{err}");
    assert!(err.to_string().contains("--allow-empty"), "{err}");
    assert_eq!(merged_set(&out), before);
    assert!(leftovers(&out).is_empty());

    // Asked for: three files without rows; then `table` refuses them.
    let report = merge(&[root.join("nothing")], &out, None, true).unwrap();
    assert_eq!(report.rows, [0, 0, 0]);
    let (_, rows) = load_metrics(&out).unwrap();
    assert!(rows.is_empty());
    let err = write_tables(&out, rows, None).unwrap_err();
    assert!(matches!(err, CommandError::NoRuns(_)), "{err}");
    assert!(!out.join("table1.md").exists());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_failed_parquet_write_leaves_no_temporary_file() {
    let root = tmp("leak");
    // The target is a directory: everything succeeds up to the rename, which fails.
    let target = root.join("metrics.parquet");
    std::fs::create_dir_all(&target).unwrap();
    let rows = run_rows(ModelSpec::Bilateral, 0, RunStatus::Done);
    assert!(write_parquet(&target, &rows).is_err());
    assert!(leftovers(&root).is_empty(), "{:?}", leftovers(&root));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn user_errors_print_the_chain_once_without_a_backtrace() {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_analysis"))
        .args(["table", "/nonexistent/results"])
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1));
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.starts_with("error: "), "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(err.contains("/nonexistent/results"), "{err}");
    assert!(!err.to_lowercase().contains("backtrace"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
}

/// `evaluation_draws.parquet` files under the source are merged into one, sorted by run id with
/// each run's rows in file order; without any, no merged file is written and a previous merge's
/// is removed; a run's draws in two files is an error.
#[test]
fn evaluation_draws_are_merged_when_present() {
    let root = tmp("draws");
    let mut ids = Vec::new();
    for seed in [3, 1, 2] {
        ids.push(write_run(
            &root,
            &run_rows(ModelSpec::Bilateral, seed, RunStatus::Done),
        ));
    }
    let out = root.join("merged");
    let draws = out.join("evaluation_draws.parquet");
    let report = merge(&[root.join("runs")], &out, None, false).unwrap();
    assert_eq!(report.evaluation_draws, None);
    assert!(!draws.exists());

    // Two of the three runs have draws 1..=2 (in draw order).
    let draw_rows = |id: &str| -> Vec<EvaluationDrawRow> {
        let rows = read_parquet::<MetricsRow>(&root.join("runs").join(id).join("metrics.parquet"))
            .unwrap();
        (1..=2)
            .flat_map(|draw| {
                rows.iter().map(move |m| EvaluationDrawRow {
                    metrics: MetricsRow {
                        energy: m.energy.map(|e| e + f64::from(draw)),
                        ..m.clone()
                    },
                    draw,
                    parameters_verified: draw == 1,
                })
            })
            .collect()
    };
    for id in [&ids[0], &ids[2]] {
        let file = root.join("runs").join(id).join("evaluation_draws.parquet");
        write_parquet(&file, &draw_rows(id)).unwrap();
    }
    let report = merge(&[root.join("runs")], &out, None, false).unwrap();
    assert_eq!(report.evaluation_draws, Some([2, 8]));
    let merged: Vec<EvaluationDrawRow> = read_parquet(&draws).unwrap();
    let mut want: Vec<EvaluationDrawRow> = [&ids[0], &ids[2]]
        .iter()
        .flat_map(|id| draw_rows(id))
        .collect();
    want.sort_by(|a, b| a.metrics.key.run_id.cmp(&b.metrics.key.run_id));
    assert_eq!(merged, want);
    assert!(leftovers(&out).is_empty(), "{:?}", leftovers(&out));

    // A second copy of one run's draws elsewhere: refused, the merged set left as it was.
    let before = std::fs::read(&draws).unwrap();
    let copy = root.join("runs/copy/evaluation_draws.parquet");
    write_parquet(&copy, &draw_rows(&ids[0])).unwrap();
    let err = merge(&[root.join("runs")], &out, None, false).unwrap_err();
    assert!(matches!(err, CommandError::DuplicateRun { .. }), "{err}");
    assert_eq!(std::fs::read(&draws).unwrap(), before);

    // No draws left under the source: the previous merge's file goes.
    for id in [&ids[0], &ids[2]] {
        std::fs::remove_file(root.join("runs").join(id).join("evaluation_draws.parquet")).unwrap();
    }
    std::fs::remove_dir_all(root.join("runs/copy")).unwrap();
    let report = merge(&[root.join("runs")], &out, None, false).unwrap();
    assert_eq!(report.evaluation_draws, None);
    assert!(!draws.exists());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn several_sources_merge_as_one_tree_and_may_not_overlap_or_share_a_run() {
    let root = tmp("sources");
    let (a, b) = (root.join("runs_a"), root.join("runs_b"));
    let mut ids = Vec::new();
    for seed in 0..3 {
        ids.push(write_run(
            &a,
            &run_rows(ModelSpec::Bilateral, seed, RunStatus::Done),
        ));
        ids.push(write_run(
            &b,
            &run_rows(ModelSpec::Monolithic, seed, RunStatus::Done),
        ));
    }
    // Two sources give the bytes one source holding both gives.
    let (two, one) = (root.join("out_two"), root.join("out_one"));
    let mut expected = ids.clone();
    expected.push("not-run-yet".to_string());
    expected.retain(|id| id != &ids[5]);
    let report = merge(&[a.clone(), b.clone()], &two, Some(&expected), false).unwrap();
    assert_eq!(report.runs, 6);
    assert_eq!(report.runs_per_source, [(a.clone(), 3), (b.clone(), 3)]);
    assert_eq!(report.missing, Some(vec!["not-run-yet".to_string()]));
    assert_eq!(report.unexpected, Some(vec![ids[5].clone()]));
    let whole = tmp("sources-whole");
    for dir in [&a, &b] {
        let to = whole.join(dir.file_name().unwrap());
        std::fs::create_dir_all(&to).unwrap();
        for run in std::fs::read_dir(dir.join("runs")).unwrap() {
            let run = run.unwrap().path();
            let dst = to.join("runs").join(run.file_name().unwrap());
            std::fs::create_dir_all(&dst).unwrap();
            for f in std::fs::read_dir(&run).unwrap() {
                let f = f.unwrap().path();
                std::fs::copy(&f, dst.join(f.file_name().unwrap())).unwrap();
            }
        }
    }
    merge(std::slice::from_ref(&whole), &one, None, false).unwrap();
    assert_eq!(merged_set(&two), merged_set(&one));

    // One source inside another, or one directory twice: refused before anything is written.
    for srcs in [vec![a.clone(), a.join("runs")], vec![b.clone(), b.clone()]] {
        let err = merge(&srcs, &root.join("out_overlap"), None, false).unwrap_err();
        assert!(
            matches!(err, CommandError::OverlappingSources { .. }),
            "{err}"
        );
        assert!(!root.join("out_overlap").exists());
    }
    assert!(matches!(
        merge(&[], &root.join("out_none"), None, false),
        Err(CommandError::NoSources)
    ));
    // A missing source is an error, not an empty one.
    let err = merge(
        &[a.clone(), root.join("typo")],
        &root.join("x"),
        None,
        false,
    )
    .unwrap_err();
    assert!(err.to_string().contains("typo"), "{err}");

    // An empty source among others is refused unless asked for; asked for, the others merge.
    let empty = root.join("runs_empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = merge(&[a.clone(), empty.clone()], &two, None, false).unwrap_err();
    assert!(
        matches!(&err, CommandError::EmptySource(p) if p == &empty),
        "{err}"
    );
    let report = merge(&[a.clone(), empty.clone()], &two, None, true).unwrap();
    assert_eq!(report.runs_per_source, [(a.clone(), 3), (empty, 0)]);

    // A run under two sources is the same run twice.
    write_run(&b, &run_rows(ModelSpec::Bilateral, 0, RunStatus::Done));
    let err = merge(&[a, b], &two, None, false).unwrap_err();
    assert!(matches!(err, CommandError::DuplicateRun { .. }), "{err}");
    std::fs::remove_dir_all(&root).unwrap();
    std::fs::remove_dir_all(&whole).unwrap();
}
