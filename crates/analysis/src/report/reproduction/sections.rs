//! The sections of docs/reproduction.md but "The sweep": the verdicts, the headline numbers, the
//! energy and λ, what the cap changed, the orderings with their evidence, the figures, what differs
//! from the study, the inputs' fingerprints. Each is one function of the page's [`Inputs`].

use std::collections::BTreeMap;

use controllers::{Lesion, ModelSpec, COMMANDS};
use experiment::RunStatus;
use sha2::{Digest, Sha256};

use super::inputs::{distinct, mean, variant_label, variant_order, Inputs};
use super::sweep::{settings_per_column, still_learning};
use crate::schema::{Condition, MetricsRow};
use crate::statistic::smallest_two_sided_p;
use crate::study::STUDY_COLUMNS;
use crate::table::{ColumnKind, LambdaCellRow, POOLED, POSITIVE_DELAYS, SIGNIFICANCE_LEVEL};
use crate::text::number::{fixed, grid_set, grid_value, percent, points, signed, significant};
use crate::text::MdTable;
use crate::verdict::{at_k, by_k, MonolithicByK, TABLE_FILES};

/// Fraction to percent.
const PERCENT: f64 = 100.0;
/// Hex digits of an input's SHA-256 printed.
const HASH_HEX_DIGITS: usize = 16;

fn or_na(x: Option<f64>, f: impl Fn(f64) -> String) -> String {
    x.map_or_else(|| "n/a".to_string(), f)
}

fn num(x: Option<f64>) -> String {
    or_na(x, |x| significant(x, 4))
}

fn pval(x: Option<f64>) -> String {
    or_na(x, |x| significant(x, 3))
}

fn pct(x: Option<f64>) -> String {
    percent(x, 2)
}

/// A table rendered without its last line break.
fn table(t: &MdTable) -> String {
    t.render().trim_end().to_string()
}

/// "Verdicts": one row per claim, then the rules.
pub(crate) fn section_summary(inputs: &Inputs) -> String {
    let t = MdTable::new(&["", "ordering or claim (study)", "verdict here", "parts"])
        .align("llll")
        .rows(inputs.claims.iter().map(|c| {
            [
                format!("({})", c.number),
                c.title.clone(),
                format!("**{}**", c.verdict().as_str()),
                c.part_counts(),
            ]
        }));
    [
        "## Verdicts".to_string(),
        String::new(),
        table(&t),
        String::new(),
        "Each ordering or claim is split into parts. A part with a test in the committed tables is *reproduced* when the means are in the study's order and the test is significant, *not reproduced* when the means are in the other order, *inconclusive* when they are in order but the test is not significant. A part without a test is judged by the means alone. Missing data make a part inconclusive. An ordering is reproduced when all its parts are, not reproduced when any part is not, inconclusive otherwise. Definitions: `crates/analysis/src/verdict/mod.rs` (module documentation).".to_string(),
        String::new(),
    ]
    .join("\n")
}

