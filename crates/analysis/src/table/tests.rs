//! Tables on a synthetic set of runs whose columns differ by construction.

use super::lambda::LambdaCellRow;
use super::render::TableCellRow;
use super::spec::*;
use super::study::*;
use super::*;
use controllers::{Lesion, ModelSpec};
use experiment::RunStatus;

use crate::schema::{read_parquet, write_parquet, Condition, MetricsRow, RunKey};

const N_SETTINGS: usize = 20;

fn setting(i: usize) -> (f64, f64, u64) {
    let lambda = [0.0, 1e-3][i / 10];
    let k = [0.05, 0.1][(i / 5) % 2];
    (lambda, k, (i % 5) as u64)
}

fn alt(i: usize) -> f64 {
    if i.is_multiple_of(2) {
        1.0
    } else {
        -1.0
    }
}

/// The (id, none) row of run (model, δ) at setting i, with metrics built so that:
/// success_rate: d>0 columns average to base; d=0 differs from it by ±(i+1)·1e-4 alternating
///   (not significant); Bi w/o CC is higher at every setting and Monolithic lower (significant).
/// endpoint_error_m: every δ>0 equals base_e; d=0 is higher everywhere (significant), Bi w/o CC
///   alternates (not significant), Monolithic is lower everywhere (significant).
/// trajectory_error_m: the same value everywhere (all differences zero, p = 1).
/// ci: d=0 above Bi w/o CC everywhere; ddi: equal (p = 1). Other metrics null.
fn headline(model: ModelSpec, i: usize) -> MetricsRow {
    let (energy_lambda, noise_k, seed) = setting(i);
    let fi = i as f64;
    let base = 0.5 + 0.01 * fi;
    let base_e = 0.01 + 0.001 * fi;
    let (sr, ep) = match model {
        ModelSpec::BilateralCc { delay_steps: 0 } => (
            base + alt(i) * (fi + 1.0) * 1e-4,
            base_e + 0.002 + fi * 1e-5,
        ),
        ModelSpec::BilateralCc { delay_steps: 5 } => (base - 0.003, base_e),
        ModelSpec::BilateralCc { delay_steps: 10 } => (base, base_e),
        ModelSpec::BilateralCc { delay_steps: 20 } => (base + 0.003, base_e),
        ModelSpec::Bilateral => (base + 0.02 + fi * 1e-4, base_e + alt(i) * (fi + 1.0) * 1e-5),
        ModelSpec::Monolithic => (base - 0.1 - fi * 1e-4, base_e - 0.0005 - fi * 1e-6),
        other => panic!("no such column {other:?}"),
    };
    let bilateral = model != ModelSpec::Monolithic;
    let ci = match model {
        ModelSpec::BilateralCc { delay_steps: 0 } => Some(0.02 + fi * 1e-3),
        ModelSpec::Bilateral => Some(alt(i) * fi * 1e-4),
        ModelSpec::BilateralCc { .. } => Some(0.0),
        _ => None,
    };
    MetricsRow {
        success_rate: Some(sr),
        endpoint_error_m: Some(ep),
        trajectory_error_m: Some(0.005),
        ci,
        ddi: bilateral.then_some(0.1),
        ..MetricsRow::empty(
            RunKey {
                run_id: format!("{}-d{:?}-s{i}", model.name(), model.delay_steps()),
                model,
                energy_lambda,
                noise_k,
                seed,
            },
            Condition::Id,
            Lesion::None,
            RunStatus::EarlyStopped,
        )
    }
}

const COLUMNS: [ModelSpec; 6] = [
    ModelSpec::BilateralCc { delay_steps: 0 },
    ModelSpec::BilateralCc { delay_steps: 5 },
    ModelSpec::BilateralCc { delay_steps: 10 },
    ModelSpec::BilateralCc { delay_steps: 20 },
    ModelSpec::Bilateral,
    ModelSpec::Monolithic,
];

