//! Evaluation-only re-evaluation of finished runs under extra evaluation draws, for the
//! evaluation-noise estimate of docs/sensitivity.md (`trainer evaluate RUNS_DIR --draws E`,
//! docs/protocol.md §5):
//!
//! - a finished tiny run evaluated through the new path (loaded from `best.safetensors`) under
//!   draw 0 reproduces its `metrics.parquet` rows exactly;
//! - `--draws 2` writes 2 × its metrics rows, draws 1 and 2 differ from draw 0 and from each
//!   other, a second invocation skips the run and leaves the file byte-identical, and `--draws 3`
//!   keeps draws 1 and 2 and adds draw 3;
//! - a `best.safetensors` without checksum (an earlier build's) is evaluated and marked
//!   unverified, with the same numbers;
//! - `--draws 0` (and 65) is a usage error naming the range; a directory without a finished run is
//!   an error.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::Once;

use analysis::{read_parquet, EvaluationDrawRow, MetricsRow};
use trainer::finished::FinishedRun;
use trainer::redraw::draw_rows;

mod common;
use common::{assert_no_leftovers, text, trainer, Scratch};

/// A finished tiny `bilateral_cc` run under `out` (seed 2), and its directory.
fn tiny_run(out: &Path) -> PathBuf {
    common::tiny_run("bilateral_cc.toml", "2", out, &[])
}

/// One tensor thread in this process too (the runs under test are trained with one), set once
/// before any test does anything else.
fn one_thread() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| std::env::set_var("RAYON_NUM_THREADS", "1"));
}

fn evaluate(runs: &Path, draws: &str) -> Output {
    trainer(&["evaluate", runs.to_str().unwrap(), "--draws", draws])
}

fn metrics(dir: &Path) -> Vec<MetricsRow> {
    read_parquet(&dir.join("metrics.parquet")).unwrap()
}

fn draws_file(dir: &Path) -> PathBuf {
    dir.join("evaluation_draws.parquet")
}

/// The continuous values of a row that another draw of trials and noise must change.
fn continuous(r: &MetricsRow) -> [Option<f64>; 4] {
    [r.energy, r.cci, r.hold_variance_m2, r.rest_drift_reach_m]
}

#[test]
fn draw_zero_through_the_loader_reproduces_metrics_parquet() {
    one_thread();
    let scratch = Scratch::new("evaluate-draws", "draw0");
    let dir = tiny_run(&scratch.path("runs"));
    let run = FinishedRun::open(&dir).unwrap();
    assert!(
        run.verified,
        "a fresh best.safetensors carries its checksum"
    );
    let controller = run.controller().unwrap();
    let again = draw_rows(&run, controller.as_ref(), 0).unwrap();
    let written = metrics(&dir);
    assert_eq!(written.len(), 15, "5 conditions × 3 lesions");
    assert_eq!(again, written);
    // And draw 1 through the same path is another draw.
    let draw1 = draw_rows(&run, controller.as_ref(), 1).unwrap();
    assert_eq!(draw1.len(), written.len());
    assert_ne!(draw1, written);
}

