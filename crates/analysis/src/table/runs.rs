//! The runs behind a table: one entry per run id, its intact (`none`) row per condition, its
//! matched setting.

use std::collections::BTreeMap;
use std::fmt;

use super::spec::{ColumnKind, MetricSpec, ALL_DELAYS, POSITIVE_DELAYS};
use crate::error::TableError;
use controllers::{Lesion, ModelSpec};
use experiment::RunStatus;

use crate::schema::{Condition, MetricsRow, RunKey};

/// A matched setting (λ, k, seed) (docs/protocol.md §6), ordered by λ, then k, then seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchedSetting {
    /// Energy cost weight λ.
    pub energy_lambda: f64,
    /// Motor-noise gain k.
    pub noise_k: f64,
    /// Seed.
    pub seed: u64,
}

impl Eq for MatchedSetting {}

impl Ord for MatchedSetting {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.energy_lambda
            .total_cmp(&other.energy_lambda)
            .then(self.noise_k.total_cmp(&other.noise_k))
            .then(self.seed.cmp(&other.seed))
    }
}

impl PartialOrd for MatchedSetting {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl fmt::Display for MatchedSetting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "λ={}, k={}, seed={}",
            self.energy_lambda, self.noise_k, self.seed
        )
    }
}

impl MatchedSetting {
    /// The matched setting of a run.
    pub fn of_run(key: &RunKey) -> Self {
        Self {
            energy_lambda: key.energy_lambda,
            noise_k: key.noise_k,
            seed: key.seed,
        }
    }
}

#[derive(Debug, Clone)]
struct RunEntry {
    key: RunKey,
    status: RunStatus,
    /// The run's rows with lesion `none`, by condition (index into [`Condition::ALL`]).
    intact: BTreeMap<usize, MetricsRow>,
}

impl RunEntry {
    /// The run's (`condition`, `none`) row, if it has one.
    fn intact(&self, condition: Condition) -> Option<&MetricsRow> {
        self.intact.get(&condition_index(condition))
    }
}

/// The position of `condition` in [`Condition::ALL`] (the order rows are kept in).
fn condition_index(condition: Condition) -> usize {
    Condition::ALL
        .iter()
        .position(|&c| c == condition)
        .expect("Condition::ALL lists every condition")
}

/// One cell of a column at one matched setting.
#[derive(Debug, Clone)]
pub(crate) struct Cell {
    /// Per metric: the run's value, or for d>0 the mean over the runs with a value.
    pub values: Vec<Option<f64>>,
    /// Runs in the cell.
    pub runs: usize,
    /// Diverged runs in the cell.
    pub diverged: usize,
    /// A d>0 cell with fewer than all of [`POSITIVE_DELAYS`].
    pub partial: bool,
    /// δ present in the cell (d>0 column only).
    pub delays: Vec<usize>,
}

/// The runs found in one or more `metrics.parquet` files, with the sweep's expectations.
#[derive(Debug, Clone)]
pub(crate) struct RunSet {
    runs: BTreeMap<String, RunEntry>,
    expected: Option<Vec<String>>,
}

impl RunSet {
    /// Groups rows by run. `expected` is the sweep's run ids, if known (runs it lists that have
    /// no rows are counted as missing).
    ///
    /// # Errors
    /// [`TableError::DuplicateRow`] for two rows of one (run, condition, lesion);
    /// [`TableError::InconsistentRun`] if a run's rows disagree on identity or status.
    pub fn from_rows(
        rows: Vec<MetricsRow>,
        expected: Option<&[String]>,
    ) -> Result<Self, TableError> {
        let mut runs: BTreeMap<String, RunEntry> = BTreeMap::new();
        let mut seen = std::collections::BTreeSet::new();
        for row in rows {
            let lesion_pos = Lesion::ALL.iter().position(|&l| l == row.lesion);
            if !seen.insert((row.key.run_id.clone(), row.condition, lesion_pos)) {
                return Err(TableError::DuplicateRow {
                    run_id: row.key.run_id,
                    condition: row.condition.as_str(),
                    lesion: row.lesion.as_str(),
                });
            }
            let entry = runs
                .entry(row.key.run_id.clone())
                .or_insert_with(|| RunEntry {
                    key: row.key.clone(),
                    status: row.status,
                    intact: BTreeMap::new(),
                });
            if entry.key != row.key {
                return Err(TableError::InconsistentRun {
                    run_id: row.key.run_id,
                    column: "run identity (model, delay_steps, energy_lambda, noise_k, seed)",
                });
            }
            if entry.status != row.status {
                return Err(TableError::InconsistentRun {
                    run_id: row.key.run_id,
                    column: "status",
                });
            }
            if row.lesion == Lesion::None {
                entry.intact.insert(condition_index(row.condition), row);
            }
        }
        Ok(Self {
            runs,
            expected: expected.map(|e| e.to_vec()),
        })
    }

    /// Run ids with status `diverged`, sorted.
    pub fn diverged(&self) -> Vec<&str> {
        self.with_status(RunStatus::Diverged)
    }

    fn with_status(&self, status: RunStatus) -> Vec<&str> {
        self.ids_where(|r| r.status == status)
    }

    /// The ids of the runs `keep` accepts, sorted.
    fn ids_where(&self, keep: impl Fn(&RunEntry) -> bool) -> Vec<&str> {
        self.runs
            .values()
            .filter(|r| keep(r))
            .map(|r| r.key.run_id.as_str())
            .collect()
    }

    /// The sweep's run ids without rows, sorted; `None` if no sweep was given.
    pub fn missing(&self) -> Option<Vec<&str>> {
        self.expected.as_ref().map(|e| {
            let mut m: Vec<&str> = e
                .iter()
                .filter(|id| !self.runs.contains_key(*id))
                .map(String::as_str)
                .collect();
            m.sort_unstable();
            m.dedup();
            m
        })
    }

