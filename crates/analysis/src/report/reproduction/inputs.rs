//! What docs/reproduction.md is rendered from, read once: the results directory (metrics, curves,
//! tables, through [`ResultsTables`]), the sweep's run list, its update cap, the build ledger, the
//! same runs at a lower cap, and the study's numbers; and the numbers computed from them that the
//! page shows (per run: variant, status, updates, best update, late validation SR, wall time).

use std::collections::BTreeMap;
use std::path::Path;

use controllers::ModelSpec;
use experiment::RunStatus;

use crate::report::{read_text, ReportError};
use crate::schema::{read_parquet, CurveRow, MetricsRow, ParquetTable};
use crate::study::Study;
use crate::table::ALL_DELAYS;
use crate::verdict::{claims, Claim, ResultsTables};

/// One step is dt = 0.01 s.
const STEP_MS: usize = 10;

/// The per-variant label of a model (the figures' per-δ columns).
pub(crate) fn variant_label(model: ModelSpec) -> String {
    match model {
        ModelSpec::BilateralCc { delay_steps: d } => {
            format!("Bi w/ CC, δ={d} ({} ms)", d * STEP_MS)
        }
        ModelSpec::Bilateral => "Bi w/o CC".to_string(),
        ModelSpec::Monolithic => "Monolithic".to_string(),
    }
}

/// The variants in the page's order: Bi w/ CC by δ, Bi w/o CC, Monolithic.
pub(crate) fn variant_order() -> Vec<ModelSpec> {
    ALL_DELAYS
        .iter()
        .map(|&d| ModelSpec::BilateralCc { delay_steps: d })
        .chain([ModelSpec::Bilateral, ModelSpec::Monolithic])
        .collect()
}

/// A run of the sweep's run list (`trainer sweep --config FILE --list`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Listed {
    pub index: usize,
    pub run_id: String,
    pub model: ModelSpec,
}

/// One run with results: its identity, status and what its curves say.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RunSummary {
    pub run_id: String,
    pub model: ModelSpec,
    pub status: RunStatus,
    pub last_update: Option<f64>,
    pub best_update: Option<f64>,
    pub best_val_sr: Option<f64>,
    /// The lowest validation loss (the best update's), in the loss's units.
    pub best_val_loss: Option<f64>,
    pub wall_seconds: Option<f64>,
    /// Mean validation SR over the updates in (½, ¾] of its last update.
    pub val_sr_q3: Option<f64>,
    /// Likewise over (¾, 1].
    pub val_sr_q4: Option<f64>,
}

/// The same runs at a lower update cap.
#[derive(Debug, Clone)]
pub(crate) struct Capped {
    pub dir: String,
    pub metrics: Vec<MetricsRow>,
    pub curves: Option<Vec<CurveRow>>,
}

/// Where each input of the page is, from the root the page is rendered under (the repository's
/// root for the committed page, `/` for absolute paths).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sources {
    /// The results directory: metrics.parquet, curves.parquet and the table files.
    pub results: String,
    /// The sweep's run list (`trainer sweep --config FILE --list`), if given.
    pub runs: Option<String>,
    /// The sweep file (for its update cap), if given.
    pub sweep: Option<String>,
    /// The figures' directory (`scripts/figures.py`).
    pub figures: String,
    /// The build ledger (`run_id<TAB>commit`), if given.
    pub trained_by: Option<String>,
    /// The same runs at a lower update cap (a results directory), if given.
    pub capped: Option<String>,
    /// A results directory of part of these runs (the grid's 2-λ reduction), if given: its
    /// verdicts are set beside these (section "What the grid changed").
    pub subset: Option<String>,
    /// The study's numbers.
    pub study: String,
    /// The page, for its relative links.
    pub page: String,
}

/// A results set of part of the page's runs, judged as the page's are.
#[derive(Debug, Clone)]
pub(crate) struct Subset {
    pub dir: String,
    pub results: ResultsTables,
    pub claims: Vec<Claim>,
}

/// Everything the page shows, read and computed.
#[derive(Debug, Clone)]
pub(crate) struct Inputs {
    pub root: std::path::PathBuf,
    pub sources: Sources,
    pub results: ResultsTables,
    pub curves: Option<Vec<CurveRow>>,
    pub run_list: Option<Vec<Listed>>,
    /// The sweep's update cap and where it comes from.
    pub sweep_cap: Option<(u64, String)>,
    pub trained_by: Option<Vec<(String, String)>>,
    pub capped: Option<Capped>,
    pub subset: Option<Subset>,
    pub study: Study,
    pub claims: Vec<Claim>,
    /// One per run with results, by run id.
    pub runs: Vec<RunSummary>,
    /// The input files, from the root, in the order the page lists them (the study last).
    pub files: Vec<String>,
}

