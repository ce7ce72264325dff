//! Criterion benchmarks of the kinematic-model solvers on the foundation benchmark case
//! (2D W = 40 d, b = 1.3 d, 6 d orifice, z = 1 -> 40 d; 3D 40 x 40 d, 6 x 6 d orifice).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use siloflow::check::ckm::{B, Z_START, case_grid, case_profile, exact_on, run_case, table_dz};
use siloflow::models::ckm::fd::{FdMethod, Implicit1d};
use std::hint::black_box;

fn sweeps(c: &mut Criterion) {
    let mut group = c.benchmark_group("ckm-sweep-3200");
    let n = 3200;
    let grid = case_grid(n, false);
    let coef = 0.5 * B * grid.dx / (grid.dx * grid.dx);
    let solver = Implicit1d::new(n, coef);
    let mut v = exact_on(grid, &case_profile(false), Z_START);
    let mut scratch = vec![0.0; n];
    group.bench_function("thomas", |b| b.iter(|| solver.solve(black_box(&mut v))));
    group.bench_function("crank-nicolson-step", |b| {
        b.iter(|| solver.apply(black_box(&mut v), 2.0 * coef, &mut scratch))
    });
    group.finish();
}

fn runs_2d(c: &mut Criterion) {
    let mut group = c.benchmark_group("ckm-2d-case");
    group.sample_size(10);
    for method in [
        FdMethod::BackwardEuler,
        FdMethod::CrankNicolson,
        FdMethod::Explicit,
    ] {
        for n in [100, 400, 1600] {
            let grid = case_grid(n, false);
            let dz = table_dz(method, grid);
            group.bench_with_input(BenchmarkId::new(method.name(), n), &n, |b, _| {
                b.iter(|| run_case(method, grid, dz))
            });
        }
    }
    group.finish();
}

fn runs_3d(c: &mut Criterion) {
    let mut group = c.benchmark_group("ckm-3d-case");
    group.sample_size(10);
    for n in [25, 50, 100] {
        let grid = case_grid(n, true);
        group.bench_with_input(BenchmarkId::new("adi", n), &n, |b, _| {
            b.iter(|| run_case(FdMethod::Adi, grid, grid.dx))
        });
    }
    group.finish();
}

criterion_group!(benches, sweeps, runs_2d, runs_3d);
criterion_main!(benches);
