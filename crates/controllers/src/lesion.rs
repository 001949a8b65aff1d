//! Lesions for evaluation (docs/protocol.md §2, "Lesion"): of a hemisphere (the study's) and of
//! the communication channel (an analysis beyond the study, docs/channel.md).
//!
//! A lesion is a runtime mask, not a change to the weights. Lesioning hemisphere L multiplies by
//! zero both L's outgoing communication (the message W_{L→R} h_L reaching R) and L's motor
//! contribution W_L h_L; R likewise. The lesioned hemisphere still runs (it still receives the
//! other's messages), it just cannot act or speak. Cutting the channel zeroes the messages of one
//! direction or of both, and leaves both motor contributions intact. Only the bilateral models have
//! hemispheres, and only the bilateral model with the channel has a channel to cut.

use std::fmt;
use std::str::FromStr;

/// What is silenced at evaluation time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Lesion {
    /// Intact model.
    #[default]
    None,
    /// The left hemisphere's motor contribution and outgoing message are zeroed.
    Left,
    /// The right hemisphere's motor contribution and outgoing message are zeroed.
    Right,
    /// Both directions' messages are zeroed; both hemispheres still act.
    ChannelCut,
    /// The message W_{L→R} h_L that the left hemisphere sends to the right is zeroed.
    ChannelCutLeftToRight,
    /// The message W_{R→L} h_R that the right hemisphere sends to the left is zeroed.
    ChannelCutRightToLeft,
}

impl Lesion {
    /// All lesions, in the order of the `lesion` column.
    pub const ALL: [Lesion; 6] = [
        Lesion::None,
        Lesion::Left,
        Lesion::Right,
        Lesion::ChannelCut,
        Lesion::ChannelCutLeftToRight,
        Lesion::ChannelCutRightToLeft,
    ];

    /// The study's lesions (intact and each hemisphere), evaluated for every bilateral run.
    pub const HEMISPHERE: [Lesion; 3] = [Lesion::None, Lesion::Left, Lesion::Right];

    /// The channel lesions (of the channel analyses), defined for the model with the channel.
    pub const CHANNEL: [Lesion; 3] = [
        Lesion::ChannelCut,
        Lesion::ChannelCutLeftToRight,
        Lesion::ChannelCutRightToLeft,
    ];

    /// Whether the left hemisphere's motor contribution W_L h_L reaches the readout.
    pub fn left_acts(self) -> bool {
        self != Lesion::Left
    }

    /// Whether the right hemisphere's motor contribution W_R h_R reaches the readout.
    pub fn right_acts(self) -> bool {
        self != Lesion::Right
    }

    /// Whether the message W_{L→R} h_L reaches the right hemisphere.
    pub fn left_to_right_open(self) -> bool {
        !matches!(
            self,
            Lesion::Left | Lesion::ChannelCut | Lesion::ChannelCutLeftToRight
        )
    }

    /// Whether the message W_{R→L} h_R reaches the left hemisphere.
    pub fn right_to_left_open(self) -> bool {
        !matches!(
            self,
            Lesion::Right | Lesion::ChannelCut | Lesion::ChannelCutRightToLeft
        )
    }

    /// Whether this lesion cuts the channel without silencing a hemisphere.
    pub fn is_channel(self) -> bool {
        Lesion::CHANNEL.contains(&self)
    }

    /// The spelling used in configs and result tables: `none`, `left`, `right`, `channel_cut`,
    /// `channel_cut_left_to_right`, `channel_cut_right_to_left`.
    pub fn as_str(self) -> &'static str {
        match self {
            Lesion::None => "none",
            Lesion::Left => "left",
            Lesion::Right => "right",
            Lesion::ChannelCut => "channel_cut",
            Lesion::ChannelCutLeftToRight => "channel_cut_left_to_right",
            Lesion::ChannelCutRightToLeft => "channel_cut_right_to_left",
        }
    }
}

impl fmt::Display for Lesion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A spelling that names no lesion.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownLesion(pub String);

impl fmt::Display for UnknownLesion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = Lesion::ALL.iter().map(|l| l.as_str()).collect();
        write!(
            f,
            "cannot parse `{}` as a lesion: expected one of {}",
            self.0,
            names.join(", ")
        )
    }
}

impl std::error::Error for UnknownLesion {}

impl FromStr for Lesion {
    type Err = UnknownLesion;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Lesion::ALL
            .into_iter()
            .find(|l| l.as_str() == s)
            .ok_or_else(|| UnknownLesion(s.to_string()))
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
        assert!(Lesion::Right.left_acts() && !Lesion::Right.right_acts());
        assert!(!Lesion::Left.left_acts() && Lesion::Left.right_acts());
        assert!(Lesion::None.left_acts() && Lesion::None.right_acts());
        // A hemisphere lesion silences its outgoing message too; a channel lesion no motor output.
        assert!(!Lesion::Left.left_to_right_open() && Lesion::Left.right_to_left_open());
        assert!(!Lesion::Right.right_to_left_open() && Lesion::Right.left_to_right_open());
        for l in Lesion::CHANNEL {
            assert!(l.left_acts() && l.right_acts() && l.is_channel(), "{l}");
        }
        let open = |l: Lesion| (l.left_to_right_open(), l.right_to_left_open());
        assert_eq!(open(Lesion::None), (true, true));
        assert_eq!(open(Lesion::ChannelCut), (false, false));
        assert_eq!(open(Lesion::ChannelCutLeftToRight), (false, true));
        assert_eq!(open(Lesion::ChannelCutRightToLeft), (true, false));
        assert_eq!(
            "channel_cut_left_to_right".parse::<Lesion>().unwrap(),
            Lesion::ChannelCutLeftToRight
        );
    }
}
