//! [`Columns`]: typed access to the columns of a batch read back from a file, by name, with
//! errors that name the file, the column and the row.

use std::path::Path;

use arrow_array::{
    Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};

use controllers::ModelSpec;

use super::run_key::RunKey;
use crate::error::SchemaError;

/// Typed access to the columns of one batch read from `path` (whose schema was checked).
pub(crate) struct Columns<'a> {
    pub batch: &'a RecordBatch,
    pub path: &'a Path,
}

impl<'a> Columns<'a> {
    /// Typed access to `batch`, read from `path` (for [`super::ParquetTable::from_batch`]).
    pub(crate) fn new(batch: &'a RecordBatch, path: &'a Path) -> Self {
        Self { batch, path }
    }

    fn column<T: Array + 'static>(&self, name: &'static str) -> Result<&'a T, SchemaError> {
        self.batch
            .column_by_name(name)
            .and_then(|c| c.as_any().downcast_ref::<T>())
            .ok_or_else(|| SchemaError::SchemaMismatch {
                path: self.path.to_path_buf(),
                detail: format!("column `{name}` missing or of the wrong type"),
            })
    }

    /// The error for a bad value in `column` at `row`.
    pub(crate) fn bad(
        &self,
        column: &'static str,
        row: usize,
        detail: impl Into<String>,
    ) -> SchemaError {
        SchemaError::BadValue {
            path: self.path.to_path_buf(),
            column,
            row,
            detail: detail.into(),
        }
    }

    /// Optional f64 values of column `name`.
    pub fn opt_f64(&self, name: &'static str) -> Result<Vec<Option<f64>>, SchemaError> {
        let a = self.column::<Float64Array>(name)?;
        Ok(a.iter().collect())
    }

    /// Required f64 values of column `name`.
    pub fn f64(&self, name: &'static str) -> Result<Vec<f64>, SchemaError> {
        self.required(name, self.opt_f64(name)?)
    }

    /// Optional i64 values of column `name`.
    pub fn opt_i64(&self, name: &'static str) -> Result<Vec<Option<i64>>, SchemaError> {
        Ok(self.column::<Int64Array>(name)?.iter().collect())
    }

    /// Required i64 values of column `name`.
    pub fn i64(&self, name: &'static str) -> Result<Vec<i64>, SchemaError> {
        self.required(name, self.opt_i64(name)?)
    }

    /// Required u64 values of column `name`.
    pub fn u64(&self, name: &'static str) -> Result<Vec<u64>, SchemaError> {
        let v = self.column::<UInt64Array>(name)?.iter().collect();
        self.required(name, v)
    }

    /// Optional bool values of column `name`.
    pub fn opt_bool(&self, name: &'static str) -> Result<Vec<Option<bool>>, SchemaError> {
        Ok(self.column::<BooleanArray>(name)?.iter().collect())
    }

    /// Required bool values of column `name`.
    pub fn bool(&self, name: &'static str) -> Result<Vec<bool>, SchemaError> {
        let v = self.opt_bool(name)?;
        self.required(name, v)
    }

    /// Required string values of column `name`.
    pub fn str(&self, name: &'static str) -> Result<Vec<&'a str>, SchemaError> {
        let v = self.column::<StringArray>(name)?.iter().collect();
        self.required(name, v)
    }

    /// Optional string values of column `name` (a nullable Utf8 column).
    pub fn opt_str(&self, name: &'static str) -> Result<Vec<Option<&'a str>>, SchemaError> {
        Ok(self.column::<StringArray>(name)?.iter().collect())
    }

    /// Optional string values of column `name` parsed by `parse` (null stays `None`).
    pub fn opt_parsed<T>(
        &self,
        name: &'static str,
        parse: impl Fn(&str) -> Option<T>,
    ) -> Result<Vec<Option<T>>, SchemaError> {
        self.opt_str(name)?
            .into_iter()
            .enumerate()
            .map(|(row, s)| {
                s.map(|s| {
                    parse(s).ok_or_else(|| self.bad(name, row, format!("unknown value {s:?}")))
                })
                .transpose()
            })
            .collect()
    }

    /// Required string values of column `name` parsed by `parse`.
    pub fn parsed<T>(
        &self,
        name: &'static str,
        parse: impl Fn(&str) -> Option<T>,
    ) -> Result<Vec<T>, SchemaError> {
        self.str(name)?
            .into_iter()
            .enumerate()
            .map(|(row, s)| {
                parse(s).ok_or_else(|| self.bad(name, row, format!("unknown value {s:?}")))
            })
            .collect()
    }

    /// Required small non-negative integer values (Int64 column) as `u32`.
    pub fn u32(&self, name: &'static str) -> Result<Vec<u32>, SchemaError> {
        self.required(name, self.opt_u32(name)?)
    }

    /// Optional small non-negative integer values (Int64 column) as `u32`.
    pub fn opt_u32(&self, name: &'static str) -> Result<Vec<Option<u32>>, SchemaError> {
        self.opt_i64(name)?
            .into_iter()
            .enumerate()
            .map(|(row, v)| {
                v.map(|v| {
                    u32::try_from(v).map_err(|_| self.bad(name, row, format!("{v} out of range")))
                })
                .transpose()
            })
            .collect()
    }

    /// Required non-negative integer values (Int64 column) as `usize`.
    pub fn usize(&self, name: &'static str) -> Result<Vec<usize>, SchemaError> {
        self.i64(name)?
            .into_iter()
            .enumerate()
            .map(|(row, v)| {
                usize::try_from(v).map_err(|_| self.bad(name, row, format!("{v} out of range")))
            })
            .collect()
    }

    fn required<T>(&self, name: &'static str, v: Vec<Option<T>>) -> Result<Vec<T>, SchemaError> {
        v.into_iter()
            .enumerate()
            .map(|(row, x)| x.ok_or_else(|| self.bad(name, row, "null in a required column")))
            .collect()
    }

    /// The models of the columns `model` (nullable) and `delay_steps` (null unless
    /// `bilateral_cc`); `None` where `model` is null, which needs a null `delay_steps` too.
    pub fn opt_models(&self) -> Result<Vec<Option<ModelSpec>>, SchemaError> {
        let model = self.opt_parsed("model", |s| {
            ModelSpec::NAMES.iter().copied().find(|&name| name == s)
        })?;
        let delay = self.opt_i64("delay_steps")?;
        model
            .into_iter()
            .zip(delay)
            .enumerate()
            .map(|(i, (name, delay))| {
                let delay_steps = delay
                    .map(|d| {
                        usize::try_from(d)
                            .map_err(|_| self.bad("delay_steps", i, format!("{d} out of range")))
                    })
                    .transpose()?;
                let spec = name.map(|name| {
                    ModelSpec::named(name, delay_steps.unwrap_or(0)).expect("a listed model name")
                });
                if spec.and_then(|m| m.delay_steps()) != delay_steps {
                    return Err(self.bad(
                        "delay_steps",
                        i,
                        format!("{delay_steps:?} (set for bilateral_cc only)"),
                    ));
                }
                Ok(spec)
            })
            .collect()
    }

    /// The models of the required column `model` and of `delay_steps` ([`Columns::opt_models`]).
    pub fn models(&self) -> Result<Vec<ModelSpec>, SchemaError> {
        let models = self.opt_models()?;
        self.required("model", models)
    }

    /// The six identity columns as [`RunKey`]s.
    pub fn run_keys(&self) -> Result<Vec<RunKey>, SchemaError> {
        let run_id = self.str("run_id")?;
        let model = self.models()?;
        let lambda = self.f64("energy_lambda")?;
        let k = self.f64("noise_k")?;
        let seed = self.u64("seed")?;
        Ok((0..self.batch.num_rows())
            .map(|i| RunKey {
                run_id: run_id[i].to_string(),
                model: model[i],
                energy_lambda: lambda[i],
                noise_k: k[i],
                seed: seed[i],
            })
            .collect())
    }
}
