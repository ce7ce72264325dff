//! The spot model's hot loops timed by the thread's CPU time (the machine may be shared), for
//! comparing implementations run by run (build this example at two commits and alternate
//! them): the Rycroft et al. 2010 spot move and the relaxation after it (the cases of
//! `cargo bench --bench spot`, a fixed number of calls instead of criterion's fixed time), and
//! the thesis's headline case (2,500 steps, no probes). Prints microseconds per call or
//! seconds per run and a checksum of the final packing (every particle's position bits),
//! which two implementations of the same rules with the same random draws must share.
//!
//! `cargo run --release --example spot_speed -- [move|relax|headline]...` (all three by
//! default). Written by a helper for issue 19 (item 3); brought over on its own.

use cpu_time::ThreadTime;
use rand::RngExt;
use siloflow::models::spot::{Packing, RelaxConfig, Relaxation, SpotConfig, SpotState};
use siloflow::models::void::lattice::LatticeKind;
use siloflow::scene::{ModelConfig, Scene};
use siloflow::{Orifice, Silo, rng};

/// 4096 spot centres in the bulk of a silo `width` x 8 x `height` d, with discrete-walk
/// moves (as benches/spot.rs).
fn bulk_moves(width: f64, height: f64, rng: &mut rng::SimRng) -> Vec<([f64; 3], [f64; 3])> {
    (0..4096)
        .map(|_| {
            let c = [
                5.0 + (width - 10.0) * rng.random::<f64>(),
                4.0,
                10.0 + (height - 20.0) * rng.random::<f64>(),
            ];
            let s = |r: &mut rng::SimRng| if r.random::<bool>() { 0.676 } else { -0.676 };
            (c, [s(rng), s(rng), 0.1])
        })
        .collect()
}

fn slot_silo(width: f64, height: f64) -> Silo {
    Silo::new(
        width,
        Some(8.0),
        height,
        Orifice::Slot {
            center_x: width / 2.0,
            half_width: 4.0,
        },
    )
    .unwrap()
}

/// Move `d` of call `k` over `n` moves, reversed on every other pass (constant density).
fn signed(d: [f64; 3], k: usize, n: usize) -> [f64; 3] {
    let sign = if (k / n).is_multiple_of(2) { 1.0 } else { -1.0 };
    d.map(|v| sign * v)
}

/// FNV-1a over every particle's position bits (absent: a marker).
fn checksum(state: &SpotState) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for id in 0..state.origins.len() as u32 {
        let words = state
            .position(id)
            .map_or([u64::MAX; 3], |p| p.map(f64::to_bits));
        for w in words {
            h = (h ^ w).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cases: Vec<&str> = if args.is_empty() {
        vec!["move", "relax", "headline"]
    } else {
        args.iter().map(String::as_str).collect()
    };
    for case in cases {
        match case {
            "move" => {
                let config = SpotConfig::rycroft_2010(
                    "rycroft",
                    Packing::Lattice(LatticeKind::Fcc001),
                    RelaxConfig::OFF,
                );
                let silo = slot_silo(50.0, 60.0);
                let mut state =
                    SpotState::new(config, &silo, None, &mut rng::stream(0, 0, 0)).unwrap();
                let moves = bulk_moves(50.0, 60.0, &mut rng::stream(1, 0, 0));
                let calls = 1_000_000;
                let t = ThreadTime::now();
                let mut particles = 0;
                for k in 0..calls {
                    let (c, d) = moves[k % moves.len()];
                    particles += state
                        .shift(c, signed(d, k, moves.len()), |_, _, _| {})
                        .particles;
                }
                let s = t.elapsed().as_secs_f64();
                println!(
                    "move: {:.3} us per Rycroft spot move ({:.1} particles), checksum {:016x}",
                    1e6 * s / calls as f64,
                    particles as f64 / calls as f64,
                    checksum(&state)
                );
            }
            "relax" => {
                let relax = RelaxConfig {
                    when: Relaxation::Every,
                    push: 0.8,
                };
                let config = SpotConfig::rycroft_2010("rycroft", Packing::Random, relax);
                let silo = slot_silo(30.0, 40.0);
                let mut state =
                    SpotState::new(config, &silo, None, &mut rng::stream(0, 0, 0)).unwrap();
                let moves = bulk_moves(30.0, 40.0, &mut rng::stream(1, 0, 0));
                let calls = 40_000;
                let t = ThreadTime::now();
                for k in 0..calls {
                    state.relax(moves[k % moves.len()].0, |_, _, _| {});
                }
                let s = t.elapsed().as_secs_f64();
                println!(
                    "relax: {:.2} us per relaxation ({:.1} mobile), checksum {:016x}",
                    1e6 * s / calls as f64,
                    state.relaxed_particles as f64 / state.relaxations as f64,
                    checksum(&state)
                );
            }
            "headline" => {
                let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("comparisons/spot-thesis-headline.toml");
                let scene = Scene::load(&path).unwrap();
                let ModelConfig::Spot(config) = scene.models[0].clone() else {
                    panic!("the headline scene runs the spot model")
                };
                let t = ThreadTime::now();
                let mut state =
                    SpotState::new(config, &scene.silo, None, &mut rng::stream(0, 0, 0)).unwrap();
                let mut r = rng::stream(scene.seed, 0, 0);
                for _ in 0..2500 {
                    state.step(&mut r, |_, _, _| {});
                }
                println!(
                    "headline: {:.2} s for 2,500 steps without probes ({} particle updates), checksum {:016x}",
                    t.elapsed().as_secs_f64(),
                    state.particle_updates,
                    checksum(&state)
                );
            }
            other => {
                eprintln!("unknown case {other}: move, relax or headline");
                std::process::exit(2);
            }
        }
    }
}
