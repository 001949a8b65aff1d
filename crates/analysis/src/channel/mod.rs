//! The channel analyses of a trained bilateral controller with the channel (docs/channel.md):
//! evaluation-only, on the run's own evaluation sets and draws (common random numbers with its
//! `metrics.parquet`).
//!
//! - **Lesions**: the channel cut in both directions and in each one ([`Lesion::CHANNEL`]), every
//!   condition, beside the intact model (`none`), as [`ChannelRow`]s of analysis `lesion`.
//! - **Delay mismatch**: the same parameters with the channel's lag set to max(δ', 1) for each
//!   δ' of [`CHANNEL_EVAL_DELAYS`], `id` condition (analysis `delay`).
//! - **Noisy link**: Gaussian noise on each message element with std a multiple
//!   ([`LINK_NOISE_MULTIPLES`]) of that element's RMS over the intact `id` rollouts (steps t ≥ ℓ,
//!   reach and hold pooled), `id` condition (analysis `link_noise`); the noise has its own
//!   generators (`RngStream::LinkNoiseReach`, `LinkNoiseHold`), the same for every multiple.
//! - **Probe**: ridge regressions on the messages each hemisphere reads ([`probe`], [`PROBE_QUANTITIES`]).
//!
//! - `probe.rs`: the ridge probe and its held-out R².
//! - `summary.rs`: the numbers docs/channel.md shows, from the Parquet rows (rendered by
//!   `crate::report`).

mod probe;
pub(crate) mod summary;

use candle_core::{DType, Tensor};
use closed_loop::{EvaluationSettings, LinkNoise, Trajectory};
use controllers::{Controller, Lesion};
use experiment::{generator, RngStream};
use plant::{Task, TrialBatch};

use crate::error::EvaluationError;
use crate::evaluate::{evaluation_trials, rollout_record};
use crate::record::RolloutRecord;
use crate::schema::{ChannelAnalysis, ChannelRow, Condition, MetricsRow, ProbeRow, RunInfo};
use probe::ProbeData;

/// The delays δ' (steps of 10 ms) the channel's lag is set to at inference (lag max(δ', 1)).
pub const CHANNEL_EVAL_DELAYS: [usize; 4] = [0, 5, 10, 20];

/// Link-noise std as multiples of each message element's RMS.
pub const LINK_NOISE_MULTIPLES: [f64; 3] = [0.1, 0.3, 1.0];

/// The probe's quantities, regressed on the messages one hemisphere reads at step t (t ≥ ℓ) of
/// the intact `id` rollouts (see docs/channel.md for what each says):
/// - `active_target_offset_m` (2): the active hand's target minus its start, reach trials only;
/// - `left_active` (1): 1 when the left hand is the active one, else 0, reach and hold trials;
/// - `sender_contribution` (12): the sending hemisphere's motor contribution (W h, logit units) at
///   the step it sent the message, t − ℓ, reach and hold trials;
/// - `active_hand_velocity_m_s` (2): the active hand's velocity in s_t, the state the plant is in
///   when the message is read, reach and hold trials.
pub const PROBE_QUANTITIES: [(&str, usize); 4] = [
    ("active_target_offset_m", 2),
    ("left_active", 1),
    ("sender_contribution", 12),
    ("active_hand_velocity_m_s", 2),
];

/// The run a channel analysis is of.
#[derive(Debug, Clone)]
pub struct ChannelRun {
    /// Its identity and status.
    pub run: RunInfo,
    /// Its evaluation settings (its own seed, noise, senses, force sampling).
    pub settings: EvaluationSettings,
    /// The config's movement-variance scale.
    pub movement_variance_scale: f64,
    /// Whether its parameters matched their checksum.
    pub parameters_verified: bool,
}

/// The rows of one run's channel analyses.
#[derive(Debug, Clone, Default)]
pub struct ChannelResults {
    /// `channel.parquet` rows.
    pub rows: Vec<ChannelRow>,
    /// `channel_probe.parquet` rows.
    pub probes: Vec<ProbeRow>,
}

