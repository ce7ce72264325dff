//! The mass-flow index (`flow_index`, per profile height): each model's v_z near the walls
//! over its v_z at the centre, from each replica's flux-normalised profile, with the
//! replicas' interval. Nedderman's distinction between mass flow, where the whole section
//! descends (index near 1), and funnel flow, where material moves only in a channel above the
//! orifice and stands still at the walls (near 0); a hopper's walls steeper than a critical
//! angle turn the one into the other. The walls are those of the section at that height
//! (inclined in a hopper), so the index reads the same in every shape; a round silo's profile
//! runs along a diameter's chords.

use super::{Outcomes, ScoreFamily, Scored};
use crate::model::Needs;
use crate::scene::Scene;
use crate::silo::{Section, Silo};

/// The mass-flow index family.
pub struct FlowIndex;

/// How far (d) from a wall, or from the orifice's centre, a bin's centre may lie to count as
/// the wall's or the centre's (the outermost bin and the central bin always count).
pub const NEAR: f64 = 1.5;

/// The index of one flux-normalised profile `bins` (bin centre x in d, v) at height `h` (d)
/// of `silo`: the mean v of the bins within [`NEAR`] of either wall over the mean v of the
/// bins within it of the orifice's centre; NaN when the centre does not move.
pub fn index(silo: &Silo, h: f64, bins: &[(f64, f64)]) -> f64 {
    let (lo, hi) = match silo.section(h) {
        Section::Band { lo, hi, .. } => (lo, hi),
        Section::Disc { cx, radius, .. } => (cx - radius, cx + radius),
    };
    let centre = silo.orifice().center().0;
    let inside: Vec<(f64, f64)> = bins
        .iter()
        .copied()
        .filter(|&(x, _)| x > lo && x < hi)
        .collect();
    let (Some(first), Some(last)) = (inside.first(), inside.last()) else {
        return f64::NAN;
    };
    let nearest = inside
        .iter()
        .min_by(|a, b| (a.0 - centre).abs().total_cmp(&(b.0 - centre).abs()))
        .map_or(f64::NAN, |b| b.0);
    let mean = |keep: &dyn Fn(f64) -> bool| {
        let (sum, n) = inside
            .iter()
            .filter(|b| keep(b.0))
            .fold((0.0, 0usize), |(s, n), b| (s + b.1, n + 1));
        sum / n as f64
    };
    let wall = mean(&|x| x - lo <= NEAR || hi - x <= NEAR || x == first.0 || x == last.0);
    let middle = mean(&|x| (x - centre).abs() <= NEAR || x == nearest);
    if middle > 0.0 {
        wall / middle
    } else {
        f64::NAN
    }
}

