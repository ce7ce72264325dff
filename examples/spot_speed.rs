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
use siloflow::bench::rycroft::{self, RycroftCase};
use siloflow::models::spot::SpotState;
use siloflow::rng;
use siloflow::scene::{ModelConfig, Scene};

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
                let RycroftCase { mut state, moves } = rycroft::move_case();
                let calls = 1_000_000;
                let t = ThreadTime::now();
                let mut particles = 0;
                for k in 0..calls {
                    let (c, d) = moves[k % moves.len()];
                    particles += state
                        .shift(c, rycroft::signed(d, k, moves.len()), |_, _, _| {})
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
                let RycroftCase { mut state, moves } = rycroft::relaxation_case();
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
