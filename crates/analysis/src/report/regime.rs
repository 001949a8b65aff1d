//! docs/regime.md: the study's energy scale. Which initialisation puts a trained controller where,
//! what the plant allows open-loop at each energy, and whether the study's combination (energy of
//! order 1 with holds that succeed) appears. Rendered from the regime sweep's merged
//! `metrics.parquet` and `curves.parquet`, its `open_loop.parquet`, the default-init sweep's
//! `metrics.parquet`, `NOTE.md` (the conclusion, written from these numbers) and the study's
//! numbers; the same files always give the same bytes.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use controllers::{Lesion, ModelSpec};
use experiment::RunStatus;

use super::{read_text, ReportError};
use crate::metric::HOLD_VARIANCE_THRESHOLD_M2;
use crate::regime::OpenLoopRow;
use crate::schema::{read_parquet, Condition, CurveRow, MetricsRow, ParquetTable};
use crate::sensitivity::{variant_label, variant_order};
use crate::statistic::{mean, median, sample_sd};
use crate::study::Study;
use crate::table::{ColumnKind, POSITIVE_DELAYS};
use crate::text::number::{grid_value, number, significant};
use crate::text::MdTable;

/// The regime sweep's results (merged runs, open-loop table, note), from the root.
pub(crate) const RESULTS: &str = "results/regime";
/// The sweep file of the regime runs, from the root.
pub(crate) const SWEEP: &str = "configs/sweeps/regime.toml";
/// The converged default-initialisation sweep the regime runs are set beside, from the root.
pub(crate) const DEFAULT_RESULTS: &str = "results/reduced_5000";

/// The extension rule: a setting shows the study's pattern when its evaluated energy and its SR
/// both reach these values ...
pub(crate) const PATTERN_ENERGY: f64 = 0.5;
/// ... (SR as a fraction) ...
pub(crate) const PATTERN_SUCCESS_RATE: f64 = 0.5;
/// ... and the sweep shows it when at least this fraction of its settings do.
pub(crate) const PATTERN_FRACTION: f64 = 0.5;

/// Steps per trial (T) and muscles (M): the other readings of the energy.
const STEPS: f64 = 100.0;
const MUSCLES: f64 = controllers::COMMANDS as f64;

/// The figures the page links, `(file stem, caption)`, drawn by `scripts/regime_figures.py` into
/// `results/regime/figures/`.
pub(crate) const FIGURES: [(&str, &str); 2] = [
    (
        "energy_distributions",
        "Evaluated energy per run under each initialisation, with the study's Table 1 mean and mean + SD per column",
    ),
    (
        "hold_variance_energy",
        "Hold variance against energy: open-loop zero-torque commands per k, trained runs under both initialisations, the success threshold and the study's energies",
    ),
];

/// What the page is rendered from.
pub(crate) struct RegimeInputs {
    /// The regime sweep's (`id`, `none`) rows.
    pub regime: Vec<MetricsRow>,
    /// The default-init sweep's (`id`, `none`) rows.
    pub default: Vec<MetricsRow>,
    /// The regime sweep's curves.
    pub curves: Vec<CurveRow>,
    /// The open-loop table.
    pub open_loop: Vec<OpenLoopRow>,
    /// The run ids the regime sweep file expands to.
    pub expected: Vec<String>,
    /// The conclusion, Markdown.
    pub note: String,
    /// The study's numbers.
    pub study: Study,
}

