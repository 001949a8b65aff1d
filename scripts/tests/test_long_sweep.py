"""scripts/long_sweep.sh's `land` and `status`, on a throwaway repository and working copy.

Each test copies the script (and the scripts/lib it sources) into a fresh git repository under a
temporary directory, with a sweep name and a SWEEP_DIR of its own, and fakes the working copy's
run directories (their files are opaque bytes to `land`). Nothing here trains, builds or touches
a real sweep.

Run on its own: `pytest scripts/tests/test_long_sweep.py`.
"""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

CHECKOUT = Path(__file__).resolve().parents[2]
NAME = "t32_throwaway"
FINISHED = [
    "bilateral-lam0-k0-seed0-aaaaaaaaaaaa",
    "bilateral-lam0.001-k0.1-seed0-bbbbbbbbbbbb",
]
# The files `land` copies for a finished run (trajectories only for the λ = 0, k = 0, seed 0 runs).
RUN_FILES = [
    "config.toml",
    "status",
    "metrics.parquet",
    "curves.parquet",
    "best.safetensors",
]


def git(repo, *args):
    return subprocess.run(
        ["git", *args], cwd=repo, check=True, capture_output=True, text=True
    ).stdout


class Sweep:
    """A throwaway repository holding long_sweep.sh, and its sweep's working copy."""

    def __init__(self, tmp):
        self.repo = tmp / "repo"
        self.sweep_dir = tmp / "sweep"
        (self.repo / "scripts").mkdir(parents=True)
        shutil.copy(CHECKOUT / "scripts/long_sweep.sh", self.repo / "scripts")
        shutil.copytree(CHECKOUT / "scripts/lib", self.repo / "scripts/lib")
        (self.repo / "configs/sweeps").mkdir(parents=True)
        (self.repo / f"configs/sweeps/{NAME}.toml").write_text("# a throwaway sweep\n")
        git(self.repo, "init", "--quiet", "--initial-branch=main")
        git(self.repo, "config", "user.name", "test")
        git(self.repo, "config", "user.email", "test@example.invalid")
        git(self.repo, "config", "commit.gpgsign", "false")
        git(self.repo, "add", "-A")
        git(self.repo, "commit", "--quiet", "-m", "the script")
        runs = self.sweep_dir / "runs"
        runs.mkdir(parents=True)
        (self.sweep_dir / "COMMIT").write_text("0" * 40 + "\n")
        (self.sweep_dir / "sessions.log").write_text(
            "2026-01-01T00:00:00Z start (commit 0, host)\n"
            "2026-01-01T01:00:00Z stopped (by hand)\n"
        )
        (self.sweep_dir / "sweep.log").write_text("")
        ids = [*FINISHED, "bilateral-lam0.001-k0.2-seed0-cccccccccccc"]
        (self.sweep_dir / "runs.tsv").write_text(
            "".join(f"{i}\t{run_id}\t\n" for i, run_id in enumerate(ids))
        )
        for run_id in FINISHED:
            run = runs / run_id
            run.mkdir()
            for file in RUN_FILES:
                (run / file).write_bytes(f"{run_id} {file}\n".encode())
            (run / "status").write_text("early_stopped\n")
            (run / "trajectories.parquet").write_bytes(b"paths\n")
            (run / "checkpoint.safetensors").write_bytes(b"state\n")
        unfinished = runs / ids[2]
        unfinished.mkdir()
        (unfinished / "config.toml").write_text('model = "bilateral"\n')
        (unfinished / "status").write_text("running\n")
        (unfinished / "checkpoint.safetensors").write_bytes(b"half-trained\n")

    def run(self, *args, name=NAME):
        env = {**os.environ, "SWEEP_DIR": str(self.sweep_dir)}
        return subprocess.run(
            ["bash", "scripts/long_sweep.sh", name, *args],
            check=False,
            cwd=self.repo,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )

    def head(self):
        return git(self.repo, "rev-parse", "HEAD").strip()

    def committed(self, path):
        """The bytes of `path` in HEAD's tree, or None."""
        result = subprocess.run(
            ["git", "show", f"HEAD:{path}"],
            check=False,
            cwd=self.repo,
            capture_output=True,
        )
        return result.stdout if result.returncode == 0 else None

    def committed_files(self):
        return git(self.repo, "ls-tree", "-r", "--name-only", "HEAD").split()

    def landed(self, run_id):
        return f"results/{NAME}/runs/{run_id}"

    def assert_committed_as_working_copy(self):
        """HEAD holds each finished run with exactly the files land copies, equal to the working
        copy's."""
        for run_id in FINISHED:
            files = RUN_FILES + (
                ["trajectories.parquet"] if "-lam0-k0-seed0-" in run_id else []
            )
            prefix = self.landed(run_id) + "/"
            assert sorted(
                f[len(prefix) :] for f in self.committed_files() if f.startswith(prefix)
            ) == sorted(files)
            for file in files:
                want = (self.sweep_dir / "runs" / run_id / file).read_bytes()
                assert self.committed(f"{prefix}{file}") == want, f"{run_id}/{file}"


