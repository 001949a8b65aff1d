//! Run ids name directories on disk: every valid config gives one short enough for a file name,
//! and the ids of every run that exists (landed under `results/`, named in the README) are
//! unchanged, since results are keyed by them.

use std::path::{Path, PathBuf};

use controllers::{Init, ModelSpec};
use experiment::{RunConfig, SweepSpec};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every directory under `dir` (recursively) holding a `config.toml`.
fn run_dirs(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            if path.join("config.toml").is_file() {
                out.push(path.clone());
            }
            run_dirs(&path, out);
        }
    }
}

#[test]
fn every_landed_run_keeps_its_id() {
    let mut dirs = Vec::new();
    run_dirs(&repo().join("results"), &mut dirs);
    assert!(dirs.len() >= 100, "only {} landed runs found", dirs.len());
    for dir in dirs {
        let config = RunConfig::load(&dir.join("config.toml")).unwrap();
        assert_eq!(
            config.run_id(),
            dir.file_name().unwrap().to_string_lossy(),
            "{}",
            dir.display()
        );
    }
}

#[test]
fn ids_of_existing_configs_are_pinned() {
    let shipped = RunConfig::load(&repo().join("configs/bilateral_cc.toml")).unwrap();
    assert_eq!(
        shipped.run_id(),
        "bilateral_cc-d5-lam0.001-k0.1-seed0-fa575030e074"
    );
    // A run of the regime sweep (init = "pytorch"), training on this machine as this is written.
    let regime = SweepSpec::load(&repo().join("configs/sweeps/regime.toml")).unwrap();
    let ids: Vec<String> = regime
        .runs()
        .unwrap()
        .into_iter()
        .map(|r| r.run_id)
        .collect();
    assert!(
        ids.iter()
            .any(|id| id == "monolithic-init_pytorch-lam0.01-k0.2-seed0-487f4f3182d6"),
        "{ids:?}"
    );
    // The longest plain form kept: 1e-10.
    let small = RunConfig {
        energy_lambda: 1e-10,
        noise_k: 0.0001,
        ..RunConfig::default()
    };
    assert!(
        small
            .run_id()
            .starts_with("bilateral_cc-d5-lam0.0000000001-k0.0001-seed0-"),
        "{}",
        small.run_id()
    );
}

#[test]
fn every_valid_value_gives_a_short_id() {
    let tiny = RunConfig {
        energy_lambda: 1e-300,
        ..RunConfig::default()
    };
    tiny.check().unwrap();
    assert!(
        tiny.run_id()
            .starts_with("bilateral_cc-d5-lam1e-300-k0.1-seed0-"),
        "{}",
        tiny.run_id()
    );
    // The longest forms of every part the id names, all valid.
    let longest = RunConfig {
        model: ModelSpec::BilateralCc { delay_steps: 200 },
        channel_width: 17,
        init: Init::PyTorch,
        energy_lambda: 1.2345678901234567e-300,
        noise_k: f64::MIN_POSITIVE * 1.2345678901234567,
        seed: i64::MAX as u64,
        ..RunConfig::default()
    };
    longest.check().unwrap();
    let id = longest.run_id();
    assert!(id.len() <= 160, "{} characters: {id}", id.len());
    assert!(
        id.contains("-lam1.234567890123456") && id.contains("e-300-k"),
        "{id}"
    );
    // Plain forms that are long but not tiny are bounded too.
    let digits = RunConfig {
        energy_lambda: 0.123_456_789_012_345_68,
        ..RunConfig::default()
    };
    assert!(
        digits.run_id().contains("-lam1.2345678901234568e-1-"),
        "{}",
        digits.run_id()
    );
}
