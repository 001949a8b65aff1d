//! Sweep files: a grid of run configs, expanded into a fixed, numbered list of runs.
//!
//! ```toml
//! base = "../bilateral_cc.toml"   # optional, relative to this file; default: the protocol's defaults
//!
//! [set]                           # optional: keys fixed for every run
//! max_updates = 2000
//!
//! [grid]                          # every combination of these values
//! energy_lambda = [0.0, 1e-3]
//! noise_k = [0.0, 0.1]
//! seed = [0, 1]
//!
//! [[variant]]                     # the model variants, each a small table of keys
//! model = "monolithic"
//! [[variant]]
//! model = "bilateral_cc"
//! delay_steps = 5
//! ```
//!
//! Runs are numbered 0.. in this order: variants in file order (outermost), then the grid's keys in
//! alphabetical order, the last key varying fastest. A run's config is, in increasing precedence, the
//! protocol defaults (or `base`), `[set]`, the variant, the grid point. A variant that names `model`
//! but not `delay_steps` does not inherit a delay from `base`/`[set]` (a delay only fits the channel
//! model). Two runs that resolve to the same config are an error, so a sweep never silently holds
//! fewer runs than its grid promises.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use toml::{Table, Value};

use crate::config::{load_table, parse_table, read_config_text, RunConfig};
use crate::error::ConfigError;

/// One run of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRun {
    /// Position in the sweep, 0-based (as `SLURM_ARRAY_TASK_ID`).
    pub index: usize,
    /// The run's id ([`RunConfig::run_id`]).
    pub run_id: String,
    /// The resolved, checked config.
    pub config: RunConfig,
    /// The variant's and the grid point's keys, `key=value` with TOML values, in application order.
    pub overrides: Vec<(String, String)>,
}

/// A parsed sweep file.
#[derive(Clone, Debug)]
pub struct SweepSpec {
    origin: String,
    base: Table,
    set: Table,
    grid: BTreeMap<String, Vec<Value>>,
    variants: Vec<Table>,
}

const SWEEP_KEYS: &str = "base, set, grid, variant";

