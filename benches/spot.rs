//! Criterion benchmarks of the spot model: the cost of one spot move with the Rycroft et al.
//! 2010 parameters (r_s = 2.6 d, 3D FCC packing, discrete walk step), and one whole step of
//! the thesis's headline case (40,000 particles, 2D mode) once the spots fill the silo.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::RngExt;
use siloflow::models::spot::walk::{Calibration, Walk, WalkKind};
use siloflow::models::spot::{Influence, SpotConfig, SpotState, SpotWalk, Timing, WallRule};
use siloflow::models::void::Regime;
use siloflow::models::void::lattice::LatticeKind;
use siloflow::scene::{ModelConfig, Scene};
use siloflow::{Orifice, Silo, rng};
use std::hint::black_box;

fn rycroft_spot_move(c: &mut Criterion) {
    let silo = Silo::new(
        50.0,
        Some(8.0),
        60.0,
        Orifice::Slot {
            center_x: 25.0,
            half_width: 4.0,
        },
    )
    .unwrap();
    let walk = Walk::calibrated(
        WalkKind::Discrete {
            dx: 0.676,
            dy: 0.676,
        },
        1.0,
        0.1,
        Calibration::LongRun,
        2,
    );
    let config = SpotConfig {
        name: "rycroft".into(),
        field_path: "bench".into(),
        packing: LatticeKind::Fcc001,
        radius: 2.6,
        alpha: 72.0 / 399.0,
        kappa: 1,
        walk: SpotWalk::Free(walk),
        influence: Influence::Step,
        constant_occupancy: None,
        timing: Timing::Midpoint,
        walls: WallRule::Truncate { buffer: 1.0 },
        regime: Regime::Steady,
        frozen: false,
        planar: false,
    };
    let mut state = SpotState::new(config, &silo, None).unwrap();
    let mut rng = rng::stream(1, 0, 0);
    // Spot centres in the bulk, moves of the discrete walk.
    let moves: Vec<([f64; 3], [f64; 3])> = (0..4096)
        .map(|_| {
            let c = [
                5.0 + 40.0 * rng.random::<f64>(),
                4.0,
                10.0 + 40.0 * rng.random::<f64>(),
            ];
            let s = |r: &mut rng::SimRng| if r.random::<bool>() { 0.676 } else { -0.676 };
            (c, [s(&mut rng), s(&mut rng), 0.1])
        })
        .collect();
    let inside: usize = moves
        .iter()
        .take(256)
        .map(|&(c, _)| state.shift(c, [0.0; 3], |_, _, _| {}).particles)
        .sum();
    eprintln!(
        "Rycroft spot: {:.1} particles per spot on average",
        inside as f64 / 256.0
    );
    let mut group = c.benchmark_group("spot-move");
    group.throughput(Throughput::Elements(1));
    let mut k = 0;
    group.bench_function("rycroft-2010", |b| {
        b.iter(|| {
            let (c, d) = moves[k % moves.len()];
            k += 1;
            // Alternate directions so the packing does not drift over millions of calls.
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            black_box(state.shift(c, [sign * d[0], sign * d[1], sign * d[2]], |_, _, _| {}))
        })
    });
    group.finish();
}

fn thesis_headline_step(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("comparisons/spot-thesis-headline.toml");
    let scene = Scene::load(&path).unwrap();
    let ModelConfig::Spot(config) = scene.models[0].clone() else {
        panic!("the headline scene runs the spot model")
    };
    let mut state = SpotState::new(config, &scene.silo, None).unwrap();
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

criterion_group!(benches, rycroft_spot_move, thesis_headline_step);
criterion_main!(benches);
