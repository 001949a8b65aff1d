//! How the generated text writes what it shows: [`number`], the one number format (significant
//! digits as `%g`, and the unit-bound percent, percentage points and grid values), and
//! [`markdown`], the one Markdown table. The table files (`table`) and the pages (`report`) write
//! every number and every table through these two.

pub(crate) mod markdown;
pub(crate) mod number;

pub(crate) use markdown::MdTable;
