//! What a sweep must do, checked against the `trainer` binary itself:
//!
//! 1. `sweep --list` of the paper sweep (configs/sweeps/paper.toml) prints exactly the 960 runs of
//!    docs/protocol.md §4 on stdout, one line each, with distinct run ids, and nothing else there; the set
//!    of settings is compared with the grid written out by hand below.
//! 2. `sweep --index N` trains the run named on the N-th `--list` line (and nothing else), and an index
//!    past the end is refused; `sweep --status` says of each run what a start would do with it
//!    (finished, resumes, trains from 0, not started, conflict) and writes nothing.
//! 3. A local `sweep --jobs 2` whose parent is killed mid-run, then restarted, completes every run
//!    exactly once: every run ends with a final status, metrics and a complete learning curve; no run
//!    validates "update 0" twice (which a second start from scratch would do: the logs of both sweeps
//!    are counted); the interrupted run resumes from its checkpoint and its results equal, bit for
//!    bit, those of the same run trained without interruption; no lock or temporary file is left,
//!    and a stale lock left in a finished run is cleared by the next sweep.
//!
//! Runs here use tiny sweeps written into a temporary folder (batch 8, 20-step trials), so the whole
//! file takes seconds. The longer smoke-sweep version is `scripts/sweep_interrupt_test.sh`.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use analysis::{read_parquet, CurveRow, MetricsRow};
use experiment::{RunPaths, RunStatus};

mod common;
use common::{trainer_command, Scratch};

/// Updates per run in the interrupt test's sweep (`max_updates`). A tiny run trains ~200 updates
/// a second on an idle core, and a worker notices its parent's death up to a second late, so the
/// run must be several seconds long to be still training then (at 80 updates the whole run could
/// finish first, and the test failed on an idle machine).
const INTERRUPT_MAX_UPDATES: u32 = 1000;
/// Updates between validations in the interrupt test's sweep (`validate_every`).
const INTERRUPT_VALIDATE_EVERY: u32 = 25;
/// The sweep's parent is killed once some run has checkpointed a validation in 1..=this update, so
/// that the run is still training when its worker notices (within about a second).
const INTERRUPT_BY_UPDATE: u32 = 50;
/// How long any one phase of a test may take before it is declared hung.
const PHASE_TIMEOUT: Duration = Duration::from_secs(180);
/// How long workers may outlive their killed parent (they check for it every second).
const ORPHAN_TIMEOUT: Duration = Duration::from_secs(10);

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run_to_end(mut command: Command) -> Output {
    command.output().expect("the trainer binary starts")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8(bytes.to_vec()).expect("utf-8 output")
}

/// One parsed `--list` line: `index \t run_id \t key=value key=value ...`.
#[derive(Debug, Clone)]
struct ListLine {
    index: usize,
    run_id: String,
    overrides: BTreeMap<String, String>,
}

fn parse_list(stdout: &str) -> Vec<ListLine> {
    stdout
        .lines()
        .map(|line| {
            let fields: Vec<&str> = line.split('\t').collect();
            assert_eq!(
                fields.len(),
                3,
                "a list line has 3 tab-separated fields: {line:?}"
            );
            let overrides = fields[2]
                .split(' ')
                .filter(|s| !s.is_empty())
                .map(|kv| {
                    let (k, v) = kv
                        .split_once('=')
                        .unwrap_or_else(|| panic!("`{kv}` in {line:?}"));
                    (k.to_string(), v.to_string())
                })
                .collect();
            ListLine {
                index: fields[0]
                    .parse()
                    .unwrap_or_else(|_| panic!("index in {line:?}")),
                run_id: fields[1].to_string(),
                overrides,
            }
        })
        .collect()
}

fn list(sweep: &Path) -> (Vec<ListLine>, String) {
    let output = run_to_end(trainer_command(&[
        "sweep",
        "--config",
        sweep.to_str().unwrap(),
        "--list",
    ]));
    assert!(
        output.status.success(),
        "--list failed: {}",
        text(&output.stderr)
    );
    (parse_list(&text(&output.stdout)), text(&output.stderr))
}

/// A run's setting as the paper grid states it: (model, δ, λ, k, seed).
type Setting = (String, Option<u32>, String, String, u64);

