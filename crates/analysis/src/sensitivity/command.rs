//! The library side of `analysis sensitivity`, `analysis draw-means` and
//! `analysis sensitivity-report`.

use std::path::{Path, PathBuf};

use super::alternatives::{
    alternatives_table, sensitivity_runs, AlternativeRow, SensitivityRunRow,
};
use super::error::SensitivityError;
use super::noise::{collect_draws, draw_means, noise_table, Draws, NoiseRow};
use super::run_dir::read_run_dirs;
use crate::schema::{
    find_files, read_parquet, write_parquet, EvaluationDrawRow, MetricsRow, ParquetTable,
};

/// What [`write_sensitivity_tables`] read and wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct TablesSummary {
    /// Run directories found under the sensitivity directory.
    pub sensitivity_runs: usize,
    /// Run directories found under the default directory.
    pub default_runs: usize,
    /// Rows of `sensitivity_runs.parquet` (found or expected sensitivity runs).
    pub runs: usize,
    /// Sensitivity runs paired with an evaluated counterpart.
    pub paired: usize,
    /// Rows of `sensitivity_alternatives.parquet`.
    pub alternative_rows: usize,
    /// Runs with extra evaluation draws, and runs with metrics only, in the draws directory.
    pub draws: Option<(usize, usize)>,
    /// Rows of `sensitivity_noise.parquet`.
    pub noise_rows: usize,
}

/// The sweep's runs, if a sweep file is given.
///
/// # Errors
/// [`SensitivityError::Sweep`].
pub fn sweep_runs(path: &Path) -> Result<Vec<experiment::SweepRun>, SensitivityError> {
    experiment::SweepSpec::load(path)
        .and_then(|s| s.runs())
        .map_err(|source| SensitivityError::Sweep {
            path: path.to_path_buf(),
            source,
        })
}

/// Rows of `T` from `dir/T::FILE_NAME` (a merged file) if it exists, else from every
/// `dir/**/T::FILE_NAME` in path order; none when `dir` does not exist.
fn load_merged_or_runs<T: ParquetTable>(dir: &Path) -> Result<Vec<T>, SensitivityError> {
    let merged = dir.join(T::FILE_NAME);
    let files = if merged.is_file() {
        vec![merged]
    } else if dir.exists() {
        find_files(dir, T::FILE_NAME)?
    } else {
        Vec::new()
    };
    let mut rows = Vec::new();
    for f in files {
        rows.extend(read_parquet::<T>(&f)?);
    }
    Ok(rows)
}

/// The metrics (draw 0) and evaluation draws under `dir` (a merged directory or a runs
/// directory), grouped and checked by [`collect_draws`].
///
/// # Errors
/// Read errors; as [`collect_draws`].
pub fn load_draws(dir: &Path) -> Result<Draws, SensitivityError> {
    let metrics: Vec<MetricsRow> = load_merged_or_runs(dir)?;
    let draws: Vec<EvaluationDrawRow> = load_merged_or_runs(dir)?;
    collect_draws(metrics, draws)
}

