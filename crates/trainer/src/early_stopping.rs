//! Early stopping on the validation loss (docs/protocol.md §3).
//!
//! Best parameters are those with the lowest validation loss so far. Patience counts validations
//! since the loss last fell below 0.99 × the loss at the previous reset; training stops when the
//! count reaches `patience`.

use serde::{Deserialize, Serialize};

/// A validation loss must fall below this fraction of the loss at the previous reset to reset the
/// patience counter **[choice]**.
pub const IMPROVEMENT_FACTOR: f64 = 0.99;

/// What one validation means for training.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verdict {
    /// The loss is the lowest so far: keep these parameters as the best.
    pub is_best: bool,
    /// Patience is exhausted: stop training.
    pub stop: bool,
}

/// The early-stopping state, saved in checkpoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EarlyStopping {
    /// Validations allowed without sufficient improvement.
    pub patience: usize,
    /// Lowest validation loss so far (`None` before the first validation).
    pub best_loss: Option<f64>,
    /// Update at which `best_loss` was measured.
    pub best_update: Option<usize>,
    /// The loss at the last reset of the counter.
    pub reference_loss: Option<f64>,
    /// Validations since the last reset.
    pub validations_since_reset: usize,
}

impl EarlyStopping {
    /// A fresh state with the given patience.
    pub fn new(patience: usize) -> Self {
        Self {
            patience,
            best_loss: None,
            best_update: None,
            reference_loss: None,
            validations_since_reset: 0,
        }
    }

    /// Records the validation loss `loss` measured after `update` updates. The first validation
    /// sets the reference. A non-finite loss is never best and never resets the counter.
    pub fn observe(&mut self, update: usize, loss: f64) -> Verdict {
        let finite = loss.is_finite();
        let is_best = finite && self.best_loss.is_none_or(|best| loss < best);
        if is_best {
            self.best_loss = Some(loss);
            self.best_update = Some(update);
        }
        match self.reference_loss {
            None if finite => {
                self.reference_loss = Some(loss);
                self.validations_since_reset = 0;
            }
            Some(reference) if finite && loss < IMPROVEMENT_FACTOR * reference => {
                self.reference_loss = Some(loss);
                self.validations_since_reset = 0;
            }
            _ => self.validations_since_reset += 1,
        }
        Verdict {
            is_best,
            stop: self.validations_since_reset >= self.patience,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patience_counts_validations_without_a_one_percent_gain() {
        let mut stopping = EarlyStopping::new(3);
        let v = stopping.observe(0, 1.0);
        assert_eq!((v.is_best, v.stop), (true, false));
        // 0.995 is a new best but not 1% below the reference 1.0: the counter runs.
        let v = stopping.observe(50, 0.995);
        assert_eq!((v.is_best, v.stop), (true, false));
        assert_eq!(stopping.validations_since_reset, 1);
        // 0.98 < 0.99: reset, new reference 0.98.
        let v = stopping.observe(100, 0.98);
        assert_eq!((v.is_best, v.stop), (true, false));
        assert_eq!(stopping.validations_since_reset, 0);
        assert_eq!(stopping.reference_loss, Some(0.98));
        stopping.observe(150, 1.2);
        stopping.observe(200, 0.975);
        let v = stopping.observe(250, 0.99);
        assert_eq!((v.is_best, v.stop), (false, true));
        assert_eq!(stopping.best_loss, Some(0.975));
        assert_eq!(stopping.best_update, Some(200));
    }

    #[test]
    fn non_finite_losses_are_never_best() {
        let mut stopping = EarlyStopping::new(10);
        let v = stopping.observe(0, f64::NAN);
        assert!(!v.is_best);
        assert_eq!(stopping.best_loss, None);
        assert!(stopping.observe(50, 2.0).is_best);
    }
}
