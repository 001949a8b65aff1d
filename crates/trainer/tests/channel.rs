//! The channel analyses of finished runs (`trainer channel RUNS_DIR --out DIR`,
//! docs/channel.md), on tiny runs trained here:
//!
//! - the intact rows of the lesion analysis equal the run's own `metrics.parquet` (same draws,
//!   same code; only `ddi`, which needs the hemisphere lesions, is absent), and the delay analysis
//!   at δ' = δ equals the intact `id` row bit for bit;
//! - with the channel maps zeroed in `best.safetensors`, every channel lesion gives exactly the
//!   intact rows (and the file, now without checksum, is marked unverified);
//! - a second invocation keeps every run's rows and rewrites identical outputs;
//! - a directory holding only a bilateral run without the channel is refused with a clear message.

use std::collections::HashMap;
use std::path::Path;
use std::process::Output;

use analysis::{
    read_parquet, ChannelAnalysis, ChannelRow, MetricsRow, ProbeRow, CHANNEL_EVAL_DELAYS,
    LINK_NOISE_MULTIPLES, PROBE_QUANTITIES,
};
use candle_core::{Device, Tensor};
use controllers::Lesion;

mod common;
use common::{configs, text, tiny_run, trainer, Scratch};

fn channel(runs: &Path, out: &Path) -> Output {
    trainer(&[
        "channel",
        runs.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The metric columns of a row, without `ddi`.
fn metrics(row: &MetricsRow) -> MetricsRow {
    MetricsRow {
        ddi: None,
        ..row.clone()
    }
}

#[test]
fn channel_analyses_of_a_tiny_run() {
    let scratch = Scratch::new("channel", "tiny");
    let runs = scratch.path("runs");
    let dir = tiny_run("bilateral_cc.toml", "3", &runs, &[]);
    let out = scratch.path("out");
    let output = channel(&runs, &out);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let rows: Vec<ChannelRow> = read_parquet(&out.join("channel.parquet")).unwrap();
    let probes: Vec<ProbeRow> = read_parquet(&out.join("channel_probe.parquet")).unwrap();
    // 4 lesions × 5 conditions + 4 delays + 3 noise levels; 2 directions × 4 quantities.
    assert_eq!(
        rows.len(),
        4 * 5 + CHANNEL_EVAL_DELAYS.len() + LINK_NOISE_MULTIPLES.len()
    );
    assert_eq!(probes.len(), 2 * PROBE_QUANTITIES.len());
    assert!(rows.iter().all(|r| r.parameters_verified));

    // The intact rows are the run's own metrics.
    let own: Vec<MetricsRow> = read_parquet(&dir.join("metrics.parquet")).unwrap();
    let intact: Vec<&ChannelRow> = rows
        .iter()
        .filter(|r| r.analysis == ChannelAnalysis::Lesion && r.metrics.lesion == Lesion::None)
        .collect();
    assert_eq!(intact.len(), 5);
    for r in &intact {
        let want = own
            .iter()
            .find(|m| m.condition == r.metrics.condition && m.lesion == Lesion::None)
            .unwrap();
        assert_eq!(
            metrics(&r.metrics),
            metrics(want),
            "{:?}",
            r.metrics.condition
        );
    }
    // δ' = δ (5) equals the intact id row bit for bit; other δ' differ.
    let id = intact
        .iter()
        .find(|r| r.metrics.condition == analysis::Condition::Id)
        .unwrap();
    for r in rows.iter().filter(|r| r.analysis == ChannelAnalysis::Delay) {
        if r.eval_delay_steps == 5 {
            assert_eq!(r.metrics, id.metrics);
        } else {
            assert_ne!(r.metrics.energy, id.metrics.energy, "δ' {}", r.setting);
        }
    }
    // Link noise: stated RMS, metrics that move with the noise.
    for r in rows
        .iter()
        .filter(|r| r.analysis == ChannelAnalysis::LinkNoise)
    {
        assert!(r.link_rms_to_left.unwrap() > 0.0 && r.link_rms_to_right.unwrap() > 0.0);
        assert_ne!(r.metrics.energy, id.metrics.energy, "noise {}", r.setting);
    }
    // The cut changes the run (its channel maps are not zero).
    let cut = rows
        .iter()
        .find(|r| {
            r.metrics.lesion == Lesion::ChannelCut && r.metrics.condition == analysis::Condition::Id
        })
        .unwrap();
    assert_ne!(cut.metrics.energy, id.metrics.energy);
    let md = std::fs::read_to_string(out.join("channel.md")).unwrap();
    assert!(md.contains("SR with the channel cut"), "{md}");

    // Again: every run kept, the outputs byte-identical.
    let before: Vec<Vec<u8>> = ["channel.parquet", "channel_probe.parquet", "channel.md"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    let again = channel(&runs, &out);
    assert!(again.status.success(), "{}", text(&again.stderr));
    assert!(
        text(&again.stdout).contains(": kept ("),
        "{}",
        text(&again.stdout)
    );
    for (f, b) in ["channel.parquet", "channel_probe.parquet", "channel.md"]
        .iter()
        .zip(before)
    {
        assert_eq!(std::fs::read(out.join(f)).unwrap(), b, "{f}");
    }

    // Zero the channel maps: every channel lesion is then the intact model.
    let best = dir.join("best.safetensors");
    let mut tensors: HashMap<String, Tensor> =
        candle_core::safetensors::load(&best, &Device::Cpu).unwrap();
    for name in [
        "channel_right_to_left.weight",
        "channel_left_to_right.weight",
    ] {
        let zero = tensors[name].zeros_like().unwrap();
        tensors.insert(name.to_string(), zero);
    }
    candle_core::safetensors::save(&tensors, &best).unwrap();
    let out_zero = scratch.path("out-zero");
    let output = channel(&runs, &out_zero);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert!(text(&output.stdout).contains("unverified"));
    let rows: Vec<ChannelRow> = read_parquet(&out_zero.join("channel.parquet")).unwrap();
    assert!(rows.iter().all(|r| !r.parameters_verified));
    for lesion in Lesion::CHANNEL {
        for r in rows
            .iter()
            .filter(|r| r.analysis == ChannelAnalysis::Lesion && r.metrics.lesion == lesion)
        {
            let none = rows
                .iter()
                .find(|n| {
                    n.analysis == ChannelAnalysis::Lesion
                        && n.metrics.lesion == Lesion::None
                        && n.metrics.condition == r.metrics.condition
                })
                .unwrap();
            assert_eq!(
                MetricsRow {
                    lesion: Lesion::None,
                    ..r.metrics.clone()
                },
                none.metrics,
                "{lesion} {:?}",
                r.metrics.condition
            );
        }
    }
}

#[test]
fn runs_without_the_channel_are_refused_clearly() {
    let scratch = Scratch::new("channel", "no-channel");
    let runs = scratch.path("runs");
    tiny_run("bilateral.toml", "3", &runs, &[]);
    let output = channel(&runs, &scratch.path("out"));
    assert_eq!(output.status.code(), Some(1), "{}", text(&output.stderr));
    let err = text(&output.stderr);
    assert!(
        err.contains("no finished bilateral_cc run") && err.contains("need runs with the channel"),
        "{err}"
    );
    let empty = scratch.path("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let output = channel(&empty, &scratch.path("out"));
    assert_eq!(output.status.code(), Some(1));
}

/// `channel_width`: a short run with the narrowest channel, one value per direction, trains,
/// names the width in its id, saves (1, 64) channel maps and goes through the channel analyses
/// (link noise and a probe with one regressor), and the dry run counts its parameters.
#[test]
fn a_one_value_channel_trains_and_is_analysed() {
    let scratch = Scratch::new("channel", "narrow");
    let runs = scratch.path("runs");
    let dir = tiny_run(
        "bilateral_cc.toml",
        "0",
        &runs,
        &["--set", "channel_width=1"],
    );
    let name = dir.file_name().unwrap().to_string_lossy().into_owned();
    assert!(name.starts_with("bilateral_cc-d5-w1-"), "{name}");
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(config.contains("\nchannel_width = 1\n"), "{config}");
    let best = candle_core::safetensors::load(dir.join("best.safetensors"), &Device::Cpu).unwrap();
    assert_eq!(best["channel_right_to_left.weight"].dims(), &[1, 64]);
    assert_eq!(best["gru_left.weight_ih"].dims(), &[192, 34 + 1]);
    let metrics: Vec<MetricsRow> = read_parquet(&dir.join("metrics.parquet")).unwrap();
    assert!(metrics.iter().all(|r| r.success_rate.is_some()));
    let out = scratch.path("out");
    let output = channel(&runs, &out);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let probes: Vec<ProbeRow> = read_parquet(&out.join("channel_probe.parquet")).unwrap();
    assert_eq!(probes.len(), 2 * PROBE_QUANTITIES.len());
    assert!(probes.iter().all(|p| p.r2.is_some()));
    // The dry run counts the narrow model's parameters: 40,460 by hand (controllers' tests).
    let config = configs().join("bilateral_cc.toml");
    let output = trainer(&[
        "--config",
        config.to_str().unwrap(),
        "--set",
        "channel_width=1",
        "--dry-run",
    ]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert!(
        text(&output.stdout).contains("40460") || text(&output.stdout).contains("40,460"),
        "{}",
        text(&output.stdout)
    );
}
