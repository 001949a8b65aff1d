//! The row axes of the evaluation files besides the run: the evaluation [`Condition`] (column
//! `condition`, with the reach radius and hold force of each) and the lesions a run's rows cover
//! ([`lesions_for`], column `lesion`).

use controllers::{Lesion, ModelSpec};

/// The in-distribution reach radius (m) and hold force std (N), defined once in the plant crate.
pub(crate) use plant::params::{HOLD_FORCE_STD_N, REACH_RADIUS_M};
/// Reach target radius of the `reach16` condition (m) [docs/protocol.md §5].
pub(crate) const REACH16_RADIUS_M: f64 = 0.16;
/// Hold endpoint-force std of `hold1.5`, `hold2`, `hold4` (N) [docs/protocol.md §5].
pub(crate) const HOLD_OOD_FORCE_STD_N: [f64; 3] = [1.5, 2.0, 4.0];

/// The lesions a run's evaluation covers, in row order: the study's three
/// ([`Lesion::HEMISPHERE`]) for bilateral models, `none` only for the monolithic one. (The channel
/// lesions belong to the channel analyses, not to `metrics.parquet`.)
pub fn lesions_for(model: ModelSpec) -> &'static [Lesion] {
    if model.is_bilateral() {
        &Lesion::HEMISPHERE
    } else {
        &Lesion::HEMISPHERE[..1]
    }
}

/// Position of `lesion` in [`Lesion::ALL`] (row order).
pub(crate) fn lesion_index(lesion: Lesion) -> usize {
    Lesion::ALL
        .iter()
        .position(|&l| l == lesion)
        .expect("Lesion::ALL lists every lesion")
}

/// Evaluation condition, column `condition` (docs/protocol.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Condition {
    /// In distribution: reach radius 0.08 m, hold σ 0.5 N; both rollouts. `"id"`.
    Id,
    /// Reach radius 0.16 m (threshold still 0.02 m); reach rollout only. `"reach16"`.
    Reach16,
    /// Hold σ = 1.5 N; hold rollout only. `"hold1.5"`.
    Hold1_5,
    /// Hold σ = 2 N; hold rollout only. `"hold2"`.
    Hold2,
    /// Hold σ = 4 N; hold rollout only. `"hold4"`.
    Hold4,
}

impl Condition {
    /// All conditions, in row order.
    pub const ALL: [Condition; 5] = [
        Condition::Id,
        Condition::Reach16,
        Condition::Hold1_5,
        Condition::Hold2,
        Condition::Hold4,
    ];

    /// The column value.
    pub fn as_str(self) -> &'static str {
        match self {
            Condition::Id => "id",
            Condition::Reach16 => "reach16",
            Condition::Hold1_5 => "hold1.5",
            Condition::Hold2 => "hold2",
            Condition::Hold4 => "hold4",
        }
    }

    /// Parses a column value.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.as_str() == s)
    }

    /// The condition whose rollout of `task` feeds this condition's row: itself if it has that
    /// rollout, else `id` (§5: `reach16` rows use `id`'s hold, hold rows use `id`'s reach).
    pub fn source_of(self, task: plant::Task) -> Condition {
        if self.has_rollout(task) {
            self
        } else {
            Condition::Id
        }
    }

    /// Whether this condition has its own rollout of `task`.
    pub fn has_rollout(self, task: plant::Task) -> bool {
        use plant::Task;
        match self {
            Condition::Id => true,
            Condition::Reach16 => task == Task::Reach,
            Condition::Hold1_5 | Condition::Hold2 | Condition::Hold4 => task == Task::Hold,
        }
    }

    /// Reach target radius of this condition's reach rollout (m), `None` if it has none.
    pub fn reach_radius_m(self) -> Option<f64> {
        match self {
            Condition::Id => Some(REACH_RADIUS_M),
            Condition::Reach16 => Some(REACH16_RADIUS_M),
            _ => None,
        }
    }

    /// Endpoint-force std of this condition's hold rollout (N), `None` if it has none.
    pub fn hold_force_std_n(self) -> Option<f64> {
        match self {
            Condition::Id => Some(HOLD_FORCE_STD_N),
            Condition::Reach16 => None,
            Condition::Hold1_5 => Some(HOLD_OOD_FORCE_STD_N[0]),
            Condition::Hold2 => Some(HOLD_OOD_FORCE_STD_N[1]),
            Condition::Hold4 => Some(HOLD_OOD_FORCE_STD_N[2]),
        }
    }
}
