//! Criterion benchmarks of void moves per second on lattices of about 10^6 sites (2D
//! triangular 1000 d x 866 d; 3D FCC [111] 100 x 100 x 82 d), steady regime after the voids
//! have filled the silo, with and without recording every particle drop.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use siloflow::models::void::lattice::{Lattice, LatticeKind};
use siloflow::models::void::{Regime, VoidState};
use siloflow::rng;
use siloflow::{Orifice, Silo};
use std::hint::black_box;

fn warmed(kind: LatticeKind) -> (VoidState, rng::SimRng) {
    let silo = if kind.is_3d() {
        Silo::new(
            100.0,
            Some(100.0),
            82.5,
            Orifice::Disc {
                center_x: 50.0,
                center_y: 50.0,
                radius: 4.0,
            },
        )
        .unwrap()
    } else {
        Silo::new(
            1000.0,
            None,
            866.5,
            Orifice::Slot {
                center_x: 500.0,
                half_width: 5.0,
            },
        )
        .unwrap()
    };
    let lattice = Lattice::build(kind, &silo, "bench").unwrap();
    let layers = lattice.layer_start.len();
    let mut state = VoidState::full(lattice, Regime::Steady);
    let mut rng = rng::stream(1, 0, 0);
    for _ in 0..2 * layers {
        state.step(&mut rng, 1, |_, _, _| {});
    }
    (state, rng)
}

fn void_moves(c: &mut Criterion) {
    for kind in [LatticeKind::Triangular, LatticeKind::Fcc111] {
        let (mut state, mut rng) = warmed(kind);
        let moves_per_step = state.void_count() as u64;
        eprintln!(
            "{}: {} sites, {} voids in flight",
            kind.name(),
            state.lattice.len(),
            moves_per_step
        );
        let mut group = c.benchmark_group(format!("void-{}-1e6", kind.name()));
        group.throughput(Throughput::Elements(moves_per_step));
        group.bench_function("no-recording", |b| {
            b.iter(|| state.step(&mut rng, 1, |_, _, _| {}))
        });
        let mut events: Vec<(u32, u32, u32)> = Vec::with_capacity(4096);
        group.bench_function("recording", |b| {
            b.iter(|| {
                events.clear();
                state.step(&mut rng, 1, |p, from, to| events.push((p, from, to)));
                black_box(events.len())
            })
        });
        group.finish();
    }
}

criterion_group!(benches, void_moves);
criterion_main!(benches);
