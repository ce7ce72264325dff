//! Neighbours kept: the first-neighbour pairs recorded at the start, and the fraction of them
//! a packing still holds as it moves.

use super::NeighbourGrid;

/// Default cutoff (d) for first neighbours: 1.2.
///
/// The first minimum of g(r) in dense random packings lies near 1.2 to 1.4 d, so pairs closer
/// than 1.2 d are the touching or nearly touching first shell. In FCC the first shell is at
/// exactly 1 d and the second at sqrt(2) = 1.414 d, so 1.2 d counts exactly the 12 touching
/// neighbours there (6 in the 2D triangular lattice, whose second shell is at sqrt(3) d).
pub const FIRST_NEIGHBOUR_CUTOFF: f64 = 1.2;

/// Every pair of particles closer than `cutoff` (d), as indices `(i, j)` into `positions` with
/// `i < j`, sorted. Record them at the start with [`FIRST_NEIGHBOUR_CUTOFF`] and give them
/// later to [`fraction_kept`].
///
/// - `positions`: particle centres (d).
/// - `cutoff`: distance (d); pairs with `r^2 < cutoff^2` count.
///
/// # Panics
/// If `cutoff` is not finite and positive, or there are `u32::MAX` or more positions.
pub fn neighbour_pairs(positions: &[[f64; 3]], cutoff: f64) -> Vec<(u32, u32)> {
    let mut pairs = Vec::new();
    NeighbourGrid::new(positions, cutoff)
        .for_each_pair_within(cutoff, |i, j, _| pairs.push((i as u32, j as u32)));
    pairs.sort_unstable();
    pairs
}

/// Fraction of a packing's neighbour pairs that it keeps: of the `pairs` whose two particles
/// are both still present, the fraction still closer than `cutoff` (d). NaN when no pair has
/// both particles present.
///
/// - `pairs`: index pairs recorded earlier, e.g. by [`neighbour_pairs`].
/// - `now`: the current centre (d) of a particle, `None` once it has left (drained).
/// - `cutoff`: distance (d); pairs with `r^2 < cutoff^2` are kept (use the cutoff the pairs
///   were recorded with).
pub fn fraction_kept(
    pairs: &[(u32, u32)],
    now: impl Fn(u32) -> Option<[f64; 3]>,
    cutoff: f64,
) -> f64 {
    let cutoff2 = cutoff * cutoff;
    let (mut present, mut kept) = (0u64, 0u64);
    for &(i, j) in pairs {
        if let (Some(a), Some(b)) = (now(i), now(j)) {
            present += 1;
            let r2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
            kept += u64::from(r2 < cutoff2);
        }
    }
    if present == 0 {
        f64::NAN
    } else {
        kept as f64 / present as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::packing::badness::{badness, pairs_closer_than};
    use crate::probe::packing::test_lattices::{FCC_SPACING, degrees, fcc};

    #[test]
    fn fcc_block_has_no_overlap_and_twelve_first_neighbours() {
        let cells = 6;
        let positions = fcc([cells; 3], FCC_SPACING, [0.5; 3]);
        assert_eq!(badness(&positions), 0.0);
        assert_eq!(pairs_closer_than(&positions, 0.99), 0.0);
        let pairs = neighbour_pairs(&positions, FIRST_NEIGHBOUR_CUTOFF);
        assert!(pairs.windows(2).all(|w| w[0] < w[1]), "sorted, no repeats");
        assert!(pairs.iter().all(|&(i, j)| i < j));
        // A site at least half a cubic cell (the largest offset of a first neighbour along an
        // axis) inside every face of the block has all 12 of its neighbours present.
        let a = 2f64.sqrt() * FCC_SPACING;
        let (lo, hi) = (0.5 + 0.5 * a - 1e-6, 0.5 + (cells as f64 - 1.0) * a + 1e-6);
        let degree = degrees(positions.len(), &pairs);
        let mut interior = 0;
        for (p, &d) in positions.iter().zip(&degree) {
            assert!(d <= 12);
            if p.iter().all(|&v| v >= lo && v <= hi) {
                assert_eq!(d, 12, "interior site {p:?}");
                interior += 1;
            }
        }
        // Half-cell indices 1..=2 cells - 2 on each axis, half of them sites.
        assert_eq!(interior, (2 * cells - 2).pow(3) / 2);
    }

    #[test]
    fn fifty_thousand_particles() {
        // 23 x 23 x 24 FCC cells, 50,784 sites. Along each of the 6 first-neighbour directions
        // (a diagonal in the plane of axes a and b) the pairs are the half-cell indices with
        // room for the step: (2 n_a - 1)(2 n_b - 1)(2 n_c) / 2, two diagonals per plane.
        let n = [23, 23, 24];
        let positions = fcc(n, FCC_SPACING, [0.5; 3]);
        assert_eq!(positions.len(), 50_784);
        let per_plane = |a: usize, b: usize, c: usize| 2 * (2 * n[a] - 1) * (2 * n[b] - 1) * n[c];
        let expected = per_plane(0, 1, 2) + per_plane(0, 2, 1) + per_plane(1, 2, 0);
        assert_eq!(
            neighbour_pairs(&positions, FIRST_NEIGHBOUR_CUTOFF).len(),
            expected
        );
        assert_eq!(badness(&positions), 0.0);
    }

    #[test]
    fn fraction_kept_counts_pairs_still_close() {
        let positions = fcc([5; 3], FCC_SPACING, [0.5; 3]);
        let pairs = neighbour_pairs(&positions, FIRST_NEIGHBOUR_CUTOFF);
        let at = |i: u32| Some(positions[i as usize]);
        assert_eq!(fraction_kept(&pairs, at, FIRST_NEIGHBOUR_CUTOFF), 1.0);
        // One particle with all 12 neighbours moved far away: exactly its pairs are lost.
        let degree = degrees(positions.len(), &pairs);
        let k = degree
            .iter()
            .position(|&d| d == 12)
            .expect("an interior particle") as u32;
        let moved = |i: u32| {
            if i == k { Some([1e3; 3]) } else { at(i) }
        };
        let n = pairs.len();
        let expected = (n - 12) as f64 / n as f64;
        assert_eq!(
            fraction_kept(&pairs, moved, FIRST_NEIGHBOUR_CUTOFF),
            expected
        );
        // Gone (drained) instead: its pairs leave the count altogether.
        let gone = |i: u32| if i == k { None } else { at(i) };
        assert_eq!(fraction_kept(&pairs, gone, FIRST_NEIGHBOUR_CUTOFF), 1.0);
        assert!(fraction_kept(&pairs, |_| None, FIRST_NEIGHBOUR_CUTOFF).is_nan());
        // A uniform dilation by 10 % keeps every first-neighbour pair within 1.2 d; by 25 %,
        // none.
        let dilated = |f: f64| move |i: u32| at(i).map(|p| p.map(|v| v * f));
        assert_eq!(
            fraction_kept(&pairs, dilated(1.1), FIRST_NEIGHBOUR_CUTOFF),
            1.0
        );
        assert_eq!(
            fraction_kept(&pairs, dilated(1.25), FIRST_NEIGHBOUR_CUTOFF),
            0.0
        );
    }
}
