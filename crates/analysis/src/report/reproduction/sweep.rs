//! The section "The sweep": size, run statuses (with the runs of the run list without results),
//! the update cap, whether the capped runs were still learning, the builds that trained them, the
//! compute.

use std::collections::BTreeSet;

use controllers::ModelSpec;
use experiment::RunStatus;

use super::inputs::{distinct, mean, variant_label, variant_order, Inputs, RunSummary};
use crate::statistic::median;
use crate::study::STUDY_COLUMNS;
use crate::table::ColumnKind;
use crate::text::number::{fixed, grid_set, percent, significant};
use crate::text::MdTable;
use crate::verdict::{belongs, ResultsTables};

/// Core-seconds per core-hour.
const SECONDS_PER_HOUR: f64 = 3600.0;

/// The run statuses in the page's order.
const STATUSES: [RunStatus; 4] = [
    RunStatus::Done,
    RunStatus::EarlyStopped,
    RunStatus::Diverged,
    RunStatus::Running,
];

/// `x` with no decimals, `n/a` when undefined.
fn whole(x: Option<f64>) -> String {
    x.map_or_else(|| "n/a".to_string(), |x| fixed(x, 0))
}

/// Each variant in the page's order, then `None`: all of them together (a table's last row).
fn variants_then_all() -> impl Iterator<Item = Option<ModelSpec>> {
    variant_order().into_iter().map(Some).chain([None])
}

fn count_by_variant<'a>(
    runs: impl Iterator<Item = &'a RunSummary> + Clone,
) -> Vec<(String, usize)> {
    variant_order()
        .into_iter()
        .filter_map(|v| {
            let n = runs.clone().filter(|r| r.model == v).count();
            (n > 0).then(|| (variant_label(v), n))
        })
        .collect()
}

/// The whole section.
pub(crate) fn section_sweep(inputs: &Inputs) -> String {
    let mut lines = size_lines(inputs);
    lines.extend(status_lines(inputs));
    lines.extend(cap_lines(inputs));
    lines.extend(compute_lines(inputs));
    lines.join("\n")
}

fn size_lines(inputs: &Inputs) -> Vec<String> {
    let metrics = &inputs.results.metrics;
    let grid = [
        (
            "λ (energy_lambda)",
            distinct(metrics, |r| r.key.energy_lambda),
        ),
        ("k (noise_k)", distinct(metrics, |r| r.key.noise_k)),
        ("seed", distinct(metrics, |r| r.key.seed as f64)),
    ];
    let mut lines = vec!["## The sweep".to_string(), String::new()];
    if let Some(text) = builds_text(inputs) {
        lines.push(text);
    }
    lines.push(format!(
        "{} runs with results in `{}`: {}; {} model variants. Matched settings (λ, k, seed) per study column, as in table1:",
        inputs.runs.len(),
        inputs.rel(&inputs.sources.results),
        grid.iter()
            .map(|(name, v)| format!("{name} ∈ {}", grid_set(v)))
            .collect::<Vec<_>>()
            .join("; "),
        variant_order().len()
    ));
    lines.push(String::new());
    let table1 = inputs.results.table("table1");
    let mut t = MdTable::new(&[
        "column",
        "runs",
        "matched settings",
        "partial d>0 cells",
        "study",
    ]);
    for kind in STUDY_COLUMNS {
        let row = table1.row("success_rate", &kind.label());
        let runs = inputs
            .runs
            .iter()
            .filter(|r| belongs(kind, r.model))
            .count();
        t.row([
            kind.label(),
            runs.to_string(),
            row.map_or(0, |r| r.n).to_string(),
            row.map_or(0, |r| r.partial_cells).to_string(),
            inputs.study.design.matched_settings_per_column.to_string(),
        ]);
    }
    lines.push(t.render().trim_end().to_string());
    lines.push(String::new());
    lines
}

