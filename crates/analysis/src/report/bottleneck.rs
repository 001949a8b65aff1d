//! docs/channel.md's section on narrow channels: the channel analyses of the bottleneck sweep's
//! runs (`channel_width` W < 64) beside those of their W = 64 counterparts (the converged sweep's
//! runs with the same δ, k, λ and seed), per W and δ: SR intact and with the channel cut (paired,
//! Wilcoxon), SR under link noise, and the probe's held-out R². With W < 64 the message is no
//! longer an invertible image of the sender's state, so the probe's R² says what the channel
//! keeps. The numbers come from [`channel_summary`] per W; this module only selects and renders.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use controllers::Lesion;

use super::{read_text, ReportError};
use crate::channel::summary::{channel_summary, ChannelSummary, Spread};
use crate::channel::LINK_NOISE_MULTIPLES;
use crate::schema::{read_parquet, ChannelRow, ParquetTable, ProbeRow, RunKey};
use crate::text::number::{mean_sd, optional};
use crate::text::MdTable;

/// The bottleneck sweep's file, from the root.
pub(crate) const SWEEP: &str = "configs/sweeps/bottleneck.toml";
/// `trainer channel`'s output on the bottleneck sweep's runs, from the root.
pub(crate) const RESULTS: &str = "results/channel_bottleneck";
/// The channel width of the default model (the hidden state's size).
const DEFAULT_WIDTH: usize = 64;

/// The figure the section links, drawn by
/// `scripts/channel_figures.py results/channel_bottleneck --widths-from results/bottleneck/runs --wide
/// results/channel_5000`.
pub(crate) const FIGURE: (&str, &str) = (
    "channel_width",
    "SR intact and with the channel cut against the channel width W, per trained δ",
);

/// The rows of one channel width.
pub(crate) struct WidthRows {
    pub width: usize,
    pub rows: Vec<ChannelRow>,
    pub probes: Vec<ProbeRow>,
}

/// Whether two run keys are the same setting apart from the channel width (the run id differs).
fn same_setting(a: &RunKey, b: &RunKey) -> bool {
    a.model == b.model
        && a.energy_lambda == b.energy_lambda
        && a.noise_k == b.noise_k
        && a.seed == b.seed
}

/// The group of `width` in `by`, made empty if it is not there.
fn group(by: &mut BTreeMap<usize, WidthRows>, width: usize) -> &mut WidthRows {
    by.entry(width).or_insert_with(|| WidthRows {
        width,
        rows: Vec::new(),
        probes: Vec::new(),
    })
}

/// Groups the bottleneck rows by their run's W (`widths`: run id → W) and adds the rows of the
/// W = 64 runs (`wide`, `wide_probes`) whose setting matches a bottleneck run's; ordered by W.
pub(crate) fn rows_by_width(
    narrow: Vec<ChannelRow>,
    narrow_probes: Vec<ProbeRow>,
    widths: &BTreeMap<String, usize>,
    wide: &[ChannelRow],
    wide_probes: &[ProbeRow],
) -> Vec<WidthRows> {
    let mut by: BTreeMap<usize, WidthRows> = BTreeMap::new();
    let keys: Vec<RunKey> = narrow.iter().map(|r| r.metrics.key.clone()).collect();
    for r in narrow {
        if let Some(&w) = widths.get(&r.metrics.key.run_id) {
            group(&mut by, w).rows.push(r);
        }
    }
    for p in narrow_probes {
        if let Some(&w) = widths.get(&p.key.run_id) {
            group(&mut by, w).probes.push(p);
        }
    }
    let matches = |k: &RunKey| keys.iter().any(|n| same_setting(n, k));
    let wide_rows: Vec<ChannelRow> = wide
        .iter()
        .filter(|r| matches(&r.metrics.key))
        .cloned()
        .collect();
    let wide_probes: Vec<ProbeRow> = wide_probes
        .iter()
        .filter(|p| matches(&p.key))
        .cloned()
        .collect();
    if !wide_rows.is_empty() {
        by.insert(
            DEFAULT_WIDTH,
            WidthRows {
                width: DEFAULT_WIDTH,
                rows: wide_rows,
                probes: wide_probes,
            },
        );
    }
    by.into_values().collect()
}