    /// Header lines: run census by model, diverged, missing, runs no table uses, and (for a
    /// table of a condition other than `id`) the runs without a (`condition`, `none`) row.
    pub(crate) fn census_notes(&self, condition: Condition) -> Vec<String> {
        let count = |name: &str| {
            self.runs
                .values()
                .filter(|r| r.key.model.name() == name)
                .count()
        };
        let mut notes = vec![format!(
            "runs: {} (bilateral_cc {}, bilateral {}, monolithic {})",
            self.runs.len(),
            count("bilateral_cc"),
            count("bilateral"),
            count("monolithic")
        )];
        let listed = |what: &str, ids: &[&str]| {
            if ids.is_empty() {
                format!("{what}: 0")
            } else {
                format!("{what}: {}: {}", ids.len(), ids.join(", "))
            }
        };
        notes.push(listed(
            "diverged runs (evaluated with their best parameters, kept)",
            &self.diverged(),
        ));
        match (&self.expected, self.missing()) {
            (Some(e), Some(m)) => {
                notes.push(listed(
                    &format!("missing runs (of {} the sweep expects)", e.len()),
                    &m,
                ));
                let extra: Vec<&str> = self
                    .runs
                    .keys()
                    .filter(|id| !e.contains(id))
                    .map(String::as_str)
                    .collect();
                if !extra.is_empty() {
                    notes.push(listed("runs not in the sweep (still used)", &extra));
                }
            }
            _ => notes.push("missing runs: unknown (no sweep given)".to_string()),
        }
        let running = self.with_status(RunStatus::Running);
        if !running.is_empty() {
            notes.push(listed("runs still running (used as found)", &running));
        }
        let no_headline = self.ids_where(|r| r.intact(Condition::Id).is_none());
        if !no_headline.is_empty() {
            notes.push(listed(
                "runs without an (id, none) row (in no table)",
                &no_headline,
            ));
        }
        if condition != Condition::Id {
            let absent = self.ids_where(|r| r.intact(condition).is_none());
            if !absent.is_empty() {
                notes.push(listed(
                    &format!(
                        "runs without a ({}, none) row (in no cell of this table)",
                        condition.as_str()
                    ),
                    &absent,
                ));
            }
        }
        let odd = self.ids_where(|r| {
            matches!(r.key.model, ModelSpec::BilateralCc { delay_steps }
                if !ALL_DELAYS.contains(&delay_steps))
        });
        if !odd.is_empty() {
            notes.push(listed(
                "bilateral_cc runs with δ outside {0, 5, 10, 20} (in no table)",
                &odd,
            ));
        }
        notes
    }

    /// The energy-cost weights λ of the runs, ascending, each once.
    pub(crate) fn energy_lambdas(&self) -> Vec<f64> {
        let mut lambdas: Vec<f64> = self.runs.values().map(|r| r.key.energy_lambda).collect();
        lambdas.sort_by(f64::total_cmp);
        lambdas.dedup();
        lambdas
    }

    /// The cells of one column at one condition: per matched setting, the metrics of the
    /// (`condition`, `none`) row of its run(s).
    pub(crate) fn column_cells(
        &self,
        kind: ColumnKind,
        metrics: &[MetricSpec],
        condition: Condition,
    ) -> Result<BTreeMap<MatchedSetting, Cell>, TableError> {
        // Per setting: the (δ, row) of every member run.
        let mut members: BTreeMap<MatchedSetting, Vec<(usize, &MetricsRow)>> = BTreeMap::new();
        for entry in self.runs.values() {
            let Some(row) = entry.intact(condition) else {
                continue;
            };
            let k = &entry.key;
            let delay = k.model.delay_steps().unwrap_or(0);
            let belongs = match kind {
                ColumnKind::CcPositiveDelay => {
                    k.model.delay_steps().is_some() && POSITIVE_DELAYS.contains(&delay)
                }
                ColumnKind::CcDelay(d) => k.model == ModelSpec::BilateralCc { delay_steps: d },
                ColumnKind::Bilateral => k.model == ModelSpec::Bilateral,
                ColumnKind::Monolithic => k.model == ModelSpec::Monolithic,
            };
            if !belongs {
                continue;
            }
            let cell = members.entry(MatchedSetting::of_run(k)).or_default();
            if let Some((_, other)) = cell.iter().find(|(d, _)| *d == delay) {
                return Err(TableError::DuplicateCell {
                    column: kind.label(),
                    setting: MatchedSetting::of_run(k).to_string(),
                    first: other.key.run_id.clone(),
                    second: row.key.run_id.clone(),
                });
            }
            cell.push((delay, row));
        }
        Ok(members
            .into_iter()
            .map(|(setting, mut rows)| {
                rows.sort_by_key(|(d, _)| *d);
                let values = metrics
                    .iter()
                    .map(|m| {
                        let v: Vec<f64> = rows.iter().filter_map(|(_, r)| (m.get)(r)).collect();
                        crate::statistic::mean(&v)
                    })
                    .collect();
                let delays: Vec<usize> = rows.iter().map(|(d, _)| *d).collect();
                let cell = Cell {
                    values,
                    runs: rows.len(),
                    diverged: rows
                        .iter()
                        .filter(|(_, r)| r.status == RunStatus::Diverged)
                        .count(),
                    partial: kind == ColumnKind::CcPositiveDelay
                        && delays.len() < POSITIVE_DELAYS.len(),
                    delays,
                };
                (setting, cell)
            })
            .collect())
    }
}