fn status_lines(inputs: &Inputs) -> Vec<String> {
    let runs = &inputs.runs;
    let ids: BTreeSet<&str> = runs.iter().map(|r| r.run_id.as_str()).collect();
    let mut missing: Vec<&super::inputs::Listed> = inputs
        .run_list
        .iter()
        .flatten()
        .filter(|l| !ids.contains(l.run_id.as_str()))
        .collect();
    missing.sort_by_key(|l| l.index);
    let listed: BTreeSet<&str> = inputs
        .run_list
        .iter()
        .flatten()
        .map(|l| l.run_id.as_str())
        .collect();
    let extra: Vec<&str> = ids
        .iter()
        .copied()
        .filter(|id| inputs.run_list.is_some() && !listed.contains(id))
        .collect();
    let present: BTreeSet<&str> = runs.iter().map(|r| r.status.as_str()).collect();
    let statuses: Vec<RunStatus> = STATUSES
        .into_iter()
        .filter(|s| *s != RunStatus::Running || present.contains(s.as_str()))
        .collect();
    let header: Vec<String> = std::iter::once("variant".to_string())
        .chain(statuses.iter().map(|s| s.as_str().replace('_', " ")))
        .chain(["missing".to_string(), "total".to_string()])
        .collect();
    let mut t = MdTable::new(&header);
    for v in variants_then_all() {
        let sel: Vec<&RunSummary> = runs
            .iter()
            .filter(|r| v.is_none_or(|m| r.model == m))
            .collect();
        let miss = missing
            .iter()
            .filter(|l| v.is_none_or(|m| l.model == m))
            .count();
        let mut row = vec![v.map_or_else(|| "all".to_string(), variant_label)];
        row.extend(
            statuses
                .iter()
                .map(|s| sel.iter().filter(|r| r.status == *s).count().to_string()),
        );
        row.push(if inputs.run_list.is_some() {
            miss.to_string()
        } else {
            "n/a".to_string()
        });
        row.push((sel.len() + miss).to_string());
        t.row(row);
    }
    let mut lines = vec![
        "Run status (`status` column of metrics.parquet; `done` = stopped by the update cap):"
            .to_string(),
        String::new(),
        t.render().trim_end().to_string(),
        String::new(),
    ];
    match &inputs.run_list {
        None => lines.push(
            "No run list was given (`--runs`), so runs of the sweep without results are not counted."
                .to_string(),
        ),
        Some(list) => {
            lines.push(format!(
                "The sweep's run list ({} runs, from `trainer sweep --config FILE --list`) names {} run(s) without results{}",
                list.len(),
                missing.len(),
                if missing.is_empty() { "." } else { ":" }
            ));
            if !missing.is_empty() {
                lines.push(String::new());
                lines.extend(missing.iter().map(|l| format!("- {}: `{}`", l.index, l.run_id)));
            }
            if !extra.is_empty() {
                lines.push(String::new());
                lines.push(format!(
                    "{} run(s) with results are not in the run list: {}",
                    extra.len(),
                    extra.iter().map(|r| format!("`{r}`")).collect::<Vec<_>>().join(", ")
                ));
            }
        }
    }
    let diverged: Vec<&str> = runs
        .iter()
        .filter(|r| r.status == RunStatus::Diverged)
        .map(|r| r.run_id.as_str())
        .collect();
    if !diverged.is_empty() {
        lines.push(String::new());
        lines.push(format!(
            "Diverged runs ({}; evaluated with their best parameters and kept, docs/protocol.md §5): {}",
            diverged.len(),
            diverged.iter().map(|r| format!("`{r}`")).collect::<Vec<_>>().join(", ")
        ));
    }
    lines.push(String::new());
    lines
}

fn cap_lines(inputs: &Inputs) -> Vec<String> {
    let runs = &inputs.runs;
    let done: Vec<&RunSummary> = runs
        .iter()
        .filter(|r| r.status == RunStatus::Done)
        .collect();
    let observed = inputs.done_last_updates();
    let (cap, cap_text) = inputs.update_cap();
    let count = |s: RunStatus| runs.iter().filter(|r| r.status == s).count();
    let mut lines = vec!["### Update cap".to_string(), String::new()];
    lines.push(format!(
        "- Cap: {cap_text}; the protocol's default is {} (docs/protocol.md §3).",
        inputs.study.protocol.max_updates
    ));
    lines.push(format!(
        "- Of {} runs, {} reached the cap (`done`), {} stopped early (patience exhausted) and {} diverged.",
        runs.len(),
        done.len(),
        count(RunStatus::EarlyStopped),
        count(RunStatus::Diverged)
    ));
    if let Some(cap) = cap {
        if !observed.is_empty() && observed != [cap] {
            lines.push(format!(
                "- Warning: the `done` runs' last updates {observed:?} differ from the cap {cap}."
            ));
        }
    }
    if !done.is_empty() && inputs.curves.is_some() {
        let improving: Vec<&RunSummary> = done
            .iter()
            .copied()
            .filter(|r| r.best_update.is_some() && r.best_update == r.last_update)
            .collect();
        let by_variant = count_by_variant(improving.iter().copied())
            .iter()
            .map(|(v, n)| format!("{v}: {n}"))
            .collect::<Vec<_>>()
            .join("; ");
        lines.push(format!(
            "- {} of the {} capped runs had their lowest validation loss at the cap itself, i.e. were still improving when stopped{}",
            improving.len(),
            done.len(),
            if by_variant.is_empty() { ".".to_string() } else { format!(" ({by_variant}).") }
        ));
    }
    let mut ends: Vec<f64> = runs
        .iter()
        .filter(|r| r.status == RunStatus::EarlyStopped)
        .filter_map(|r| r.last_update)
        .collect();
    ends.sort_by(f64::total_cmp);
    if !ends.is_empty() {
        lines.push(format!(
            "- Early-stopped runs ended after {}–{} updates (median {}).",
            whole(ends.first().copied()),
            whole(ends.last().copied()),
            whole(median(&ends))
        ));
    }
    let curves_png = format!("{}/learning_curves.png", inputs.sources.figures);
    if inputs.exists(&curves_png) {
        lines.push(format!(
            "- Learning curves (validation SR and loss against update, per column): [`learning_curves.png`]({}).",
            inputs.rel(&curves_png)
        ));
    }
    lines.push(String::new());
    lines.push(updates_table(runs));
    lines.push(String::new());
    lines
}

