//! Tests of the schemas, the Parquet round trip and determinism, and the row assembly.

use super::*;
use crate::error::{MetricError, SchemaError};
use crate::record::{RolloutRecord, TapRecord, TrialLayout};
use controllers::{Lesion, ModelSpec, COMMANDS};
use experiment::RunStatus;
use plant::Task;

fn key(model: ModelSpec) -> RunKey {
    RunKey {
        run_id: format!("{}-d{:?}", model.name(), model.delay_steps()),
        model,
        energy_lambda: 1e-3,
        noise_k: 0.1,
        seed: 7,
    }
}

/// The run of `key(model)` with `status`.
fn run_info(model: ModelSpec, status: RunStatus) -> RunInfo {
    RunInfo {
        key: key(model),
        status,
    }
}

fn metrics_row(i: usize) -> MetricsRow {
    MetricsRow {
        key: RunKey {
            run_id: format!("run{i}"),
            model: ModelSpec::BilateralCc { delay_steps: 5 },
            energy_lambda: 1e-4,
            noise_k: 0.05,
            seed: i as u64,
        },
        condition: Condition::ALL[i % 5],
        lesion: Lesion::ALL[i % 3],
        status: [
            RunStatus::Running,
            RunStatus::Done,
            RunStatus::EarlyStopped,
            RunStatus::Diverged,
        ][i % 4],
        p_reach_left: Some(0.5),
        p_reach_right: None,
        p_hold_left: Some(1.0),
        p_hold_right: Some(0.25),
        success_rate: Some(i as f64 / 10.0),
        endpoint_error_m: Some(0.01),
        trajectory_error_m: Some(0.002),
        movement_variance: Some(1e-3),
        hold_variance_m2: Some(2e-6),
        energy: Some(0.4),
        cci: Some(0.3),
        e_arm_left: Some(1.0),
        e_arm_right: Some(2.0),
        ci: (i == 0).then_some(0.1),
        ddi: (i == 0).then_some(-0.2),
        rest_drift_reach_m: Some(0.001),
        rest_drift_hold_m: Some(0.0005),
    }
}

#[test]
fn metrics_columns_are_the_specified_columns_in_order() {
    // Typed by hand from the specified column list, not from the code: a column added, removed or
    // moved must be changed here on purpose (and in every reader of the file).
    let want = "run_id, model, delay_steps, energy_lambda, noise_k, seed, condition, lesion, status, \
        p_reach_left, p_reach_right, p_hold_left, p_hold_right, success_rate, endpoint_error_m, \
        trajectory_error_m, movement_variance, hold_variance_m2, energy, cci, e_arm_left, e_arm_right, \
        ci, ddi, rest_drift_reach_m, rest_drift_hold_m";
    let got: Vec<String> = MetricsRow::schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .collect();
    assert_eq!(
        got.join(", "),
        want.split_whitespace().collect::<Vec<_>>().join(" ")
    );
    // Of the identity and label columns only delay_steps is nullable; every metric column is.
    let schema = MetricsRow::schema();
    let nullable: Vec<&str> = schema.fields()[..9]
        .iter()
        .filter(|f| f.is_nullable())
        .map(|f| f.name().as_str())
        .collect();
    assert_eq!(nullable, ["delay_steps"]);
    assert!(schema.fields()[9..].iter().all(|f| f.is_nullable()));
}

#[test]
fn curves_and_trajectories_columns_in_order() {
    let names = |s: arrow_schema::SchemaRef| {
        s.fields()
            .iter()
            .map(|f| f.name().clone())
            .collect::<Vec<_>>()
            .join(",")
    };
    assert_eq!(
        names(CurveRow::schema()),
        "run_id,model,delay_steps,energy_lambda,noise_k,seed,update,train_reach_loss,\
         train_hold_loss,val_reach_loss,val_hold_loss,val_loss,val_success_rate,energy,wall_seconds"
    );
    assert_eq!(
        names(TrajectoryRow::schema()),
        "run_id,model,delay_steps,energy_lambda,noise_k,seed,task,trial,left_active,target_index,\
         step,hand,shoulder_x_m,shoulder_y_m,elbow_x_m,elbow_y_m,hand_x_m,hand_y_m,target_x_m,\
         target_y_m"
    );
}

