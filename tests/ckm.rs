//! The kinematic model against exact solutions: orders, conservation, positivity, ringing,
//! streamlines, height-varying b and the `auto` method without an exact solution.

use approx::assert_relative_eq;
use nalgebra::Point3;
use siloflow::check::ckm::{self, relative_l2};
use siloflow::model::{Model, Request, SteadyField};
use siloflow::models::ckm::blaw::BLaw;
use siloflow::models::ckm::fd::{FdMethod, Grid, Marcher};
use siloflow::models::ckm::{
    CkmConfig, CkmMethod, CkmModel, CkmSource, exact_profile, orifice_cell_averages, tracer,
};
use siloflow::rng;
use siloflow::{Needs, Orifice, Silo};

fn config(b: BLaw, method: CkmMethod, source: CkmSource) -> CkmConfig {
    CkmConfig {
        name: "ckm".into(),
        field_path: "model[0]".into(),
        b,
        method,
        source,
        source_width: None,
        source_depth: 0.0,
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

fn slot_silo(width: f64, orifice: f64) -> Silo {
    Silo::new(
        width,
        None,
        100.0,
        Orifice::Slot {
            center_x: width / 2.0,
            half_width: orifice / 2.0,
        },
    )
    .unwrap()
}

#[test]
fn convergence_orders_conservation_positivity_and_refusal() {
    let (report, fig) = ckm::run(true);
    assert!(report.passed, "{}", report.text);
    assert!(
        (fig.space_order - 2.0).abs() < 0.1,
        "space order {}",
        fig.space_order
    );
    assert!(
        (fig.be_order - 1.0).abs() < 0.1,
        "backward Euler order {}",
        fig.be_order
    );
    assert!(
        (fig.cn_order - 2.0).abs() < 0.1,
        "Crank-Nicolson order {}",
        fig.cn_order
    );
    assert!(
        (fig.adi_order - 2.0).abs() < 0.1,
        "ADI order {}",
        fig.adi_order
    );
    assert!(fig.flux_drift < 1e-12, "flux drift {}", fig.flux_drift);
    // The shapes (check::ckm_shapes): second order against the cylinder's series and the
    // hoppers' similarity solution, the discharge kept to round-off in every shape. A
    // mapped flux without its moving-face term converges to the wrong hopper flow (order 0).
    assert!(
        (fig.cylinder_order - 2.0).abs() < 0.1,
        "cylinder order {}",
        fig.cylinder_order
    );
    assert!(
        (fig.hopper_order - 2.0).abs() < 0.1,
        "hopper order {}",
        fig.hopper_order
    );
    assert!(
        fig.shape_flux_drift < 1e-12,
        "shapes' discharge drift {}",
        fig.shape_flux_drift
    );
    assert!(
        fig.be_min >= 0.0,
        "backward Euler went negative: {}",
        fig.be_min
    );
    // Without the start-up Crank-Nicolson rings well below zero on a narrow top-hat; with it the
    // undershoot is bounded (here: none at all below 1e-6).
    assert!(
        fig.cn_undershoot[0] > 0.1,
        "expected ringing without start-up: {}",
        fig.cn_undershoot[0]
    );
    assert!(
        fig.cn_undershoot[1] < 1e-6,
        "undershoot with start-up: {}",
        fig.cn_undershoot[1]
    );
    assert!(fig.explicit_refused);
}

#[test]
fn crank_nicolson_from_the_orifice_matches_the_exact_solution() {
    let silo = slot_silo(40.0, 6.0);
    let grid = Grid {
        nx: 800,
        ny: 1,
        dx: 0.05,
        dy: 1.0,
    };
    let mut v = orifice_cell_averages(&silo, grid);
    let mut m = Marcher::new(grid, FdMethod::CrankNicolson, 2).unwrap();
    m.march(
        &mut v,
        &BLaw::Constant(1.3),
        0.0,
        20.0,
        0.05,
        true,
        |_, _| {},
    )
    .unwrap();
    let exact = exact_profile(&silo, CkmSource::Orifice).unwrap();
    let reference: Vec<f64> = (0..grid.nx)
        .map(|i| exact.eval(grid.x(i), 0.0, 1.3 * 20.0).0)
        .collect();
    let e = relative_l2(&v, &reference);
    // Second order from dx = dz = 0.05 d: the measured space constant (9.5e-6 at dx = 0.1 d,
    // from the check) predicts about 2.4e-6; allow a factor 4 for the start from the floor.
    assert!(e < 1e-5, "relative L2 {e}");
}

#[test]
fn height_varying_b_matches_the_tau_substitution() {
    // dv/dz = b(z) v_xx is the heat equation in tau = int b dz, so the exact solution still
    // applies; finite differences march in tau and must converge to it at second order.
    let law = BLaw::Linear {
        at_floor: 0.8,
        slope: 0.03,
    };
    let silo = slot_silo(40.0, 6.0);
    let exact = exact_profile(&silo, CkmSource::Orifice).unwrap();
    let mut errors = Vec::new();
    for n in [200usize, 400] {
        let grid = Grid {
            nx: n,
            ny: 1,
            dx: 40.0 / n as f64,
            dy: 1.0,
        };
        let mut v: Vec<f64> = (0..n)
            .map(|i| exact.eval(grid.x(i), 0.0, law.tau(1.0)).0)
            .collect();
        let mut m = Marcher::new(grid, FdMethod::CrankNicolson, 0).unwrap();
        m.march(&mut v, &law, 1.0, 30.0, grid.dx, false, |_, _| {})
            .unwrap();
        let reference: Vec<f64> = (0..n)
            .map(|i| exact.eval(grid.x(i), 0.0, law.tau(30.0)).0)
            .collect();
        errors.push(relative_l2(&v, &reference));
    }
    let order = (errors[0] / errors[1]).log2();
    assert!(
        (order - 2.0).abs() < 0.1,
        "order {order}, errors {errors:?}"
    );
}

#[test]
fn point_source_streamlines_are_parabolas() {
    // Walls 1000 d away: their images are below double precision at these heights.
    let silo = Silo::new(
        2000.0,
        None,
        200.0,
        Orifice::Slot {
            center_x: 1000.0,
            half_width: 0.5,
        },
    )
    .unwrap();
    let mut model = CkmModel::new(config(
        BLaw::Constant(1.3),
        CkmMethod::Exact,
        CkmSource::Point,
    ));
    let request = Request {
        needs: Needs::VELOCITY,
        ..Request::default()
    };
    model
        .setup(&silo, &request, &mut rng::stream(1, 0, 0))
        .unwrap();
    let field = model.view().field.unwrap();
    for x0 in [3.0, 10.0] {
        let seed = Point3::new(1000.0 + x0, 0.0, 100.0);
        let (path, _) = tracer::streamline(field, seed, 2.0, 1.0, 1e-12);
        let c0 = x0 * x0 / 100.0;
        for p in &path {
            let c = (p.x - 1000.0).powi(2) / p.z;
            assert!(
                ((c - c0) / c0).abs() < 1e-6,
                "x^2/z = {c} at z = {}, seed value {c0}",
                p.z
            );
        }
    }
}

#[test]
fn tracers_follow_the_streamline_of_their_seed() {
    let silo = slot_silo(40.0, 6.0);
    let mut model = CkmModel::new(config(
        BLaw::Constant(1.3),
        CkmMethod::Exact,
        CkmSource::Orifice,
    ));
    let seed = Point3::new(14.0, 0.0, 30.0);
    let request = Request {
        needs: Needs::TRACERS,
        tracer_seeds: vec![seed],
        ..Request::default()
    };
    let mut rng = rng::stream(1, 0, 0);
    model.setup(&silo, &request, &mut rng).unwrap();
    for _ in 0..200 {
        model.step(&mut rng).unwrap();
    }
    let p = model.view().tracers[0].position;
    assert!(p.z < 25.0, "tracer hardly moved: {p}");
    let field = model.view().field.unwrap();
    let (path, _) = tracer::streamline(field, seed, p.z, 30.0 - p.z, 1e-12);
    let end = path.last().unwrap();
    assert_relative_eq!(end.z, p.z, epsilon = 1e-12);
    assert!(
        (end.x - p.x).abs() < 1e-6,
        "tracer at x = {}, streamline at x = {}",
        p.x,
        end.x
    );
    // The field's flux is the orifice's: v0 = 1 over 6 d.
    let flux: f64 = (0..4000)
        .map(|i| {
            field
                .sample(Point3::new((i as f64 + 0.5) * 0.01, 0.0, 17.0))
                .down
                * 0.01
        })
        .sum();
    assert_relative_eq!(flux, 6.0, max_relative = 1e-9);
}

#[test]
fn auto_without_an_exact_solution_meets_its_tolerance() {
    let silo = Silo::new(
        16.0,
        Some(16.0),
        30.0,
        Orifice::Disc {
            center_x: 8.0,
            center_y: 8.0,
            radius: 2.0,
        },
    )
    .unwrap();
    let mut auto = CkmModel::new(CkmConfig {
        tolerance: 1e-3,
        ..config(BLaw::Constant(1.3), CkmMethod::Auto, CkmSource::Orifice)
    });
    let request = Request {
        needs: Needs::VELOCITY,
        heights: vec![10.0],
        top_of_interest: 10.0,
        ..Request::default()
    };
    auto.setup(&silo, &request, &mut rng::stream(1, 0, 0))
        .unwrap();
    let mut fine = CkmModel::new(CkmConfig {
        cells_x: Some(256),
        cells_y: Some(256),
        dz: Some(0.0625),
        ..config(
            BLaw::Constant(1.3),
            CkmMethod::Fd(FdMethod::Adi),
            CkmSource::Orifice,
        )
    });
    fine.setup(&silo, &request, &mut rng::stream(1, 0, 0))
        .unwrap();
    let sample = |m: &CkmModel| -> Vec<f64> {
        let f = m.view().field.unwrap();
        (0..64)
            .flat_map(|j| (0..64).map(move |i| (i, j)))
            .map(|(i, j)| {
                f.sample(Point3::new(
                    (i as f64 + 0.5) * 0.25,
                    (j as f64 + 0.5) * 0.25,
                    10.0,
                ))
                .down
            })
            .collect()
    };
    let e = relative_l2(&sample(&auto), &sample(&fine));
    assert!(
        e < 1e-3,
        "auto is {e} from a 256^2 reference: {}",
        auto.describe()
    );
}

#[test]
fn field_is_mirror_symmetric_in_a_centred_silo() {
    let silo = slot_silo(30.0, 4.0);
    let mut model = CkmModel::new(config(
        BLaw::Constant(0.9),
        CkmMethod::Exact,
        CkmSource::Orifice,
    ));
    model
        .setup(&silo, &Request::default(), &mut rng::stream(1, 0, 0))
        .unwrap();
    let f = model.view().field.unwrap();
    for (x, z) in [(1.0, 3.0), (7.5, 12.0), (14.0, 40.0)] {
        let a = f.sample(Point3::new(x, 0.0, z));
        let b = f.sample(Point3::new(30.0 - x, 0.0, z));
        assert_relative_eq!(a.down, b.down, max_relative = 1e-12);
        assert_relative_eq!(a.horizontal[0], -b.horizontal[0], max_relative = 1e-10);
    }
    let _: &dyn SteadyField = f;
}

/// The field's downward speed at `n` points across the width at height `z` (d), per unit flux.
fn profile_at(model: &CkmModel, width: f64, z: f64, n: usize) -> Vec<f64> {
    let f = model.view().field.unwrap();
    (0..n)
        .map(|i| {
            f.sample(Point3::new((i as f64 + 0.5) * width / n as f64, 0.0, z))
                .down
        })
        .collect()
}

fn set_up(cfg: CkmConfig, silo: &Silo, heights: Vec<f64>) -> CkmModel {
    let mut m = CkmModel::new(cfg);
    let request = Request {
        needs: Needs::VELOCITY,
        top_of_interest: heights.iter().copied().fold(0.0, f64::max),
        heights,
        ..Request::default()
    };
    m.setup(silo, &request, &mut rng::stream(1, 0, 0)).unwrap();
    m
}

#[test]
fn a_sunken_or_narrower_source_is_the_same_flow_seen_higher_or_through_a_narrower_slot() {
    // With constant b, a source D below the floor gives at z the field the floor's source
    // gives at z + D (the same diffusion time b (z + D)); a source of width w is the silo
    // with an orifice of width w. Exact fields agree to round-off; the finite differences
    // started from the sunken source's exact data converge to the exact field at second order.
    let silo = slot_silo(40.0, 6.0);
    let b = BLaw::Constant(1.1);
    let sunken = CkmConfig {
        source_depth: 2.5,
        ..config(b.clone(), CkmMethod::Exact, CkmSource::Point)
    };
    let floor = config(b.clone(), CkmMethod::Exact, CkmSource::Point);
    let (a, c) = (
        set_up(sunken.clone(), &silo, vec![4.0]),
        set_up(floor, &silo, vec![6.5]),
    );
    let (pa, pc) = (
        profile_at(&a, 40.0, 4.0, 200),
        profile_at(&c, 40.0, 6.5, 200),
    );
    assert!(relative_l2(&pa, &pc) < 1e-12, "{}", relative_l2(&pa, &pc));
    let fd_error = |cells: usize, dz: f64| {
        let fd = CkmConfig {
            cells_x: Some(cells),
            dz: Some(dz),
            method: CkmMethod::Fd(FdMethod::CrankNicolson),
            ..sunken.clone()
        };
        relative_l2(
            &profile_at(&set_up(fd, &silo, vec![4.0]), 40.0, 4.0, 200),
            &pa,
        )
    };
    let (coarse, fine) = (fd_error(400, 0.1), fd_error(800, 0.05));
    let order = (coarse / fine).log2();
    assert!(
        (order - 2.0).abs() < 0.2 && fine < 4e-5,
        "finite differences from the sunken source: errors {coarse:e}, {fine:e} (order {order})"
    );
    let narrow = CkmConfig {
        source_width: Some(3.0),
        ..config(b.clone(), CkmMethod::Exact, CkmSource::Orifice)
    };
    let slot3 = config(b, CkmMethod::Exact, CkmSource::Orifice);
    let pn = profile_at(&set_up(narrow, &silo, vec![5.0]), 40.0, 5.0, 200);
    let p3 = profile_at(
        &set_up(slot3, &slot_silo(40.0, 3.0), vec![5.0]),
        40.0,
        5.0,
        200,
    );
    assert!(relative_l2(&pn, &p3) < 1e-12, "{}", relative_l2(&pn, &p3));
}

/// Relative L2 error at z = 40 d of the compact fourth-order scheme on the benchmark case
/// (exact start at z = 1 d) with `n` cells across and z-steps of `k dx`.
fn compact_error(n: usize, k: f64, three_d: bool) -> f64 {
    use siloflow::check::ckm::{
        Z_END, case_grid, case_profile, exact_on, relative_l2, run_compact,
    };
    let grid = case_grid(n, three_d);
    let (v, _) = run_compact(grid, k * grid.dx);
    relative_l2(&v, &exact_on(grid, &case_profile(three_d), Z_END))
}

#[test]
fn the_compact_scheme_converges_at_fourth_order_in_2d() {
    // Halving dx and dz together divides a fourth-order error by 16. Deterministic, so the
    // tolerance is about the asymptotic range only: the observed order on the two finest
    // pairs within 0.35 of 4 (a second-order scheme gives 2, a third-order error term 3).
    let errors: Vec<f64> = [25, 50, 100, 200]
        .iter()
        .map(|&n| compact_error(n, 2.0, false))
        .collect();
    eprintln!("2D compact errors at 25, 50, 100, 200 cells, dz = 2 dx: {errors:?}");
    for pair in errors.windows(2).skip(1) {
        let order = (pair[0] / pair[1]).log2();
        assert!(
            (order - 4.0).abs() < 0.35,
            "order {order:.3} from {errors:?}"
        );
    }
}

#[test]
fn the_compact_scheme_converges_at_fourth_order_in_3d() {
    let errors: Vec<f64> = [20, 40, 80]
        .iter()
        .map(|&n| compact_error(n, 2.0, true))
        .collect();
    eprintln!("3D compact errors at 20, 40, 80 cells, dz = 2 dx: {errors:?}");
    let order = (errors[1] / errors[2]).log2();
    assert!(
        (order - 4.0).abs() < 0.35,
        "order {order:.3} from {errors:?}"
    );
}

/// A 3D silo with a disc orifice: `(width, thickness, centre_x, centre_y, radius)` (d).
type DiscCase = (f64, f64, f64, f64, f64);

/// The silo of `comparisons/ckm-disc-3d.toml`: 20 x 20 d, a disc of radius 2 d in the middle.
const DISC_SCENE: DiscCase = (20.0, 20.0, 10.0, 10.0, 2.0);

fn disc_silo((w, t, cx, cy, r): DiscCase) -> Silo {
    Silo::new(
        w,
        Some(t),
        40.0,
        Orifice::Disc {
            center_x: cx,
            center_y: cy,
            radius: r,
        },
    )
    .unwrap()
}

/// The exact disc solution (quadrature over chords, converged) after diffusion time `tau`
/// (d^2) at the centres of `nx x ny` cells.
fn disc_exact((w, t, cx, cy, r): DiscCase, (nx, ny): (usize, usize), tau: f64) -> Vec<f64> {
    use siloflow::models::ckm::disc::DiscSource;
    let disc = DiscSource {
        cx,
        cy,
        radius: r,
        width: w,
        thickness: t,
        periodic_y: false,
    };
    let xs: Vec<f64> = (0..nx).map(|i| (i as f64 + 0.5) * w / nx as f64).collect();
    let ys: Vec<f64> = (0..ny).map(|j| (j as f64 + 0.5) * t / ny as f64).collect();
    disc.on_grid(&xs, &ys, tau).unwrap().0
}

/// The model's field at the centres of `nx x ny` cells of the silo `(w, t)` (d) at height `z`
/// (d): at the cell centres of a grid field's own grid its Catmull-Rom interpolation is exact.
fn field_on_cells(
    model: &CkmModel,
    (w, t): (f64, f64),
    (nx, ny): (usize, usize),
    z: f64,
) -> Vec<f64> {
    let f = model.view().field.unwrap();
    let (hx, hy) = (w / nx as f64, t / ny as f64);
    (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| {
            f.sample(Point3::new((i as f64 + 0.5) * hx, (j as f64 + 0.5) * hy, z))
                .down
        })
        .collect()
}

/// Cells of a CKM described as "... on NXxNY cells ...".
fn described_cells(model: &CkmModel) -> (usize, usize) {
    let text = model.describe();
    let at = text.find(" on ").expect("a grid is described") + 4;
    let mut parts = text[at..].split(' ').next().unwrap().split('x');
    (
        parts.next().unwrap().parse().unwrap(),
        parts.next().unwrap().parse().unwrap(),
    )
}

#[test]
fn the_disc_quadrature_matches_a_fine_adi_solution() {
    // The quadrature is checked against closed forms in src/models/ckm/disc.rs (the centre's
    // 1 - exp(-R^2 / 4 tau) far from walls, the flux); here against an independent solver on
    // the walled silo: ADI from the floor's cell averages at 256^2 cells, dz = dx / 2, whose
    // error at z = 10 d is about 1e-4 (second order from 128^2: 4e-4), so 3e-4 bounds it.
    let silo = disc_silo(DISC_SCENE);
    let adi = set_up(
        CkmConfig {
            cells_x: Some(256),
            cells_y: Some(256),
            dz: Some(20.0 / 512.0),
            ..config(
                BLaw::Constant(1.3),
                CkmMethod::Fd(FdMethod::Adi),
                CkmSource::Orifice,
            )
        },
        &silo,
        vec![10.0],
    );
    let e = relative_l2(
        &field_on_cells(&adi, (20.0, 20.0), (256, 256), 10.0),
        &disc_exact(DISC_SCENE, (256, 256), 13.0),
    );
    eprintln!("ADI 256^2 against the disc quadrature at z = 10 d: {e:.3e}");
    assert!(e < 3e-4, "{e}");
}

#[test]
fn the_compact_scheme_above_a_disc_converges_at_fourth_order() {
    // `method = "compact"` on the disc silo: exact (quadrature) data up to where the disc's
    // edge has spread over its radius, compact above, dz = 2 dx. Halving dx and dz divides a
    // fourth-order error by 16: the observed order on the two finest pairs within 0.4 of 4
    // (started from the floor's cell averages instead, it is below 2).
    let silo = disc_silo(DISC_SCENE);
    let errors: Vec<f64> = [32, 64, 128, 256]
        .iter()
        .map(|&n| {
            let m = set_up(
                CkmConfig {
                    cells_x: Some(n),
                    cells_y: Some(n),
                    ..config(BLaw::Constant(1.3), CkmMethod::Compact, CkmSource::Orifice)
                },
                &silo,
                vec![10.0],
            );
            relative_l2(
                &field_on_cells(&m, (20.0, 20.0), (n, n), 10.0),
                &disc_exact(DISC_SCENE, (n, n), 13.0),
            )
        })
        .collect();
    eprintln!("compact above the disc, z = 10 d, 32 to 256 cells: {errors:?}");
    for pair in errors.windows(2).skip(1) {
        let order = (pair[0] / pair[1]).log2();
        assert!(
            (order - 4.0).abs() < 0.4,
            "order {order:.3} from {errors:?}"
        );
    }
}

#[test]
fn auto_above_a_disc_reports_an_honest_error_estimate() {
    // auto's Richardson estimate of its own error (fourth order: |u_2h - u_h| / 15) against
    // the true error, measured at its grid's cell centres against the exact disc solution,
    // at every requested height (the worst of them, as auto reports it): the scene's centred
    // disc with constant b, and an off-centre disc in an oblong silo with b growing with
    // height. Deterministic: the estimate within a factor 2 of the truth, the truth within
    // the tolerance.
    let cases = [
        (DISC_SCENE, BLaw::Constant(1.3)),
        (
            (24.0, 16.0, 9.0, 6.5, 3.0),
            BLaw::Linear {
                at_floor: 1.0,
                slope: 0.03,
            },
        ),
    ];
    let heights = vec![5.0, 10.0, 20.0];
    for (case, b) in cases {
        for tolerance in [1e-2, 1e-3, 1e-4, 1e-5, 1e-6] {
            let m = set_up(
                CkmConfig {
                    tolerance,
                    ..config(b.clone(), CkmMethod::Auto, CkmSource::Orifice)
                },
                &disc_silo(case),
                heights.clone(),
            );
            let text = m.describe();
            // The cheapest first: ADI on 16^2 and 32^2 cells where that meets the tolerance.
            assert!(
                text.starts_with("auto: compact-4") || text.starts_with("auto: adi"),
                "{text}"
            );
            let estimate: f64 = text.rsplit(' ').next().unwrap().parse().unwrap();
            let cells = described_cells(&m);
            let truth = heights
                .iter()
                .map(|&z| {
                    relative_l2(
                        &field_on_cells(&m, (case.0, case.1), cells, z),
                        &disc_exact(case, cells, b.tau(z)),
                    )
                })
                .fold(0.0, f64::max);
            eprintln!("{case:?}, tolerance {tolerance:e}: {text}; true error {truth:.3e}");
            assert!(truth < tolerance, "{truth} over the tolerance: {text}");
            let ratio = estimate / truth;
            assert!(
                (0.5..2.0).contains(&ratio),
                "estimate {estimate:.3e} against the true {truth:.3e}: {text}"
            );
        }
    }
}
