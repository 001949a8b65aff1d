//! Statistics of docs/protocol.md §6: the two-sided paired Wilcoxon signed-rank test under the
//! project's method rule, Bonferroni correction, mean and sample standard deviation.
//!
//! The Wilcoxon test is written here (no external statistics crate), from the textbook definition,
//! and checked against SciPy 1.17's `scipy.stats.wilcoxon` p-values in
//! `tests/data/wilcoxon_scipy.json` by the test `wilcoxon` (tests/wilcoxon.rs).

use crate::error::TableError;

/// Largest number of pairs for which the exact null distribution is used (docs/protocol.md §6).
pub(crate) const WILCOXON_EXACT_MAX_N: usize = 50;

/// How a Wilcoxon p-value was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WilcoxonMethod {
    /// Exact null distribution of R+ (n ≤ 50, no ties among |d|, no zero differences).
    Exact,
    /// Normal approximation with tie correction, no continuity correction, zeros dropped.
    Normal,
    /// Every difference is zero: p = 1 by definition.
    AllZero,
}

/// Result of [`wilcoxon_signed_rank`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wilcoxon {
    /// min(R+, R−), SciPy's two-sided statistic (sum of ranks; 0 when all differences are zero).
    pub statistic: f64,
    /// Two-sided p-value in (0, 1].
    pub p_value: f64,
    /// Number of non-zero differences that were ranked.
    pub n_nonzero: usize,
    /// The method the rule chose.
    pub method: WilcoxonMethod,
}

/// Two-sided paired Wilcoxon signed-rank test of d = x − y (docs/protocol.md §6).
///
/// Method rule: when n ≤ [`WILCOXON_EXACT_MAX_N`] and the |d| have no ties and no d is zero, the
/// exact null distribution of R+ (each of the 2ⁿ sign patterns equally likely) gives
/// p = min(1, 2 min(P(R+ ≤ r+), P(R+ ≥ r+))). Otherwise zero differences are dropped (n' left),
/// |d| is ranked with average ranks for ties, and z = (R+ − n'(n'+1)/4) / σ with
/// σ² = n'(n'+1)(2n'+1)/24 − Σ_ties (t³ − t)/48, p = erfc(|z|/√2) (no continuity correction).
/// If every difference is zero, p = 1.
///
/// # Errors
/// [`TableError::Unpaired`] if the lengths differ, [`TableError::NonFinite`] on NaN or ±∞.
pub fn wilcoxon_signed_rank(x: &[f64], y: &[f64]) -> Result<Wilcoxon, TableError> {
    if x.len() != y.len() {
        return Err(TableError::Unpaired {
            op: "wilcoxon_signed_rank",
            x: x.len(),
            y: y.len(),
        });
    }
    let mut d = Vec::with_capacity(x.len());
    for (i, (a, b)) in x.iter().zip(y).enumerate() {
        let v = a - b;
        if !v.is_finite() {
            return Err(TableError::NonFinite {
                op: "wilcoxon_signed_rank",
                index: i,
            });
        }
        d.push(v);
    }
    let n_all = d.len();
    d.retain(|&v| v != 0.0);
    let n = d.len();
    if n == 0 {
        return Ok(Wilcoxon {
            statistic: 0.0,
            p_value: 1.0,
            n_nonzero: 0,
            method: WilcoxonMethod::AllZero,
        });
    }
    let (ranks, tie_sizes) = average_ranks(&d.iter().map(|v| v.abs()).collect::<Vec<_>>());
    // Folded from +0.0: `Iterator::sum` of no f64 is −0.0, which would print as "-0".
    let r_plus: f64 = d
        .iter()
        .zip(&ranks)
        .filter(|(v, _)| **v > 0.0)
        .fold(0.0, |acc, (_, r)| acc + r);
    let total = (n * (n + 1)) as f64 / 2.0;
    let statistic = r_plus.min(total - r_plus);
    let has_ties = tie_sizes.iter().any(|&t| t > 1);
    let exact = n_all <= WILCOXON_EXACT_MAX_N && n == n_all && !has_ties;
    if exact {
        // Without ties the ranks are 1..n and R+ is an integer.
        let r = r_plus.round() as usize;
        let p = exact_two_sided_p(n, r);
        return Ok(Wilcoxon {
            statistic,
            p_value: p,
            n_nonzero: n,
            method: WilcoxonMethod::Exact,
        });
    }
    let nf = n as f64;
    let mean = nf * (nf + 1.0) / 4.0;
    let tie_term: f64 = tie_sizes
        .iter()
        .map(|&t| {
            let t = t as f64;
            t * t * t - t
        })
        .sum();
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term / 48.0;
    let z = (r_plus - mean) / var.sqrt();
    Ok(Wilcoxon {
        statistic,
        p_value: erfc(z.abs() / std::f64::consts::SQRT_2).min(1.0),
        n_nonzero: n,
        method: WilcoxonMethod::Normal,
    })
}

