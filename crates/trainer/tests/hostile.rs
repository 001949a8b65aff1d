//! A hostile user or a damaged checkout, against the `trainer` binary (the second round of
//! reliability faults):
//!
//! - a symbolic link in a run directory (`lock`, or the directory itself) is refused, and nothing
//!   is written through it, by training and by `evaluate`;
//! - `--config` (and a sweep file) must be a regular file of at most 1 MiB: `/dev/zero` is refused
//!   at once instead of read until memory runs out;
//! - an edited `config.toml` is refused by `evaluate` and `channel` (the run id no longer names
//!   the directory; renamed as well, the weights' checksum, bound to the config, refuses it), while
//!   a `best.safetensors` written before the binding still verifies;
//! - `energy_lambda = 1e-300` gives a short run id and trains;
//! - a torn `metrics.parquet` is not finished: `evaluate` and `channel` refuse the run, the trainer
//!   evaluates it again from its checkpoint, with the same bytes;
//! - `--force` removes every file of the run (`evaluation_draws.parquet` included), and replaced
//!   weights are evaluated and analysed again instead of served from the caches;
//! - an out-of-range float is printed short; `--out FILE/sub` is a usage error (exit 2).

use std::collections::HashMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use candle_core::{Device, Tensor};
use experiment::RunConfig;
use trainer::finished::FinishedRun;

mod common;
use common::{configs, run_dir, text, tiny_run, trainer, Scratch, TINY, TRAINER};