#[test]
fn evaluate_writes_the_draws_then_skips_and_extends() {
    one_thread();
    let scratch = Scratch::new("evaluate-draws", "two");
    let runs = scratch.path("runs");
    let dir = tiny_run(&runs);
    let draw0 = metrics(&dir);

    let out = evaluate(&runs, "2");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert_eq!(stdout.lines().count(), 1, "one line per run: {stdout}");
    assert!(
        stdout.contains("wrote draws 1..=2") && stdout.contains("verified"),
        "{stdout}"
    );
    let rows: Vec<EvaluationDrawRow> = read_parquet(&draws_file(&dir)).unwrap();
    assert_eq!(rows.len(), 2 * draw0.len());
    let n = draw0.len();
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row.draw, 1 + (i / n) as u32, "row {i}: draws in order");
        assert!(row.parameters_verified);
        let base = &draw0[i % n];
        // The same run, status and (condition, lesion) as metrics.parquet's row…
        assert_eq!(
            (&row.metrics.key, row.metrics.status),
            (&base.key, base.status)
        );
        assert_eq!(
            (row.metrics.condition, row.metrics.lesion),
            (base.condition, base.lesion)
        );
        // …under other trials and noise: every continuous value differs from draw 0's.
        for (j, (a, b)) in continuous(&row.metrics)
            .iter()
            .zip(continuous(base))
            .enumerate()
        {
            assert!(
                a.is_some() && *a != b,
                "row {i} value {j}: {a:?} vs draw 0 {b:?}"
            );
        }
        if row.draw == 2 {
            assert_ne!(
                continuous(&row.metrics),
                continuous(&rows[i - n].metrics),
                "row {i}: draw 2 repeated draw 1"
            );
        }
    }

    // Again: skipped, the file untouched.
    let before = std::fs::read(draws_file(&dir)).unwrap();
    let again = evaluate(&runs, "2");
    assert!(again.status.success(), "{}", text(&again.stderr));
    assert!(
        text(&again.stdout).contains("skipped"),
        "{}",
        text(&again.stdout)
    );
    assert_eq!(std::fs::read(draws_file(&dir)).unwrap(), before);

    // More draws: the first two are kept, the third is new.
    let more = evaluate(&runs, "3");
    assert!(more.status.success(), "{}", text(&more.stderr));
    let stdout = text(&more.stdout);
    assert!(
        stdout.contains("1 evaluated, 2 kept from the previous file"),
        "{stdout}"
    );
    let three: Vec<EvaluationDrawRow> = read_parquet(&draws_file(&dir)).unwrap();
    assert_eq!(three.len(), 3 * n);
    assert_eq!(&three[..2 * n], &rows[..]);
    assert!(three[2 * n..].iter().all(|r| r.draw == 3));
    // No temporary file is left beside it.
    assert_no_leftovers(&dir);
}

#[test]
fn a_best_file_without_checksum_is_evaluated_and_marked_unverified() {
    one_thread();
    let scratch = Scratch::new("evaluate-draws", "unverified");
    let dir = tiny_run(&scratch.path("runs"));
    // The same run, its best parameters saved as builds before checksums did (no metadata).
    let old = scratch.path("old").join(dir.file_name().unwrap());
    std::fs::create_dir_all(&old).unwrap();
    for name in ["config.toml", "status", "metrics.parquet"] {
        std::fs::copy(dir.join(name), old.join(name)).unwrap();
    }
    let tensors =
        candle_core::safetensors::load(dir.join("best.safetensors"), &candle_core::Device::Cpu)
            .unwrap();
    candle_core::safetensors::save(&tensors, old.join("best.safetensors")).unwrap();

    for root in [scratch.path("runs"), scratch.path("old")] {
        let out = evaluate(&root, "1");
        assert!(out.status.success(), "{}", text(&out.stderr));
    }
    let verified: Vec<EvaluationDrawRow> = read_parquet(&draws_file(&dir)).unwrap();
    let unverified: Vec<EvaluationDrawRow> = read_parquet(&draws_file(&old)).unwrap();
    assert!(verified.iter().all(|r| r.parameters_verified));
    assert!(unverified.iter().all(|r| !r.parameters_verified));
    let values = |rows: &[EvaluationDrawRow]| -> Vec<MetricsRow> {
        rows.iter().map(|r| r.metrics.clone()).collect()
    };
    assert_eq!(values(&verified), values(&unverified));
}

#[test]
fn draws_out_of_range_and_a_directory_without_finished_runs_are_refused() {
    one_thread();
    let scratch = Scratch::new("evaluate-draws", "refused");
    for draws in ["0", "65"] {
        let out = evaluate(&scratch.0, draws);
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--draws {draws}: {stderr}");
        assert!(
            stderr.contains(&format!("--draws {draws}")) && stderr.contains("1..=64"),
            "{stderr}"
        );
    }
    // An empty directory, and one holding only an unfinished run.
    let unfinished = scratch.path("runs/some-run");
    std::fs::create_dir_all(&unfinished).unwrap();
    std::fs::write(unfinished.join("status"), "running\n").unwrap();
    for root in [scratch.0.clone(), scratch.path("runs")] {
        let out = evaluate(&root, "2");
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains("no finished run under"), "{stderr}");
    }
    // A directory that does not exist.
    let out = evaluate(&scratch.path("nowhere"), "2");
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("nowhere"),
        "{}",
        text(&out.stderr)
    );
}
