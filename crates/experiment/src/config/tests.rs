//! Tests of the run configuration: defaults, ranges, overrides and the TOML round trip.

use super::*;

fn parse(text: &str) -> Result<RunConfig, ConfigError> {
    RunConfig::from_toml_str(text, "test")
}

#[test]
fn defaults_are_the_protocols() {
    let c = parse("model = \"bilateral_cc\"").unwrap();
    assert_eq!(c, RunConfig::default());
    assert_eq!(c.model.delay_steps(), Some(5));
    let c = parse("model = \"bilateral_cc\"\ndelay_steps = 0").unwrap();
    assert_eq!(c.model.delay_steps(), Some(0));
    let m = parse("model = \"monolithic\"").unwrap();
    assert_eq!(m.model.delay_steps(), None);
    assert_eq!(m.energy_lambda, 1e-3);
    assert_eq!(m.noise_k, 0.1);
}

#[test]
fn resolved_toml_round_trips() {
    let mut c = RunConfig {
        energy_lambda: 1e-4,
        noise_k: 0.05,
        seed: 7,
        truncate: Truncation::All,
        loss_normalization: LossNormalization::Running,
        hold_force_sampling: ForceSampling::PerTrial,
        sensory_noise_std: 0.001,
        ..RunConfig::default()
    };
    let text = c.to_toml_string();
    assert!(text.starts_with("model = \"bilateral_cc\"\n"), "{text}");
    assert_eq!(parse(&text).unwrap(), c);
    c.model = ModelSpec::Bilateral;
    let text = c.to_toml_string();
    assert!(
        !text.lines().any(|l| l.starts_with("delay_steps")),
        "{text}"
    );
    assert_eq!(parse(&text).unwrap(), c);
}

#[test]
fn errors_name_the_key_and_range() {
    let cases = [
        ("model = \"transformer\"", "`model`", "\"monolithic\""),
        (
            "model = \"bilateral\"\nnoise_k = -0.1",
            "`noise_k`",
            "[0, 5]",
        ),
        (
            "model = \"monolithic\"\ndelay_steps = 5",
            "`delay_steps`",
            "bilateral_cc",
        ),
        (
            "model = \"bilateral\"\nnoise_kk = 0.1",
            "`noise_kk`",
            "noise_k",
        ),
        (
            "model = \"bilateral\"\nbatch_size = 7",
            "`batch_size`",
            "multiple of 2",
        ),
        (
            "model = \"bilateral\"\nseed = \"zero\"",
            "`seed`",
            "an integer",
        ),
        (
            "model = \"bilateral\"\ntruncate = \"none\"",
            "`truncate`",
            "\"controller\"",
        ),
        (
            "model = \"bilateral\"\nvalidation_trials = 100",
            "`validation_trials`",
            "16",
        ),
        (
            "model = \"bilateral\"\ngrad_clip_norm = 0",
            "`grad_clip_norm`",
            "(0, ",
        ),
        ("noise_k = 0.1", "`model`", "required"),
    ];
    for (text, key, allowed) in cases {
        let message = parse(text).unwrap_err().to_string();
        assert!(message.contains(key), "{text:?} gave {message:?}");
        assert!(message.contains(allowed), "{text:?} gave {message:?}");
    }
    let message = parse("model = [").unwrap_err().to_string();
    assert!(message.contains("not valid TOML"), "{message}");
}

#[test]
fn overrides_apply_before_validation() {
    let mut table = parse_table("model = \"bilateral_cc\"", "test").unwrap();
    apply_override(&mut table, "noise_k=0.2").unwrap();
    apply_override(&mut table, "truncate = \"all\"").unwrap();
    apply_override(&mut table, "model=bilateral_cc").unwrap();
    apply_override(&mut table, "delay_steps=10").unwrap();
    let c = RunConfig::from_table(&table, "test").unwrap();
    assert_eq!(c.noise_k, 0.2);
    assert_eq!(c.truncate, Truncation::All);
    assert_eq!(c.model.delay_steps(), Some(10));
    assert!(matches!(
        apply_override(&mut table, "noise_k"),
        Err(ConfigError::BadOverride { .. })
    ));
    // A misspelt key is blamed on the override, not on the file it overrides, and not applied.
    let message = apply_override(&mut table, "nosie_k=0.2")
        .unwrap_err()
        .to_string();
    assert!(
        message
            .starts_with("unknown key `nosie_k` in the override --set nosie_k=0.2; allowed keys: "),
        "{message}"
    );
    assert!(message.contains("noise_k"), "{message}");
    assert!(!table.contains_key("nosie_k"));
    // A key unknown in the file itself is still named with the file.
    table.insert("bogus".to_string(), toml::Value::Integer(1));
    let message = RunConfig::from_table(&table, "test")
        .unwrap_err()
        .to_string();
    assert!(message.contains("`bogus` in test"), "{message}");
}

#[test]
fn integers_are_accepted_for_float_keys() {
    let c = parse("model = \"bilateral\"\nenergy_lambda = 0\nrest_hand_weight = 2").unwrap();
    assert_eq!(c.energy_lambda, 0.0);
    assert_eq!(c.rest_hand_weight, 2.0);
}