/// One evaluation rollout and its trials.
struct Rollout {
    trials: TrialBatch,
    trajectory: Trajectory,
}

fn rollout(
    controller: &dyn Controller,
    task: Task,
    condition: Condition,
    lesion: Lesion,
    settings: &EvaluationSettings,
    link: Option<&mut LinkNoise>,
) -> Result<Rollout, EvaluationError> {
    let (trials, mut rng) = evaluation_trials(
        task,
        condition,
        settings,
        controller.device(),
        controller.dtype(),
    )?;
    let loop_settings = settings.loop_settings(lesion);
    let trajectory = match link {
        None => closed_loop::run(controller, &trials, &loop_settings, &mut rng)?,
        Some(link) => {
            closed_loop::run_on_noisy_link(controller, &trials, &loop_settings, &mut rng, link)?
        }
    };
    Ok(Rollout { trials, trajectory })
}

impl Rollout {
    fn record(&self) -> Result<RolloutRecord, EvaluationError> {
        rollout_record(self.trials.kind, &self.trials, &self.trajectory)
    }
}

/// Runs every channel analysis of `run` on `controller` (the run's own model with its best
/// parameters). `at_delay(δ')` returns the same parameters in the model with the channel's lag
/// max(δ', 1).
///
/// # Errors
/// [`EvaluationError::NoChannel`] for a model without the channel; rollout, metric and model errors.
pub fn analyse_channel(
    controller: &dyn Controller,
    at_delay: &mut dyn FnMut(usize) -> Result<Box<dyn Controller>, String>,
    run: &ChannelRun,
) -> Result<ChannelResults, EvaluationError> {
    let key = &run.run.key;
    let Some(own_delay) = key.model.delay_steps() else {
        return Err(EvaluationError::NoChannel {
            run_id: key.run_id.clone(),
            model: key.model,
        });
    };
    let lag = key.model.channel_lag().expect("a channel model has a lag");
    let settings = &run.settings;
    let mut out = ChannelResults::default();
    let row = |analysis, setting: String, delay: usize, metrics: MetricsRow| ChannelRow {
        analysis,
        setting,
        eval_delay_steps: delay as u32,
        link_noise_multiple: None,
        link_rms_to_left: None,
        link_rms_to_right: None,
        parameters_verified: run.parameters_verified,
        metrics,
    };

    // Lesions: the intact model and the three cuts, every condition.
    let mut intact = None;
    for lesion in std::iter::once(Lesion::None).chain(Lesion::CHANNEL) {
        let mut reach = Vec::new();
        let mut hold = Vec::new();
        for condition in Condition::ALL {
            if condition.has_rollout(Task::Reach) {
                let r = rollout(controller, Task::Reach, condition, lesion, settings, None)?;
                reach.push((condition, r.record()?, r));
            }
            if condition.has_rollout(Task::Hold) {
                let r = rollout(controller, Task::Hold, condition, lesion, settings, None)?;
                hold.push((condition, r.record()?, r));
            }
        }
        let find = |set: &[(Condition, RolloutRecord, Rollout)], c: Condition| {
            set.iter()
                .position(|(sc, _, _)| *sc == c)
                .expect("every source condition was rolled out")
        };
        for condition in Condition::ALL {
            let ri = find(&reach, condition.source_of(Task::Reach));
            let hi = find(&hold, condition.source_of(Task::Hold));
            let metrics = crate::schema::metrics_of(
                &run.run,
                condition,
                lesion,
                &reach[ri].1,
                &hold[hi].1,
                run.movement_variance_scale,
                condition == Condition::Id,
            )?;
            out.rows.push(row(
                ChannelAnalysis::Lesion,
                lesion.as_str().to_string(),
                own_delay,
                metrics,
            ));
        }
        if lesion == Lesion::None {
            let ri = find(&reach, Condition::Id);
            let hi = find(&hold, Condition::Id);
            intact = Some((reach.swap_remove(ri).2, hold.swap_remove(hi).2));
        }
    }
    let (reach_id, hold_id) = intact.expect("the intact model is analysed first");

    // Delay mismatch: the same parameters at each δ'.
    for delay in CHANNEL_EVAL_DELAYS {
        let model = at_delay(delay).map_err(|message| EvaluationError::Model {
            delay_steps: delay,
            message,
        })?;
        let metrics = id_metrics(model.as_ref(), run, Lesion::None, None)?;
        out.rows.push(row(
            ChannelAnalysis::Delay,
            delay.to_string(),
            delay,
            metrics,
        ));
    }

    // Noisy link: std per element a multiple of its RMS over the intact id rollouts.
    let (rms_left, rms_right) = message_rms(&[&reach_id, &hold_id], lag)?;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for multiple in LINK_NOISE_MULTIPLES {
        let scaled = |v: &[f64]| v.iter().map(|r| multiple * r).collect::<Vec<_>>();
        let links = [RngStream::LinkNoiseReach, RngStream::LinkNoiseHold].map(|stream| {
            LinkNoise::new(
                scaled(&rms_left),
                scaled(&rms_right),
                generator(settings.seed, stream),
            )
        });
        let [reach_link, hold_link] = links;
        let metrics = id_metrics(
            controller,
            run,
            Lesion::None,
            Some((reach_link?, hold_link?)),
        )?;
        out.rows.push(ChannelRow {
            link_noise_multiple: Some(multiple),
            link_rms_to_left: Some(mean(&rms_left)),
            link_rms_to_right: Some(mean(&rms_right)),
            ..row(
                ChannelAnalysis::LinkNoise,
                format!("{multiple}"),
                own_delay,
                metrics,
            )
        });
    }

    // The probe.
    for (direction, data) in probe_data(&reach_id, &hold_id, lag)? {
        for ((quantity, dims), d) in PROBE_QUANTITIES.iter().zip(data) {
            let score = d.fit_and_score();
            out.probes.push(ProbeRow {
                key: key.clone(),
                direction: direction.to_string(),
                quantity: quantity.to_string(),
                dims: *dims as u32,
                train_samples: score.train_samples,
                test_samples: score.test_samples,
                r2: score.r2,
                parameters_verified: run.parameters_verified,
            });
        }
    }
    Ok(out)
}

