//! The section "What the grid changed": every claim's verdict here beside its verdict on a part
//! of these runs (the 2-λ reduction of the grid), and Table 1's SR and energy per column on both,
//! so a reader sees which verdicts the rest of the energy axis moved and by how much.

use super::inputs::{distinct, Inputs, Subset};
use super::sweep::settings_per_column;
use crate::study::STUDY_COLUMNS;
use crate::text::number::{grid_set, percent, significant};
use crate::text::MdTable;
use crate::verdict::{compare_verdicts, verdict_rows, ResultsTables};

/// The distinct λ of a results set's runs, ascending.
fn lambdas(results: &ResultsTables) -> Vec<f64> {
    distinct(&results.metrics, |r| r.key.energy_lambda)
}

/// Distinct runs of a results set.
fn run_count(results: &ResultsTables) -> usize {
    let mut ids: Vec<&str> = results
        .metrics
        .iter()
        .map(|r| r.key.run_id.as_str())
        .collect();
    ids.sort_unstable();
    ids.dedup();
    ids.len()
}

/// Table 1's (n, mean) of `metric` in `column`.
fn cell(results: &ResultsTables, metric: &str, column: &str) -> (i64, Option<f64>) {
    results
        .table("table1")
        .row(metric, column)
        .map_or((0, None), |r| (r.n, r.mean))
}

/// The whole section, when a part of these runs is given.
pub(crate) fn section_grid(inputs: &Inputs) -> Result<Option<String>, crate::report::ReportError> {
    let Some(Subset {
        dir,
        results: part,
        claims,
    }) = &inputs.subset
    else {
        return Ok(None);
    };
    let here = &inputs.results;
    let part_rows = verdict_rows(dir, claims);
    let here_rows = verdict_rows(&inputs.sources.results, &inputs.claims);
    let changes = compare_verdicts(&part_rows, &here_rows).map_err(|detail| {
        crate::report::ReportError::Input {
            path: inputs.root.join(dir),
            detail,
        }
    })?;
    let part_rel = inputs.rel(dir);
    let settings = settings_per_column;
    let changed = changes.iter().filter(|c| c.changed()).count();
    let mut lines = vec![
        "## What the grid changed".to_string(),
        String::new(),
        format!(
            "The verdicts above are judged on {} runs, λ ∈ {} ({} matched settings per column). Beside them, the same claims judged the same way on [`{part_rel}`]({part_rel}), {} of these runs, λ ∈ {} ({} matched settings per column). The verdict changes for {changed} of {} claims.",
            run_count(here),
            grid_set(&lambdas(here)),
            settings(here),
            run_count(part),
            grid_set(&lambdas(part)),
            settings(part),
            changes.len()
        ),
        String::new(),
    ];
    let (n_part, n_here) = (settings(part).to_string(), settings(here).to_string());
    let verdict_part = format!("verdict on {n_part} (parts)");
    let verdict_here = format!("verdict on {n_here} (parts)");
    let t = MdTable::new(&[
        "",
        "ordering or claim (study)",
        verdict_part.as_str(),
        verdict_here.as_str(),
        "changed",
    ])
    .align("lllll")
    .rows(changes.iter().map(|c| {
        [
            format!("({})", c.number),
            c.title.clone(),
            format!("{} ({})", c.first, c.first_parts),
            format!("**{}** ({})", c.second, c.second_parts),
            if c.changed() { "**yes**" } else { "no" }.to_string(),
        ]
    }));
    lines.push(t.render().trim_end().to_string());
    lines.push(String::new());
    lines.push(format!(
        "Table 1's SR and energy per column (means over the matched settings, (id, none) rows), on {n_part} and on {n_here} matched settings:"
    ));
    lines.push(String::new());
    let headers = [
        "column".to_string(),
        format!("SR, {n_part}"),
        format!("SR, {n_here}"),
        format!("energy, {n_part}"),
        format!("energy, {n_here}"),
    ];
    let g3 = |x: Option<f64>| x.map_or_else(|| "n/a".to_string(), |x| significant(x, 3));
    let t = MdTable::new(&headers).rows(STUDY_COLUMNS.iter().map(|kind| {
        let label = kind.label();
        [
            label.clone(),
            percent(cell(part, "success_rate", &label).1, 2),
            percent(cell(here, "success_rate", &label).1, 2),
            g3(cell(part, "energy", &label).1),
            g3(cell(here, "energy", &label).1),
        ]
    }));
    lines.push(t.render().trim_end().to_string());
    lines.push(String::new());
    Ok(Some(lines.join("\n")))
}