impl RegimeInputs {
    /// The rows of each initialisation, labelled: the default's, then `pytorch`'s.
    fn by_init(&self) -> [(&'static str, &[MetricsRow]); 2] {
        [
            ("motornet (default)", &self.default),
            ("pytorch", &self.regime),
        ]
    }
}

/// The (`id`, `none`) rows: one per run, its headline metrics.
fn headline(rows: Vec<MetricsRow>) -> Vec<MetricsRow> {
    rows.into_iter()
        .filter(|r| r.condition == Condition::Id && r.lesion == Lesion::None)
        .collect()
}

/// docs/regime.md from the committed files under `root`.
///
/// # Errors
/// A file cannot be read or holds no row; the sweep file cannot be expanded.
pub(crate) fn render_committed(root: &Path) -> Result<String, ReportError> {
    let dir = root.join(RESULTS);
    let regime = headline(read_parquet(&dir.join(MetricsRow::FILE_NAME))?);
    if regime.is_empty() {
        return Err(ReportError::Input {
            path: dir.join(MetricsRow::FILE_NAME),
            detail: "no (id, none) row".to_string(),
        });
    }
    let default = headline(read_parquet(
        &root.join(DEFAULT_RESULTS).join(MetricsRow::FILE_NAME),
    )?);
    let curves: Vec<CurveRow> = read_parquet(&dir.join(CurveRow::FILE_NAME))?;
    let open_loop: Vec<OpenLoopRow> = read_parquet(&dir.join(OpenLoopRow::FILE_NAME))?;
    let sweep = root.join(SWEEP);
    let expected = crate::commands::sweep_run_ids(&sweep).map_err(|e| ReportError::Input {
        path: sweep.clone(),
        detail: e.to_string(),
    })?;
    let note = read_text(&dir.join("NOTE.md"))?;
    let study = Study::load(&root.join(super::STUDY))?;
    Ok(render(&RegimeInputs {
        regime,
        default,
        curves,
        open_loop,
        expected,
        note,
        study,
    }))
}

/// The study column a variant stands beside: `Bi w/ CC, d>0` for δ ∈ {5, 10, 20}.
fn study_column(model: ModelSpec) -> String {
    match model {
        ModelSpec::BilateralCc { delay_steps } if POSITIVE_DELAYS.contains(&delay_steps) => {
            ColumnKind::CcPositiveDelay.label()
        }
        other => variant_label(other),
    }
}

/// Mean of the two sides, if both are there.
fn both_sides(left: Option<f64>, right: Option<f64>) -> Option<f64> {
    Some(0.5 * (left? + right?))
}

/// A distribution of one metric over runs.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Spread {
    pub n: usize,
    pub mean: Option<f64>,
    pub sd: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

impl Spread {
    pub(crate) fn of(values: &[f64]) -> Self {
        Self {
            n: values.len(),
            mean: mean(values),
            sd: sample_sd(values),
            min: values.iter().copied().reduce(f64::min),
            max: values.iter().copied().reduce(f64::max),
        }
    }

    /// SD / mean, if both exist and the mean is positive.
    pub(crate) fn cv(&self) -> Option<f64> {
        match (self.mean, self.sd) {
            (Some(m), Some(sd)) if m > 0.0 => Some(sd / m),
            _ => None,
        }
    }
}

/// 3 significant digits, `–` for none.
fn g3(x: Option<f64>) -> String {
    x.map_or_else(
        || crate::text::number::MISSING.to_string(),
        |x| significant(x, 3),
    )
}

/// The energies of `rows` per variant, in the variants' order.
fn energies_by_variant(rows: &[MetricsRow]) -> BTreeMap<(u8, usize), (ModelSpec, Vec<f64>)> {
    let mut out: BTreeMap<(u8, usize), (ModelSpec, Vec<f64>)> = BTreeMap::new();
    for r in rows {
        if let Some(e) = r.energy {
            out.entry(variant_order(r.key.model))
                .or_insert_with(|| (r.key.model, Vec::new()))
                .1
                .push(e);
        }
    }
    out
}

/// One run of the regime sweep as the page shows it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RegimeRun {
    pub model: ModelSpec,
    pub energy_lambda: f64,
    pub noise_k: f64,
    pub status: RunStatus,
    pub last_update: Option<u32>,
    pub success_rate: Option<f64>,
    pub p_reach: Option<f64>,
    pub p_hold: Option<f64>,
    pub hold_variance_m2: Option<f64>,
    pub energy: Option<f64>,
    pub cci: Option<f64>,
    /// The best validation SR and the first update that reached it.
    pub best_val_sr: Option<(f64, u32)>,
    /// The first recorded update with a validation SR above 0.
    pub first_success_update: Option<u32>,
}

