//! A silo periodic through its thickness (`silo.periodic_y`), model by model: the CKM's
//! periodic exact solution against its periodic finite differences, the void model's wrapped
//! lattices, the spot model's images, the DEM's box check, and the scene's refusals.

use approx::assert_relative_eq;
use nalgebra::Point3;
use siloflow::check::ckm::relative_l2;
use siloflow::model::{Model, Request};
use siloflow::models::ckm::blaw::BLaw;
use siloflow::models::ckm::fd::{FdMethod, Grid, Marcher};
use siloflow::models::ckm::{
    CkmConfig, CkmMethod, CkmModel, CkmSource, exact_profile, orifice_cell_averages,
};
use siloflow::rng;
use siloflow::{Needs, Orifice, Silo};

fn ckm_config(method: CkmMethod) -> CkmConfig {
    CkmConfig {
        name: "ckm".into(),
        field_path: "model[0]".into(),
        b: BLaw::Constant(1.3),
        method,
        source: CkmSource::Orifice,
        cells_x: None,
        cells_y: None,
        dz: None,
        tolerance: 1e-6,
        rannacher_steps: 2,
        start_height: 0.0,
        packing_fraction: 0.9,
        drain_per_step: 1.0,
    }
}

/// The DEM's slab (4 d thick) 16 d wide, periodic in y when `periodic`, with `orifice`.
fn slab(orifice: Orifice, periodic: bool) -> Silo {
    Silo::new(16.0, Some(4.0), 40.0, orifice)
        .unwrap()
        .with_periodic_y(periodic)
        .unwrap()
}

/// A rect 4 d across and 1.5 d deep whose y-range 0.25..1.75 d sits next to the seam at y = 0,
/// so its periodic image at y - 4 is felt within a few d of the floor.
fn rect_by_the_seam() -> Orifice {
    Orifice::Rect {
        center_x: 8.0,
        center_y: 1.0,
        half_x: 2.0,
        half_y: 0.75,
    }
}

/// `method` on `n` cells per d from the orifice's cell averages to `z` (d), y periodic or not.
fn march(silo: &Silo, method: FdMethod, n: usize, dz: f64, z: f64) -> (Grid, Vec<f64>, f64) {
    let h = 1.0 / n as f64;
    let grid = Grid {
        nx: 16 * n,
        ny: 4 * n,
        dx: h,
        dy: h,
    };
    let mut v = orifice_cell_averages(silo, grid);
    let before = grid.flux(&v);
    Marcher::new(grid, method, 2)
        .unwrap()
        .with_periodic_y(silo.periodic_y())
        .march(&mut v, &BLaw::Constant(1.3), 0.0, z, dz, true, |_, _| {})
        .unwrap();
    let drift = (grid.flux(&v) - before).abs() / before;
    (grid, v, drift)
}

fn exact_on(silo: &Silo, grid: Grid, z: f64) -> Vec<f64> {
    let exact = exact_profile(silo, CkmSource::Orifice).unwrap();
    let mut out = vec![0.0; grid.len()];
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            out[j * grid.nx + i] = exact.eval(grid.x(i), grid.y(j), 1.3 * z).0;
        }
    }
    out
}

#[test]
fn ckm_periodic_finite_differences_converge_to_the_periodic_exact_solution() {
    let periodic = slab(rect_by_the_seam(), true);
    let walled = slab(rect_by_the_seam(), false);
    let z = 3.0;
    // ADI is second order in space and z together (dz = dx): the error must fall by about 4
    // per halving. The periodic exact solution is the reference; the walled one is far off
    // (the seam's image), so this cannot pass with the wrong boundary in either.
    let mut errors = Vec::new();
    for n in [4usize, 8, 16] {
        let (grid, v, drift) = march(&periodic, FdMethod::Adi, n, 1.0 / n as f64, z);
        assert!(drift < 1e-13, "ADI flux drift {drift:e} at {n} cells per d");
        errors.push(relative_l2(&v, &exact_on(&periodic, grid, z)));
        let walled_distance = relative_l2(&v, &exact_on(&walled, grid, z));
        assert!(
            walled_distance > 0.05,
            "walled exact only {walled_distance}"
        );
    }
    eprintln!("periodic ADI errors at 4, 8, 16 cells per d: {errors:?}");
    for k in 1..errors.len() {
        let ratio = errors[k - 1] / errors[k];
        assert!(
            (3.0..5.5).contains(&ratio),
            "order ratio {ratio} ({errors:?})"
        );
    }
    assert!(errors[2] < 2e-4, "{errors:?}");
    // Backward Euler and explicit, split by direction, on the same ring: first order in z
    // (backward Euler) and stable explicit steps converge to the same solution.
    let (grid, v, drift) = march(&periodic, FdMethod::BackwardEuler, 8, 0.01, z);
    assert!(drift < 1e-12, "backward Euler flux drift {drift:e}");
    let e = relative_l2(&v, &exact_on(&periodic, grid, z));
    assert!(e < 1e-2, "backward Euler {e}");
    let limit = Marcher::explicit_limit(grid, 1.3);
    let (grid, v, drift) = march(&periodic, FdMethod::Explicit, 8, 0.9 * limit, z);
    assert!(drift < 1e-12, "explicit flux drift {drift:e}");
    let e = relative_l2(&v, &exact_on(&periodic, grid, z));
    assert!(e < 1e-2, "explicit {e}");
}

