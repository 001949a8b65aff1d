//! `docs/sensitivity.md`, from `sensitivity_runs.parquet`, `sensitivity_alternatives.parquet`,
//! `sensitivity_noise.parquet`, the study's numbers and (optionally) two `verdicts.parquet` only: the
//! same inputs always give the same bytes (no timestamps; every list in a fixed order).

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::Path;

use controllers::ModelSpec;

use super::error::ReportError;
use crate::schema::{read_parquet, ParquetTable};
use crate::sensitivity::alternatives::{AlternativeRow, SensitivityRunRow};
use crate::sensitivity::choice::Alternative;
use crate::sensitivity::noise::NoiseRow;
use crate::sensitivity::orderings::judge_orderings;
use crate::sensitivity::{variant_label, variant_order, SENSITIVITY_METRICS};
use crate::statistic::smallest_two_sided_p;
use crate::study::Study;
use crate::table::{POOLED, SIGNIFICANCE_LEVEL};
use crate::text::number::{mean_sd, number, optional};
use crate::text::MdTable;
use crate::verdict::{compare_verdicts, VerdictChange, VerdictRow};

/// The committed page's default-protocol runs: the results set (from the repository's root)
/// whose runs are the sensitivity runs' counterparts and carry the evaluation draws.
pub(crate) const DEFAULT_RESULTS: &str = "results/reduced_5000";

/// Everything the report is rendered from.
#[derive(Debug, Clone, Copy)]
pub struct ReportInputs<'a> {
    /// `sensitivity_runs.parquet`.
    pub runs: &'a [SensitivityRunRow],
    /// `sensitivity_alternatives.parquet`.
    pub alternatives: &'a [AlternativeRow],
    /// `sensitivity_noise.parquet`.
    pub noise: &'a [NoiseRow],
    /// The study's values.
    pub study: &'a Study,
    /// The verdict comparison, if given: the single-draw results set's name (its directory from
    /// the repository's root) and each claim's two verdicts.
    pub verdicts: Option<(&'a str, &'a [VerdictChange])>,
}

/// A Markdown table: the `header` row, the alignment letters `align` (`l`/`r`), then one row
/// per item of `rows`.
fn md_table(
    s: &mut String,
    header: &[&str],
    align: &str,
    rows: impl IntoIterator<Item = Vec<String>>,
) {
    s.push_str(&MdTable::new(header).align(align).rows(rows).render());
}

fn listed(ids: &[String]) -> String {
    ids.iter()
        .map(|id| format!("`{id}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn verdict(h: Option<bool>) -> &'static str {
    match h {
        Some(true) => "holds",
        Some(false) => "does not hold",
        None => "undetermined (a variant has no pairs)",
    }
}

/// The rows of one alternative, metric-major in [`SENSITIVITY_METRICS`] order then
/// [`UPDATES_TRAINED`], each metric's variants in [`variant_order`] then pooled.
fn rows_of<'a>(rows: &'a [AlternativeRow], alternative: &Alternative) -> Vec<&'a AlternativeRow> {
    let metric_index = |m: &str| {
        SENSITIVITY_METRICS
            .iter()
            .position(|s| s.name == m)
            .unwrap_or(SENSITIVITY_METRICS.len())
    };
    let mut v: Vec<&AlternativeRow> = rows
        .iter()
        .filter(|r| &r.alternative == alternative)
        .collect();
    v.sort_by_key(|r| {
        (
            metric_index(&r.metric),
            r.model.map_or((u8::MAX, 0), variant_order),
        )
    });
    v
}

fn study_cell(study: &Study, row: &AlternativeRow) -> String {
    let Some(model) = row.model else {
        return "–".to_string();
    };
    match row.metric.as_str() {
        "success_rate" => study.success_rate_for(model).map_or_else(
            || "–".to_string(),
            |(column, (m, s))| format!("{} ± {} ({column})", number(m), number(s)),
        ),
        "energy" => {
            let (lo, hi) = study.energy_range();
            format!("{}–{} (Table 1 range)", number(lo), number(hi))
        }
        _ => "–".to_string(),
    }
}