#[test]
fn paper_sweep_lists_960_distinct_runs_on_stdout_only() {
    let paper = workspace_root().join("configs/sweeps/paper.toml");
    let (lines, stderr) = list(&paper);
    assert_eq!(
        lines.len(),
        960,
        "docs/protocol.md §4: 4 λ × 4 k × 10 seeds × 6 variants"
    );
    for (i, line) in lines.iter().enumerate() {
        assert_eq!(line.index, i, "lines are numbered 0.. in order");
    }
    let ids: BTreeSet<&str> = lines.iter().map(|l| l.run_id.as_str()).collect();
    assert_eq!(ids.len(), 960, "run ids are distinct");

    // The grid of docs/protocol.md §4, written out independently of the sweep file (TOML
    // spellings).
    let variants: [(&str, Option<u32>); 6] = [
        ("monolithic", None),
        ("bilateral", None),
        ("bilateral_cc", Some(0)),
        ("bilateral_cc", Some(5)),
        ("bilateral_cc", Some(10)),
        ("bilateral_cc", Some(20)),
    ];
    let lambdas = ["0.0", "0.0001", "0.001", "0.01"];
    let ks = ["0.0", "0.05", "0.1", "0.2"];
    let mut expected: BTreeSet<Setting> = BTreeSet::new();
    for (model, delay) in variants {
        for lambda in lambdas {
            for k in ks {
                for seed in 0..10 {
                    expected.insert((model.to_string(), delay, lambda.into(), k.into(), seed));
                }
            }
        }
    }
    assert_eq!(expected.len(), 960);
    let mut listed: BTreeSet<Setting> = BTreeSet::new();
    for line in &lines {
        let o = &line.overrides;
        let model = o["model"].trim_matches('"').to_string();
        let delay = o.get("delay_steps").map(|d| d.parse::<u32>().unwrap());
        let lambda: f64 = o["energy_lambda"].parse().unwrap();
        let k: f64 = o["noise_k"].parse().unwrap();
        let seed: u64 = o["seed"].parse().unwrap();
        // The run id names its setting: model, delay, λ, k and seed, then a hash of the config.
        let delay_part = delay.map(|d| format!("-d{d}")).unwrap_or_default();
        let prefix = format!("{model}{delay_part}-lam{lambda}-k{k}-seed{seed}-");
        assert!(
            line.run_id.starts_with(&prefix),
            "run id {} does not start with {prefix}",
            line.run_id
        );
        // Normalise the values to the spellings above (1e-4 and 0.0001 are the same number).
        let spell = |x: f64, table: &[&str]| {
            table
                .iter()
                .find(|s| s.parse::<f64>().unwrap() == x)
                .unwrap_or_else(|| panic!("{x} is not on the grid {table:?}"))
                .to_string()
        };
        assert!(
            listed.insert((model, delay, spell(lambda, &lambdas), spell(k, &ks), seed)),
            "line {} repeats a setting",
            line.index
        );
    }
    assert_eq!(listed, expected, "the listed settings are exactly the grid");

    // stdout holds the runs only: the count goes to stderr, and no run line does.
    assert!(stderr.contains("960 runs"), "stderr: {stderr}");
    for id in ids {
        assert!(!stderr.contains(id), "stderr mentions run {id}");
    }
}

/// Writes a sweep of tiny runs (seconds each): batch 8, 16 validation trials, 20-step
/// trials, patience 1000 (no early stop), the four model variants (monolithic, bilateral, channel at δ = 0 and 5) outermost and
/// `ks` (a TOML array) as the `noise_k` grid.
fn write_tiny_sweep(path: &Path, max_updates: u32, validate_every: u32, ks: &str) {
    let text = format!(
        "[set]\nbatch_size = 8\nvalidation_trials = 16\nmax_updates = {max_updates}\n\
         validate_every = {validate_every}\npatience = 1000\nreach_steps = 20\nhold_steps = 20\n\n\
         [grid]\nnoise_k = {ks}\n\n\
         [[variant]]\nmodel = \"monolithic\"\n\n\
         [[variant]]\nmodel = \"bilateral\"\n\n\
         [[variant]]\nmodel = \"bilateral_cc\"\ndelay_steps = 0\n\n\
         [[variant]]\nmodel = \"bilateral_cc\"\ndelay_steps = 5\n"
    );
    std::fs::write(path, text).unwrap();
}

/// A scratch folder for `case` holding `tiny.toml`, a sweep of 8 runs (4 variants × k = 0, 0.1) of
/// 2 updates, validated every update, and the sweep's `--list` lines.
fn eight_tiny_runs(case: &str) -> (Scratch, PathBuf, Vec<ListLine>) {
    let scratch = Scratch::new("sweep-test", case);
    let sweep = scratch.path("tiny.toml");
    write_tiny_sweep(&sweep, 2, 1, "[0.0, 0.1]");
    let (lines, _) = list(&sweep);
    (scratch, sweep, lines)
}