/// The section from the committed files under `root`, `None` while the bottleneck analyses are
/// not committed. `wide`, `wide_probes`: the W = 64 rows the page already read.
///
/// # Errors
/// The sweep file cannot be expanded; a committed Parquet file cannot be read.
pub(crate) fn committed_section(
    root: &Path,
    wide: &[ChannelRow],
    wide_probes: &[ProbeRow],
    figures: &str,
) -> Result<Option<String>, ReportError> {
    let dir = root.join(RESULTS);
    if !dir.join(ChannelRow::FILE_NAME).exists() {
        return Ok(None);
    }
    let narrow: Vec<ChannelRow> = read_parquet(&dir.join(ChannelRow::FILE_NAME))?;
    let narrow_probes: Vec<ProbeRow> = read_parquet(&dir.join(ProbeRow::FILE_NAME))?;
    let sweep = root.join(SWEEP);
    let runs = experiment::SweepSpec::load(&sweep)
        .and_then(|s| s.runs())
        .map_err(|e| ReportError::Input {
            path: sweep.clone(),
            detail: e.to_string(),
        })?;
    let widths: BTreeMap<String, usize> = runs
        .into_iter()
        .map(|r| (r.run_id, r.config.channel_width))
        .collect();
    let note = read_text(&dir.join("NOTE.md"))?;
    let groups = rows_by_width(narrow, narrow_probes, &widths, wide, wide_probes);
    Ok(Some(render(&groups, &note, figures)))
}

/// The per-W summaries.
fn summaries(groups: &[WidthRows]) -> Vec<(usize, ChannelSummary)> {
    groups
        .iter()
        .map(|g| (g.width, channel_summary(&g.rows, &g.probes)))
        .collect()
}

/// Mean ± sample sd.
fn cell(s: &Spread) -> String {
    mean_sd(s.mean, s.sd)
}

