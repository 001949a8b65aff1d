//! The study's orderings and further claims ([`claims`]) and the rules that judge their parts:
//! a part tested by a table's paired test ([`tested_order`]) or judged by the means alone
//! ([`descriptive_greater`]).

use super::by_k::{at_k, by_k, AtK};
use super::inputs::{direction, higher_is_better, CellTable, ResultsTables};
use super::{ByKRow, Claim, MonolithicByK, Part, Verdict};
use crate::schema::Condition;
use crate::study::{Study, STUDY_COLUMNS};
use crate::table::ColumnKind;
use crate::text::number::{grid_set, grid_value, percent, points, significant};

const DPOS: ColumnKind = ColumnKind::CcPositiveDelay;
const D0: ColumnKind = ColumnKind::CcDelay(0);
const BILATERAL: ColumnKind = ColumnKind::Bilateral;
const MONOLITHIC: ColumnKind = ColumnKind::Monolithic;
/// The modular columns, in the study's order.
const MODULAR: [ColumnKind; 3] = [DPOS, D0, BILATERAL];

/// A number at 4 significant digits, `n/a` when undefined.
fn num(x: Option<f64>) -> String {
    x.map_or_else(|| "n/a".to_string(), |x| significant(x, 4))
}

/// A p-value at 3 significant digits, `n/a` when undefined.
fn pval(x: Option<f64>) -> String {
    x.map_or_else(|| "n/a".to_string(), |x| significant(x, 3))
}

/// A fraction in percent with two decimals.
fn pct(x: Option<f64>) -> String {
    percent(x, 2)
}

/// A metric's value as the page prints it: SR in percent, CI and DDI with the study's four
/// decimals, the rest at 4 significant digits.
pub(crate) fn metric_text(metric: &str, x: Option<f64>) -> String {
    match metric {
        "success_rate" => pct(x),
        "ci" | "ddi" => x.map_or_else(|| "n/a".to_string(), |x| format!("{x:.4}")),
        _ => num(x),
    }
}

/// A study number as the study prints it (`38`, `0.05`).
fn study_number(x: f64) -> String {
    significant(x, 6)
}

/// Part "mean(first) > mean(second)" (`greater`) or "<", judged with the table's paired test
/// between the two columns (one of them must be the table's reference).
fn tested_order(
    table: &CellTable,
    metric: &str,
    first: ColumnKind,
    second: ColumnKind,
    alpha: f64,
    greater: bool,
) -> Part {
    let (higher, lower) = (first.label(), second.label());
    let claim = format!(
        "{metric}: {higher} {} {lower}",
        if greater { '>' } else { '<' }
    );
    let (Some(a), Some(b)) = (table.row(metric, &higher), table.row(metric, &lower)) else {
        let absent = if table.row(metric, &higher).is_none() {
            &higher
        } else {
            &lower
        };
        return Part {
            claim,
            evidence: format!("no {absent} row in {}.parquet", table.name),
            verdict: Verdict::Inconclusive,
        };
    };
    let test = if a.p_adjusted.is_some() { a } else { b };
    let Some(p_adjusted) = test
        .p_adjusted
        .filter(|_| test.reference == higher || test.reference == lower)
    else {
        return Part {
            claim,
            evidence: format!("{} does not test {higher} against {lower}", table.name),
            verdict: Verdict::Inconclusive,
        };
    };
    let significant = p_adjusted < alpha;
    let evidence = format!(
        "{} vs {}; paired Wilcoxon over {} matched settings: W = {}, p = {}, p×{} = {} ({})",
        metric_text(metric, a.mean),
        metric_text(metric, b.mean),
        test.n_paired.unwrap_or(0),
        num(test.statistic),
        pval(test.p_value),
        test.comparisons,
        pval(Some(p_adjusted)),
        if significant {
            "significant"
        } else {
            "not significant"
        }
    );
    let (Some(ma), Some(mb)) = (a.mean, b.mean) else {
        return Part {
            claim,
            evidence,
            verdict: Verdict::Inconclusive,
        };
    };
    let in_order = if greater { ma > mb } else { ma < mb };
    if !in_order {
        return Part {
            claim,
            evidence: evidence + "; the means are in the other order",
            verdict: Verdict::NotReproduced,
        };
    }
    Part {
        claim,
        evidence,
        verdict: if significant {
            Verdict::Reproduced
        } else {
            Verdict::Inconclusive
        },
    }
}

