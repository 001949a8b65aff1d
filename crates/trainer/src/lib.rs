//! Training of one run (PROTOCOL.md §3): losses, truncated BPTT, Adam with clipping, early
//! stopping, checkpoints and resume. The binary (`main.rs`) joins this with `analysis`.

pub mod lock;
pub mod loss;
pub mod optim;
