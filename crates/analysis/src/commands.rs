//! The library side of the `analysis` binary's commands: `table` and `merge`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::CommandError;
use crate::schema::{
    find_files, read_parquet, CurveRow, EvaluationDrawRow, MetricsRow, ParquetSink, ParquetTable,
    TrajectoryRow,
};
use crate::table::{
    table1, table_ci_ddi, table_delta, table_lambda, table_ood, RunSet, Table, OOD_CONDITIONS,
};
use experiment::RunStatus;

/// The run ids a sweep file expects, in sweep order.
///
/// # Errors
/// The sweep file's [`experiment::ConfigError`].
pub fn sweep_run_ids(path: &Path) -> Result<Vec<String>, experiment::ConfigError> {
    Ok(experiment::SweepSpec::load(path)?
        .runs()?
        .into_iter()
        .map(|r| r.run_id)
        .collect())
}

/// The metrics rows a table is made from: `dir/metrics.parquet` (a merged file) if it exists,
/// else every `dir/**/metrics.parquet` in path order. Returns the files read and their rows.
///
/// # Errors
/// [`CommandError::NoMetrics`] if there is none; read errors.
pub fn load_metrics(dir: &Path) -> Result<(Vec<PathBuf>, Vec<MetricsRow>), CommandError> {
    let merged = dir.join(MetricsRow::FILE_NAME);
    let files = if merged.is_file() {
        vec![merged]
    } else {
        find_files(dir, MetricsRow::FILE_NAME)?
    };
    if files.is_empty() {
        return Err(CommandError::NoMetrics(dir.to_path_buf()));
    }
    let mut rows = Vec::new();
    for f in &files {
        rows.extend(read_parquet::<MetricsRow>(f)?);
    }
    Ok((files, rows))
}

fn write_text(path: &Path, text: &str) -> Result<(), CommandError> {
    experiment::atomic_write(path, text.as_bytes()).map_err(|source| CommandError::Io {
        op: "write",
        path: path.to_path_buf(),
        source,
    })
}

/// Builds Table 1, the per-δ table, the CI/DDI table, Table 1 at reach16 and at hold2, and the λ
/// table from `rows` and writes `dir/table1.{md,parquet}`, `dir/table_delta.{md,parquet}`,
/// `dir/table_ci_ddi.{md,parquet}`, `dir/table_reach16.{md,parquet}`, `dir/table_hold2.{md,parquet}`
/// and `dir/table_lambda.{md,parquet}` (atomic writes; the same rows give the same bytes).
/// `expected` is the sweep's run ids, if known. Returns the tables but the λ table.
///
/// # Errors
/// Table construction or write errors.
pub fn write_tables(
    dir: &Path,
    rows: Vec<MetricsRow>,
    expected: Option<&[String]>,
) -> Result<Vec<Table>, CommandError> {
    if rows.is_empty() {
        return Err(CommandError::NoRuns(dir.to_path_buf()));
    }
    let runs = RunSet::from_rows(rows, expected)?;
    let tables = vec![table1(&runs)?, table_delta(&runs)?, table_ci_ddi(&runs)?];
    let mut tables = tables;
    for condition in OOD_CONDITIONS {
        tables.push(table_ood(&runs, condition)?);
    }
    for t in &tables {
        write_text(&dir.join(format!("{}.md", t.name)), &t.to_markdown())?;
        crate::schema::write_parquet(&dir.join(format!("{}.parquet", t.name)), &t.to_rows())?;
    }
    let lambda = table_lambda(&runs)?;
    write_text(
        &dir.join(format!("{}.md", lambda.name)),
        &lambda.to_markdown(),
    )?;
    crate::schema::write_parquet(
        &dir.join(format!("{}.parquet", lambda.name)),
        &lambda.to_rows(),
    )?;
    Ok(tables)
}

/// What [`merge`] found and wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeReport {
    /// Source files read per kind: metrics, curves, trajectories.
    pub files: [usize; 3],
    /// Rows written per kind.
    pub rows: [usize; 3],
    /// Distinct runs with metrics rows.
    pub runs: usize,
    /// Each source and the distinct runs with metrics rows under it, in the order given.
    pub runs_per_source: Vec<(PathBuf, usize)>,
    /// Runs whose metrics rows say `diverged`, sorted.
    pub diverged: Vec<String>,
    /// Runs the sweep expects without metrics rows, sorted; `None` without a sweep.
    pub missing: Option<Vec<String>>,
    /// Runs with metrics rows that the sweep does not expect, sorted; `None` without a sweep.
    pub unexpected: Option<Vec<String>>,
    /// Runs with metrics but no curves rows, sorted.
    pub without_curves: Vec<String>,
    /// `evaluation_draws.parquet` source files read and rows written (`trainer evaluate`'s extra
    /// evaluation draws); `None` when the source holds none: then no merged file is written, and
    /// a previous merge's is removed.
    pub evaluation_draws: Option<[usize; 2]>,
}

/// Whether `name` is a merge's staging folder (`.merge.<pid>.tmp`, see [`merge`]).
fn is_staging(name: &std::ffi::OsStr) -> bool {
    name.to_str()
        .is_some_and(|n| n.starts_with(".merge.") && n.ends_with(".tmp"))
}