/// Part "mean(higher) > mean(lower)" judged with the table's test.
fn tested_greater(
    table: &CellTable,
    metric: &str,
    higher: ColumnKind,
    lower: ColumnKind,
    alpha: f64,
) -> Part {
    tested_order(table, metric, higher, lower, alpha, true)
}

/// Part "`better` has the better mean than `other`" in the tables' direction.
fn tested_better(
    table: &CellTable,
    metric: &str,
    better: ColumnKind,
    other: ColumnKind,
    alpha: f64,
) -> Part {
    tested_order(
        table,
        metric,
        better,
        other,
        alpha,
        higher_is_better(metric),
    )
}

/// Part judged by the means alone: reproduced when `higher` > `lower`.
fn descriptive_greater(
    claim: String,
    higher: Option<f64>,
    lower: Option<f64>,
    evidence: String,
) -> Part {
    let verdict = match (higher, lower) {
        (Some(h), Some(l)) if h > l => Verdict::Reproduced,
        (Some(_), Some(_)) => Verdict::NotReproduced,
        _ => Verdict::Inconclusive,
    };
    Part {
        claim,
        evidence,
        verdict,
    }
}

fn sr_at(rows: &[AtK], k: f64) -> Option<f64> {
    at_k(rows, k).and_then(|r| r.success_rate)
}

/// The condition a study string names.
///
/// # Panics
/// For a name that is no condition (the study file's conditions are checked when it is read).
pub(crate) fn condition(name: &str) -> Condition {
    Condition::parse(name).unwrap_or_else(|| panic!("{name:?} is no evaluation condition"))
}