fn subdirectories(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .map(|e| e.unwrap())
                .filter(|e| e.file_type().unwrap().is_dir())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

#[test]
fn index_runs_the_run_of_the_same_list_line() {
    let (scratch, sweep, lines) = eight_tiny_runs("index");
    assert_eq!(lines.len(), 8, "4 variants × 2 noise levels");
    // Variants outermost, the grid innermost: line 3 is the bilateral model at k = 0.1, line 6 the
    // channel model with δ = 5 at k = 0.
    let out = scratch.path("runs");
    for (n, model, delay, k) in [
        (3, "bilateral", None, "0.1"),
        (6, "bilateral_cc", Some(5), "0.0"),
    ] {
        let line = &lines[n];
        assert_eq!(line.overrides["model"], format!("\"{model}\""));
        assert_eq!(
            line.overrides.get("delay_steps").map(String::as_str),
            delay.map(|_| "5")
        );
        assert_eq!(line.overrides["noise_k"], k);
        // A temporary file left by a writer killed mid-write (named as experiment::temporary_path
        // names them, with a pid that cannot be alive) is removed when the run starts.
        let stale = RunPaths::new(&out, &line.run_id)
            .dir
            .join("checkpoint.safetensors.4194304999.tmp");
        std::fs::create_dir_all(stale.parent().unwrap()).unwrap();
        std::fs::write(&stale, b"torn").unwrap();
        let output = sweep_mode(&sweep, &["--index", &n.to_string()], &out);
        assert!(output.status.success(), "{}", text(&output.stderr));
        let stderr = text(&output.stderr);
        assert!(
            stderr.contains(&format!("run {n} {}: done", line.run_id)),
            "stderr: {stderr}"
        );
        // The run's directory holds the config of line n.
        let config = std::fs::read_to_string(RunPaths::new(&out, &line.run_id).config()).unwrap();
        let k_value: f64 = k.parse().unwrap();
        assert!(
            config.contains(&format!("model = \"{model}\"\n")),
            "{config}"
        );
        assert!(
            config.contains(&format!("noise_k = {k_value:?}\n")),
            "{config}"
        );
        if let Some(d) = delay {
            assert!(config.contains(&format!("delay_steps = {d}\n")), "{config}");
        }
        assert_eq!(
            RunPaths::new(&out, &line.run_id).read_status().unwrap(),
            Some(RunStatus::Done)
        );
        assert!(!stale.exists(), "stale temporary {} kept", stale.display());
    }
    // Only those two runs were made.
    let mut want = vec![lines[3].run_id.clone(), lines[6].run_id.clone()];
    want.sort();
    assert_eq!(subdirectories(&out), want);

    // Past the end: refused, naming the sweep's size, and nothing is created.
    let output = sweep_mode(&sweep, &["--index", "8"], &out);
    // A usage error (exit code 2), not "corrupt saved state".
    assert_eq!(output.status.code(), Some(2), "{}", text(&output.stderr));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("out of range") && stderr.contains("8 runs"),
        "{stderr}"
    );
    assert!(!stderr.contains("corrupt"), "{stderr}");
    assert_eq!(subdirectories(&out).len(), 2);
}

/// `trainer sweep --config SWEEP MODE… --out OUT`, run to its end.
fn sweep_mode(sweep: &Path, mode: &[&str], out: &Path) -> Output {
    let mut args = vec!["sweep", "--config", sweep.to_str().unwrap()];
    args.extend_from_slice(mode);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    run_to_end(trainer_command(&args))
}

/// `sweep --status` over `out`: the state column of each run line, by index.
fn status_of(sweep: &Path, out: &Path) -> (Vec<String>, String) {
    let output = sweep_mode(sweep, &["--status"], out);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let states = text(&output.stdout)
        .lines()
        .enumerate()
        .map(|(n, line)| {
            let fields: Vec<&str> = line.split('\t').collect();
            assert_eq!(fields.len(), 3, "{line}");
            assert_eq!(fields[0], n.to_string(), "{line}");
            fields[2].to_string()
        })
        .collect();
    (states, text(&output.stderr))
}

/// Every file under `dir` with its bytes, for "writes nothing" checks.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    files_named(dir, |_| true)
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

