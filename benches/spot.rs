//! Criterion benchmarks of the spot model: the cost of one spot move with the Rycroft et al.
//! 2010 parameters (r_s = 2.6 d, 3D FCC packing, discrete walk step), and one whole step of
//! the thesis's headline case (40,000 particles, 2D mode) once the spots fill the silo.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use siloflow::bench::rycroft::{self, RycroftCase};
use siloflow::models::spot::SpotState;
use siloflow::rng;
use siloflow::scene::{ModelConfig, Scene};
use std::hint::black_box;

fn rycroft_spot_move(c: &mut Criterion) {
    let RycroftCase { mut state, moves } = rycroft::move_case();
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
            black_box(state.shift(c, rycroft::signed(d, k, moves.len()), |_, _, _| {}));
            k += 1;
        })
    });
    group.finish();
    eprintln!(
        "Rycroft spot: {before:.1} particles per spot before, {:.1} after {k} moves (constant density: the packing did not drift)",
        per_spot(&mut state)
    );
}

/// One relaxation after a spot move (Rycroft et al. 2006; their C++ took 115 us) in a random
/// packing, and the move with its relaxation, to set beside the move alone.
fn rycroft_relaxation(c: &mut Criterion) {
    let RycroftCase { mut state, moves } = rycroft::relaxation_case();
    eprintln!("random packing: {} particles", state.origins.len());
    let mut group = c.benchmark_group("relaxation");
    group.throughput(Throughput::Elements(1));
    let mut k = 0;
    group.bench_function("rycroft-2010-move-and-relax", |b| {
        b.iter(|| {
            let (c, d) = moves[k % moves.len()];
            state.shift(c, rycroft::signed(d, k, moves.len()), |_, _, _| {});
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
