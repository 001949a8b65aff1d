//! The configs shipped in `configs/` parse, hold what their names promise, and the paper sweep is the
//! study's 960 distinct runs (docs/protocol.md §4).

use std::collections::BTreeSet;
use std::path::PathBuf;

use controllers::ModelSpec;
use experiment::{RunConfig, SweepSpec};

fn configs_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

#[test]
fn model_configs_are_the_single_run_defaults() {
    for (file, model) in [
        ("monolithic.toml", ModelSpec::Monolithic),
        ("bilateral.toml", ModelSpec::Bilateral),
        (
            "bilateral_cc.toml",
            ModelSpec::BilateralCc { delay_steps: 5 },
        ),
    ] {
        let path = configs_dir().join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.lines()
                .any(|l| l == format!("model = \"{}\"", model.name())),
            "{file} lacks a top-level model line"
        );
        let config = RunConfig::load(&path).unwrap();
        let expected = RunConfig {
            model,
            ..RunConfig::default()
        };
        assert_eq!(config, expected, "{file}");
    }
    let smoke = RunConfig::load(&configs_dir().join("smoke.toml")).unwrap();
    assert_eq!(smoke.model.name(), "bilateral_cc");
    assert!(smoke.validate_every < smoke.max_updates);
}

#[test]
fn paper_sweep_is_960_distinct_runs() {
    let runs = sweep_runs("paper");
    assert_eq!(runs.len(), 960);
    let ids: BTreeSet<&str> = runs.iter().map(|r| r.run_id.as_str()).collect();
    assert_eq!(ids.len(), 960);
    assert_eq!(variants(&runs).len(), 6);
    assert!(runs.iter().all(|r| r.config.max_updates == 5000));
}

#[test]
fn smoke_sweep_expands() {
    assert_eq!(sweep_runs("smoke").len(), 8);
}

#[test]
fn reduced_sweep_is_96_runs_of_six_variants() {
    let runs = sweep_runs("reduced");
    assert_eq!(runs.len(), 96);
    assert_eq!(variants(&runs).len(), 6);
    assert!(runs.iter().all(|r| r.config.batch_size == 128));
}

#[test]
fn converged_sweep_is_the_reduced_sweep_at_the_protocols_cap() {
    let (capped, converged) = (sweep_runs("reduced"), sweep_runs("reduced_5000"));
    assert_eq!(converged.len(), 96);
    assert!(converged
        .iter()
        .all(|r| r.config.max_updates == RunConfig::default().max_updates));
    // Run for run, the same config but the cap (so --extend-from finds each counterpart).
    for (short, long) in capped.iter().zip(&converged) {
        let relabelled = RunConfig {
            max_updates: long.config.max_updates,
            ..short.config.clone()
        };
        assert_eq!(relabelled, long.config, "run {}", long.index);
    }
}

#[test]
fn the_grid_is_its_two_parts_run_for_run() {
    let grid = sweep_runs("reduced_grid");
    let parts = [
        sweep_runs("reduced_5000"),
        sweep_runs("reduced_5000_lambda"),
    ];
    assert_eq!(grid.len(), 192);
    // The parts are disjoint and together hold exactly the grid's runs, config for config.
    let ids = |runs: &[experiment::SweepRun]| -> BTreeSet<String> {
        runs.iter().map(|r| r.run_id.clone()).collect()
    };
    let (a, b) = (ids(&parts[0]), ids(&parts[1]));
    assert!(a.is_disjoint(&b));
    assert_eq!(a.union(&b).cloned().collect::<BTreeSet<_>>(), ids(&grid));
    for run in parts.iter().flatten() {
        let same = grid.iter().find(|g| g.run_id == run.run_id).unwrap();
        assert_eq!(same.config, run.config, "{}", run.run_id);
    }
    let lambdas: BTreeSet<u64> = grid
        .iter()
        .map(|r| r.config.energy_lambda.to_bits())
        .collect();
    assert_eq!(lambdas.len(), 4);
    assert!(grid.iter().all(|r| r.config
        == RunConfig {
            model: r.config.model,
            energy_lambda: r.config.energy_lambda,
            noise_k: r.config.noise_k,
            seed: r.config.seed,
            ..RunConfig::default()
        }));
}

#[test]
fn sensitivity_sweep_changes_one_choice_per_run_from_a_converged_run() {
    let (converged, sensitivity) = (sweep_runs("reduced_5000"), sweep_runs("sensitivity"));
    assert_eq!(sensitivity.len(), 36);
    let default = RunConfig::default();
    let mut per_choice = std::collections::BTreeMap::new();
    for run in &sensitivity {
        let c = &run.config;
        // Exactly one of the three choices differs from the default …
        let changed: Vec<&str> = [
            (
                c.hold_force_sampling != default.hold_force_sampling,
                "hold_force_sampling",
            ),
            (
                c.loss_normalization != default.loss_normalization,
                "loss_normalization",
            ),
            (c.patience != default.patience, "patience"),
        ]
        .into_iter()
        .filter_map(|(differs, key)| differs.then_some(key))
        .collect();
        assert_eq!(changed.len(), 1, "run {}: {changed:?}", run.index);
        *per_choice.entry(changed[0]).or_insert(0) += 1;
        // … early stopping off means a patience longer than the validations the cap allows …
        if changed[0] == "patience" {
            assert!(c.patience > c.max_updates / c.validate_every);
        }
        // … and with that choice put back it is a run of the converged sweep.
        let counterpart = RunConfig {
            hold_force_sampling: default.hold_force_sampling,
            loss_normalization: default.loss_normalization,
            patience: default.patience,
            ..c.clone()
        };
        assert!(
            converged.iter().any(|r| r.config == counterpart),
            "run {} has no counterpart in reduced_5000",
            run.index
        );
    }
    assert_eq!(
        per_choice.values().copied().collect::<Vec<_>>(),
        [12, 12, 12]
    );
}

/// The runs of the shipped sweep file `configs/sweeps/NAME.toml`.
fn sweep_runs(name: &str) -> Vec<experiment::SweepRun> {
    SweepSpec::load(&configs_dir().join(format!("sweeps/{name}.toml")))
        .unwrap()
        .runs()
        .unwrap()
}

/// The distinct model variants (name and channel delay) among `runs`.
fn variants(runs: &[experiment::SweepRun]) -> BTreeSet<(String, Option<usize>)> {
    runs.iter()
        .map(|r| {
            (
                r.config.model.name().to_string(),
                r.config.model.delay_steps(),
            )
        })
        .collect()
}