#[test]
fn status_reports_what_a_start_would_do_and_writes_nothing() {
    let (scratch, sweep, lines) = eight_tiny_runs("status");
    let out = scratch.path("runs");
    let (states, summary) = status_of(&sweep, &out);
    assert_eq!(states, vec!["not started"; 8]);
    assert!(summary.contains("8 runs: 8 not started"), "{summary}");
    for n in ["1", "2", "3", "4"] {
        let output = sweep_mode(&sweep, &["--index", n], &out);
        assert!(output.status.success(), "{}", text(&output.stderr));
    }
    let paths = |n: usize| RunPaths::new(&out, &lines[n].run_id);
    // 2: its metrics lost; 3: back to running with its checkpoint; 4: its checkpoint lost too;
    // 5: a directory holding another config.
    std::fs::remove_file(paths(2).metrics()).unwrap();
    paths(3).write_status(RunStatus::Running).unwrap();
    paths(4).write_status(RunStatus::Running).unwrap();
    std::fs::remove_file(paths(4).checkpoint()).unwrap();
    std::fs::create_dir_all(&paths(5).dir).unwrap();
    std::fs::write(paths(5).config(), "model = \"monolithic\"\n").unwrap();
    let before = snapshot(&out);
    let (states, summary) = status_of(&sweep, &out);
    assert_eq!(states[0], "not started");
    assert_eq!(states[1], "finished (done)");
    assert_eq!(
        states[2],
        "incomplete (status done but no readable metrics.parquet)"
    );
    assert_eq!(states[3], "resumes from its checkpoint");
    assert_eq!(states[4], "started, no checkpoint: trains from update 0");
    assert_eq!(states[5], "conflict: its directory holds another config");
    assert!(summary.contains("8 runs: "), "{summary}");
    assert!(summary.contains("1 finished"), "{summary}");
    assert!(summary.contains("3 not started"), "{summary}");
    assert_eq!(snapshot(&out), before, "--status changed a file");
}

fn wait_bounded(child: &mut Child, what: &str) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > PHASE_TIMEOUT {
            let _ = child.kill();
            panic!("{what} did not finish within {PHASE_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn spawn_sweep(sweep: &Path, out: &Path, log: &Path) -> Child {
    trainer_command(&[
        "sweep",
        "--config",
        sweep.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ])
    .stdout(Stdio::null())
    .stderr(File::create(log).unwrap())
    .spawn()
    .expect("the trainer binary starts")
}

/// The highest update in a run's `curves.parquet`, if the run exists and has one.
fn curve_progress(paths: &RunPaths) -> Option<u32> {
    read_parquet::<CurveRow>(&paths.curves())
        .ok()?
        .iter()
        .map(|r| r.update)
        .max()
}

/// Whether process `pid` exists (`/proc/<pid>`): stricter than the run lock, which treats an
/// exited but unreaped worker (a zombie) as dead; waiting for the reap keeps the test's phases
/// apart.
fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Every file under `dir` whose name satisfies `bad`.
fn files_named(dir: &Path, bad: impl Fn(&str) -> bool) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let entry = entry.unwrap();
            if entry.file_type().unwrap().is_dir() {
                stack.push(entry.path());
            } else if bad(&entry.file_name().to_string_lossy()) {
                found.push(entry.path());
            }
        }
    }
    found
}

/// Distance between two doubles in units in the last place (`u64::MAX` across signs or for NaN).
fn ulps(a: f64, b: f64) -> u64 {
    if a.is_nan() || b.is_nan() || a.is_sign_negative() != b.is_sign_negative() {
        return if a == b { 0 } else { u64::MAX };
    }
    a.to_bits().abs_diff(b.to_bits())
}

/// Asserts that two learning curves agree row by row: identity columns and the update exactly, every
/// loss, rate and energy to within `max_ulps` units in the last place, `wall_seconds` (the one
/// non-reproducible column) ignored.
fn assert_curves_agree(resumed: &[CurveRow], one_go: &[CurveRow], max_ulps: u64) {
    assert_eq!(resumed.len(), one_go.len(), "curve lengths");
    for (a, b) in resumed.iter().zip(one_go) {
        assert_eq!(a.key, b.key);
        assert_eq!(a.update, b.update);
        let pairs = [
            ("train_reach_loss", a.train_reach_loss, b.train_reach_loss),
            ("train_hold_loss", a.train_hold_loss, b.train_hold_loss),
            ("val_reach_loss", a.val_reach_loss, b.val_reach_loss),
            ("val_hold_loss", a.val_hold_loss, b.val_hold_loss),
            ("val_loss", a.val_loss, b.val_loss),
            ("val_success_rate", a.val_success_rate, b.val_success_rate),
            ("energy", a.energy, b.energy),
        ];
        for (name, x, y) in pairs {
            match (x, y) {
                (None, None) => {}
                (Some(x), Some(y)) => assert!(
                    ulps(x, y) <= max_ulps,
                    "update {}: {name} {x:e} (resumed) vs {y:e} (in one go): {} ulps",
                    a.update,
                    ulps(x, y)
                ),
                _ => panic!("update {}: {name} is {x:?} (resumed) vs {y:?}", a.update),
            }
        }
    }
}