fn input_error(path: &Path, detail: impl Into<String>) -> ReportError {
    ReportError::Input {
        path: path.to_path_buf(),
        detail: detail.into(),
    }
}

/// `curves.parquet` of `dir`, `None` when absent.
fn curves_of(dir: &Path) -> Result<Option<Vec<CurveRow>>, ReportError> {
    let path = dir.join(CurveRow::FILE_NAME);
    Ok(if path.exists() {
        Some(read_parquet(&path)?)
    } else {
        None
    })
}

/// Parses `trainer sweep --list` output: `index<TAB>run_id<TAB>key=value ...`.
fn read_run_list(path: &Path) -> Result<Vec<Listed>, ReportError> {
    let mut out: Vec<Listed> = Vec::new();
    for (i, line) in read_text(path)?.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |detail: String| input_error(path, format!("line {}: {detail}", i + 1));
        let fields: Vec<&str> = line.split('\t').collect();
        let [index, run_id, overrides] = fields.as_slice() else {
            return Err(bad(format!(
                "expected index<TAB>run_id<TAB>overrides, got {line:?}"
            )));
        };
        let value = |key: &str| {
            overrides
                .split_whitespace()
                .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
                .map(|v| v.trim_matches('"'))
        };
        let model = match (value("model"), value("delay_steps")) {
            (Some("monolithic"), _) => ModelSpec::Monolithic,
            (Some("bilateral"), _) => ModelSpec::Bilateral,
            (Some("bilateral_cc"), Some(d)) => ModelSpec::BilateralCc {
                delay_steps: d.parse().map_err(|_| bad(format!("delay_steps {d:?}")))?,
            },
            _ => return Err(bad(format!("the overrides name no model: {overrides:?}"))),
        };
        if out.iter().any(|l| l.run_id == *run_id) {
            return Err(bad(format!("duplicate run id {run_id}")));
        }
        out.push(Listed {
            index: index.parse().map_err(|_| bad(format!("index {index:?}")))?,
            run_id: run_id.to_string(),
            model,
        });
    }
    Ok(out)
}

/// Parses the build ledger: `run_id<TAB>commit` per line.
fn read_trained_by(path: &Path) -> Result<Vec<(String, String)>, ReportError> {
    let mut out = Vec::new();
    for (i, line) in read_text(path)?.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let Some((run_id, commit)) = line.split_once('\t') else {
            return Err(input_error(
                path,
                format!("line {}: expected run_id<TAB>commit", i + 1),
            ));
        };
        let hex = commit.len() >= 7
            && commit.len() <= 40
            && commit
                .bytes()
                .all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase());
        if !hex {
            return Err(input_error(
                path,
                format!(
                    "line {}: expected run_id<TAB>commit (a git hash), got {line:?}",
                    i + 1
                ),
            ));
        }
        if out.iter().any(|(r, _): &(String, String)| r == run_id) {
            return Err(input_error(path, format!("run {run_id} listed twice")));
        }
        out.push((run_id.to_string(), commit.to_string()));
    }
    Ok(out)
}

/// The sweep's update cap: `[set] max_updates`, else its `base` config's, else the protocol's
/// default, with where it came from.
fn sweep_cap(path: &Path, default: u64) -> Result<(u64, String), ReportError> {
    let parse = |p: &Path| -> Result<toml::Table, ReportError> {
        read_text(p)?
            .parse()
            .map_err(|e: toml::de::Error| input_error(p, e.to_string()))
    };
    let name = |p: &Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    let data = parse(path)?;
    let cap = |t: &toml::Table| t.get("max_updates").and_then(toml::Value::as_integer);
    if let Some(c) = data.get("set").and_then(|s| s.as_table()).and_then(cap) {
        return Ok((c as u64, format!("`[set] max_updates` of `{}`", name(path))));
    }
    if let Some(base) = data.get("base").and_then(toml::Value::as_str) {
        let base = path.parent().unwrap_or(Path::new(".")).join(base);
        if let Some(c) = cap(&parse(&base)?) {
            return Ok((
                c as u64,
                format!("`max_updates` of its base config `{}`", name(&base)),
            ));
        }
    }
    Ok((
        default,
        "the protocol's default (the sweep file sets none)".to_string(),
    ))
}