/// `evaluation_draws.parquet` is `metrics.parquet`'s columns, then `draw` and
/// `parameters_verified`; its rows round-trip and the same rows give the same bytes; a metrics
/// file is not read as one.
#[test]
fn evaluation_draws_are_metrics_columns_plus_draw_and_verification() {
    let metrics = MetricsRow::schema();
    let draws = EvaluationDrawRow::schema();
    assert_eq!(draws.fields().len(), metrics.fields().len() + 2);
    assert_eq!(
        &draws.fields()[..metrics.fields().len()],
        &metrics.fields()[..]
    );
    let tail: Vec<(&str, bool)> = draws.fields()[metrics.fields().len()..]
        .iter()
        .map(|f| (f.name().as_str(), f.is_nullable()))
        .collect();
    assert_eq!(tail, [("draw", false), ("parameters_verified", false)]);

    let dir = tmp_dir("draws");
    let rows: Vec<EvaluationDrawRow> = (0..6)
        .map(|i| EvaluationDrawRow {
            metrics: metrics_row(i),
            draw: 1 + i as u32 / 3,
            parameters_verified: i % 2 == 0,
        })
        .collect();
    let (a, b) = (dir.join("a/x.parquet"), dir.join("b/x.parquet"));
    write_parquet(&a, &rows).unwrap();
    write_parquet(&b, &rows).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_eq!(read_parquet::<EvaluationDrawRow>(&a).unwrap(), rows);
    let plain = dir.join("metrics.parquet");
    let metrics_rows: Vec<MetricsRow> = rows.iter().map(|r| r.metrics.clone()).collect();
    write_parquet(&plain, &metrics_rows).unwrap();
    assert!(matches!(
        read_parquet::<EvaluationDrawRow>(&plain),
        Err(SchemaError::SchemaMismatch { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

fn tmp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("analysis-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn metrics_round_trip_nan_to_null_and_identical_bytes() {
    let dir = tmp_dir("metrics");
    let mut rows: Vec<MetricsRow> = (0..7).map(metrics_row).collect();
    rows[1].cci = Some(f64::NAN);
    rows[2].energy = Some(f64::INFINITY);
    rows[3].key.model = ModelSpec::Monolithic;
    let a = dir.join("a/metrics.parquet");
    let b = dir.join("b/c/metrics.parquet");
    write_parquet(&a, &rows).unwrap();
    write_parquet(&b, &rows).unwrap();
    // Rewriting the same path replaces it atomically and leaves no temporary file.
    write_parquet(&a, &rows).unwrap();
    assert!(!experiment::temporary_path(&a).exists());
    let bytes_a = std::fs::read(&a).unwrap();
    assert_eq!(bytes_a, std::fs::read(&b).unwrap());
    assert!(!bytes_a.is_empty());

    let back: Vec<MetricsRow> = read_parquet(&a).unwrap();
    let mut want = rows.clone();
    want[1].cci = None;
    want[2].energy = None;
    assert_eq!(back, want);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn curves_and_trajectories_round_trip() {
    let dir = tmp_dir("curves");
    let k = RunKey {
        energy_lambda: 0.0,
        noise_k: 0.2,
        seed: 3,
        ..key(ModelSpec::Bilateral)
    };
    let curves = vec![
        CurveRow {
            key: k.clone(),
            update: 0,
            train_reach_loss: None,
            train_hold_loss: None,
            val_reach_loss: Some(0.08),
            val_hold_loss: Some(0.02),
            val_loss: Some(0.1),
            val_success_rate: Some(0.0),
            energy: None,
            wall_seconds: 1.5,
        },
        CurveRow {
            update: 1,
            train_reach_loss: Some(0.07),
            train_hold_loss: Some(0.03),
            val_reach_loss: None,
            val_hold_loss: None,
            val_loss: None,
            val_success_rate: None,
            energy: Some(0.01),
            wall_seconds: 2.5,
            key: k.clone(),
        },
    ];
    let p = dir.join("curves.parquet");
    write_parquet(&p, &curves).unwrap();
    assert_eq!(read_parquet::<CurveRow>(&p).unwrap(), curves);

    let traj: Vec<TrajectoryRow> = (0..4)
        .map(|i| TrajectoryRow {
            key: RunKey {
                run_id: "r".into(),
                model: ModelSpec::BilateralCc { delay_steps: 20 },
                energy_lambda: 1e-2,
                noise_k: 0.0,
                seed: 9,
            },
            task: if i < 2 { Task::Reach } else { Task::Hold },
            trial: i,
            left_active: i % 2 == 0,
            target_index: (i < 2).then_some(i + 3),
            step: 100 - i,
            hand: if i % 2 == 0 { Hand::Left } else { Hand::Right },
            shoulder_x_m: -0.2,
            shoulder_y_m: 0.0,
            elbow_x_m: f64::from(i) * 0.01,
            elbow_y_m: 0.2,
            hand_x_m: -0.18,
            hand_y_m: 0.45,
            target_x_m: -0.1,
            target_y_m: 0.45,
        })
        .collect();
    let p = dir.join("trajectories.parquet");
    write_parquet(&p, &traj).unwrap();
    assert_eq!(read_parquet::<TrajectoryRow>(&p).unwrap(), traj);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reading_the_wrong_schema_is_an_error() {
    let dir = tmp_dir("mismatch");
    let p = dir.join("x.parquet");
    write_parquet(&p, &[metrics_row(0)]).unwrap();
    let err = read_parquet::<CurveRow>(&p).unwrap_err();
    assert!(matches!(err, SchemaError::SchemaMismatch { .. }), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

// ---------------------------------------------------------------- row assembly

/// Row code of a (condition, lesion): 1 + 3 · condition index + lesion index (1..15).
fn code(c: Condition, l: Lesion) -> f64 {
    let ci = Condition::ALL.iter().position(|&x| x == c).unwrap();
    let li = Lesion::ALL.iter().position(|&x| x == l).unwrap();
    (1 + 3 * ci + li) as f64
}

/// Two trials (left-active, right-active), two steps. Reach: start (0, 0.4), target (0.1, 0.4),
/// s_1 on the line, final y offset c mm (left) and c² mm (right). Hold: active hand still at its
/// start; resting hand c mm from its start. Commands: reach 0.5 on all 12 muscles; hold 0.1 on the
/// left arm only.
fn record(task: Task, c: f64, taps: bool) -> RolloutRecord {
    let (b, t) = (2, 2);
    let layout = TrialLayout {
        left_active: vec![true, false],
        target_index: match task {
            Task::Reach => vec![Some(0), Some(0)],
            Task::Hold => vec![None, None],
        },
        active_start_m: vec![[0.0, 0.4]; b],
        active_target_m: match task {
            Task::Reach => vec![[0.1, 0.4]; b],
            Task::Hold => vec![[0.0, 0.4]; b],
        },
        rest_start_m: vec![[0.5, 0.4]; b],
    };
    let mut active = vec![[0.0, 0.4]; b * t];
    let mut rest = vec![[0.5, 0.4]; b * t];
    let mut command = vec![[0.0; COMMANDS]; b * t];
    match task {
        Task::Reach => {
            active = vec![
                [0.05, 0.4],
                [0.05, 0.4],
                [0.1, 0.4 + c * 1e-3],
                [0.1, 0.4 + c * c * 1e-3],
            ];
            command = vec![[0.5; COMMANDS]; b * t];
        }
        Task::Hold => {
            rest = vec![[0.5, 0.4 + c * 1e-3]; b * t];
            for u in &mut command {
                u[..6].copy_from_slice(&[0.1; 6]);
            }
        }
    }
    let taps = taps.then(|| {
        let mut vl = [0.1; COMMANDS];
        vl[6..].copy_from_slice(&[-0.3; 6]);
        TapRecord {
            left: vec![vl; b * t],
            right: vec![[0.0; COMMANDS]; b * t],
        }
    });
    RolloutRecord {
        task,
        trials: b,
        steps: t,
        layout,
        active_position_m: active,
        rest_position_m: rest,
        active_velocity_m_s: vec![[0.0; 2]; b * t],
        command,
        taps,
    }
}

fn records_for(model: ModelSpec) -> EvaluationRecords {
    let mut set = EvaluationRecords::new();
    for (c, l, task) in required_rollouts(model) {
        let taps = model.is_bilateral() && c == Condition::Id && l == Lesion::None;
        set.insert(c, l, record(task, code(c, l), taps));
    }
    set
}

fn close(a: Option<f64>, b: f64) {
    let a = a.expect("value is null");
    assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{a} != {b}");
}

#[test]
fn required_rollout_counts() {
    // Monolithic: id reach + hold, reach16 reach, three holds = 6; bilateral: 6 × 3 lesions.
    assert_eq!(required_rollouts(ModelSpec::Monolithic).len(), 6);
    assert_eq!(required_rollouts(ModelSpec::Bilateral).len(), 18);
    assert_eq!(
        required_rollouts(ModelSpec::BilateralCc { delay_steps: 5 }).len(),
        18
    );
}

#[test]
fn rows_take_reach_and_hold_columns_from_the_rollouts_section5_names() {
    let run = run_info(
        ModelSpec::BilateralCc { delay_steps: 10 },
        RunStatus::Diverged,
    );
    let rows = assemble_rows(
        &run,
        &records_for(ModelSpec::BilateralCc { delay_steps: 5 }),
        0.1,
    )
    .unwrap();
    // Expected source codes, written out by hand from §5 (code = 1 + 3·condition + lesion).
    let want: [(&str, &str, f64, f64); 15] = [
        ("id", "none", 1.0, 1.0),
        ("id", "left", 2.0, 2.0),
        ("id", "right", 3.0, 3.0),
        ("reach16", "none", 4.0, 1.0), // hold columns from id's hold
        ("reach16", "left", 5.0, 2.0),
        ("reach16", "right", 6.0, 3.0),
        ("hold1.5", "none", 1.0, 7.0), // reach columns from id's reach
        ("hold1.5", "left", 2.0, 8.0),
        ("hold1.5", "right", 3.0, 9.0),
        ("hold2", "none", 1.0, 10.0),
        ("hold2", "left", 2.0, 11.0),
        ("hold2", "right", 3.0, 12.0),
        ("hold4", "none", 1.0, 13.0),
        ("hold4", "left", 2.0, 14.0),
        ("hold4", "right", 3.0, 15.0),
    ];
    assert_eq!(rows.len(), 15);
    for (row, (c, l, reach_code, hold_code)) in rows.iter().zip(want) {
        assert_eq!((row.condition.as_str(), row.lesion.as_str()), (c, l));
        assert_eq!(row.status, RunStatus::Diverged);
        assert_eq!(row.key.model.delay_steps(), Some(10));
        // Endpoint error: mean of c and c² mm; trajectory error half of it (s_1 on the line).
        let ep = 0.5 * (reach_code + reach_code * reach_code) * 1e-3;
        close(row.endpoint_error_m, ep);
        close(row.trajectory_error_m, 0.5 * ep);
        close(row.rest_drift_hold_m, hold_code * 1e-3);
        close(row.rest_drift_reach_m, 0.0);
        close(row.hold_variance_m2, 0.0);
        close(row.movement_variance, 0.0);
        // Left reach offset c mm always < 20 mm; right offset c² mm < 20 mm only for c ≤ 4.
        close(row.p_reach_left, 1.0);
        close(row.p_reach_right, if reach_code <= 4.0 { 1.0 } else { 0.0 });
        close(row.p_hold_left, 1.0);
        close(row.p_hold_right, 1.0);
        // SR = ½ (p_reach^L p_hold^R + p_reach^R p_hold^L).
        close(row.success_rate, if reach_code <= 4.0 { 1.0 } else { 0.5 });
        // Energy: reach Σu² = 12 · 0.25 = 3, hold 6 · 0.01 = 0.06 -> mean 1.53.
        close(row.energy, 1.53);
        // CCI: reach 6 pairs of equal 0.5; hold 3 pairs of equal 0.1 and 3 pairs of zeros.
        let eps = crate::metric::RATIO_EPS;
        let cci_reach = 1.0 / (1.0 + eps);
        let cci_hold = 0.5 * (0.2 / (0.2 + eps));
        close(row.cci, 0.5 * (cci_reach + cci_hold));
        // e_arm: e_hold = 0; e_final = c mm (left), c² mm (right); e_arm = ½ e_final / 0.02 m.
        close(row.e_arm_left, 0.5 * reach_code * 1e-3 / 0.02);
        close(row.e_arm_right, 0.5 * reach_code * reach_code * 1e-3 / 0.02);
        let headline = c == "id" && l == "none";
        assert_eq!(row.ci.is_some(), headline, "ci on ({c}, {l})");
        assert_eq!(row.ddi.is_some(), headline, "ddi on ({c}, {l})");
    }
    // CI: v_L |.| 0.3 on the right arm, 0.1 on the left -> CI_L = 0.2/0.4; v_R = 0 -> CI_R = 0.
    let eps = crate::metric::RATIO_EPS;
    close(rows[0].ci, 0.5 * (0.2 / (0.4 + eps)));
    // DDI from id's e_arm: none (0.025, 0.025), left (0.05, 0.1), right (0.075, 0.225):
    // DDI_L = (0.075 − 0.025)/(0.1), DDI_R = (0.05 − 0.2)/(0.25); DDI = (0.5 − 0.6)/2 = −0.05.
    let ddi_l = (0.075 - 0.025) / (0.075 + 0.025 + eps);
    let ddi_r = (0.05 - 0.2) / (0.05 + 0.2 + eps);
    let ddi = rows[0].ddi.unwrap();
    assert!((ddi - 0.5 * (ddi_l + ddi_r)).abs() < 1e-12, "{ddi}");
    assert!((ddi + 0.05).abs() < 1e-7);
}

#[test]
fn monolithic_rows_have_no_lesions_ci_or_ddi() {
    let run = run_info(ModelSpec::Monolithic, RunStatus::Done);
    let rows = assemble_rows(&run, &records_for(ModelSpec::Monolithic), 0.1).unwrap();
    let ids: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r.condition.as_str(), r.lesion.as_str()))
        .collect();
    assert_eq!(
        ids,
        [
            ("id", "none"),
            ("reach16", "none"),
            ("hold1.5", "none"),
            ("hold2", "none"),
            ("hold4", "none")
        ]
    );
    assert!(rows
        .iter()
        .all(|r| r.ci.is_none() && r.ddi.is_none() && r.key.model.delay_steps().is_none()));
    assert!(rows.iter().all(|r| r.e_arm_left.is_some()));
}

#[test]
fn assembly_rejects_incomplete_or_extra_sets() {
    let run = run_info(ModelSpec::Bilateral, RunStatus::Done);
    let mut set = records_for(ModelSpec::Bilateral);
    set.remove(Condition::Hold2, Lesion::Right, Task::Hold);
    assert_eq!(
        assemble_rows(&run, &set, 0.1).unwrap_err(),
        MetricError::MissingRollout {
            condition: "hold2",
            lesion: "right",
            task: Task::Hold
        }
    );
    let mut set = records_for(ModelSpec::Bilateral);
    set.insert(
        Condition::Reach16,
        Lesion::None,
        record(Task::Hold, 1.0, false),
    );
    assert!(matches!(
        assemble_rows(&run, &set, 0.1),
        Err(MetricError::UnexpectedRollout {
            condition: "reach16",
            ..
        })
    ));
    // CI needs taps on the bilateral (id, none) rollouts.
    let mut set = records_for(ModelSpec::Bilateral);
    set.insert(Condition::Id, Lesion::None, record(Task::Reach, 1.0, false));
    assert!(matches!(
        assemble_rows(&run, &set, 0.1),
        Err(MetricError::InRow {
            condition: "id",
            lesion: "none",
            ..
        })
    ));
}

#[test]
fn non_finite_metrics_become_null() {
    let run = run_info(ModelSpec::Monolithic, RunStatus::Diverged);
    let mut set = records_for(ModelSpec::Monolithic);
    let mut r = record(Task::Reach, 1.0, false);
    r.active_position_m[2] = [f64::NAN, f64::NAN];
    set.insert(Condition::Id, Lesion::None, r);
    let rows = assemble_rows(&run, &set, 0.1).unwrap();
    assert_eq!(rows[0].endpoint_error_m, None);
    assert_eq!(rows[0].trajectory_error_m, None);
    assert_eq!(rows[0].e_arm_left, None);
    // The failed comparison NaN < 0.02 counts as a miss, so the rate stays defined.
    close(rows[0].p_reach_left, 0.0);
    close(rows[0].p_reach_right, 1.0);
}
