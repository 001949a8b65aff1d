//! The config key `init` end to end: an untrained controller (0 updates) evaluated by the trainer
//! starts in the regime its scheme promises: PyTorch's near σ(0) = 0.5 on all 12 muscles
//! (energy Σ_m u_m² ≈ 12 · 0.25 = 3), MotorNet's nearly silent (σ(−5)² · 12 ≈ 5e−4).

mod common;

use analysis::{read_parquet, Condition, MetricsRow};
use common::{configs, run_dir, text, trainer, Scratch};
use controllers::Lesion;

/// The evaluated energy of the `id`, unlesioned rows of an untrained `config` under `init`.
fn untrained_energy(scratch: &Scratch, config: &str, init: &str) -> f64 {
    let out = scratch.path(&format!("{config}-{init}"));
    let config_path = configs().join(config);
    let init_set = format!("init={init}");
    let output = trainer(&[
        "--config",
        config_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        &init_set,
        "--set",
        "max_updates=0",
        "--set",
        "batch_size=8",
        "--set",
        "validation_trials=16",
    ]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let dir = run_dir(&out);
    let id = dir.file_name().unwrap().to_string_lossy().into_owned();
    assert_eq!(
        id.contains("-init_pytorch-"),
        init == "pytorch",
        "the run id names a non-default init: {id}"
    );
    let resolved = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert_eq!(
        resolved.contains("\ninit = \"pytorch\"\n"),
        init == "pytorch",
        "{resolved}"
    );
    let rows: Vec<MetricsRow> = read_parquet(&dir.join("metrics.parquet")).unwrap();
    let id_rows: Vec<f64> = rows
        .iter()
        .filter(|r| r.condition == Condition::Id && r.lesion == Lesion::None)
        .filter_map(|r| r.energy)
        .collect();
    assert!(!id_rows.is_empty(), "no id energy in {}", dir.display());
    id_rows.iter().sum::<f64>() / id_rows.len() as f64
}

#[test]
fn an_untrained_controller_starts_in_its_schemes_regime() {
    let scratch = Scratch::new("init", "regime");
    for config in ["monolithic.toml", "bilateral.toml", "bilateral_cc.toml"] {
        let pytorch = untrained_energy(&scratch, config, "pytorch");
        assert!(
            (2.4..=3.6).contains(&pytorch),
            "{config}: untrained energy under PyTorch's init {pytorch}"
        );
        let motornet = untrained_energy(&scratch, config, "motornet");
        assert!(
            motornet < 0.01,
            "{config}: untrained energy under MotorNet's init {motornet}"
        );
        println!("{config}: untrained energy pytorch {pytorch:.3}, motornet {motornet:.2e}");
    }
}
