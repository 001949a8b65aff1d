//! `analysis sensitivity`, `draw-means` and `sensitivity-report` on synthetic run directories
//! written to disk: pairing from the configs, refusal of a two-choice run, updates from the
//! curves, the draw means through the metrics reader and `analysis table`, and a report that
//! renders byte for byte again (also with no sensitivity run at all).

use std::path::{Path, PathBuf};
use std::process::Command;

use analysis::render_sensitivity;
use analysis::sensitivity::command::{write_draw_means, write_sensitivity_tables};
use analysis::{load_metrics, write_tables};
use analysis::{
    read_parquet, write_parquet, Condition, CurveRow, EvaluationDrawRow, MetricsRow, ParquetTable,
    RunKey, VerdictRow,
};
use controllers::{Lesion, ModelSpec};
use experiment::{LossNormalization, RunConfig, RunStatus};
use plant::ForceSampling;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("analysis-sens-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn study() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/study_numbers.toml")
}

fn id_row(key: &RunKey, status: RunStatus, sr: f64) -> MetricsRow {
    MetricsRow {
        p_reach_left: Some(sr),
        p_reach_right: Some(sr),
        p_hold_left: Some(1.0),
        p_hold_right: Some(1.0),
        success_rate: Some(sr),
        endpoint_error_m: Some(0.01),
        hold_variance_m2: Some(1e-5),
        energy: Some(1.0 + sr),
        cci: Some(0.4 - sr / 10.0),
        ..MetricsRow::empty(key.clone(), Condition::Id, Lesion::None, status)
    }
}

/// Writes a run directory under `root` as the trainer lays it out: config.toml, status,
/// metrics.parquet ((id, none) and (hold4, none) rows), curves.parquet validated every 50 updates
/// up to `updates`. Returns its key.
fn write_run(root: &Path, config: &RunConfig, sr: f64, updates: u32, status: RunStatus) -> RunKey {
    let key = RunKey::from_config(config);
    let dir = root.join(&key.run_id);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("config.toml"), config.to_toml_string()).unwrap();
    std::fs::write(dir.join("status"), format!("{status}\n")).unwrap();
    let id = id_row(&key, status, sr);
    let hold4 = MetricsRow {
        condition: Condition::Hold4,
        ..id.clone()
    };
    write_parquet(&dir.join("metrics.parquet"), &[id, hold4]).unwrap();
    let curves: Vec<CurveRow> = (0..=updates / 50)
        .map(|v| CurveRow {
            key: key.clone(),
            update: v * 50,
            train_reach_loss: None,
            train_hold_loss: None,
            val_reach_loss: Some(0.1),
            val_hold_loss: Some(0.1),
            val_loss: Some(0.2),
            val_success_rate: Some(0.5),
            energy: None,
            wall_seconds: f64::from(v),
        })
        .collect();
    write_parquet(&dir.join("curves.parquet"), &curves).unwrap();
    key
}

fn base(model: ModelSpec, seed: u64) -> RunConfig {
    RunConfig {
        model,
        energy_lambda: 1e-3,
        noise_k: 0.1,
        seed,
        ..RunConfig::default()
    }
}

const MODELS: [ModelSpec; 3] = [
    ModelSpec::Monolithic,
    ModelSpec::Bilateral,
    ModelSpec::BilateralCc { delay_steps: 5 },
];

/// Default runs (3 models × seeds 0, 1) and `patience = 101` runs of the same settings, the
/// latter trained to 5000 with SR 0.1 higher; the default runs stopped at 3000 + 100 seed.
fn write_set(sens: &Path, defaults: &Path) {
    for (m, model) in MODELS.into_iter().enumerate() {
        for seed in [0, 1] {
            let sr = 0.5 + 0.1 * m as f64 + 0.01 * seed as f64;
            let d = base(model, seed);
            write_run(
                defaults,
                &d,
                sr,
                3000 + 100 * seed as u32,
                RunStatus::EarlyStopped,
            );
            let a = RunConfig { patience: 101, ..d };
            write_run(sens, &a, sr + 0.1, 5000, RunStatus::Done);
        }
    }
}

/// A fresh directory `name` (as [`tmp`]) holding [`write_set`]'s runs: (root, sensitivity runs,
/// default runs).
fn written_set(name: &str) -> (PathBuf, PathBuf, PathBuf) {
    let root = tmp(name);
    let (sens, defs) = (root.join("sens"), root.join("defaults"));
    write_set(&sens, &defs);
    (root, sens, defs)
}

fn bytes(dir: &Path, names: &[&str]) -> Vec<Vec<u8>> {
    names
        .iter()
        .map(|n| std::fs::read(dir.join(n)).unwrap())
        .collect()
}

const TABLES: [&str; 3] = [
    "sensitivity_runs.parquet",
    "sensitivity_alternatives.parquet",
    "sensitivity_noise.parquet",
];