/// "The study's headline numbers beside ours".
pub(crate) fn section_headline(inputs: &Inputs) -> String {
    let study = &inputs.study;
    let table1 = inputs.results.table("table1");
    let m1 = table1.comparisons();
    let dpos = ColumnKind::CcPositiveDelay.label();
    let deltas: Vec<f64> = POSITIVE_DELAYS.iter().map(|&d| d as f64).collect();
    let study_file = std::path::Path::new(&inputs.sources.study)
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let mut lines = vec![
        "## The study's headline numbers beside ours".to_string(),
        String::new(),
        format!(
            "Success rate SR (docs/protocol.md §5), mean ± sample sd over matched settings (λ, k, seed), (id, none) rows; {dpos} averages δ ∈ {} within each setting. Ours from `table1.parquet`; the study's from `{study_file}` ({} settings per column). p: our paired Wilcoxon against {dpos}, Bonferroni ×{m1}.",
            grid_set(&deltas),
            study.design.matched_settings_per_column
        ),
        String::new(),
    ];
    let padj = format!("p×{m1}");
    let mut t = MdTable::new(&[
        "column",
        "study SR",
        "our SR",
        "ours − study (pp)",
        "settings",
        padj.as_str(),
    ]);
    for kind in STUDY_COLUMNS {
        let label = kind.label();
        let s = study.success_rate[&label];
        let theirs = format!("{} % ± {}", fixed(s.mean, 2), fixed(s.sd, 2));
        match table1.row("success_rate", &label) {
            None => t.row([
                label,
                theirs,
                "no runs".into(),
                String::new(),
                String::new(),
                String::new(),
            ]),
            Some(row) => t.row([
                label,
                theirs,
                format!(
                    "{} ± {}",
                    pct(row.mean),
                    or_na(row.sd, |sd| fixed(sd * PERCENT, 2))
                ),
                or_na(row.mean, |m| format!("{:+.2}", m * PERCENT - s.mean)),
                row.n.to_string(),
                if row.column == row.reference {
                    "reference".to_string()
                } else {
                    pval(row.p_adjusted)
                },
            ]),
        }
    }
    lines.push(table(&t));
    lines.push(String::new());
    let mono = by_k(
        &inputs.results.metrics,
        ColumnKind::Monolithic,
        Condition::Id,
    );
    let noise = &study.monolithic_noise;
    lines.push(format!(
        "Monolithic SR at k ∈ {}: study {}–{} %; ours {} (means over λ and seed).",
        grid_set(&noise.noise_k),
        significant(noise.sr_min_percent, 6),
        significant(noise.sr_max_percent, 6),
        noise
            .noise_k
            .iter()
            .map(|&k| format!(
                "{} at k = {}",
                pct(at_k(&mono, k).and_then(|r| r.success_rate)),
                grid_value(k)
            ))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    lines.push(String::new());
    let ci_ddi = inputs.results.table("table_ci_ddi");
    let (d0, bi) = (
        ColumnKind::CcDelay(0).label(),
        ColumnKind::Bilateral.label(),
    );
    let lat = |x: Option<f64>| or_na(x, |x| fixed(x, 4));
    let mut t = MdTable::new(&[
        "metric",
        "study w/ CC",
        "study w/o CC",
        "our w/ CC",
        "our w/o CC",
        "pairs",
        "p",
    ]);
    for metric in ["ci", "ddi"] {
        let (with, without) = study.lateralization[metric];
        let ours_with = ci_ddi.row(metric, &d0);
        let ours_without = ci_ddi.row(metric, &bi);
        t.row([
            metric.to_uppercase(),
            format!("{} ± {}", fixed(with.mean, 4), fixed(with.sd, 4)),
            format!("{} ± {}", fixed(without.mean, 4), fixed(without.sd, 4)),
            ours_with.map_or("n/a".to_string(), |r| {
                format!("{} ± {}", lat(r.mean), lat(r.sd))
            }),
            ours_without.map_or("n/a".to_string(), |r| {
                format!("{} ± {}", lat(r.mean), lat(r.sd))
            }),
            ours_with.map_or("n/a".to_string(), |r| r.n_paired.unwrap_or(0).to_string()),
            ours_with.map_or("n/a".to_string(), |r| pval(r.p_value)),
        ]);
    }
    lines.push(format!(
        "CI and DDI at δ = 0 (docs/protocol.md §5), mean ± sd over matched settings; ours from `table_ci_ddi.parquet`, p: paired Wilcoxon {d0} vs {bi}."
    ));
    lines.push(String::new());
    lines.push(table(&t));
    lines.push(String::new());
    let delta = inputs.results.table("table_delta");
    let md = delta.comparisons();
    let padj = format!("p×{md}");
    let t = MdTable::new(&["column", "our SR", "settings", padj.as_str()]).rows(
        delta
            .rows
            .iter()
            .filter(|r| r.metric == "success_rate")
            .map(|r| {
                [
                    r.column.clone(),
                    format!(
                        "{} ± {}",
                        pct(r.mean),
                        or_na(r.sd, |sd| fixed(sd * PERCENT, 2))
                    ),
                    r.n.to_string(),
                    if r.column == r.reference {
                        "reference".to_string()
                    } else {
                        pval(r.p_adjusted)
                    },
                ]
            }),
    );
    if delta.rows.iter().any(|r| r.metric == "success_rate") {
        lines.push(format!(
            "Beyond the study, SR per δ (`table_delta.parquet`; p: paired Wilcoxon against {bi}, Bonferroni ×{md}):"
        ));
        lines.push(String::new());
        lines.push(table(&t));
        lines.push(String::new());
    }
    let results_rel = inputs.rel(&inputs.sources.results);
    lines.push(format!(
        "Full tables: {}.",
        TABLE_FILES
            .iter()
            .map(|n| format!("[`{n}.md`]({results_rel}/{n}.md)"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    lines.push(String::new());
    lines.join("\n")
}

/// A λ-table value: SR in percent (differences in percentage points), energy at 3 digits.
fn lambda_value(metric: &str, x: Option<f64>, difference: bool) -> String {
    match (metric, difference) {
        ("success_rate", true) => points(x),
        ("success_rate", false) => pct(x),
        (_, true) => or_na(x, |x| signed(x, 3)),
        (_, false) => or_na(x, |x| significant(x, 3)),
    }
}

fn lambda_rows(rows: &[LambdaCellRow], metric: &str) -> Vec<[String; 9]> {
    let of: Vec<&LambdaCellRow> = rows.iter().filter(|r| r.metric == metric).collect();
    of.iter()
        .filter(|r| r.n_paired.is_some())
        .map(|r| {
            let reference = of
                .iter()
                .find(|x| x.variant == r.variant && x.energy_lambda == r.reference_lambda)
                .and_then(|x| x.mean);
            [
                r.variant.clone(),
                grid_value(r.energy_lambda),
                lambda_value(metric, reference, false),
                lambda_value(metric, r.mean, false),
                lambda_value(metric, r.test.mean_difference, true),
                r.n_paired.unwrap_or(0).to_string(),
                num(r.test.statistic),
                pval(r.test.p_value),
                pval(r.test.p_adjusted)
                    + if r.test.significant == Some(true) {
                        " (significant)"
                    } else {
                        ""
                    },
            ]
        })
        .collect()
}

/// The loss's energy term λ·E/M at each run's evaluated energy, per λ > 0: its range over the
/// runs, and its range as a fraction of each run's lowest validation loss; `None` without a λ > 0.
fn energy_term(inputs: &Inputs) -> Option<String> {
    let best_loss: BTreeMap<&str, f64> = inputs
        .runs
        .iter()
        .filter_map(|r| r.best_val_loss.map(|l| (r.run_id.as_str(), l)))
        .collect();
    let range = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        match (v.first(), v.last()) {
            (Some(lo), Some(hi)) => format!("{}–{}", significant(*lo, 3), significant(*hi, 3)),
            _ => "n/a".to_string(),
        }
    };
    let per_lambda: Vec<String> = distinct(&inputs.results.metrics, |r| r.key.energy_lambda)
        .into_iter()
        .filter(|&lambda| lambda > 0.0)
        .map(|lambda| {
            let (terms, fractions): (Vec<f64>, Vec<Option<f64>>) =
                headline_rows(&inputs.results.metrics)
                    .filter(|r| r.key.energy_lambda.total_cmp(&lambda).is_eq())
                    .filter_map(|r| {
                        let term = lambda * r.energy? / COMMANDS as f64;
                        let loss = best_loss.get(r.key.run_id.as_str()).filter(|&&l| l > 0.0);
                        Some((term, loss.map(|l| term / l)))
                    })
                    .unzip();
            format!(
                "at λ = {}: {} ({} of the loss)",
                grid_value(lambda),
                range(terms),
                range(fractions.into_iter().flatten().collect())
            )
        })
        .collect();
    (!per_lambda.is_empty()).then(|| {
        format!(
            "The loss's energy term λ·E/M (E the energy above, M = {COMMANDS} muscles; docs/protocol.md §3) at each run's evaluated energy, min–max over the runs, and as a fraction of that run's lowest validation loss: {}.",
            per_lambda.join("; ")
        )
    })
}

/// "Energy and the energy cost λ".
pub(crate) fn section_energy(inputs: &Inputs) -> String {
    let study = &inputs.study;
    let mut energy: Vec<f64> = headline_rows(&inputs.results.metrics)
        .filter_map(|r| r.energy)
        .collect();
    energy.sort_by(f64::total_cmp);
    let means: Vec<f64> = inputs
        .results
        .table("table1")
        .rows
        .iter()
        .filter(|r| r.metric == "energy")
        .filter_map(|r| r.mean)
        .collect();
    let min = |v: &[f64]| v.iter().copied().reduce(f64::min);
    let max = |v: &[f64]| v.iter().copied().reduce(f64::max);
    let (lo, hi) = study.energy_range();
    let ratio = max(&energy).filter(|&m| m > 0.0).map(|m| lo / m);
    let g3 = |x: Option<f64>| or_na(x, |x| significant(x, 3));
    let study_file = std::path::Path::new(&inputs.sources.study)
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    // The regime page lives beside the study's numbers, as the sensitivity page does.
    let regime = match inputs.sources.study.rsplit_once('/') {
        Some((dir, _)) => format!("{dir}/regime.md"),
        None => "regime.md".to_string(),
    };
    let regime_link = if inputs.exists(&regime) {
        format!(
            " Which open choice sets the scale (the initialisation, measured with a sweep from PyTorch's default start, and what the plant allows open-loop): [regime.md]({}).",
            inputs.rel(&regime)
        )
    } else {
        String::new()
    };
    let mut lines = vec![
        "## Energy and the energy cost λ".to_string(),
        String::new(),
        format!(
            "Energy (docs/protocol.md §5: Σ over the 12 muscles of u², the command before the noise, mean over steps and trials; (id, none) rows): {}–{} over the {} runs here, {}–{} across table1's column means; the study's Table 1: {}–{} (`{study_file}`). The study's lowest value is {} times the highest here.{}",
            g3(min(&energy)),
            g3(max(&energy)),
            energy.len(),
            g3(min(&means)),
            g3(max(&means)),
            significant(lo, 6),
            significant(hi, 6),
            g3(ratio),
            regime_link
        ),
        String::new(),
    ];
    if let Some(term) = energy_term(inputs) {
        lines.push(term);
        lines.push(String::new());
    }
    let rows = &inputs.results.lambda;
    let tested: Vec<&LambdaCellRow> = rows.iter().filter(|r| r.n_paired.is_some()).collect();
    let Some(first) = tested.first() else {
        lines.push(
            "The runs have a single λ (or none), so `table_lambda.parquet` tests no effect of λ."
                .to_string(),
        );
        lines.push(String::new());
        return lines.join("\n");
    };
    let reference = grid_value(first.reference_lambda);
    let pooled = |r: &&LambdaCellRow| r.variant == POOLED;
    let factor = |of_pooled: bool| {
        rows.iter()
            .find(|r| pooled(r) == of_pooled)
            .map_or(1, |r| r.comparisons)
    };
    let (m, m_pooled) = (factor(false), factor(true));
    let pairs = |of_pooled: bool| {
        tested
            .iter()
            .filter(|r| pooled(r) == of_pooled)
            .filter_map(|r| r.n_paired)
            .max()
            .unwrap_or(0)
    };
    let (n, n_pooled) = (pairs(false), pairs(true));
    let smallest = smallest_two_sided_p(n as usize);
    let reach = if smallest * m as f64 >= SIGNIFICANCE_LEVEL {
        format!(
            "so no per-variant test can be significant after correction: those rows are descriptive, and the pooled tests (up to {n_pooled} pairs) are the ones that can detect an effect of λ."
        )
    } else {
        "so a per-variant test can be significant only when its differences are (nearly) all of one sign."
            .to_string()
    };
    lines.push(format!(
        "The effect of λ, from `table_lambda.parquet`: per variant, the runs at each λ against those at λ = {reference} with the same (k, seed), and {POOLED} over the six variants (the same pairs, by variant, k and seed); the difference is the value at λ minus the value at λ = {reference}, averaged over the pairs; two-sided paired Wilcoxon, Bonferroni ×{m} per variant (variants × the λ tested) and ×{m_pooled} {POOLED} (the λ tested). With at most {n} pairs per variant the smallest possible two-sided p is 2/2^{n} = {}, ×{m} = {}, {reach}",
        significant(smallest, 3),
        significant((smallest * m as f64).min(1.0), 3),
    ));
    lines.push(String::new());
    let at_reference = format!("mean at λ = {reference}");
    for metric in ["energy", "success_rate"] {
        lines.push(format!("**{metric}**"));
        lines.push(String::new());
        let t = MdTable::new(&[
            "variant",
            "λ",
            at_reference.as_str(),
            "mean at λ",
            "mean paired difference",
            "pairs",
            "W",
            "p",
            "p adjusted",
        ])
        .rows(lambda_rows(rows, metric));
        lines.push(table(&t));
        lines.push(String::new());
    }
    // The tested rows of one metric, per variant or pooled, with a test (a p) or a difference.
    let of = |metric: &'static str, of_pooled: bool| {
        tested
            .iter()
            .filter(move |r| r.metric == metric && pooled(r) == of_pooled)
    };
    let significant_of = |metric: &'static str, of_pooled: bool| {
        let with_p = of(metric, of_pooled).filter(|r| r.test.p_adjusted.is_some());
        let (n, sig) = with_p.fold((0, 0), |(n, s), r| {
            (n + 1, s + usize::from(r.test.significant == Some(true)))
        });
        let name = if metric == "energy" { "energy" } else { "SR" };
        format!("{sig} of {n} {name} differences")
    };
    let lower = |of_pooled: bool| {
        let differences: Vec<f64> = of("energy", of_pooled)
            .filter_map(|r| r.test.mean_difference)
            .collect();
        let negative = differences.iter().filter(|&&d| d < 0.0).count();
        format!("{negative} of {}", differences.len())
    };
    lines.push(format!(
        "Significant after correction: per variant (×{m}), {} and {}; {POOLED} (×{m_pooled}), {} and {}. The mean paired energy difference is negative (less energy at the higher λ) in {} per variant and {} {POOLED}.",
        significant_of("energy", false),
        significant_of("success_rate", false),
        significant_of("energy", true),
        significant_of("success_rate", true),
        lower(false),
        lower(true),
    ));
    lines.push(String::new());
    lines.join("\n")
}

/// The (id, none) rows: one per run.
fn headline_rows(metrics: &[MetricsRow]) -> impl Iterator<Item = &MetricsRow> {
    metrics
        .iter()
        .filter(|r| r.condition == Condition::Id && r.lesion == Lesion::None)
}

/// A run across caps: (model, δ, λ, k, seed).
type PairKey = ((u8, usize), u64, u64, u64);

fn pair_key(r: &MetricsRow) -> PairKey {
    (
        crate::sensitivity::variant_order(r.key.model),
        r.key.energy_lambda.to_bits(),
        r.key.noise_k.to_bits(),
        r.key.seed,
    )
}

/// One run of a pair: run id, status, SR, last update, model.
type PairSide = (String, RunStatus, Option<f64>, Option<f64>, ModelSpec);

fn per_run(
    metrics: &[MetricsRow],
    curves: Option<&[crate::schema::CurveRow]>,
    where_: &str,
) -> Result<BTreeMap<PairKey, PairSide>, crate::report::ReportError> {
    let mut last: BTreeMap<&str, u32> = BTreeMap::new();
    for c in curves.unwrap_or_default() {
        let u = last.entry(c.key.run_id.as_str()).or_insert(0);
        *u = (*u).max(c.update);
    }
    let mut out = BTreeMap::new();
    for r in headline_rows(metrics) {
        let side = (
            r.key.run_id.clone(),
            r.status,
            r.success_rate,
            last.get(r.key.run_id.as_str()).map(|&u| f64::from(u)),
            r.key.model,
        );
        if out.insert(pair_key(r), side).is_some() {
            return Err(crate::report::ReportError::Input {
                path: where_.into(),
                detail: format!("runs share (model, δ, λ, k, seed): {}", r.key.run_id),
            });
        }
    }
    Ok(out)
}

/// "What the cap changed", when the same runs at a lower cap are given.
pub(crate) fn section_cap(inputs: &Inputs) -> Result<Option<String>, crate::report::ReportError> {
    let Some(capped) = &inputs.capped else {
        return Ok(None);
    };
    let lower = per_run(&capped.metrics, capped.curves.as_deref(), &capped.dir)?;
    let here = per_run(
        &inputs.results.metrics,
        inputs.curves.as_deref(),
        &inputs.sources.results,
    )?;
    let mut pairs: Vec<(ModelSpec, &PairSide, &PairSide)> = lower
        .iter()
        .filter_map(|(k, a)| here.get(k).map(|b| (b.4, a, b)))
        .collect();
    pairs.sort_by(|x, y| x.2 .0.cmp(&y.2 .0));
    let capped_rel = inputs.rel(&capped.dir);
    let mut lines = vec![
        "## What the cap changed".to_string(),
        String::new(),
        format!("The same runs at a lower update cap, in [`{capped_rel}`]({capped_rel}), and here, paired by run: matched on (model, δ, λ, k, seed), since the run ids differ (their hash covers `max_updates`). SR from each run's (id, none) row; updates trained: the last update in each run's curves. Means over the pairs; the difference is SR here minus SR at the lower cap. Descriptive: no test."),
        String::new(),
    ];
    let (n_capped, n_here) = (lower.len(), here.len());
    if pairs.len() < n_capped {
        lines.push(format!(
            "Partial: {} of the {n_capped} runs at the lower cap have a counterpart here ({n_here} runs here); the other {} are not in these results yet.",
            pairs.len(),
            n_capped - pairs.len()
        ));
    } else {
        lines.push(format!(
            "Every one of the {n_capped} runs at the lower cap has a counterpart here ({n_here} runs here)."
        ));
    }
    lines.push(String::new());
    if pairs.is_empty() {
        return Ok(Some(lines.join("\n")));
    }
    let row = |label: String, sel: &[&(ModelSpec, &PairSide, &PairSide)]| -> Vec<String> {
        let diffs: Vec<Option<f64>> = sel
            .iter()
            .map(|p| p.2 .2.zip(p.1 .2).map(|(b, a)| b - a))
            .collect();
        vec![
            label,
            sel.len().to_string(),
            pct(mean(sel.iter().map(|p| p.1 .2))),
            pct(mean(sel.iter().map(|p| p.2 .2))),
            points(mean(diffs.iter().copied())),
            format!(
                "{} of {}",
                diffs.iter().filter(|d| d.is_some_and(|d| d > 0.0)).count(),
                sel.len()
            ),
            or_na(mean(sel.iter().map(|p| p.1 .3)), |x| fixed(x, 0)),
            or_na(mean(sel.iter().map(|p| p.2 .3)), |x| fixed(x, 0)),
            sel.iter()
                .filter(|p| p.2 .1 == RunStatus::EarlyStopped)
                .count()
                .to_string(),
        ]
    };
    let mut t = MdTable::new(&[
        "variant",
        "pairs",
        "SR, lower cap",
        "SR here",
        "mean paired difference",
        "higher here",
        "mean updates, lower cap",
        "mean updates here",
        "early stopped here",
    ]);
    for v in variant_order() {
        let sel: Vec<&(ModelSpec, &PairSide, &PairSide)> =
            pairs.iter().filter(|p| p.0 == v).collect();
        if !sel.is_empty() {
            t.row(row(variant_label(v), &sel));
        }
    }
    let all: Vec<&(ModelSpec, &PairSide, &PairSide)> = pairs.iter().collect();
    t.row(row("all".to_string(), &all));
    lines.push(table(&t));
    lines.push(String::new());
    Ok(Some(lines.join("\n")))
}

/// The monolithic per-k table under claim (2).
fn by_k_table(d: &MonolithicByK) -> String {
    let header: Vec<String> = ["k", "runs", "SR", "p_reach", "p_hold"]
        .iter()
        .map(|h| h.to_string())
        .chain(d.conditions.iter().map(|c| format!("SR {c}")))
        .chain(d.modular.iter().map(|c| format!("SR {c}")))
        .collect();
    let t = MdTable::new(&header).rows(d.rows.iter().map(|r| {
        [
            grid_value(r.noise_k),
            r.n.map_or("n/a".to_string(), |n| n.to_string()),
            pct(r.success_rate),
            pct(r.p_reach),
            pct(r.p_hold),
        ]
        .into_iter()
        .chain(r.conditions.iter().map(|&v| pct(v)))
        .chain(r.modular.iter().map(|&v| pct(v)))
        .collect::<Vec<_>>()
    }));
    format!(
        "Monolithic runs per k (means over λ and seed; (condition, none) rows; p_reach and p_hold are the active hand's success rates averaged over the left- and right-active trials), beside the modular columns' SR at id:\n\n{}",
        table(&t)
    )
}

/// "The orderings and claims, with their evidence".
pub(crate) fn section_orderings(inputs: &Inputs) -> String {
    let mut lines = vec![
        "## The orderings and claims, with their evidence".to_string(),
        String::new(),
    ];
    for c in &inputs.claims {
        lines.push(format!(
            "### ({}) {}: {}",
            c.number,
            c.title,
            c.verdict().as_str()
        ));
        lines.push(String::new());
        lines.push(format!("Criterion. {}", c.criterion));
        lines.push(String::new());
        let t = MdTable::new(&["part", "evidence", "verdict"])
            .align("lll")
            .rows(c.parts.iter().map(|p| {
                [
                    p.claim.clone(),
                    p.evidence.clone(),
                    p.verdict.as_str().to_string(),
                ]
            }));
        lines.push(table(&t));
        lines.push(String::new());
        if let Some(d) = &c.detail {
            lines.push(by_k_table(d));
            lines.push(String::new());
        }
    }
    lines.join("\n")
}

/// The figures the page links, `(file stem, caption)`, drawn by `scripts/figures.py`.
pub(crate) const FIGURES: [(&str, &str); 9] = [
    (
        "learning_curves",
        "Learning curves: validation SR and loss per column (justifies the update cap)",
    ),
    (
        "sr_box",
        "Success rate per column, one dot per matched setting",
    ),
    ("sr_heatmap_id", "Mean SR per (λ, k) cell, condition id"),
    (
        "sr_heatmap_hold1.5",
        "Mean SR per (λ, k) cell, condition hold1.5",
    ),
    (
        "sr_heatmap_hold4",
        "Mean SR per (λ, k) cell, condition hold4",
    ),
    (
        "mono_reach_hold_by_k",
        "Monolithic: reach vs hold success per k",
    ),
    (
        "mono_sr_maps",
        "Monolithic: SR maps at id, hold1.5 and hold4",
    ),
    ("bars_by_k", "Energy, CCI and SR per k"),
    (
        "ci_ddi_delta0",
        "CI and DDI at δ = 0, Bi w/ CC vs Bi w/o CC",
    ),
];

/// "Figures": each figure that exists, and the ones not drawn yet.
pub(crate) fn section_figures(inputs: &Inputs) -> String {
    let dir = &inputs.sources.figures;
    let mut lines = vec![
        "## Figures".to_string(),
        String::new(),
        format!(
            "From `scripts/figures.py`, in `{}` (every figure also per δ there).",
            inputs.rel(dir)
        ),
        String::new(),
    ];
    let mut absent = Vec::new();
    for (name, caption) in FIGURES {
        let png = format!("{dir}/{name}.png");
        if inputs.exists(&png) {
            lines.push(format!(
                "**{caption}** ([svg]({}))",
                inputs.rel(&format!("{dir}/{name}.svg"))
            ));
            lines.push(String::new());
            lines.push(format!("![{caption}]({})", inputs.rel(&png)));
            lines.push(String::new());
        } else {
            absent.push(format!("`{name}`"));
        }
    }
    if !absent.is_empty() {
        lines.push(format!(
            "Not generated yet (run `scripts/figures.py --results DIR`): {}.",
            absent.join(", ")
        ));
        lines.push(String::new());
    }
    lines.join("\n")
}

/// "What differs from the study".
pub(crate) fn section_differences(inputs: &Inputs) -> String {
    let metrics = &inputs.results.metrics;
    let seeds = distinct(metrics, |r| r.key.seed as f64).len();
    let design = &inputs.study.design;
    let (cap, _) = inputs.update_cap();
    let cap_text = cap.map_or("unknown".to_string(), |c| format!("{c} updates"));
    [
        "## What differs from the study".to_string(),
        String::new(),
        format!(
            "- Grid: λ ∈ {} here, {} in the study; k ∈ {} here, {} in the study; {seeds} seed(s) here, {} in the study. {} runs here against {}; {} matched settings per column against {}, so the paired tests have less power and each cell of a heat map is a mean over few seeds.",
            grid_set(&distinct(metrics, |r| r.key.energy_lambda)),
            grid_set(&design.energy_lambda),
            grid_set(&distinct(metrics, |r| r.key.noise_k)),
            grid_set(&design.noise_k),
            design.seeds,
            inputs.runs.len(),
            design.runs,
            settings_per_column(&inputs.results),
            design.matched_settings_per_column
        ),
        format!(
            "- Update cap: {cap_text} here; the protocol's default is {} (docs/protocol.md §3, this project's choice). Runs stopped by the cap were evaluated with the best parameters found until then.{}",
            inputs.study.protocol.max_updates,
            still_learning(&inputs.runs)
        ),
        format!(
            "- Hardware: CPUs here, single-threaded runs in float32 (candle); the study trained on {}.",
            inputs.study.source.hardware
        ),
        "- Where the study is silent, this project's documented choices apply (docs/protocol.md, marked **choice**): trial lengths, hold-force sampling, sensory delays, the resting hand's loss term, loss normalisation, gradient clipping, truncation at the controller, early-stopping values, the δ = 0 lag of one step.".to_string(),
        "- The study's numbers are compared as published; no number here was tuned toward them.".to_string(),
        String::new(),
    ]
    .join("\n")
}

/// "Inputs": the SHA-256 prefix of every file the page was generated from.
pub(crate) fn section_provenance(inputs: &Inputs) -> Result<String, crate::report::ReportError> {
    let mut t = MdTable::new(&["file", "sha256"]).align("ll");
    for f in &inputs.files {
        let path = inputs.root.join(f);
        let bytes = std::fs::read(&path).map_err(|source| crate::report::ReportError::Io {
            op: "read",
            path: path.clone(),
            source,
        })?;
        let hex: String = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        t.row([
            format!("`{}`", inputs.rel(f)),
            format!("`{}`", &hex[..HASH_HEX_DIGITS]),
        ]);
    }
    Ok([
        "## Inputs".to_string(),
        String::new(),
        "SHA-256 prefixes of the files this report was generated from:".to_string(),
        String::new(),
        table(&t),
        String::new(),
    ]
    .join("\n"))
}