/// The run set of [`synthetic`]'s rows, with its expected run ids.
fn synthetic_runs() -> RunSet {
    let (rows, expected) = synthetic();
    RunSet::from_rows(rows, Some(&expected)).unwrap()
}

/// All runs, minus δ = 10 at setting 3 (a partial d>0 cell) and Monolithic at setting 7 (excluded
/// from its tests); Bi w/o CC at setting 0 diverged; one lesioned row per run that the tables
/// must ignore. Returns the rows and every run id the "sweep" expects (plus one never run).
fn synthetic() -> (Vec<MetricsRow>, Vec<String>) {
    let mut rows = Vec::new();
    let mut expected = Vec::new();
    for i in 0..N_SETTINGS {
        for model in COLUMNS {
            let mut r = headline(model, i);
            expected.push(r.key.run_id.clone());
            if (model.delay_steps() == Some(10) && i == 3)
                || (model == ModelSpec::Monolithic && i == 7)
            {
                continue;
            }
            if model == ModelSpec::Bilateral && i == 0 {
                r.status = RunStatus::Diverged;
            }
            rows.push(MetricsRow {
                condition: Condition::Hold4,
                success_rate: Some(0.0),
                endpoint_error_m: Some(9.0),
                ..r.clone()
            });
            rows.push(r);
        }
    }
    expected.push("never-ran".to_string());
    (rows, expected)
}

fn star_columns(table: &Table, metric: &str) -> Vec<String> {
    let mi = table.metrics.iter().position(|m| *m == metric).unwrap();
    table.cells[mi]
        .iter()
        .zip(&table.columns)
        .filter(|(c, _)| c.test.as_ref().is_some_and(|t| t.significant))
        .map(|(_, l)| l.clone())
        .collect()
}

/// The labels of the cells of `metric`'s Markdown row that end with an escaped asterisk.
fn markdown_stars(md: &str, columns: &[String], metric: &str) -> Vec<String> {
    let line = md
        .lines()
        .find(|l| l.starts_with(&format!("| {metric} |")))
        .unwrap();
    let cells: Vec<&str> = line.split('|').map(str::trim).collect();
    // cells[0] is empty, cells[1] the metric name, then one per column.
    columns
        .iter()
        .enumerate()
        .filter(|(j, _)| cells[j + 2].ends_with("\\*"))
        .map(|(_, l)| l.clone())
        .collect()
}