#[test]
fn interrupted_local_sweep_completes_every_run_exactly_once() {
    let scratch = Scratch::new("sweep-test", "interrupt");
    let sweep = scratch.path("tiny.toml");
    write_tiny_sweep(
        &sweep,
        INTERRUPT_MAX_UPDATES,
        INTERRUPT_VALIDATE_EVERY,
        "[0.1]",
    );
    let (lines, _) = list(&sweep);
    assert_eq!(lines.len(), 4);
    let out = scratch.path("runs");
    let paths: Vec<RunPaths> = lines
        .iter()
        .map(|l| RunPaths::new(&out, &l.run_id))
        .collect();

    // 1. Start the sweep and kill its parent once some run is early in training: status `running`
    //    with a checkpointed validation after update 0.
    let first_log = scratch.path("first.log");
    let mut parent = spawn_sweep(&sweep, &out, &first_log);
    let start = Instant::now();
    loop {
        let early = paths.iter().any(|p| {
            p.read_status() == Ok(Some(RunStatus::Running))
                && curve_progress(p).is_some_and(|u| (1..=INTERRUPT_BY_UPDATE).contains(&u))
        });
        if early {
            break;
        }
        if let Some(status) = parent.try_wait().unwrap() {
            panic!("the sweep ended ({status}) before any run was seen mid-training");
        }
        assert!(
            start.elapsed() < PHASE_TIMEOUT,
            "no run reached mid-training"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    parent.kill().unwrap();
    parent.wait().unwrap();

    // 2. Its workers notice and stop: wait until no process holding a run's lock exists any more
    //    (exited workers are reaped by init, which here can take a couple of seconds).
    let start = Instant::now();
    loop {
        let holders: Vec<u32> = paths
            .iter()
            .filter_map(|p| std::fs::read_to_string(p.dir.join("lock")).ok())
            .filter_map(|t| t.split_whitespace().next()?.parse().ok())
            .filter(|&pid| alive(pid))
            .collect();
        if holders.is_empty() {
            break;
        }
        assert!(
            start.elapsed() < ORPHAN_TIMEOUT,
            "workers {holders:?} outlived their parent by {ORPHAN_TIMEOUT:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let finished_before: Vec<bool> = paths
        .iter()
        .map(|p| matches!(p.read_status(), Ok(Some(s)) if s.is_finished()))
        .collect();
    // The runs cut off mid-training, with the update of their last checkpointed validation.
    let interrupted: Vec<(usize, u32)> = paths
        .iter()
        .enumerate()
        .filter(|(i, _)| !finished_before[*i])
        .filter_map(|(i, p)| curve_progress(p).filter(|&u| u > 0).map(|u| (i, u)))
        .collect();
    assert!(
        !interrupted.is_empty(),
        "no run was cut off mid-training: {finished_before:?}"
    );

    // 3. Restart to the end.
    let second_log = scratch.path("second.log");
    let mut again = spawn_sweep(&sweep, &out, &second_log);
    let status = wait_bounded(&mut again, "the restarted sweep");
    let first = std::fs::read_to_string(&first_log).unwrap();
    let second = std::fs::read_to_string(&second_log).unwrap();
    assert!(status.success(), "restarted sweep failed:\n{second}");
    let skipped = finished_before.iter().filter(|f| **f).count();
    assert!(
        second.contains(&format!("4 runs, {skipped} finished already")),
        "{second}"
    );

    // 4. Every run finished once.
    let expected_updates: Vec<u32> = (0..=INTERRUPT_MAX_UPDATES)
        .step_by(INTERRUPT_VALIDATE_EVERY as usize)
        .collect();
    for ((line, p), was_finished) in lines.iter().zip(&paths).zip(&finished_before) {
        let id = &line.run_id;
        assert_eq!(p.read_status().unwrap(), Some(RunStatus::Done), "{id}");
        let metrics = read_parquet::<MetricsRow>(&p.metrics()).unwrap();
        assert!(!metrics.is_empty(), "{id}: no metrics rows");
        assert!(metrics
            .iter()
            .all(|r| &r.key.run_id == id && r.status == RunStatus::Done));
        let updates: Vec<u32> = read_parquet::<CurveRow>(&p.curves())
            .unwrap()
            .iter()
            .map(|r| r.update)
            .collect();
        assert_eq!(
            updates, expected_updates,
            "{id}: one curve row per validation"
        );
        // A start from scratch validates the untrained controller ("update 0"), checkpoints it,
        // then logs it; a resumed run does not. A worker killed between that checkpoint and the
        // log line leaves no line, and its run then resumes "at update 0". Exactly one of those
        // over both sweeps: trained from scratch once.
        let update_zero = format!("{id}: update 0 val");
        let resumed_at_zero = format!("{id}: resuming at update 0\n");
        let starts = [&update_zero, &resumed_at_zero]
            .iter()
            .map(|line| {
                first.matches(line.as_str()).count() + second.matches(line.as_str()).count()
            })
            .sum::<usize>();
        assert_eq!(starts, 1, "{id} started from scratch {starts} times");
        if *was_finished {
            assert!(
                !second.contains(id.as_str()),
                "{id} was finished yet run again"
            );
        }
    }
    // `curves.parquet` is written just before the checkpoint at each validation, so a run cut off
    // between the two resumes one validation before its curve's last row.
    for &(i, curve_end) in &interrupted {
        let resumed = format!("{}: resuming at update ", lines[i].run_id);
        let resumed_at: Option<u32> = second
            .split(&resumed)
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|n| n.parse().ok());
        match resumed_at {
            Some(at) => assert!(
                at == curve_end || at + INTERRUPT_VALIDATE_EVERY == curve_end,
                "{} resumed at update {at}; its curve ended at {curve_end}",
                lines[i].run_id
            ),
            // A checkpoint still at update 0 resumes silently (and validates update 0 no more).
            None => assert_eq!(
                curve_end, INTERRUPT_VALIDATE_EVERY,
                "no `{resumed}` line in:\n{second}"
            ),
        }
    }

    // 5. Nothing left behind: no lock, no temporary file.
    let leftovers = files_named(&out, |n| n == "lock" || n.ends_with(".tmp"));
    assert!(leftovers.is_empty(), "left behind: {leftovers:?}");

    // A worker stopped between writing a run's final status and releasing its lock leaves a stale
    // lock in a finished run; a sweep that skips that run clears it (seen in the smoke-sweep
    // version of this test). A pid above the kernel's pid_max (2^22) cannot be alive.
    let stale = paths[0].dir.join("lock");
    std::fs::write(&stale, "4194304999\n").unwrap();
    let third_log = scratch.path("third.log");
    let mut third = spawn_sweep(&sweep, &out, &third_log);
    assert!(wait_bounded(&mut third, "the sweep of finished runs").success());
    let third = std::fs::read_to_string(&third_log).unwrap();
    assert!(third.contains("4 runs, 4 finished already"), "{third}");
    assert!(!stale.exists(), "the stale lock of a finished run was kept");

    // 6. The interrupted runs' results equal those of the same runs trained in one go.
    let reference = scratch.path("reference");
    for &(i, _) in &interrupted {
        let output = sweep_mode(&sweep, &["--index", &i.to_string()], &reference);
        assert!(output.status.success(), "{}", text(&output.stderr));
        let one_go = RunPaths::new(&reference, &lines[i].run_id);
        assert_eq!(
            read_parquet::<MetricsRow>(&paths[i].metrics()).unwrap(),
            read_parquet::<MetricsRow>(&one_go.metrics()).unwrap(),
            "metrics of the resumed run {} differ from an uninterrupted run",
            lines[i].run_id
        );
        // The curve rows recorded before the interruption come back from the checkpoint's JSON
        // progress record; with serde_json's `float_roundtrip` (commit b94c366) they are exact.
        // Before it they differed by 1 ulp (val_hold_loss 9.519034996628761e-3 read back as
        // 9.51903499662876e-3), which this comparison caught.
        assert_curves_agree(
            &read_parquet::<CurveRow>(&paths[i].curves()).unwrap(),
            &read_parquet::<CurveRow>(&one_go.curves()).unwrap(),
            0,
        );
    }
}