#[test]
fn tables_and_report_from_run_directories_are_reproducible() {
    let (root, sens, defs) = written_set("tables");
    let out = root.join("out");
    let s = write_sensitivity_tables(&sens, &defs, None, None, &out).unwrap();
    assert_eq!((s.sensitivity_runs, s.default_runs, s.paired), (6, 6, 6));
    let first = bytes(&out, &TABLES);
    write_sensitivity_tables(&sens, &defs, None, None, &out).unwrap();
    assert_eq!(bytes(&out, &TABLES), first, "same inputs, same bytes");
    let runs: Vec<analysis::sensitivity::SensitivityRunRow> =
        read_parquet(&out.join(TABLES[0])).unwrap();
    assert!(runs
        .iter()
        .all(|r| r.updates_trained == Some(5000) && r.status == Some(RunStatus::Done)));
    assert_eq!(
        runs.iter()
            .filter_map(|r| r.counterpart_updates_trained)
            .collect::<Vec<_>>()
            .iter()
            .filter(|&&u| u == 3000 || u == 3100)
            .count(),
        6
    );
    let table: Vec<analysis::sensitivity::AlternativeRow> =
        read_parquet(&out.join(TABLES[1])).unwrap();
    let pooled_sr = table
        .iter()
        .find(|r| r.variant == "pooled" && r.metric == "success_rate")
        .unwrap();
    assert_eq!(pooled_sr.n_pairs, 6);
    assert!((pooled_sr.test.mean_difference.unwrap() - 0.1).abs() < 1e-12);
    let pooled_up = table
        .iter()
        .find(|r| r.variant == "pooled" && r.metric == "updates_trained")
        .unwrap();
    assert_eq!(pooled_up.test.mean_difference, Some(1950.0));

    // The report, through the binary, twice: identical bytes.
    let exe = env!("CARGO_BIN_EXE_analysis");
    let render = |name: &str| {
        let path = root.join(name);
        let st = Command::new(exe)
            .args(["sensitivity-report"])
            .arg(&out)
            .arg("--out")
            .arg(&path)
            .arg("--study")
            .arg(study())
            .status()
            .unwrap();
        assert!(st.success());
        std::fs::read(path).unwrap()
    };
    let (a, b) = (render("a.md"), render("b.md"));
    assert_eq!(a, b);
    let text = String::from_utf8(a).unwrap();
    assert!(text.contains("## `patience = 101` against the default"));
    assert!(text.contains("early stopping off"));
    assert!(text.contains("| success_rate | **pooled** | 6 |"), "{text}");
    // SR rises with the model index: Bi w/ CC > Bi w/o CC > Monolithic under both.
    assert!(text
        .contains("| `patience = 101` | SR: every bilateral variant above Monolithic | holds |"));
    assert!(text.contains("Not given: the verdict comparison"));
    // The library renders the same text.
    assert_eq!(render_sensitivity(&out, &study(), None).unwrap(), text);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_run_changing_two_choices_is_refused_and_a_default_run_too() {
    let (root, sens, defs) = written_set("refuse");
    let two = RunConfig {
        loss_normalization: LossNormalization::Initial,
        hold_force_sampling: ForceSampling::PerTrial,
        ..base(ModelSpec::Bilateral, 7)
    };
    write_run(&sens, &two, 0.5, 100, RunStatus::Done);
    let err = write_sensitivity_tables(&sens, &defs, None, None, &root.join("out")).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("more than one choice")
            && msg.contains("hold_force_sampling = per_trial")
            && msg.contains("loss_normalization = initial"),
        "{msg}"
    );
    let root2 = tmp("refuse-default");
    let sens2 = root2.join("sens");
    write_run(
        &sens2,
        &base(ModelSpec::Bilateral, 0),
        0.5,
        100,
        RunStatus::Done,
    );
    let err = write_sensitivity_tables(&sens2, &defs, None, None, &root2.join("out")).unwrap_err();
    assert!(err.to_string().contains("changes none of"), "{err}");
    let _ = std::fs::remove_dir_all(&root);
    let _ = std::fs::remove_dir_all(&root2);
}