/// The mean of the defined values.
pub(crate) fn mean(values: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    crate::verdict::mean_of(values)
}

/// The distinct values of `get` over `metrics`, ascending (a grid axis of a results set).
pub(crate) fn distinct(metrics: &[MetricsRow], get: fn(&MetricsRow) -> f64) -> Vec<f64> {
    let mut v: Vec<f64> = metrics.iter().map(get).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// One summary per run with results (the first metrics row of each run id), by run id.
fn run_summaries(metrics: &[MetricsRow], curves: Option<&[CurveRow]>) -> Vec<RunSummary> {
    let mut runs: BTreeMap<&str, RunSummary> = BTreeMap::new();
    for r in metrics {
        runs.entry(r.key.run_id.as_str())
            .or_insert_with(|| RunSummary {
                run_id: r.key.run_id.clone(),
                model: r.key.model,
                status: r.status,
                last_update: None,
                best_update: None,
                best_val_sr: None,
                best_val_loss: None,
                wall_seconds: None,
                val_sr_q3: None,
                val_sr_q4: None,
            });
    }
    let mut by_run: BTreeMap<&str, Vec<&CurveRow>> = BTreeMap::new();
    for c in curves.unwrap_or_default() {
        by_run.entry(c.key.run_id.as_str()).or_default().push(c);
    }
    for (id, mut rows) in by_run {
        let Some(run) = runs.get_mut(id) else {
            continue;
        };
        rows.sort_by_key(|r| r.update);
        let last = f64::from(rows.iter().map(|r| r.update).max().unwrap_or(0));
        run.last_update = Some(last);
        run.wall_seconds = rows.iter().map(|r| r.wall_seconds).reduce(f64::max);
        let mut best: Option<&CurveRow> = None;
        for r in &rows {
            if let Some(l) = r.val_loss {
                if best.and_then(|b| b.val_loss).is_none_or(|b| l < b) {
                    best = Some(r);
                }
            }
        }
        if let Some(b) = best {
            run.best_update = Some(f64::from(b.update));
            run.best_val_sr = b.val_success_rate;
            run.best_val_loss = b.val_loss;
        }
        let window = |lo: f64, hi: f64| {
            mean(rows.iter().filter_map(|r| {
                let u = f64::from(r.update);
                (r.val_success_rate.is_some() && u > lo * last && u <= hi * last)
                    .then_some(r.val_success_rate)
            }))
        };
        run.val_sr_q3 = window(0.5, 0.75);
        run.val_sr_q4 = window(0.75, 1.0);
    }
    runs.into_values().collect()
}

impl Inputs {
    /// Reads the page's inputs under `root` and judges the claims.
    ///
    /// # Errors
    /// A missing or malformed input; tables the verdicts cannot trust.
    pub fn load(root: &Path, sources: Sources) -> Result<Self, ReportError> {
        let s = sources.clone();
        let at = |p: &str| root.join(p);
        let study = Study::load(&at(&s.study))?;
        let dir = at(&s.results);
        let results = ResultsTables::load(&dir, study.alpha())?;
        let curves = curves_of(&dir)?;
        let mut files: Vec<String> = std::iter::once("metrics".to_string())
            .chain(std::iter::once("curves".to_string()))
            .chain(crate::verdict::TABLE_FILES.iter().map(|t| t.to_string()))
            .map(|n| format!("{}/{n}.parquet", s.results))
            .filter(|p| at(p).exists())
            .collect();
        let run_list = s
            .runs
            .as_deref()
            .map(|p| read_run_list(&at(p)))
            .transpose()?;
        files.extend(s.runs.clone());
        let sweep_cap = s
            .sweep
            .as_deref()
            .map(|p| sweep_cap(&at(p), study.protocol.max_updates))
            .transpose()?;
        files.extend(s.sweep.clone());
        let trained_by = s
            .trained_by
            .as_deref()
            .map(|p| read_trained_by(&at(p)))
            .transpose()?;
        files.extend(s.trained_by.clone());
        let capped = match s.capped.as_deref() {
            Some(c) => {
                let path = at(c).join(MetricsRow::FILE_NAME);
                if !path.exists() {
                    return Err(input_error(&path, "no such file (--capped)"));
                }
                for f in ["metrics", "curves"] {
                    let p = format!("{c}/{f}.parquet");
                    if at(&p).exists() {
                        files.push(p);
                    }
                }
                Some(Capped {
                    dir: c.to_string(),
                    metrics: read_parquet(&path)?,
                    curves: curves_of(&at(c))?,
                })
            }
            None => None,
        };
        let subset = match s.subset.as_deref() {
            Some(d) => {
                let sub = ResultsTables::load(&at(d), study.alpha())?;
                let here: std::collections::BTreeSet<&str> = results
                    .metrics
                    .iter()
                    .map(|r| r.key.run_id.as_str())
                    .collect();
                let foreign: Vec<&str> = sub
                    .metrics
                    .iter()
                    .map(|r| r.key.run_id.as_str())
                    .filter(|id| !here.contains(id))
                    .collect();
                if let Some(first) = foreign.first() {
                    return Err(input_error(
                        &at(d),
                        format!(
                            "not a part of {}: {} of its metrics rows are of runs not there, first {first}",
                            s.results,
                            foreign.len()
                        ),
                    ));
                }
                files.extend(
                    std::iter::once("metrics")
                        .chain(crate::verdict::TABLE_FILES.iter().copied())
                        .map(|n| format!("{d}/{n}.parquet"))
                        .filter(|p| at(p).exists()),
                );
                let claims = claims(&sub, &study);
                Some(Subset {
                    dir: d.to_string(),
                    results: sub,
                    claims,
                })
            }
            None => None,
        };
        files.push(s.study.clone());
        let claims = claims(&results, &study);
        let runs = run_summaries(&results.metrics, curves.as_deref());
        Ok(Self {
            root: root.to_path_buf(),
            sources,
            results,
            curves,
            run_list,
            sweep_cap,
            trained_by,
            capped,
            subset,
            study,
            claims,
            runs,
            files,
        })
    }

    /// `path` (from the root) relative to the page's directory, with forward slashes.
    pub fn rel(&self, path: &str) -> String {
        let page = Path::new(&self.sources.page);
        relative(path, page.parent().and_then(Path::to_str).unwrap_or(""))
    }

    /// Whether `path` (from the root) exists.
    pub fn exists(&self, path: &str) -> bool {
        self.root.join(path).exists()
    }

    /// The sweep's update cap and where it comes from: the sweep file if given, else the last
    /// update of the `done` runs when they agree, else unknown.
    pub fn update_cap(&self) -> (Option<u64>, String) {
        if let Some((cap, from)) = &self.sweep_cap {
            return (Some(*cap), format!("{cap} updates ({from})"));
        }
        let observed = self.done_last_updates();
        match observed.as_slice() {
            [one] => (
                Some(*one),
                format!(
                    "{one} updates (the last update of every run that reached it; no sweep file given)"
                ),
            ),
            _ => (
                None,
                "unknown (no sweep file given and no single last update among the `done` runs)"
                    .to_string(),
            ),
        }
    }

    /// The distinct last updates of the `done` runs, ascending.
    pub fn done_last_updates(&self) -> Vec<u64> {
        let mut v: Vec<u64> = self
            .runs
            .iter()
            .filter(|r| r.status == RunStatus::Done)
            .filter_map(|r| r.last_update.map(|u| u as u64))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }
}

/// `path` relative to the directory `from`, both from the same root, with forward slashes.
pub(crate) fn relative(path: &str, from: &str) -> String {
    // Lexically normalised components: `.` dropped, `..` taking back the one before it.
    let components = |s: &'_ str| -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for c in s.split('/').filter(|c| !c.is_empty() && *c != ".") {
            if c == ".." && out.last().is_some_and(|l| l != "..") {
                out.pop();
            } else {
                out.push(c.to_string());
            }
        }
        out
    };
    let (p, f) = (components(path), components(from));
    let common = p.iter().zip(&f).take_while(|(a, b)| a == b).count();
    let parts: Vec<&str> = std::iter::repeat_n("..", f.len() - common)
        .chain(p[common..].iter().map(String::as_str))
        .collect();
    if parts.is_empty() {
        ".".to_string()
    } else {
        parts.join("/")
    }
}

#[cfg(test)]
mod tests {
    use super::relative;

    #[test]
    fn relative_paths_as_the_page_links_them() {
        assert_eq!(
            relative("results/reduced_5000", "docs"),
            "../results/reduced_5000"
        );
        assert_eq!(
            relative("docs/study_numbers.toml", "docs"),
            "study_numbers.toml"
        );
        assert_eq!(relative("/tmp/a/b/x.md", "/tmp/a/c"), "../b/x.md");
        assert_eq!(relative("/w/r/../s/f", "/w/docs/."), "../s/f");
    }
}
