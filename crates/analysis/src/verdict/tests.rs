//! The verdict rules on hand-made tables and rows whose answers are known.

use std::path::PathBuf;

use controllers::{Lesion, ModelSpec};
use experiment::RunStatus;

use super::by_k::{at_k, by_k};
use super::claims::{claims_for_tests, fragile_for_tests, rebound_for_tests, tested_for_tests};
use super::inputs::{CellTable, ResultsTables};
use super::Verdict::{self, Inconclusive, NotReproduced, Reproduced};
use crate::schema::{Condition, MetricsRow, RunKey};
use crate::study::Study;
use crate::table::{ColumnKind, TableCellRow};

fn study() -> Study {
    Study::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/study_numbers.toml"))
        .unwrap()
}

/// A table row: the reference column has no test.
fn cell(
    name: &str,
    metric: &str,
    column: &str,
    reference: &str,
    mean: f64,
    p: Option<f64>,
) -> TableCellRow {
    TableCellRow {
        table: name.to_string(),
        metric: metric.to_string(),
        column: column.to_string(),
        reference: reference.to_string(),
        n: 4,
        mean: Some(mean),
        sd: Some(0.1),
        n_paired: p.map(|_| 4),
        n_excluded: p.map(|_| 0),
        statistic: p.map(|_| 1.0),
        p_value: p.map(|p| p / 3.0),
        p_adjusted: p,
        significant: p.map(|p| p < 0.05),
        best: false,
        comparisons: 3,
        partial_cells: 0,
    }
}

/// The four study columns for one metric: means in the study's order, p×3 of the three others
/// against d>0.
fn study_table(name: &'static str, metric: &str, means: [f64; 4], ps: [f64; 3]) -> CellTable {
    let labels: Vec<String> = crate::study::STUDY_COLUMNS
        .iter()
        .map(|c| c.label())
        .collect();
    let rows = labels
        .iter()
        .enumerate()
        .map(|(i, l)| {
            cell(
                name,
                metric,
                l,
                &labels[0],
                means[i],
                (i > 0).then(|| ps[i - 1]),
            )
        })
        .collect();
    CellTable { name, rows }
}

fn results(tables: Vec<CellTable>, metrics: Vec<MetricsRow>) -> ResultsTables {
    ResultsTables {
        dir: PathBuf::from("."),
        metrics,
        tables,
        lambda: Vec::new(),
    }
}

#[test]
fn combine_needs_every_part() {
    assert_eq!(Verdict::combine([Reproduced, Reproduced]), Reproduced);
    assert_eq!(
        Verdict::combine([Reproduced, Inconclusive, NotReproduced]),
        NotReproduced
    );
    assert_eq!(Verdict::combine([Reproduced, Inconclusive]), Inconclusive);
    assert_eq!(Verdict::combine([]), Inconclusive);
}

#[test]
fn a_tested_part_is_reproduced_inconclusive_or_not_by_order_and_test() {
    let t = |rows: Vec<TableCellRow>| CellTable {
        name: "table1",
        rows,
    };
    let (r, x, y) = (
        ColumnKind::Monolithic,
        ColumnKind::Bilateral,
        ColumnKind::CcDelay(0),
    );
    let (rl, xl, yl) = (r.label(), x.label(), y.label());
    let two = |mr: f64, mx: f64, p: f64| {
        t(vec![
            cell("table1", "m", &rl, &rl, mr, None),
            cell("table1", "m", &xl, &rl, mx, Some(p)),
        ])
    };
    assert_eq!(
        tested_for_tests(&two(0.5, 0.8, 0.01), "m", x, r, true).verdict,
        Reproduced
    );
    assert_eq!(
        tested_for_tests(&two(0.5, 0.8, 0.2), "m", x, r, true).verdict,
        Inconclusive
    );
    let reversed = tested_for_tests(&two(0.5, 0.4, 0.01), "m", x, r, true);
    assert_eq!(reversed.verdict, NotReproduced);
    assert!(
        reversed.evidence.contains("other order"),
        "{}",
        reversed.evidence
    );
    // The reference as the higher side, judged with the other column's test row.
    assert_eq!(
        tested_for_tests(&two(0.9, 0.4, 0.01), "m", r, x, true).verdict,
        Reproduced
    );
    // A pair the table does not test, and a column it does not have.
    let three = t(vec![
        cell("table1", "m", &rl, &rl, 0.9, None),
        cell("table1", "m", &xl, &rl, 0.4, Some(0.01)),
        cell("table1", "m", &yl, &rl, 0.3, Some(0.01)),
    ]);
    assert_eq!(
        tested_for_tests(&three, "m", x, y, true).verdict,
        Inconclusive
    );
    assert_eq!(
        tested_for_tests(&two(0.5, 0.8, 0.01), "m", x, y, true).verdict,
        Inconclusive
    );
}

