//! The one Markdown table of every generated page and table file.
//!
//! ```text
//! | column | our SR |
//! |:---|---:|
//! | Monolithic | 94.46 % |
//! ```
//! Cells are written as given (already formatted by [`super::number`]); each line ends in `|`.

/// A column's alignment: `:---` or `---:`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// `:---`
    Left,
    /// `---:`
    Right,
}

/// A Markdown table: a header row, an alignment per column, the body rows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MdTable {
    header: Vec<String>,
    align: Vec<Align>,
    rows: Vec<Vec<String>>,
}

impl MdTable {
    /// A table with these column labels, the first left-aligned and the others right-aligned.
    pub fn new<S: AsRef<str>>(header: &[S]) -> Self {
        let align = (0..header.len())
            .map(|i| if i == 0 { Align::Left } else { Align::Right })
            .collect();
        Self {
            header: header.iter().map(|h| h.as_ref().to_string()).collect(),
            align,
            rows: Vec::new(),
        }
    }

    /// The alignments as one letter per column, `l` or `r` (e.g. `"lrrl"`).
    ///
    /// # Panics
    /// When `spec` does not have one `l` or `r` per column (a bug in the page, not in its data).
    pub fn align(mut self, spec: &str) -> Self {
        assert_eq!(
            spec.chars().count(),
            self.header.len(),
            "one alignment letter per column"
        );
        self.align = spec
            .chars()
            .map(|c| match c {
                'l' => Align::Left,
                'r' => Align::Right,
                other => panic!("alignment {other:?} is neither l nor r"),
            })
            .collect();
        self
    }

    /// Appends a body row.
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) {
        self.rows.push(cells.into_iter().map(Into::into).collect());
    }

    /// Appends body rows.
    pub fn rows<S: Into<String>, R: IntoIterator<Item = S>>(
        mut self,
        rows: impl IntoIterator<Item = R>,
    ) -> Self {
        for r in rows {
            self.row(r);
        }
        self
    }

    /// The table's lines, each ending in a line break.
    pub fn render(&self) -> String {
        let mut s = String::new();
        line(&mut s, &self.header);
        s.push('|');
        for a in &self.align {
            s.push_str(match a {
                Align::Left => ":---|",
                Align::Right => "---:|",
            });
        }
        s.push('\n');
        for r in &self.rows {
            line(&mut s, r);
        }
        s
    }
}

/// `| a | b |` and a line break.
fn line(s: &mut String, cells: &[String]) {
    s.push('|');
    for c in cells {
        s.push(' ');
        s.push_str(c);
        s.push_str(" |");
    }
    s.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_renders_header_rule_and_rows() {
        let mut t = MdTable::new(&["", "a", "b"]).align("llr");
        t.row(["(1)", "x", "2"]);
        assert_eq!(
            t.render(),
            "|  | a | b |\n|:---|:---|---:|\n| (1) | x | 2 |\n"
        );
        assert_eq!(
            MdTable::new(&["k", "n"]).render(),
            "| k | n |\n|:---|---:|\n"
        );
    }
}
