#!/usr/bin/env python3
"""Write a small, seeded, synthetic results set in the merged-results schemas.

The three files are the ones ``analysis merge`` and the trainer write (docs/protocol.md §5-§6):

* ``metrics.parquet``: one row per (run, condition, lesion);
* ``curves.parquet``: one row per validation of a run;
* ``trajectories.parquet``: a few evaluation trials of one trained run per model variant.

The numbers are made up (no training happens) but obey the protocol's structure, so
``scripts/figures.py`` can be tested before any real run exists:

* a grid of 3 seeds x the six model variants (monolithic, bilateral, bilateral_cc at
  delta = 0, 5, 10, 20 steps) x a 2x2 grid of (energy_lambda, noise_k);
* every condition (id, reach16, hold1.5, hold2, hold4), lesions none/left/right for the
  bilateral models and none only for the monolithic one;
* success rates are counts over the protocol's trial numbers (128 active trials per side and task)
  and ``success_rate`` is the protocol's SR = 1/2 (p_reach^L p_hold^R + p_reach^R p_hold^L);
  reach16 rows take their hold rates from id, hold-condition rows their reach rates from id;
* ``ci`` and ``ddi`` only on the (id, none) rows of the bilateral models, null elsewhere;
  ``delay_steps`` null unless bilateral_cc; a few other metrics null, as the real ones can be;
* trajectories come from the arm's forward kinematics (docs/protocol.md §1.1, §1.5): shoulders at
  (-0.2, 0) m and (0.2, 0) m, start posture theta = (pi/4, pi/2), joint angles moving with a
  minimum-jerk profile from the start to the inverse-kinematics solution of each target.

Everything comes from ``numpy.random.default_rng`` seeded with ``--seed``; the same seed gives the
same tables (checked by ``scripts/tests/test_figures.py``).

``write_capped_companion`` writes, from such a set, the same runs at a lower update cap (as
``results/reduced`` is to ``results/reduced_5000``): run ids hashed with the cap, lower success
rates, curves cut at the cap.

Usage: ``python scripts/synthetic_results.py --out DIR [--seed N] [--capped-out DIR --cap N]``
"""

from __future__ import annotations

import argparse
import hashlib
import math
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parent / "lib"))
import schemas  # noqa: E402  the column lists, one place

# ---- plant geometry, docs/protocol.md §1.1 and §1.5 ----------------------------------------------
UPPER_ARM_M = 0.309  # L1, upper-arm length (m) [paper, MotorNet RigidTendonArm26]
FOREARM_M = 0.333  # L2, forearm length (m) [paper, MotorNet RigidTendonArm26]
SHOULDER_X_M = 0.2  # shoulders at (-0.2, 0) m and (+0.2, 0) m [paper: 0.4 m apart]
START_THETA_RAD = (math.pi / 4.0, math.pi / 2.0)  # start posture (shoulder, elbow) [choice §1.5]
TARGET_RADIUS_M = 0.08  # reach targets on a 0.08 m circle around the start [paper, §3]
N_TARGETS = 8  # eight targets evenly spaced [paper, §3]
TRIAL_STEPS = 100  # reach_steps = hold_steps = 100 steps of dt = 0.01 s [choice, §3]
ACTIVE_TRIALS_PER_SIDE = 128  # evaluation: 8 targets x 16 repetitions, or 128 hold trials [§5]

# ---- the synthetic grid ------------------------------------------------------------------------
SEEDS = (0, 1, 2)
ENERGY_LAMBDAS = (0.0, 1e-3)
NOISE_KS = (0.05, 0.1)
VARIANTS = (
    ("monolithic", None),
    ("bilateral", None),
    ("bilateral_cc", 0),
    ("bilateral_cc", 5),
    ("bilateral_cc", 10),
    ("bilateral_cc", 20),
)
CONDITIONS = ("id", "reach16", "hold1.5", "hold2", "hold4")
VALIDATE_EVERY = 50  # updates between validations [choice, §3]
# Runs marked diverged, so the figures' diverged-run counts are exercised: (model, delta, lambda, k, seed).
DIVERGED_RUNS = {("monolithic", None, 0.0, 0.1, 2), ("bilateral_cc", 10, 1e-3, 0.05, 1)}
TRAJECTORY_SETTING = (1e-3, 0.1, 0)  # (lambda, k, seed) of the runs whose trajectories are written