fn stderr(o: &Output) -> String {
    text(&o.stderr)
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The trainer on a TINY run of `configs/CONFIG` (seed 0) under `out`, with `extra` arguments.
fn train(config: &str, out: &Path, extra: &[&str]) -> Output {
    common::tiny_train(config, "0", out, extra)
}

fn evaluate(runs: &Path) -> Output {
    trainer(&["evaluate", path(runs), "--draws", "1"])
}

fn channel(runs: &Path, out: &Path) -> Output {
    trainer(&["channel", path(runs), "--out", path(out)])
}

#[test]
fn a_lock_symlink_is_refused_and_nothing_is_written_through_it() {
    let scratch = Scratch::new("hostile", "symlink");
    let out = scratch.path("runs");
    let dir = tiny_run("bilateral.toml", "0", &out, &[]);
    let outside = scratch.path("outside.txt");
    std::fs::write(&outside, "precious\n").unwrap();
    std::os::unix::fs::symlink(&outside, dir.join("lock")).unwrap();

    let again = train("bilateral.toml", &out, &[]);
    assert_eq!(again.status.code(), Some(1), "{}", stderr(&again));
    let err = stderr(&again);
    assert!(
        err.contains("symbolic link") && err.contains(path(&dir.join("lock"))),
        "{err}"
    );
    let drawn = evaluate(&out);
    assert_eq!(drawn.status.code(), Some(1), "{}", stderr(&drawn));
    assert!(
        text(&drawn.stdout).contains("symbolic link"),
        "{}",
        text(&drawn.stdout)
    );
    assert_eq!(std::fs::read_to_string(&outside).unwrap(), "precious\n");
    assert!(!dir.join("evaluation_draws.parquet").exists());

    // A run directory that is itself a link (to a directory outside --out) is refused too.
    let elsewhere = scratch.path("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let fresh = scratch.path("fresh");
    std::fs::create_dir_all(&fresh).unwrap();
    let id = dir.file_name().unwrap();
    std::os::unix::fs::symlink(&elsewhere, fresh.join(id)).unwrap();
    let linked = train("bilateral.toml", &fresh, &[]);
    assert_eq!(linked.status.code(), Some(1), "{}", stderr(&linked));
    assert!(
        stderr(&linked).contains("symbolic link"),
        "{}",
        stderr(&linked)
    );
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0);
}

/// `trainer ARGS` with at most 2 GiB of address space, so that a runaway read fails fast.
fn bounded_trainer(args: &[&str]) -> Output {
    let mut command = Command::new(TRAINER);
    command.args(args).env("RAYON_NUM_THREADS", "1");
    // SAFETY: setrlimit(2) is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        command.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: 2 << 30,
                rlim_max: 2 << 30,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command.output().unwrap()
}

#[test]
fn a_config_must_be_a_small_regular_file() {
    let scratch = Scratch::new("hostile", "config-size");
    for args in [
        vec!["--config", "/dev/zero", "--dry-run"],
        vec!["sweep", "--config", "/dev/zero", "--list"],
    ] {
        let output = bounded_trainer(&args);
        assert_eq!(
            output.status.code(),
            Some(1),
            "{args:?}: {}",
            stderr(&output)
        );
        assert!(
            stderr(&output).contains("`/dev/zero` is not a regular file"),
            "{}",
            stderr(&output)
        );
    }
    let big = scratch.path("big.toml");
    let mut text = String::from("model = \"bilateral\"\n");
    text.push_str(&"# padding\n".repeat(110_000));
    std::fs::write(&big, text).unwrap();
    let output = bounded_trainer(&["--config", path(&big), "--dry-run"]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("is larger than 1048576 bytes"),
        "{}",
        stderr(&output)
    );
}

/// `dir`'s config.toml with `delay_steps = 5` changed to 20; returns the edited config's run id.
fn edit_delay(dir: &Path) -> String {
    let file = dir.join("config.toml");
    let edited = std::fs::read_to_string(&file)
        .unwrap()
        .replace("delay_steps = 5\n", "delay_steps = 20\n");
    std::fs::write(&file, &edited).unwrap();
    RunConfig::from_toml_str(&edited, "edited")
        .unwrap()
        .run_id()
}

#[test]
fn an_edited_config_is_refused_even_when_the_directory_is_renamed_to_match() {
    let scratch = Scratch::new("hostile", "edited");
    let runs = scratch.path("runs");
    let dir = tiny_run("bilateral_cc.toml", "0", &runs, &[]);
    let edited_id = edit_delay(&dir);
    for output in [evaluate(&runs), channel(&runs, &scratch.path("channel"))] {
        assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
        let said = format!("{}{}", text(&output.stdout), stderr(&output));
        assert!(
            said.contains("config.toml was edited") && said.contains(&edited_id),
            "{said}"
        );
    }
    // Renamed to the edited config's id: the weights' checksum covers the config they came from.
    let renamed = runs.join(&edited_id);
    std::fs::rename(&dir, &renamed).unwrap();
    for output in [evaluate(&runs), channel(&runs, &scratch.path("channel"))] {
        assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
        let said = format!("{}{}", text(&output.stdout), stderr(&output));
        assert!(said.contains("best.safetensors is corrupt"), "{said}");
    }
    assert!(!renamed.join("evaluation_draws.parquet").exists());
}

#[test]
fn best_parameters_from_before_the_binding_still_verify_and_load() {
    let scratch = Scratch::new("hostile", "legacy");
    let dir = tiny_run("bilateral_cc.toml", "0", &scratch.path("runs"), &[]);
    let best = dir.join("best.safetensors");
    let tensors = candle_core::safetensors::load(&best, &Device::Cpu).unwrap();
    // As the builds before the binding wrote it: the digest of the tensors alone.
    trainer::integrity::save(&best, &tensors).unwrap();
    let run = FinishedRun::open(&dir).unwrap();
    assert!(run.verified);
    run.controller().unwrap();
    // The config edited: the run id no longer names the directory.
    edit_delay(&dir);
    let err = FinishedRun::open(&dir).unwrap_err().to_string();
    assert!(err.contains("config.toml was edited"), "{err}");
}

#[test]
fn a_tiny_energy_cost_gives_a_short_run_id_and_trains() {
    let scratch = Scratch::new("hostile", "tiny-lambda");
    let out = scratch.path("runs");
    let output = train("bilateral.toml", &out, &["--set", "energy_lambda=1e-300"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let dir = run_dir(&out);
    let name = dir.file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        name.starts_with("bilateral-lam1e-300-k0.1-seed0-"),
        "{name}"
    );
    assert!(name.len() < 60, "{name}");
    assert!(dir.join("metrics.parquet").is_file());
}

/// Cuts `file` to half its length.
fn tear(file: &Path) {
    let len = std::fs::metadata(file).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(file)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
}

#[test]
fn a_torn_metrics_file_is_not_finished() {
    let scratch = Scratch::new("hostile", "torn");
    let runs = scratch.path("runs");
    let dir = tiny_run("bilateral_cc.toml", "0", &runs, &[]);
    let metrics = std::fs::read(dir.join("metrics.parquet")).unwrap();
    tear(&dir.join("metrics.parquet"));
    for output in [evaluate(&runs), channel(&runs, &scratch.path("channel"))] {
        assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
        let said = format!("{}{}", text(&output.stdout), stderr(&output));
        assert!(
            said.contains("metrics.parquet is missing or unreadable"),
            "{said}"
        );
    }
    let again = train("bilateral_cc.toml", &runs, &[]);
    assert!(again.status.success(), "{}", stderr(&again));
    let err = stderr(&again);
    assert!(err.contains("metrics.parquet is unreadable"), "{err}");
    assert!(!err.contains("already finished"), "{err}");
    assert!(!err.contains("update 0 val"), "trained again: {err}");
    assert!(std::fs::read(dir.join("metrics.parquet")).unwrap() == metrics);
    assert!(evaluate(&runs).status.success());
}

#[test]
fn force_removes_every_file_of_the_run() {
    let scratch = Scratch::new("hostile", "force");
    let runs = scratch.path("runs");
    let dir = tiny_run("bilateral.toml", "0", &runs, &[]);
    assert!(evaluate(&runs).status.success());
    assert!(dir.join("evaluation_draws.parquet").is_file());
    std::fs::write(dir.join("notes.txt"), "left by hand\n").unwrap();
    let forced = train("bilateral.toml", &runs, &["--force"]);
    assert!(forced.status.success(), "{}", stderr(&forced));
    for gone in ["evaluation_draws.parquet", "notes.txt"] {
        assert!(!dir.join(gone).exists(), "--force kept {gone}");
    }
    assert!(dir.join("metrics.parquet").is_file());
}

/// Replaces the run's best parameters with other ones, properly checksummed for its config (as a
/// retrained or hand-made file would be): every tensor halved.
fn replace_weights(dir: &Path) {
    let best = dir.join("best.safetensors");
    let tensors: HashMap<String, Tensor> = candle_core::safetensors::load(&best, &Device::Cpu)
        .unwrap()
        .into_iter()
        .map(|(name, t)| (name, (t * 0.5).unwrap()))
        .collect();
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    trainer::integrity::save_bound(&best, &tensors, Some(&config)).unwrap();
}

#[test]
fn replaced_weights_are_evaluated_and_analysed_again() {
    let scratch = Scratch::new("hostile", "replaced");
    let runs = scratch.path("runs");
    let dir = tiny_run("bilateral_cc.toml", "0", &runs, &[]);
    let out = scratch.path("channel");
    assert!(evaluate(&runs).status.success());
    assert!(channel(&runs, &out).status.success());
    let draws = std::fs::read(dir.join("evaluation_draws.parquet")).unwrap();
    let rows = std::fs::read(out.join("channel.parquet")).unwrap();
    // The same weights: both caches are used.
    assert!(text(&evaluate(&runs).stdout).contains("skipped"));
    assert!(text(&channel(&runs, &out).stdout).contains(": kept ("));

    replace_weights(&dir);
    let drawn = evaluate(&runs);
    assert!(drawn.status.success(), "{}", stderr(&drawn));
    assert!(
        text(&drawn.stdout).contains("wrote draws 1..=1"),
        "{}",
        text(&drawn.stdout)
    );
    assert!(std::fs::read(dir.join("evaluation_draws.parquet")).unwrap() != draws);
    let analysed = channel(&runs, &out);
    assert!(analysed.status.success(), "{}", stderr(&analysed));
    assert!(
        text(&analysed.stdout).contains(": analysed ("),
        "{}",
        text(&analysed.stdout)
    );
    assert!(std::fs::read(out.join("channel.parquet")).unwrap() != rows);
}

#[test]
fn an_out_of_range_float_is_printed_short() {
    let config = configs().join("bilateral.toml");
    let output = trainer(&[
        "--config",
        path(&config),
        "--set",
        "energy_lambda=1e300",
        "--dry-run",
    ]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    let err = stderr(&output);
    assert!(
        err.contains("`energy_lambda` = 1e300 is out of range"),
        "{err}"
    );
    assert!(err.len() < 300, "{err}");
}

#[test]
fn out_under_a_file_is_a_usage_error() {
    let scratch = Scratch::new("hostile", "out-under-file");
    let file = scratch.path("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let under: PathBuf = file.join("sub");
    let mut args = vec![
        "--config".to_string(),
        configs().join("bilateral.toml").display().to_string(),
        "--out".to_string(),
        under.display().to_string(),
    ];
    args.extend(TINY.iter().map(|s| s.to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let output = trainer(&args);
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("is a file, not a directory"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn every_landed_finished_run_still_opens_and_verifies() {
    // The runs under results/ were written by builds from before the config binding (and some
    // before checksums): each must still open, and those with a checksum must verify.
    let results = configs().join("../results");
    let mut opened = 0;
    for dir in trainer::finished::finished_run_dirs(&results).unwrap() {
        let run = FinishedRun::open(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        let best = std::fs::read(dir.join("best.safetensors")).unwrap();
        let has_checksum = safetensors::SafeTensors::read_metadata(&best)
            .unwrap()
            .1
            .metadata()
            .as_ref()
            .is_some_and(|m| m.contains_key(trainer::integrity::CHECKSUM_KEY));
        assert_eq!(run.verified, has_checksum, "{}", dir.display());
        opened += 1;
    }
    assert!(opened >= 100, "only {opened} landed finished runs");
}