@pytest.fixture
def sweep(tmp_path):
    s = Sweep(tmp_path)
    first = s.run("land")
    assert first.returncode == 0, first.stderr
    s.assert_committed_as_working_copy()
    return s


def test_land_repairs_damaged_landed_runs_instead_of_committing_the_damage(sweep):
    a, b = (sweep.repo / sweep.landed(run_id) for run_id in FINISHED)
    (a / "best.safetensors").unlink()
    (b / "curves.parquet").write_bytes(b"\x00garbage")
    (b / "stray.txt").write_text("not written by land\n")
    result = sweep.run("land")
    assert result.returncode == 0, result.stderr
    for run_id in FINISHED:
        assert f"repairing {sweep.landed(run_id)}" in result.stdout, result.stdout
    # Repaired in the checkout as landed before: nothing of the damage is committed or left.
    sweep.assert_committed_as_working_copy()
    assert git(sweep.repo, "status", "--porcelain", "--untracked-files=all") == ""


def test_land_repairs_damage_that_was_committed(sweep):
    b = sweep.repo / sweep.landed(FINISHED[1])
    (b / "curves.parquet").write_bytes(b"\x00garbage")
    git(sweep.repo, "commit", "--quiet", "-am", "damage committed by hand")
    result = sweep.run("land")
    assert result.returncode == 0, result.stderr
    assert "+0 finished, 1 repaired" in result.stdout, result.stdout
    sweep.assert_committed_as_working_copy()


def test_land_refuses_a_stray_file_it_did_not_write_and_commits_nothing(sweep):
    before = sweep.head()
    stray = sweep.repo / f"results/{NAME}/runs/stray.txt"
    stray.write_text("not a run\n")
    result = sweep.run("land")
    assert result.returncode != 0, result.stdout
    assert "stray.txt" in result.stderr, result.stderr
    assert sweep.head() == before
    assert sweep.committed(f"results/{NAME}/runs/stray.txt") is None


def test_land_refuses_a_damaged_run_that_the_working_copy_cannot_restore(sweep):
    # A run landed earlier by another machine, absent here: damage to it is not land's to commit.
    other = sweep.repo / sweep.landed("bilateral-lam0.001-k0.4-seed1-dddddddddddd")
    other.mkdir()
    (other / "metrics.parquet").write_bytes(b"landed elsewhere\n")
    git(sweep.repo, "add", "-A")
    git(sweep.repo, "commit", "--quiet", "-m", "a run landed elsewhere")
    before = sweep.head()
    (other / "metrics.parquet").write_bytes(b"torn")
    result = sweep.run("land")
    assert result.returncode != 0, result.stdout
    assert "dddddddddddd/metrics.parquet" in result.stderr, result.stderr
    assert sweep.head() == before


def test_land_on_a_detached_head_is_refused(sweep):
    git(sweep.repo, "checkout", "--quiet", "--detach", "HEAD")
    before = sweep.head()
    new = sweep.sweep_dir / "runs/bilateral-lam0.001-k0.2-seed0-cccccccccccc"
    for file in RUN_FILES:
        (new / file).write_bytes(b"finished now\n")
    (new / "status").write_text("done\n")
    result = sweep.run("land")
    assert result.returncode != 0, result.stdout
    assert "detached" in result.stderr, result.stderr
    assert sweep.head() == before
    assert not (sweep.repo / sweep.landed(new.name)).exists()


def test_status_of_a_stopped_sweep_exits_0_and_prints_the_log(sweep):
    assert not (sweep.sweep_dir / "last_alive").exists()
    result = sweep.run("status")
    assert result.returncode == 0, result.stderr
    assert "runs in the sweep: 3" in result.stdout, result.stdout
    assert "the sweep has run 1.00 h" in result.stdout, result.stdout
    assert "2026-01-01T01:00:00Z stopped (by hand)" in result.stdout, result.stdout


def test_a_set_collected_from_other_sweeps_is_never_trained_or_landed_as_one(sweep):
    """A name with configs/sweeps/NAME.parts: start, stop, land, rebuild and pause are refused
    (exit 2, naming the parts) and nothing is committed or started; a parts file that names a sweep
    without a sweep file is refused for every command."""
    sets = sweep.repo / "configs/sweeps"
    (sets / "t_set.toml").write_text("# the union\n")
    (sets / "t_set.parts").write_text(f"# its parts\n{NAME}\n\n")
    head = sweep.head()
    for command in ("start", "stop", "land", "rebuild", "pause"):
        result = sweep.run(command, name="t_set")
        assert result.returncode == 2, (command, result.stdout, result.stderr)
        assert f"collected from the sweeps {NAME}" in result.stderr, result.stderr
        assert f"PART {command}` for each part" in result.stderr
    assert sweep.head() == head
    assert not (sweep.repo / "results/t_set").exists()
    (sets / "t_set.parts").write_text(f"{NAME}\nno_such_sweep\n")
    for command in ("status", "collect"):
        result = sweep.run(command, name="t_set")
        assert result.returncode == 2 and "no_such_sweep, which has no sweep file" in result.stderr, result.stderr