# Latent per-model success levels of the made-up data: (reach, hold) success probabilities at id.
_BASE_RATES = {
    ("monolithic", None): (0.80, 0.75),
    ("bilateral", None): (0.93, 0.92),
    ("bilateral_cc", 0): (0.86, 0.85),
    ("bilateral_cc", 5): (0.94, 0.93),
    ("bilateral_cc", 10): (0.93, 0.94),
    ("bilateral_cc", 20): (0.92, 0.93),
}
# Multiplier of the hold success rate per hold condition (monolithic, bilateral models).
_HOLD_DEGRADATION = {"hold1.5": (0.55, 0.80), "hold2": (0.35, 0.65), "hold4": (0.05, 0.25)}
_REACH16_DEGRADATION = (0.30, 0.45)  # multiplier of the reach success rate at 0.16 m


# The Arrow schemas, field for field as the analysis crate writes them (from
# crates/analysis/schemas.json, via scripts/lib/schemas.py), so a Rust reader that checks types and
# nullability accepts these files too.
METRICS_SCHEMA = schemas.arrow_schema("metrics")
CURVES_SCHEMA = schemas.arrow_schema("curves")
TRAJECTORIES_SCHEMA = schemas.arrow_schema("trajectories")


def _run_key(rid: str, model: str, delay: int | None, lam: float, k: float, seed: int) -> dict:
    """The identity columns of a row (``schemas.RUN_KEYS``: run_id, model, delay_steps,
    energy_lambda, noise_k, seed)."""
    return dict(zip(schemas.RUN_KEYS, (rid, model, delay, lam, k, seed), strict=True))


def run_id(model: str, delay: int | None, lam: float, k: float, seed: int) -> str:
    """A run id shaped like the trainer's (``crates/experiment/src/run_id.rs``): readable part, then
    12 hex digits of a hash (here SHA-256 of the readable part; the real one hashes the config)."""
    delay_part = "" if delay is None else f"-d{delay}"
    readable = f"{model}{delay_part}-lam{lam:g}-k{k:g}-seed{seed}"
    return f"{readable}-{hashlib.sha256(readable.encode()).hexdigest()[:12]}"


def sr_formula(p_reach_l: float, p_reach_r: float, p_hold_l: float, p_hold_r: float) -> float:
    """docs/protocol.md §5: SR = 1/2 (p_reach^L p_hold^R + p_reach^R p_hold^L)."""
    return 0.5 * (p_reach_l * p_hold_r + p_reach_r * p_hold_l)


def _rate(rng: np.random.Generator, p: float) -> float:
    """A success fraction over the protocol's 128 active trials per side, drawn binomially."""
    p = min(max(p, 0.0), 1.0)
    return float(rng.binomial(ACTIVE_TRIALS_PER_SIDE, p)) / ACTIVE_TRIALS_PER_SIDE