fn compute_lines(inputs: &Inputs) -> Vec<String> {
    let runs = &inputs.runs;
    let timed: Vec<&RunSummary> = runs.iter().filter(|r| r.wall_seconds.is_some()).collect();
    let wall: f64 = timed.iter().filter_map(|r| r.wall_seconds).sum();
    let updates: f64 = timed.iter().filter_map(|r| r.last_update).sum();
    let per_update = (updates != 0.0).then(|| wall / updates);
    let mut lines = vec!["### Compute".to_string(), String::new()];
    lines.push(format!(
        "**{} core-hours**: the sum over {} runs of each run's training wall time (the largest `wall_seconds` in its curves, accumulated across resumes). Each run is single-threaded (`trainer sweep --jobs J` starts J worker processes, each with `--threads 1` unless told otherwise, assumed here), so a run's wall time is the time it held one core. Not included: the final evaluation after training, and work lost between a run's last checkpoint and an interruption; included: time the core was shared with other processes. {} updates in all, {} s per update on average. The sweep's wall time is not in the Parquet files (see the sweep log).",
        fixed(wall / SECONDS_PER_HOUR, 2),
        timed.len(),
        fixed(updates, 0),
        per_update.map_or_else(|| "n/a".to_string(), |x| significant(x, 3))
    ));
    if timed.len() < runs.len() {
        lines.push(String::new());
        lines.push(format!(
            "{} run(s) with results have no curves and no recorded time.",
            runs.len() - timed.len()
        ));
    }
    if let Some(curves) = &inputs.curves {
        let ids: BTreeSet<&str> = runs.iter().map(|r| r.run_id.as_str()).collect();
        let mut unfinished: std::collections::BTreeMap<&str, f64> =
            std::collections::BTreeMap::new();
        for c in curves
            .iter()
            .filter(|c| !ids.contains(c.key.run_id.as_str()))
        {
            let w = unfinished
                .entry(c.key.run_id.as_str())
                .or_insert(f64::NEG_INFINITY);
            *w = w.max(c.wall_seconds);
        }
        if !unfinished.is_empty() {
            let hours: f64 = unfinished.values().sum::<f64>() / SECONDS_PER_HOUR;
            lines.push(String::new());
            lines.push(format!(
                "Not counted above: {} run(s) with curves but no results (unfinished), {} core-hours so far.",
                unfinished.len(),
                fixed(hours, 2)
            ));
        }
    }
    lines.push(String::new());
    lines
}

