//! The run configuration of docs/protocol.md (every key, its default and allowed range), run ids,
//! sweep files, the run's seeded generators, and a run's directory layout with atomic writes. Shared by `trainer` (which trains a run) and `analysis` (which must know which runs
//! a sweep expects), so neither owns the other's vocabulary.

mod config;
mod error;
mod layout;
mod report;
mod rng;
mod run_id;
mod settings;
mod sweep;

pub use config::{
    apply_override, key_names, load_table, parse_table, read_config_text, LossNormalization,
    RunConfig, DEFAULT_DELAY_STEPS, MAX_CONFIG_BYTES,
};
pub use error::ConfigError;
pub use layout::{
    atomic_write, atomic_write_with, create_temporary, sync_dir, temporary_path, RunPaths,
    RunStatus,
};
pub use report::error_chain;
pub use rng::{
    evaluation_generators, evaluation_streams, generator, RngState, RngStream,
    EVALUATION_DRAW_STREAM_BASE,
};
pub use run_id::fnv1a_64;
pub use sweep::{SweepRun, SweepSpec};