/// The `id` row of `controller` under `lesion`, with link noise for (reach, hold) if given.
fn id_metrics(
    controller: &dyn Controller,
    run: &ChannelRun,
    lesion: Lesion,
    links: Option<(LinkNoise, LinkNoise)>,
) -> Result<MetricsRow, EvaluationError> {
    let (mut reach_link, mut hold_link) = match links {
        Some((r, h)) => (Some(r), Some(h)),
        None => (None, None),
    };
    let s = &run.settings;
    let reach = rollout(
        controller,
        Task::Reach,
        Condition::Id,
        lesion,
        s,
        reach_link.as_mut(),
    )?;
    let hold = rollout(
        controller,
        Task::Hold,
        Condition::Id,
        lesion,
        s,
        hold_link.as_mut(),
    )?;
    Ok(crate::schema::metrics_of(
        &run.run,
        Condition::Id,
        lesion,
        &reach.record()?,
        &hold.record()?,
        run.movement_variance_scale,
        true,
    )?)
}

/// A (T, B, n) tensor on the host as f64, row-major.
fn host(t: &Tensor) -> candle_core::Result<Vec<f64>> {
    t.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()
}

fn messages(r: &Rollout) -> Result<(Vec<f64>, Vec<f64>, usize), EvaluationError> {
    let (l, r_) = r
        .trajectory
        .details
        .as_ref()
        .and_then(|d| d.messages.as_ref())
        .expect("evaluation rollouts of a channel model record messages");
    let width = l.dims()[2];
    Ok((host(l)?, host(r_)?, width))
}

