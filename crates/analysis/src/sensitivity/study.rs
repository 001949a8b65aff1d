//! The study's values the sensitivity report sets beside ours, read from
//! `docs/study_numbers.toml` (the one place the study's numbers are typed).

use std::collections::BTreeMap;
use std::path::Path;

use controllers::ModelSpec;

use super::error::SensitivityError;
use crate::table::POSITIVE_DELAYS;

/// The study's numbers this report uses.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StudyValues {
    /// SR per study column label (`[[success_rate]]`): (mean, sd) as fractions (the file's
    /// percent / 100).
    pub success_rate: BTreeMap<String, (f64, f64)>,
    /// The lowest and highest energy of the study's Table 1 (`[table1] energy_min`,
    /// `energy_max`), in the §5 energetic cost's unit.
    pub energy_range: Option<(f64, f64)>,
}

fn text_err(path: &Path, detail: impl Into<String>) -> SensitivityError {
    SensitivityError::Text {
        path: path.to_path_buf(),
        detail: detail.into(),
    }
}

impl StudyValues {
    /// Parses the study file's text (`path` names it in errors).
    ///
    /// # Errors
    /// [`SensitivityError::Text`] for invalid TOML or a `[[success_rate]]` entry without a string
    /// `column` and numeric `mean_percent`, `sd_percent`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SensitivityError> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| text_err(path, e.to_string()))?;
        let number = |v: Option<&toml::Value>| {
            v.and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
        };
        let mut success_rate = BTreeMap::new();
        if let Some(entries) = table.get("success_rate").and_then(|v| v.as_array()) {
            for (i, e) in entries.iter().enumerate() {
                let column = e.get("column").and_then(|v| v.as_str());
                let (m, s) = (number(e.get("mean_percent")), number(e.get("sd_percent")));
                match (column, m, s) {
                    (Some(c), Some(m), Some(s)) => {
                        success_rate.insert(c.to_string(), (m / 100.0, s / 100.0));
                    }
                    _ => {
                        return Err(text_err(
                            path,
                            format!(
                            "[[success_rate]] entry {i} lacks column, mean_percent or sd_percent"
                        ),
                        ))
                    }
                }
            }
        }
        let t1 = table.get("table1");
        let energy_range = match (
            number(t1.and_then(|t| t.get("energy_min"))),
            number(t1.and_then(|t| t.get("energy_max"))),
        ) {
            (Some(lo), Some(hi)) => Some((lo, hi)),
            _ => None,
        };
        Ok(Self {
            success_rate,
            energy_range,
        })
    }

    /// Reads and parses the study file.
    ///
    /// # Errors
    /// [`SensitivityError::Io`], or as [`StudyValues::parse`].
    pub fn load(path: &Path) -> Result<Self, SensitivityError> {
        let text = std::fs::read_to_string(path).map_err(|source| SensitivityError::Io {
            op: "read",
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// The study column whose SR stands beside a variant's, and its (mean, sd): `Bi w/ CC, d>0`
    /// (the study's mean over δ ∈ {5, 10, 20}) for a channel model with δ > 0 among those, the
    /// column of the same label otherwise.
    pub fn success_rate_for(&self, model: ModelSpec) -> Option<(String, (f64, f64))> {
        let column = match model {
            ModelSpec::BilateralCc { delay_steps } if POSITIVE_DELAYS.contains(&delay_steps) => {
                crate::table::ColumnKind::CcPositiveDelay.label()
            }
            other => super::variant_label(other),
        };
        self.success_rate.get(&column).map(|v| (column.clone(), *v))
    }
}
