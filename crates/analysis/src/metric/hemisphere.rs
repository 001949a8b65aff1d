//! Hemispheric indices: the contralaterality index CI from the contribution taps, the per-arm
//! error e_arm and the double-dissociation index DDI from lesions (docs/protocol.md §5).

use super::{distance, expect_task, side_mean, PerSide, RATIO_EPS};
use crate::error::MetricError;
use crate::record::RolloutRecord;
use controllers::COMMANDS;
use plant::params::MUSCLES;
use plant::Task;

/// Reach-error scale of e_arm (m): e_final is divided by it [choice, docs/protocol.md §5].
pub(crate) const E_ARM_REACH_SCALE_M: f64 = 0.02;
/// Hold-error scale of e_arm (m): e_hold is divided by it [choice, docs/protocol.md §5].
pub(crate) const E_ARM_HOLD_SCALE_M: f64 = 0.005;

/// (C − I) / (C + I + 1e−8) of pooled mean contributions.
fn lateral_ratio(contra: f64, ipsi: f64) -> f64 {
    (contra - ipsi) / (contra + ipsi + RATIO_EPS)
}

/// Contralaterality index CI (−1..1) from the taps v_L = W_L h_L and v_R = W_R h_R, pooled over
/// all steps and trials of the given rollouts (the `id` reach and hold rollouts, lesion `none`):
/// C_L = mean |v_L| over the right arm's 6 muscles, I_L = mean |v_L| over the left arm's,
/// CI_L = (C_L − I_L)/(C_L + I_L + 1e−8); C_R, I_R mirrored; CI = (CI_L + CI_R)/2 [choice, §5].
/// `None` for an empty list.
///
/// # Errors
/// [`MetricError::MissingTaps`] if a record has no taps; record shape errors.
pub(crate) fn contralaterality_index(
    records: &[&RolloutRecord],
) -> Result<Option<f64>, MetricError> {
    // Sums of |v| per (hemisphere, arm): [L on left arm, L on right arm, R on left, R on right].
    let mut sums = [0.0f64; 4];
    let mut rows = 0usize;
    for rec in records {
        rec.check()?;
        let taps = rec.taps.as_ref().ok_or(MetricError::MissingTaps {
            metric: "contralaterality_index",
        })?;
        let arm_sum = |v: &[f64; COMMANDS], arm: usize| -> f64 {
            v[arm * MUSCLES..(arm + 1) * MUSCLES]
                .iter()
                .map(|x| x.abs())
                .sum()
        };
        for (vl, vr) in taps.left.iter().zip(&taps.right) {
            sums[0] += arm_sum(vl, 0);
            sums[1] += arm_sum(vl, 1);
            sums[2] += arm_sum(vr, 0);
            sums[3] += arm_sum(vr, 1);
        }
        rows += taps.left.len();
    }
    if rows == 0 {
        return Ok(None);
    }
    let n = (rows * MUSCLES) as f64;
    let [l_ipsi, l_contra, r_contra, r_ipsi] = sums.map(|s| s / n);
    Ok(Some(
        0.5 * (lateral_ratio(l_contra, l_ipsi) + lateral_ratio(r_contra, r_ipsi)),
    ))
}

/// Per-arm error e_arm (dimensionless) of one lesion condition: for each arm,
/// ½ (e_final / 0.02 m + e_hold / 0.005 m), with e_final the mean final reach error ‖p(s_T) −
/// target‖ over the reach trials where that arm is active, and e_hold the mean over s_1 … s_T of
/// ‖p − start‖ over the hold trials where it is active [choice, docs/protocol.md §5]. `None` for an
/// arm with no active trial in either rollout.
///
/// # Errors
/// [`MetricError::WrongTask`] unless `reach` is a reach and `hold` a hold rollout; shape errors.
pub(crate) fn arm_error(
    reach: &RolloutRecord,
    hold: &RolloutRecord,
) -> Result<PerSide, MetricError> {
    expect_task(reach, Task::Reach, "arm_error")?;
    expect_task(hold, Task::Hold, "arm_error")?;
    let last = reach.steps - 1;
    let e = |left: bool| -> Option<f64> {
        let e_final = side_mean(reach, left, |b| {
            distance(
                reach.active_position_m[reach.index(last, b)],
                reach.layout.active_target_m[b],
            )
        })?;
        let e_hold = side_mean(hold, left, |b| {
            let start = hold.layout.active_start_m[b];
            let s: f64 = hold
                .trial_samples(&hold.active_position_m, b)
                .map(|&p| distance(p, start))
                .sum();
            s / hold.steps as f64
        })?;
        Some(0.5 * (e_final / E_ARM_REACH_SCALE_M + e_hold / E_ARM_HOLD_SCALE_M))
    };
    Ok(PerSide {
        left: e(true),
        right: e(false),
    })
}

