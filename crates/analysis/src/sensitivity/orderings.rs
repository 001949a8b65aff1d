//! The two orderings judged under each protocol alternative, on the means over its pairs, once
//! from the default runs and once from the alternative runs (no test); docs/sensitivity.md shows
//! these judgements and computes none.

use std::collections::{BTreeMap, BTreeSet};

use controllers::ModelSpec;

use super::alternatives::AlternativeRow;
use super::choice::Alternative;
use super::variant_order;
use crate::table::POSITIVE_DELAYS;

/// The ordering claims checked under each alternative.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ordering {
    /// Every modular variant's mean SR above the monolithic one's.
    ModularSuccess,
    /// Every channel variant with δ > 0 has a lower mean CCI than every other variant.
    ChannelLowestCci,
}

impl Ordering {
    pub(crate) const ALL: [Ordering; 2] = [Ordering::ModularSuccess, Ordering::ChannelLowestCci];

    pub(crate) fn metric(self) -> &'static str {
        match self {
            Ordering::ModularSuccess => "success_rate",
            Ordering::ChannelLowestCci => "cci",
        }
    }

    pub(crate) fn claim(self) -> &'static str {
        match self {
            Ordering::ModularSuccess => "SR: every bilateral variant above Monolithic",
            Ordering::ChannelLowestCci => "CCI: Bi w/ CC (δ > 0) lowest",
        }
    }

    /// `Some(holds)` from the variants' means, `None` when a mean the claim needs is missing.
    fn holds(self, means: &BTreeMap<(u8, usize), (ModelSpec, Option<f64>)>) -> Option<bool> {
        let all: Vec<(ModelSpec, f64)> = means
            .values()
            .map(|(m, v)| v.map(|v| (*m, v)))
            .collect::<Option<_>>()?;
        match self {
            Ordering::ModularSuccess => {
                let mono = all.iter().find(|(m, _)| *m == ModelSpec::Monolithic)?.1;
                let modular: Vec<f64> = all
                    .iter()
                    .filter(|(m, _)| m.is_bilateral())
                    .map(|x| x.1)
                    .collect();
                (!modular.is_empty()).then(|| modular.iter().all(|&v| v > mono))
            }
            Ordering::ChannelLowestCci => {
                let is_channel = |m: &ModelSpec| {
                    m.delay_steps()
                        .is_some_and(|d| POSITIVE_DELAYS.contains(&d))
                };
                let (channel, other): (Vec<_>, Vec<_>) =
                    all.iter().partition(|(m, _)| is_channel(m));
                if channel.is_empty() || other.is_empty() {
                    return None;
                }
                Some(
                    channel
                        .iter()
                        .all(|(_, c)| other.iter().all(|(_, o)| c < o)),
                )
            }
        }
    }
}

/// One ordering judged under one alternative.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct OrderingJudgement {
    pub alternative: Alternative,
    pub ordering: Ordering,
    /// Per variant (in variant order), the mean over the pairs' default runs.
    pub default_means: Vec<(ModelSpec, Option<f64>)>,
    /// Likewise over the alternative runs.
    pub alternative_means: Vec<(ModelSpec, Option<f64>)>,
    /// Whether the ordering holds on the default means (`None`: a mean it needs is missing).
    pub under_default: Option<bool>,
    /// Whether it holds on the alternative means.
    pub under_alternative: Option<bool>,
}

/// Every ordering under every alternative of `alternatives`, alternatives in order.
pub(crate) fn judge_orderings(alternatives: &[AlternativeRow]) -> Vec<OrderingJudgement> {
    let set: BTreeSet<&Alternative> = alternatives.iter().map(|r| &r.alternative).collect();
    let mut out = Vec::new();
    for a in set {
        for o in Ordering::ALL {
            let of: Vec<&AlternativeRow> = alternatives
                .iter()
                .filter(|r| &r.alternative == a && r.metric == o.metric() && r.model.is_some())
                .collect();
            let means = |pick: fn(&AlternativeRow) -> Option<f64>| {
                of.iter()
                    .map(|r| {
                        let m = r.model.expect("filtered");
                        (
                            variant_order(m),
                            (m, if r.n_pairs > 0 { pick(r) } else { None }),
                        )
                    })
                    .collect::<BTreeMap<_, _>>()
            };
            let (d, alt) = (means(|r| r.mean_default), means(|r| r.mean_alternative));
            out.push(OrderingJudgement {
                alternative: a.clone(),
                ordering: o,
                under_default: o.holds(&d),
                under_alternative: o.holds(&alt),
                default_means: d.into_values().collect(),
                alternative_means: alt.into_values().collect(),
            });
        }
    }
    out
}
