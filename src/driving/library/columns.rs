//! Rewards of many (θ, normalised features) pairs at once: a list of
//! 5-vectors held in columns, so that their dot products with one other
//! vector are a loop that vectorises. Every reward is summed in the order
//! of [`dot`] and of `Normalization::reward` (an f64 sum starts from −0,
//! which adds nothing), so the three agree to the bit.

use crate::driving::features::Features;
use crate::driving::params::N_FEATURES;

/// A dot product: the reward of normalised features under a θ (the
/// arithmetic of `Normalization::reward`).
pub(super) fn dot(a: &Features, b: &Features) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A list of 5-vectors (hypotheses' θ, or normalised features) held in
/// columns: the dot product of each with one other vector in a loop that
/// vectorises, summed in the order of [`dot`].
pub(super) struct Columns([Vec<f64>; N_FEATURES]);

impl Columns {
    pub(super) fn of<'a>(vectors: impl Iterator<Item = &'a Features> + Clone) -> Self {
        Columns(std::array::from_fn(|f| {
            vectors.clone().map(|t| t[f]).collect()
        }))
    }

    /// The dot product of `nf` with each vector, into `out`: the reward of
    /// normalised features `nf` under each θ held, or of each normalised
    /// feature vector held under θ = `nf`.
    pub(super) fn rewards_into(&self, nf: &Features, out: &mut Vec<f64>) {
        let [t0, t1, t2, t3, t4] = &self.0;
        out.clear();
        out.extend(
            t0.iter()
                .zip(t1)
                .zip(t2)
                .zip(t3)
                .zip(t4)
                .map(|((((a, b), c), d), e)| {
                    a * nf[0] + b * nf[1] + c * nf[2] + d * nf[3] + e * nf[4]
                }),
        );
    }
}
