//! The fused kernels (plant step and controller ops) against the composed reference ops, end to
//! end, so that the fast path changes no result: the same seed, three training updates each, and
//! the parameters must agree.
//!
//! Relative error per parameter tensor is ‖fused − reference‖ / ‖reference‖ (norm-wise: Adam
//! divides each gradient entry by its own running magnitude, so entries whose gradient is at
//! rounding level can move by a visible fraction of a small step; the norm is what training
//! sees).

use candle_core::{DType, Device, Tensor};
use controllers::Implementation;
use experiment::{apply_override, parse_table, RunConfig};
use trainer::train::Trainer;

fn config(model: &str) -> RunConfig {
    let mut table = parse_table(&format!("model = \"{model}\""), "test").unwrap();
    for set in [
        "batch_size=8",
        "reach_steps=30",
        "hold_steps=30",
        "validation_trials=16",
        "seed=11",
    ] {
        apply_override(&mut table, set).unwrap();
    }
    RunConfig::from_table(&table, "test").unwrap()
}

fn parameters_after_updates(
    config: &RunConfig,
    dtype: DType,
    implementation: Implementation,
) -> Vec<(String, Tensor)> {
    let mut trainer = Trainer::new_with(config, &Device::Cpu, dtype, implementation).unwrap();
    for _ in 0..3 {
        assert!(trainer.update().unwrap(), "update diverged");
    }
    trainer.checkpoint().unwrap().params
}

fn worst_relative_difference(a: &[(String, Tensor)], b: &[(String, Tensor)]) -> (f64, String) {
    let norm = |t: &Tensor| -> f64 {
        t.to_dtype(DType::F64)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f64>()
            .unwrap()
            .sqrt()
    };
    a.iter()
        .zip(b)
        .map(|((name, x), (_, y))| {
            let diff =
                norm(&(x.to_dtype(DType::F64).unwrap() - y.to_dtype(DType::F64).unwrap()).unwrap());
            (diff / norm(y).max(1e-30), name.clone())
        })
        .fold((0.0, String::new()), |worst, this| {
            if this.0 > worst.0 {
                this
            } else {
                worst
            }
        })
}

#[test]
fn three_updates_fused_equal_reference() {
    for model in ["monolithic", "bilateral", "bilateral_cc"] {
        let config = config(model);
        for (dtype, bound) in [(DType::F64, 1e-10), (DType::F32, 1e-5)] {
            let fused = parameters_after_updates(&config, dtype, Implementation::default());
            let reference = parameters_after_updates(&config, dtype, Implementation::Reference);
            let (worst, name) = worst_relative_difference(&fused, &reference);
            println!("{model} {dtype:?}: worst relative parameter difference {worst:.2e} ({name})");
            assert!(
                worst < bound,
                "{model} {dtype:?}: {name} differs by {worst:e} (bound {bound:e})"
            );
            // The updates moved the parameters (so agreement is not trivial).
            let initial = Trainer::new(&config, &Device::Cpu, dtype)
                .unwrap()
                .checkpoint()
                .unwrap()
                .params;
            let (moved, _) = worst_relative_difference(&fused, &initial);
            assert!(
                moved > 100.0 * bound,
                "{model}: parameters barely moved ({moved:e})"
            );
        }
    }
}