fn builds_text(inputs: &Inputs) -> Option<String> {
    let ledger = inputs.trained_by.as_ref()?;
    let ledger_rel = inputs.rel(inputs.sources.trained_by.as_deref()?);
    let ids: BTreeSet<&str> = inputs.runs.iter().map(|r| r.run_id.as_str()).collect();
    let commit_of = |id: &str| {
        ledger
            .iter()
            .find(|(r, _)| r == id)
            .map(|(_, c)| c.as_str())
    };
    let unlisted: Vec<&str> = ids
        .iter()
        .copied()
        .filter(|id| commit_of(id).is_none())
        .collect();
    let mut commits: Vec<&str> = Vec::new();
    for (run, commit) in ledger {
        if ids.contains(run.as_str()) && !commits.contains(&commit.as_str()) {
            commits.push(commit);
        }
    }
    let mut text = if commits.len() == 1 && unlisted.is_empty() {
        format!(
            "Every run was trained by one build, of commit `{}` (`{ledger_rel}`), so no run mixes code versions.\n",
            commits[0]
        )
    } else {
        let mut t = MdTable::new(&["commit", "runs", "per variant"]).align("lrl");
        for commit in &commits {
            let sel: Vec<&RunSummary> = inputs
                .runs
                .iter()
                .filter(|r| commit_of(&r.run_id) == Some(commit))
                .collect();
            let by_variant = count_by_variant(sel.iter().copied())
                .iter()
                .map(|(v, n)| format!("{v}: {n}"))
                .collect::<Vec<_>>()
                .join(", ");
            t.row([format!("`{commit}`"), sel.len().to_string(), by_variant]);
        }
        format!(
            "{} builds trained these runs, each run one build from its first update to its last (`{ledger_rel}`). Builds of this project that differ only in speed compute the same training up to the order of float32 sums (docs/performance.md), so their runs are exchangeable, not bit-identical.\n\n{}",
            commits.len(),
            t.render()
        )
    };
    if !unlisted.is_empty() {
        text += &format!(
            "\n{} run(s) with results are not in the build ledger: {}\n",
            unlisted.len(),
            unlisted
                .iter()
                .map(|r| format!("`{r}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Some(text)
}

fn updates_table(runs: &[RunSummary]) -> String {
    let mut t = MdTable::new(&[
        "variant",
        "runs",
        "mean updates",
        "mean best update",
        "mean val SR at best",
        "mean val SR, 3rd quarter",
        "mean val SR, last quarter",
        "core-hours",
    ]);
    for v in variants_then_all() {
        let sel: Vec<&RunSummary> = runs
            .iter()
            .filter(|r| v.is_none_or(|m| r.model == m))
            .collect();
        if sel.is_empty() {
            continue;
        }
        let walls: Vec<f64> = sel.iter().filter_map(|r| r.wall_seconds).collect();
        let hours = (!walls.is_empty()).then(|| walls.iter().sum::<f64>() / SECONDS_PER_HOUR);
        t.row([
            v.map_or_else(|| "all".to_string(), variant_label),
            sel.len().to_string(),
            whole(mean(sel.iter().map(|r| r.last_update))),
            whole(mean(sel.iter().map(|r| r.best_update))),
            percent(mean(sel.iter().map(|r| r.best_val_sr)), 1),
            percent(mean(sel.iter().map(|r| r.val_sr_q3)), 1),
            percent(mean(sel.iter().map(|r| r.val_sr_q4)), 1),
            hours.map_or_else(|| "n/a".to_string(), |h| fixed(h, 2)),
        ]);
    }
    format!(
        "Per variant, from curves.parquet (updates trained; the update with the lowest validation loss, whose parameters were evaluated; the validation SR there; the mean validation SR over the third and over the last quarter of each run's updates):\n\n{}",
        t.render().trim_end()
    )
}

/// A sentence on whether the runs stopped by the cap were still learning; empty without curves.
pub(crate) fn still_learning(runs: &[RunSummary]) -> String {
    let done: Vec<(f64, f64)> = runs
        .iter()
        .filter(|r| r.status == RunStatus::Done)
        .filter_map(|r| r.val_sr_q3.zip(r.val_sr_q4))
        .collect();
    if done.is_empty() {
        return String::new();
    }
    let q3 = done.iter().map(|d| d.0).sum::<f64>() / done.len() as f64;
    let q4 = done.iter().map(|d| d.1).sum::<f64>() / done.len() as f64;
    let rising = done.iter().filter(|d| d.1 > d.0).count();
    let verdict = if q4 > q3 {
        "so they were still learning when stopped, and a higher cap could change the orderings (`trainer sweep --extend-from` continues these runs to a higher cap instead of training them again)"
    } else {
        "so, by this measure, they had stopped improving"
    };
    format!(
        " Their mean validation SR was {} over the third quarter of their updates and {} over the last (higher in {rising} of {} runs), {verdict}.",
        percent(Some(q3), 1),
        percent(Some(q4), 1),
        done.len()
    )
}

/// The matched settings of the d>0 column in a results set's table1.
pub(crate) fn settings_per_column(results: &ResultsTables) -> i64 {
    results
        .table("table1")
        .row("success_rate", &ColumnKind::CcPositiveDelay.label())
        .map_or(0, |r| r.n)
}
