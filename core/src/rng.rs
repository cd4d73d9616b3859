//! Seeded random generators.
//!
//! Every random draw in the core (initialisation, exploration noise, selector sampling, replay
//! sampling, flow fitting) comes from a [`ChaCha8Rng`] derived from the run's seed and a stream
//! name, so the same config and seed give the same run, and adding a draw in one place does not
//! shift the draws of another.

use rand::SeedableRng;
pub use rand_chacha::ChaCha8Rng;

/// A generator for the named stream of `seed` (e.g. `("actor1/init", 42)`).
pub fn stream(seed: u64, name: &str) -> ChaCha8Rng {
    // FNV-1a over the name, mixed with the seed: stable across platforms and releases.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    ChaCha8Rng::seed_from_u64(h ^ seed.rotate_left(17))
}

/// `n` draws from the standard normal distribution.
pub fn normal_vec<R: rand::Rng + ?Sized>(rng: &mut R, n: usize) -> Vec<f32> {
    use rand_distr::{Distribution, StandardNormal};
    (0..n).map(|_| StandardNormal.sample(rng)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(1, "x").random();
        let b: u64 = stream(1, "x").random();
        let c: u64 = stream(1, "y").random();
        let d: u64 = stream(2, "x").random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}