/// Per-element RMS of c_L and of c_R over the rollouts' steps t ≥ `lag` and trials.
fn message_rms(rollouts: &[&Rollout], lag: usize) -> Result<(Vec<f64>, Vec<f64>), EvaluationError> {
    let mut sums: Option<(Vec<f64>, Vec<f64>)> = None;
    let mut count = 0usize;
    for r in rollouts {
        let (l, rr, w) = messages(r)?;
        let (batch, steps) = (r.trials.batch, r.trials.steps);
        let (sl, sr) = sums.get_or_insert_with(|| (vec![0.0; w], vec![0.0; w]));
        for t in lag..steps {
            for b in 0..batch {
                let at = (t * batch + b) * w;
                for i in 0..w {
                    sl[i] += l[at + i] * l[at + i];
                    sr[i] += rr[at + i] * rr[at + i];
                }
            }
        }
        count += batch * steps.saturating_sub(lag);
    }
    let (sl, sr) = sums.unwrap_or_default();
    let rms = |v: Vec<f64>| -> Vec<f64> {
        v.into_iter()
            .map(|s| (s / count.max(1) as f64).sqrt())
            .collect()
    };
    Ok((rms(sl), rms(sr)))
}

/// The probe's samples for each direction, one [`ProbeData`] per [`PROBE_QUANTITIES`] entry.
fn probe_data(
    reach: &Rollout,
    hold: &Rollout,
    lag: usize,
) -> Result<Vec<(&'static str, Vec<ProbeData>)>, EvaluationError> {
    let mut out = Vec::new();
    for (direction, to_left) in [("to_left", true), ("to_right", false)] {
        let mut data: Vec<ProbeData> = Vec::new();
        for (r, trial_offset) in [(reach, 0usize), (hold, reach.trials.batch)] {
            let (ml, mr, w) = messages(r)?;
            if data.is_empty() {
                data = PROBE_QUANTITIES
                    .iter()
                    .map(|(_, d)| ProbeData::new(w, *d))
                    .collect();
            }
            let m = if to_left { &ml } else { &mr };
            let details = r.trajectory.details.as_ref().expect("details recorded");
            let (taps_l, taps_r) = details.taps.as_ref().expect("bilateral taps recorded");
            // The sender of c_L is the right hemisphere, of c_R the left.
            let sender = host(if to_left { taps_r } else { taps_l })?;
            let (vel_l, vel_r) = (
                host(&details.hand_velocities_m_s.0)?,
                host(&details.hand_velocities_m_s.1)?,
            );
            let (start_l, start_r) = (
                host(&r.trajectory.start_m.0)?,
                host(&r.trajectory.start_m.1)?,
            );
            let (batch, steps) = (r.trials.batch, r.trials.steps);
            let is_reach = r.trials.kind == Task::Reach;
            for b in 0..batch {
                let left = r.trials.left_active[b];
                let goal = r.trials.active_goal_m(b);
                let start = if left { &start_l } else { &start_r };
                let offset = [goal[0] - start[2 * b], goal[1] - start[2 * b + 1]];
                let trial = trial_offset + b;
                for t in lag..steps {
                    let x = &m[(t * batch + b) * w..(t * batch + b + 1) * w];
                    if is_reach {
                        data[0].push(trial, x, &offset);
                    }
                    data[1].push(trial, x, &[if left { 1.0 } else { 0.0 }]);
                    let s = (t - lag) * batch + b;
                    data[2].push(trial, x, &sender[s * 12..(s + 1) * 12]);
                    // Velocity of s_t: the record of step t − 1 (t ≥ lag ≥ 1).
                    let v = if left { &vel_l } else { &vel_r };
                    let at = ((t - 1) * batch + b) * 2;
                    data[3].push(trial, x, &v[at..at + 2]);
                }
            }
        }
        out.push((direction, data));
    }
    Ok(out)
}