/// The rebound test at `condition`: SR at the rebound k above SR at every intermediate k;
/// `expect` false claims its absence.
fn rebound_part(mono: &[AtK], study: &Study, condition: &str, expect: bool) -> Part {
    let o = &study.orderings;
    let mids_k = &study.monolithic_noise.noise_k;
    let top = sr_at(mono, o.rebound_noise_k);
    let mids: Vec<Option<f64>> = mids_k.iter().map(|&k| sr_at(mono, k)).collect();
    let evidence = format!(
        "SR at k = {}: {}; {}",
        grid_value(o.rebound_noise_k),
        pct(top),
        mids_k
            .iter()
            .zip(&mids)
            .map(|(&k, &v)| format!("k = {}: {}", grid_value(k), pct(v)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let (word, relation) = if expect {
        ("persists", "> SR at every")
    } else {
        ("collapses", "≤ SR at some")
    };
    let claim = format!(
        "{condition}: the rebound {word} (SR at k = {} {relation} k ∈ {})",
        grid_value(o.rebound_noise_k),
        grid_set(mids_k)
    );
    let (Some(top), Some(mids)) = (top, mids.into_iter().collect::<Option<Vec<f64>>>()) else {
        return Part {
            claim,
            evidence: evidence + " (a noise level has no runs)",
            verdict: Verdict::Inconclusive,
        };
    };
    let rebound = mids.iter().all(|&v| top > v);
    Part {
        claim,
        evidence,
        verdict: if rebound == expect {
            Verdict::Reproduced
        } else {
            Verdict::NotReproduced
        },
    }
}

fn ordering_success(r: &ResultsTables, study: &Study) -> Claim {
    let table = r.table("table1");
    let mut parts = vec![tested_greater(
        table,
        "success_rate",
        DPOS,
        MONOLITHIC,
        study.alpha(),
    )];
    let mono = table
        .row("success_rate", &MONOLITHIC.label())
        .and_then(|r| r.mean);
    for kind in [D0, BILATERAL] {
        let hi = table
            .row("success_rate", &kind.label())
            .and_then(|r| r.mean);
        parts.push(descriptive_greater(
            format!("success_rate: {} > {}", kind.label(), MONOLITHIC.label()),
            hi,
            mono,
            format!(
                "{} vs {} (means; not tested in the tables)",
                pct(hi),
                pct(mono)
            ),
        ));
    }
    Claim {
        number: 0,
        title: "Modular controllers succeed more often than the monolithic one".to_string(),
        criterion: format!(
            "For each modular column (Bi w/ CC d>0, Bi w/ CC d=0, Bi w/o CC), its mean SR in \
             `table1.parquet` exceeds the Monolithic column's. For {dpos}, the pair table1 tests, \
             the two-sided paired Wilcoxon p after Bonferroni ×{m} must also be below {alpha}; the \
             other two pairs are not tested in the tables and are judged by their means.",
            dpos = DPOS.label(),
            m = table.comparisons(),
            alpha = num(Some(study.alpha())),
        ),
        parts,
        detail: None,
    }
}

fn ordering_fragile(r: &ResultsTables, study: &Study) -> Claim {
    let o = &study.orderings;
    let noise = &study.monolithic_noise;
    let mids = grid_set(&noise.noise_k);
    let range = format!(
        "{}–{}",
        study_number(noise.sr_min_percent),
        study_number(noise.sr_max_percent)
    );
    let mono = by_k(&r.metrics, MONOLITHIC, Condition::Id);
    let modular: Vec<(String, Vec<AtK>)> = MODULAR
        .iter()
        .map(|&c| (c.label(), by_k(&r.metrics, c, Condition::Id)))
        .collect();
    let base = sr_at(&mono, o.baseline_noise_k);
    let mut parts = Vec::new();
    for &k in &noise.noise_k {
        let sr = sr_at(&mono, k);
        parts.push(descriptive_greater(
            format!(
                "k = {}: Monolithic SR < its SR at k = {}",
                grid_value(k),
                grid_value(o.baseline_noise_k)
            ),
            base,
            sr,
            format!("{} vs {} (study: {range} %)", pct(sr), pct(base)),
        ));
        let others: Vec<(&str, Option<f64>)> = modular
            .iter()
            .map(|(label, rows)| (label.as_str(), sr_at(rows, k)))
            .collect();
        let lowest = others
            .iter()
            .map(|(_, v)| *v)
            .collect::<Option<Vec<f64>>>()
            .and_then(|v| v.into_iter().reduce(f64::min));
        parts.push(descriptive_greater(
            format!(
                "k = {}: Monolithic SR < every modular column's",
                grid_value(k)
            ),
            lowest,
            sr,
            format!(
                "{} vs {}",
                pct(sr),
                others
                    .iter()
                    .map(|(label, v)| format!("{label} {}", pct(*v)))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    parts.push(rebound_part(&mono, study, "id", true));
    let mean_mid = |get: fn(&AtK) -> Option<f64>| -> Option<f64> {
        let v: Option<Vec<f64>> = noise
            .noise_k
            .iter()
            .map(|&k| at_k(&mono, k).and_then(get))
            .collect();
        v.map(|v| v.iter().sum::<f64>() / v.len() as f64)
    };
    let top = |get: fn(&AtK) -> Option<f64>| at_k(&mono, o.rebound_noise_k).and_then(get);
    let delta = |get: fn(&AtK) -> Option<f64>| top(get).zip(mean_mid(get)).map(|(t, m)| t - m);
    let (d_hold, d_reach) = (delta(|a| a.p_hold), delta(|a| a.p_reach));
    let evidence = format!(
        "Δp_hold = {}, Δp_reach = {} (k = {} minus the mean over k ∈ {mids})",
        points(d_hold),
        points(d_reach),
        grid_value(o.rebound_noise_k)
    );
    let verdict = match (d_hold, d_reach) {
        (Some(h), Some(r)) if h > 0.0 && h > r => Verdict::Reproduced,
        (Some(_), Some(_)) => Verdict::NotReproduced,
        _ => Verdict::Inconclusive,
    };
    parts.push(Part {
        claim: "the rebound is hold-driven: Δp_hold > 0 and Δp_hold > Δp_reach".to_string(),
        evidence,
        verdict,
    });
    Claim {
        number: 0,
        title: "The monolithic controller is fragile at intermediate noise, and its high-noise \
                rebound is hold-driven"
            .to_string(),
        criterion: format!(
            "From the monolithic (id, none) rows, means over λ and seed per k: (a) at every k ∈ \
             {mids} its SR is below its SR at k = {base} and below every modular column's SR at \
             that k; (b) its SR at k = {top} exceeds its SR at every k ∈ {mids}; (c) from the mean \
             over k ∈ {mids} to k = {top}, p_hold rises, and by more than p_reach. Descriptive: \
             the tables hold no per-k test. The study reports the monolithic SR at these k at \
             {range} %.",
            base = grid_value(o.baseline_noise_k),
            top = grid_value(o.rebound_noise_k),
        ),
        parts,
        detail: Some(monolithic_by_k(r, study, &mono, &modular)),
    }
}

/// Claim 2's table: the monolithic per-k means at id and at the hold conditions, and the modular
/// columns' SR at id, at every k of the monolithic or a modular column.
fn monolithic_by_k(
    r: &ResultsTables,
    study: &Study,
    mono: &[AtK],
    modular: &[(String, Vec<AtK>)],
) -> MonolithicByK {
    let o = &study.orderings;
    let conditions = [
        &o.rebound_persists_condition,
        &o.rebound_collapses_condition,
    ];
    let holds: Vec<Vec<AtK>> = conditions
        .iter()
        .map(|c| by_k(&r.metrics, MONOLITHIC, condition(c)))
        .collect();
    let mut ks: Vec<f64> = mono
        .iter()
        .chain(modular.iter().flat_map(|(_, rows)| rows))
        .map(|a| a.noise_k)
        .collect();
    ks.sort_by(f64::total_cmp);
    ks.dedup();
    let rows = ks
        .into_iter()
        .map(|k| {
            let m = at_k(mono, k);
            ByKRow {
                noise_k: k,
                n: m.map(|m| m.n),
                success_rate: m.and_then(|m| m.success_rate),
                p_reach: m.and_then(|m| m.p_reach),
                p_hold: m.and_then(|m| m.p_hold),
                conditions: holds.iter().map(|h| sr_at(h, k)).collect(),
                modular: modular.iter().map(|(_, rows)| sr_at(rows, k)).collect(),
            }
        })
        .collect();
    MonolithicByK {
        conditions: conditions.iter().map(|c| c.to_string()).collect(),
        modular: modular.iter().map(|(l, _)| l.clone()).collect(),
        rows,
    }
}

fn ordering_rebound_conditions(r: &ResultsTables, study: &Study) -> Claim {
    let o = &study.orderings;
    let (persists, collapses) = (
        &o.rebound_persists_condition,
        &o.rebound_collapses_condition,
    );
    let parts = [(persists, true), (collapses, false)]
        .into_iter()
        .map(|(c, expect)| {
            rebound_part(
                &by_k(&r.metrics, MONOLITHIC, condition(c)),
                study,
                c,
                expect,
            )
        })
        .collect();
    Claim {
        number: 0,
        title: format!(
            "The monolithic rebound persists at {persists} and collapses at {collapses}"
        ),
        criterion: format!(
            "The rebound test of the previous ordering, SR at k = {} above the SR at every k ∈ {} \
             (monolithic, lesion none, means over λ and seed), holds at {persists} and fails at \
             {collapses}. Descriptive. The per-k SR at both conditions is in the previous \
             ordering's table.",
            grid_value(o.rebound_noise_k),
            grid_set(&study.monolithic_noise.noise_k)
        ),
        parts,
        detail: None,
    }
}

fn ordering_cci(r: &ResultsTables, study: &Study) -> Claim {
    let table = r.table("table1");
    let parts = STUDY_COLUMNS
        .into_iter()
        .filter(|&c| c != DPOS)
        .map(|c| tested_greater(table, "cci", c, DPOS, study.alpha()))
        .collect();
    Claim {
        number: 0,
        title: format!("{} has the lowest co-contraction (CCI)", DPOS.label()),
        criterion: format!(
            "Every other column's mean CCI in `table1.parquet` exceeds {dpos}'s, each with a \
             two-sided paired Wilcoxon p after Bonferroni ×{m} below {alpha} (table1 tests each \
             column against {dpos}).",
            dpos = DPOS.label(),
            m = table.comparisons(),
            alpha = num(Some(study.alpha())),
        ),
        parts,
        detail: None,
    }
}

fn ordering_ci_ddi(r: &ResultsTables, study: &Study) -> Claim {
    let table = r.table("table_ci_ddi");
    let parts = ["ci", "ddi"]
        .into_iter()
        .map(|m| tested_greater(table, m, D0, BILATERAL, study.alpha()))
        .collect();
    Claim {
        number: 0,
        title: "CI and DDI are larger with the channel at δ = 0".to_string(),
        criterion: format!(
            "In `table_ci_ddi.parquet`, {} has a larger mean CI and a larger mean DDI than {}, \
             each with a two-sided paired Wilcoxon p below {} (one comparison per metric).",
            D0.label(),
            BILATERAL.label(),
            num(Some(study.alpha()))
        ),
        parts,
        detail: None,
    }
}

/// One part per other study column: d>0 has the better mean `metric` in `table`.
fn d_positive_best(table: &CellTable, metric: &str, alpha: f64) -> Vec<Part> {
    STUDY_COLUMNS
        .into_iter()
        .filter(|&c| c != DPOS)
        .map(|c| tested_better(table, metric, DPOS, c, alpha))
        .collect()
}

fn claim_table1_row(r: &ResultsTables, study: &Study, metric: &str) -> Claim {
    let table = r.table("table1");
    Claim {
        number: 0,
        title: format!(
            "Table 1, {metric}: {} is best, with asterisks where significant",
            DPOS.label()
        ),
        criterion: format!(
            "In `table1.parquet`, {dpos} has the {dir} mean {metric} of the four columns (the \
             tables mark the highest success_rate and the lowest of every other metric as the \
             best), and each other column's two-sided paired Wilcoxon p against {dpos} after \
             Bonferroni ×{m} is below {alpha} (the study's asterisks, read as our test being \
             significant).",
            dpos = DPOS.label(),
            dir = direction(metric),
            m = table.comparisons(),
            alpha = num(Some(study.alpha())),
        ),
        parts: d_positive_best(table, metric, study.alpha()),
        detail: None,
    }
}

fn claim_d_positive_beats_d0(r: &ResultsTables, study: &Study) -> Claim {
    let table = r.table("table1");
    let parts = study
        .table1
        .metrics
        .iter()
        .map(|m| tested_better(table, m, DPOS, D0, study.alpha()))
        .collect();
    Claim {
        number: 0,
        title: format!(
            "Contribution 2: {} beats {} on every row of Table 1",
            DPOS.label(),
            D0.label()
        ),
        criterion: format!(
            "For each of the study's Table 1 rows ({rows}), {dpos}'s mean in `table1.parquet` is \
             better than {d0}'s (higher success_rate, lower otherwise), with table1's paired \
             Wilcoxon test of {d0} against {dpos} significant after Bonferroni ×{m}.",
            rows = study.table1.metrics.join(", "),
            dpos = DPOS.label(),
            d0 = D0.label(),
            m = table.comparisons(),
        ),
        parts,
        detail: None,
    }
}

fn claim_ood(r: &ResultsTables, study: &Study, condition: &str) -> Claim {
    let name = format!("table_{condition}");
    let table = r.table(&name);
    let metric = &study.ood.metric;
    Claim {
        number: 0,
        title: format!("Out of distribution, {condition}: {} is best", DPOS.label()),
        criterion: format!(
            "In `{name}.parquet` (Table 1's columns and tests on the ({condition}, none) rows), \
             {dpos} has the {dir} mean {metric}, each other column's paired Wilcoxon p against it \
             after Bonferroni ×{m} below {alpha}.",
            dpos = DPOS.label(),
            dir = direction(metric),
            m = table.comparisons(),
            alpha = num(Some(study.alpha())),
        ),
        parts: d_positive_best(table, metric, study.alpha()),
        detail: None,
    }
}

/// The five orderings, then one claim per Table 1 row, contribution 2 and one per OOD condition,
/// numbered from 1 in that order.
pub(crate) fn claims(r: &ResultsTables, study: &Study) -> Vec<Claim> {
    let mut items = vec![
        ordering_success(r, study),
        ordering_fragile(r, study),
        ordering_rebound_conditions(r, study),
        ordering_cci(r, study),
        ordering_ci_ddi(r, study),
    ];
    items.extend(
        study
            .table1
            .metrics
            .iter()
            .map(|m| claim_table1_row(r, study, m)),
    );
    items.push(claim_d_positive_beats_d0(r, study));
    items.extend(study.ood.conditions.iter().map(|c| claim_ood(r, study, c)));
    for (i, c) in items.iter_mut().enumerate() {
        c.number = i + 1;
    }
    items
}

/// [`tested_order`] at the study's significance level 0.05, for the tests.
#[cfg(test)]
pub(super) fn tested_for_tests(
    table: &CellTable,
    metric: &str,
    first: ColumnKind,
    second: ColumnKind,
    greater: bool,
) -> Part {
    tested_order(table, metric, first, second, 0.05, greater)
}

/// [`rebound_part`], for the tests.
#[cfg(test)]
pub(super) fn rebound_for_tests(
    mono: &[AtK],
    study: &Study,
    condition: &str,
    expect: bool,
) -> Part {
    rebound_part(mono, study, condition, expect)
}

/// The hold-driven part of claim 2 (its last), for the tests.
#[cfg(test)]
pub(super) fn fragile_for_tests(r: &ResultsTables, study: &Study) -> Part {
    ordering_fragile(r, study)
        .parts
        .pop()
        .expect("claim 2 has parts")
}

/// [`claims`], for the tests.
#[cfg(test)]
pub(super) fn claims_for_tests(r: &ResultsTables, study: &Study) -> Vec<Claim> {
    claims(r, study)
}
