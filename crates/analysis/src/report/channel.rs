//! docs/channel.md: does the trained controller use its channel? Rendered from the
//! [`ChannelSummary`] of `channel.parquet` and `channel_probe.parquet`, and, once the narrow
//! channels' analyses are committed, their section (`super::bottleneck`); the same rows always
//! give the same bytes.

use std::fmt::Write as _;

use crate::channel::summary::{channel_summary, ChannelSummary, Spread};
use crate::channel::{CHANNEL_EVAL_DELAYS, LINK_NOISE_MULTIPLES};
use std::path::Path;

use super::{read_text, ReportError};
use crate::schema::{read_parquet, ChannelRow, ParquetTable, ProbeRow};
use crate::text::number::{mean_sd, optional};
use crate::text::MdTable;

/// Mean ± sample sd.
fn cell(s: &Spread) -> String {
    mean_sd(s.mean, s.sd)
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
    render(&channel_summary(rows, probes), note, figures)
}

/// The committed channel results, from the root.
const RESULTS: &str = "results/channel_5000";

/// docs/channel.md from the committed channel results under `root`, with their NOTE.md.
///
/// # Errors
/// The Parquet files or the note cannot be read, or hold no channel row.
pub(crate) fn render_committed(root: &Path) -> Result<String, ReportError> {
    let dir = root.join(RESULTS);
    let rows: Vec<ChannelRow> = read_parquet(&dir.join(ChannelRow::FILE_NAME))?;
    let probes: Vec<ProbeRow> = read_parquet(&dir.join(ProbeRow::FILE_NAME))?;
    if rows.is_empty() {
        return Err(ReportError::Input {
            path: dir.join(ChannelRow::FILE_NAME),
            detail: "no channel rows".to_string(),
        });
    }
    let note = read_text(&dir.join("NOTE.md"))?;
    let figures = format!("../{RESULTS}/figures");
    let mut page = channel_markdown(&rows, &probes, Some(&note), Some(&figures));
    let narrow_figures = format!("../{}/figures", super::bottleneck::RESULTS);
    if let Some(section) =
        super::bottleneck::committed_section(root, &rows, &probes, &narrow_figures)?
    {
        page.push('\n');
        page.push_str(&section);
    }
    Ok(page)
}

/// The page from its summary.
pub(crate) fn render(
    summary: &ChannelSummary,
    note: Option<&str>,
    figures: Option<&str>,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Does the trained controller use its channel?\n");
    let _ = writeln!(
        s,
        "Generated from `channel.parquet` and `channel_probe.parquet` (written by `trainer channel RUNS_DIR --out DIR`; `analysis report` renders this file again from them, byte for byte). An analysis beyond the study (its title's question); the study itself lesions whole hemispheres only.\n"
    );
    if let Some(note) = note {
        let _ = writeln!(s, "{}\n", note.trim_end());
    }
    s.push_str(METHODS);
    s.push('\n');
    let _ = writeln!(s, "## The runs\n");
    let total = summary.total();
    let _ = writeln!(
        s,
        "- {total} bilateral w/ CC run(s): {}.",
        summary
            .runs
            .iter()
            .map(|(d, ids)| format!("δ = {d}: {}", ids.len()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "- Parameters verified against their checksum: {} of {total} (the others' `best.safetensors` predate checksums).",
        total - summary.unverified
    );
    let _ = writeln!(
        s,
        "- Every number is the `id` condition's success rate SR (docs/protocol.md §5) unless said otherwise; cells are mean ± sample SD over runs."
    );
    let _ = writeln!(s, "- Runs:");
    for ids in summary.runs.values() {
        for id in ids {
            let _ = writeln!(s, "  - `{id}`");
        }
    }

    let _ = writeln!(s, "\n## SR with the channel cut, per trained δ\n");
    let _ = writeln!(
        s,
        "Paired over runs (same run intact and cut, the same evaluation draws); Wilcoxon signed-rank test of cut − intact, two-sided.\n"
    );
    let lesions = MdTable::new(&[
        "δ",
        "lesion",
        "runs",
        "SR intact",
        "SR lesioned",
        "mean difference",
        "p",
    ])
    .align("rlrrrrr")
    .rows(summary.lesions.iter().map(|c| {
        [
            c.delay.to_string(),
            format!("`{}`", c.lesion),
            c.pairs.to_string(),
            cell(&c.intact),
            cell(&c.lesioned),
            cell(&c.difference),
            optional(c.p_value),
        ]
    }));
    s.push_str(&lesions.render());

    let _ = writeln!(s, "\n## SR with the channel's delay changed at inference\n");
    let _ = writeln!(
        s,
        "Rows: the δ the run was trained at; columns: the δ' its channel's lag is set to (lag max(δ', 1)).\n"
    );
    let header: Vec<String> = std::iter::once("trained δ".to_string())
        .chain(CHANNEL_EVAL_DELAYS.iter().map(|d| format!("δ' = {d}")))
        .collect();
    let delays =
        MdTable::new(&header)
            .align(&"r".repeat(header.len()))
            .rows(summary.delays.iter().map(|(d, cells)| {
                std::iter::once(d.to_string())
                    .chain(cells.iter().map(cell))
                    .collect::<Vec<_>>()
            }));
    s.push_str(&delays.render());

    let _ = writeln!(s, "\n## SR with noise on the link\n");
    let _ = writeln!(
        s,
        "Gaussian noise on every message element, std = multiple × that element's RMS over the run's own intact `id` rollouts (steps t ≥ ℓ). Multiple 0 is the intact model.\n"
    );
    let header: Vec<String> = ["trained δ", "mean element RMS (c_L, c_R)", "0"]
        .iter()
        .map(|h| h.to_string())
        .chain(LINK_NOISE_MULTIPLES.iter().map(|m| m.to_string()))
        .collect();
    let noise =
        MdTable::new(&header)
            .align(&"r".repeat(header.len()))
            .rows(summary.link_noise.iter().map(|c| {
                [
                    c.delay.to_string(),
                    format!("{}, {}", cell(&c.rms_to_left), cell(&c.rms_to_right)),
                    cell(&c.intact),
                ]
                .into_iter()
                .chain(c.noisy.iter().map(cell))
                .collect::<Vec<_>>()
            }));
    s.push_str(&noise.render());

    let _ = writeln!(
        s,
        "\n## What crosses the channel: held-out R² of a linear probe\n"
    );
    let _ = writeln!(
        s,
        "Ridge regression of each quantity on the W message values (64 by default) one hemisphere reads at step t (t ≥ ℓ), intact `id` rollouts; a quarter of the trials held out (docs/channel.md says exactly what is regressed on what). `to_left`: the messages c_L the left hemisphere reads (sent by the right), `to_right`: c_R.\n"
    );
    let probes = MdTable::new(&["trained δ", "quantity", "to_left", "to_right"])
        .align("rlrr")
        .rows(summary.probes.iter().map(|c| {
            [
                c.delay.to_string(),
                format!("`{}`", c.quantity),
                cell(&c.to_left),
                cell(&c.to_right),
            ]
        }));
    s.push_str(&probes.render());
    if let Some(dir) = figures {
        let _ = writeln!(s, "\n## Figures\n");
        for (stem, caption) in FIGURES {
            let _ = writeln!(s, "![{caption}]({dir}/{stem}.png)\n");
        }
    }
    s
}
