//! The sensitivity analysis on tiny synthetic sets whose answers are computed by hand.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use controllers::{Lesion, ModelSpec};
use experiment::{LossNormalization, RunConfig, RunStatus};
use plant::ForceSampling;

use super::alternatives::{alternatives_table, sensitivity_runs, AlternativeRow};
use super::choice::{counterpart_config, identify, Alternative, Choice};
use super::noise::{collect_draws, draw_means, noise_table};
use super::run_dir::RunDir;
use super::{SensitivityError, UPDATES_TRAINED};
use crate::report::{sensitivity_markdown, ReportInputs};
use crate::schema::{
    read_parquet, write_parquet, Condition, EvaluationDrawRow, MetricsRow, RunKey,
};
use crate::study::Study;
use crate::table::POOLED;

/// The committed study numbers.
fn study_numbers() -> Study {
    Study::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/study_numbers.toml"))
        .unwrap()
}

/// A row of `key` at (condition, lesion) with every metric null.
fn blank(key: &RunKey, condition: Condition, lesion: Lesion) -> MetricsRow {
    MetricsRow::empty(key.clone(), condition, lesion, RunStatus::Done)
}

fn config(model: ModelSpec, k: f64, seed: u64) -> RunConfig {
    RunConfig {
        model,
        energy_lambda: 1e-3,
        noise_k: k,
        seed,
        ..RunConfig::default()
    }
}

/// An in-memory run directory with an (id, none) row of SR `sr` and CCI `cci`.
fn run(config: RunConfig, sr: f64, cci: f64, updates: u32) -> RunDir {
    let key = RunKey::from_config(&config);
    let mut row = blank(&key, Condition::Id, Lesion::None);
    row.success_rate = Some(sr);
    row.cci = Some(cci);
    RunDir {
        dir: PathBuf::from(&key.run_id),
        run_id: key.run_id.clone(),
        config,
        status: Some(RunStatus::Done),
        id_row: Some(row),
        updates_trained: Some(updates),
    }
}

fn sweep_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweeps")
}

#[test]
fn the_changed_choice_is_identified_and_two_or_none_are_refused() {
    let base = config(ModelSpec::Bilateral, 0.1, 0);
    assert!(matches!(
        identify(&base),
        Err(SensitivityError::NoAlternative { .. })
    ));
    let per_trial = RunConfig {
        hold_force_sampling: ForceSampling::PerTrial,
        ..base.clone()
    };
    let a = identify(&per_trial).unwrap();
    assert_eq!(a.choice, Choice::HoldForceSampling);
    assert_eq!(a.to_string(), "hold_force_sampling = \"per_trial\"");
    let patience = RunConfig {
        patience: 101,
        ..base.clone()
    };
    assert_eq!(identify(&patience).unwrap().to_string(), "patience = 101");
    // A key outside the three (max_updates) is no alternative by itself.
    let capped = RunConfig {
        max_updates: 2000,
        ..base.clone()
    };
    assert!(matches!(
        identify(&capped),
        Err(SensitivityError::NoAlternative { .. })
    ));
    let two = RunConfig {
        loss_normalization: LossNormalization::Initial,
        patience: 101,
        ..base.clone()
    };
    let err = identify(&two).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, SensitivityError::SeveralAlternatives { .. })
            && msg.contains("loss_normalization = initial")
            && msg.contains("patience = 101"),
        "{msg}"
    );
    // The counterpart is the same config with the choice back at the default.
    assert_eq!(counterpart_config(&per_trial, &a), base);
}