def _metric_rows(rng: np.random.Generator) -> list[dict]:
    rows: list[dict] = []
    for model, delay in VARIANTS:
        bilateral = model != "monolithic"
        mono_index = 0 if model == "monolithic" else 1
        for lam in ENERGY_LAMBDAS:
            for k in NOISE_KS:
                for seed in SEEDS:
                    rid = run_id(model, delay, lam, k, seed)
                    status = "done" if rng.random() < 0.2 else "early_stopped"
                    if (model, delay, lam, k, seed) in DIVERGED_RUNS:
                        status = "diverged"
                    base_reach, base_hold = _BASE_RATES[(model, delay)]
                    # Monolithic degrades with noise more than the bilateral models (study §7).
                    noise_penalty = (3.0 if model == "monolithic" else 1.0) * k
                    skill = rng.normal(0.0, 0.05)
                    p_reach_id = base_reach - noise_penalty + skill
                    p_hold_id = base_hold - noise_penalty + skill + rng.normal(0.0, 0.03)
                    energy_base = (0.035 - 12.0 * lam) * (1.0 + 2.0 * k) + rng.normal(0.0, 0.002)
                    cci_base = 0.35 + 1.5 * k - 40.0 * lam + rng.normal(0.0, 0.02)
                    lesions = ("none", "left", "right") if bilateral else ("none",)
                    # Rates of the id rollouts per lesion: (reach L, reach R, hold L, hold R).
                    id_rates: dict[str, tuple[float, float, float, float]] = {}
                    for lesion in lesions:
                        # A lesioned hemisphere mostly hurts the contralateral arm (study: CI > 0).
                        hurt_l = 0.55 if lesion == "right" else 0.0
                        hurt_r = 0.55 if lesion == "left" else 0.0
                        spill_l = 0.2 if lesion == "left" else 0.0
                        spill_r = 0.2 if lesion == "right" else 0.0
                        id_rates[lesion] = (
                            _rate(rng, p_reach_id - hurt_l - spill_l),
                            _rate(rng, p_reach_id - hurt_r - spill_r),
                            _rate(rng, p_hold_id - hurt_l - spill_l),
                            _rate(rng, p_hold_id - hurt_r - spill_r),
                        )
                    for condition in CONDITIONS:
                        for lesion in lesions:
                            rl, rr, hl, hr = id_rates[lesion]
                            if condition == "reach16":
                                factor = _REACH16_DEGRADATION[mono_index]
                                rl = _rate(rng, rl * factor)
                                rr = _rate(rng, rr * factor)
                            elif condition.startswith("hold"):
                                factor = _HOLD_DEGRADATION[condition][mono_index]
                                hl = _rate(rng, hl * factor)
                                hr = _rate(rng, hr * factor)
                            p_reach = 0.5 * (rl + rr)
                            p_hold = 0.5 * (hl + hr)
                            is_id_none = condition == "id" and lesion == "none"
                            row = {
                                **_run_key(rid, model, delay, lam, k, seed),
                                "condition": condition,
                                "lesion": lesion,
                                "status": status,
                                "p_reach_left": rl,
                                "p_reach_right": rr,
                                "p_hold_left": hl,
                                "p_hold_right": hr,
                                "success_rate": sr_formula(rl, rr, hl, hr),
                                "endpoint_error_m": 0.004 + 0.05 * (1.0 - p_reach) ** 1.5,
                                "trajectory_error_m": 0.003
                                + 0.01 * (1.0 - p_reach)
                                + abs(rng.normal(0.0, 0.0005)),
                                "movement_variance": 0.002 + 0.01 * k + abs(rng.normal(0.0, 5e-4)),
                                "hold_variance_m2": 2.5e-5
                                * math.exp(1.8 * (0.6 - p_hold))
                                * math.exp(rng.normal(0.0, 0.1)),
                                "energy": max(energy_base, 0.003) * (1.0 + 0.05 * (lesion != "none")),
                                "cci": min(max(cci_base, 0.05), 0.95),
                                "e_arm_left": 0.5 * (1.0 - rl) * 3.0 + 0.3,
                                "e_arm_right": 0.5 * (1.0 - rr) * 3.0 + 0.3,
                                "ci": float(rng.normal(0.02, 0.06)) if is_id_none and bilateral else None,
                                "ddi": float(rng.normal(0.1, 0.3)) if is_id_none and bilateral else None,
                                "rest_drift_reach_m": 0.002 + abs(rng.normal(0.0, 0.001)),
                                "rest_drift_hold_m": 0.001 + abs(rng.normal(0.0, 0.0005)),
                            }
                            # Metrics are never NaN: an undefined value is null
                            # (docs/protocol.md §5).
                            if status == "diverged":
                                row["movement_variance"] = None
                            rows.append(row)
    return rows


def _curve_rows(rng: np.random.Generator, metric_rows: list[dict]) -> list[dict]:
    final_sr = {r["run_id"]: r for r in metric_rows if r["condition"] == "id" and r["lesion"] == "none"}
    rows: list[dict] = []
    for rid, m in final_sr.items():
        n_validations = {"done": 21, "early_stopped": int(rng.integers(10, 20)), "diverged": 6}[m["status"]]
        midpoint = rng.uniform(300.0, 600.0)
        seconds_per_update = rng.uniform(1.8, 2.4)
        for v in range(n_validations):
            update = v * VALIDATE_EVERY
            progress = 1.0 / (1.0 + math.exp(-(update - midpoint) / 80.0))
            reach_loss = 0.085 - 0.05 * progress + abs(rng.normal(0.0, 0.002))
            hold_loss = 0.02 - 0.012 * progress + abs(rng.normal(0.0, 0.001))
            rows.append(
                {
                    **{name: m[name] for name in schemas.RUN_KEYS},
                    "update": update,
                    "train_reach_loss": reach_loss * (1.0 + rng.normal(0.0, 0.03)),
                    "train_hold_loss": hold_loss * (1.0 + rng.normal(0.0, 0.03)),
                    "val_reach_loss": reach_loss,
                    "val_hold_loss": hold_loss,
                    "val_loss": reach_loss + hold_loss,
                    "val_success_rate": min(
                        max(m["success_rate"] * progress + rng.normal(0.0, 0.02), 0.0), 1.0
                    ),
                    "energy": m["energy"] * (2.0 - progress),
                    "wall_seconds": update * seconds_per_update + rng.uniform(0.0, 1.0),
                }
            )
    return rows


