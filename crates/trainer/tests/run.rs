//! End-to-end runs of the trainer binary: the smoke config learns, a killed run
//! resumes to the same results bit for bit, the same seed gives the same files and another seed
//! different ones, and malformed configs are refused with the key or path named and nothing
//! written.

use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::Duration;

use analysis::{read_parquet, CurveRow};

mod common;
use common::{
    assert_no_leftovers, assert_same_files, configs, curve_values, run_dir,
    spawn_until_validations, tiny_train, trainer, trainer_command, RESULTS, TINY,
};

/// A finished tiny `bilateral` run under `out` at `seed`, and its directory.
fn tiny_run(out: &Path, seed: &str) -> PathBuf {
    common::tiny_run("bilateral.toml", seed, out, &[])
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trainer-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn curve(dir: &Path) -> Vec<CurveRow> {
    read_parquet::<CurveRow>(&dir.join("curves.parquet")).unwrap()
}

fn bytes(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn smoke_learns_and_a_killed_run_resumes_bit_for_bit() {
    let smoke = configs().join("smoke.toml");
    let smoke = smoke.to_str().unwrap();

    // Uninterrupted.
    let whole = scratch("whole");
    let out = trainer(&["--config", smoke, "--out", whole.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let whole_dir = run_dir(&whole);
    assert_eq!(
        std::fs::read_to_string(whole_dir.join("status")).unwrap(),
        "done\n"
    );

    // Both tasks' validation losses fall over the smoke run.
    let rows = curve(&whole_dir);
    let (first, last) = (rows.first().unwrap(), rows.last().unwrap());
    assert_eq!(first.update, 0);
    assert!(rows.len() >= 3, "{} validations", rows.len());
    for (name, before, after) in [
        ("reach", first.val_reach_loss, last.val_reach_loss),
        ("hold", first.val_hold_loss, last.val_hold_loss),
    ] {
        let (before, after) = (before.unwrap(), after.unwrap());
        assert!(
            after < before,
            "validation {name} loss rose: {before} -> {after}"
        );
    }

    // Killed after its second validation (mid-chunk of updates), then restarted.
    let killed = scratch("killed");
    let mut child = spawn_until_validations(
        trainer_command(&["--config", smoke, "--out", killed.to_str().unwrap()]),
        Stdio::null(),
        &killed,
        2,
    );
    std::thread::sleep(Duration::from_millis(700));
    child.kill().unwrap();
    child.wait().unwrap();
    let killed_dir = run_dir(&killed);
    assert_eq!(
        std::fs::read_to_string(killed_dir.join("status")).unwrap(),
        "running\n"
    );
    let out = trainer(&["--config", smoke, "--out", killed.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    assert_same_files(&whole_dir, &killed_dir, RESULTS);
    assert_eq!(curve_values(&whole_dir), curve_values(&killed_dir));
    assert_no_leftovers(&killed_dir);

    // A finished run is skipped.
    let out = trainer(&["--config", smoke, "--out", whole.to_str().unwrap()]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("already finished"));

    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&killed);
}

#[test]
fn same_seed_same_files_other_seed_other_numbers() {
    let (a, b, c) = (scratch("seed-a"), scratch("seed-b"), scratch("seed-c"));
    let (da, db, dc) = (tiny_run(&a, "3"), tiny_run(&b, "3"), tiny_run(&c, "4"));
    assert_eq!(da.file_name(), db.file_name());
    assert_ne!(da.file_name(), dc.file_name());
    assert_same_files(&da, &db, &["metrics.parquet"]);
    assert_eq!(curve_values(&da), curve_values(&db));
    let metrics = |d: &Path| {
        read_parquet::<analysis::MetricsRow>(&d.join("metrics.parquet"))
            .unwrap()
            .into_iter()
            .map(|r| (r.energy, r.endpoint_error_m, r.hold_variance_m2))
            .collect::<Vec<_>>()
    };
    let (ma, mc) = (metrics(&da), metrics(&dc));
    assert_eq!(ma.len(), mc.len());
    assert!(
        ma.iter().zip(&mc).all(|(x, y)| x != y),
        "seed 4 repeated seed 3's numbers"
    );
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_changed_config_in_the_same_run_dir_is_refused() {
    let out = scratch("conflict");
    let dir = tiny_run(&out, "0");
    // Forge a different config at the same run id (as if the id scheme had collided).
    let mut text = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    text = text.replace("patience = 10", "patience = 11");
    std::fs::write(dir.join("config.toml"), text).unwrap();
    let output = tiny_train("bilateral.toml", "0", &out, &[]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("another config") && stderr.contains("patience"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn malformed_configs_are_refused_with_the_key_or_path_and_nothing_is_written() {
    let inputs = scratch("bad-inputs");
    std::fs::create_dir_all(&inputs).unwrap();
    let cases: &[(&str, &str, &str)] = &[
        ("unknown-model.toml", "model = \"transformer\"\n", "`model`"),
        (
            "negative-noise.toml",
            "model = \"bilateral\"\nnoise_k = -0.1\n",
            "`noise_k`",
        ),
        (
            "delay-on-monolithic.toml",
            "model = \"monolithic\"\ndelay_steps = 5\n",
            "`delay_steps`",
        ),
        (
            "typo.toml",
            "model = \"bilateral\"\nnoise_kk = 0.1\n",
            "`noise_kk`",
        ),
        (
            "not-toml.toml",
            "model = bilateral\n[[[\n",
            "not valid TOML",
        ),
    ];
    for (file, text, needle) in cases {
        let path = inputs.join(file);
        std::fs::write(&path, text).unwrap();
        let out = inputs.join(format!("{file}.out"));
        let output = trainer(&[
            "--config",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!output.status.success(), "{file} was accepted");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains(needle), "{file}: {stderr}");
        assert!(!out.exists(), "{file}: something was written");
    }
    let missing = inputs.join("does-not-exist.toml");
    let output = trainer(&["--config", missing.to_str().unwrap(), "--dry-run"]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("does-not-exist.toml"));
    let output = trainer(&["--set", "noise_k=-1", "--dry-run"]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("`noise_k`"));
    let _ = std::fs::remove_dir_all(&inputs);
}

#[test]
fn dry_run_prints_the_parameter_count_and_writes_nothing() {
    let out = scratch("dry");
    for (config, count) in [
        ("monolithic.toml", 64_524),
        ("bilateral.toml", 39_948),
        ("bilateral_cc.toml", 72_716),
    ] {
        let path = configs().join(config);
        let output = trainer(&[
            "--config",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--dry-run",
        ]);
        assert!(output.status.success());
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(
            stdout.lines().any(|l| l == format!("parameters = {count}")),
            "{config}: {stdout}"
        );
        assert!(stdout.lines().any(|l| l.starts_with("model = ")));
    }
    assert!(!out.exists());
}

/// `--extend-from`: a run capped at 4 updates, extended to 8, equals a run trained with the cap of
/// 8 from the start (metrics and best parameters byte for byte, curves but for the wall clock); a
/// run with no shorter counterpart trains from the start; an unfinished counterpart, or one whose
/// cap is not a multiple of `validate_every`, is refused and nothing is trained.
#[test]
fn extend_from_a_shorter_run_equals_training_with_the_higher_cap() {
    let (short, extended, whole) = (
        scratch("ext-short"),
        scratch("ext-long"),
        scratch("ext-whole"),
    );
    let config = configs().join("bilateral.toml");
    let config = config.to_str().unwrap();
    let args = |out: &Path, cap: &'static str, extra: &[&str]| -> Output {
        let mut args = vec!["--config", config, "--out", out.to_str().unwrap()];
        args.extend_from_slice(TINY);
        args.extend_from_slice(&["--set", cap]);
        args.extend_from_slice(extra);
        trainer(&args)
    };
    let ok = |output: Output| {
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        String::from_utf8_lossy(&output.stderr).into_owned()
    };
    ok(args(&short, "max_updates=4", &[]));
    let short_dir = run_dir(&short);
    let short_files: Vec<Vec<u8>> = [
        "metrics.parquet",
        "checkpoint.safetensors",
        "best.safetensors",
    ]
    .iter()
    .map(|f| bytes(&short_dir.join(f)))
    .collect();
    let from = short.to_str().unwrap();
    let stderr = ok(args(&extended, "max_updates=8", &["--extend-from", from]));
    assert!(
        stderr.contains("extending") && stderr.contains("resuming at update 4"),
        "{stderr}"
    );
    ok(args(&whole, "max_updates=8", &[]));
    let (e, w) = (run_dir(&extended), run_dir(&whole));
    assert_eq!(e.file_name(), w.file_name());
    assert_ne!(e.file_name(), short_dir.file_name());
    assert_same_files(&e, &w, RESULTS);
    assert_eq!(curve_values(&e), curve_values(&w));
    assert_eq!(curve(&e).last().unwrap().update, 8);
    let marker = std::fs::read_to_string(e.join("extended_from")).unwrap();
    assert!(
        marker.contains(from) && marker.contains("max_updates = 4"),
        "{marker}"
    );
    // the shorter run is left as it was
    for (f, before) in [
        "metrics.parquet",
        "checkpoint.safetensors",
        "best.safetensors",
    ]
    .iter()
    .zip(&short_files)
    {
        assert!(
            bytes(&short_dir.join(f)) == *before,
            "{f} of the source changed"
        );
    }

    // No shorter run of another seed: trained from the start, with a note.
    let other = scratch("ext-other");
    let stderr = ok(args(
        &other,
        "max_updates=8",
        &["--extend-from", from, "--seed", "5"],
    ));
    assert!(stderr.contains("training from the start"), "{stderr}");
    assert!(!run_dir(&other).join("extended_from").exists());

    // A cap that is not a multiple of validate_every (2): refused, nothing trained.
    let odd = scratch("ext-odd");
    ok(args(&odd, "max_updates=3", &[]));
    let refused = scratch("ext-refused");
    let odd_from = odd.to_str().unwrap();
    let output = args(&refused, "max_updates=8", &["--extend-from", odd_from]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains("validate_every"),
        "{stderr}"
    );
    assert!(!run_dir(&refused).join("checkpoint.safetensors").exists());

    // An unfinished shorter run: refused.
    std::fs::write(short_dir.join("status"), "running\n").unwrap();
    let again = scratch("ext-again");
    let output = args(&again, "max_updates=8", &["--extend-from", from]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains("not finished"),
        "{stderr}"
    );
    for d in [short, extended, whole, other, odd, refused, again] {
        let _ = std::fs::remove_dir_all(d);
    }
}
