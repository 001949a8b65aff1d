//! The two initialisation schemes ([`Init`]): MotorNet's is bit-identical to the build before the
//! choice existed (pinned hashes), PyTorch's respects every tensor's documented bound and moments,
//! and both are a function of the seed alone.

mod common;

use candle_core::{DType, Device};
use common::{bits_equal, to_vec};
use controllers::{build_with, BuildOptions, Controller, Init, ModelSpec, SENSORY_INPUTS};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SPECS: [ModelSpec; 3] = [
    ModelSpec::Monolithic,
    ModelSpec::Bilateral,
    ModelSpec::BilateralCc { delay_steps: 5 },
];

fn model(spec: ModelSpec, init: Init, seed: u64) -> Box<dyn Controller> {
    let options = BuildOptions {
        init,
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    build_with(
        spec,
        options,
        SENSORY_INPUTS,
        &mut rng,
        &Device::Cpu,
        DType::F32,
    )
    .unwrap()
}

/// 64-bit FNV-1a over every parameter's f32 bits (little-endian), in the parameter order.
fn parameter_hash(ctrl: &dyn Controller) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for (_, var) in ctrl.parameters().iter() {
        let values = var
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        for byte in values.iter().flat_map(|x| x.to_bits().to_le_bytes()) {
            hash = (hash ^ u64::from(byte)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    hash
}

/// The default scheme draws exactly what the models drew before `init` existed: the hashes were
/// computed at commit 5f8b159 (f32, seeds 0 and 7), so a change of draw order or distribution
/// fails here (and would change every landed run's starting point).
#[test]
fn motornet_init_is_bit_identical_to_the_build_before_the_choice() {
    let pinned = [
        (ModelSpec::Monolithic, 0, 0x1b3e_493c_b81e_5750),
        (ModelSpec::Monolithic, 7, 0x2086_2a09_f07e_caad),
        (ModelSpec::Bilateral, 0, 0xfd30_adc6_ac70_07e9),
        (ModelSpec::Bilateral, 7, 0xba77_f1f6_461f_1412),
        (SPECS[2], 0, 0x83e9_c110_d2f5_c97d),
        (SPECS[2], 7, 0xea64_d115_a58a_074d),
    ];
    for (spec, seed, hash) in pinned {
        let got = parameter_hash(model(spec, Init::MotorNet, seed).as_ref());
        assert_eq!(got, hash, "{spec} seed {seed}: {got:#018x}");
        let default = common::model(spec, seed, DType::F32);
        assert_eq!(
            parameter_hash(default.as_ref()),
            hash,
            "{spec}: build() is MotorNet's"
        );
    }
}

/// The bound PyTorch gives each tensor (1/√fan_in), by name: H for a GRU's four tensors, the
/// input width of a `Linear` weight, 128 for the shared readout bias.
fn pytorch_bound(name: &str, dims: &[usize], spec: ModelSpec) -> f64 {
    let fan_in = if name.starts_with("gru") {
        if spec == ModelSpec::Monolithic {
            128
        } else {
            64
        }
    } else if name == "readout.bias" {
        128
    } else {
        dims[1]
    };
    1.0 / (fan_in as f64).sqrt()
}

/// Every tensor lies in [−a, a] with a = 1/√fan_in; the large ones (≥ 500 values) have a mean
/// within 4 standard errors of 0 and a variance within 10 % of a²/3 (U(−a, a)); the smallest
/// (the 12-value readout bias) is non-constant and not at MotorNet's −5.
#[test]
fn pytorch_init_respects_each_tensors_bound_and_moments() {
    for spec in SPECS {
        let ctrl = model(spec, Init::PyTorch, 3);
        for (name, var) in ctrl.parameters().iter() {
            let v = to_vec(var.as_tensor());
            let a = pytorch_bound(name, var.dims(), spec);
            let max = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(max <= a * (1.0 + 1e-6), "{spec} {name}: |x| = {max} > {a}");
            // The draws fill the interval: the largest |x| is close to the bound.
            let n = v.len() as f64;
            assert!(
                max > a * (1.0 - 10.0 / n),
                "{spec} {name}: max |x| = {max}, bound {a}"
            );
            if v.len() >= 500 {
                let mean = v.iter().sum::<f64>() / n;
                let var_emp = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
                let se = (a * a / 3.0 / n).sqrt();
                assert!(mean.abs() < 4.0 * se, "{spec} {name}: mean {mean}, se {se}");
                let rel = var_emp / (a * a / 3.0) - 1.0;
                assert!(rel.abs() < 0.1, "{spec} {name}: variance off by {rel}");
            } else {
                assert!(v.iter().any(|&x| x != v[0]), "{spec} {name} is constant");
            }
        }
    }
}

/// The same seed gives the same parameters bit for bit; another seed changes every tensor (under
/// PyTorch's scheme every tensor is drawn, biases included); the two schemes differ everywhere.
#[test]
fn pytorch_init_is_a_function_of_the_seed() {
    for spec in SPECS {
        let (a, b, c) = (
            model(spec, Init::PyTorch, 17),
            model(spec, Init::PyTorch, 17),
            model(spec, Init::PyTorch, 18),
        );
        let motornet = model(spec, Init::MotorNet, 17);
        let params = |m: &dyn Controller| {
            m.parameters()
                .iter()
                .map(|(n, v)| (n.to_string(), v.as_tensor().clone()))
                .collect::<Vec<_>>()
        };
        let (pa, pb, pc, pm) = (
            params(a.as_ref()),
            params(b.as_ref()),
            params(c.as_ref()),
            params(motornet.as_ref()),
        );
        assert_eq!(pa.len(), pm.len());
        for i in 0..pa.len() {
            let name = &pa[i].0;
            assert_eq!(
                name, &pm[i].0,
                "{spec}: the schemes share the parameter layout"
            );
            assert!(bits_equal(&pa[i].1, &pb[i].1), "{spec} {name}: same seed");
            assert!(!bits_equal(&pa[i].1, &pc[i].1), "{spec} {name}: other seed");
            assert!(
                !bits_equal(&pa[i].1, &pm[i].1),
                "{spec} {name}: other scheme"
            );
        }
    }
}

#[test]
fn init_names_round_trip() {
    for name in Init::NAMES {
        assert_eq!(Init::named(name).unwrap().name(), *name);
    }
    assert_eq!(Init::default(), Init::MotorNet);
    assert!(Init::named("torch").is_none());
}