#[test]
fn table1_asterisks_exactly_where_constructed() {
    let runs = synthetic_runs();
    let t = table1(&runs).unwrap();
    assert_eq!(
        t.columns,
        ["Bi w/ CC, d>0", "Bi w/ CC, d=0", "Bi w/o CC", "Monolithic"]
    );
    assert_eq!(
        star_columns(&t, "success_rate"),
        ["Bi w/o CC", "Monolithic"]
    );
    assert_eq!(
        star_columns(&t, "endpoint_error_m"),
        ["Bi w/ CC, d=0", "Monolithic"]
    );
    assert!(star_columns(&t, "trajectory_error_m").is_empty());
    assert!(star_columns(&t, "energy").is_empty());
    let md = t.to_markdown();
    for metric in TABLE_METRICS.iter().map(|m| m.name) {
        assert_eq!(
            markdown_stars(&md, &t.columns, metric),
            star_columns(&t, metric),
            "{metric}"
        );
    }

    // p-values by hand: all 20 differences of Bi w/o CC positive, exact test: p = 2/2^20,
    // Bonferroni ×3. Monolithic has 19 pairs (setting 7 missing): p = 2/2^19.
    let sr = &t.cells[0];
    let bil = sr[2].test.as_ref().unwrap();
    assert_eq!(bil.n_paired, 20);
    assert_eq!(bil.p_value, Some(2.0 / 2f64.powi(20)));
    assert_eq!(bil.p_adjusted, Some(3.0 * 2.0 / 2f64.powi(20)));
    let mono = sr[3].test.as_ref().unwrap();
    assert_eq!(mono.n_paired, 19);
    assert_eq!(mono.p_value, Some(2.0 / 2f64.powi(19)));
    assert_eq!(mono.excluded.len(), 1);
    assert_eq!(mono.excluded[0].seed, 2);
    assert_eq!(mono.excluded[0].noise_k, 0.1);
    // d = 0 vs d>0: signs alternate with ranks 1..20 -> R+ = 1+3+…+19 = 100, R− = 110.
    let d0 = sr[1].test.as_ref().unwrap();
    assert_eq!(d0.statistic, Some(100.0));
    assert!(d0.p_value.unwrap() > 0.5);
    // All-equal trajectory error: p = 1.
    assert_eq!(t.cells[2][1].test.as_ref().unwrap().p_value, Some(1.0));

    // Means: d>0 averages δ ∈ {5, 10, 20} (−0.003, 0, +0.003 around base) -> mean of base over
    // the 20 settings = 0.5 + 0.01 · 9.5 = 0.595; sd of base = 0.01 · sd(0..19) = 0.01 · √35.
    assert!((sr[0].mean.unwrap() - 0.595).abs() < 1e-12);
    assert!((sr[0].sd.unwrap() - 0.01 * 35f64.sqrt()).abs() < 1e-12);
    assert_eq!(sr[3].n, 19);
    // Bold: highest success rate is Bi w/o CC; lowest endpoint error is Monolithic.
    assert_eq!(
        sr.iter().map(|c| c.best).collect::<Vec<_>>(),
        [false, false, true, false]
    );
    let ep = &t.cells[1];
    assert_eq!(
        ep.iter().map(|c| c.best).collect::<Vec<_>>(),
        [false, false, false, true]
    );
    assert!(md.contains(&format!(
        "**{} ± ",
        crate::text::number::number(sr[2].mean.unwrap())
    )));

    // Header: runs, diverged, missing, partial cell, exclusion.
    // 6 columns × 20 settings − 2 removed = 118; bilateral_cc 4·20 − 1 = 79; monolithic 20 − 1 = 19.
    assert!(
        t.notes
            .iter()
            .any(|n| n == "runs: 118 (bilateral_cc 79, bilateral 20, monolithic 19)"),
        "{:#?}",
        t.notes
    );
    assert!(t
        .notes
        .iter()
        .any(|n| n.starts_with("diverged runs") && n.contains(": 1: bilateral-dNone-s0")));
    assert!(t.notes.iter().any(
        |n| n.starts_with("missing runs (of 121 the sweep expects): 3: ")
            && n.contains("bilateral_cc-dSome(10)-s3")
            && n.contains("monolithic-dNone-s7")
            && n.contains("never-ran")
    ));
    assert!(t
        .notes
        .iter()
        .any(|n| n.starts_with("partial cells in Bi w/ CC, d>0: 1 ")
            && n.contains("λ=0, k=0.05, seed=3 (δ 5, 20)")));
    assert_eq!(t.column_partial, [1, 0, 0, 0]);
    assert_eq!(t.column_runs, [59, 20, 20, 19]);
    assert_eq!(t.column_diverged, [0, 0, 1, 0]);
    let excl: Vec<&String> = t.exclusion_notes().collect();
    assert!(excl.iter().any(|n| n.contains("`success_rate`, Monolithic vs Bi w/ CC, d>0: 1 matched setting(s): λ=0, k=0.1, seed=2 (no Monolithic)")), "{excl:#?}");
    // Null metrics produce no tests and hence no exclusions.
    assert!(!excl.iter().any(|n| n.contains("`energy`")));
    // For a terminal, one line per (columns, settings) naming its metrics; the other notes kept.
    let summary = t.summarised_notes();
    let grouped: Vec<&String> = summary
        .iter()
        .filter(|n| n.starts_with("excluded"))
        .collect();
    let monolithic =
        ", Monolithic vs Bi w/ CC, d>0: 1 matched setting(s): λ=0, k=0.1, seed=2 (no Monolithic)";
    let line = grouped
        .iter()
        .find(|n| n.ends_with(monolithic))
        .unwrap_or_else(|| panic!("{grouped:#?}"));
    let same: Vec<&&String> = excl.iter().filter(|n| n.ends_with(monolithic)).collect();
    assert!(same.len() > 1, "{excl:#?}");
    assert!(
        line.starts_with(&format!(
            "excluded from the tests of {} metrics (`success_rate`, ",
            same.len()
        )),
        "{line}"
    );
    assert_eq!(
        grouped.iter().filter(|n| n.ends_with(monolithic)).count(),
        1
    );
    assert!(grouped.len() < excl.len());
    assert_eq!(
        summary.len() - grouped.len(),
        t.notes.len() - excl.len(),
        "the other notes are kept"
    );
}