/// Double-dissociation index DDI (−1..1) from the e_arm of the unlesioned and the two lesioned
/// conditions [choice, docs/protocol.md §5]:
/// Δ^L_contra = e_R(left) − e_R(none), Δ^L_ipsi = e_L(left) − e_L(none),
/// DDI_L = (Δ_contra − Δ_ipsi)/(|Δ_contra| + |Δ_ipsi| + 1e−8); DDI_R mirrored (lesion `right`,
/// contra = the left arm); DDI = (DDI_L + DDI_R)/2. `None` if any e_arm is undefined.
pub(crate) fn dissociation_index(
    none: PerSide,
    lesion_left: PerSide,
    lesion_right: PerSide,
) -> Option<f64> {
    let ratio = |contra: f64, ipsi: f64| (contra - ipsi) / (contra.abs() + ipsi.abs() + RATIO_EPS);
    let ddi_l = ratio(
        lesion_left.right? - none.right?,
        lesion_left.left? - none.left?,
    );
    let ddi_r = ratio(
        lesion_right.left? - none.left?,
        lesion_right.right? - none.right?,
    );
    Some(0.5 * (ddi_l + ddi_r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metric::testutil::{assert_close, RecordBuilder};

    #[test]
    fn ci_of_known_contributions() {
        // v_L: |.| = 0.1 on the left arm's muscles, 0.3 on the right arm's (signs mixed):
        // CI_L = (0.3 − 0.1)/(0.4 + 1e−8). v_R: 0.2 on both arms: CI_R = 0. CI = CI_L / 2 ≈ 0.25.
        let mut rec = RecordBuilder::new(Task::Reach, vec![true, false], 1).zeros_with_taps();
        let mut vl = [0.0; 12];
        for i in 0..6 {
            vl[i] = if i % 2 == 0 { 0.1 } else { -0.1 };
            vl[6 + i] = if i % 3 == 0 { -0.3 } else { 0.3 };
        }
        let taps = rec.taps.as_mut().unwrap();
        taps.left = vec![vl; 2];
        taps.right = vec![[0.2; 12], [-0.2; 12]];
        let want = 0.5 * (0.2 / (0.4 + RATIO_EPS));
        assert_close(contralaterality_index(&[&rec]).unwrap().unwrap(), want);
        assert!((want - 0.25).abs() < 1e-7);
    }

    #[test]
    fn ci_pools_means_before_the_ratio() {
        // Rollout A: v_L = 1 on the right arm only (C_L = 1, I_L = 0); rollout B, three times as many
        // rows: v_L = 1 on the left arm only. Pooled C_L = 0.25, I_L = 0.75 -> CI_L = −0.5 (the mean
        // of per-rollout ratios would be 0). v_R = 0 everywhere -> CI_R = 0. CI = −0.25.
        let mut a = RecordBuilder::new(Task::Reach, vec![true], 1).zeros_with_taps();
        let mut b = RecordBuilder::new(Task::Hold, vec![true, false, true], 1).zeros_with_taps();
        let mut right_only = [0.0; 12];
        right_only[6..].copy_from_slice(&[1.0; 6]);
        let mut left_only = [0.0; 12];
        left_only[..6].copy_from_slice(&[1.0; 6]);
        a.taps.as_mut().unwrap().left = vec![right_only];
        b.taps.as_mut().unwrap().left = vec![left_only; 3];
        let ci = contralaterality_index(&[&a, &b]).unwrap().unwrap();
        assert_close(ci, 0.5 * (-0.5 / (1.0 + RATIO_EPS)));
    }

    #[test]
    fn ci_needs_taps() {
        let rec = RecordBuilder::new(Task::Reach, vec![true], 1).zeros();
        assert_eq!(
            contralaterality_index(&[&rec]),
            Err(MetricError::MissingTaps {
                metric: "contralaterality_index"
            })
        );
    }

    #[test]
    fn e_arm_by_hand() {
        // Reach: left-active trials end 0.01 and 0.03 m from their targets (e_final = 0.02 m);
        // the right-active trial ends 0.004 m away. Hold (two steps): the left-active trial is at
        // 0.0025 m from its start at both samples (e_hold = 0.0025 m); the right-active trial at
        // 0 and 0.01 m (e_hold = 0.005 m).
        // e_L = ½ (0.02/0.02 + 0.0025/0.005) = 0.75; e_R = ½ (0.004/0.02 + 0.005/0.005) = 0.6.
        let mut rb = RecordBuilder::new(Task::Reach, vec![true, true, false], 1);
        rb.target = vec![[-0.1, 0.5], [-0.1, 0.5], [0.1, 0.5]];
        rb.start = vec![[-0.1, 0.45], [-0.1, 0.45], [0.1, 0.45]];
        let mut reach = rb.zeros();
        reach.active_position_m = vec![[-0.11, 0.5], [-0.1, 0.53], [0.1, 0.496]];
        let mut hb = RecordBuilder::new(Task::Hold, vec![true, false], 2);
        hb.start = vec![[-0.18, 0.45], [0.18, 0.45]];
        hb.target = hb.start.clone();
        let mut hold = hb.zeros();
        hold.active_position_m = vec![[-0.18, 0.4525], [0.18, 0.45], [-0.1825, 0.45], [0.17, 0.45]];
        let e = arm_error(&reach, &hold).unwrap();
        assert_close(e.left.unwrap(), 0.75);
        assert_close(e.right.unwrap(), 0.6);
    }

    #[test]
    fn ddi_of_known_lesion_errors() {
        // none: e_L = e_R = 1. Lesion left: e_L = 1.5, e_R = 3 -> Δc = 2, Δi = 0.5,
        // DDI_L = 1.5/2.5 = 0.6. Lesion right: e_L = 1, e_R = 2 -> Δc = 0, Δi = 1, DDI_R = −1.
        // DDI = −0.2 (up to the 1e−8 regulariser).
        let side = |l, r| PerSide {
            left: Some(l),
            right: Some(r),
        };
        let d = dissociation_index(side(1.0, 1.0), side(1.5, 3.0), side(1.0, 2.0)).unwrap();
        let want = 0.5 * (1.5 / (2.5 + RATIO_EPS) - 1.0 / (1.0 + RATIO_EPS));
        assert_close(d, want);
        assert!((d + 0.2).abs() < 1e-7);
        // A purely ipsilateral effect of both lesions gives −1.
        let d = dissociation_index(side(1.0, 1.0), side(2.0, 1.0), side(1.0, 2.0)).unwrap();
        assert!((d + 1.0).abs() < 1e-7);
        assert_eq!(
            dissociation_index(side(1.0, 1.0), PerSide::default(), side(1.0, 2.0)),
            None
        );
    }
}
