//! Helpers shared by the benches: their common options, the protocol's config for a model,
//! medians, peak memory and on-CPU time (Linux `/proc`).

use anyhow::Result;
use controllers::ModelSpec;
use experiment::RunConfig;

/// The options every bench takes: the model, its delay and the tensor thread count.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// `monolithic`, `bilateral` or `bilateral_cc`.
    #[arg(long, default_value = "bilateral_cc",
        value_parser = clap::builder::PossibleValuesParser::new(ModelSpec::NAMES.iter().copied()))]
    pub model: String,
    /// Channel delay δ in steps (bilateral_cc only; ignored for the other models).
    #[arg(long, default_value_t = experiment::DEFAULT_DELAY_STEPS)]
    pub delay: usize,
    /// CPU threads for tensor ops.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: u16,
    /// Appended by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

impl BenchArgs {
    /// Sets `RAYON_NUM_THREADS` to `--threads`; call it before any tensor op (candle reads it for
    /// its matmul parallelism, rayon for its pool).
    pub fn set_threads(&self) {
        std::env::set_var("RAYON_NUM_THREADS", self.threads.to_string());
    }

    /// The protocol's default run config with `--model` (and `--delay` for the channel model,
    /// and `batch_size` when given), validated as a config file would be.
    pub fn config(&self, batch: Option<usize>, origin: &str) -> Result<RunConfig> {
        let mut table = toml::Table::new();
        if let Some(batch) = batch {
            table.insert("batch_size".into(), toml::Value::Integer(batch as i64));
        }
        table.insert("model".into(), self.model.as_str().into());
        if self.model == "bilateral_cc" {
            table.insert(
                "delay_steps".into(),
                toml::Value::Integer(self.delay as i64),
            );
        }
        Ok(RunConfig::from_table(&table, origin)?)
    }

    /// The start of a bench's summary line, as the anchors print it: `model=… delay=… threads=…`
    /// (`delay=none` for the models without the channel).
    pub fn summary(&self, config: &RunConfig) -> String {
        let delay = config
            .model
            .delay_steps()
            .map_or_else(|| "none".to_string(), |d| d.to_string());
        format!(
            "model={} delay={delay} threads={}",
            config.model.name(),
            self.threads
        )
    }
}

/// Prints the line `peak_rss_mib=<MiB>` (or `peak_rss_mib=unavailable`).
pub fn print_peak_rss() {
    match peak_rss_mib() {
        Some(mib) => println!("peak_rss_mib={mib:.1}"),
        None => println!("peak_rss_mib=unavailable"),
    }
}

/// Peak resident set of this process in MiB (`VmHWM`), if available.
fn peak_rss_mib() -> Option<f64> {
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