#[test]
fn per_delta_and_ci_ddi_tables() {
    let runs = synthetic_runs();
    let t = table_delta(&runs).unwrap();
    assert_eq!(
        t.columns,
        [
            "Bi w/ CC, d=0",
            "Bi w/ CC, d=5",
            "Bi w/ CC, d=10",
            "Bi w/ CC, d=20",
            "Bi w/o CC"
        ]
    );
    assert_eq!(t.comparisons, 4);
    // Success: every δ is below Bi w/o CC at every setting.
    assert_eq!(
        star_columns(&t, "success_rate"),
        [
            "Bi w/ CC, d=0",
            "Bi w/ CC, d=5",
            "Bi w/ CC, d=10",
            "Bi w/ CC, d=20"
        ]
    );
    // Endpoint: δ > 0 equal base_e, Bi w/o CC alternates around it; d = 0 above everywhere.
    assert_eq!(star_columns(&t, "endpoint_error_m"), ["Bi w/ CC, d=0"]);
    let d10 = t.cells[0][2].test.as_ref().unwrap();
    assert_eq!(d10.n_paired, 19);
    assert_eq!(d10.p_adjusted, Some((4.0 * 2.0 / 2f64.powi(19)).min(1.0)));

    let c = table_ci_ddi(&runs).unwrap();
    assert_eq!(c.columns, ["Bi w/ CC, d=0", "Bi w/o CC"]);
    assert_eq!(c.metrics, ["ci", "ddi"]);
    assert_eq!(star_columns(&c, "ci"), ["Bi w/ CC, d=0"]);
    assert!(star_columns(&c, "ddi").is_empty());
    assert_eq!(
        c.cells[0][0].test.as_ref().unwrap().p_adjusted,
        Some(2.0 / 2f64.powi(20))
    );
    assert!(c.cells.iter().flatten().all(|cell| !cell.best));
}