/// The regime runs, ordered by variant, k, λ.
pub(crate) fn regime_runs(rows: &[MetricsRow], curves: &[CurveRow]) -> Vec<RegimeRun> {
    let mut by_run: BTreeMap<&str, Vec<&CurveRow>> = BTreeMap::new();
    for c in curves {
        by_run.entry(c.key.run_id.as_str()).or_default().push(c);
    }
    let mut runs: Vec<RegimeRun> = rows
        .iter()
        .map(|r| {
            let mut curve = by_run
                .get(r.key.run_id.as_str())
                .cloned()
                .unwrap_or_default();
            curve.sort_by_key(|c| c.update);
            let best_val_sr = curve
                .iter()
                .filter_map(|c| c.val_success_rate.map(|s| (s, c.update)))
                .fold(None, |best: Option<(f64, u32)>, (s, u)| match best {
                    Some((b, _)) if b >= s => best,
                    _ => Some((s, u)),
                });
            RegimeRun {
                model: r.key.model,
                energy_lambda: r.key.energy_lambda,
                noise_k: r.key.noise_k,
                status: r.status,
                last_update: curve.last().map(|c| c.update),
                success_rate: r.success_rate,
                p_reach: both_sides(r.p_reach_left, r.p_reach_right),
                p_hold: both_sides(r.p_hold_left, r.p_hold_right),
                hold_variance_m2: r.hold_variance_m2,
                energy: r.energy,
                cci: r.cci,
                best_val_sr,
                first_success_update: curve
                    .iter()
                    .find(|c| c.val_success_rate.is_some_and(|s| s > 0.0))
                    .map(|c| c.update),
            }
        })
        .collect();
    runs.sort_by(|a, b| {
        variant_order(a.model)
            .cmp(&variant_order(b.model))
            .then(a.noise_k.total_cmp(&b.noise_k))
            .then(a.energy_lambda.total_cmp(&b.energy_lambda))
    });
    runs
}

/// Whether a run shows the study's pattern: energy ≥ [`PATTERN_ENERGY`] and SR ≥
/// [`PATTERN_SUCCESS_RATE`].
pub(crate) fn shows_pattern(run: &RegimeRun) -> bool {
    run.energy.is_some_and(|e| e >= PATTERN_ENERGY)
        && run.success_rate.is_some_and(|s| s >= PATTERN_SUCCESS_RATE)
}

/// The extension rule over the sweep: (settings with the pattern, settings expected, met).
pub(crate) fn extension_rule(runs: &[RegimeRun], expected: usize) -> (usize, usize, bool) {
    let n = runs.iter().filter(|r| shows_pattern(r)).count();
    let needed = (PATTERN_FRACTION * expected as f64).ceil() as usize;
    (n, expected, expected > 0 && n >= needed)
}

/// One (variant, k) pair of runs at the lowest λ and at another λ.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LambdaPair<'a> {
    pub reference: &'a RegimeRun,
    pub other: &'a RegimeRun,
}

/// Every run at a λ above the lowest beside the run of the same variant and k at the lowest λ.
pub(crate) fn lambda_pairs(runs: &[RegimeRun]) -> Vec<LambdaPair<'_>> {
    let lowest = runs
        .iter()
        .map(|r| r.energy_lambda)
        .reduce(f64::min)
        .unwrap_or(0.0);
    runs.iter()
        .filter(|r| r.energy_lambda > lowest)
        .filter_map(|other| {
            runs.iter()
                .find(|r| {
                    r.energy_lambda == lowest
                        && r.model == other.model
                        && r.noise_k == other.noise_k
                })
                .map(|reference| LambdaPair { reference, other })
        })
        .collect()
}

