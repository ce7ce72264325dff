//! Void moves per second against lattice size, for comparing implementations of the void
//! model's hot loop run by run (build this example at two commits and alternate them).
//!
//! `cargo run --release --example void_speed -- [LATTICE] [SITES...]`: LATTICE is
//! `triangular` (default; a square-ish 2D silo of about SITES sites with a 10 d slot) or
//! `fcc111` (a 3D silo 100 d x 100 d x SITES / 13,900 d, a disc of radius 4 d). Each case is
//! warmed up for twice its layer count (voids in flight at steady state, one entering a step),
//! then run for about 3e7 void moves (a fixed number of steps, so that two implementations do
//! the same work) without recording, then as many recording every drop, both without keeping
//! each particle's site (`VoidState::set_tracking(false)`, as the model runs when no probe
//! reads positions), then as many again keeping it ("tracking", as with tracers). Prints moves
//! per second of the thread's CPU time (the machine may be shared) and a checksum of the state
//! after the first two runs (particle sites, counters), which two implementations of the same
//! rules with the same random draws must share.

use cpu_time::ThreadTime;
use siloflow::model::ParticleSet;
use siloflow::models::void::lattice::{Lattice, LatticeKind};
use siloflow::models::void::{Regime, VoidState};
use siloflow::rng;
use siloflow::{Orifice, Silo};

fn silo(kind: LatticeKind, sites: f64) -> Silo {
    if kind.is_3d() {
        Silo::new(
            100.0,
            Some(100.0),
            sites / 13_900.0,
            Orifice::Disc {
                center_x: 50.0,
                center_y: 50.0,
                radius: 4.0,
            },
        )
        .unwrap()
    } else {
        // width w, height h = w sqrt(3) / 2: w^2 sites.
        let w = sites.sqrt().round();
        Silo::new(
            w,
            None,
            w * 3f64.sqrt() / 2.0 + 0.5,
            Orifice::Slot {
                center_x: w / 2.0,
                half_width: 5.0,
            },
        )
        .unwrap()
    }
}

/// FNV-1a over the particles' sites and the counters.
fn checksum(state: &VoidState) -> u64 {
    let mut h = 0xcbf29ce484222325u64;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x100000001b3);
        }
    };
    for id in 0..ParticleSet::count(state) {
        match ParticleSet::position(state, id) {
            Some(p) => {
                eat(p.x.to_bits());
                eat(p.z.to_bits());
            }
            None => eat(u64::MAX),
        }
    }
    eat(state.void_moves);
    eat(state.waits);
    eat(state.drained);
    h
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let kind = match args.first().and_then(|a| LatticeKind::parse(a)) {
        Some(k) => {
            args.remove(0);
            k
        }
        None => LatticeKind::Triangular,
    };
    let sizes: Vec<f64> = if args.is_empty() {
        vec![1e5, 1e6, 1e7]
    } else {
        args.iter()
            .map(|a| a.parse().expect("a site count"))
            .collect()
    };
    for sites in sizes {
        let silo = silo(kind, sites);
        let lattice = Lattice::build(kind, &silo, "bench").unwrap();
        let (n, layers) = (lattice.len(), lattice.layer_start.len() - 1);
        let mut state = VoidState::full(lattice, Regime::Steady);
        let mut rng = rng::stream(1, 0, 0);
        for _ in 0..2 * layers {
            state.step(&mut rng, 1, |_, _, _| {});
        }
        let steps = (3e7 / layers as f64).ceil() as u64;
        state.set_tracking(false);
        let before = state.void_moves;
        let t = ThreadTime::now();
        for _ in 0..steps {
            state.step(&mut rng, 1, |_, _, _| {});
        }
        let plain = (state.void_moves - before) as f64 / t.elapsed().as_secs_f64();
        let mut events: Vec<(u32, u32, u32)> = Vec::with_capacity(2 * layers);
        let before = state.void_moves;
        let t = ThreadTime::now();
        let mut seen = 0usize;
        for _ in 0..steps {
            events.clear();
            state.step(&mut rng, 1, |p, from, to| events.push((p, from, to)));
            seen += events.len();
        }
        let recording = (state.void_moves - before) as f64 / t.elapsed().as_secs_f64();
        let sum = checksum(&state);
        state.set_tracking(true);
        let before = state.void_moves;
        let t = ThreadTime::now();
        for _ in 0..steps {
            state.step(&mut rng, 1, |_, _, _| {});
        }
        let tracking = (state.void_moves - before) as f64 / t.elapsed().as_secs_f64();
        println!(
            "{} {n} sites {layers} layers: {:.1} M moves/s, recording {:.1} M/s ({seen} drops), checksum {sum:016x}, tracking {:.1} M/s",
            kind.name(),
            plain / 1e6,
            recording / 1e6,
            tracking / 1e6
        );
    }
}
