//! Seeded random streams: every random draw of the crate (teaching's
//! baselines and questions, a participant's question and option orders,
//! the assignment's tie-breaks) comes from a seed and a stream number, so
//! that a study is reproducible from its configuration and changing how one
//! use draws never changes another's draws.
//!
//! The generator is ChaCha8 seeded with `seed_from_u64(seed)` on stream
//! `stream`; stream 0 is the generator's default stream, so
//! `stream(seed, 0)` draws exactly what `ChaCha8Rng::seed_from_u64(seed)`
//! does.

use rand::SeedableRng;
pub use rand_chacha::ChaCha8Rng;

/// The random stream `stream` of `seed`.
pub fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_of_one_seed_differ_and_repeat() {
        let a: u64 = stream(7, 1).random();
        let b: u64 = stream(7, 2).random();
        let a2: u64 = stream(7, 1).random();
        assert_ne!(a, b);
        assert_eq!(a, a2);
    }

    #[test]
    fn stream_zero_is_the_plainly_seeded_generator() {
        for seed in [0, 1, 2018, u64::MAX] {
            let mut plain = ChaCha8Rng::seed_from_u64(seed);
            let mut zero = stream(seed, 0);
            let a: Vec<u64> = (0..64).map(|_| plain.random()).collect();
            let b: Vec<u64> = (0..64).map(|_| zero.random()).collect();
            assert_eq!(a, b, "seed {seed}");
        }
    }
}
