//! The generated pages: docs/reproduction.md, docs/sensitivity.md, docs/channel.md and
//! docs/regime.md. Each page is one module that renders numbers computed elsewhere (the verdicts
//! and their evidence, the tables, the channel summary, the sensitivity tables, the regime runs
//! and the open-loop table) and every number goes through the one format
//! (`crate::text::number`) and every table through the one Markdown table
//! (`crate::text::MdTable`). The study's numbers come from `crate::study::Study`, the one reader
//! of `docs/study_numbers.toml`. `pages.rs` lists the pages and is `analysis report`: it judges
//! the verdicts, then renders every page.

mod bottleneck;
mod channel;
mod error;
mod pages;
mod regime;
mod reproduction;
mod sensitivity;

pub use channel::channel_markdown;
pub(crate) use error::read_text;
pub use error::ReportError;
pub use pages::{render_page, report, Outcome, Page, PAGES, STUDY, VERDICT_SETS};
pub use reproduction::{render_reproduction, Sources};
pub use sensitivity::{render_sensitivity, sensitivity_markdown, ReportInputs};