/// Source files of `T` under each of `srcs` in turn, minus those in `dst` itself (a previous
/// merge's outputs) and those in a merge's staging folder.
fn sources<T: ParquetTable>(srcs: &[PathBuf], dst: &Path) -> Result<Vec<PathBuf>, CommandError> {
    let dst = dst.canonicalize().ok();
    let mut out = Vec::new();
    for src in srcs {
        out.extend(find_files(src, T::FILE_NAME)?.into_iter().filter(|p| {
            let parent = p.parent().and_then(|d| d.canonicalize().ok());
            (dst.is_none() || parent != dst) && !p.components().any(|c| is_staging(c.as_os_str()))
        }));
    }
    Ok(out)
}

/// Refuses an empty list of sources and two sources of which one holds the other (or both are
/// one directory): their runs would be read twice.
fn check_sources(srcs: &[PathBuf]) -> Result<(), CommandError> {
    if srcs.is_empty() {
        return Err(CommandError::NoSources);
    }
    let mut seen: Vec<(&PathBuf, PathBuf)> = Vec::new();
    for src in srcs {
        let canonical = src.canonicalize().map_err(|source| CommandError::Io {
            op: "read_dir",
            path: src.clone(),
            source,
        })?;
        if let Some((first, _)) = seen
            .iter()
            .find(|(_, c)| c.starts_with(&canonical) || canonical.starts_with(c))
        {
            return Err(CommandError::OverlappingSources {
                first: (*first).clone(),
                second: src.clone(),
            });
        }
        seen.push((src, canonical));
    }
    Ok(())
}

/// Records which file each run id came from; errors if a run id comes from two files.
fn claim(
    owner: &mut BTreeMap<String, PathBuf>,
    run_id: &str,
    file: &Path,
) -> Result<(), CommandError> {
    match owner.get(run_id) {
        Some(first) if first != file => Err(CommandError::DuplicateRun {
            run_id: run_id.to_string(),
            first: first.clone(),
            second: file.to_path_buf(),
        }),
        Some(_) => Ok(()),
        None => {
            owner.insert(run_id.to_string(), file.to_path_buf());
            Ok(())
        }
    }
}

/// Reads `files` of `T`, checks that no run id comes from two files, and writes them to
/// `dst/T::FILE_NAME`: rows of small tables (`sort = true`) stably sorted by run id, large ones
/// (`sort = false`) streamed in path order. Returns (files, rows, the file of each run id).
fn merge_kind<T: ParquetTable>(
    files: &[PathBuf],
    dst: &Path,
    run_id: fn(&T) -> &str,
    sort: bool,
) -> Result<(usize, usize, BTreeMap<String, PathBuf>), CommandError> {
    let mut owner = BTreeMap::new();
    let mut sink = ParquetSink::<T>::create(&dst.join(T::FILE_NAME))?;
    let mut kept = Vec::new();
    let mut n = 0;
    for f in files {
        let rows = read_parquet::<T>(f)?;
        for r in &rows {
            claim(&mut owner, run_id(r), f)?;
        }
        n += rows.len();
        if sort {
            kept.extend(rows);
        } else {
            sink.write(&rows)?;
        }
    }
    if sort {
        kept.sort_by(|a, b| run_id(a).cmp(run_id(b)));
        sink.write(&kept)?;
    }
    sink.finish()?;
    Ok((files.len(), n, owner))
}

/// The kinds of file a merge writes, in order.
const MERGED: [&str; 3] = [
    MetricsRow::FILE_NAME,
    CurveRow::FILE_NAME,
    TrajectoryRow::FILE_NAME,
];

/// A merge's staging folder `dst/.merge.<pid>.tmp`, removed (with whatever it still holds) when
/// dropped.
struct Staging(PathBuf);

