//! The one portable random generator and its per-(model, replica) streams.
//!
//! Xoshiro256++ gives the same sequence on every platform for a seed. Streams are separated by
//! the generator's jump functions (2^192 draws apart per model, 2^128 per replica), so streams
//! never overlap and adding a model does not change another model's draws.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator every stochastic model draws from.
pub type SimRng = Xoshiro256PlusPlus;

/// The stream of model number `model` (its index in the scene), replica `replica`.
pub fn stream(seed: u64, model: usize, replica: usize) -> SimRng {
    let mut rng = SimRng::seed_from_u64(seed);
    for _ in 0..model {
        rng.long_jump();
    }
    for _ in 0..replica {
        rng.jump();
    }
    rng
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_differ_and_repeat() {
        let a: Vec<u64> = (0..4).map(|_| stream(7, 0, 0).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(stream(7, 0, 0).next_u64(), stream(7, 1, 0).next_u64());
        assert_ne!(stream(7, 0, 0).next_u64(), stream(7, 0, 1).next_u64());
    }

    #[test]
    fn known_first_draw_guards_portability() {
        // Regression guard: if a dependency update changes the generator, seeds stop
        // reproducing published runs; this value was recorded with rand_xoshiro 0.8.
        let first = stream(42, 0, 0).next_u64();
        assert_eq!(first, KNOWN_FIRST_DRAW_SEED_42);
    }

    const KNOWN_FIRST_DRAW_SEED_42: u64 = 15021278609987233951;
}
