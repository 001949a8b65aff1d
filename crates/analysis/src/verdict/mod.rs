//! The study's orderings and claims judged on one results set (docs/reproduction.md's verdicts),
//! and `verdicts.parquet`, one row per claim, beside the tables they were judged from.
//!
//! Each claim is split into parts. A part with a test in the committed tables is *reproduced*
//! when the means are in the study's order and the test is significant (Bonferroni-adjusted
//! p < the study file's significance level), *not reproduced* when the means are in the other
//! order, *inconclusive* when they are in order but the test is not significant. A part without a
//! test is judged by the means alone. Missing data make a part inconclusive. A claim is
//! reproduced when all its parts are, not reproduced when any part is not, inconclusive otherwise.
//!
//! The claims, numbered in this order ([`claims`]):
//! 1. modular > monolithic in success (table1; the d>0 pair tested, the others by their means);
//! 2. the monolithic controller fragile at the intermediate noise scales, its high-noise rebound
//!    hold-driven (per-k means of the monolithic (id, none) rows; descriptive);
//! 3. the rebound persists at one hold condition and collapses at another (descriptive);
//! 4. the lowest CCI for Bi w/ CC, d>0 (table1, each other column tested against it);
//! 5. CI and DDI larger with the channel at δ = 0 (table_ci_ddi);
//! 6. to 12. one per row of the study's Table 1: d>0 best, each other column's test
//!    significant;
//! 13. contribution 2: d>0 better than d=0 on every one of those rows;
//! 14. and 15. one per out-of-distribution condition: d>0 best there.
//!
//! - `inputs.rs`: the results directory read and checked;
//! - `by_k.rs`: per matched setting and per noise scale means of a study column;
//! - `claims.rs`: the claims and the rules that judge their parts.

mod by_k;
mod claims;
mod inputs;
#[cfg(test)]
mod tests;

use std::path::Path;

pub(crate) use by_k::{at_k, belongs, by_k, mean_of};
pub(crate) use claims::claims;
pub(crate) use inputs::{ResultsTables, TABLE_FILES};

use crate::report::ReportError;
use crate::schema::{parquet_row, write_parquet};
use crate::study::Study;

/// A part's or a claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// In the study's order, and significant where tested.
    Reproduced,
    /// In order but not significant, or data missing.
    Inconclusive,
    /// In the other order.
    NotReproduced,
}

impl Verdict {
    /// The verdict in words.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::Inconclusive => "inconclusive",
            Verdict::NotReproduced => "not reproduced",
        }
    }

    /// Reproduced when every verdict is, not reproduced when any is not, else inconclusive
    /// (inconclusive without any).
    pub fn combine(verdicts: impl IntoIterator<Item = Verdict>) -> Verdict {
        let v: Vec<Verdict> = verdicts.into_iter().collect();
        if v.is_empty() {
            Verdict::Inconclusive
        } else if v.contains(&Verdict::NotReproduced) {
            Verdict::NotReproduced
        } else if v.iter().all(|&x| x == Verdict::Reproduced) {
            Verdict::Reproduced
        } else {
            Verdict::Inconclusive
        }
    }
}

/// One judged part of a claim: what it says, the evidence (the numbers it was judged on, in the
/// one number format), its verdict.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Part {
    pub claim: String,
    pub evidence: String,
    pub verdict: Verdict,
}

/// One ordering or claim of the study with its judged parts.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Claim {
    /// Its number, from 1.
    pub number: usize,
    pub title: String,
    /// What the parts test, in words.
    pub criterion: String,
    pub parts: Vec<Part>,
    /// The per-k means a descriptive claim was judged on, when it has them.
    pub detail: Option<MonolithicByK>,
}

/// The monolithic column's per-k means at id and at the two hold conditions, beside the modular
/// columns' SR at id (claim 2's evidence).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MonolithicByK {
    /// The hold conditions' names.
    pub conditions: Vec<String>,
    /// The modular columns' labels.
    pub modular: Vec<String>,
    pub rows: Vec<ByKRow>,
}

/// One k of [`MonolithicByK`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ByKRow {
    pub noise_k: f64,
    /// Monolithic matched settings at this k (none: no monolithic run).
    pub n: Option<usize>,
    pub success_rate: Option<f64>,
    pub p_reach: Option<f64>,
    pub p_hold: Option<f64>,
    /// Monolithic SR at each of the conditions.
    pub conditions: Vec<Option<f64>>,
    /// Each modular column's SR at id.
    pub modular: Vec<Option<f64>>,
}

