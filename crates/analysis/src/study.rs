//! The study's numbers, `docs/study_numbers.toml`, read and checked once: the only hand-typed
//! numbers of the generated pages. Every page and every verdict takes them from a [`Study`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use controllers::ModelSpec;
use serde::Deserialize;

use crate::report::ReportError;
use crate::table::{ColumnKind, OOD_CONDITIONS, POSITIVE_DELAYS};

/// The study's four columns in its order (docs/protocol.md §6).
pub(crate) const STUDY_COLUMNS: [ColumnKind; 4] = [
    ColumnKind::CcPositiveDelay,
    ColumnKind::CcDelay(0),
    ColumnKind::Bilateral,
    ColumnKind::Monolithic,
];

/// Fraction to percent (the study's unit for SR).
const PERCENT: f64 = 100.0;

/// A mean and a standard deviation as the study prints them.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct MeanSd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub sd: f64,
}

/// `[source]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Source {
    /// The study's title.
    pub study: String,
    /// The study's full citation (authors, title, venue, affiliations), as the pages cite it.
    pub citation: String,
    /// Where in docs/protocol.md its numbers are quoted.
    #[serde(rename = "where")]
    pub quoted_in: String,
    /// What it trained on.
    pub hardware: String,
}

/// `[design]`: the study's sweep.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Design {
    /// Runs in all.
    pub runs: usize,
    /// Seeds per setting.
    pub seeds: usize,
    /// (λ, k, seed) settings per column.
    pub matched_settings_per_column: usize,
    /// Its λ grid.
    pub energy_lambda: Vec<f64>,
    /// Its k grid.
    pub noise_k: Vec<f64>,
    /// Its channel delays (steps of 10 ms).
    pub delay_steps: Vec<usize>,
}

#[derive(Deserialize)]
struct SuccessRateEntry {
    column: String,
    mean_percent: f64,
    sd_percent: f64,
}

#[derive(Deserialize)]
struct LateralizationEntry {
    metric: String,
    with_cc_mean: f64,
    with_cc_sd: f64,
    without_cc_mean: f64,
    without_cc_sd: f64,
}

/// `[monolithic_intermediate_noise]`: the monolithic SR's range at the intermediate noise scales.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct MonolithicNoise {
    /// The intermediate noise scales k.
    pub noise_k: Vec<f64>,
    /// Lowest SR there (percent).
    pub sr_min_percent: f64,
    /// Highest SR there (percent).
    pub sr_max_percent: f64,
}

/// `[protocol]`: this project's values the pages refer to.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Protocol {
    /// The default update cap.
    pub max_updates: u64,
    /// Bonferroni-adjusted p below this is significant.
    pub significance_level: f64,
}

/// `[orderings]`: the noise scales and conditions of the orderings about the monolithic model.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Orderings {
    /// The noise-free baseline k.
    pub baseline_noise_k: f64,
    /// The high-noise k of the rebound.
    pub rebound_noise_k: f64,
    /// The condition where the rebound persists.
    pub rebound_persists_condition: String,
    /// The condition where it collapses.
    pub rebound_collapses_condition: String,
}

/// One column's value in a row of the study's Table 1.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ColumnValue {
    /// The study column's label.
    pub column: String,
    /// Mean over the column's matched settings.
    pub mean: f64,
    /// Standard deviation over them.
    pub sd: f64,
}

/// `[table1]`: the study's Table 1 rows and its energy row.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Table1 {
    /// The metric rows, in the study's order.
    pub metrics: Vec<String>,
    /// Its energy row, one entry per study column (Σ over the 12 muscles of u², per step).
    pub energy: Vec<ColumnValue>,
}

/// `[ood]`: where the study reports d>0 best out of distribution.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Ood {
    /// The conditions.
    pub conditions: Vec<String>,
    /// The metric compared there.
    pub metric: String,
}

