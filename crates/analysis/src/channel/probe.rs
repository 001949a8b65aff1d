//! The linear probe of what crosses the channel (docs/channel.md, "What crosses the channel"):
//! ridge regression of a quantity on the messages a hemisphere reads, and its held-out R².
//!
//! The samples are (trial, step) pairs. Trials whose index is ≡ 3 (mod 4) are held out (a quarter,
//! balanced over sides and targets because the evaluation sets cycle through them), the rest fit.
//! Features and targets are centred on the fitting samples' means; the ridge penalty is
//! α = [`RIDGE_SCALE`] · tr(XᵀX) / p on the centred features X (n × p), which makes it invariant to
//! the messages' scale; the coefficients solve (XᵀX + α I) β = Xᵀ Y by Cholesky in f64. R² is
//! 1 − Σ_d SSE_d / Σ_d SST_d over the held-out samples, SST about the held-out mean (the
//! variance-weighted R² of scikit-learn), so it is 0 for a probe no better than the mean and can
//! be negative.

use nalgebra::{DMatrix, DVector};

/// α / (tr(XᵀX) / p): the ridge penalty relative to the features' mean variance × n.
pub(crate) const RIDGE_SCALE: f64 = 1e-3;

/// Samples of one probe: features (one row of p values per sample) and targets (d per sample),
/// each with its trial index (for the held-out split).
#[derive(Debug, Clone, Default)]
pub(crate) struct ProbeData {
    /// Feature width p.
    pub features: usize,
    /// Target width d.
    pub targets: usize,
    x: Vec<f64>,
    y: Vec<f64>,
    trial: Vec<usize>,
}

/// A fitted probe's held-out score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ProbeScore {
    /// Fitting samples.
    pub train_samples: usize,
    /// Held-out samples.
    pub test_samples: usize,
    /// Held-out R² (see the module docs); `None` when the held-out targets have no variance or
    /// either set is empty.
    pub r2: Option<f64>,
}

impl ProbeData {
    /// No samples yet, of `features` inputs and `targets` outputs.
    pub fn new(features: usize, targets: usize) -> Self {
        Self {
            features,
            targets,
            ..Self::default()
        }
    }

    /// Adds one sample of trial `trial`.
    ///
    /// # Panics
    /// When `x` or `y` has another width than declared.
    pub fn push(&mut self, trial: usize, x: &[f64], y: &[f64]) {
        assert_eq!(x.len(), self.features, "probe feature width");
        assert_eq!(y.len(), self.targets, "probe target width");
        self.x.extend_from_slice(x);
        self.y.extend_from_slice(y);
        self.trial.push(trial);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.trial.len()
    }

    /// Whether sample `i` is held out.
    fn held_out(&self, i: usize) -> bool {
        self.trial[i] % 4 == 3
    }

    /// Fits the ridge on the fitting samples and scores it on the held-out ones.
    pub fn fit_and_score(&self) -> ProbeScore {
        let (p, d) = (self.features, self.targets);
        let train: Vec<usize> = (0..self.len()).filter(|&i| !self.held_out(i)).collect();
        let test: Vec<usize> = (0..self.len()).filter(|&i| self.held_out(i)).collect();
        let score = |r2| ProbeScore {
            train_samples: train.len(),
            test_samples: test.len(),
            r2,
        };
        if train.is_empty() || test.is_empty() {
            return score(None);
        }
        let row = |i: usize| &self.x[i * p..(i + 1) * p];
        let out = |i: usize| &self.y[i * d..(i + 1) * d];
        let mx = mean_of(&train, p, &self.x);
        let my = mean_of(&train, d, &self.y);
        let x = DMatrix::from_fn(train.len(), p, |r, c| row(train[r])[c] - mx[c]);
        let y = DMatrix::from_fn(train.len(), d, |r, c| out(train[r])[c] - my[c]);
        let mut gram = x.transpose() * &x;
        let alpha = RIDGE_SCALE * gram.trace() / p as f64;
        // All-zero features (e.g. a cut channel): the probe predicts the mean.
        let alpha = if alpha > 0.0 { alpha } else { 1.0 };
        for k in 0..p {
            gram[(k, k)] += alpha;
        }
        let xty = x.transpose() * &y;
        let beta = match gram.cholesky() {
            Some(ch) => ch.solve(&xty),
            None => return score(None),
        };
        let mt = mean_of(&test, d, &self.y);
        let (mut sse, mut sst) = (0.0, 0.0);
        for &i in &test {
            let xi = DVector::from_iterator(p, row(i).iter().zip(&mx).map(|(v, m)| v - m));
            let pred = beta.transpose() * xi;
            for k in 0..d {
                let yi = out(i)[k];
                sse += (yi - (pred[k] + my[k])).powi(2);
                sst += (yi - mt[k]).powi(2);
            }
        }
        score((sst > 0.0).then(|| 1.0 - sse / sst))
    }
}

/// The mean over the samples `rows` of the `width`-wide rows of `values`.
fn mean_of(rows: &[usize], width: usize, values: &[f64]) -> Vec<f64> {
    let mut m = vec![0.0; width];
    for &i in rows {
        for (a, v) in m.iter_mut().zip(&values[i * width..(i + 1) * width]) {
            *a += v;
        }
    }
    m.iter_mut().for_each(|a| *a /= rows.len() as f64);
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// y = A x + noise with known noise: the probe's held-out R² is the planted signal's share of
    /// the variance (1 without noise), and 0-ish for a target unrelated to x.
    #[test]
    fn the_probe_recovers_a_planted_linear_signal() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        let (p, trials, steps) = (16, 200, 20);
        let a: Vec<f64> = (0..2 * p).map(|_| n()).collect();
        let mut clean = ProbeData::new(p, 2);
        let mut noisy = ProbeData::new(p, 2);
        let mut unrelated = ProbeData::new(p, 1);
        for trial in 0..trials {
            for _ in 0..steps {
                let x: Vec<f64> = (0..p).map(|_| 3.0 * n() + 1.0).collect();
                let y: Vec<f64> = (0..2)
                    .map(|k| 0.5 + (0..p).map(|j| a[k * p + j] * x[j]).sum::<f64>())
                    .collect();
                clean.push(trial, &x, &y);
                // Signal variance per output: 9 · Σ_j a_kj² (≈ 9 · 16); noise variance 9 · 16.
                let s = 3.0 * (p as f64).sqrt();
                let yn: Vec<f64> = y.iter().map(|v| v + s * n()).collect();
                noisy.push(trial, &x, &yn);
                unrelated.push(trial, &x, &[n()]);
            }
        }
        let c = clean.fit_and_score();
        assert_eq!((c.train_samples, c.test_samples), (150 * steps, 50 * steps));
        assert!(c.r2.unwrap() > 0.9999, "{c:?}");
        // Expected R² = signal / (signal + noise) with signal = 9 Σ a², noise = 9 p.
        let signal: f64 = 9.0 * a.iter().map(|v| v * v).sum::<f64>() / 2.0;
        let expected = signal / (signal + 9.0 * p as f64);
        let got = noisy.fit_and_score().r2.unwrap();
        assert!(
            (got - expected).abs() < 0.03,
            "got {got}, expected {expected}"
        );
        let u = unrelated.fit_and_score().r2.unwrap();
        assert!(u.abs() < 0.02, "{u}");
        // Zero features: the mean, R² ≤ 0 (about 0).
        let mut zeros = ProbeData::new(3, 1);
        for trial in 0..40 {
            zeros.push(trial, &[0.0; 3], &[n()]);
        }
        assert!(zeros.fit_and_score().r2.unwrap() <= 0.0);
    }
}
