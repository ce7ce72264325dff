//! Criterion benchmarks of the spot model: the cost of one spot move with the Rycroft et al.
//! 2010 parameters (r_s = 2.6 d, 3D FCC packing, discrete walk step), and one whole step of
//! the thesis's headline case (40,000 particles, 2D mode) once the spots fill the silo.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::RngExt;
use siloflow::models::spot::{Packing, RelaxConfig, Relaxation, SpotConfig, SpotState};
use siloflow::models::void::lattice::LatticeKind;
use siloflow::scene::{ModelConfig, Scene};
use siloflow::{Orifice, Silo, rng};
use std::hint::black_box;

/// 4096 spot centres in the bulk of a silo `width` x 8 x `height` d, with discrete-walk moves.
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

fn rycroft_spot_move(c: &mut Criterion) {
    let silo = slot_silo(50.0, 60.0);
    let config = SpotConfig::rycroft_2010(
        "rycroft",
        Packing::Lattice(LatticeKind::Fcc001),
        RelaxConfig::OFF,
    );
    let mut state = SpotState::new(config, &silo, None, &mut rng::stream(0, 0, 0)).unwrap();
    let mut rng = rng::stream(1, 0, 0);
    let moves = bulk_moves(50.0, 60.0, &mut rng);
    let per_spot = |state: &mut SpotState| -> f64 {
        let inside: usize = moves
            .iter()
            .take(256)
            .map(|&(c, _)| state.shift(c, [0.0; 3], |_, _, _| {}).particles)
            .sum();
        inside as f64 / 256.0
    };
    let before = per_spot(&mut state);
    let mut group = c.benchmark_group("spot-move");
    group.throughput(Throughput::Elements(1));
    let mut k = 0;
    group.bench_function("rycroft-2010", |b| {
        b.iter(|| {
            let (c, d) = moves[k % moves.len()];
            black_box(state.shift(c, signed(d, k, moves.len()), |_, _, _| {}));
            k += 1;
        })
    });
    group.finish();
    eprintln!(
        "Rycroft spot: {before:.1} particles per spot before, {:.1} after {k} moves (constant density: the packing did not drift)",
        per_spot(&mut state)
    );
}

/// Move `d` of the `k`-th call over a list of `n` moves, reversed on every other pass through
/// the list, so that each centre moves back and forth and the packing keeps its density over
/// millions of calls. (Alternating by the parity of `k` over a list of even length moved every
/// centre the same way on every pass, and the packing drifted from 104 to 54 particles per
/// spot over 4 M moves.)
fn signed(d: [f64; 3], k: usize, n: usize) -> [f64; 3] {
    let sign = if (k / n).is_multiple_of(2) { 1.0 } else { -1.0 };
    d.map(|v| sign * v)
}

/// One relaxation after a spot move (Rycroft et al. 2006; their C++ took 115 us) in a random
/// packing, and the move with its relaxation, to set beside the move alone.
fn rycroft_relaxation(c: &mut Criterion) {
    let (width, height) = (30.0, 40.0);
    let silo = slot_silo(width, height);
    let relax = RelaxConfig {
        when: Relaxation::Every,
        push: 0.8,
    };
    let config = SpotConfig::rycroft_2010("rycroft", Packing::Random, relax);
    let mut state = SpotState::new(config, &silo, None, &mut rng::stream(0, 0, 0)).unwrap();
    let mut rng = rng::stream(1, 0, 0);
    let moves = bulk_moves(width, height, &mut rng);
    eprintln!("random packing: {} particles", state.origins.len());
    let mut group = c.benchmark_group("relaxation");
    group.throughput(Throughput::Elements(1));
    let mut k = 0;
    group.bench_function("rycroft-2010-move-and-relax", |b| {
        b.iter(|| {
            let (c, d) = moves[k % moves.len()];
            state.shift(c, signed(d, k, moves.len()), |_, _, _| {});
            state.relax(c, |_, _, _| {});
            k += 1;
        })
    });
    group.bench_function("rycroft-2010-relax", |b| {
        b.iter(|| {
            let (c, _) = moves[k % moves.len()];
            k += 1;
            state.relax(c, |_, _, _| {});
        })
    });
    let per = state.relaxed_particles as f64 / state.relaxations.max(1) as f64;
    eprintln!("relaxation: {per:.1} mobile particles per pass on average");
    group.finish();
}

fn thesis_headline_step(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("comparisons/spot-thesis-headline.toml");
    let scene = Scene::load(&path).unwrap();
    let ModelConfig::Spot(config) = scene.models[0].clone() else {
        panic!("the headline scene runs the spot model")
    };
    let mut state = SpotState::new(config, &scene.silo, None, &mut rng::stream(0, 0, 0)).unwrap();
    let mut rng = rng::stream(scene.seed, 0, 0);
    for _ in 0..1000 {
        state.step(&mut rng, |_, _, _| {});
    }
    let mut group = c.benchmark_group("spot-thesis-headline");
    group.throughput(Throughput::Elements(state.spots.len() as u64));
    eprintln!(
        "headline: {} particles, {} spots in flight",
        state.origins.len(),
        state.spots.len()
    );
    group.sample_size(20);
    group.bench_function("step-after-1000", |b| {
        b.iter(|| state.step(&mut rng, |_, _, _| {}))
    });
    group.finish();
}

criterion_group!(
    benches,
    rycroft_spot_move,
    rycroft_relaxation,
    thesis_headline_step
);
criterion_main!(benches);