def _forward_kinematics(theta1: np.ndarray, theta2: np.ndarray, side: str):
    """World (elbow, hand) positions (m) of one arm, docs/protocol.md §1.1 and §1.5.

    In the arm's own shoulder frame the elbow is L1 (cos t1, sin t1) and the hand adds
    L2 (cos(t1 + t2), sin(t1 + t2)); the right arm maps to the world by x + 0.2, the mirrored left
    arm by -0.2 - x. Arrays of any (equal) shape; returns four arrays of that shape."""
    ex = UPPER_ARM_M * np.cos(theta1)
    ey = UPPER_ARM_M * np.sin(theta1)
    hx = ex + FOREARM_M * np.cos(theta1 + theta2)
    hy = ey + FOREARM_M * np.sin(theta1 + theta2)
    if side == "left":
        return -SHOULDER_X_M - ex, ey, -SHOULDER_X_M - hx, hy
    return SHOULDER_X_M + ex, ey, SHOULDER_X_M + hx, hy


def _inverse_kinematics(x_world: float, y_world: float, side: str) -> tuple[float, float]:
    """Joint angles (rad, elbow flexed: theta2 > 0) that put the hand at a world point."""
    x = (-SHOULDER_X_M - x_world) if side == "left" else (x_world - SHOULDER_X_M)
    y = y_world
    cos_t2 = (x * x + y * y - UPPER_ARM_M**2 - FOREARM_M**2) / (2.0 * UPPER_ARM_M * FOREARM_M)
    t2 = math.acos(min(max(cos_t2, -1.0), 1.0))
    t1 = math.atan2(y, x) - math.atan2(FOREARM_M * math.sin(t2), UPPER_ARM_M + FOREARM_M * math.cos(t2))
    return t1, t2


def _trajectory_rows(rng: np.random.Generator) -> list[dict]:
    lam, k, seed = TRAJECTORY_SETTING
    steps = np.arange(TRIAL_STEPS + 1)
    movement_steps = 60.0
    tau = np.clip(steps / movement_steps, 0.0, 1.0)
    min_jerk = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    start = {
        side: _forward_kinematics(*map(np.array, START_THETA_RAD), side)[2:] for side in ("left", "right")
    }
    rows: list[dict] = []
    for model, delay in VARIANTS:
        rid = run_id(model, delay, lam, k, seed)
        skill = {"monolithic": 0.6, "bilateral": 0.3}.get(model, 0.3 if delay else 0.45)
        trials: list[tuple[str, bool, int | None]] = [
            ("reach", left_active, target) for left_active in (True, False) for target in range(N_TARGETS)
        ] + [("hold", True, None), ("hold", False, None)]
        for trial, (task, left_active, target) in enumerate(trials):
            for side in ("left", "right"):
                sx, sy = float(start[side][0]), float(start[side][1])
                active = (side == "left") == left_active
                if task == "reach" and active:
                    angle = 2.0 * math.pi * target / N_TARGETS
                    tx = sx + TARGET_RADIUS_M * math.cos(angle)
                    ty = sy + TARGET_RADIUS_M * math.sin(angle)
                    # Aim slightly off target, by the model's made-up "skill" (m).
                    aim_x = tx + rng.normal(0.0, 0.012 * skill)
                    aim_y = ty + rng.normal(0.0, 0.012 * skill)
                else:
                    tx, ty = sx, sy
                    aim_x, aim_y = sx, sy
                t1_goal, t2_goal = _inverse_kinematics(aim_x, aim_y, side)
                wobble = 0.004 if task == "hold" and active else 0.001
                t1 = START_THETA_RAD[0] + (t1_goal - START_THETA_RAD[0]) * min_jerk
                t2 = START_THETA_RAD[1] + (t2_goal - START_THETA_RAD[1]) * min_jerk
                drift = np.cumsum(rng.normal(0.0, wobble, size=(2, steps.size)), axis=1)
                drift[:, 0] = 0.0  # step 0 is the state after reset: exactly the start posture
                t1 = t1 + drift[0] * 0.2
                t2 = t2 + drift[1] * 0.2
                ex, ey, hx, hy = _forward_kinematics(t1, t2, side)
                shoulder_x = -SHOULDER_X_M if side == "left" else SHOULDER_X_M
                for s in steps:
                    rows.append(
                        {
                            **_run_key(rid, model, delay, lam, k, seed),
                            "task": task,
                            "trial": trial,
                            "left_active": left_active,
                            "target_index": target,
                            "step": int(s),
                            "hand": side,
                            "shoulder_x_m": shoulder_x,
                            "shoulder_y_m": 0.0,
                            "elbow_x_m": float(ex[s]),
                            "elbow_y_m": float(ey[s]),
                            "hand_x_m": float(hx[s]),
                            "hand_y_m": float(hy[s]),
                            "target_x_m": tx,
                            "target_y_m": ty,
                        }
                    )
    return rows