impl ScoreFamily for FlowIndex {
    fn names(&self) -> &'static [&'static str] {
        &["flow_index"]
    }

    fn needs(&self, scene: &Scene) -> Needs {
        super::velocity_if_profiled(scene)
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let silo = &o.scene.silo;
        for (m, name) in o.names.iter().enumerate() {
            for (k, &h) in o.heights.iter().enumerate() {
                let values: Vec<f64> = o
                    .of(m)
                    .iter()
                    .map(|j| index(silo, h, &j.profiles[k].1))
                    .collect();
                out.push(
                    name,
                    "flow_index",
                    Some(h),
                    &values,
                    &format!(
                        "v_z within {NEAR} d of the walls over v_z within {NEAR} d of the orifice's centre, per replica"
                    ),
                );
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::silo::{Orifice, ShapeKeys};

    fn profile(width: f64, v: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
        (0..width as usize)
            .map(|i| (i as f64 + 0.5, v(i as f64 + 0.5)))
            .collect()
    }

    /// A 20 d wide, 40 d high wedge whose 45 degree walls end at `slot`'s edges.
    fn wedge_45(slot: Orifice) -> Silo {
        let keys = ShapeKeys {
            shape: Some("wedge".into()),
            half_angle: Some(45.0),
            ..Default::default()
        };
        Silo::shaped(Some(20.0), None, 40.0, slot, &keys).unwrap()
    }

    #[test]
    fn plug_flow_is_one_a_channel_is_zero_and_a_hopper_reads_its_own_walls() {
        let slot = Orifice::Slot {
            center_x: 10.0,
            half_width: 2.0,
        };
        let boxed = Silo::new(20.0, None, 40.0, slot).unwrap();
        assert_eq!(index(&boxed, 10.0, &profile(20.0, |_| 0.05)), 1.0);
        // Moving only within 3 d of the centre: nothing at the walls.
        let channel = profile(20.0, |x| if (x - 10.0).abs() < 3.0 { 0.1 } else { 0.0 });
        assert_eq!(index(&boxed, 10.0, &channel), 0.0);
        // A linear fall-off 1 - |x - 10| / 10: the wall bins (0.5, 1.5; 18.5, 19.5) over the
        // centre's (8.5..11.5): 0.1 / 0.9.
        let tent = profile(20.0, |x| 1.0 - (x - 10.0).abs() / 10.0);
        assert!((index(&boxed, 10.0, &tent) - 0.1 / 0.9).abs() < 1e-12);
        // In a 45 degree wedge whose walls end at the slot's edges, at 3 d the section is
        // 5..15 d: its wall bins are 5.5, 6.5 and 13.5, 14.5, not the box's.
        let wedge = wedge_45(slot);
        let v = profile(20.0, |x| {
            if (5.0..15.0).contains(&x) {
                1.0 - (x - 10.0).abs() / 5.0
            } else {
                0.0
            }
        });
        let want = ((0.1 + 0.3) / 2.0) / ((0.7 + 0.9 + 0.9 + 0.7) / 4.0);
        assert!(
            (index(&wedge, 3.0, &v) - want).abs() < 1e-9,
            "{}",
            index(&wedge, 3.0, &v)
        );
        assert!(index(&boxed, 3.0, &profile(20.0, |_| 0.0)).is_nan());
        // Flow at the walls only: a centre at rest gives no index (not an infinite one).
        let walls_only = profile(20.0, |x| if (x - 10.0).abs() > 8.0 { 0.1 } else { 0.0 });
        assert!(index(&boxed, 10.0, &walls_only).is_nan());
    }

    #[test]
    fn a_round_silos_walls_a_bin_on_a_wall_and_a_centre_between_bins() {
        // A cylinder of radius 8 d about x = 8: its walls at 0 and 16 d across the profile,
        // whatever the bounding box; bins 1 d wide from 0.5 to 15.5 d, v = 1 at the walls'
        // (0.5, 1.5; 14.5, 15.5), 2 at the centre's (6.5..9.5), 0 between: 1 / 2.
        let disc = Orifice::Disc {
            center_x: 8.0,
            center_y: 8.0,
            radius: 2.0,
        };
        let keys = ShapeKeys {
            shape: Some("cylinder".into()),
            radius: Some(8.0),
            ..Default::default()
        };
        let round = Silo::shaped(None, None, 30.0, disc, &keys).unwrap();
        let v = profile(16.0, |x| {
            if (x - 8.0).abs() <= 1.5 {
                2.0
            } else if !(2.0..14.0).contains(&x) {
                1.0
            } else {
                0.0
            }
        });
        assert!((index(&round, 10.0, &v) - 0.5).abs() < 1e-12);
        // Bins centred on whole d, so two lie exactly on a 45 degree wedge's walls at 3 d
        // (5 and 15 d): a bin on a wall is outside the section and not counted; the walls'
        // bins are 6, 14 (1 d in) at v 1 over the centre's 9..11 at v 2.
        let slot = Orifice::Slot {
            center_x: 10.0,
            half_width: 2.0,
        };
        let wedge = wedge_45(slot);
        let on_walls: Vec<(f64, f64)> = (0..=20)
            .map(|i| {
                let x = i as f64;
                let v = match x {
                    5.0 | 15.0 => 100.0,
                    _ if (x - 10.0).abs() <= 1.5 => 2.0,
                    _ if (5.0..=15.0).contains(&x) => 1.0,
                    _ => 0.0,
                };
                (x, v)
            })
            .collect();
        let got = index(&wedge, 3.0, &on_walls);
        assert!((got - 0.5).abs() < 1e-12, "{got}");
        // No bin within 1.5 d of an orifice centred at 8 d (bins 4 d wide at 2, 6, 10, 14,
        // 18): the centre's is the nearest, 6 d, at v 4; the walls' (2 and 18) at v 1.
        let off = Silo::new(
            20.0,
            None,
            40.0,
            Orifice::Slot {
                center_x: 8.0,
                half_width: 1.0,
            },
        )
        .unwrap();
        let coarse = [
            (2.0, 1.0),
            (6.0, 4.0),
            (10.0, 3.0),
            (14.0, 0.0),
            (18.0, 1.0),
        ];
        assert!((index(&off, 10.0, &coarse) - 0.25).abs() < 1e-12);
    }
}