fn methods(s: &mut String, inputs: &ReportInputs<'_>) {
    let pooled_m: BTreeSet<usize> = inputs
        .alternatives
        .iter()
        .filter(|r| r.model.is_none())
        .map(|r| r.comparisons)
        .collect();
    let variant_m: BTreeSet<usize> = inputs
        .alternatives
        .iter()
        .filter(|r| r.model.is_some())
        .map(|r| r.comparisons)
        .collect();
    let factor = |m: &BTreeSet<usize>| {
        m.iter()
            .map(|x| format!("×{x}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let max_variant_pairs = inputs
        .alternatives
        .iter()
        .filter(|r| r.model.is_some())
        .map(|r| r.n_pairs)
        .max();
    let _ = writeln!(s, "## What was done\n");
    if let Some((set, _)) = inputs.verdicts {
        let _ = writeln!(
            s,
            "The default-protocol runs, the counterparts below and the runs of the evaluation-noise section, are those of `{set}`, whose single-draw verdicts are set beside their draw means at the end.\n"
        );
    }
    let _ = writeln!(
        s,
        "Each sensitivity run changes exactly one protocol choice from its default (identified from the run's resolved `config.toml`; a run that changes none or more than one of `hold_force_sampling`, `loss_normalization`, `patience` is refused). It is **paired** with the default-protocol run whose resolved config is its own with that choice back at the default, so the same model, δ, λ, k and seed and every other key (found by that config's run id among the default runs). Values are both runs' (`id`, `none`) rows of `metrics.parquet`, and the updates each trained: the `update` of the run's last `curves.parquet` row, i.e. its last validation (where an early-stopped run stopped, the cap for one that reached it, the last validation before a divergence). Per alternative and model variant, and pooled over the variants, over the pairs with a value in both runs: the mean default value, the mean alternative value, the mean ± sample SD (n − 1) of alternative − default, and the two-sided paired Wilcoxon signed-rank test of the same pairs (docs/protocol.md §6's method rule). Bonferroni per metric: the pooled tests {} (over the alternatives), the per-variant tests {} (over alternatives × variants); `\\*` marks adjusted p < {SIGNIFICANCE_LEVEL}.{}",
        if pooled_m.is_empty() { "–".to_string() } else { factor(&pooled_m) },
        if variant_m.is_empty() { "–".to_string() } else { factor(&variant_m) },
        // Said only when it holds: the smallest p of the most pairs, at the smallest factor.
        match (max_variant_pairs, variant_m.first()) {
            (Some(n), Some(&m))
                if n > 0 && smallest_two_sided_p(n) * m as f64 >= SIGNIFICANCE_LEVEL =>
            {
                format!(
                    " With at most {n} pairs per variant the smallest possible two-sided p is 2/2^{n} = {}, so a per-variant test cannot be significant after correction; those rows are descriptive.",
                    number(smallest_two_sided_p(n))
                )
            }
            _ => String::new(),
        }
    );
    let _ = writeln!(
        s,
        "\n**Hold conditions.** Each run is evaluated under its own training `hold_force_sampling`: a `per_trial` run's `id` and hold-condition rollouts draw one constant force per trial, its default counterpart's (`per_step`) a force every step. The hold metrics of that alternative therefore compare two controllers on two different hold tasks, each the one it was trained for. The other alternatives are evaluated with the default `per_step` forces, like their counterparts."
    );
    let _ = writeln!(
        s,
        "\n**Orderings.** For each alternative, the modular-vs-monolithic ordering of SR (every bilateral variant's mean SR above Monolithic's) and the CCI ordering (Bi w/ CC with δ > 0 below every other variant) are judged on the means over that alternative's pairs, once from the default runs and once from the alternative runs; no test. The study's values stand beside ours where it has them (`docs/study_numbers.toml`: SR per column, Bi w/ CC δ > 0 being the study's mean over δ ∈ {{5, 10, 20}}, and the range of its Table 1 energy row); they are over the study's whole grid (every λ, k and 10 seeds), ours over the sensitivity sweep's settings."
    );
    let _ = writeln!(
        s,
        "\n**Evaluation noise.** Draw 0 is a run's `metrics.parquet`, the protocol's single draw and the headline result; draws 1..E are its `evaluation_draws.parquet` (`trainer evaluate RUNS --draws E`: the same best parameters under other evaluation trials and noise, shared by every run of one seed). Per metric and variant, on the (`id`, `none`) rows of the runs with extra draws: the **within-run SD** is the mean over runs of each run's sample SD across its 1 + E draws; the **between-seed SD** is the mean over the variant's (λ, k) cells with at least two seeds of the sample SD across those seeds of the draw-0 value (seeds differ in training and in the evaluation draw, so it contains the draw-to-draw noise as well). `analysis draw-means` writes each run's metrics as the mean over its 1 + E draws in the schema of `metrics.parquet`; the verdicts of docs/reproduction.md under those means are compared with the single-draw verdicts in the last section when that comparison is given."
    );
    let _ = writeln!(
        s,
        "\n**Left out.** A sensitivity run without metrics (not yet trained or evaluated) or whose counterpart has none is in no mean and no test; both are named below. A metric null in either run of a pair leaves that pair out of that metric only (the pairs column counts what remains). Runs without extra draws are left out of the noise table (counted there). Without a verdict comparison the last section says so.\n"
    );
}

fn section_runs(s: &mut String, runs: &[SensitivityRunRow]) {
    let _ = writeln!(s, "## The runs\n");
    if runs.is_empty() {
        let _ = writeln!(
            s,
            "No sensitivity run was found or expected: nothing below has numbers.\n"
        );
        return;
    }
    let alternatives: BTreeSet<&Alternative> = runs.iter().map(|r| &r.alternative).collect();
    md_table(
        s,
        &[
            "alternative",
            "runs",
            "evaluated",
            "counterpart found",
            "counterpart evaluated",
            "paired",
            "hold_force_sampling (training and evaluation)",
        ],
        "lrrrrrl",
        alternatives.iter().map(|a| {
            let of: Vec<&SensitivityRunRow> =
                runs.iter().filter(|r| &r.alternative == *a).collect();
            let forces: BTreeSet<&str> =
                of.iter().map(|r| r.hold_force_sampling.as_str()).collect();
            let count = |keep: fn(&SensitivityRunRow) -> bool| {
                of.iter().filter(|r| keep(r)).count().to_string()
            };
            vec![
                format!("`{a}`"),
                of.len().to_string(),
                count(|r| r.evaluated),
                count(|r| r.counterpart_found),
                count(|r| r.counterpart_evaluated),
                count(SensitivityRunRow::paired),
                forces
                    .iter()
                    .map(|f| format!("`{f}`"))
                    .collect::<Vec<_>>()
                    .join(", "),
            ]
        }),
    );
    let paired = runs.iter().filter(|r| r.paired()).count();
    if paired == 0 {
        let _ = writeln!(
            s,
            "\nNo sensitivity run is paired yet (none evaluated, or none with an evaluated default counterpart): the comparison sections have no numbers."
        );
    }
    let not_evaluated: Vec<String> = runs
        .iter()
        .filter(|r| !r.evaluated)
        .map(|r| r.run_id.clone())
        .collect();
    if !not_evaluated.is_empty() {
        let _ = writeln!(
            s,
            "\nSensitivity runs without metrics (expected by the sweep or not yet evaluated), {}: {}.",
            not_evaluated.len(),
            listed(&not_evaluated)
        );
    }
    let missing: Vec<String> = runs
        .iter()
        .filter(|r| r.evaluated && !r.counterpart_evaluated)
        .map(|r| {
            format!(
                "`{}` (counterpart `{}`, {})",
                r.run_id,
                r.counterpart_run_id,
                if r.counterpart_found {
                    "found, not evaluated"
                } else {
                    "not found"
                }
            )
        })
        .collect();
    if !missing.is_empty() {
        let _ = writeln!(
            s,
            "\nEvaluated sensitivity runs whose default counterpart has no metrics, {}: {}.",
            missing.len(),
            missing.join(", ")
        );
    }
    let stopped: Vec<String> = runs
        .iter()
        .filter(|r| r.paired())
        .map(|r| {
            format!(
                "`{}` {} ({}) vs {} ({})",
                r.run_id,
                r.updates_trained.map_or("–".to_string(), |u| u.to_string()),
                r.status.map_or("no status", |st| st.as_str()),
                r.counterpart_updates_trained
                    .map_or("–".to_string(), |u| u.to_string()),
                r.counterpart_status.map_or("no status", |st| st.as_str()),
            )
        })
        .collect();
    if !stopped.is_empty() {
        let _ = writeln!(
            s,
            "\nUpdates trained and status of each paired run, alternative vs default:\n"
        );
        for line in stopped {
            let _ = writeln!(s, "- {line}");
        }
    }
    s.push('\n');
}

fn section_alternative(
    s: &mut String,
    alternative: &Alternative,
    rows: &[&AlternativeRow],
    study: &Study,
) {
    let _ = writeln!(s, "## `{alternative}` against the default\n");
    let _ = writeln!(
        s,
        "{}; the default is `{}`. Alternative − default, paired by run.\n",
        capitalised(&alternative.description()),
        Alternative::default_of(alternative.choice)
    );
    if rows.iter().all(|r| r.n_pairs == 0) {
        let _ = writeln!(s, "No pairs yet: no numbers.\n");
        return;
    }
    md_table(
        s,
        &[
            "metric",
            "variant",
            "pairs",
            "default",
            "alternative",
            "difference ± sd",
            "p",
            "p adjusted",
            "study",
        ],
        "llrrrrrrl",
        rows.iter().map(|r| {
            let star = if r.test.significant == Some(true) {
                "\\*"
            } else {
                ""
            };
            vec![
                r.metric.clone(),
                if r.model.is_none() {
                    format!("**{POOLED}**")
                } else {
                    r.variant.clone()
                },
                r.n_pairs.to_string(),
                optional(r.mean_default),
                optional(r.mean_alternative),
                format!(
                    "{}{star}",
                    mean_sd(r.test.mean_difference, r.test.sd_difference)
                ),
                optional(r.test.p_value),
                r.test.p_adjusted.map_or_else(
                    || "–".to_string(),
                    |p| format!("{} (×{})", number(p), r.comparisons),
                ),
                study_cell(study, r),
            ]
        }),
    );
    s.push('\n');
}

fn capitalised(text: &str) -> String {
    let mut c = text.chars();
    match c.next() {
        Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
        None => String::new(),
    }
}

fn section_orderings(s: &mut String, alternatives: &[AlternativeRow]) {
    let _ = writeln!(s, "## The orderings under each alternative\n");
    let judged = judge_orderings(alternatives);
    if judged.is_empty() {
        let _ = writeln!(s, "No alternative has rows yet.\n");
        return;
    }
    let _ = writeln!(
        s,
        "Means over each alternative's pairs (the default column: the same pairs' default runs).\n"
    );
    let text = |m: &[(ModelSpec, Option<f64>)]| {
        m.iter()
            .map(|(model, v)| format!("{} {}", variant_label(*model), optional(*v)))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let rows = judged.iter().map(|j| {
        vec![
            format!("`{}`", j.alternative),
            j.ordering.claim().to_string(),
            verdict(j.under_default).to_string(),
            text(&j.default_means),
            verdict(j.under_alternative).to_string(),
            text(&j.alternative_means),
        ]
    });
    md_table(
        s,
        &[
            "alternative",
            "ordering",
            "under the default",
            "means (default)",
            "under the alternative",
            "means (alternative)",
        ],
        "llllll",
        rows,
    );
    s.push('\n');
}

fn section_noise(s: &mut String, noise: &[NoiseRow]) {
    let _ = writeln!(s, "## Evaluation noise: within-run vs between-seed SD\n");
    let with_draws: usize = noise
        .iter()
        .filter(|r| r.metric == SENSITIVITY_METRICS[0].name)
        .map(|r| r.n_runs)
        .sum();
    if with_draws == 0 {
        let without: usize = noise
            .iter()
            .filter(|r| r.metric == SENSITIVITY_METRICS[0].name)
            .map(|r| r.runs_without_draws)
            .sum();
        let _ = writeln!(
            s,
            "No run has extra evaluation draws yet ({without} run(s) with metrics only): no noise table. `trainer evaluate RUNS --draws E` writes them.\n"
        );
        return;
    }
    let draws: BTreeSet<u32> = noise
        .iter()
        .filter(|r| r.n_runs > 0)
        .map(|r| r.draws)
        .collect();
    let _ = writeln!(
        s,
        "{with_draws} run(s) with {} draws each (draw 0 and E extra); (`id`, `none`) rows.\n",
        draws
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    md_table(
        s,
        &[
            "metric",
            "variant",
            "runs",
            "within-run SD",
            "(λ, k) cells",
            "between-seed SD",
            "within / between",
        ],
        "llrrrrr",
        noise.iter().map(|r| {
            vec![
                r.metric.clone(),
                r.variant.clone(),
                r.n_runs.to_string(),
                optional(r.within_run_sd),
                r.n_cells.to_string(),
                optional(r.between_seed_sd),
                optional(r.within_to_between()),
            ]
        }),
    );
    let first: Vec<&NoiseRow> = noise
        .iter()
        .filter(|r| r.metric == SENSITIVITY_METRICS[0].name)
        .collect();
    let without: Vec<String> = first
        .iter()
        .filter(|r| r.runs_without_draws > 0)
        .map(|r| format!("{} {}", r.variant, r.runs_without_draws))
        .collect();
    if !without.is_empty() {
        let _ = writeln!(
            s,
            "\nRuns with metrics but no extra draws (left out): {}.",
            without.join(", ")
        );
    }
    let unverified: usize = first.iter().map(|r| r.runs_unverified).sum();
    let _ = writeln!(
        s,
        "\nRuns whose extra draws evaluated `best.safetensors` without a verified checksum: {unverified}.\n"
    );
}

fn section_verdicts(s: &mut String, verdicts: Option<(&str, &[VerdictChange])>) {
    let Some((set, rows)) = verdicts else {
        let _ = writeln!(s, "## The verdicts under 1 + E draws\n");
        let _ = writeln!(
            s,
            "Not given: the verdict comparison (the `verdicts.parquet` of the single-draw results and of the draw-mean results, from `analysis verdicts`) was not passed to `analysis sensitivity-report --verdicts`.\n"
        );
        return;
    };
    let _ = writeln!(s, "## The verdicts of `{set}` under 1 + E draws\n");
    let changed = rows.iter().filter(|r| r.changed()).count();
    let _ = writeln!(
        s,
        "{} claim(s); the verdict changes for {changed} when each run's metrics are the mean over its 1 + E draws.\n",
        rows.len()
    );
    md_table(
        s,
        &[
            "id",
            "claim",
            "single draw",
            "mean over 1 + E draws",
            "changed",
        ],
        "rllll",
        rows.iter().map(|r| {
            vec![
                r.number.to_string(),
                r.title.clone(),
                r.first.clone(),
                r.second.clone(),
                if r.changed() { "**yes**" } else { "no" }.to_string(),
            ]
        }),
    );
    s.push('\n');
}

/// The report's Markdown (`docs/sensitivity.md`).
pub fn sensitivity_markdown(inputs: &ReportInputs<'_>) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Protocol sensitivity: do the conclusions depend on the choices the study left open?\n"
    );
    let _ = writeln!(
        s,
        "Generated by `analysis report` (`analysis sensitivity-report DIR` for another directory) from `sensitivity_runs.parquet`, `sensitivity_alternatives.parquet` and `sensitivity_noise.parquet` (written by `analysis sensitivity`; `scripts/sensitivity_report.sh` runs both), the study's numbers in `docs/study_numbers.toml` and, when given, a verdict comparison; the same inputs give this file byte for byte. The protocol's single evaluation draw stays the headline result (docs/reproduction.md), and no default changes because of this study: it reports.\n"
    );
    methods(&mut s, inputs);
    section_runs(&mut s, inputs.runs);
    let alternatives: BTreeSet<&Alternative> =
        inputs.alternatives.iter().map(|r| &r.alternative).collect();
    for a in alternatives {
        let rows = rows_of(inputs.alternatives, a);
        section_alternative(&mut s, a, &rows, inputs.study);
    }
    section_orderings(&mut s, inputs.alternatives);
    section_noise(&mut s, inputs.noise);
    section_verdicts(&mut s, inputs.verdicts);
    s.truncate(s.trim_end().len());
    s.push('\n');
    s
}

/// The page's text from `dir`'s three tables, the study file and, if given, the
/// `verdicts.parquet` of the single-draw results and of the draw-mean results.
///
/// # Errors
/// Read errors; a malformed study file; two verdict files of different claims.
pub fn render_sensitivity(
    dir: &Path,
    study: &Path,
    verdicts: Option<(&Path, &Path)>,
) -> Result<String, ReportError> {
    let runs: Vec<SensitivityRunRow> = read_parquet(&dir.join(SensitivityRunRow::FILE_NAME))?;
    let alternatives: Vec<AlternativeRow> = read_parquet(&dir.join(AlternativeRow::FILE_NAME))?;
    let noise: Vec<NoiseRow> = read_parquet(&dir.join(NoiseRow::FILE_NAME))?;
    let study = Study::load(study)?;
    let verdicts = verdicts
        .map(|(single, mean)| {
            let a: Vec<VerdictRow> = read_parquet(single)?;
            let b: Vec<VerdictRow> = read_parquet(mean)?;
            let set = a
                .first()
                .map_or_else(|| single.display().to_string(), |r| r.results.clone());
            compare_verdicts(&a, &b)
                .map(|rows| (set, rows))
                .map_err(|detail| ReportError::Input {
                    path: mean.to_path_buf(),
                    detail,
                })
        })
        .transpose()?;
    Ok(sensitivity_markdown(&ReportInputs {
        runs: &runs,
        alternatives: &alternatives,
        noise: &noise,
        study: &study,
        verdicts: verdicts
            .as_ref()
            .map(|(set, rows)| (set.as_str(), rows.as_slice())),
    }))
}

/// docs/sensitivity.md from the committed sensitivity results under `root`, with the verdicts of
/// the single-draw results beside those of the draw means.
///
/// # Errors
/// As [`render_sensitivity`].
pub(crate) fn render_committed(root: &Path) -> Result<String, ReportError> {
    let dir = root.join("results/sensitivity");
    let single = root.join(DEFAULT_RESULTS).join(VerdictRow::FILE_NAME);
    let mean = dir.join("draw_means/verdicts.parquet");
    render_sensitivity(
        &dir,
        &root.join(super::pages::STUDY),
        Some((&single, &mean)),
    )
}
