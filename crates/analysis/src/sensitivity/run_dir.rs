//! A run directory as the sensitivity analysis reads it: its resolved `config.toml`, its `status`,
//! the (`id`, `none`) row of its `metrics.parquet` and the updates it trained (its
//! `curves.parquet`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use controllers::Lesion;
use experiment::{RunConfig, RunPaths, RunStatus};

use super::error::SensitivityError;
use crate::schema::{
    find_files, read_parquet, Condition, CurveRow, MetricsRow, ParquetTable, RunKey,
};

/// One run directory.
#[derive(Debug, Clone, PartialEq)]
pub struct RunDir {
    /// The directory.
    pub dir: PathBuf,
    /// Its resolved config (`config.toml`, parsed and checked by [`RunConfig::load`]).
    pub config: RunConfig,
    /// `config.run_id()`.
    pub run_id: String,
    /// The status file's value; `None` without a status file.
    pub status: Option<RunStatus>,
    /// The (`id`, `none`) row of `metrics.parquet`; `None` when the run has not been evaluated.
    pub id_row: Option<MetricsRow>,
    /// The `update` of the last `curves.parquet` row: the update of the run's last validation
    /// (where an early-stopped run stopped, `max_updates` for a run that reached the cap, the last
    /// validation before a divergence); `None` without curves.
    pub updates_trained: Option<u32>,
}

impl RunDir {
    /// Reads the run in `dir` (which holds `config.toml`).
    ///
    /// # Errors
    /// A config that does not load, an unreadable status, metrics or curves of another run id, a
    /// missing (`id`, `none`) row in an existing `metrics.parquet`, read errors.
    pub fn read(dir: &Path) -> Result<Self, SensitivityError> {
        let paths = RunPaths {
            dir: dir.to_path_buf(),
        };
        let config =
            RunConfig::load(&paths.config()).map_err(|source| SensitivityError::Config {
                path: paths.config(),
                source,
            })?;
        let run_id = config.run_id();
        let status = paths.read_status().map_err(SensitivityError::Status)?;
        let bad = |detail: String| SensitivityError::RunDir {
            dir: dir.to_path_buf(),
            detail,
        };
        let id_row = match run_rows::<MetricsRow>(dir, &run_id, |r| &r.key)? {
            Some(rows) => Some(
                rows.into_iter()
                    .find(|r| r.condition == Condition::Id && r.lesion == Lesion::None)
                    .ok_or_else(|| bad("metrics.parquet has no (id, none) row".to_string()))?,
            ),
            None => None,
        };
        let updates_trained = run_rows::<CurveRow>(dir, &run_id, |r| &r.key)?
            .and_then(|curves| curves.iter().map(|r| r.update).max());
        Ok(Self {
            dir: dir.to_path_buf(),
            config,
            run_id,
            status,
            id_row,
            updates_trained,
        })
    }
}

/// The rows of the run's file `T::FILE_NAME` in `dir` (`None` without that file), checked to be
/// all of `run_id`, the run its config resolves to (`key` finds a row's run key).
fn run_rows<T: ParquetTable>(
    dir: &Path,
    run_id: &str,
    key: fn(&T) -> &RunKey,
) -> Result<Option<Vec<T>>, SensitivityError> {
    let path = dir.join(T::FILE_NAME);
    if !path.is_file() {
        return Ok(None);
    }
    let rows: Vec<T> = read_parquet(&path)?;
    match rows.iter().map(|r| &key(r).run_id).find(|id| *id != run_id) {
        Some(other) => Err(SensitivityError::RunDir {
            dir: dir.to_path_buf(),
            detail: format!(
                "{} holds run {other} but config.toml resolves to {run_id}",
                T::FILE_NAME
            ),
        }),
        None => Ok(Some(rows)),
    }
}

/// Every run directory under `root` (a directory holding `config.toml`, found recursively), keyed
/// by run id. A `root` that does not exist holds no run.
///
/// # Errors
/// As [`RunDir::read`]; [`SensitivityError::DuplicateRun`] for one run id in two directories.
pub fn read_run_dirs(root: &Path) -> Result<BTreeMap<String, RunDir>, SensitivityError> {
    let mut runs: BTreeMap<String, RunDir> = BTreeMap::new();
    if !root.exists() {
        return Ok(runs);
    }
    let configs = find_files(root, "config.toml")?;
    for config in configs {
        let dir = config.parent().unwrap_or(Path::new("."));
        // Only directories that look like a run's (a status or a metrics file beside the config).
        let paths = RunPaths {
            dir: dir.to_path_buf(),
        };
        if !paths.status().is_file() && !dir.join(MetricsRow::FILE_NAME).is_file() {
            continue;
        }
        let run = RunDir::read(dir)?;
        if let Some(first) = runs.get(&run.run_id) {
            return Err(SensitivityError::DuplicateRun {
                run_id: run.run_id.clone(),
                first: first.dir.clone(),
                second: run.dir.clone(),
            });
        }
        runs.insert(run.run_id.clone(), run);
    }
    Ok(runs)
}
