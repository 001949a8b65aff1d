//! The generated pages: docs/channel.md, docs/sensitivity.md. Each page is one module that renders
//! numbers computed elsewhere (the channel summary, the sensitivity tables) and computes none;
//! every number goes through the one format (`crate::text::number`) and every table through the
//! one Markdown table (`crate::text::MdTable`). The study's numbers come from `crate::study::Study`,
//! the one reader of `docs/study_numbers.toml`.

mod channel;
mod error;
mod sensitivity;

pub use channel::channel_markdown;
pub use error::ReportError;
pub use sensitivity::{render_sensitivity, sensitivity_markdown, ReportInputs};