/// Average ranks (1-based) of `v` and the sizes of its groups of equal values.
fn average_ranks(v: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut ranks = vec![0.0; v.len()];
    let mut groups = Vec::new();
    let mut i = 0;
    while i < order.len() {
        let mut j = i + 1;
        while j < order.len() && v[order[j]] == v[order[i]] {
            j += 1;
        }
        // Positions i..j (0-based) share the average of ranks i+1 ..= j.
        let avg = (i + 1 + j) as f64 / 2.0;
        for &k in &order[i..j] {
            ranks[k] = avg;
        }
        groups.push(j - i);
        i = j;
    }
    (ranks, groups)
}

/// Exact two-sided p of R+ = `r` among n untied ranks: counts of subsets of {1..n} by sum.
fn exact_two_sided_p(n: usize, r: usize) -> f64 {
    let max = n * (n + 1) / 2;
    // counts[s] = number of subsets with rank sum s; ≤ 2^50 for n ≤ 50, exact in u64.
    let mut counts = vec![0u64; max + 1];
    counts[0] = 1;
    for k in 1..=n {
        for s in (k..=max).rev() {
            counts[s] += counts[s - k];
        }
    }
    let total = 2f64.powi(n as i32);
    let le: u64 = counts[..=r].iter().sum();
    let ge: u64 = counts[r..].iter().sum();
    (2.0 * le.min(ge) as f64 / total).min(1.0)
}

/// Complementary error function erfc(x) = 1 − erf(x), to about 1e−15 relative for x ≥ 0
/// (x < 0 via erfc(x) = 2 − erfc(−x)).
///
/// For x < 2.5: erf from its everywhere-positive series
/// erf(x) = (2/√π) e^{−x²} Σ_k 2^k x^{2k+1} / (1·3·…·(2k+1)) (no cancellation), then 1 − erf;
/// for x ≥ 2.5: the continued fraction erfc(x) = e^{−x²}/√π · 1/(x + (1/2)/(x + 1/(x + (3/2)/(x + …))))
/// evaluated by the modified Lentz method.
fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    let inv_sqrt_pi = 1.0 / std::f64::consts::PI.sqrt();
    if x < 2.5 {
        let x2 = x * x;
        let mut term = x;
        let mut sum = x;
        let mut k = 0.0;
        while term > sum * 1e-17 {
            k += 1.0;
            term *= 2.0 * x2 / (2.0 * k + 1.0);
            sum += term;
        }
        let erf = 2.0 * inv_sqrt_pi * (-x2).exp() * sum;
        return 1.0 - erf;
    }
    // Continued fraction x + a1/(x + a2/(x + …)) with a_k = k/2, by modified Lentz.
    let tiny = 1e-300;
    let mut f = x;
    let mut c = x;
    let mut d = 0.0;
    for k in 1..500 {
        let a = k as f64 / 2.0;
        d = x + a * d;
        if d.abs() < tiny {
            d = tiny;
        }
        c = x + a / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (-x * x).exp() * inv_sqrt_pi / f
}

/// The smallest two-sided p that [`wilcoxon_signed_rank`] gives for `n` pairs under its exact
/// rule (`1 ≤ n ≤` [`WILCOXON_EXACT_MAX_N`]): 2/2ⁿ, reached when every difference has the same
/// sign and no two |d| tie (1 for `n = 0`). A test of `n` pairs with Bonferroni ×m cannot be
/// significant when m · 2/2ⁿ ≥ the significance level.
pub(crate) fn smallest_two_sided_p(n: usize) -> f64 {
    (2.0 / 2f64.powi(n as i32)).min(1.0)
}

/// Bonferroni correction: min(1, p · m) for `m` comparisons.
pub(crate) fn bonferroni(p: f64, m: usize) -> f64 {
    (p * m as f64).min(1.0)
}

/// Arithmetic mean, `None` for an empty slice.
pub(crate) fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Sample standard deviation (divides by n − 1), `None` for fewer than two values.
pub(crate) fn sample_sd(values: &[f64]) -> Option<f64> {
    if values.len() < 2 {
        return None;
    }
    let m = mean(values)?;
    let ss: f64 = values.iter().map(|v| (v - m).powi(2)).sum();
    Some((ss / (values.len() - 1) as f64).sqrt())
}

