//! The numbers docs/channel.md shows, computed from `channel.parquet` and
//! `channel_probe.parquet` rows: per trained δ, the SR with the channel cut against intact (paired
//! over runs, Wilcoxon), the SR at each inference delay δ', the SR under link noise with the
//! messages' RMS, and the probe's held-out R². The page renders these and computes nothing.

use std::collections::{BTreeMap, BTreeSet};

use controllers::Lesion;

use super::{CHANNEL_EVAL_DELAYS, LINK_NOISE_MULTIPLES, PROBE_QUANTITIES};
use crate::schema::{ChannelAnalysis, ChannelRow, Condition, ProbeRow};
use crate::statistic::{mean, sample_sd, wilcoxon_signed_rank};

/// Mean and sample sd of some values (`None` where undefined: no value, or one for the sd).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Spread {
    pub mean: Option<f64>,
    pub sd: Option<f64>,
}

impl Spread {
    fn of(values: &[f64]) -> Self {
        Self {
            mean: mean(values),
            sd: sample_sd(values),
        }
    }
}

/// SR with one channel lesion against intact, paired over the runs of one trained δ.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LesionComparison {
    pub delay: usize,
    pub lesion: Lesion,
    /// Runs with both SRs.
    pub pairs: usize,
    pub intact: Spread,
    pub lesioned: Spread,
    /// Lesioned − intact.
    pub difference: Spread,
    /// Two-sided Wilcoxon signed-rank p of lesioned − intact (`None` without pairs).
    pub p_value: Option<f64>,
}

/// The link-noise row of one trained δ.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LinkNoiseCells {
    pub delay: usize,
    /// The messages' per-element RMS to the left and to the right hemisphere.
    pub rms_to_left: Spread,
    pub rms_to_right: Spread,
    /// SR intact (multiple 0), then at each of [`LINK_NOISE_MULTIPLES`].
    pub intact: Spread,
    pub noisy: Vec<Spread>,
}

/// The probe's R² of one (trained δ, quantity).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ProbeCells {
    pub delay: usize,
    pub quantity: &'static str,
    pub to_left: Spread,
    pub to_right: Spread,
}

/// Everything docs/channel.md shows.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ChannelSummary {
    /// Run ids per trained δ.
    pub runs: BTreeMap<usize, BTreeSet<String>>,
    /// Runs whose parameters did not match (or had no) checksum.
    pub unverified: usize,
    pub lesions: Vec<LesionComparison>,
    /// Per trained δ, SR at each δ' of [`CHANNEL_EVAL_DELAYS`].
    pub delays: Vec<(usize, Vec<Spread>)>,
    pub link_noise: Vec<LinkNoiseCells>,
    pub probes: Vec<ProbeCells>,
}

impl ChannelSummary {
    /// Runs in all.
    pub fn total(&self) -> usize {
        self.runs.values().map(BTreeSet::len).sum()
    }
}

/// The SR of the (`id`) row of each run for one analysis and setting, by run id.
fn sr_by_run<'a>(
    rows: &'a [ChannelRow],
    analysis: ChannelAnalysis,
    setting: &str,
) -> BTreeMap<&'a str, f64> {
    rows.iter()
        .filter(|r| {
            r.analysis == analysis && r.setting == setting && r.metrics.condition == Condition::Id
        })
        .filter_map(|r| {
            r.metrics
                .success_rate
                .map(|sr| (r.metrics.key.run_id.as_str(), sr))
        })
        .collect()
}

/// The values of `by` for `ids`, in id order.
fn of_runs(by: &BTreeMap<&str, f64>, ids: &BTreeSet<String>) -> Vec<f64> {
    ids.iter()
        .filter_map(|id| by.get(id.as_str()).copied())
        .collect()
}

/// The summary of a set of channel rows and probe rows.
pub(crate) fn channel_summary(rows: &[ChannelRow], probes: &[ProbeRow]) -> ChannelSummary {
    let mut runs: BTreeMap<usize, BTreeSet<String>> = BTreeMap::new();
    let mut unverified = BTreeSet::new();
    for r in rows {
        let d = r.metrics.key.model.delay_steps().unwrap_or(0);
        runs.entry(d)
            .or_default()
            .insert(r.metrics.key.run_id.clone());
        if !r.parameters_verified {
            unverified.insert(r.metrics.key.run_id.as_str());
        }
    }
    let intact = sr_by_run(rows, ChannelAnalysis::Lesion, Lesion::None.as_str());
    let mut lesions = Vec::new();
    for (&delay, ids) in &runs {
        for lesion in Lesion::CHANNEL {
            let cut = sr_by_run(rows, ChannelAnalysis::Lesion, lesion.as_str());
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for id in ids {
                if let (Some(a), Some(b)) = (intact.get(id.as_str()), cut.get(id.as_str())) {
                    x.push(*b);
                    y.push(*a);
                }
            }
            let diffs: Vec<f64> = x.iter().zip(&y).map(|(a, b)| a - b).collect();
            let p_value = wilcoxon_signed_rank(&x, &y)
                .ok()
                .filter(|_| !x.is_empty())
                .map(|w| w.p_value);
            lesions.push(LesionComparison {
                delay,
                lesion,
                pairs: x.len(),
                intact: Spread::of(&y),
                lesioned: Spread::of(&x),
                difference: Spread::of(&diffs),
                p_value,
            });
        }
    }
    let delays = runs
        .iter()
        .map(|(&d, ids)| {
            let cells = CHANNEL_EVAL_DELAYS
                .iter()
                .map(|e| {
                    let by = sr_by_run(rows, ChannelAnalysis::Delay, &e.to_string());
                    Spread::of(&of_runs(&by, ids))
                })
                .collect();
            (d, cells)
        })
        .collect();
    let link_noise = runs
        .iter()
        .map(|(&delay, ids)| {
            let rms = |side: fn(&ChannelRow) -> Option<f64>| -> Vec<f64> {
                rows.iter()
                    .filter(|r| {
                        r.analysis == ChannelAnalysis::LinkNoise
                            && ids.contains(&r.metrics.key.run_id)
                            && r.link_noise_multiple == Some(LINK_NOISE_MULTIPLES[0])
                    })
                    .filter_map(side)
                    .collect()
            };
            let noisy = LINK_NOISE_MULTIPLES
                .iter()
                .map(|m| {
                    let by = sr_by_run(rows, ChannelAnalysis::LinkNoise, &format!("{m}"));
                    Spread::of(&of_runs(&by, ids))
                })
                .collect();
            LinkNoiseCells {
                delay,
                rms_to_left: Spread::of(&rms(|r| r.link_rms_to_left)),
                rms_to_right: Spread::of(&rms(|r| r.link_rms_to_right)),
                intact: Spread::of(&of_runs(&intact, ids)),
                noisy,
            }
        })
        .collect();
    let mut probe_cells = Vec::new();
    for (&delay, ids) in &runs {
        for (quantity, _) in PROBE_QUANTITIES {
            let r2 = |direction: &str| -> Vec<f64> {
                probes
                    .iter()
                    .filter(|p| {
                        p.quantity == quantity
                            && p.direction == direction
                            && ids.contains(&p.key.run_id)
                    })
                    .filter_map(|p| p.r2)
                    .collect()
            };
            probe_cells.push(ProbeCells {
                delay,
                quantity,
                to_left: Spread::of(&r2("to_left")),
                to_right: Spread::of(&r2("to_right")),
            });
        }
    }
    ChannelSummary {
        runs,
        unverified: unverified.len(),
        lesions,
        delays,
        link_noise,
        probes: probe_cells,
    }
}
