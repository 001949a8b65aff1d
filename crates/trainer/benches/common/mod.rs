//! Helpers shared by the benches: the protocol's config for a model, medians, peak memory and
//! on-CPU time (Linux `/proc`).

use anyhow::Result;
use experiment::RunConfig;

/// The protocol's default run config with `model` (and `delay_steps` for the channel model, and
/// `batch_size` when given), validated as a config file would be.
pub fn bench_config(
    model: &str,
    delay: usize,
    batch: Option<usize>,
    origin: &str,
) -> Result<RunConfig> {
    let mut table = toml::Table::new();
    if let Some(batch) = batch {
        table.insert("batch_size".into(), toml::Value::Integer(batch as i64));
    }
    table.insert("model".into(), model.into());
    if model == "bilateral_cc" {
        table.insert("delay_steps".into(), toml::Value::Integer(delay as i64));
    }
    Ok(RunConfig::from_table(&table, origin)?)
}

/// Peak resident set of this process in MiB (`VmHWM`), if available.
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Nanoseconds this thread has spent on a CPU (Linux `schedstat`), if available.
#[allow(dead_code)] // used by the update bench only
pub fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// The median of `v` (mean of the two middle values for an even count).
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}