def _write(rows: list[dict], schema: pa.Schema, path: Path) -> None:
    columns = {field.name: [row[field.name] for row in rows] for field in schema}
    pq.write_table(pa.Table.from_pydict(columns, schema=schema), path)


def write_synthetic(out: Path, seed: int = 0) -> list[Path]:
    """Write the three Parquet files into ``out`` (created if needed); return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    metric_rows = _metric_rows(rng)
    curve_rows = _curve_rows(rng, metric_rows)
    trajectory_rows = _trajectory_rows(rng)
    paths = [out / "metrics.parquet", out / "curves.parquet", out / "trajectories.parquet"]
    _write(metric_rows, METRICS_SCHEMA, paths[0])
    _write(curve_rows, CURVES_SCHEMA, paths[1])
    _write(trajectory_rows, TRAJECTORIES_SCHEMA, paths[2])
    return paths


CAPPED_RATE_FACTOR = 0.8  # a capped run's success fractions: the converged run's times this (made up)


def capped_run_id(rid: str, cap: int) -> str:
    """The id of run ``rid`` at update cap ``cap``: the same readable part, a hash that also covers
    the cap (the trainer's hash covers the whole config, ``max_updates`` included)."""
    readable = rid.rsplit("-", 1)[0]
    return f"{readable}-{hashlib.sha256(f'{readable}-cap{cap}'.encode()).hexdigest()[:12]}"


def _capped_metric_row(rng: np.random.Generator, row: dict, rid: str, status: str) -> dict:
    """``row`` at the lower cap: each success fraction scaled and drawn again, SR by §5's formula."""
    rates = {
        name: _rate(rng, row[name] * CAPPED_RATE_FACTOR)
        for name in ("p_reach_left", "p_reach_right", "p_hold_left", "p_hold_right")
    }
    sr = sr_formula(rates["p_reach_left"], rates["p_reach_right"], rates["p_hold_left"], rates["p_hold_right"])
    return {**row, **rates, "run_id": rid, "status": status, "success_rate": sr}


def write_capped_companion(src: Path, out: Path, cap: int, seed: int = 0) -> list[Path]:
    """Write into ``out`` the runs of the synthetic set ``src`` as if trained to the lower cap ``cap``
    (updates): metrics with lower success rates (status ``done`` for a run whose curves go past the
    cap, else its own) and the curves' rows with update <= cap, under ids from :func:`capped_run_id`.
    Returns the two paths (metrics, curves)."""
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    metrics = pq.read_table(str(src / "metrics.parquet")).to_pylist()
    curves = pq.read_table(str(src / "curves.parquet")).to_pylist()
    last = {}
    for c in curves:
        last[c["run_id"]] = max(last.get(c["run_id"], 0), c["update"])
    capped = []
    for row in metrics:
        status = "done" if last.get(row["run_id"], 0) > cap and row["status"] != "diverged" else row["status"]
        capped.append(_capped_metric_row(rng, row, capped_run_id(row["run_id"], cap), status))
    capped_curves = [{**c, "run_id": capped_run_id(c["run_id"], cap)} for c in curves if c["update"] <= cap]
    paths = [out / "metrics.parquet", out / "curves.parquet"]
    _write(capped, METRICS_SCHEMA, paths[0])
    _write(capped_curves, CURVES_SCHEMA, paths[1])
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="directory to write the Parquet files into")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generator (default 0)")
    parser.add_argument("--capped-out", type=Path, default=None, help="also write the runs at a lower cap here")
    parser.add_argument("--cap", type=int, default=None, help="the lower cap (updates), with --capped-out")
    args = parser.parse_args(argv)
    if (args.capped_out is None) != (args.cap is None):
        parser.error("--capped-out and --cap go together")
    for path in write_synthetic(args.out, args.seed):
        print(path)
    if args.capped_out is not None:
        for path in write_capped_companion(args.out, args.capped_out, args.cap, args.seed):
            print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