impl SweepSpec {
    /// Reads and checks a sweep file (and its `base` config, relative to the file's folder).
    ///
    /// # Errors
    /// [`ConfigError`] naming the file and key: unreadable files, non-TOML, unknown top-level keys,
    /// empty grid axes, invalid run configs, duplicate runs.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = read_config_text(path)?;
        let folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::from_toml_str(&text, &path.display().to_string(), &folder)
    }

    /// Parses sweep text; `folder` resolves a relative `base`.
    ///
    /// # Errors
    /// As [`SweepSpec::load`].
    pub fn from_toml_str(text: &str, origin: &str, folder: &Path) -> Result<Self, ConfigError> {
        let table = parse_table(text, origin)?;
        let mut spec = SweepSpec {
            origin: origin.to_string(),
            base: Table::new(),
            set: Table::new(),
            grid: BTreeMap::new(),
            variants: Vec::new(),
        };
        for (key, value) in table {
            match (key.as_str(), value) {
                ("base", Value::String(base)) => {
                    let base_path: PathBuf = folder.join(base);
                    spec.base = load_table(&base_path)?;
                }
                ("set", Value::Table(set)) => spec.set = set,
                ("grid", Value::Table(grid)) => {
                    for (axis, values) in grid {
                        let Value::Array(values) = values else {
                            return Err(ConfigError::WrongType {
                                key: format!("grid.{axis}"),
                                expected: "an array of values",
                                found: "a single value".to_string(),
                            });
                        };
                        if values.is_empty() {
                            return Err(ConfigError::OutOfRange {
                                key: format!("grid.{axis}"),
                                value: "[]".to_string(),
                                allowed: "a non-empty array".to_string(),
                            });
                        }
                        spec.grid.insert(axis, values);
                    }
                }
                ("variant", Value::Array(variants)) => {
                    for variant in variants {
                        let Value::Table(variant) = variant else {
                            return Err(ConfigError::WrongType {
                                key: "variant".to_string(),
                                expected: "an array of tables ([[variant]])",
                                found: "another value".to_string(),
                            });
                        };
                        spec.variants.push(variant);
                    }
                }
                (known @ ("base" | "set" | "grid" | "variant"), _) => {
                    return Err(ConfigError::WrongType {
                        key: known.to_string(),
                        expected: match known {
                            "base" => "a path string",
                            "variant" => "an array of tables ([[variant]])",
                            _ => "a table",
                        },
                        found: "another value".to_string(),
                    })
                }
                (unknown, _) => {
                    return Err(ConfigError::UnknownKey {
                        key: unknown.to_string(),
                        origin: origin.to_string(),
                        allowed: SWEEP_KEYS.to_string(),
                    })
                }
            }
        }
        if spec.variants.is_empty() {
            spec.variants.push(Table::new());
        }
        spec.runs()?;
        Ok(spec)
    }

    /// Every run of the sweep, numbered as the module docs say.
    ///
    /// # Errors
    /// An invalid run config (naming the run's overrides) or two runs with the same config.
    pub fn runs(&self) -> Result<Vec<SweepRun>, ConfigError> {
        let axes: Vec<(&String, &Vec<Value>)> = self.grid.iter().collect();
        let points: usize = axes.iter().map(|(_, values)| values.len()).product();
        let mut runs = Vec::with_capacity(self.variants.len() * points);
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for variant in &self.variants {
            for point in 0..points {
                let mut table = self.base.clone();
                table.extend(self.set.clone());
                if variant.contains_key("model") && !variant.contains_key("delay_steps") {
                    table.remove("delay_steps");
                }
                let mut overrides = Vec::new();
                for (key, value) in variant {
                    table.insert(key.clone(), value.clone());
                    overrides.push((key.clone(), value.to_string()));
                }
                let mut rest = point;
                let mut coordinates = vec![0; axes.len()];
                for (slot, (_, values)) in coordinates.iter_mut().zip(&axes).rev() {
                    *slot = rest % values.len();
                    rest /= values.len();
                }
                for ((key, values), &at) in axes.iter().zip(&coordinates) {
                    table.insert((*key).clone(), values[at].clone());
                    overrides.push(((*key).clone(), values[at].to_string()));
                }
                let index = runs.len();
                let described = overrides
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect::<Vec<_>>()
                    .join(" ");
                let origin = format!("{} (run {index}: {described})", self.origin);
                let config = RunConfig::from_table(&table, &origin)?;
                let run_id = config.run_id();
                if let Some(first) = seen.insert(run_id.clone(), index) {
                    return Err(ConfigError::Conflict {
                        key: "grid".to_string(),
                        message: format!(
                            "runs {first} and {index} of {} resolve to the same config ({run_id})",
                            self.origin
                        ),
                    });
                }
                runs.push(SweepRun {
                    index,
                    run_id,
                    config,
                    overrides,
                });
            }
        }
        Ok(runs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controllers::ModelSpec;

    const SWEEP: &str = r#"
[set]
max_updates = 20
[grid]
noise_k = [0.0, 0.1]
seed = [0, 1, 2]
[[variant]]
model = "monolithic"
[[variant]]
model = "bilateral_cc"
delay_steps = 0
"#;

    #[test]
    fn expands_in_documented_order() {
        let spec = SweepSpec::from_toml_str(SWEEP, "test", Path::new(".")).unwrap();
        let runs = spec.runs().unwrap();
        assert_eq!(runs.len(), 12);
        assert_eq!(runs[0].config.model, ModelSpec::Monolithic);
        assert_eq!((runs[0].config.noise_k, runs[0].config.seed), (0.0, 0));
        assert_eq!((runs[1].config.noise_k, runs[1].config.seed), (0.0, 1));
        assert_eq!((runs[3].config.noise_k, runs[3].config.seed), (0.1, 0));
        assert_eq!(runs[6].config.model.delay_steps(), Some(0));
        assert!(runs.iter().all(|r| r.config.max_updates == 20));
        assert_eq!(
            runs[7].overrides,
            vec![
                ("delay_steps".to_string(), "0".to_string()),
                ("model".to_string(), "\"bilateral_cc\"".to_string()),
                ("noise_k".to_string(), "0.0".to_string()),
                ("seed".to_string(), "1".to_string()),
            ]
        );
        for (i, run) in runs.iter().enumerate() {
            assert_eq!(run.index, i);
        }
    }

    #[test]
    fn a_variant_does_not_inherit_a_delay() {
        let text = "[set]\ndelay_steps = 10\nmodel = \"bilateral_cc\"\n[[variant]]\nmodel = \"bilateral\"\n[[variant]]\n";
        let runs = SweepSpec::from_toml_str(text, "test", Path::new("."))
            .unwrap()
            .runs()
            .unwrap();
        assert_eq!(runs[0].config.model.delay_steps(), None);
        assert_eq!(runs[1].config.model.delay_steps(), Some(10));
    }

    #[test]
    fn bad_sweeps_are_refused_with_the_key() {
        let cases = [
            (
                "[grid]\nseed = []\n[[variant]]\nmodel = \"bilateral\"",
                "grid.seed",
            ),
            (
                "[grid]\nseed = 3\n[[variant]]\nmodel = \"bilateral\"",
                "grid.seed",
            ),
            ("grids = 1", "`grids`"),
            (
                "[grid]\nnoise_k = [-1.0]\n[[variant]]\nmodel = \"bilateral\"",
                "`noise_k`",
            ),
            (
                "[grid]\nseed = [1, 1]\n[[variant]]\nmodel = \"bilateral\"",
                "same config",
            ),
            (
                "[[variant]]\nmodel = \"bilateral\"\ndelay_steps = 3",
                "`delay_steps`",
            ),
        ];
        for (text, needle) in cases {
            let message = SweepSpec::from_toml_str(text, "test", Path::new("."))
                .unwrap_err()
                .to_string();
            assert!(message.contains(needle), "{text:?} gave {message:?}");
        }
    }
}
