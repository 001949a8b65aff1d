//! Energetic cost and co-contraction, on the deterministic command u before motor noise (§5).

use super::{mean, RATIO_EPS};
use crate::error::MetricError;
use crate::record::RolloutRecord;
use controllers::COMMANDS;
use plant::params::MUSCLES;

/// Antagonist pairs within one arm's 6 muscles (SF, SE, EF, EE, BF, BE): (SF, SE), (EF, EE),
/// (BF, BE) [choice, docs/protocol.md §5].
pub(crate) const ANTAGONIST_PAIRS: [(usize, usize); 3] = [(0, 1), (2, 3), (4, 5)];

/// Energetic cost of one rollout (dimensionless, excitation²): (1/BT) Σ_b Σ_t Σ_{i=1..12} u_i²,
/// the sum over the 12 muscles, mean over steps and trials [paper, docs/protocol.md §5]. A metrics
/// row averages this over its reach and its hold rollout.
///
/// # Errors
/// Record shape errors.
pub(crate) fn energy_sum_u2(rec: &RolloutRecord) -> Result<f64, MetricError> {
    rec.check()?;
    let total: f64 = rec
        .command
        .iter()
        .map(|u| u.iter().map(|v| v * v).sum::<f64>())
        .sum();
    Ok(total / rec.command.len() as f64)
}

/// Co-contraction of one command row: 2 min(a1, a2) / (a1 + a2 + 1e−8) for the 3 antagonist pairs
/// of each of the 2 arms, mean over the 6 pairs (0..1, dimensionless).
pub(crate) fn cci_of_command(u: &[f64; COMMANDS]) -> f64 {
    let mut sum = 0.0;
    for arm in 0..2 {
        let o = arm * MUSCLES;
        for (i, j) in ANTAGONIST_PAIRS {
            let (a1, a2) = (u[o + i], u[o + j]);
            sum += 2.0 * a1.min(a2) / (a1 + a2 + RATIO_EPS);
        }
    }
    sum / (2 * ANTAGONIST_PAIRS.len()) as f64
}

/// Co-contraction index CCI (0..1): [`cci_of_command`] averaged over the 6 pairs, the steps and the
/// trials of all the given rollouts, pooled (a metrics row passes its reach and its hold rollout;
/// with equal T·B this is the mean of the two rollouts' CCIs) [choice, docs/protocol.md §5].
/// `None` for an empty list.
///
/// # Errors
/// Record shape errors.
pub(crate) fn cci(records: &[&RolloutRecord]) -> Result<Option<f64>, MetricError> {
    for rec in records {
        rec.check()?;
    }
    Ok(mean(
        records
            .iter()
            .flat_map(|r| r.command.iter().map(cci_of_command)),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metric::testutil::{assert_close, RecordBuilder};
    use plant::Task;

    #[test]
    fn energy_sums_muscles_and_averages_steps_and_trials() {
        // Two trials, two steps. u = 0.5 on all 12 muscles in three rows (Σu² = 3), and one row
        // with only muscle 0 at 1 (Σu² = 1): (3 + 3 + 3 + 1) / 4 = 2.5.
        let mut rec = RecordBuilder::new(Task::Reach, vec![true, false], 2).zeros();
        rec.command = vec![[0.5; 12], [0.5; 12], [0.5; 12], [0.0; 12]];
        rec.command[3][0] = 1.0;
        assert_close(energy_sum_u2(&rec).unwrap(), 2.5);
    }

    #[test]
    fn cci_of_known_activations() {
        // Left arm: SF 0.2 / SE 0.6 -> 2·0.2/0.8 = 0.5; EF = EE = 0.3 -> 1; BF 0 / BE 0.5 -> 0.
        // Right arm all 0 -> 0/(1e−8) = 0 per pair. Mean over 6 pairs: 1.5 / 6 = 0.25.
        let mut u = [0.0; 12];
        u[..6].copy_from_slice(&[0.2, 0.6, 0.3, 0.3, 0.0, 0.5]);
        let eps = RATIO_EPS;
        let want = (0.4 / (0.8 + eps) + 0.6 / (0.6 + eps)) / 6.0;
        assert_close(cci_of_command(&u), want);
        assert!((want - 0.25).abs() < 1e-7);
        // A fully co-contracted right arm (all 0.4) adds 3 pairs of 1: (1.5 + 3) / 6 = 0.75.
        let mut v = u;
        v[6..].copy_from_slice(&[0.4; 6]);
        assert_close(cci_of_command(&v), want + 3.0 * 0.8 / (0.8 + eps) / 6.0);
        assert!((cci_of_command(&v) - 0.75).abs() < 1e-7);
    }

    #[test]
    fn cci_pools_rollouts() {
        // Reach rollout: one row with CCI 0.25; hold rollout: three rows with CCI 0 -> pooled 0.0625.
        let mut u = [0.0; 12];
        u[..6].copy_from_slice(&[0.2, 0.6, 0.3, 0.3, 0.0, 0.5]);
        let mut reach = RecordBuilder::new(Task::Reach, vec![true], 1).zeros();
        reach.command = vec![u];
        let hold = RecordBuilder::new(Task::Hold, vec![true, false, true], 1).zeros();
        let one = (0.4 / (0.8 + RATIO_EPS) + 0.6 / (0.6 + RATIO_EPS)) / 6.0;
        assert_close(cci(&[&reach, &hold]).unwrap().unwrap(), one / 4.0);
        assert_eq!(cci(&[]).unwrap(), None);
    }
}
