//! The channel analyses' Markdown report (docs/channel.md), from `channel.parquet` and
//! `channel_probe.parquet` rows only: the same rows always give the same bytes.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use controllers::Lesion;

use super::{CHANNEL_EVAL_DELAYS, LINK_NOISE_MULTIPLES, PROBE_QUANTITIES};
use crate::schema::{ChannelAnalysis, ChannelRow, Condition, ProbeRow};
use crate::statistic::{mean, sample_sd, wilcoxon_signed_rank};
use crate::table::{format_mean_sd, format_number};

/// A Markdown table's header row, the `lead` labels then `columns`, and its alignment row (every
/// column right-aligned).
fn table_head(s: &mut String, lead: &[&str], columns: impl Iterator<Item = String>) {
    let labels: Vec<String> = lead.iter().map(|l| l.to_string()).chain(columns).collect();
    s.push('|');
    for label in &labels {
        let _ = write!(s, " {label} |");
    }
    s.push_str("\n|");
    for _ in &labels {
        s.push_str("---:|");
    }
    s.push('\n');
}

/// Mean ± sample sd of `values` ([`format_mean_sd`]).
fn cell(values: &[f64]) -> String {
    format_mean_sd(mean(values), sample_sd(values))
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

/// What the analyses do, in words (the report's second section).
const METHODS: &str = "## What was done\n\n\
Every analysis is evaluation only: a trained bilateral w/ CC run's `best.safetensors`, the run's own \
evaluation sets and draws (docs/protocol.md §5: 256 reach and 256 hold trials, its seed's streams), \
so the intact rows here equal the run's `metrics.parquet` and every difference is paired on the same \
trials and noise.\n\n\
- **Channel lesions** (column `lesion`): `channel_cut` zeroes both messages c_L(t) = W_{R→L} h_R(t − ℓ) \
and c_R(t) = W_{L→R} h_L(t − ℓ) at every step and leaves both hemispheres' motor contributions \
intact; `channel_cut_left_to_right` zeroes c_R only (what the left sends), `channel_cut_right_to_left` \
c_L only. Every condition of §5 is evaluated under each.\n\
- **Delay mismatch**: the same parameters with the channel's lag set to max(δ', 1) for δ' ∈ {0, 5, 10, \
20} steps (the delay buffer sized accordingly), `id` condition. δ' = δ is the intact model, bit for bit.\n\
- **Noisy link**: Gaussian noise added to each message element at every step, std = multiple × that \
element's RMS, the RMS taken once per run over its intact `id` rollouts (reach and hold, every trial, \
steps t ≥ ℓ, each direction separately); multiples 0.1, 0.3, 1.0; `id` condition. The noise has its \
own random streams (the same draws for every multiple), so motor and sensory noise are the intact \
rollout's.\n\
- **Linear probe**: from the intact `id` rollouts, for each direction, the W values (64 by default) of the message a \
hemisphere reads at step t (t ≥ ℓ; earlier messages are zero by construction) are the regressors of \
a ridge regression (penalty 10⁻³ × the mean feature variance × samples, features and targets centred \
on the fitting samples) of each quantity below at the same sample; trials ≡ 3 (mod 4) are held out \
and R² is 1 − ΣSSE / ΣSST over their samples and the quantity's dimensions (0: no better than the \
mean). The quantities:\n  \
- `active_target_offset_m` (2 values, reach trials): the active hand's target minus its start;\n  \
- `left_active` (1 value, reach and hold trials): 1 when the left hand is active, else 0;\n  \
- `sender_contribution` (12 values, reach and hold): the sending hemisphere's motor \
contribution W h (logits) at the step it sent the message, t − ℓ;\n  \
- `active_hand_velocity_m_s` (2 values, reach and hold): the active hand's velocity in s_t, the \
plant's state when the message is read.\n\n  \
In this protocol both hemispheres read the whole sensory vector x(t) (docs/protocol.md §1.6), \
targets and context included, undelayed: the target offset and the active side are never private to \
one side, so a high R² for them says the channel repeats task information the receiver already has, \
not that it supplies it. The sender's motor contribution is the one quantity private to the sender; \
the hand's present velocity reaches the receiver's own senses only 2 (proprioception) to 5 (vision) \
steps later. With a message as wide as the hidden state (64) and a full-rank map W, the message is an \
invertible linear image of the sender's state h(t − ℓ), so the probe reads what that state encodes \
linearly, and R² ≈ 1 for `sender_contribution` (itself linear in h(t − ℓ)) is a check of the \
pipeline rather than a finding; a narrower channel (`channel_width` < 64) makes it one.\n";

/// The figures the report links, `(file stem, caption)`, drawn by `scripts/channel_figures.py`.
pub(crate) const FIGURES: [(&str, &str); 4] = [
    (
        "channel_cut",
        "SR intact and with the channel cut, per trained δ",
    ),
    (
        "channel_delay",
        "SR vs the delay δ' set at inference, per trained δ",
    ),
    (
        "channel_noise",
        "SR vs link noise (multiple of the message RMS), per trained δ",
    ),
    (
        "channel_probe",
        "Held-out probe R² per quantity, direction and trained δ",
    ),
];

/// The report's Markdown (docs/channel.md). `note`: Markdown placed under the title (which runs
/// these are), if any. `figures`: the directory of the figures relative to where the report is
/// written (links to `FIGURE.png` for each of [`FIGURES`]), or `None` for no figure section.
pub fn channel_markdown(
    rows: &[ChannelRow],
    probes: &[ProbeRow],
    note: Option<&str>,
    figures: Option<&str>,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Does the trained controller use its channel?\n");
    let _ = writeln!(
        s,
        "Generated from `channel.parquet` and `channel_probe.parquet` (written by `trainer channel RUNS_DIR --out DIR`; `analysis channel-report DIR` renders this file again from them, byte for byte). An analysis beyond the study (its title's question); the study itself lesions whole hemispheres only.\n"
    );
    if let Some(note) = note {
        let _ = writeln!(s, "{}\n", note.trim_end());
    }
    s.push_str(METHODS);
    s.push('\n');
    let _ = writeln!(s, "## The runs\n");
    // Runs by trained δ.
    let mut runs: BTreeMap<usize, BTreeSet<&str>> = BTreeMap::new();
    let mut unverified = BTreeSet::new();
    for r in rows {
        let d = r.metrics.key.model.delay_steps().unwrap_or(0);
        runs.entry(d)
            .or_default()
            .insert(r.metrics.key.run_id.as_str());
        if !r.parameters_verified {
            unverified.insert(r.metrics.key.run_id.as_str());
        }
    }
    let total: usize = runs.values().map(BTreeSet::len).sum();
    let _ = writeln!(
        s,
        "- {total} bilateral w/ CC run(s): {}.",
        runs.iter()
            .map(|(d, ids)| format!("δ = {d}: {}", ids.len()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "- Parameters verified against their checksum: {} of {total} (the others' `best.safetensors` predate checksums).",
        total - unverified.len()
    );
    let _ = writeln!(
        s,
        "- Every number is the `id` condition's success rate SR (docs/protocol.md §5) unless said otherwise; cells are mean ± sample SD over runs."
    );
    let _ = writeln!(s, "- Runs:");
    for ids in runs.values() {
        for id in ids {
            let _ = writeln!(s, "  - `{id}`");
        }
    }

    // 1. Channel cut vs intact.
    let _ = writeln!(s, "\n## SR with the channel cut, per trained δ\n");
    let _ = writeln!(
        s,
        "Paired over runs (same run intact and cut, the same evaluation draws); Wilcoxon signed-rank test of cut − intact, two-sided.\n"
    );
    let _ = writeln!(
        s,
        "| δ | lesion | runs | SR intact | SR lesioned | mean difference | p |"
    );
    let _ = writeln!(s, "|---:|:---|---:|---:|---:|---:|---:|");
    let intact = sr_by_run(rows, ChannelAnalysis::Lesion, Lesion::None.as_str());
    for (d, ids) in &runs {
        for lesion in Lesion::CHANNEL {
            let cut = sr_by_run(rows, ChannelAnalysis::Lesion, lesion.as_str());
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for id in ids {
                if let (Some(a), Some(b)) = (intact.get(id), cut.get(id)) {
                    x.push(*b);
                    y.push(*a);
                }
            }
            let diffs: Vec<f64> = x.iter().zip(&y).map(|(a, b)| a - b).collect();
            let p = wilcoxon_signed_rank(&x, &y)
                .ok()
                .filter(|_| !x.is_empty())
                .map_or_else(|| "–".to_string(), |w| format_number(w.p_value));
            let _ = writeln!(
                s,
                "| {d} | `{lesion}` | {} | {} | {} | {} | {p} |",
                x.len(),
                cell(&y),
                cell(&x),
                cell(&diffs)
            );
        }
    }

    // 2. Delay mismatch.
    let _ = writeln!(s, "\n## SR with the channel's delay changed at inference\n");
    let _ = writeln!(
        s,
        "Rows: the δ the run was trained at; columns: the δ' its channel's lag is set to (lag max(δ', 1)).\n"
    );
    table_head(
        &mut s,
        &["trained δ"],
        CHANNEL_EVAL_DELAYS.iter().map(|d| format!("δ' = {d}")),
    );
    for (d, ids) in &runs {
        let _ = write!(s, "| {d} |");
        for e in CHANNEL_EVAL_DELAYS {
            let by = sr_by_run(rows, ChannelAnalysis::Delay, &e.to_string());
            let v: Vec<f64> = ids.iter().filter_map(|id| by.get(id).copied()).collect();
            let _ = write!(s, " {} |", cell(&v));
        }
        s.push('\n');
    }

    // 3. Link noise.
    let _ = writeln!(s, "\n## SR with noise on the link\n");
    let _ = writeln!(
        s,
        "Gaussian noise on every message element, std = multiple × that element's RMS over the run's own intact `id` rollouts (steps t ≥ ℓ). Multiple 0 is the intact model.\n"
    );
    table_head(
        &mut s,
        &["trained δ", "mean element RMS (c_L, c_R)", "0"],
        LINK_NOISE_MULTIPLES.iter().map(|m| m.to_string()),
    );
    for (d, ids) in &runs {
        let of_delay = |r: &&ChannelRow| {
            r.analysis == ChannelAnalysis::LinkNoise && ids.contains(r.metrics.key.run_id.as_str())
        };
        let rms = |side: fn(&ChannelRow) -> Option<f64>| -> Vec<f64> {
            rows.iter()
                .filter(of_delay)
                .filter(|r| r.link_noise_multiple == Some(LINK_NOISE_MULTIPLES[0]))
                .filter_map(side)
                .collect()
        };
        let (rms_l, rms_r) = (rms(|r| r.link_rms_to_left), rms(|r| r.link_rms_to_right));
        let base: Vec<f64> = ids
            .iter()
            .filter_map(|id| intact.get(id).copied())
            .collect();
        let _ = write!(
            s,
            "| {d} | {}, {} | {} |",
            cell(&rms_l),
            cell(&rms_r),
            cell(&base)
        );
        for m in LINK_NOISE_MULTIPLES {
            let by = sr_by_run(rows, ChannelAnalysis::LinkNoise, &format!("{m}"));
            let v: Vec<f64> = ids.iter().filter_map(|id| by.get(id).copied()).collect();
            let _ = write!(s, " {} |", cell(&v));
        }
        s.push('\n');
    }

    // 4. Probe.
    let _ = writeln!(
        s,
        "\n## What crosses the channel: held-out R² of a linear probe\n"
    );
    let _ = writeln!(
        s,
        "Ridge regression of each quantity on the W message values (64 by default) one hemisphere reads at step t (t ≥ ℓ), intact `id` rollouts; a quarter of the trials held out (docs/channel.md says exactly what is regressed on what). `to_left`: the messages c_L the left hemisphere reads (sent by the right), `to_right`: c_R.\n"
    );
    let _ = writeln!(s, "| trained δ | quantity | to_left | to_right |");
    let _ = writeln!(s, "|---:|:---|---:|---:|");
    for (d, ids) in &runs {
        for (quantity, _) in PROBE_QUANTITIES {
            let r2 = |direction: &str| -> Vec<f64> {
                probes
                    .iter()
                    .filter(|p| {
                        p.quantity == quantity
                            && p.direction == direction
                            && ids.contains(p.key.run_id.as_str())
                    })
                    .filter_map(|p| p.r2)
                    .collect()
            };
            let _ = writeln!(
                s,
                "| {d} | `{quantity}` | {} | {} |",
                cell(&r2("to_left")),
                cell(&r2("to_right"))
            );
        }
    }
    if let Some(dir) = figures {
        let _ = writeln!(s, "\n## Figures\n");
        for (stem, caption) in FIGURES {
            let _ = writeln!(s, "![{caption}]({dir}/{stem}.png)\n");
        }
    }
    s
}