#[test]
fn every_run_of_the_sensitivity_sweep_has_its_counterpart_in_reduced_5000() {
    let runs = |f: &str| {
        experiment::SweepSpec::load(&sweep_dir().join(f))
            .unwrap()
            .runs()
            .unwrap()
    };
    let sensitivity = runs("sensitivity.toml");
    let defaults: Vec<String> = runs("reduced_5000.toml")
        .into_iter()
        .map(|r| r.run_id)
        .collect();
    assert_eq!(sensitivity.len(), 36);
    let mut per_choice: BTreeMap<Choice, usize> = BTreeMap::new();
    for r in &sensitivity {
        let a = identify(&r.config).unwrap();
        *per_choice.entry(a.choice).or_default() += 1;
        let id = counterpart_config(&r.config, &a).run_id();
        assert!(defaults.contains(&id), "{}: no counterpart {id}", r.run_id);
    }
    assert_eq!(
        per_choice.values().copied().collect::<Vec<_>>(),
        [12, 12, 12]
    );
}

/// SciPy's case `normal_3_n12` (tests/data/wilcoxon_scipy.json): x, y and p.
const SCIPY_X: [f64; 12] = [
    0.7983021770736222,
    0.8134406054994453,
    0.9309648894694169,
    0.8282414993451641,
    0.8907639533664534,
    0.8408847223966698,
    0.7655534824587505,
    0.9363719739825778,
    0.7461958741931733,
    0.8506197796707116,
    0.9987023855075899,
    0.7406892957916703,
];
const SCIPY_Y: [f64; 12] = [
    0.8055427510330587,
    0.7442015505786161,
    0.9154940759083009,
    0.7635115164195455,
    0.8826845944247527,
    0.823969849343796,
    0.7821520631490523,
    1.0255870193486496,
    0.7703451000240363,
    0.8935285023082088,
    1.0061672885329034,
    0.73846311501836,
];
const SCIPY_P: f64 = 0.9697265625;

const MODELS: [ModelSpec; 3] = [
    ModelSpec::Monolithic,
    ModelSpec::Bilateral,
    ModelSpec::BilateralCc { delay_steps: 5 },
];

/// 12 `per_trial` runs (3 models × k {0.1, 0.2} × seeds {0, 1}) with SR = SciPy's x, their
/// counterparts with SR = SciPy's y; CCI of the alternative = default + (i + 1) · 0.001 (all
/// positive, distinct); updates 5000 vs 4000 + 100 i. One more alternative run (seed 2) has no
/// counterpart.
fn paired_set() -> (BTreeMap<String, RunDir>, BTreeMap<String, RunDir>) {
    let mut sens = BTreeMap::new();
    let mut defs = BTreeMap::new();
    let mut i = 0;
    for model in MODELS {
        for k in [0.1, 0.2] {
            for seed in [0, 1] {
                let d = config(model, k, seed);
                let a = RunConfig {
                    hold_force_sampling: ForceSampling::PerTrial,
                    ..d.clone()
                };
                let cci = 0.3 + 0.01 * i as f64;
                let ra = run(a, SCIPY_X[i], cci + (i + 1) as f64 * 0.001, 5000);
                let rd = run(d, SCIPY_Y[i], cci, 4000 + 100 * i as u32);
                sens.insert(ra.run_id.clone(), ra);
                defs.insert(rd.run_id.clone(), rd);
                i += 1;
            }
        }
    }
    let lonely = run(
        RunConfig {
            hold_force_sampling: ForceSampling::PerTrial,
            ..config(ModelSpec::Monolithic, 0.1, 2)
        },
        0.5,
        0.5,
        5000,
    );
    sens.insert(lonely.run_id.clone(), lonely);
    (sens, defs)
}

fn find<'a>(rows: &'a [AlternativeRow], variant: &str, metric: &str) -> &'a AlternativeRow {
    rows.iter()
        .find(|r| r.variant == variant && r.metric == metric)
        .unwrap_or_else(|| panic!("no row {variant} {metric}"))
}