#[test]
fn ckm_periodic_exact_conserves_and_a_rect_spanning_the_period_is_the_slot() {
    // Flux per period: the midpoint rule on a fine grid (spectral for a smooth periodic
    // function in y; the x walls mirror, so it is even there too) gives the orifice's area.
    let periodic = slab(rect_by_the_seam(), true);
    let exact = exact_profile(&periodic, CkmSource::Orifice).unwrap();
    for z in [0.5, 3.0, 20.0] {
        let n = 400;
        let (hx, hy) = (16.0 / n as f64, 4.0 / n as f64);
        let mut flux = 0.0;
        for j in 0..n {
            for i in 0..n {
                let (x, y) = ((i as f64 + 0.5) * hx, (j as f64 + 0.5) * hy);
                flux += exact.eval(x, y, 1.3 * z).0 * hx * hy;
            }
        }
        assert_relative_eq!(flux, 6.0, max_relative = 1e-9);
    }
    // A rect as deep as the period is the slot: exactly (the images tile the ring) and in
    // finite differences (y-uniform data stay y-uniform on the ring).
    let full = slab(
        Orifice::Rect {
            center_x: 8.0,
            center_y: 2.0,
            half_x: 2.0,
            half_y: 2.0,
        },
        true,
    );
    let slot = slab(
        Orifice::Slot {
            center_x: 8.0,
            half_width: 2.0,
        },
        true,
    );
    let setup = |silo: &Silo, method: CkmMethod| {
        let mut m = CkmModel::new(ckm_config(method));
        let request = Request {
            needs: Needs::VELOCITY,
            heights: vec![2.0, 6.0],
            top_of_interest: 6.0,
            ..Request::default()
        };
        m.setup(silo, &request, &mut rng::stream(1, 0, 0)).unwrap();
        m
    };
    for method in [CkmMethod::Exact, CkmMethod::Fd(FdMethod::Adi)] {
        let (a, b) = (setup(&full, method), setup(&slot, method));
        let (fa, fb) = (a.view().field.unwrap(), b.view().field.unwrap());
        for (x, y, z) in [
            (8.0, 0.1, 2.0),
            (5.3, 3.9, 6.0),
            (9.9, 2.0, 2.0),
            (3.0, -0.7, 6.0),
        ] {
            let (sa, sb) = (
                fa.sample(Point3::new(x, y, z)),
                fb.sample(Point3::new(x, y, z)),
            );
            assert_relative_eq!(sa.down, sb.down, epsilon = 1e-12, max_relative = 1e-12);
            assert_relative_eq!(sa.horizontal[0], sb.horizontal[0], epsilon = 1e-12);
            assert!(
                sa.horizontal[1].abs() < 1e-12,
                "{method:?}: u_y {}",
                sa.horizontal[1]
            );
        }
    }
    // The grid field samples the ring: y and y + T give the same velocity, also next to the
    // seam where a mirrored stencil would differ.
    let fd = setup(&periodic, CkmMethod::Fd(FdMethod::Adi));
    let f = fd.view().field.unwrap();
    for (x, y) in [(8.0, 0.05), (7.0, 3.97), (9.0, 1.0)] {
        let (a, b) = (
            f.sample(Point3::new(x, y, 2.0)),
            f.sample(Point3::new(x, y + 4.0, 2.0)),
        );
        assert_relative_eq!(a.down, b.down, max_relative = 1e-12);
    }
    let exact = setup(&periodic, CkmMethod::Exact);
    let e = exact.view().field.unwrap();
    for (x, y) in [(8.0, 0.05), (7.0, 3.97), (8.5, 1.9)] {
        let (a, b) = (
            f.sample(Point3::new(x, y, 2.0)).down,
            e.sample(Point3::new(x, y, 2.0)).down,
        );
        assert!((a - b).abs() < 5e-3, "grid {a} vs exact {b} at ({x}, {y})");
    }
}
