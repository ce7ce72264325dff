//! The radial distribution function g(r), from the interior particles' neighbours.

use super::solid_fraction::Interior;
use super::{NeighbourGrid, PackingBox};
use std::f64::consts::PI;

/// Radial distribution function g(r) in bins of width `bin` (d) from 0 up to `r_max` (d),
/// as `(bin middle r (d), g)` pairs.
///
/// Centres `i` are only the interior particles (see
/// [`interior_density`](super::interior_density) with `margin = r_max`): each one's ball of
/// radius `r_max` lies wholly where centres can be, so no shell is cut by a wall, the floor or
/// the free surface. Partners `j` are any particles.
/// `g = count / (n_centres * rho * shell)`, with `rho` the interior number density and `shell`
/// the bin's volume `4/3 pi (r2^3 - r1^3)` in 3D or area `pi (r2^2 - r1^2)` in 2D. Because of
/// that, `rho * sum(g * shell)` over the bins below `r` is exactly the mean number of
/// neighbours closer than `r` of the interior particles (the coordination number for `r` at the
/// first minimum).
///
/// Bins that do not fit within `r_max` are dropped (`r_max` is rounded down to a whole number
/// of bins, to within 1e-9 of a bin). Empty when no particle qualifies as a centre (a packing
/// too small for `r_max`) or `bin > r_max`.
///
/// - `positions`: particle centres (d).
/// - `geometry`: the box.
/// - `r_max`: largest distance (d).
/// - `bin`: bin width (d).
///
/// # Panics
/// If `r_max` or `bin` is not finite and positive.
pub fn radial_distribution(
    positions: &[[f64; 3]],
    geometry: &PackingBox,
    r_max: f64,
    bin: f64,
) -> Vec<(f64, f64)> {
    assert!(
        r_max.is_finite() && r_max > 0.0 && bin.is_finite() && bin > 0.0,
        "r_max ({r_max}) and bin ({bin}) must be finite and positive"
    );
    let ratio = r_max / bin;
    // A whole number of bins spoilt by rounding (1.5 / 0.01 = 149.99999999999997) keeps its
    // last bin.
    let bins = if (ratio - ratio.round()).abs() < 1e-9 {
        ratio.round()
    } else {
        ratio.floor()
    } as usize;
    if bins == 0 {
        return Vec::new();
    }
    let Some(interior) = Interior::of(positions, geometry, r_max) else {
        return Vec::new();
    };
    let centre: Vec<bool> = positions.iter().map(|p| interior.contains(p)).collect();
    let n_centres = centre.iter().filter(|&&c| c).count();
    if n_centres == 0 {
        return Vec::new();
    }
    let rho = n_centres as f64 / interior.measure();
    let reach = bins as f64 * bin;
    let mut counts = vec![0u64; bins];
    NeighbourGrid::new(positions, reach).for_each_pair_within(reach, |i, j, r| {
        // A pair counts once for each of its particles that is a centre.
        let k = ((r / bin) as usize).min(bins - 1);
        counts[k] += u64::from(centre[i]) + u64::from(centre[j]);
    });
    let shell = |r1: f64, r2: f64| {
        if geometry.dims() == 3 {
            4.0 / 3.0 * PI * (r2.powi(3) - r1.powi(3))
        } else {
            PI * (r2 * r2 - r1 * r1)
        }
    };
    counts
        .iter()
        .enumerate()
        .map(|(k, &count)| {
            let (r1, r2) = (k as f64 * bin, (k + 1) as f64 * bin);
            let g = count as f64 / (n_centres as f64 * rho * shell(r1, r2));
            ((k as f64 + 0.5) * bin, g)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::packing::interior_density;
    use crate::probe::packing::test_lattices::{FCC_SPACING, fcc, relative};
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// Volume (3D) or area (2D) of the shell between `r1` and `r2`, as the module uses.
    fn shell(dims: usize, r1: f64, r2: f64) -> f64 {
        if dims == 3 {
            4.0 / 3.0 * PI * (r2.powi(3) - r1.powi(3))
        } else {
            PI * (r2 * r2 - r1 * r1)
        }
    }

    #[test]
    fn fcc_radial_distribution_counts_the_shells_exactly() {
        let cells = 8;
        let a = 2f64.sqrt() * FCC_SPACING;
        let positions = fcc([cells; 3], FCC_SPACING, [0.5; 3]);
        // Walls touching the outermost particles.
        let side = 1.0 + (cells as f64 - 0.5) * a;
        let geometry = PackingBox {
            width: side,
            thickness: Some(side),
        };
        let (r_max, bin) = (1.5, 0.01);
        let g = radial_distribution(&positions, &geometry, r_max, bin);
        assert_eq!(g.len(), 150);
        for (k, &(r, _)) in g.iter().enumerate() {
            assert!(relative(r, (k as f64 + 0.5) * bin) < 1e-12);
        }
        // Nothing closer than 0.99 d, the first shell all in the bin [1.00, 1.01) that holds
        // 1.0 (and 1.0 + 1e-9), then nothing up to the second shell at sqrt(2).
        let nonzero: Vec<usize> = (0..g.len()).filter(|&k| g[k].1 != 0.0).collect();
        assert_eq!(nonzero, vec![100, (a / bin) as usize]);
        assert!(g[..99].iter().all(|&(_, v)| v == 0.0));
        // rho * integral of g over shells up to 1.2 d is the mean number of neighbours within
        // 1.2 d of the centres, all of which are interior: 12, up to rounding.
        let rho = interior_density(&positions, &geometry, r_max).expect("centres");
        let coordination: f64 = (0..120)
            .map(|k| rho * g[k].1 * shell(3, k as f64 * bin, (k + 1) as f64 * bin))
            .sum();
        assert!(relative(coordination, 12.0) < 1e-9, "{coordination}");
    }

    /// Uniform random points at one per d^3 (d^2 in 2D) in a box of side `side` (thickness
    /// `side` in 3D), `r_max` being the radius g(r) will use: exactly one per unit volume in
    /// the interior region that `radial_distribution` takes its centres from and exactly one
    /// per unit volume in the rest, the highest a row at `z = side` exactly, one in every
    /// surface column (which fixes the interior's top). Returns the points, the box, and the number in the interior and in
    /// the rest.
    fn poisson_box(dims: usize, side: f64, r_max: f64) -> (Vec<[f64; 3]>, PackingBox, f64, f64) {
        let geometry = PackingBox {
            width: side,
            thickness: (dims == 3).then_some(side),
        };
        let wall = r_max + 0.5;
        let inside = |p: &[f64; 3]| {
            let y_ok = dims == 2 || (p[1] >= wall && p[1] <= side - wall);
            p[0] >= wall && p[0] <= side - wall && y_ok && p[2] >= wall && p[2] <= side - r_max
        };
        let across = side - 2.0 * wall;
        let interior_volume = across.powi(dims as i32 - 1) * (side - r_max - wall);
        let (n_in, n_out) = (interior_volume, side.powi(dims as i32) - interior_volume);
        assert!(
            n_in.fract() == 0.0 && n_out.fract() == 0.0,
            "whole numbers of points"
        );
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let y_top = if dims == 3 { side / 2.0 } else { 0.0 };
        // One point at the top of every 1 d surface column: the free surface is flat.
        let mut positions: Vec<[f64; 3]> = (0..side as usize)
            .map(|k| [k as f64 + 0.5, y_top, side])
            .collect();
        let (mut got_in, mut got_out) = (0.0, positions.len() as f64);
        while got_in < n_in || got_out < n_out {
            let x = side * rng.random::<f64>();
            let y = if dims == 3 {
                side * rng.random::<f64>()
            } else {
                0.0
            };
            let p = [x, y, side * rng.random::<f64>()];
            let (counter, limit) = if inside(&p) {
                (&mut got_in, n_in)
            } else {
                (&mut got_out, n_out)
            };
            if *counter < limit {
                *counter += 1.0;
                positions.push(p);
            }
        }
        (positions, geometry, n_in, n_out)
    }

    fn poisson_g_is_flat(dims: usize, side: f64) {
        let (r_max, bin) = (2.5, 0.1);
        let (positions, geometry, n_in, n_out) = poisson_box(dims, side, r_max);
        assert_eq!(interior_density(&positions, &geometry, r_max), Some(1.0));
        let g = radial_distribution(&positions, &geometry, r_max, bin);
        assert_eq!(g.len(), 25);
        // Given the construction, each interior centre sees the other n_in - 1 interior points
        // spread uniformly over the interior and n_out - 1 random exterior ones over the rest
        // (the fixed top points are never within r_max of a centre), so E[g] lies between
        // 1 - 1/n_in - 1/n_out and 1: that is the finite-size correction. The count in a bin
        // is a sum over pairs in a thin shell, as good as Poisson in the number of pairs, but
        // a pair of two centres counts twice, so its variance is at most 2 * expected. The
        // first two bins expect too few counts for a normal approximation and are skipped;
        // the others expect more than 2,000 (3D) or 3,000 (2D), where the count is normal to
        // well within a factor 2 in the tail at 6 sigma, so a bin strays past 6 sigma with
        // probability below 2 * 2e-9. Over 23 bins and two tests that is below 2e-7, so a
        // false failure (another seed, another platform's rounding) is rarer than 1e-6.
        let finite_size = 1.0 / n_in + 1.0 / n_out;
        for (k, &(r, value)) in g.iter().enumerate().skip(2) {
            let expected = n_in * shell(dims, k as f64 * bin, (k + 1) as f64 * bin);
            let tolerance = 6.0 * (2.0 * expected).sqrt() / expected + finite_size;
            assert!(
                (value - 1.0).abs() <= tolerance,
                "{dims}D: g({r}) = {value}, tolerance {tolerance}"
            );
        }
    }

    #[test]
    fn poisson_points_have_flat_g_in_3d() {
        poisson_g_is_flat(3, 36.0);
    }

    #[test]
    fn poisson_points_have_flat_g_in_2d() {
        poisson_g_is_flat(2, 150.0);
    }
}