#[test]
fn paired_differences_and_the_wilcoxon_test_match_hand_and_scipy_values() {
    let (sens, defs) = paired_set();
    let runs = sensitivity_runs(&sens, &defs, None).unwrap();
    assert_eq!(runs.len(), 13);
    assert_eq!(runs.iter().filter(|r| r.paired()).count(), 12);
    let lonely: Vec<_> = runs.iter().filter(|r| !r.counterpart_found).collect();
    assert_eq!(lonely.len(), 1);
    assert_eq!(lonely[0].seed, 2);
    let table = alternatives_table(&runs, &sens, &defs).unwrap();
    // One alternative × (3 variants + pooled) × (9 metrics + updates).
    assert_eq!(table.len(), 4 * 10);

    let sr = find(&table, POOLED, "success_rate");
    assert_eq!(sr.n_pairs, 12);
    assert_eq!(sr.test.p_value, Some(SCIPY_P), "SciPy's exact p for n = 12");
    assert_eq!(sr.test.statistic, Some(38.0));
    assert_eq!(sr.comparisons, 1, "one alternative: pooled Bonferroni ×1");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let d: Vec<f64> = SCIPY_X.iter().zip(SCIPY_Y).map(|(x, y)| x - y).collect();
    assert!((sr.test.mean_difference.unwrap() - mean(&d)).abs() < 1e-15);
    assert!((sr.mean_default.unwrap() - mean(&SCIPY_Y)).abs() < 1e-15);
    assert!((sr.mean_alternative.unwrap() - mean(&SCIPY_X)).abs() < 1e-15);

    // CCI: every difference positive, |d| distinct: exact p = 2 / 2^12; mean d = 13/2 · 0.001.
    let cci = find(&table, POOLED, "cci");
    assert_eq!(cci.test.p_value, Some(2.0 / 4096.0));
    assert!((cci.test.mean_difference.unwrap() - 0.0065).abs() < 1e-12);
    assert_eq!(cci.test.significant, Some(true));

    // Per variant (4 pairs, Bonferroni × 1 alternative × 3 variants): Monolithic is pairs 0..4.
    let mono = find(&table, "Monolithic", "cci");
    assert_eq!(mono.n_pairs, 4);
    assert_eq!(mono.test.p_value, Some(0.125));
    assert_eq!(mono.comparisons, 3);
    assert_eq!(mono.test.p_adjusted, Some(0.375));
    assert_eq!(mono.test.significant, Some(false));
    assert!((mono.test.mean_difference.unwrap() - 0.0025).abs() < 1e-12);

    // Updates trained: 5000 − (4000 + 100 i), mean over i = 0..11 of 1000 − 100 i = 450.
    let up = find(&table, POOLED, UPDATES_TRAINED);
    assert_eq!(up.test.mean_difference, Some(450.0));
    assert_eq!(up.mean_alternative, Some(5000.0));

    // A metric null in every run has no pairs and no test.
    let e = find(&table, POOLED, "energy");
    assert_eq!((e.n_pairs, e.test.p_value, e.mean_default), (0, None, None));
}

#[test]
fn the_orderings_are_judged_on_the_paired_means() {
    let (sens, defs) = paired_set();
    let runs = sensitivity_runs(&sens, &defs, None).unwrap();
    let table = alternatives_table(&runs, &sens, &defs).unwrap();
    let text = sensitivity_markdown(&ReportInputs {
        runs: &runs,
        alternatives: &table,
        noise: &[],
        study: &study_numbers(),
        verdicts: None,
    });
    // SR means (SciPy y, default): Monolithic pairs 0..4, Bi w/o CC 4..8, d=5 8..12.
    let m = |v: &[f64], r: std::ops::Range<usize>| v[r].iter().sum::<f64>() / 4.0;
    let (mono_d, bi_d, cc_d) = (m(&SCIPY_Y, 0..4), m(&SCIPY_Y, 4..8), m(&SCIPY_Y, 8..12));
    let (mono_a, bi_a, cc_a) = (m(&SCIPY_X, 0..4), m(&SCIPY_X, 4..8), m(&SCIPY_X, 8..12));
    let holds = |b: bool| if b { "holds" } else { "does not hold" };
    let sr_line = text
        .lines()
        .find(|l| l.contains("SR: every bilateral variant above Monolithic"))
        .unwrap();
    let cells: Vec<&str> = sr_line.split(" | ").collect();
    assert_eq!(cells[2], holds(bi_d > mono_d && cc_d > mono_d), "{sr_line}");
    assert_eq!(cells[4], holds(bi_a > mono_a && cc_a > mono_a), "{sr_line}");
    // CCI: 0.3 + 0.01 i rises with i, so Monolithic (i < 4) is lowest, not d=5: never holds.
    let cci_line = text
        .lines()
        .find(|l| l.contains("CCI: Bi w/ CC (δ > 0) lowest"))
        .unwrap();
    assert!(cci_line.contains("| does not hold |"), "{cci_line}");
    assert!(!cci_line.contains("| holds |"), "{cci_line}");
}

