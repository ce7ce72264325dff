//! The relaxation after a spot move (Rycroft et al. 2006) on a [`Mover`]: the particles
//! around the move found, mobile ones first, one pass of [`Relaxer`](super::relax::Relaxer)
//! over them, its moves applied. In a slab periodic in y the neighbourhood is found through
//! the images, each particle kept once (mobile if any image of the centre has it in the
//! mobile range), and pairs are pushed apart along the nearest image's line of centres, with
//! no front and back walls.

use super::config::SpotConfig;
use super::relax;
use super::shift::{Mover, largest_component, reuse};
use super::sink::ShiftSink;

impl Mover<'_, '_> {
    /// Relaxes the packing around `centre` (d), Rycroft et al. 2006 (see
    /// [`SpotState::relax`]), into `sink` (which filters each move itself: its moves are
    /// offered under no bound on their heights).
    pub fn relax_into(&mut self, centre: [f64; 3], sink: &mut impl ShiftSink) {
        sink.wants(f64::NEG_INFINITY, f64::INFINITY);
        let config = self.env.config;
        let mobile_range = relax_mobile_range(config);
        let Self { env, cells, work } = self;
        // The particles found, as the entries themselves and their squared distances (d^2).
        let mut found = reuse(std::mem::take(&mut work.gathered));
        match env.period_y {
            Some(t) => {
                let mut places = std::mem::take(&mut work.relax_found);
                let count = cells.query_images(centre, mobile_range + 1.0, t, &mut places);
                places.truncate(count);
                // Each particle once, at its distance to the nearest image of the centre.
                places.sort_unstable_by(|a, b| {
                    (a.cell, a.index, a.r2)
                        .partial_cmp(&(b.cell, b.index, b.r2))
                        .expect("finite distances")
                });
                places.dedup_by(|later, first| {
                    (later.cell, later.index) == (first.cell, first.index)
                });
                cells.entries_at(&places, &mut found);
                work.relax_found = places;
            }
            None => {
                let mut scratch = std::mem::take(&mut work.gather_cells);
                cells.gather_within(centre, mobile_range + 1.0, &mut scratch, &mut found);
                work.gather_cells = scratch;
            }
        }
        // Mobile particles first: the pass moves the first `mobile` points. Each mobile one
        // swaps with the first fixed one; the swap is made every time, with itself for a
        // fixed one, as about half are mobile and a branch on it is unpredictable.
        let mut mobile = 0;
        for k in 0..found.len() {
            let is_mobile = found[k].1 <= mobile_range * mobile_range;
            found.swap(k, if is_mobile { mobile } else { k });
            mobile += usize::from(is_mobile);
        }
        let mut points = std::mem::take(&mut work.relax_points);
        points.clear();
        points.extend(found.iter().map(|(entry, _)| entry.position));
        let [w, t] = env.walls;
        let push = config.relax.push;
        let silo = env.silo;
        let mut moves = std::mem::take(&mut work.relax_moves);
        let shaped = !silo.is_box();
        let wall = |p| {
            let mut m = relax::wall_push(p, w, t, push, |x, y| silo.orifice_contains(x, y));
            if shaped {
                relax::add_side_wall_push(&mut m, p, silo, push);
            }
            m
        };
        match env.period_y {
            Some(period) => work
                .relaxer
                .pass_periodic_y(&points, mobile, push, period, wall, &mut moves),
            None => work.relaxer.pass(&points, mobile, push, wall, &mut moves),
        }
        for ((entry, _), (&d, &from)) in found.iter_mut().zip(moves.iter().zip(&points)) {
            if d == [0.0; 3] {
                continue;
            }
            let to = [from[0] + d[0], from[1] + d[1], from[2] + d[2]];
            let at = env.place(work, entry, to, largest_component(d));
            sink.record(entry.id, from, env.made(at, to));
        }
        work.relaxations += 1;
        work.relaxed_particles += mobile as u64;
        work.relax_points = points;
        work.relax_moves = moves;
        work.gathered = reuse(found);
        self.settle_moved();
    }
}

/// The relaxation's mobile range (d): everything a move shifted (r_s, or the shape's range)
/// plus one diameter; the fixed shell reaches 1 d beyond it.
pub(super) fn relax_mobile_range(config: &SpotConfig) -> f64 {
    config.influence.extent(config.radius) + 1.0
}
