//! The channel analyses' Markdown report (docs/channel.md), from `channel.parquet` and
//! `channel_probe.parquet` rows only: the same rows always give the same bytes.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use controllers::Lesion;

use super::{EVAL_DELAYS, LINK_NOISE_MULTIPLES, QUANTITIES};
use crate::schema::{ChannelAnalysis, ChannelRow, Condition, ProbeRow};
use crate::statistic::{mean, sample_sd, wilcoxon_signed_rank};
use crate::table::format_number;

fn cell(values: &[f64]) -> String {
    match (mean(values), sample_sd(values)) {
        (Some(m), Some(s)) => format!("{} ± {}", format_number(m), format_number(s)),
        (Some(m), None) => format_number(m),
        _ => "–".to_string(),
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

/// The report's Markdown. `title_note` is a line said under the title (e.g. which runs these are).
pub fn channel_markdown(rows: &[ChannelRow], probes: &[ProbeRow], title_note: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Does the trained controller use its channel?\n");
    let _ = writeln!(s, "{title_note}\n");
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
        "- Every number is the `id` condition's success rate SR (docs/protocol.md §5) unless said otherwise; cells are mean ± sample SD over runs.\n"
    );

    // 1. Channel cut vs intact.
    let _ = writeln!(s, "## SR with the channel cut, per trained δ\n");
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
    let _ = write!(s, "| trained δ |");
    for d in EVAL_DELAYS {
        let _ = write!(s, " δ' = {d} |");
    }
    let _ = write!(s, "\n|---:|");
    for _ in EVAL_DELAYS {
        s.push_str("---:|");
    }
    s.push('\n');
    for (d, ids) in &runs {
        let _ = write!(s, "| {d} |");
        for e in EVAL_DELAYS {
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
    let _ = write!(s, "| trained δ | mean element RMS (c_L, c_R) | 0 |");
    for m in LINK_NOISE_MULTIPLES {
        let _ = write!(s, " {m} |");
    }
    let _ = write!(s, "\n|---:|---:|---:|");
    for _ in LINK_NOISE_MULTIPLES {
        s.push_str("---:|");
    }
    s.push('\n');
    for (d, ids) in &runs {
        let of_delay = |r: &&ChannelRow| {
            r.analysis == ChannelAnalysis::LinkNoise && ids.contains(r.metrics.key.run_id.as_str())
        };
        let rms_l: Vec<f64> = rows
            .iter()
            .filter(of_delay)
            .filter(|r| r.link_noise_multiple == Some(LINK_NOISE_MULTIPLES[0]))
            .filter_map(|r| r.link_rms_to_left)
            .collect();
        let rms_r: Vec<f64> = rows
            .iter()
            .filter(of_delay)
            .filter(|r| r.link_noise_multiple == Some(LINK_NOISE_MULTIPLES[0]))
            .filter_map(|r| r.link_rms_to_right)
            .collect();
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
        "Ridge regression of each quantity on the 64 message values one hemisphere reads at step t (t ≥ ℓ), intact `id` rollouts; a quarter of the trials held out (docs/channel.md says exactly what is regressed on what). `to_left`: the messages c_L the left hemisphere reads (sent by the right), `to_right`: c_R.\n"
    );
    let _ = writeln!(s, "| trained δ | quantity | to_left | to_right |");
    let _ = writeln!(s, "|---:|:---|---:|---:|");
    for (d, ids) in &runs {
        for (quantity, _) in QUANTITIES {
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
    s
}
