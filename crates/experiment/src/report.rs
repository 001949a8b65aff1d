//! How the binaries show an error to a user: its message and then each cause's, once, joined by
//! `: ` on one line, never a backtrace.
//!
//! The crates' error types name their source through `#[source]` and leave it out of their own
//! message, so walking the chain prints every cause once. A cause from another crate whose message
//! already repeats its own source's (a common pattern) would print that text twice; such a repeat
//! (a cause whose message the line already ends with) is skipped.

use std::error::Error;

/// `error`'s message followed by each of its causes' (see the module docs).
pub fn error_chain(error: &(dyn Error + 'static)) -> String {
    let mut line = error.to_string();
    let mut cause = error.source();
    while let Some(e) = cause {
        let text = e.to_string();
        if !text.is_empty() && !line.ends_with(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = e.source();
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("cannot read {path}")]
    struct Outer {
        path: String,
        #[source]
        source: std::io::Error,
    }

    #[derive(Debug, thiserror::Error)]
    #[error("wrapped: {source}")]
    struct Repeating {
        #[source]
        source: std::io::Error,
    }

    #[test]
    fn each_cause_prints_once() {
        let os = || std::io::Error::from(std::io::ErrorKind::NotFound);
        let outer = Outer {
            path: "a/config.toml".to_string(),
            source: os(),
        };
        assert_eq!(
            error_chain(&outer),
            format!("cannot read a/config.toml: {}", os())
        );
        let repeating = Repeating { source: os() };
        assert_eq!(error_chain(&repeating), format!("wrapped: {}", os()));
        assert_eq!(error_chain(&os()), os().to_string());
    }
}
