//! Golden test: replays MotorNet 0.3.0 reference trajectories through `arm::reset_using` /
//! `arm::step` in f32 on both step paths (the fused custom op and the composed reference) and
//! compares every recorded state (joint, cartesian, muscle 7 × 6, geometry 4 × 6) after reset and
//! after every step, within 1e-4 absolute or 1e-4 relative.
//!
//! File: `$GOLDEN_ARM26` if set, else `tests/data/arm26_motornet.json` in this crate (a copy of
//! MotorNet's output; `tests/data/README.md` says how it was produced).
//! Run: `cargo test --release --workspace --test golden -- --nocapture`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use candle_core::{DType, Device, Tensor};
use plant::{arm, ArmConstants, ArmState, Implementation, JointState};
use serde::Deserialize;

const TOLERANCE: f64 = 1e-4;

#[derive(Deserialize)]
struct GoldenFile {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    /// [θ1, θ2, ω1, ω2].
    initial_joint_state: Vec<f64>,
    /// T × 6.
    excitation: Vec<Vec<f64>>,
    /// T × 2, in the arm's frame.
    endpoint_load: Vec<Vec<f64>>,
    states_after_step: States,
}

#[derive(Deserialize)]
struct States {
    /// (T + 1) × 4: θ1, θ2, ω1, ω2.
    joint: Vec<Vec<f64>>,
    /// (T + 1) × 4: x, y, vx, vy.
    cartesian: Vec<Vec<f64>>,
    /// (T + 1) × 7 × 6.
    muscle: Vec<Vec<Vec<f64>>>,
    /// (T + 1) × 4 × 6.
    geometry: Vec<Vec<Vec<f64>>>,
}

fn golden_path() -> PathBuf {
    match std::env::var_os("GOLDEN_ARM26") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/arm26_motornet.json"),
    }
}

/// Rows of a 2-D tensor as f64.
fn rows(t: &Tensor) -> Vec<Vec<f64>> {
    t.to_dtype(DType::F64).unwrap().to_vec2::<f64>().unwrap()
}

/// Per row of the batch: the recorded layout of one state.
struct Observed {
    joint: Vec<Vec<f64>>,
    cartesian: Vec<Vec<f64>>,
    muscle: Vec<Vec<Vec<f64>>>,
    geometry: Vec<Vec<Vec<f64>>>,
}

fn observe(s: &ArmState) -> Observed {
    let cat = |ts: &[Tensor]| rows(&Tensor::cat(ts, 1).unwrap());
    let joint = cat(&[s.joint.angle_rad.clone(), s.joint.velocity_rad_s.clone()]);
    let cartesian = cat(&[s.hand_position_m(), s.hand_velocity_m_s().unwrap()]);
    let m = &s.muscle;
    let muscle_fields = [
        &m.activation,
        &m.length_m,
        &m.velocity_m_s,
        &m.f_pe,
        &m.f_ce,
        &m.active,
        &m.force_n,
    ]
    .map(rows);
    let g = &s.geometry;
    let r = &g.moment_arm_m;
    let geometry_fields = [
        g.mt_length_m.clone(),
        g.mt_velocity_m_s.clone(),
        r.narrow(1, 0, 1).unwrap().squeeze(1).unwrap(),
        r.narrow(1, 1, 1).unwrap().squeeze(1).unwrap(),
    ]
    .map(|t| rows(&t));
    let n = joint.len();
    let muscle = (0..n)
        .map(|b| muscle_fields.iter().map(|f| f[b].clone()).collect())
        .collect();
    let geometry = (0..n)
        .map(|b| geometry_fields.iter().map(|f| f[b].clone()).collect())
        .collect();
    Observed {
        joint,
        cartesian,
        muscle,
        geometry,
    }
}

struct Mismatches {
    count: usize,
    compared: usize,
    worst: f64,
    first: Vec<String>,
}

impl Mismatches {
    /// abs-or-rel: |got − want| ≤ tol, or ≤ tol · |want|.
    fn check(&mut self, what: impl Fn() -> String, got: &[f64], want: &[f64]) {
        if got.len() != want.len() {
            self.count += 1;
            self.first.push(format!(
                "{}: length {} vs {}",
                what(),
                got.len(),
                want.len()
            ));
            return;
        }
        for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
            self.compared += 1;
            let err = (g - w).abs();
            let scaled = err / w.abs().max(1.0);
            self.worst = self.worst.max(scaled);
            let ok = err <= TOLERANCE || err <= TOLERANCE * w.abs();
            if !ok || !g.is_finite() {
                self.count += 1;
                if self.first.len() < 20 {
                    self.first.push(format!(
                        "{}[{i}]: got {g}, want {w}, |diff| {err:.3e}",
                        what()
                    ));
                }
            }
        }
    }
}