#[test]
fn outputs_are_reproducible_byte_for_byte() {
    let (rows, expected) = synthetic();
    let mut shuffled = rows.clone();
    shuffled.reverse();
    let a = table1(&RunSet::from_rows(rows, Some(&expected)).unwrap()).unwrap();
    let b = table1(&RunSet::from_rows(shuffled, Some(&expected)).unwrap()).unwrap();
    assert_eq!(a.to_markdown(), b.to_markdown());
    let dir = std::env::temp_dir().join(format!("analysis-table-{}", std::process::id()));
    let (pa, pb) = (dir.join("a/table1.parquet"), dir.join("b/table1.parquet"));
    write_parquet(&pa, &a.to_rows()).unwrap();
    write_parquet(&pb, &b.to_rows()).unwrap();
    assert_eq!(std::fs::read(&pa).unwrap(), std::fs::read(&pb).unwrap());
    let back: Vec<TableCellRow> = read_parquet(&pa).unwrap();
    assert_eq!(back, a.to_rows());
    assert_eq!(back.len(), 9 * 4);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn duplicates_are_errors() {
    let r = headline(ModelSpec::Bilateral, 0);
    let err = RunSet::from_rows(vec![r.clone(), r.clone()], None).unwrap_err();
    assert!(matches!(err, crate::error::TableError::DuplicateRow { .. }));
    let mut other = r.clone();
    other.key.run_id = "other".into();
    let runs = RunSet::from_rows(vec![r, other], None).unwrap();
    assert!(matches!(
        table1(&runs),
        Err(crate::error::TableError::DuplicateCell { .. })
    ));
}

/// A (`condition`, `none`) row of run (model, δ) at (λ, k, seed) with only SR and energy set.
fn bare_row(
    model: ModelSpec,
    (energy_lambda, noise_k, seed): (f64, f64, u64),
    condition: Condition,
    success_rate: f64,
    energy: f64,
) -> MetricsRow {
    let delay = model.delay_steps();
    let mut r = headline(model, 0);
    r.key.run_id = format!(
        "{}-d{delay:?}-lam{energy_lambda}-k{noise_k}-s{seed}",
        model.name()
    );
    r.key.energy_lambda = energy_lambda;
    r.key.noise_k = noise_k;
    r.key.seed = seed;
    MetricsRow {
        condition,
        success_rate: Some(success_rate),
        energy: Some(energy),
        ..r
    }
}

/// The synthetic runs plus a (reach16, none) and a (hold2, none) row per run, whose SR is, at
/// setting i, 0.9 − 0.01 i for every δ > 0 and 0.5 − 0.01 i − 0.001 (j + 1) i for the other
/// columns j = 1, 2, 3 (d=0, Bi w/o CC, Monolithic): d>0 is above every other column at every
/// setting, by distinct amounts. The Bi w/o CC run of setting 5 has no reach16 row.
#[test]
fn ood_tables_use_their_condition_rows() {
    let (rows, expected) = synthetic();
    let id_only = table1(&RunSet::from_rows(rows.clone(), Some(&expected)).unwrap()).unwrap();
    let mut all = rows.clone();
    for r in rows.iter().filter(|r| r.condition == Condition::Id) {
        let i = (r.key.seed as usize)
            + 5 * ((r.key.noise_k == 0.1) as usize)
            + 10 * ((r.key.energy_lambda > 0.0) as usize);
        let fi = i as f64;
        let j = match r.key.model {
            ModelSpec::BilateralCc { delay_steps } if delay_steps > 0 => 0.0,
            ModelSpec::BilateralCc { .. } => 1.0,
            ModelSpec::Bilateral => 2.0,
            _ => 3.0,
        };
        let sr = if j == 0.0 {
            0.9 - 0.01 * fi
        } else {
            0.5 - 0.01 * fi - 0.001 * (j + 1.0) * fi - 0.0001 * j
        };
        for condition in OOD_CONDITIONS {
            if condition == Condition::Reach16 && r.key.model == ModelSpec::Bilateral && i == 5 {
                continue;
            }
            all.push(MetricsRow {
                condition,
                success_rate: Some(sr),
                ..r.clone()
            });
        }
    }
    let runs = RunSet::from_rows(all, Some(&expected)).unwrap();
    assert_eq!(
        table1(&runs).unwrap(),
        id_only,
        "table1 reads the id rows only"
    );
    let reach = table_ood(&runs, Condition::Reach16).unwrap();
    let hold = table_ood(&runs, Condition::Hold2).unwrap();
    assert_eq!((reach.name, hold.name), ("table_reach16", "table_hold2"));
    assert!(
        reach.title.starts_with("Table 1 at reach16: "),
        "{}",
        reach.title
    );
    assert_eq!(reach.columns, id_only.columns);
    assert_eq!(reach.comparisons, 3);
    for t in [&reach, &hold] {
        let sr = &t.cells[0];
        assert_eq!(
            sr.iter().map(|c| c.best).collect::<Vec<_>>(),
            [true, false, false, false]
        );
        assert!((sr[0].mean.unwrap() - (0.9 - 0.01 * 9.5)).abs() < 1e-12);
        // Every difference positive and distinct: the exact test, p = 2/2^n, ×3.
        let d0 = sr[1].test.as_ref().unwrap();
        assert_eq!(d0.n_paired, 20);
        assert_eq!(d0.p_adjusted, Some(3.0 * 2.0 / 2f64.powi(20)));
        let mono = sr[3].test.as_ref().unwrap();
        assert_eq!(mono.n_paired, 19, "Monolithic lacks setting 7");
        assert!(mono.significant);
        assert_eq!(
            star_columns(t, "success_rate"),
            ["Bi w/ CC, d=0", "Bi w/o CC", "Monolithic"]
        );
    }
    assert_eq!(reach.cells[0][2].test.as_ref().unwrap().n_paired, 19);
    assert_eq!(hold.cells[0][2].test.as_ref().unwrap().n_paired, 20);
    assert!(reach.notes.iter().any(|n| n
        == "runs without a (reach16, none) row (in no cell of this table): 1: bilateral-dNone-s5"));
    assert!(!hold.notes.iter().any(|n| n.starts_with("runs without a (")));
    assert!(matches!(
        table_ood(&runs, Condition::Hold4),
        Err(crate::error::TableError::NotOod("hold4"))
    ));
}

/// Monolithic runs at λ ∈ {0, 1e-3} × k ∈ {0.05, 0.1} × seeds 0–4 (pairs j = 0…9): energy at
/// λ = 1e-3 lower by (j + 1)·1e-3, SR differing by (−1)^j (j + 1)·1e-3; one Bi w/o CC run at
/// λ = 0 only. By hand: energy differences all negative and distinct → exact p = 2/2^10, ×6
/// (6 variants × 1 λ tested) = 0.01171875, significant, mean difference −5.5e-3; SR: positive
/// ranks 1, 3, 5, 7, 9 → R+ = 25, R− = 30, statistic 25, mean difference −5e-4. Pooled over the
/// variants: the same 10 pairs (the Bi w/o CC run has no partner), p = 2/2^10 ×1 (1 λ tested), and
/// at λ = 0 the mean of all 11 runs, (0.545 + 0.02)/11.
#[test]
fn lambda_table_by_hand() {
    let mut rows = Vec::new();
    for (j, (k, seed)) in [0.05, 0.1]
        .into_iter()
        .flat_map(|k| (0..5u64).map(move |s| (k, s)))
        .enumerate()
    {
        let fj = j as f64;
        let (sr, energy) = (0.5 + 0.01 * fj, 0.05 + 0.001 * fj);
        let mono = ModelSpec::Monolithic;
        rows.push(bare_row(mono, (0.0, k, seed), Condition::Id, sr, energy));
        let step = (fj + 1.0) * 1e-3;
        rows.push(bare_row(
            mono,
            (1e-3, k, seed),
            Condition::Id,
            sr + alt(j) * step,
            energy - step,
        ));
    }
    let bilateral = ModelSpec::Bilateral;
    rows.push(bare_row(
        bilateral,
        (0.0, 0.05, 0),
        Condition::Id,
        0.7,
        0.02,
    ));
    // A hold2 row must not enter the table.
    rows.push(bare_row(
        bilateral,
        (1e-3, 0.05, 0),
        Condition::Hold2,
        0.1,
        9.0,
    ));
    let t = table_lambda(&RunSet::from_rows(rows, None).unwrap()).unwrap();
    assert_eq!(t.lambdas, [0.0, 1e-3]);
    assert_eq!((t.comparisons, t.pooled_comparisons), (6, 1));
    assert_eq!(t.cells.len(), 2 * (6 + 1) * 2);
    let cell = |metric: &str, variant: &str, lambda: f64| {
        t.cells
            .iter()
            .find(|c| c.metric == metric && c.variant == variant && c.energy_lambda == lambda)
            .unwrap()
    };
    let energy = cell("energy", "Monolithic", 1e-3).test.as_ref().unwrap();
    assert_eq!(energy.n_paired, 10);
    assert_eq!(energy.p_value, Some(2.0 / 1024.0));
    assert_eq!(energy.p_adjusted, Some(0.011_718_75));
    assert!(energy.significant);
    assert!((energy.mean_difference.unwrap() + 5.5e-3).abs() < 1e-12);
    let sr = cell("success_rate", "Monolithic", 1e-3)
        .test
        .as_ref()
        .unwrap();
    assert_eq!(sr.statistic, Some(25.0));
    assert!(!sr.significant);
    assert!((sr.mean_difference.unwrap() + 5e-4).abs() < 1e-12);
    assert!(cell("energy", "Monolithic", 0.0).test.is_none());
    assert!((cell("energy", "Monolithic", 0.0).mean.unwrap() - 0.0545).abs() < 1e-12);
    // Bi w/o CC: one run at λ = 0, none at 1e-3: no pairs, one exclusion named.
    let bil = cell("energy", "Bi w/o CC", 1e-3);
    assert_eq!((bil.n, bil.mean), (0, None));
    let test = bil.test.as_ref().unwrap();
    assert_eq!(
        (test.n_paired, test.statistic, test.excluded.len()),
        (0, None, 1)
    );
    assert!(t.notes.iter().any(|n| n
        == "excluded from the test of `energy`, Bi w/o CC λ=0.001 vs λ=0: 1 (k, seed) pair(s) with a run at only one λ: k=0.05, seed=0"));
    assert_eq!(cell("energy", "Bi w/ CC, d=5", 0.0).n, 0);
    let pooled = cell("energy", POOLED, 1e-3).test.as_ref().unwrap();
    assert_eq!(
        (pooled.n_paired, pooled.excluded.len()),
        (10, 1),
        "the Monolithic pairs; the Bi w/o CC run is left out"
    );
    assert_eq!(pooled.p_value, Some(2.0 / 1024.0));
    assert_eq!(pooled.p_adjusted, Some(2.0 / 1024.0));
    assert!((pooled.mean_difference.unwrap() + 5.5e-3).abs() < 1e-12);
    let pooled_reference = cell("energy", POOLED, 0.0);
    assert_eq!(pooled_reference.n, 11);
    assert!((pooled_reference.mean.unwrap() - 0.565 / 11.0).abs() < 1e-12);
    assert!(pooled_reference.test.is_none());
    assert_eq!(cell("success_rate", POOLED, 1e-3).comparisons, 1);
    assert!(t.notes.iter().any(|n| n
        == "excluded from the test of `energy`, pooled λ=0.001 vs λ=0: 1 (variant, k, seed) pair(s) with a run at only one λ: Bi w/o CC k=0.05, seed=0"));
    // Markdown stars and Parquet round trip.
    let md = t.to_markdown();
    assert!(md.contains("| energy | Monolithic | 0.001 | 10 | "));
    assert!(md.contains("| energy | pooled | 0 | 11 | "));
    assert_eq!(
        md.matches("\\*").count(),
        3,
        "two starred rows (Monolithic, pooled) and the legend: {md}"
    );
    let dir = std::env::temp_dir().join(format!("analysis-lambda-{}", std::process::id()));
    let path = dir.join("table_lambda.parquet");
    write_parquet(&path, &t.to_rows()).unwrap();
    let back: Vec<LambdaCellRow> = read_parquet(&path).unwrap();
    assert_eq!(back, t.to_rows());
    assert!(back
        .iter()
        .all(|r| r.reference_lambda == 0.0
            && r.comparisons == if r.variant == POOLED { 1 } else { 6 }));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn lambda_table_with_one_lambda_tests_nothing() {
    let mono = ModelSpec::Monolithic;
    let rows = vec![bare_row(mono, (0.0, 0.1, 0), Condition::Id, 0.5, 0.01)];
    let t = table_lambda(&RunSet::from_rows(rows, None).unwrap()).unwrap();
    assert_eq!((t.comparisons, t.pooled_comparisons), (0, 0));
    assert!(t.cells.iter().all(|c| c.test.is_none()));
    assert_eq!(t.cells.len(), 2 * (6 + 1));
}