fn key(model: ModelSpec, k: f64, seed: u64) -> RunKey {
    RunKey::from_config(&config(model, k, seed))
}

/// Draw 0 and draws 1..=2 of a run: (id, none) SR values `sr`, plus a (hold4, none) row.
fn draws_of(key: &RunKey, sr: [f64; 3]) -> (Vec<MetricsRow>, Vec<EvaluationDrawRow>) {
    let rows = |d: usize| {
        let mut id = blank(key, Condition::Id, Lesion::None);
        id.success_rate = Some(sr[d]);
        // Energy is null in draw 1: its mean is over draws 0 and 2.
        id.energy = (d != 1).then_some(0.1 * (d + 1) as f64);
        let mut hold4 = blank(key, Condition::Hold4, Lesion::None);
        hold4.success_rate = Some(sr[d] / 2.0);
        vec![id, hold4]
    };
    let extra = (1..=2)
        .flat_map(|d| {
            // Stored in reverse row order: collect_draws puts them in draw 0's order.
            rows(d)
                .into_iter()
                .rev()
                .map(move |metrics| EvaluationDrawRow {
                    metrics,
                    draw: d as u32,
                    parameters_verified: true,
                })
        })
        .collect();
    (rows(0), extra)
}

#[test]
fn within_run_and_between_seed_sd_and_the_draw_means_match_hand_values() {
    let a = key(ModelSpec::Bilateral, 0.1, 0);
    let b = key(ModelSpec::Bilateral, 0.1, 1);
    let c = key(ModelSpec::Bilateral, 0.2, 0); // alone in its (λ, k) cell
    let lone = key(ModelSpec::Monolithic, 0.1, 0); // metrics only
    let mut metrics = Vec::new();
    let mut extra = Vec::new();
    for (k, sr) in [
        (&a, [0.5, 0.6, 0.7]),
        (&b, [0.2, 0.2, 0.5]),
        (&c, [0.9, 0.9, 0.9]),
    ] {
        let (m, e) = draws_of(k, sr);
        metrics.extend(m);
        extra.extend(e);
    }
    metrics.push(blank(&lone, Condition::Id, Lesion::None));
    let draws = collect_draws(metrics, extra).unwrap();
    assert_eq!(draws.extra_draws, Some(2));
    assert_eq!(draws.without_draws.len(), 1);
    let table = noise_table(&draws);
    let row = table
        .iter()
        .find(|r| r.metric == "success_rate" && r.model == ModelSpec::Bilateral)
        .unwrap();
    // Run SDs: a 0.1; b √(((0.1)² + (0.1)² + (0.2)²) / 2) = √0.03; c 0. Mean over three runs.
    let within = (0.1 + 0.03f64.sqrt() + 0.0) / 3.0;
    assert!(
        (row.within_run_sd.unwrap() - within).abs() < 1e-12,
        "{row:?}"
    );
    // Cells: (1e-3, 0.1) has seeds 0 and 1 with draw-0 SR 0.5, 0.2: sd 0.3/√2; (1e-3, 0.2) one
    // seed, not counted.
    assert_eq!(row.n_cells, 1);
    assert!((row.between_seed_sd.unwrap() - 0.3 / 2f64.sqrt()).abs() < 1e-12);
    assert_eq!((row.n_runs, row.draws), (3, 3));
    let mono = table
        .iter()
        .find(|r| r.metric == "success_rate" && r.model == ModelSpec::Monolithic)
        .unwrap();
    assert_eq!((mono.n_runs, mono.runs_without_draws), (0, 1));
    assert_eq!(mono.within_run_sd, None);

    // Draw means: runs a, b, c (the run without draws is not among `draws.runs`).
    let means = draw_means(&draws.runs).unwrap();
    assert_eq!(means.len(), 6);
    let id_a = &means[0];
    assert_eq!(
        (id_a.key.run_id.as_str(), id_a.condition),
        (a.run_id.as_str(), Condition::Id)
    );
    assert!((id_a.success_rate.unwrap() - 0.6).abs() < 1e-15);
    assert!(
        (id_a.energy.unwrap() - 0.2).abs() < 1e-15,
        "mean of 0.1 and 0.3"
    );
    assert_eq!(id_a.cci, None);
    assert!(
        (means[1].success_rate.unwrap() - 0.3).abs() < 1e-15,
        "hold4: 0.6 / 2"
    );
    assert_eq!(means[1].condition, Condition::Hold4);
    assert!((means[2].success_rate.unwrap() - 0.3).abs() < 1e-15);
    // Round trip through the metrics reader, and the tables accept it.
    let dir = std::env::temp_dir().join(format!("sensitivity_means_{}", std::process::id()));
    let path = dir.join("metrics.parquet");
    write_parquet(&path, &means).unwrap();
    let back: Vec<MetricsRow> = read_parquet(&path).unwrap();
    assert_eq!(back, means);
    assert!(crate::table::RunSet::from_rows(back, None).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn inconsistent_draws_are_refused() {
    let a = key(ModelSpec::Bilateral, 0.1, 0);
    let b = key(ModelSpec::Bilateral, 0.1, 1);
    let (mut metrics, mut extra) = draws_of(&a, [0.1, 0.2, 0.3]);
    let (mb, eb) = draws_of(&b, [0.1, 0.2, 0.3]);
    metrics.extend(mb);
    // Run b has draw 1 only: E differs.
    extra.extend(eb.into_iter().filter(|r| r.draw == 1));
    let err = collect_draws(metrics.clone(), extra.clone()).unwrap_err();
    assert!(err.to_string().contains("same E"), "{err}");
    // Draw 2 without draw 1.
    let (m, e) = draws_of(&a, [0.1, 0.2, 0.3]);
    let gap: Vec<_> = e.into_iter().filter(|r| r.draw == 2).collect();
    let err = collect_draws(m.clone(), gap).unwrap_err();
    assert!(err.to_string().contains("expected 1..=2"), "{err}");
    // Draws of a run without metrics.
    let (_, e) = draws_of(&b, [0.1, 0.2, 0.3]);
    assert!(collect_draws(m, e).is_err());
}

#[test]
fn the_study_file_gives_the_values_beside_ours() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/study_numbers.toml");
    let study = Study::load(&path).unwrap();
    let (column, (m, _)) = study
        .success_rate_for(ModelSpec::BilateralCc { delay_steps: 5 })
        .unwrap();
    assert_eq!(column, "Bi w/ CC, d>0");
    assert!((m - 0.8881).abs() < 1e-12);
    assert!(study.success_rate_for(ModelSpec::Monolithic).is_some());
    assert_eq!(study.energy_range(), (1.09, 1.77));
}

#[test]
fn alternatives_sort_by_choice_then_value() {
    let a = Alternative::from_key_value("patience", "101").unwrap();
    let b = Alternative::from_key_value("hold_force_sampling", "per_trial").unwrap();
    assert!(b < a);
    assert!(Alternative::from_key_value("max_updates", "1").is_none());
}