/// Pairs the sensitivity runs under `sensitivity` with their counterparts under `defaults`,
/// computes the noise table of the runs under `draws` (if given), and writes
/// `out/sensitivity_runs.parquet`, `out/sensitivity_alternatives.parquet` and
/// `out/sensitivity_noise.parquet` (the last with no rows without `draws`). `sweep` (the
/// sensitivity sweep file) adds the runs it expects that are not found. A `sensitivity` directory
/// that does not exist holds no run (the files are then written with the expected runs only).
///
/// # Errors
/// As [`read_run_dirs`], [`sensitivity_runs`], [`alternatives_table`], [`load_draws`]; write
/// errors.
pub fn write_sensitivity_tables(
    sensitivity: &Path,
    defaults: &Path,
    draws: Option<&Path>,
    sweep: Option<&Path>,
    out: &Path,
) -> Result<TablesSummary, SensitivityError> {
    let expected = sweep.map(sweep_runs).transpose()?;
    let sens = read_run_dirs(sensitivity)?;
    let defs = read_run_dirs(defaults)?;
    let runs = sensitivity_runs(&sens, &defs, expected.as_deref())?;
    let table = alternatives_table(&runs, &sens, &defs)?;
    let (noise, draw_counts) = match draws {
        Some(dir) => {
            let d = load_draws(dir)?;
            let counts = (d.runs.len(), d.without_draws.len());
            (noise_table(&d), Some(counts))
        }
        None => (Vec::new(), None),
    };
    write_parquet(&out.join(SensitivityRunRow::FILE_NAME), &runs)?;
    write_parquet(&out.join(AlternativeRow::FILE_NAME), &table)?;
    write_parquet(&out.join(NoiseRow::FILE_NAME), &noise)?;
    Ok(TablesSummary {
        sensitivity_runs: sens.len(),
        default_runs: defs.len(),
        runs: runs.len(),
        paired: runs.iter().filter(|r| r.paired()).count(),
        alternative_rows: table.len(),
        draws: draw_counts,
        noise_rows: noise.len(),
    })
}

/// `path` made absolute through its nearest existing ancestor (symlinks resolved there), the
/// components that do not exist yet appended; `None` if no ancestor resolves.
fn resolved(path: &Path) -> Option<PathBuf> {
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().ok()?.join(path)
    };
    let mut rest = Vec::new();
    let mut here = absolute.as_path();
    loop {
        if let Ok(base) = here.canonicalize() {
            return Some(rest.iter().rev().fold(base, |p, c| p.join(c)));
        }
        rest.push(here.file_name()?.to_os_string());
        here = here.parent()?;
    }
}

/// What [`write_draw_means`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawMeansSummary {
    /// Runs written.
    pub runs: usize,
    /// Rows written.
    pub rows: usize,
    /// 1 + E, the draws each run's means are over.
    pub draws: u32,
    /// The file written.
    pub path: PathBuf,
}

/// Writes `out/metrics.parquet`: every run under `input` (merged or runs directory) with each
/// metric the mean over its 1 + E draws ([`draw_means`]), in the schema of `metrics.parquet`, so
/// `analysis table OUT` and the reproduction generator read it unchanged.
///
/// # Errors
/// [`SensitivityError::Nothing`] without a run with extra draws; [`SensitivityError::Draws`]
/// naming the runs with metrics but no extra draws (every run needs its draws), and as
/// [`load_draws`]; [`SensitivityError::RunDir`] when `out` is `input` or inside it (it would
/// shadow or join the draw-0 metrics); write errors.
pub fn write_draw_means(input: &Path, out: &Path) -> Result<DrawMeansSummary, SensitivityError> {
    if let (Ok(i), Some(o)) = (input.canonicalize(), resolved(out)) {
        if o.starts_with(&i) {
            return Err(SensitivityError::RunDir {
                dir: out.to_path_buf(),
                detail: format!(
                    "the output directory is {} or inside it: its metrics.parquet would be read as draw 0",
                    input.display()
                ),
            });
        }
    }
    let draws = load_draws(input)?;
    if !draws.without_draws.is_empty() {
        let ids: Vec<&str> = draws.without_draws.iter().map(|w| w.0.as_str()).collect();
        return Err(SensitivityError::Draws {
            run_id: ids.join(", "),
            detail: format!(
                "{} run(s) have metrics but no evaluation_draws.parquet (run `trainer evaluate RUNS --draws E` first)",
                ids.len()
            ),
        });
    }
    let Some(e) = draws.extra_draws else {
        return Err(SensitivityError::Nothing {
            what: "no run with evaluation draws",
            path: input.to_path_buf(),
        });
    };
    let rows = draw_means(&draws.runs)?;
    let path = out.join(MetricsRow::FILE_NAME);
    write_parquet(&path, &rows)?;
    Ok(DrawMeansSummary {
        runs: draws.runs.len(),
        rows: rows.len(),
        draws: e + 1,
        path,
    })
}