impl Claim {
    /// The claim's verdict from its parts.
    pub fn verdict(&self) -> Verdict {
        Verdict::combine(self.parts.iter().map(|p| p.verdict))
    }

    /// How many parts have `verdict`.
    pub fn count(&self, verdict: Verdict) -> usize {
        self.parts.iter().filter(|p| p.verdict == verdict).count()
    }

    /// "2 reproduced, 1 inconclusive": the parts' counts in a fixed order.
    pub fn part_counts(&self) -> String {
        [
            Verdict::Reproduced,
            Verdict::Inconclusive,
            Verdict::NotReproduced,
        ]
        .into_iter()
        .filter(|&v| self.count(v) > 0)
        .map(|v| format!("{} {}", self.count(v), v.as_str()))
        .collect::<Vec<_>>()
        .join(", ")
    }
}

parquet_row! {
    /// One claim judged on one results set, as stored in `verdicts.parquet`.
    #[derive(Debug, Clone, PartialEq)]
    pub struct VerdictRow in "verdicts.parquet" {
        /// The results set judged (its directory, from the repository's root).
        results: String,
        /// The claim's number (docs/reproduction.md).
        number: i64,
        /// The claim.
        title: String,
        /// `reproduced`, `inconclusive` or `not reproduced`.
        verdict: String,
        /// Its parts' counts ("2 reproduced, 1 inconclusive").
        parts: String,
        /// Parts reproduced.
        reproduced: i64,
        /// Parts inconclusive.
        inconclusive: i64,
        /// Parts not reproduced.
        not_reproduced: i64,
    }
}

/// The rows of `claims` judged on the results set `results`, in claim order.
pub(crate) fn verdict_rows(results: &str, claims: &[Claim]) -> Vec<VerdictRow> {
    claims
        .iter()
        .map(|c| VerdictRow {
            results: results.to_string(),
            number: c.number as i64,
            title: c.title.clone(),
            verdict: c.verdict().as_str().to_string(),
            parts: c.part_counts(),
            reproduced: c.count(Verdict::Reproduced) as i64,
            inconclusive: c.count(Verdict::Inconclusive) as i64,
            not_reproduced: c.count(Verdict::NotReproduced) as i64,
        })
        .collect()
}

/// Judges every claim on the results directory `dir` and writes `dir/verdicts.parquet`; `label`
/// names the results set in the file (its path from the repository's root). Returns the rows.
///
/// # Errors
/// As [`ResultsTables::load`]; the write.
pub fn write_verdicts(
    dir: &Path,
    label: &str,
    study: &Study,
) -> Result<Vec<VerdictRow>, ReportError> {
    let results = ResultsTables::load(dir, study.alpha())?;
    let rows = verdict_rows(label, &claims(&results, study));
    write_parquet(&dir.join("verdicts.parquet"), &rows)?;
    Ok(rows)
}

/// One claim's verdict on two results sets, joined by claim number (e.g. the single evaluation
/// draw and the mean over 1 + E draws; a part of a grid and the whole grid).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VerdictChange {
    /// The claim's number.
    pub number: i64,
    /// The claim.
    pub title: String,
    /// Its verdict on the first set.
    pub first: String,
    /// Its parts' counts on the first set.
    pub first_parts: String,
    /// Its verdict on the second set.
    pub second: String,
    /// Its parts' counts on the second set.
    pub second_parts: String,
}

impl VerdictChange {
    /// Whether the two verdicts differ.
    pub fn changed(&self) -> bool {
        self.first != self.second
    }
}

/// The verdicts of `first` and `second` side by side, in claim order.
///
/// # Errors
/// A description of the first claim the two sets do not share (by number and title).
pub fn compare_verdicts(
    first: &[VerdictRow],
    second: &[VerdictRow],
) -> Result<Vec<VerdictChange>, String> {
    if first.len() != second.len() {
        return Err(format!("{} claims against {}", first.len(), second.len()));
    }
    let mut out: Vec<VerdictChange> = first
        .iter()
        .map(|a| {
            let b = second
                .iter()
                .find(|b| b.number == a.number && b.title == a.title)
                .ok_or_else(|| format!("claim ({}) {:?} is in one set only", a.number, a.title))?;
            Ok(VerdictChange {
                number: a.number,
                title: a.title.clone(),
                first: a.verdict.clone(),
                first_parts: a.parts.clone(),
                second: b.verdict.clone(),
                second_parts: b.parts.clone(),
            })
        })
        .collect::<Result<_, String>>()?;
    out.sort_by_key(|c| c.number);
    Ok(out)
}
