//! The page's computations on hand-made rows: the extension rule's count and threshold, the λ
//! pairs, the open-loop means over seeds, the spread and the curve readings.

use super::*;
use crate::schema::RunKey;

fn key(model: ModelSpec, energy_lambda: f64, noise_k: f64) -> RunKey {
    RunKey {
        run_id: format!("{model:?}-{energy_lambda}-{noise_k}"),
        model,
        energy_lambda,
        noise_k,
        seed: 0,
    }
}

fn run(model: ModelSpec, lambda: f64, k: f64, energy: f64, sr: f64) -> RegimeRun {
    RegimeRun {
        model,
        energy_lambda: lambda,
        noise_k: k,
        status: RunStatus::Done,
        last_update: Some(5000),
        success_rate: Some(sr),
        p_reach: Some(1.0),
        p_hold: Some(sr),
        hold_variance_m2: Some(1e-5),
        energy: Some(energy),
        cci: Some(0.5),
        best_val_sr: None,
        first_success_update: None,
    }
}

#[test]
fn the_pattern_needs_both_energy_and_success_at_their_bounds() {
    let m = ModelSpec::Monolithic;
    assert!(shows_pattern(&run(m, 0.0, 0.0, 0.5, 0.5)));
    assert!(!shows_pattern(&run(m, 0.0, 0.0, 0.49, 0.9)));
    assert!(!shows_pattern(&run(m, 0.0, 0.0, 3.0, 0.49)));
    let mut missing = run(m, 0.0, 0.0, 3.0, 0.9);
    missing.success_rate = None;
    assert!(!shows_pattern(&missing));
}

#[test]
fn the_extension_rule_counts_half_of_the_expected_settings() {
    let m = ModelSpec::Monolithic;
    let with = |n: usize| -> Vec<RegimeRun> {
        (0..24)
            .map(|i| {
                let sr = if i < n { 0.8 } else { 0.0 };
                run(m, 0.0, i as f64, 2.0, sr)
            })
            .collect()
    };
    assert_eq!(extension_rule(&with(12), 24), (12, 24, true));
    assert_eq!(extension_rule(&with(11), 24), (11, 24, false));
    // Runs still missing count against the rule: 12 of 25 expected is under half.
    assert_eq!(extension_rule(&with(12), 25), (12, 25, false));
    assert_eq!(extension_rule(&[], 0), (0, 0, false));
}

#[test]
fn each_higher_lambda_run_pairs_with_its_variant_and_k_at_the_lowest_lambda() {
    let mono = ModelSpec::Monolithic;
    let bi = ModelSpec::Bilateral;
    let runs = vec![
        run(mono, 0.0, 0.1, 3.0, 0.0),
        run(mono, 0.01, 0.1, 1.0, 0.0),
        run(bi, 0.0, 0.1, 2.0, 0.0),
        // No partner at λ = 0 for k = 0.2: left out.
        run(bi, 0.01, 0.2, 1.0, 0.0),
        run(bi, 0.01, 0.1, 4.0, 0.0),
    ];
    let pairs = lambda_pairs(&runs);
    let got: Vec<(ModelSpec, f64, Option<f64>, Option<f64>)> = pairs
        .iter()
        .map(|p| {
            (
                p.other.model,
                p.other.noise_k,
                p.reference.energy,
                p.other.energy,
            )
        })
        .collect();
    assert_eq!(
        got,
        vec![
            (mono, 0.1, Some(3.0), Some(1.0)),
            (bi, 0.1, Some(2.0), Some(4.0)),
        ]
    );
    let text = section_lambda(&runs);
    // Energy ratios 1/3 and 2: lowered in one of two pairs, median (1/3 + 2)/2 = 1.17.
    assert!(
        text.contains("lowered the energy in 1 of 2 pairs"),
        "{text}"
    );
    assert!(
        text.contains("the median ratio of the energies is 1.17"),
        "{text}"
    );
}

fn open_loop(energy: f64, k: f64, seed: u64, var: f64, p_hold: f64) -> OpenLoopRow {
    OpenLoopRow {
        energy_target: energy,
        noise_k: k,
        seed,
        energy,
        max_command: 0.1 * (seed + 1) as f64,
        residual_torque_n_m: 0.0,
        stiffness_min_n_m_rad: -((seed + 1) as f64),
        hold_variance_m2: Some(var),
        p_hold: Some(p_hold),
        drift_m: None,
    }
}

#[test]
fn the_open_loop_cells_average_over_seeds_in_energy_then_k_order() {
    let rows = vec![
        open_loop(1.0, 0.0, 0, 2e-2, 0.0),
        open_loop(0.01, 0.1, 0, 1e-5, 1.0),
        open_loop(0.01, 0.0, 1, 3e-5, 0.5),
        open_loop(0.01, 0.0, 0, 1e-5, 1.0),
    ];
    let cells = open_loop_cells(&rows);
    assert_eq!(cells.len(), 3);
    let (e, k, u, stiff, var, p, drift) = cells[0];
    assert_eq!((e, k), (0.01, 0.0));
    assert!((u - 0.15).abs() < 1e-12 && (stiff + 1.5).abs() < 1e-12);
    assert!((var.unwrap() - 2e-5).abs() < 1e-15);
    assert_eq!((p, drift), (Some(0.75), None));
    assert_eq!((cells[1].0, cells[1].1), (0.01, 0.1));
    assert_eq!((cells[2].0, cells[2].1), (1.0, 0.0));
}

#[test]
fn the_spread_of_one_two_three_is_mean_two_sd_one() {
    let s = Spread::of(&[3.0, 1.0, 2.0]);
    assert_eq!(
        (s.n, s.mean, s.sd, s.min, s.max),
        (3, Some(2.0), Some(1.0), Some(1.0), Some(3.0))
    );
    assert_eq!(s.cv(), Some(0.5));
    assert_eq!(Spread::of(&[0.0, 0.0]).cv(), None);
    assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
    assert_eq!(median(&[]), None);
}

fn curve(k: &RunKey, update: u32, sr: Option<f64>) -> CurveRow {
    CurveRow {
        key: k.clone(),
        update,
        train_reach_loss: None,
        train_hold_loss: None,
        val_reach_loss: None,
        val_hold_loss: None,
        val_loss: None,
        val_success_rate: sr,
        energy: None,
        wall_seconds: 0.0,
    }
}

#[test]
fn a_runs_curve_gives_its_last_update_its_first_best_and_its_first_success() {
    let k = key(ModelSpec::Bilateral, 0.0, 0.1);
    let mut row = MetricsRow::empty(k.clone(), Condition::Id, Lesion::None, RunStatus::Done);
    row.p_reach_left = Some(1.0);
    row.p_reach_right = Some(0.5);
    row.p_hold_left = Some(0.0);
    // Out of order and with gaps (updates without validation), as a resumed run can write them.
    let curves = vec![
        curve(&k, 300, Some(0.25)),
        curve(&k, 0, Some(0.0)),
        curve(&k, 200, Some(0.5)),
        curve(&k, 100, Some(0.0)),
        curve(&k, 400, Some(0.5)),
        curve(&k, 450, None),
    ];
    let runs = regime_runs(&[row], &curves);
    assert_eq!(runs.len(), 1);
    let r = &runs[0];
    assert_eq!(r.last_update, Some(450));
    assert_eq!(r.best_val_sr, Some((0.5, 200)));
    assert_eq!(r.first_success_update, Some(200));
    assert_eq!(r.p_reach, Some(0.75));
    // One side missing: no mean of the two sides.
    assert_eq!(r.p_hold, None);
}