/// The median (the mean of the two middle values for an even count), `None` for no values.
pub(crate) fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// With every difference of one sign and no ties, the test's p is the smallest there is;
    /// one difference of the other sign (the smallest |d|) doubles it.
    #[test]
    fn the_smallest_two_sided_p_is_that_of_differences_of_one_sign() {
        for n in [1usize, 4, 8, 10, 48] {
            let x: Vec<f64> = (1..=n).map(|i| i as f64).collect();
            let y = vec![0.0; n];
            let p = wilcoxon_signed_rank(&x, &y).unwrap().p_value;
            assert_eq!(p, smallest_two_sided_p(n), "n = {n}");
            if n > 1 {
                let mut flipped = x.clone();
                flipped[0] = -1.0;
                let q = wilcoxon_signed_rank(&flipped, &y).unwrap().p_value;
                assert!(q > p, "n = {n}: {q} ≤ {p}");
            }
        }
        assert_eq!(smallest_two_sided_p(8), 0.007_812_5);
        assert_eq!(smallest_two_sided_p(0), 1.0);
    }

    #[test]
    fn erfc_matches_tabulated_values() {
        // Abramowitz & Stegun / mpmath values.
        let cases = [
            (0.0, 1.0),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (2.0, 4.677_734_981_047_266e-3),
            (2.4, 6.885_138_966_450_786e-4),
            (2.6, 2.360_344_165_293_492e-4),
            (3.0, 2.209_049_699_858_544e-5),
            (5.0, 1.537_459_794_428_034_8e-12),
            (-1.0, 1.842_700_792_949_715),
        ];
        for (x, want) in cases {
            assert!(
                rel(erfc(x), want) < 1e-13,
                "erfc({x}) = {} vs {want}",
                erfc(x)
            );
        }
    }

    #[test]
    fn exact_distribution_small_n_by_enumeration() {
        // n = 3, ranks {1,2,3}: subset sums 0,1,2,3,3,4,5,6 -> P(R+ ≤ 0) = 1/8, p = 2/8.
        assert_eq!(exact_two_sided_p(3, 0), 0.25);
        // R+ = 3 is the centre: P(≤3) = 5/8, P(≥3) = 5/8 -> p = min(1, 10/8) = 1.
        assert_eq!(exact_two_sided_p(3, 3), 1.0);
        // All four differences positive, n = 4: R+ = 10, p = 2/16.
        let w = wilcoxon_signed_rank(&[1.0, 2.0, 3.0, 4.0], &[0.5, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(w.method, WilcoxonMethod::Exact);
        assert_eq!(w.statistic.to_bits(), 0f64.to_bits(), "+0, not −0");
        assert_eq!(w.p_value, 0.125);
    }

    #[test]
    fn normal_approximation_by_hand() {
        // d = 1, −2, 3, 3, 0: zero dropped (n' = 4), |d| ranks 1, 2, 3.5, 3.5; R+ = 8, R− = 2.
        // mean = 5, σ² = 4·5·9/24 − (8 − 2)/48 = 7.5 − 0.125 = 7.375; z = 3/√7.375.
        let w =
            wilcoxon_signed_rank(&[1.0, 0.0, 3.0, 3.0, 5.0], &[0.0, 2.0, 0.0, 0.0, 5.0]).unwrap();
        assert_eq!(w.method, WilcoxonMethod::Normal);
        assert_eq!(w.n_nonzero, 4);
        assert_eq!(w.statistic, 2.0);
        let z: f64 = 3.0 / 7.375f64.sqrt();
        let want = erfc(z / std::f64::consts::SQRT_2);
        assert!(rel(w.p_value, want) < 1e-14);
        // And numerically: z = 1.10469, two-sided p = 0.269286 (normal table).
        assert!((w.p_value - 0.269_286).abs() < 1e-5, "{}", w.p_value);
    }

    #[test]
    fn all_zero_differences_give_p_one() {
        let w = wilcoxon_signed_rank(&[1.0, 2.0], &[1.0, 2.0]).unwrap();
        assert_eq!(w.method, WilcoxonMethod::AllZero);
        assert_eq!(w.p_value, 1.0);
    }

    #[test]
    fn errors_name_the_problem() {
        assert_eq!(
            wilcoxon_signed_rank(&[1.0], &[1.0, 2.0]),
            Err(TableError::Unpaired {
                op: "wilcoxon_signed_rank",
                x: 1,
                y: 2
            })
        );
        assert!(matches!(
            wilcoxon_signed_rank(&[f64::NAN], &[1.0]),
            Err(TableError::NonFinite { index: 0, .. })
        ));
    }

    #[test]
    fn bonferroni_mean_and_sd() {
        assert_eq!(bonferroni(0.01, 3), 0.03);
        assert_eq!(bonferroni(0.5, 3), 1.0);
        assert_eq!(mean(&[]), None);
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, Σ(x − 5)² = 32, sample sd = √(32/7).
        let v = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean(&v), Some(5.0));
        assert!((sample_sd(&v).unwrap() - (32.0f64 / 7.0).sqrt()).abs() < 1e-15);
        assert_eq!(sample_sd(&[1.0]), None);
    }
}