/// The open-loop table's means over seeds, per (E, k) in E then k order:
/// (E, k, max command, stiffness, hold variance, p_hold, drift).
pub(crate) type OpenLoopCell = (f64, f64, f64, f64, Option<f64>, Option<f64>, Option<f64>);

/// Means over seeds of the open-loop rows per (target energy, k).
pub(crate) fn open_loop_cells(rows: &[OpenLoopRow]) -> Vec<OpenLoopCell> {
    let mut keys: Vec<(f64, f64)> = rows.iter().map(|r| (r.energy_target, r.noise_k)).collect();
    keys.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    keys.dedup();
    keys.into_iter()
        .map(|(e, k)| {
            let cell: Vec<&OpenLoopRow> = rows
                .iter()
                .filter(|r| r.energy_target == e && r.noise_k == k)
                .collect();
            let m = |f: fn(&OpenLoopRow) -> f64| {
                mean(&cell.iter().map(|r| f(r)).collect::<Vec<_>>()).unwrap_or(f64::NAN)
            };
            let o = |f: fn(&OpenLoopRow) -> Option<f64>| {
                mean(&cell.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
            };
            (
                e,
                k,
                m(|r| r.max_command),
                m(|r| r.stiffness_min_n_m_rad),
                o(|r| r.hold_variance_m2),
                o(|r| r.p_hold),
                o(|r| r.drift_m),
            )
        })
        .collect()
}

/// The page's Markdown.
pub(crate) fn render(inputs: &RegimeInputs) -> String {
    let runs = regime_runs(&inputs.regime, &inputs.curves);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# The study's energy scale: which open choice produces it?\n"
    );
    let _ = writeln!(
        s,
        "Generated by `analysis report` from [`../{RESULTS}`](../{RESULTS}) (`metrics.parquet` and `curves.parquet` merged from its runs, `open_loop.parquet`, `NOTE.md`), [`../{DEFAULT_RESULTS}/metrics.parquet`](../{DEFAULT_RESULTS}/metrics.parquet), [`../{SWEEP}`](../{SWEEP}) and the study's numbers in `study_numbers.toml`; do not edit by hand. Regenerate with:\n\n```sh\ncargo run --release -p analysis -- report\n```\n"
    );
    let _ = writeln!(
        s,
        "The question: the study's controllers evaluate at energies of order 1 (Table 1: {}) with success rates of 69–89 %; the project's, trained from MotorNet's initialisation (the default, `init = \"motornet\"`, readout bias −5), at 0.001–0.05 ([reproduction.md](reproduction.md#energy-and-the-energy-cost-λ)). The study does not say how it initialised its networks (docs/protocol.md §2, key `init`). This page trains the same protocol from PyTorch's default initialisation (`init = \"pytorch\"`), which starts every command near 0.5, and asks whether that start gives the study's energies together with holds that succeed. It is a measurement: the defaults stay as they are.\n",
        inputs
            .study
            .table1
            .energy
            .iter()
            .map(|e| format!("{} {}", e.column, mean_sd_study(e.mean, e.sd)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(s, "## Conclusion\n\n{}\n", inputs.note.trim_end());
    s.push_str(&section_runs(inputs, &runs));
    s.push_str(&section_energy(inputs));
    s.push_str(&section_per_run(&runs));
    s.push_str(&section_lambda(&runs));
    s.push_str(&section_hold_energy(inputs));
    s.push_str(&section_readings(inputs));
    s.push_str(&section_figures());
    s.trim_end().to_string() + "\n"
}

/// The study's `mean ± sd` as printed (2 decimals).
fn mean_sd_study(mean: f64, sd: f64) -> String {
    format!("{mean:.2} ± {sd:.2}")
}

/// "The runs" and the extension rule.
fn section_runs(inputs: &RegimeInputs, runs: &[RegimeRun]) -> String {
    let mut s = String::from("## The runs\n\n");
    let mut statuses: BTreeMap<&str, usize> = BTreeMap::new();
    for r in runs {
        *statuses.entry(r.status.as_str()).or_default() += 1;
    }
    let have: Vec<&str> = inputs
        .regime
        .iter()
        .map(|r| r.key.run_id.as_str())
        .collect();
    let missing: Vec<&String> = inputs
        .expected
        .iter()
        .filter(|id| !have.contains(&id.as_str()))
        .collect();
    let _ = writeln!(
        s,
        "[`{SWEEP}`](../{SWEEP}) expands to {} runs: monolithic, Bi w/o CC and Bi w/ CC δ = 5 × k ∈ {{0, 0.05, 0.1, 0.2}} × λ ∈ {{0, 10⁻²}}, seed 0, `init = \"pytorch\"`, the protocol's defaults otherwise, the update cap 5000 with early stopping off (patience above the cap's validations, so that every run uses the protocol's whole budget). {} have results ({}){}.\n",
        inputs.expected.len(),
        runs.len(),
        statuses
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect::<Vec<_>>()
            .join(", "),
        if missing.is_empty() {
            String::new()
        } else {
            format!(
                "; without results yet: {}",
                missing
                    .iter()
                    .map(|id| format!("`{id}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    let (n, expected, met) = extension_rule(runs, inputs.expected.len());
    let energetic = runs
        .iter()
        .filter(|r| r.energy.is_some_and(|e| e >= PATTERN_ENERGY))
        .count();
    let succeeding = runs
        .iter()
        .filter(|r| r.success_rate.is_some_and(|v| v >= PATTERN_SUCCESS_RATE))
        .count();
    let _ = writeln!(
        s,
        "**The extension rule**: the study's pattern is energy ≥ {} with SR ≥ {} in one setting; the sweep shows it when at least {} of its {expected} settings do, and then the whole grid of `reduced_5000.toml` is trained at `init = \"pytorch\"`. Here {energetic} run(s) reach the energy, {succeeding} the SR, {n} both: the rule is **{}**{}.\n",
        number(PATTERN_ENERGY),
        number(PATTERN_SUCCESS_RATE),
        (PATTERN_FRACTION * expected as f64).ceil() as usize,
        if met { "met" } else { "not met" },
        if met {
            ""
        } else if missing.is_empty() {
            ", so the regime sweep stops at its 24 runs"
        } else {
            " so far"
        }
    );
    s
}

/// "Energy under each initialisation".
fn section_energy(inputs: &RegimeInputs) -> String {
    let mut s = String::from("## Energy under each initialisation\n\n");
    let _ = writeln!(
        s,
        "Evaluated energy (docs/protocol.md §5: Σ over the 12 muscles of u², the command before the noise, mean over steps and trials; (id, none) rows) per variant: the default initialisation's converged sweep ([`{DEFAULT_RESULTS}`](../{DEFAULT_RESULTS}), every λ ∈ {{0, 10⁻⁴, 10⁻³, 10⁻²}}, k and seed), the regime sweep (`pytorch`), and the study's Table 1 (mean ± SD over its matched settings; its `Bi w/ CC, d>0` column pools δ ∈ {{5, 10, 20}}). For a non-negative quantity SD/mean above 1 means a few large values over many near 0.\n"
    );
    let default = energies_by_variant(&inputs.default);
    let regime = energies_by_variant(&inputs.regime);
    let mut keys: Vec<(u8, usize)> = default.keys().chain(regime.keys()).copied().collect();
    keys.sort();
    keys.dedup();
    let mut t = MdTable::new(&[
        "variant",
        "default init: n",
        "mean ± SD",
        "SD/mean",
        "range",
        "pytorch init: n",
        "mean ± SD",
        "SD/mean",
        "range",
        "study column",
        "study mean ± SD",
        "SD/mean",
    ])
    .align("lrrrrrrrrlrr");
    for key in keys {
        let model = default
            .get(&key)
            .or_else(|| regime.get(&key))
            .map(|(m, _)| *m)
            .expect("a key of either map");
        let cells = |set: &BTreeMap<(u8, usize), (ModelSpec, Vec<f64>)>| {
            let spread = Spread::of(set.get(&key).map_or(&[][..], |(_, v)| v));
            vec![
                spread.n.to_string(),
                crate::text::number::mean_sd(spread.mean, spread.sd),
                g3(spread.cv()),
                match (spread.min, spread.max) {
                    (Some(lo), Some(hi)) => format!("{}–{}", g3(Some(lo)), g3(Some(hi))),
                    _ => crate::text::number::MISSING.to_string(),
                },
            ]
        };
        let column = study_column(model);
        let study = inputs.study.energy_of(&column);
        let mut row = vec![variant_label(model)];
        row.extend(cells(&default));
        row.extend(cells(&regime));
        row.push(column);
        row.push(study.map_or_else(
            || crate::text::number::MISSING.to_string(),
            |m| mean_sd_study(m.mean, m.sd),
        ));
        row.push(g3(study.map(|m| m.sd / m.mean)));
        t.row(row);
    }
    s.push_str(&t.render());
    s.push('\n');
    s
}

/// "Per run": status, updates, SR, its parts, hold variance, energy, CCI, the validation curve.
fn section_per_run(runs: &[RegimeRun]) -> String {
    let mut s = String::from("## Per run, `init = \"pytorch\"`\n\n");
    let _ = writeln!(
        s,
        "SR, p_reach and p_hold (mean of the two sides' rates) and hold variance on the evaluation sets of docs/protocol.md §5 (`id`, intact); a hold succeeds when its variance is below {} m². From the validation curve (`curves.parquet`, every 100 updates): its best SR and the update that first reached it, and the first update with an SR above 0.\n",
        significant(HOLD_VARIANCE_THRESHOLD_M2, 3)
    );
    let mut t = MdTable::new(&[
        "variant",
        "k",
        "λ",
        "status",
        "updates",
        "SR",
        "p_reach",
        "p_hold",
        "hold variance (m²)",
        "energy",
        "CCI",
        "best val SR (update)",
        "first val SR > 0",
    ])
    .align("lrrlrrrrrrrrr");
    for r in runs {
        t.row([
            variant_label(r.model),
            grid_value(r.noise_k),
            grid_value(r.energy_lambda),
            r.status.as_str().to_string(),
            r.last_update.map_or_else(
                || crate::text::number::MISSING.to_string(),
                |u| u.to_string(),
            ),
            g3(r.success_rate),
            g3(r.p_reach),
            g3(r.p_hold),
            g3(r.hold_variance_m2),
            g3(r.energy),
            g3(r.cci),
            match r.best_val_sr {
                None => crate::text::number::MISSING.to_string(),
                // Never above 0: no update to name.
                Some((sr, _)) if sr <= 0.0 => g3(Some(sr)),
                Some((sr, u)) => format!("{} ({u})", g3(Some(sr))),
            },
            r.first_success_update
                .map_or_else(|| "never".to_string(), |u| u.to_string()),
        ]);
    }
    s.push_str(&t.render());
    s.push('\n');
    s
}

/// "The effect of λ": each run beside the same variant and k at the lowest λ.
fn section_lambda(runs: &[RegimeRun]) -> String {
    let pairs = lambda_pairs(runs);
    let mut s = String::from("## The effect of λ under `pytorch`\n\n");
    let Some(first) = pairs.first() else {
        s.push_str("No run has a partner at the lowest λ yet.\n\n");
        return s;
    };
    let reference = grid_value(first.reference.energy_lambda);
    let lowered = pairs
        .iter()
        .filter(|p| matches!((p.reference.energy, p.other.energy), (Some(a), Some(b)) if b < a))
        .count();
    let ratios: Vec<f64> = pairs
        .iter()
        .filter_map(|p| match (p.reference.energy, p.other.energy) {
            (Some(a), Some(b)) if a > 0.0 => Some(b / a),
            _ => None,
        })
        .collect();
    let median_ratio = median(&ratios);
    let loss_terms: Vec<f64> = pairs
        .iter()
        .filter_map(|p| p.other.energy.map(|e| p.other.energy_lambda * e / MUSCLES))
        .collect();
    let _ = writeln!(
        s,
        "Each run beside the run of the same variant and k at λ = {reference} (one seed: a description, not a test). The higher λ lowered the energy in {lowered} of {} pairs; the median ratio of the energies is {}. Here the loss's energy term λ·E/M (M = 12 muscles) of the higher-λ runs is {}–{} at their evaluated energies (the same term under the default initialisation, per λ, and the test of each λ: [reproduction.md](reproduction.md#energy-and-the-energy-cost-λ)).\n",
        pairs.len(),
        g3(median_ratio),
        g3(loss_terms.iter().copied().reduce(f64::min)),
        g3(loss_terms.iter().copied().reduce(f64::max)),
    );
    let mut t = MdTable::new(&[
        "variant",
        "k",
        "λ",
        &format!("energy at λ = {reference}"),
        "energy at λ",
        &format!("SR at λ = {reference}"),
        "SR at λ",
        &format!("hold variance at λ = {reference} (m²)"),
        "hold variance at λ (m²)",
    ])
    .align("lrrrrrrrr");
    for p in &pairs {
        t.row([
            variant_label(p.other.model),
            grid_value(p.other.noise_k),
            grid_value(p.other.energy_lambda),
            g3(p.reference.energy),
            g3(p.other.energy),
            g3(p.reference.success_rate),
            g3(p.other.success_rate),
            g3(p.reference.hold_variance_m2),
            g3(p.other.hold_variance_m2),
        ]);
    }
    s.push_str(&t.render());
    s.push('\n');
    s
}

/// "Hold variance against energy": the open-loop table and the trained runs by initialisation.
fn section_hold_energy(inputs: &RegimeInputs) -> String {
    let mut s = String::from("## Hold variance against energy\n\n");
    let _ = writeln!(
        s,
        "**What the plant allows.** `analysis open-loop --out {RESULTS}` (module `analysis::regime::open_loop`): for each arm the constant command that holds the start posture with zero net joint torque (the least-squares change of a uniform co-contraction that cancels the plant's torque there, six muscles, two joints), scaled to the energy E, held for the trial's 100 steps through the evaluation's 256 hold trials under the protocol's forces (σ 0.5 N, drawn per step) and motor noise k; means over {} evaluation seed(s). A constant command is one controller among those a trained network can be, so at a given energy the open-loop hold variance bounds from above the lowest hold variance a feedback controller can reach there; a trained controller far above it is not limited by the plant. Stiffness: the least eigenvalue of the symmetric part of −∂τ/∂θ at the start posture under the held command (negative: that command does not make the posture a stable equilibrium).\n",
        {
            let mut seeds: Vec<u64> = inputs.open_loop.iter().map(|r| r.seed).collect();
            seeds.sort_unstable();
            seeds.dedup();
            seeds.len()
        }
    );
    let mut t = MdTable::new(&[
        "E",
        "k",
        "max u",
        "stiffness λ_min (N·m/rad)",
        "hold variance (m²)",
        "p_hold",
        "drift (m)",
    ])
    .align("rrrrrrr");
    for (e, k, u, stiff, var, p, drift) in open_loop_cells(&inputs.open_loop) {
        t.row([
            grid_value(e),
            grid_value(k),
            g3(Some(u)),
            g3(Some(stiff)),
            g3(var),
            g3(p),
            g3(drift),
        ]);
    }
    s.push_str(&t.render());
    s.push('\n');
    let _ = writeln!(
        s,
        "**The trained runs on the same axes** (the figure below draws every run): per initialisation, the runs' energy and hold variance (medians), and how many runs hold below the threshold {} m² on average over their trials (hold variance below it) and succeed at all (p_hold > 0).\n",
        significant(HOLD_VARIANCE_THRESHOLD_M2, 3)
    );
    let mut t = MdTable::new(&[
        "initialisation",
        "runs",
        "median energy",
        "median hold variance (m²)",
        "hold variance < threshold",
        "p_hold > 0",
    ])
    .align("lrrrrr");
    for (label, rows) in inputs.by_init() {
        let energy: Vec<f64> = rows.iter().filter_map(|r| r.energy).collect();
        let var: Vec<f64> = rows.iter().filter_map(|r| r.hold_variance_m2).collect();
        t.row([
            label.to_string(),
            rows.len().to_string(),
            g3(median(&energy)),
            g3(median(&var)),
            var.iter()
                .filter(|&&v| v < HOLD_VARIANCE_THRESHOLD_M2)
                .count()
                .to_string(),
            rows.iter()
                .filter(|r| both_sides(r.p_hold_left, r.p_hold_right).is_some_and(|p| p > 0.0))
                .count()
                .to_string(),
        ]);
    }
    s.push_str(&t.render());
    s.push('\n');
    s
}

/// "Other readings of the energy": the metric, the loss's mean over muscles, a sum over steps.
fn section_readings(inputs: &RegimeInputs) -> String {
    let mut s = String::from("## Other readings of the energy\n\n");
    let _ = writeln!(
        s,
        "The study defines the loss's energy term as a mean over the T = {} steps and the M = {} muscles (1/(TM) Σ_t Σ_m u², averaged over the batch) and reports the evaluated energy without saying how it is normalised; docs/protocol.md §5 takes Σ over the 12 muscles, mean over steps and trials (1/(BT) Σ_b Σ_t Σ_m u²). The loss's reading is the metric / M; a sum over the steps instead of a mean would be the metric × T. For scale only: a change of units moves a distribution, it does not change its shape (SD/mean).\n",
        STEPS as u32, MUSCLES as u32
    );
    let mut t = MdTable::new(&[
        "initialisation",
        "variant",
        "metric (Σ_m, mean_t): mean",
        "loss's reading (mean_m, mean_t)",
        "sum over steps (Σ_m, Σ_t)",
        "SD/mean",
    ])
    .align("llrrrr");
    for (label, rows) in inputs.by_init() {
        for (model, values) in energies_by_variant(rows).into_values() {
            let spread = Spread::of(&values);
            t.row([
                label.to_string(),
                variant_label(model),
                g3(spread.mean),
                g3(spread.mean.map(|m| m / MUSCLES)),
                g3(spread.mean.map(|m| m * STEPS)),
                g3(spread.cv()),
            ]);
        }
    }
    s.push_str(&t.render());
    s.push('\n');
    let (lo, hi) = inputs.study.energy_range();
    let _ = writeln!(
        s,
        "The study's Table 1 column means, {}–{}, with SD/mean {}–{}.\n",
        significant(lo, 3),
        significant(hi, 3),
        g3(inputs
            .study
            .table1
            .energy
            .iter()
            .map(|e| e.sd / e.mean)
            .reduce(f64::min)),
        g3(inputs
            .study
            .table1
            .energy
            .iter()
            .map(|e| e.sd / e.mean)
            .reduce(f64::max)),
    );
    s
}

/// "Figures".
fn section_figures() -> String {
    let mut s = String::from("## Figures\n\n");
    let _ = writeln!(
        s,
        "Drawn by `scripts/regime_figures.py --results {RESULTS} --default {DEFAULT_RESULTS}` from the same files.\n"
    );
    for (stem, caption) in FIGURES {
        let _ = writeln!(
            s,
            "![{caption}](../{RESULTS}/figures/{stem}.png)\n\n*{caption}.*\n"
        );
    }
    s
}

#[cfg(test)]
mod tests;
