//! Training of one run (docs/protocol.md §3): losses, truncated BPTT, Adam with clipping, early
//! stopping, checkpoints and resume. The binary (`main.rs`) is the thin entry point that joins
//! this with `analysis` and writes each run's results.

pub mod channel;
pub mod checkpoint;
pub mod early_stopping;
pub mod error;
pub mod finished;
pub mod integrity;
pub mod lock;
pub mod loss;
pub mod optim;
pub mod output;
pub mod preemption;
pub mod redraw;
pub mod run;
pub mod sweep;
pub mod train;

pub use error::TrainError;
pub use run::{run, ProgressMode, RunOptions, RunOutcome};
pub use train::Trainer;
