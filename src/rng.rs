//! The one portable random generator and its per-(model, replica) streams.
//!
//! Xoshiro256++ gives the same sequence on every platform for a seed. Streams are separated by
//! the generator's jump functions (2^192 draws apart per model, 2^128 per replica), so streams
//! never overlap and adding a model does not change another model's draws.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator every stochastic model draws from.
pub type SimRng = Xoshiro256PlusPlus;

/// A uniform draw from `0..n` (`1 <= n < 2^32`), the same as `rng.random_range(0..n)` draw for
/// draw (rand 0.10's sampler for a `usize` range that fits in 32 bits: the high half of a
/// 32 x 32-bit product of one `u32`, a second `u32` only when the low half lies in the
/// biased zone, adding its carry), inlined for the void model's hot loop: rand's generic path
/// is a call with range checks and a `Result` per draw. Guarded against rand by a test.
#[inline(always)]
pub fn below(rng: &mut SimRng, n: usize) -> usize {
    use rand::Rng;
    debug_assert!(n >= 1 && n <= u32::MAX as usize);
    let range = n as u32;
    let m = u64::from(rng.next_u32()) * u64::from(range);
    let (mut result, low) = ((m >> 32) as u32, m as u32);
    if low > range.wrapping_neg() {
        let high = ((u64::from(rng.next_u32()) * u64::from(range)) >> 32) as u32;
        result += u32::from(low.checked_add(high).is_none());
    }
    result as usize
}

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

    #[test]
    fn below_is_random_range_draw_for_draw() {
        // Small ranges (every void-model case: shuffles up to ~10^5 voids, 2-8 choices), ranges
        // just past powers of two and near 2^32, where the second draw is frequent.
        use rand::RngExt;
        let mut sizes: Vec<usize> = (1..=300).collect();
        for k in 1..32 {
            sizes.extend([(1usize << k) - 1, (1 << k) + 1, 3 << (k - 1)]);
        }
        sizes.extend([u32::MAX as usize, u32::MAX as usize - 1, 3_000_000_019]);
        for (k, &n) in sizes.iter().enumerate() {
            let (mut a, mut b) = (stream(k as u64, 0, 0), stream(k as u64, 0, 0));
            for _ in 0..200 {
                assert_eq!(below(&mut a, n), b.random_range(0..n), "n = {n}");
                assert_eq!(below(&mut a, n), b.random_range(0..=n - 1), "n = {n}");
            }
            // The streams are still in step (the same number of u32s consumed).
            assert_eq!(a.next_u64(), b.next_u64(), "n = {n}");
        }
    }

    const KNOWN_FIRST_DRAW_SEED_42: u64 = 15021278609987233951;
}