/// The section's Markdown.
pub(crate) fn render(groups: &[WidthRows], note: &str, figures: &str) -> String {
    let summaries = summaries(groups);
    let mut s = String::new();
    let _ = writeln!(s, "## How narrow can the channel be?\n");
    let _ = writeln!(
        s,
        "Beyond the study (it names communication bottlenecks as future work). [`{SWEEP}`](../{SWEEP}) trains Bi w/ CC with messages of W ∈ {{1, 4, 16}} values per direction (`channel_width`; each map is (W, 64)) at δ ∈ {{0, 5}}, k = 0.1, λ = 10⁻³, seeds 0 and 1; the W = 64 rows are the converged sweep's runs of the same settings, from the tables above. `trainer channel` analysed every run the same way ([`{RESULTS}`](../{RESULTS})).\n"
    );
    let _ = writeln!(s, "{}\n", note.trim_end());
    let header: Vec<String> = [
        "W",
        "δ",
        "runs",
        "SR intact",
        "SR, channel cut",
        "cut − intact",
        "p",
    ]
    .iter()
    .map(|h| h.to_string())
    .chain(
        LINK_NOISE_MULTIPLES
            .iter()
            .map(|m| format!("SR, link noise {m}")),
    )
    .collect();
    let mut t = MdTable::new(&header).align(&"r".repeat(header.len()));
    for (width, summary) in &summaries {
        for c in summary
            .lesions
            .iter()
            .filter(|c| c.lesion == Lesion::ChannelCut)
        {
            let noise = summary.link_noise.iter().find(|n| n.delay == c.delay);
            let mut row = vec![
                width.to_string(),
                c.delay.to_string(),
                c.pairs.to_string(),
                cell(&c.intact),
                cell(&c.lesioned),
                cell(&c.difference),
                optional(c.p_value),
            ];
            row.extend(LINK_NOISE_MULTIPLES.iter().enumerate().map(|(i, _)| {
                noise
                    .and_then(|n| n.noisy.get(i))
                    .map_or_else(|| crate::text::number::MISSING.to_string(), cell)
            }));
            t.row(row);
        }
    }
    let _ = writeln!(
        s,
        "SR (`id`, mean ± sample SD over runs) intact and with both directions cut, paired over the runs of each (W, δ) with the two-sided Wilcoxon signed-rank p of cut − intact (with 2 runs the smallest possible p is 0.5: the test can say nothing here, the differences can); then the SR under link noise of std = multiple × each element's RMS.\n"
    );
    s.push_str(&t.render());
    let _ = writeln!(
        s,
        "\nThe probe's held-out R² (mean ± SD over runs) per quantity, for the messages each hemisphere reads (`to_left`: c_L, sent by the right; `to_right`: c_R), by W and δ. A message of W values can carry at most W independent linear features of the sender's state.\n"
    );
    let mut t = MdTable::new(&["W", "δ", "quantity", "to_left", "to_right"]).align("rrlrr");
    for (width, summary) in &summaries {
        for c in &summary.probes {
            t.row([
                width.to_string(),
                c.delay.to_string(),
                format!("`{}`", c.quantity),
                cell(&c.to_left),
                cell(&c.to_right),
            ]);
        }
    }
    s.push_str(&t.render());
    let (stem, caption) = FIGURE;
    let _ = writeln!(s, "\n![{caption}]({figures}/{stem}.png)\n");
    let runs: Vec<String> = summaries
        .iter()
        .flat_map(|(w, summary)| {
            summary
                .runs
                .values()
                .flatten()
                .map(move |id| format!("W = {w}: `{id}`"))
        })
        .collect();
    let _ = writeln!(s, "Runs: {}.", runs.join("; "));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::{ChannelAnalysis, Condition, MetricsRow};
    use controllers::ModelSpec;
    use experiment::RunStatus;

    fn key(run_id: &str, delay_steps: usize, seed: u64, noise_k: f64) -> RunKey {
        RunKey {
            run_id: run_id.to_string(),
            model: ModelSpec::BilateralCc { delay_steps },
            energy_lambda: 1e-3,
            noise_k,
            seed,
        }
    }

    fn lesion_row(key: &RunKey, lesion: Lesion, sr: f64) -> ChannelRow {
        ChannelRow {
            analysis: ChannelAnalysis::Lesion,
            setting: lesion.as_str().to_string(),
            eval_delay_steps: key.model.delay_steps().unwrap_or(0) as u32,
            link_noise_multiple: None,
            link_rms_to_left: None,
            link_rms_to_right: None,
            parameters_verified: true,
            metrics: MetricsRow {
                success_rate: Some(sr),
                ..MetricsRow::empty(key.clone(), Condition::Id, lesion, RunStatus::Done)
            },
        }
    }

    fn probe(key: &RunKey, quantity: &str, r2: f64) -> ProbeRow {
        ProbeRow {
            key: key.clone(),
            direction: "to_left".to_string(),
            quantity: quantity.to_string(),
            dims: 1,
            train_samples: 10,
            test_samples: 5,
            r2: Some(r2),
            parameters_verified: true,
        }
    }

    #[test]
    fn rows_group_by_width_with_the_wide_runs_of_the_same_settings() {
        let narrow_a = key("cc-d0-w1-seed0", 0, 0, 0.1);
        let narrow_b = key("cc-d0-w1-seed1", 0, 1, 0.1);
        let narrow_c = key("cc-d0-w4-seed0", 0, 0, 0.1);
        let wide_match = key("cc-d0-seed0", 0, 0, 0.1);
        let wide_other_k = key("cc-d0-k0-seed0", 0, 0, 0.0);
        let narrow = vec![
            lesion_row(&narrow_a, Lesion::None, 0.8),
            lesion_row(&narrow_a, Lesion::ChannelCut, 0.2),
            lesion_row(&narrow_b, Lesion::None, 0.6),
            lesion_row(&narrow_b, Lesion::ChannelCut, 0.1),
            lesion_row(&narrow_c, Lesion::None, 0.5),
            // A run the sweep file does not list is left out.
            lesion_row(&key("stray", 0, 0, 0.1), Lesion::None, 0.9),
        ];
        let widths: BTreeMap<String, usize> = [
            (narrow_a.run_id.clone(), 1),
            (narrow_b.run_id.clone(), 1),
            (narrow_c.run_id.clone(), 4),
        ]
        .into_iter()
        .collect();
        let wide = vec![
            lesion_row(&wide_match, Lesion::None, 0.9),
            lesion_row(&wide_other_k, Lesion::None, 0.3),
        ];
        let probes = vec![probe(&narrow_a, "left_active", 0.25)];
        let wide_probes = vec![
            probe(&wide_match, "left_active", 0.99),
            probe(&wide_other_k, "left_active", 0.5),
        ];
        let groups = rows_by_width(narrow, probes, &widths, &wide, &wide_probes);
        let got: Vec<(usize, usize, usize)> = groups
            .iter()
            .map(|g| (g.width, g.rows.len(), g.probes.len()))
            .collect();
        assert_eq!(got, vec![(1, 4, 1), (4, 1, 0), (64, 1, 1)]);
        assert_eq!(groups[2].rows[0].metrics.key.run_id, "cc-d0-seed0");
        assert_eq!(groups[2].probes[0].r2, Some(0.99));

        // W = 1, δ = 0: intact 0.7 ± 0.1414, cut 0.15 ± 0.07071, cut − intact −0.55 ± 0.07071.
        let text = render(&groups, "The paragraph.", "figs");
        let line = text
            .lines()
            .find(|l| l.starts_with("| 1 | 0 | 2 |"))
            .unwrap_or_else(|| panic!("{text}"));
        assert!(
            line.contains("| 0.7 ± 0.1414 | 0.15 ± 0.07071 | -0.55 ± 0.07071 |"),
            "{line}"
        );
        assert!(text.contains("The paragraph."));
        assert!(text.contains("](figs/channel_width.png)"));
    }
}