#[test]
fn with_no_sensitivity_run_the_report_still_renders_and_says_so() {
    let root = tmp("empty");
    let defs = root.join("defaults");
    write_set(&root.join("unused"), &defs);
    let out = root.join("out");
    let sweep = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweeps/sensitivity.toml");
    let s = write_sensitivity_tables(&root.join("absent"), &defs, Some(&defs), Some(&sweep), &out)
        .unwrap();
    assert_eq!((s.sensitivity_runs, s.runs, s.paired), (0, 36, 0));
    let text = render_sensitivity(&out, &study(), None).unwrap();
    assert!(text.contains("No sensitivity run is paired yet"), "{text}");
    assert!(text.contains(
        "Sensitivity runs without metrics (expected by the sweep or not yet evaluated), 36"
    ));
    assert!(text.contains("No pairs yet: no numbers."));
    assert!(text.contains("No run has extra evaluation draws yet (6 run(s) with metrics only)"));
    assert_eq!(render_sensitivity(&out, &study(), None).unwrap(), text);
    // Without the sweep: nothing found or expected.
    write_sensitivity_tables(&root.join("absent"), &defs, None, None, &out).unwrap();
    let text = render_sensitivity(&out, &study(), None).unwrap();
    assert!(
        text.contains("No sensitivity run was found or expected"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn draw_means_equal_the_hand_mean_and_feed_the_tables_and_the_noise_section() {
    let (root, sens, defs) = written_set("means");
    // Without draws, draw-means refuses.
    assert!(write_draw_means(&defs, &root.join("means")).is_err());
    // Draws 1 and 2 of every default run: SR + 0.03 and SR + 0.06 on every row.
    for path in analysis::find_files(&defs, MetricsRow::FILE_NAME).unwrap() {
        let rows: Vec<MetricsRow> = analysis::read_parquet(&path).unwrap();
        let draws: Vec<EvaluationDrawRow> = (1..=2u32)
            .flat_map(|d| {
                rows.iter().map(move |r| EvaluationDrawRow {
                    metrics: MetricsRow {
                        success_rate: r.success_rate.map(|v| v + 0.03 * f64::from(d)),
                        ..r.clone()
                    },
                    draw: d,
                    parameters_verified: d == 1,
                })
            })
            .collect();
        write_parquet(&path.with_file_name("evaluation_draws.parquet"), &draws).unwrap();
    }
    let err = write_draw_means(&defs, &defs.join("inside")).unwrap_err();
    assert!(err.to_string().contains("inside"), "{err}");
    let means_dir = root.join("means");
    let s = write_draw_means(&defs, &means_dir).unwrap();
    assert_eq!((s.runs, s.rows, s.draws), (6, 12, 3));
    let (_, draw0) = load_metrics(&defs).unwrap();
    let means: Vec<MetricsRow> = read_parquet(&means_dir.join("metrics.parquet")).unwrap();
    assert_eq!(means.len(), draw0.len());
    for m in &means {
        let d0 = draw0
            .iter()
            .find(|r| r.key == m.key && r.condition == m.condition && r.lesion == m.lesion)
            .unwrap();
        // (v + (v + 0.03) + (v + 0.06)) / 3 = v + 0.03.
        assert!((m.success_rate.unwrap() - (d0.success_rate.unwrap() + 0.03)).abs() < 1e-12);
        assert!(
            (m.energy.unwrap() - d0.energy.unwrap()).abs() < 1e-12,
            "same in every draw"
        );
        assert_eq!(m.status, d0.status);
    }
    // `analysis table` reads it unchanged.
    let (_, rows) = load_metrics(&means_dir).unwrap();
    assert!(!write_tables(&means_dir, rows, None).unwrap().is_empty());
    // The noise section: within-run SD of SR is the SD of (v, v + 0.03, v + 0.06) = 0.03.
    let out = root.join("out");
    write_sensitivity_tables(&sens, &defs, Some(&defs), None, &out).unwrap();
    let noise: Vec<analysis::sensitivity::NoiseRow> = read_parquet(&out.join(TABLES[2])).unwrap();
    let sr = noise
        .iter()
        .find(|r| r.metric == "success_rate" && r.variant == "Monolithic")
        .unwrap();
    assert!((sr.within_run_sd.unwrap() - 0.03).abs() < 1e-12, "{sr:?}");
    assert!((sr.between_seed_sd.unwrap() - 0.01 / 2f64.sqrt()).abs() < 1e-12);
    assert_eq!(sr.runs_unverified, 2, "draw 2 unverified in both runs");
    let verdict = |verdict: &str| VerdictRow {
        results: "r".to_string(),
        number: 1,
        title: "Modular > monolithic".to_string(),
        verdict: verdict.to_string(),
        parts: format!("1 {verdict}"),
        reproduced: i64::from(verdict == "reproduced"),
        inconclusive: i64::from(verdict == "inconclusive"),
        not_reproduced: 0,
    };
    let (single, mean) = (root.join("single.parquet"), root.join("mean.parquet"));
    write_parquet(&single, &[verdict("reproduced")]).unwrap();
    write_parquet(&mean, &[verdict("inconclusive")]).unwrap();
    let text = render_sensitivity(&out, &study(), Some((&single, &mean))).unwrap();
    assert!(text.contains("6 run(s) with 3 draws each"), "{text}");
    assert!(text.contains("the verdict changes for 1 when"), "{text}");
    assert!(text.contains("| 1 | Modular > monolithic | reproduced | inconclusive | **yes** |"));
    let _ = std::fs::remove_dir_all(&root);
}