impl Staging {
    fn create(dst: &Path) -> Result<Self, CommandError> {
        let io = |op, path: &Path| {
            let path = path.to_path_buf();
            move |source| CommandError::Io { op, path, source }
        };
        if dst.exists() && !dst.is_dir() {
            return Err(CommandError::OutIsAFile(dst.to_path_buf()));
        }
        std::fs::create_dir_all(dst).map_err(io("create_dir_all", dst))?;
        // Folders of merges killed before they could remove them.
        for entry in std::fs::read_dir(dst).map_err(io("read_dir", dst))? {
            let entry = entry.map_err(io("read_dir entry", dst))?;
            if is_staging(&entry.file_name()) {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
        let dir = dst.join(format!(".merge.{}.tmp", std::process::id()));
        std::fs::create_dir(&dir).map_err(io("create_dir", &dir))?;
        Ok(Self(dir))
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Merges every run under each directory of `srcs` into `dst/metrics.parquet`,
/// `dst/curves.parquet` and `dst/trajectories.parquet`, and, when any run has one,
/// `dst/evaluation_draws.parquet` (rows sorted by run id, each run's in file order). `expected`
/// is the sweep's run ids. Several sources make one set of runs kept apart (two sweeps that
/// together cover a grid) without copying them: no source may hold another, and a run id may
/// come from one file only.
///
/// The set is replaced whole or not at all: the files are written (and synced) into a
/// staging folder inside `dst`, and only once all are complete are they renamed over the
/// previous ones (renames in a row, then `dst` is synced); any failure before that leaves
/// the previous merged set untouched and removes the staging folder. Without any
/// `evaluation_draws.parquet` under the sources, a previous merge's `dst/evaluation_draws.parquet`
/// is removed with the renames, so the set never mixes merges.
///
/// A source without any run is refused unless `allow_empty` (then the files are written with
/// the other sources' rows, or none).
///
/// # Errors
/// [`CommandError::NoSources`]; [`CommandError::OverlappingSources`];
/// [`CommandError::EmptySource`]; [`CommandError::DuplicateRun`] if one run id comes from two files
/// of a kind; [`CommandError::OutIsAFile`]; read/write errors.
pub fn merge(
    srcs: &[PathBuf],
    dst: &Path,
    expected: Option<&[String]>,
    allow_empty: bool,
) -> Result<MergeReport, CommandError> {
    check_sources(srcs)?;
    // Every source is listed before anything is written.
    let metrics_files = sources::<MetricsRow>(srcs, dst)?;
    let curve_files = sources::<CurveRow>(srcs, dst)?;
    let trajectory_files = sources::<TrajectoryRow>(srcs, dst)?;
    let draw_files = sources::<EvaluationDrawRow>(srcs, dst)?;
    let empty = |files: &mut dyn Iterator<Item = &PathBuf>| {
        let files: Vec<&PathBuf> = files.collect();
        srcs.iter()
            .find(|src| !files.iter().any(|f| f.starts_with(src)))
            .cloned()
    };
    if let Some(src) = empty(&mut metrics_files.iter()).filter(|_| !allow_empty) {
        return Err(CommandError::EmptySource(src));
    }
    let staging = Staging::create(dst)?;
    let stage = staging.0.as_path();
    let (mf, mr, owner) = merge_kind::<MetricsRow>(&metrics_files, stage, |r| &r.key.run_id, true)?;
    if let Some(src) = empty(&mut owner.values()).filter(|_| !allow_empty) {
        return Err(CommandError::EmptySource(src));
    }
    let runs_per_source = srcs
        .iter()
        .map(|src| {
            (
                src.clone(),
                owner.values().filter(|f| f.starts_with(src)).count(),
            )
        })
        .collect();
    let runs: Vec<String> = owner.into_keys().collect();
    let (cf, cr, curve_runs) =
        merge_kind::<CurveRow>(&curve_files, stage, |r| &r.key.run_id, true)?;
    let curve_runs: Vec<String> = curve_runs.into_keys().collect();
    let (tf, tr, _) =
        merge_kind::<TrajectoryRow>(&trajectory_files, stage, |r| &r.key.run_id, false)?;
    let evaluation_draws = if draw_files.is_empty() {
        None
    } else {
        let (df, dr, _) =
            merge_kind::<EvaluationDrawRow>(&draw_files, stage, |r| &r.metrics.key.run_id, true)?;
        Some([df, dr])
    };
    let merged: Vec<MetricsRow> = read_parquet(&stage.join(MetricsRow::FILE_NAME))?;
    let draws_name = EvaluationDrawRow::FILE_NAME;
    let renamed = MERGED
        .iter()
        .copied()
        .chain(evaluation_draws.is_some().then_some(draws_name));
    for name in renamed {
        let (from, to) = (stage.join(name), dst.join(name));
        std::fs::rename(&from, &to).map_err(|source| CommandError::Io {
            op: "rename into place",
            path: to.clone(),
            source,
        })?;
    }
    if evaluation_draws.is_none() {
        let stale = dst.join(draws_name);
        match std::fs::remove_file(&stale) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(CommandError::Io {
                    op: "remove",
                    path: stale,
                    source,
                })
            }
        }
    }
    experiment::sync_dir(dst).map_err(|source| CommandError::Io {
        op: "sync",
        path: dst.to_path_buf(),
        source,
    })?;
    drop(staging);
    let mut diverged: Vec<String> = merged
        .iter()
        .filter(|r| r.status == RunStatus::Diverged)
        .map(|r| r.key.run_id.clone())
        .collect();
    diverged.dedup();
    let missing = expected.map(|e| {
        let mut m: Vec<String> = e.iter().filter(|id| !runs.contains(id)).cloned().collect();
        m.sort();
        m.dedup();
        m
    });
    let unexpected = expected.map(|e| {
        runs.iter()
            .filter(|id| !e.contains(id))
            .cloned()
            .collect::<Vec<_>>()
    });
    let without_curves = runs
        .iter()
        .filter(|id| !curve_runs.contains(id))
        .cloned()
        .collect();
    Ok(MergeReport {
        files: [mf, cf, tf],
        rows: [mr, cr, tr],
        runs: runs.len(),
        runs_per_source,
        diverged,
        missing,
        unexpected,
        without_curves,
        evaluation_draws,
    })
}