#[derive(Deserialize)]
struct StudyFile {
    source: Source,
    design: Design,
    success_rate: Vec<SuccessRateEntry>,
    monolithic_intermediate_noise: MonolithicNoise,
    lateralization: Vec<LateralizationEntry>,
    protocol: Protocol,
    orderings: Orderings,
    table1: Table1,
    ood: Ood,
}

/// `docs/study_numbers.toml`, checked: every study column has an SR, CI and DDI have their
/// values, every OOD condition has a table.
#[derive(Debug, Clone, PartialEq)]
pub struct Study {
    /// `[source]`.
    pub source: Source,
    /// `[design]`.
    pub design: Design,
    /// SR per study column label, in percent.
    pub success_rate: BTreeMap<String, MeanSd>,
    /// `[monolithic_intermediate_noise]`.
    pub monolithic_noise: MonolithicNoise,
    /// CI and DDI: (with the channel at δ = 0, without the channel).
    pub lateralization: BTreeMap<String, (MeanSd, MeanSd)>,
    /// `[protocol]`.
    pub protocol: Protocol,
    /// `[orderings]`.
    pub orderings: Orderings,
    /// `[table1]`.
    pub table1: Table1,
    /// `[ood]`.
    pub ood: Ood,
    /// The file it was read from.
    pub path: PathBuf,
    /// The file's bytes (for its fingerprint).
    pub bytes: Vec<u8>,
}

