//! The DEM particles by id, followed from snapshot to snapshot: dense indices, current and
//! first positions, returns, and what each new snapshot says of them (who left through the
//! floor, who came back on top, who moved how far).
//!
//! A DEM run refills its silo in one of two ways, both read here as the other particle models'
//! steady regime reads: a particle deleted below the floor and inserted again on top (its id
//! is absent or below z = 0, then present higher up), or moved from below the floor to the
//! top between two snapshots (its z rises by more than half the silo's height, which no
//! particle of a draining packing does). Either counts one drained particle and one return.

use crate::model::{Move, ParticleSet};
use nalgebra::Point3;
use std::collections::HashMap;

/// What one snapshot changed.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Update {
    /// Particles that were in the packing and have left through the floor.
    pub drained: u64,
    /// Particle positions updated.
    pub updated: u64,
}

/// The particles of a replayed dump, by dense index (ids in order of first appearance).
#[derive(Debug, Clone, Default)]
pub struct Particles {
    index: HashMap<u64, usize>,
    position: Vec<Option<Point3<f64>>>,
    origin: Vec<Point3<f64>>,
    returns: Vec<u32>,
    /// The update in which each particle was last seen, to find the absent and the repeated.
    seen: Vec<u64>,
    updates: u64,
}

impl Particles {
    /// Snapshots taken in so far.
    pub fn snapshots(&self) -> u64 {
        self.updates
    }

    /// The dense index of `id`, if it has been seen.
    pub fn index_of(&self, id: u64) -> Option<usize> {
        self.index.get(&id).copied()
    }

    /// Takes in one snapshot: `points` are `(id, position in d)`; particles below z = 0 are
    /// out of the packing. A jump of more than `wrap[k]` d along axis k (half a periodic box;
    /// infinite for a walled axis) is a crossing of the periodic boundary, and a rise of more
    /// than `rise` d a re-insertion on top: neither is a move. The first snapshot only places
    /// the particles; in later ones an id never seen before was put in from the top, so it
    /// starts with one return. Moves of particles in the packing before and after go to
    /// `moves`. An id twice in one snapshot is an error naming it.
    pub fn update(
        &mut self,
        points: impl Iterator<Item = (u64, Point3<f64>)>,
        wrap: [f64; 3],
        rise: f64,
        moves: &mut Vec<Move>,
    ) -> Result<Update, u64> {
        let first = self.updates == 0;
        self.updates += 1;
        let stamp = self.updates;
        let mut out = Update::default();
        for (id, p) in points {
            let mut created = false;
            let k = *self.index.entry(id).or_insert_with(|| {
                created = true;
                self.position.push(None);
                self.origin.push(p);
                self.returns.push(u32::from(!first));
                self.seen.push(0);
                self.origin.len() - 1
            });
            if self.seen[k] == stamp {
                return Err(id);
            }
            self.seen[k] = stamp;
            out.updated += 1;
            let inside = p.z >= 0.0;
            match self.position[k] {
                Some(_) if !inside => {
                    out.drained += 1;
                    self.position[k] = None;
                }
                Some(q) if p.z - q.z > rise => {
                    out.drained += 1;
                    self.returns[k] += 1;
                    self.position[k] = Some(p);
                }
                Some(q) => {
                    let jumped = (0..3).any(|a| (p[a] - q[a]).abs() > wrap[a]);
                    if !jumped {
                        moves.push(Move {
                            id: k as u32,
                            from: q,
                            to: p,
                        });
                    }
                    self.position[k] = Some(p);
                }
                None if inside => {
                    // Back on top after leaving; a new id already holds its return.
                    if !created {
                        self.returns[k] += 1;
                    }
                    self.position[k] = Some(p);
                }
                None => {}
            }
        }
        // Present before, absent now: deleted below the floor.
        for k in 0..self.position.len() {
            if self.seen[k] != stamp && self.position[k].is_some() {
                self.position[k] = None;
                out.drained += 1;
            }
        }
        Ok(out)
    }
}

impl ParticleSet for Particles {
    fn count(&self) -> usize {
        self.origin.len()
    }
    fn position(&self, id: usize) -> Option<Point3<f64>> {
        self.position[id]
    }
    fn origin(&self, id: usize) -> Point3<f64> {
        self.origin[id]
    }
    fn returns(&self, id: usize) -> u32 {
        self.returns[id]
    }
}
