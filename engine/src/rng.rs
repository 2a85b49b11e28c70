//! Deterministic random streams.
//!
//! Every random draw in the engine comes from a stream named by (seed, index, purpose), so
//! episode i of an evaluation sees the same initial conditions under every method and on any
//! number of threads, and a resumed run continues exactly where it stopped.

use rand::{Rng, SeedableRng};

/// The engine's generator: small, fast, and with a portable, documented output sequence.
pub type EngineRng = rand_pcg::Pcg64Mcg;

/// What a stream is used for; distinct purposes never share draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Initial conditions of an evaluation episode.
    InitialConditions = 1,
    /// The evader's (and, in training, the pursuers') action sampling within an episode.
    Actions = 2,
    /// Training: initial weights.
    Weights = 3,
    /// Training: initial conditions of training episodes.
    TrainingEpisodes = 4,
    /// Training: exploration and both players' action samples.
    TrainingActions = 5,
    /// Training: the transitions a replayed update learns from.
    TrainingReplay = 6,
}

/// SplitMix64's finaliser: a bijective mixer with good avalanche.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The generator for (seed, index, purpose).
pub fn stream(seed: u64, index: u64, purpose: Stream) -> EngineRng {
    let key = mix(mix(seed ^ 0x9e37_79b9_7f4a_7c15).wrapping_add(index) ^ ((purpose as u64) << 56));
    EngineRng::seed_from_u64(mix(key))
}

/// Sample an index from a probability vector (weights need not sum exactly to one).
#[inline]
pub fn sample_index(weights: &[f64], rng: &mut EngineRng) -> usize {
    let total: f64 = weights.iter().sum();
    let mut u = rng.random::<f64>() * total;
    let mut last_positive = 0;
    for (i, &w) in weights.iter().enumerate() {
        if w > 0.0 {
            if u < w {
                return i;
            }
            u -= w;
            last_positive = i;
        }
    }
    // Round-off left u just above the cumulative total.
    last_positive
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let draw = |seed, index, purpose| stream(seed, index, purpose).random::<u64>();
        assert_eq!(draw(7, 3, Stream::InitialConditions), draw(7, 3, Stream::InitialConditions));
        assert_ne!(draw(7, 3, Stream::InitialConditions), draw(7, 4, Stream::InitialConditions));
        assert_ne!(draw(7, 3, Stream::InitialConditions), draw(8, 3, Stream::InitialConditions));
        assert_ne!(draw(7, 3, Stream::InitialConditions), draw(7, 3, Stream::Actions));
    }

    #[test]
    fn sampling_follows_the_weights_and_skips_zeros() {
        let mut rng = stream(1, 0, Stream::Actions);
        let weights = [0.0, 0.25, 0.0, 0.75];
        let mut counts = [0usize; 4];
        for _ in 0..40_000 {
            counts[sample_index(&weights, &mut rng)] += 1;
        }
        assert_eq!(counts[0], 0);
        assert_eq!(counts[2], 0);
        let share = counts[1] as f64 / 40_000.0;
        assert!((share - 0.25).abs() < 0.015, "{share}");
    }
}
