//! The task losses of docs/protocol.md §3, on a whole recorded trial (stacked over steps).
//!
//! With T steps, B trials, p the active hand, r the resting hand (world frame, m):
//! - positional term: (1/T) Σ_t mean_b (‖p − target‖ + w_rest ‖r − start_rest‖), distances
//!   √(dx² + dy² + 1e−12) so the gradient is finite at 0;
//! - energy E: mean over steps, the 12 muscles and trials of u² (u before noise);
//! - hold variance L_var: the active hand's population variance Var_t(x) + Var_t(y) within each
//!   10-step chunk (the last may be shorter), averaged over chunks and trials;
//! - L_reach = positional + λ E; L_hold = positional + λ_var L_var + λ E.
//!
//! Computing each term once from the stacked (T, B, ·) tensors costs a handful of ops per trial
//! instead of a handful per step.

use candle_core::{Result, Tensor, D};

/// Added under the square root of every distance (m²), so that its gradient is finite at 0.
pub const DISTANCE_EPSILON_M2: f64 = 1e-12;
/// Weight λ_var of the hold-variance term (m⁻¹) **[choice]**.
pub const HOLD_VARIANCE_WEIGHT_PER_M: f64 = 1000.0;
/// Steps per truncation chunk; also the hold-variance window **[paper: 10-step truncated BPTT]**.
pub const CHUNK_STEPS: usize = 10;

/// Euclidean distance over the last axis (length 2), √(dx² + dy² + 1e−12), in m.
/// `a`: (…, 2); `b`: broadcastable to `a`. Returns `a`'s shape without the last axis.
///
/// # Errors
/// Shape mismatches.
pub fn distance_m(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    a.broadcast_sub(b)?
        .sqr()?
        .sum(D::Minus1)?
        .affine(1.0, DISTANCE_EPSILON_M2)?
        .sqrt()
}

/// The positional term: mean over steps and trials of ‖active − goal‖ + w_rest ‖rest − rest_goal‖.
/// `active`, `rest`: (T, B, 2); `goal`, `rest_goal`: (B, 2). Returns a scalar in m.
///
/// # Errors
/// Shape mismatches.
pub fn positional_m(
    active: &Tensor,
    goal: &Tensor,
    rest: &Tensor,
    rest_goal: &Tensor,
    rest_hand_weight: f64,
) -> Result<Tensor> {
    let active_term = distance_m(active, goal)?.mean_all()?;
    if rest_hand_weight == 0.0 {
        return Ok(active_term);
    }
    let rest_term = distance_m(rest, rest_goal)?.mean_all()?;
    active_term + rest_term.affine(rest_hand_weight, 0.0)?
}

/// Energy E: the mean of u² over steps, muscles and trials. `commands`: (T, B, 12), before noise.
///
/// # Errors
/// Tensor op failures.
pub fn energy(commands: &Tensor) -> Result<Tensor> {
    commands.sqr()?.mean_all()
}

/// Population variance over axis 0 of `positions` (n, B, 2), summed over x and y: (B,) in m².
///
/// # Errors
/// Tensor op failures.
pub fn positional_variance_m2(positions: &Tensor) -> Result<Tensor> {
    let centred = positions.broadcast_sub(&positions.mean_keepdim(0)?)?;
    centred.sqr()?.mean(0)?.sum(D::Minus1)
}

/// L_var: Var_t(x) + Var_t(y) of `active` (T, B, 2) within each chunk of `chunk_steps` (the last
/// may be shorter), averaged over chunks and trials. Scalar, m².
///
/// # Errors
/// Tensor op failures.
pub fn chunked_variance_m2(active: &Tensor, chunk_steps: usize) -> Result<Tensor> {
    let steps = active.dim(0)?;
    let trials = active.dim(1)?;
    let full_chunks = steps / chunk_steps;
    let mut per_chunk = Vec::with_capacity(full_chunks + 1);
    if full_chunks > 0 {
        let whole = active.narrow(0, 0, full_chunks * chunk_steps)?.reshape((
            full_chunks,
            chunk_steps,
            trials,
            2,
        ))?;
        let centred = whole.broadcast_sub(&whole.mean_keepdim(1)?)?;
        // (chunks, B): variance per chunk and trial; summed over chunks here, divided below.
        per_chunk.push(centred.sqr()?.mean(1)?.sum(D::Minus1)?.sum(0)?);
    }
    let tail = steps - full_chunks * chunk_steps;
    if tail > 0 {
        per_chunk.push(positional_variance_m2(&active.narrow(
            0,
            full_chunks * chunk_steps,
            tail,
        )?)?);
    }
    let chunks = full_chunks + usize::from(tail > 0);
    let summed = match per_chunk.len() {
        1 => per_chunk.pop().expect("one chunk"),
        _ => (&per_chunk[0] + &per_chunk[1])?,
    };
    summed.mean_all()?.affine(1.0 / chunks as f64, 0.0)
}

/// The terms of one task's loss on one batch, as tensors (for backward) and their sum.
#[derive(Debug, Clone)]
pub struct TaskLoss {
    /// The loss the update minimises, before `loss_normalization` (scalar).
    pub total: Tensor,
    /// Positional term (m).
    pub positional_m: Tensor,
    /// Energy E (unweighted).
    pub energy: Tensor,
    /// L_var (m²), hold only.
    pub variance_m2: Option<Tensor>,
}

