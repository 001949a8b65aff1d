//! Hemisphere lesions for evaluation (docs/protocol.md §2, "Lesion").
//!
//! A lesion is a runtime mask, not a change to the weights: lesioning L multiplies by zero both
//! L's outgoing communication (the message W_{L→R} h_L reaching R) and L's motor contribution
//! W_L h_L; R likewise. The lesioned hemisphere still runs (it still receives the other's
//! messages), it just cannot act or speak. Only the bilateral models have hemispheres.

use std::fmt;
use std::str::FromStr;

/// Which hemisphere, if any, is silenced at evaluation time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Lesion {
    /// Intact model.
    #[default]
    None,
    /// The left hemisphere's motor contribution and outgoing message are zeroed.
    Left,
    /// The right hemisphere's motor contribution and outgoing message are zeroed.
    Right,
}

impl Lesion {
    /// All lesions, in the order of the evaluation table's `lesion` column.
    pub const ALL: [Lesion; 3] = [Lesion::None, Lesion::Left, Lesion::Right];

    /// Whether the left hemisphere may act and speak under this lesion.
    pub fn left_active(self) -> bool {
        self != Lesion::Left
    }

    /// Whether the right hemisphere may act and speak under this lesion.
    pub fn right_active(self) -> bool {
        self != Lesion::Right
    }

    /// The spelling used in configs and result tables: `none`, `left`, `right`.
    pub fn as_str(self) -> &'static str {
        match self {
            Lesion::None => "none",
            Lesion::Left => "left",
            Lesion::Right => "right",
        }
    }
}

impl fmt::Display for Lesion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A spelling that names no lesion (expected `none`, `left` or `right`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownLesion(pub String);

impl fmt::Display for UnknownLesion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cannot parse `{}` as a lesion: expected one of none, left, right",
            self.0
        )
    }
}

impl std::error::Error for UnknownLesion {}

impl FromStr for Lesion {
    type Err = UnknownLesion;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "none" => Ok(Lesion::None),
            "left" => Ok(Lesion::Left),
            "right" => Ok(Lesion::Right),
            other => Err(UnknownLesion(other.to_string())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lesion_round_trips_through_its_spelling() {
        for l in Lesion::ALL {
            assert_eq!(l.to_string().parse::<Lesion>().unwrap(), l);
        }
        assert_eq!("left".parse::<Lesion>().unwrap(), Lesion::Left);
        assert!("Left".parse::<Lesion>().is_err());
        assert!("".parse::<Lesion>().is_err());
        assert!(Lesion::Right.left_active() && !Lesion::Right.right_active());
        assert!(!Lesion::Left.left_active() && Lesion::Left.right_active());
        assert!(Lesion::None.left_active() && Lesion::None.right_active());
    }
}