/// Monolithic (id, none) rows: per k, (SR, p_reach, p_hold) on two seeds alike.
fn mono_rows(levels: &[(f64, [f64; 3])]) -> Vec<MetricsRow> {
    let mut rows = Vec::new();
    for &(k, [sr, reach, hold]) in levels {
        for seed in 0..2 {
            let key = RunKey {
                run_id: format!("m-{k}-{seed}"),
                model: ModelSpec::Monolithic,
                energy_lambda: 0.0,
                noise_k: k,
                seed,
            };
            let mut r = MetricsRow::empty(key, Condition::Id, Lesion::None, RunStatus::Done);
            r.success_rate = Some(sr);
            (r.p_reach_left, r.p_reach_right) = (Some(reach), Some(reach));
            (r.p_hold_left, r.p_hold_right) = (Some(hold), Some(hold));
            rows.push(r);
        }
    }
    rows
}

#[test]
fn the_rebound_and_its_hold_drive_on_hand_made_rows() {
    let study = study();
    let m = mono_rows(&[
        (0.0, [0.9, 0.95, 0.95]),
        (0.05, [0.4, 0.6, 0.3]),
        (0.1, [0.5, 0.6, 0.3]),
        (0.2, [0.7, 0.7, 0.8]),
    ]);
    let mono = by_k(&m, ColumnKind::Monolithic, Condition::Id);
    let at = at_k(&mono, 0.1).unwrap();
    assert_eq!((at.success_rate, at.n), (Some(0.5), 2));
    assert_eq!(
        rebound_for_tests(&mono, &study, "id", true).verdict,
        Reproduced
    );
    assert_eq!(
        rebound_for_tests(&mono, &study, "hold4", false).verdict,
        NotReproduced
    );
    let flat = by_k(
        &mono_rows(&[
            (0.05, [0.4, 0.6, 0.3]),
            (0.1, [0.5, 0.6, 0.3]),
            (0.2, [0.5, 0.7, 0.8]),
        ]),
        ColumnKind::Monolithic,
        Condition::Id,
    );
    assert_eq!(
        rebound_for_tests(&flat, &study, "id", true).verdict,
        NotReproduced
    );
    assert_eq!(
        rebound_for_tests(&flat, &study, "hold4", false).verdict,
        Reproduced
    );
    // Hold-driven: p_hold +50 points, p_reach +10.
    let table1 = study_table("table1", "success_rate", [0.9, 0.5, 0.5, 0.5], [0.01; 3]);
    let part = fragile_for_tests(&results(vec![table1.clone()], m), &study);
    assert_eq!(part.verdict, Reproduced, "{part:?}");
    assert!(
        part.evidence
            .contains("Δp_hold = +50.00 pp, Δp_reach = +10.00 pp"),
        "{}",
        part.evidence
    );
    // Reach-driven: p_reach +40 points, p_hold +10.
    let m2 = mono_rows(&[
        (0.0, [0.9, 0.9, 0.9]),
        (0.05, [0.4, 0.5, 0.6]),
        (0.1, [0.5, 0.5, 0.6]),
        (0.2, [0.7, 0.9, 0.7]),
    ]);
    assert_eq!(
        fragile_for_tests(&results(vec![table1], m2), &study).verdict,
        NotReproduced
    );
}

