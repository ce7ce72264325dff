//! Overlap: the badness B of Rycroft et al. and the count of close pairs.

use super::NeighbourGrid;

/// Overlap badness of Rycroft et al. (2006, 2010): `B = (1/p) sum (delta^2 / d^2)` over the
/// overlapping pairs, `delta = d - r_ij > 0` (d), `p` the number of particles; no wall term.
/// A packing without overlaps has `B = 0`, and so does an empty one.
///
/// - `positions`: particle centres (d).
pub fn badness(positions: &[[f64; 3]]) -> f64 {
    if positions.is_empty() {
        return 0.0;
    }
    // Overlapping pairs are closer than one diameter, so 1 d cells suffice.
    let grid = NeighbourGrid::new(positions, 1.0);
    let mut sum = 0.0;
    grid.for_each_pair_within(1.0, |_, _, r| sum += (1.0 - r).powi(2));
    sum / positions.len() as f64
}

/// Number of pairs closer than `r` per particle: (pairs with `r_ij < r`) / (particles). Every
/// such pair involves two particles, so a particle has on average twice this many neighbours
/// closer than `r`. With `r = 0.99` it measures how much of g(r) lies below 0.99 d (overlap by
/// more than 1 %). Zero for an empty packing or `r <= 0`.
///
/// - `positions`: particle centres (d).
/// - `r`: distance (d).
pub fn pairs_closer_than(positions: &[[f64; 3]], r: f64) -> f64 {
    if positions.is_empty() || r.is_nan() || r <= 0.0 {
        return 0.0;
    }
    let grid = NeighbourGrid::new(positions, r);
    let mut pairs = 0u64;
    grid.for_each_pair_within(r, |_, _, _| pairs += 1);
    pairs as f64 / positions.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::packing::test_lattices::relative;

    #[test]
    fn badness_of_overlapping_pairs() {
        let two = [[0.0, 0.0, 0.0], [0.9, 0.0, 0.0]];
        assert!(relative(badness(&two), 0.01 / 2.0) < 1e-12);
        let three = [[0.0, 0.0, 0.0], [0.9, 0.0, 0.0], [1.8, 0.0, 0.0]];
        assert!(relative(badness(&three), 2.0 * 0.01 / 3.0) < 1e-12);
        assert!(relative(pairs_closer_than(&three, 0.99), 2.0 / 3.0) < 1e-15);
        // Touching (r = 1 exactly) is no overlap.
        assert_eq!(badness(&[[0.0; 3], [0.0, 0.0, 1.0]]), 0.0);
    }
}