#[test]
fn golden() {
    let mut cases = None;
    for path in [Implementation::Fused, Implementation::Reference] {
        let checked = golden_on(path);
        assert!(cases.is_none_or(|c| c == checked));
        cases = Some(checked);
    }
    println!("checked {} cases", cases.unwrap_or(0));
}

/// Replays every case on `path`; returns the number of cases checked.
fn golden_on(path: Implementation) -> usize {
    let file_path = golden_path();
    let text = std::fs::read_to_string(&file_path)
        .unwrap_or_else(|e| panic!("cannot read golden file {}: {e}", file_path.display()));
    let file: GoldenFile = serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("cannot parse golden file {}: {e}", file_path.display()));
    assert!(
        !file.cases.is_empty(),
        "golden file {} has zero cases",
        file_path.display()
    );

    // Cases with the same number of steps run together as one batch (rows must not interact).
    let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (i, c) in file.cases.iter().enumerate() {
        let steps = c.excitation.len();
        assert_eq!(
            c.endpoint_load.len(),
            steps,
            "case {i} ({}): load steps",
            c.name
        );
        let s = &c.states_after_step;
        for (field, len) in [
            ("joint", s.joint.len()),
            ("cartesian", s.cartesian.len()),
            ("muscle", s.muscle.len()),
            ("geometry", s.geometry.len()),
        ] {
            assert_eq!(
                len,
                steps + 1,
                "case {i} ({}): {field} has {len} states",
                c.name
            );
        }
        groups.entry(steps).or_default().push(i);
    }

    let dev = Device::Cpu;
    let mut mm = Mismatches {
        count: 0,
        compared: 0,
        worst: 0.0,
        first: Vec::new(),
    };
    let mut checked = 0;
    for (steps, idx) in &groups {
        let n = idx.len();
        let init: Vec<f32> = idx
            .iter()
            .flat_map(|&i| file.cases[i].initial_joint_state.iter().map(|&v| v as f32))
            .collect();
        let init = Tensor::from_vec(init, (n, 4), &dev).unwrap();
        let joint =
            JointState::new(init.narrow(1, 0, 2).unwrap(), init.narrow(1, 2, 2).unwrap()).unwrap();
        let constants = ArmConstants::new(&dev, DType::F32).unwrap();
        let mut state = arm::reset_using(&constants, &joint, path).unwrap();
        for t in 0..=*steps {
            if t > 0 {
                let pick = |f: &dyn Fn(&Case) -> &Vec<f64>, w: usize| {
                    let v: Vec<f32> = idx
                        .iter()
                        .flat_map(|&i| f(&file.cases[i]).iter().map(|&x| x as f32))
                        .collect();
                    Tensor::from_vec(v, (n, w), &dev).unwrap()
                };
                let e = pick(&|c: &Case| &c.excitation[t - 1], 6);
                let f = pick(&|c: &Case| &c.endpoint_load[t - 1], 2);
                state = arm::step(&state, &e, &f).unwrap();
                assert_eq!(state.path(), path);
            }
            let got = observe(&state);
            for (b, &i) in idx.iter().enumerate() {
                let c = &file.cases[i];
                let s = &c.states_after_step;
                let label = |what: &str| format!("case {i} ({}) t={t} {what}", c.name);
                mm.check(|| label("joint"), &got.joint[b], &s.joint[t]);
                mm.check(|| label("cartesian"), &got.cartesian[b], &s.cartesian[t]);
                assert_eq!(s.muscle[t].len(), 7, "{}", label("muscle rows"));
                assert_eq!(s.geometry[t].len(), 4, "{}", label("geometry rows"));
                for r in 0..7 {
                    mm.check(
                        || label(&format!("muscle row {r}")),
                        &got.muscle[b][r],
                        &s.muscle[t][r],
                    );
                }
                for r in 0..4 {
                    mm.check(
                        || label(&format!("geometry row {r}")),
                        &got.geometry[b][r],
                        &s.geometry[t][r],
                    );
                }
            }
        }
        checked += n;
    }
    println!(
        "golden {} ({path:?} path): {} values compared, worst |diff| / max(1, |want|) {:.2e}",
        file_path.display(),
        mm.compared,
        mm.worst
    );
    assert!(
        mm.count == 0,
        "{} mismatches beyond {TOLERANCE:e}:\n{}",
        mm.count,
        mm.first.join("\n")
    );
    assert!(mm.compared > 0, "no values compared");
    checked
}