/// The verdict of claim `number` on tables holding only what it reads.
fn verdict_of(number: usize, tables: Vec<CellTable>) -> Verdict {
    let study = study();
    let mut all = tables;
    for name in [
        "table1",
        "table_delta",
        "table_ci_ddi",
        "table_reach16",
        "table_hold2",
    ] {
        if !all.iter().any(|t| t.name == name) {
            all.push(CellTable {
                name,
                rows: Vec::new(),
            });
        }
    }
    claims_for_tests(&results(all, Vec::new()), &study)[number - 1].verdict()
}

#[test]
fn the_table1_row_claims_each_way() {
    // Claims 6 (success_rate, higher best) and 7 (endpoint_error_m, lower best).
    let cases = [
        (
            6,
            "success_rate",
            [0.9, 0.5, 0.6, 0.4],
            [0.01, 0.01, 0.01],
            Reproduced,
        ),
        (
            6,
            "success_rate",
            [0.9, 0.5, 0.6, 0.4],
            [0.01, 0.2, 0.01],
            Inconclusive,
        ),
        (
            6,
            "success_rate",
            [0.9, 0.95, 0.6, 0.4],
            [0.01, 0.01, 0.01],
            NotReproduced,
        ),
        (
            7,
            "endpoint_error_m",
            [0.01, 0.02, 0.03, 0.04],
            [0.01, 0.01, 0.01],
            Reproduced,
        ),
        (
            7,
            "endpoint_error_m",
            [0.01, 0.02, 0.03, 0.04],
            [0.01, 0.01, 0.3],
            Inconclusive,
        ),
        (
            7,
            "endpoint_error_m",
            [0.05, 0.02, 0.03, 0.04],
            [0.01, 0.01, 0.01],
            NotReproduced,
        ),
    ];
    for (number, metric, means, ps, want) in cases {
        let got = verdict_of(number, vec![study_table("table1", metric, means, ps)]);
        assert_eq!(got, want, "{metric} {means:?} {ps:?}");
    }
}

#[test]
fn contribution_2_each_way() {
    let study = study();
    let table = |over: Option<(&str, [f64; 4], f64)>| {
        let rows = study
            .table1
            .metrics
            .iter()
            .flat_map(|m| {
                let good = if m == "success_rate" {
                    [0.9, 0.5, 0.5, 0.5]
                } else {
                    [0.1, 0.5, 0.5, 0.5]
                };
                let (means, p) = match over {
                    Some((o, means, p)) if o == m => (means, p),
                    _ => (good, 0.01),
                };
                study_table("table1", m, means, [p, 0.01, 0.01]).rows
            })
            .collect();
        vec![CellTable {
            name: "table1",
            rows,
        }]
    };
    assert_eq!(verdict_of(13, table(None)), Reproduced);
    assert_eq!(
        verdict_of(13, table(Some(("energy", [0.1, 0.5, 0.5, 0.5], 0.2)))),
        Inconclusive
    );
    assert_eq!(
        verdict_of(
            13,
            table(Some(("hold_variance_m2", [0.6, 0.5, 0.5, 0.5], 0.01)))
        ),
        NotReproduced
    );
    assert_eq!(
        verdict_of(
            13,
            table(Some(("success_rate", [0.4, 0.5, 0.3, 0.3], 0.01)))
        ),
        NotReproduced
    );
}

#[test]
fn the_ood_claims_each_way() {
    for (number, name) in [(14, "table_reach16"), (15, "table_hold2")] {
        let cases = [
            ([0.5, 0.2, 0.3, 0.1], [0.01, 0.01, 0.01], Reproduced),
            ([0.5, 0.2, 0.3, 0.1], [0.01, 0.07, 0.01], Inconclusive),
            ([0.5, 0.2, 0.6, 0.1], [0.01, 0.01, 0.01], NotReproduced),
        ];
        for (means, ps, want) in cases {
            let got = verdict_of(number, vec![study_table(name, "success_rate", means, ps)]);
            assert_eq!(got, want, "{name} {means:?} {ps:?}");
        }
    }
}