/// A config built in code is refused as its TOML would be: the same key, the same message.
#[test]
fn check_refuses_what_parsing_refuses() {
    assert!(RunConfig::default().check().is_ok());
    for (key, config) in [
        (
            "noise_k",
            RunConfig {
                noise_k: -0.5,
                ..RunConfig::default()
            },
        ),
        (
            "delay_steps",
            RunConfig {
                model: ModelSpec::BilateralCc { delay_steps: 201 },
                ..RunConfig::default()
            },
        ),
        (
            "batch_size",
            RunConfig {
                batch_size: 3,
                ..RunConfig::default()
            },
        ),
        (
            "seed",
            RunConfig {
                seed: u64::MAX,
                ..RunConfig::default()
            },
        ),
    ] {
        let built = config.check().unwrap_err().to_string();
        assert!(built.contains(key), "{built}");
        if key != "seed" {
            let parsed = parse(&config.to_toml_string()).unwrap_err().to_string();
            assert_eq!(built, parsed);
        }
    }
}

/// `channel_width`: 64 by default and then written nowhere (the run ids and resolved
/// configs of every run from before the key are unchanged); another width is in the resolved
/// config and in the readable run id; out of range or on a model without a channel, refused.
#[test]
fn channel_width_is_a_checked_key_that_the_default_leaves_out_of_the_run_id() {
    let default = parse("model = \"bilateral_cc\"").unwrap();
    assert_eq!(default.channel_width, 64);
    let explicit = parse("model = \"bilateral_cc\"\nchannel_width = 64").unwrap();
    assert_eq!(explicit, default);
    assert_eq!(explicit.run_id(), default.run_id());
    assert!(!default.to_toml_string().contains("channel_width"));
    // The id of the default config is the one it had before the key existed (printed by
    // `trainer --config configs/bilateral_cc.toml --dry-run` of build 96126f8, the converged
    // sweep's).
    assert_eq!(
        default.run_id(),
        "bilateral_cc-d5-lam0.001-k0.1-seed0-fa575030e074"
    );
    let narrow = parse("model = \"bilateral_cc\"\nchannel_width = 16").unwrap();
    assert_eq!(narrow.channel_width, 16);
    let text = narrow.to_toml_string();
    assert!(text.contains("\nchannel_width = 16\n"), "{text}");
    assert_eq!(parse(&text).unwrap(), narrow);
    assert!(
        narrow
            .run_id()
            .starts_with("bilateral_cc-d5-w16-lam0.001-k0.1-seed0-"),
        "{}",
        narrow.run_id()
    );
    assert_ne!(narrow.run_id(), default.run_id());
    for (text, needle) in [
        ("model = \"bilateral_cc\"\nchannel_width = 0", "1..=64"),
        ("model = \"bilateral_cc\"\nchannel_width = 65", "1..=64"),
        ("model = \"bilateral\"\nchannel_width = 16", "bilateral_cc"),
        ("model = \"monolithic\"\nchannel_width = 64", "bilateral_cc"),
    ] {
        let err = parse(text).unwrap_err().to_string();
        assert!(
            err.contains("channel_width") && err.contains(needle),
            "{text}: {err}"
        );
    }
    // A config built in code is checked as a parsed one.
    let built = RunConfig {
        channel_width: 0,
        ..RunConfig::default()
    };
    assert!(built
        .check()
        .unwrap_err()
        .to_string()
        .contains("channel_width"));
}

/// `init`: `"motornet"` by default and then written nowhere (every earlier run keeps its id);
/// `"pytorch"` is in the resolved config, the readable run id and the hash, for every model; any
/// other name is refused with the allowed ones.
#[test]
fn init_is_a_checked_choice_that_the_default_leaves_out_of_the_run_id() {
    for model in ["monolithic", "bilateral", "bilateral_cc"] {
        let default = parse(&format!("model = \"{model}\"")).unwrap();
        assert_eq!(default.init, Init::MotorNet);
        let explicit = parse(&format!("model = \"{model}\"\ninit = \"motornet\"")).unwrap();
        assert_eq!(explicit, default);
        assert_eq!(explicit.run_id(), default.run_id());
        assert!(!default.to_toml_string().contains("init"));
        let pytorch = parse(&format!("model = \"{model}\"\ninit = \"pytorch\"")).unwrap();
        assert_eq!(pytorch.init, Init::PyTorch);
        let text = pytorch.to_toml_string();
        assert!(text.contains("\ninit = \"pytorch\"\n"), "{text}");
        assert_eq!(parse(&text).unwrap(), pytorch);
        assert!(
            pytorch.run_id().contains("-init_pytorch-lam0.001-"),
            "{}",
            pytorch.run_id()
        );
        assert_ne!(pytorch.run_id(), default.run_id());
        assert_eq!(
            pytorch.build_options(Implementation::Fused).init,
            Init::PyTorch
        );
    }
    assert_eq!(
        parse("model = \"bilateral_cc\"").unwrap().run_id(),
        "bilateral_cc-d5-lam0.001-k0.1-seed0-fa575030e074"
    );
    for (text, needle) in [
        (
            "model = \"monolithic\"\ninit = \"torch\"",
            "\"motornet\", \"pytorch\"",
        ),
        ("model = \"monolithic\"\ninit = 1", "a string"),
    ] {
        let err = parse(text).unwrap_err().to_string();
        assert!(
            err.contains("init") && err.contains(needle),
            "{text}: {err}"
        );
    }
}