/// Which task a batch belongs to, for the loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossKind {
    /// L_reach = positional + λ E.
    Reach,
    /// L_hold = positional + λ_var L_var + λ E.
    Hold,
}

/// Weights of the loss terms that come from the config.
#[derive(Debug, Clone, Copy)]
pub struct LossWeights {
    /// λ (`energy_lambda`).
    pub energy_lambda: f64,
    /// w_rest (`rest_hand_weight`).
    pub rest_hand_weight: f64,
}

/// The loss of one recorded trial batch (docs/protocol.md §3). `active`, `rest`: (T, B, 2) world
/// hand positions over s_1 … s_T; `goal`, `rest_goal`: (B, 2); `commands`: (T, B, 12) before noise.
///
/// # Errors
/// Shape mismatches.
pub fn task_loss(
    kind: LossKind,
    weights: LossWeights,
    active: &Tensor,
    goal: &Tensor,
    rest: &Tensor,
    rest_goal: &Tensor,
    commands: &Tensor,
) -> Result<TaskLoss> {
    let positional = positional_m(active, goal, rest, rest_goal, weights.rest_hand_weight)?;
    let energy = energy(commands)?;
    let mut total = (&positional + energy.affine(weights.energy_lambda, 0.0)?)?;
    let variance = match kind {
        LossKind::Reach => None,
        LossKind::Hold => {
            let variance = chunked_variance_m2(active, CHUNK_STEPS)?;
            total = (total + variance.affine(HOLD_VARIANCE_WEIGHT_PER_M, 0.0)?)?;
            Some(variance)
        }
    };
    Ok(TaskLoss {
        total,
        positional_m: positional,
        energy,
        variance_m2: variance,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    fn tensor(values: &[f64], shape: &[usize]) -> Tensor {
        Tensor::from_slice(values, shape, &Device::Cpu).unwrap()
    }

    fn scalar(t: &Tensor) -> f64 {
        t.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap()
    }

    /// T = 2, B = 1: the active hand 3-4-5 away from its goal then on it; the resting hand 1 m off.
    #[test]
    fn positional_term_by_hand() {
        let active = tensor(&[3.0, 4.0, 0.0, 0.0], &[2, 1, 2]);
        let goal = tensor(&[0.0, 0.0], &[1, 2]);
        let rest = tensor(&[1.0, 0.0, 1.0, 0.0], &[2, 1, 2]);
        let rest_goal = tensor(&[0.0, 0.0], &[1, 2]);
        let value = scalar(&positional_m(&active, &goal, &rest, &rest_goal, 0.5).unwrap());
        // ((5 + 0.5) + (1e-6 + 0.5)) / 2, the 1e-6 being √1e-12.
        assert!((value - (5.5 + 0.5 + 1e-6) / 2.0).abs() < 1e-9, "{value}");
    }

    /// 12 steps, 1 trial, x = step index, y = 0: chunks [0..10) and [10, 11], variances
    /// (10² − 1)/12 = 8.25 and 0.25, mean 4.25.
    #[test]
    fn chunked_variance_by_hand() {
        let values: Vec<f64> = (0..12).flat_map(|t| [t as f64, 0.0]).collect();
        let active = tensor(&values, &[12, 1, 2]);
        let value = scalar(&chunked_variance_m2(&active, 10).unwrap());
        assert!((value - 4.25).abs() < 1e-12, "{value}");
        let exact = tensor(&values[..20], &[10, 1, 2]);
        assert!((scalar(&chunked_variance_m2(&exact, 10).unwrap()) - 8.25).abs() < 1e-12);
    }

    #[test]
    fn hold_loss_adds_the_weighted_terms() {
        let values: Vec<f64> = (0..10).flat_map(|t| [0.001 * t as f64, 0.0]).collect();
        let active = tensor(&values, &[10, 1, 2]);
        let zero = tensor(&[0.0, 0.0], &[1, 2]);
        let rest = tensor(&[0.0; 20], &[10, 1, 2]);
        let commands = tensor(&[0.5; 120], &[10, 1, 12]);
        let weights = LossWeights {
            energy_lambda: 0.1,
            rest_hand_weight: 1.0,
        };
        let loss =
            |kind| task_loss(kind, weights, &active, &zero, &rest, &zero, &commands).unwrap();
        let (hold, reach) = (loss(LossKind::Hold), loss(LossKind::Reach));
        let variance = 1e-6 * 8.25;
        let positional: f64 = (0..10)
            .map(|t| ((0.001 * t as f64).powi(2) + 1e-12).sqrt() + 1e-6)
            .sum::<f64>()
            / 10.0;
        assert!((scalar(&reach.total) - (positional + 0.1 * 0.25)).abs() < 1e-12);
        let expected = positional + 1000.0 * variance + 0.1 * 0.25;
        assert!((scalar(&hold.total) - expected).abs() < 1e-12);
        assert!((scalar(hold.variance_m2.as_ref().unwrap()) - variance).abs() < 1e-15);
    }
}