impl Study {
    /// Parses and checks the study file's text (`path` names it in errors).
    ///
    /// # Errors
    /// [`ReportError::Study`] for invalid TOML, a missing key, an unknown column label, a study
    /// column without an SR, no CI or DDI, or an OOD condition without a table.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ReportError> {
        let err = |detail: String| ReportError::Study {
            path: path.to_path_buf(),
            detail,
        };
        let file: StudyFile = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        let labels: Vec<String> = STUDY_COLUMNS.iter().map(|c| c.label()).collect();
        let mut success_rate = BTreeMap::new();
        for e in file.success_rate {
            if !labels.contains(&e.column) {
                return Err(err(format!(
                    "unknown column {:?}; known {labels:?}",
                    e.column
                )));
            }
            success_rate.insert(
                e.column,
                MeanSd {
                    mean: e.mean_percent,
                    sd: e.sd_percent,
                },
            );
        }
        if let Some(missing) = labels.iter().find(|l| !success_rate.contains_key(*l)) {
            return Err(err(format!("no success_rate for {missing:?}")));
        }
        let lateralization: BTreeMap<String, (MeanSd, MeanSd)> = file
            .lateralization
            .into_iter()
            .map(|e| {
                (
                    e.metric,
                    (
                        MeanSd {
                            mean: e.with_cc_mean,
                            sd: e.with_cc_sd,
                        },
                        MeanSd {
                            mean: e.without_cc_mean,
                            sd: e.without_cc_sd,
                        },
                    ),
                )
            })
            .collect();
        for metric in ["ci", "ddi"] {
            if !lateralization.contains_key(metric) {
                return Err(err(format!("no lateralization entry for {metric}")));
            }
        }
        for e in &file.table1.energy {
            if !labels.contains(&e.column) {
                return Err(err(format!(
                    "[[table1.energy]]: unknown column {:?}; known {labels:?}",
                    e.column
                )));
            }
            if !(e.mean.is_finite() && e.sd.is_finite() && e.mean >= 0.0 && e.sd >= 0.0) {
                return Err(err(format!(
                    "[[table1.energy]] {:?}: mean and sd must be finite and non-negative",
                    e.column
                )));
            }
        }
        if let Some(missing) = labels
            .iter()
            .find(|l| !file.table1.energy.iter().any(|e| &e.column == *l))
        {
            return Err(err(format!("no [[table1.energy]] for {missing:?}")));
        }
        for c in &file.ood.conditions {
            if !OOD_CONDITIONS.iter().any(|o| o.as_str() == c) {
                return Err(err(format!("[ood] condition {c:?} has no table")));
            }
        }
        Ok(Self {
            source: file.source,
            design: file.design,
            success_rate,
            monolithic_noise: file.monolithic_intermediate_noise,
            lateralization,
            protocol: file.protocol,
            orderings: file.orderings,
            table1: file.table1,
            ood: file.ood,
            path: path.to_path_buf(),
            bytes: text.as_bytes().to_vec(),
        })
    }

    /// Reads, parses and checks the study file.
    ///
    /// # Errors
    /// [`ReportError::Io`], or as [`Study::parse`].
    pub fn load(path: &Path) -> Result<Self, ReportError> {
        let text = std::fs::read_to_string(path).map_err(|source| ReportError::Io {
            op: "read",
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// The significance level on the adjusted p.
    pub fn alpha(&self) -> f64 {
        self.protocol.significance_level
    }

    /// The study's Table 1 energy range: the lowest and the highest column mean.
    pub fn energy_range(&self) -> (f64, f64) {
        let means = self.table1.energy.iter().map(|e| e.mean);
        (
            means.clone().fold(f64::INFINITY, f64::min),
            means.fold(f64::NEG_INFINITY, f64::max),
        )
    }

    /// The study's Table 1 energy (mean ± SD) of a study column, by label.
    pub fn energy_of(&self, column: &str) -> Option<MeanSd> {
        self.table1
            .energy
            .iter()
            .find(|e| e.column == column)
            .map(|e| MeanSd {
                mean: e.mean,
                sd: e.sd,
            })
    }

    /// The study column whose SR stands beside a variant's and its SR as fractions (mean, sd):
    /// `Bi w/ CC, d>0` (the study's mean over δ ∈ {5, 10, 20}) for a channel model with δ > 0
    /// among those, the column of the same label otherwise.
    pub fn success_rate_for(&self, model: ModelSpec) -> Option<(String, (f64, f64))> {
        let column = match model {
            ModelSpec::BilateralCc { delay_steps } if POSITIVE_DELAYS.contains(&delay_steps) => {
                ColumnKind::CcPositiveDelay.label()
            }
            other => crate::sensitivity::variant_label(other),
        };
        self.success_rate
            .get(&column)
            .map(|v| (column.clone(), (v.mean / PERCENT, v.sd / PERCENT)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn committed() -> (String, PathBuf) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/study_numbers.toml");
        (std::fs::read_to_string(&path).unwrap(), path)
    }

    #[test]
    fn the_energy_row_gives_each_column_and_the_range_of_the_means() {
        let (text, path) = committed();
        let study = Study::parse(&text, &path).unwrap();
        assert_eq!(study.energy_range(), (1.09, 1.77));
        assert_eq!(
            study.energy_of("Monolithic"),
            Some(MeanSd {
                mean: 1.77,
                sd: 1.91
            })
        );
        assert_eq!(study.energy_of("Bi w/ CC, d>0").map(|m| m.sd), Some(1.70));
        assert_eq!(study.energy_of("no such column"), None);
    }

    #[test]
    fn an_energy_row_without_a_column_or_with_an_unknown_one_is_refused() {
        let (text, path) = committed();
        let negative = text.replacen(
            "column = \"Bi w/o CC\"\nmean = 1.19",
            "column = \"Bi w/o CC\"\nmean = -1.19",
            1,
        );
        assert!(matches!(
            Study::parse(&negative, &path),
            Err(ReportError::Study { .. })
        ));
        let entry = "[[table1.energy]]\ncolumn = \"Monolithic\"\nmean = 1.77\nsd = 1.91\n";
        assert!(text.contains(entry));
        let err = Study::parse(&text.replacen(entry, "", 1), &path)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("no [[table1.energy]] for \"Monolithic\""),
            "{err}"
        );
        let unknown = text.replacen(
            "column = \"Monolithic\"\nmean = 1.77",
            "column = \"Mono\"\nmean = 1.77",
            1,
        );
        let err = Study::parse(&unknown, &path).unwrap_err().to_string();
        assert!(err.contains("Mono"), "{err}");
    }
}
