//! The void model against exact results: the steady mean flow is the kinematic model with the
//! lattice's b, and particles diffuse as much as voids (the model's known failure); plus the
//! model's invariants.

use proptest::prelude::*;
use siloflow::models::ckm::exact::Source1d;
use siloflow::models::void::lattice::{Lattice, LatticeKind};
use siloflow::models::void::{EMPTY, Regime, VoidState};
use siloflow::rng;
use siloflow::{Orifice, Silo};

/// Flux-normalised histograms (1 d bins, by landing site) of drops into rows `rows`, per batch;
/// returns per row and bin the batch mean and its standard error.
fn steady_profiles(
    state: &mut VoidState,
    kappa: u64,
    rows: &[usize],
    voids_per_batch: u64,
    batches: usize,
    seed: u64,
) -> Vec<Vec<(f64, f64)>> {
    let width = state
        .lattice
        .positions
        .iter()
        .map(|p| p[0])
        .fold(0.0, f64::max)
        .ceil() as usize
        + 1;
    let mut rng = rng::stream(seed, 0, 0);
    for _ in 0..2_000 * kappa {
        state.step(&mut rng, kappa, |_, _, _| {});
    }
    let layer_start = state.lattice.layer_start.clone();
    let positions = state.lattice.positions.clone();
    let mut per_batch = vec![vec![vec![0.0; width]; rows.len()]; batches];
    for hist in per_batch.iter_mut() {
        for _ in 0..voids_per_batch * kappa {
            state.step(&mut rng, kappa, |_, _, to| {
                for (k, &r) in rows.iter().enumerate() {
                    if (layer_start[r]..layer_start[r + 1]).contains(&to) {
                        hist[k][positions[to as usize][0] as usize] += 1.0;
                    }
                }
            });
        }
        for h in hist.iter_mut() {
            let total: f64 = h.iter().sum();
            h.iter_mut().for_each(|v| *v /= total);
        }
    }
    (0..rows.len())
        .map(|k| {
            (0..width)
                .map(|i| {
                    let xs: Vec<f64> = per_batch.iter().map(|b| b[k][i]).collect();
                    let mean = xs.iter().sum::<f64>() / batches as f64;
                    let var =
                        xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (batches - 1) as f64;
                    (mean, (var / batches as f64).sqrt())
                })
                .collect()
        })
        .collect()
}

#[test]
fn steady_2d_profile_is_the_ckm_with_the_lattice_b() {
    // Dilute voids (kappa = 20: a void enters every 20 steps) so that voids rarely meet: the
    // CKM limit is the single-void walk. At kappa = 1 the exclusion rule visibly widens the
    // profile near the orifice (chi2/dof ~ 700 at row 10 with 2e6 voids).
    let silo = Silo::new(
        60.0,
        None,
        45.0,
        Orifice::Slot {
            center_x: 30.0,
            half_width: 3.0,
        },
    )
    .unwrap();
    let lattice = Lattice::build(LatticeKind::Triangular, &silo, "model[0]").unwrap();
    let sources: Vec<f64> = lattice
        .orifice_sites
        .iter()
        .map(|&o| lattice.positions[o as usize][0])
        .collect();
    let mut state = VoidState::full(lattice, Regime::Steady);
    let rows = [10usize, 20, 30, 40];
    let profiles = steady_profiles(&mut state, 20, &rows, 10_000, 20, 11);
    let kind = LatticeKind::Triangular;
    for (k, &r) in rows.iter().enumerate() {
        // The exact CKM for the lattice's source: a point source at each orifice site (a void
        // enters at a site), tau = b_lattice * height above the bottom row.
        let tau = kind.b_geometric() * r as f64 * kind.layer_spacing();
        let (mut chi2, mut dof) = (0.0, 0usize);
        for (i, &(mean, se)) in profiles[k].iter().enumerate() {
            let x = i as f64 + 0.5 * ((r + 1) % 2) as f64;
            let ckm = sources
                .iter()
                .map(|&at| Source1d::Point { at }.eval(x, tau, 60.0).0)
                .sum::<f64>()
                / sources.len() as f64;
            if ckm > 1e-3 {
                chi2 += ((mean - ckm) / se).powi(2);
                dof += 1;
            }
        }
        // chi2 over <= 22 bins with 20 batch-mean errors each: a false failure above 4 dof-
        // normalised is rarer than 1e-6 for a true match (chi2_22 exceeds 88 with p ~ 1e-9;
        // the t-tails of 19-dof error estimates widen that by about 30 %, still < 1e-6).
        // Measured with this seed: 2.7, 2.5, 1.4, 1.1 at rows 10..40; with 10x the voids row 10
        // reaches 27: the binomial walk's O(1/r) shape correction, which this run size does
        // not resolve and the lattice check reports.
        let reduced = chi2 / dof as f64;
        assert!(
            reduced < 4.0,
            "row {r}: chi2/dof = {reduced:.2} over {dof} bins"
        );
    }
}

#[test]
fn particles_diffuse_as_much_as_voids() {
    // A floor-wide orifice gives uniform plug flow, so lateral spread is diffusion alone.
    let silo = Silo::new(
        40.0,
        None,
        120.0,
        Orifice::Slot {
            center_x: 20.0,
            half_width: 20.0,
        },
    )
    .unwrap();
    let lattice = Lattice::build(LatticeKind::Triangular, &silo, "model[0]").unwrap();
    let start = lattice.positions.clone();
    let mut state = VoidState::full(lattice, Regime::Draining);
    let mut rng = rng::stream(5, 0, 0);
    for _ in 0..1_200 {
        state.step(&mut rng, 1, |_, _, _| {});
    }
    let (mut sum_dx2, mut sum_drop, mut count) = (0.0, 0.0, 0);
    for (p, &site) in state.particle_sites().iter().enumerate() {
        let from = start[p];
        if site == EMPTY || !(12.0..28.0).contains(&from[0]) || from[2] < 40.0 {
            continue;
        }
        let to = state.lattice.positions[site as usize];
        sum_dx2 += (to[0] - from[0]).powi(2);
        sum_drop += from[2] - to[2];
        count += 1;
    }
    let b_p = sum_dx2 / (2.0 * sum_drop);
    let ratio = b_p / LatticeKind::Triangular.b_geometric();
    // About 1500 particles, each dropping ~30 rows: the ratio's standard error is a few per
    // cent, so the 0.7..1.3 band is well over 5 sigma wide (false failure << 1e-6).
    assert!(count > 500, "{count}");
    eprintln!(
        "b_p / b = {ratio:.4} from {count} particles, mean drop {:.1} d",
        sum_drop / count as f64
    );
    assert!(
        (0.7..1.3).contains(&ratio),
        "b_p / b = {ratio:.3} from {count} particles"
    );
}

#[test]
fn invariants_hold_while_draining() {
    let silo = Silo::new(
        20.0,
        Some(6.0),
        15.0,
        Orifice::Disc {
            center_x: 10.0,
            center_y: 3.0,
            radius: 1.6,
        },
    )
    .unwrap();
    for kind in [
        LatticeKind::Fcc111,
        LatticeKind::Fcc001,
        LatticeKind::Bcc001,
    ] {
        let lattice = Lattice::build(kind, &silo, "model[0]").unwrap();
        let sites = lattice.len();
        let orifice: std::collections::HashSet<u32> =
            lattice.orifice_sites.iter().copied().collect();
        let mut state = VoidState::full(lattice, Regime::Draining);
        let mut rng = rng::stream(9, 0, 0);
        let mut steps = 0;
        loop {
            let before: Vec<u32> = state.particle_sites();
            let active = state.step(&mut rng, 1, |_, _, _| {});
            steps += 1;
            // Particles leave only from orifice sites.
            for (p, (&a, &b)) in before.iter().zip(&state.particle_sites()).enumerate() {
                if a != EMPTY && b == EMPTY {
                    assert!(
                        orifice.contains(&a),
                        "{} particle {p} left from site {a}",
                        kind.name()
                    );
                }
            }
            let occupied = state.particles_in_packing();
            assert_eq!(occupied + state.drained as usize, sites, "{}", kind.name());
            let empty = (0..state.lattice.len() as u32)
                .filter(|&s| state.occupant(s) == EMPTY)
                .count();
            assert_eq!(occupied + empty, sites);
            if !active || steps > 100_000 {
                break;
            }
        }
        assert!(steps < 100_000, "{} never stopped", kind.name());
    }
}

#[test]
fn same_seed_same_result_bit_for_bit() {
    let silo = Silo::new(
        30.0,
        None,
        30.0,
        Orifice::Slot {
            center_x: 15.0,
            half_width: 2.0,
        },
    )
    .unwrap();
    let run = || {
        let mut state = VoidState::full(
            Lattice::build(LatticeKind::Triangular, &silo, "m").unwrap(),
            Regime::Steady,
        );
        let mut rng = rng::stream(3, 0, 0);
        for _ in 0..5_000 {
            state.step(&mut rng, 1, |_, _, _| {});
        }
        state.particle_sites()
    };
    assert_eq!(run(), run());
}

#[test]
fn an_orifice_between_sites_is_refused() {
    let silo = Silo::new(
        10.0,
        None,
        10.0,
        Orifice::Slot {
            center_x: 5.0,
            half_width: 0.2,
        },
    )
    .unwrap();
    let err = Lattice::build(LatticeKind::Triangular, &silo, "model[0]").unwrap_err();
    assert_eq!(err.field, "silo.orifice");
    assert!(
        err.problem
            .starts_with("no site of the triangular lattice's bottom layer lies over the orifice"),
        "{}",
        err.problem
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn any_valid_silo_runs_without_panic(width in 2.0f64..30.0, height in 1.0f64..20.0, frac in 0.1f64..1.0, lattice in 0usize..4, regime in 0usize..2) {
        let kind = LatticeKind::ALL[lattice];
        let orifice = Orifice::Slot { center_x: width / 2.0, half_width: frac * width / 2.0 };
        let silo = Silo::new(width, kind.is_3d().then_some(4.0), height, orifice).unwrap();
        match Lattice::build(kind, &silo, "model[0]") {
            Ok(lattice) => {
                let sites = lattice.len();
                let regime = if regime == 0 { Regime::Steady } else { Regime::Draining };
                let mut state = VoidState::full(lattice, regime);
                let mut rng = rng::stream(1, 0, 0);
                for _ in 0..300 {
                    state.step(&mut rng, 1, |_, _, _| {});
                }
                let in_transit = if regime == Regime::Steady { state.waiting_count() } else { state.drained as usize };
                prop_assert_eq!(state.particles_in_packing() + in_transit, sites);
            }
            Err(e) => prop_assert_eq!(e.field, "silo.orifice"),
        }
    }
}

#[test]
fn lattice_check_passes() {
    // b from 1e5 walks per lattice: the 95 % CI is ~0.7 % wide, so a true b fails the 2 %
    // criterion only beyond ~5 standard errors (p < 1e-6); seeds are fixed besides.
    let report = siloflow::check::lattices::run();
    assert!(report.passed, "{}", report.text);
    assert!(
        report
            .text
            .lines()
            .last()
            .unwrap()
            .starts_with("PASS lattices")
    );
}

#[test]
fn probes_see_positions_and_origins_through_the_view() {
    use siloflow::model::{Model, Request};
    use siloflow::models::void::{VoidConfig, VoidModel};
    let silo = Silo::new(
        40.0,
        None,
        120.0,
        Orifice::Slot {
            center_x: 20.0,
            half_width: 20.0,
        },
    )
    .unwrap();
    let config = VoidConfig {
        name: "void".into(),
        field_path: "model[0]".into(),
        lattice: LatticeKind::Triangular,
        regime: Regime::Steady,
        kappa: 1,
        spacing: 1.0,
    };
    let mut model = VoidModel::new(config);
    let mut rng = rng::stream(5, 0, 0);
    model.setup(&silo, &Request::default(), &mut rng).unwrap();
    for _ in 0..1_200 {
        model.step(&mut rng).unwrap();
    }
    let view = model.view();
    assert!(
        view.moves.is_empty(),
        "nothing recorded when velocity is not asked for"
    );
    let particles = view.particles.unwrap();
    // Lateral displacement against distance dropped, from the view alone, for particles that
    // were never put back: the same b_p = b as the direct measurement above.
    let (mut dx2, mut drop, mut n) = (0.0, 0.0, 0);
    for id in 0..particles.count() {
        let (Some(now), start) = (particles.position(id), particles.origin(id)) else {
            continue;
        };
        if particles.returns(id) > 0 || !(12.0..28.0).contains(&start.x) || start.z < 40.0 {
            continue;
        }
        dx2 += (now.x - start.x).powi(2);
        drop += start.z - now.z;
        n += 1;
    }
    let ratio = dx2 / (2.0 * drop) / LatticeKind::Triangular.b_geometric();
    assert!(
        n > 500 && (0.7..1.3).contains(&ratio),
        "b_p / b = {ratio} from {n}"
    );
    // Steady: every particle is in the packing or waiting to return.
    let inside = (0..particles.count())
        .filter(|&id| particles.position(id).is_some())
        .count();
    assert_eq!(
        inside + model.state().unwrap().waiting_count(),
        particles.count()
    );
}

/// Voids that left this turn from below the top layer, for a steady-state lattice (full but
/// for its voids, so the free surface is the top layer): every exit is counted by the change
/// in the void count, and the legitimate ones are exactly the voids that started their turn
/// in the top layer (no up-neighbour, so they always leave; a void hopping in waits a step).
fn inside_exits_of_one_turn(state: &mut VoidState, rng: &mut rng::SimRng) -> usize {
    let top = state.lattice.layer_start.len() - 2;
    let before = state.void_count();
    let at_top = state
        .voids()
        .filter(|&s| state.lattice.layer_of(s) == top)
        .count();
    state.move_voids(rng, |_, _, _| {});
    before - state.void_count() - at_top
}

/// A 2D triangular silo of 10 lattice rows (the top row is odd, x = 1, 2, ..., 9) and the
/// wall site at x = 1/2 of row `row` (even rows), which has a single up-neighbour.
fn wall_case(row: usize) -> (Lattice, u32, u32) {
    let silo = Silo::new(
        10.0,
        None,
        9.5,
        Orifice::Slot {
            center_x: 5.0,
            half_width: 1.0,
        },
    )
    .unwrap();
    let lattice = Lattice::build(LatticeKind::Triangular, &silo, "model[0]").unwrap();
    assert_eq!(lattice.layer_start.len() - 1, 10);
    let wall = lattice.layer_start[row];
    assert_eq!(lattice.positions[wall as usize][0], 0.5);
    let ups = lattice.up(wall);
    assert_eq!(
        ups.len(),
        1,
        "a wall site of an even row has one up-neighbour"
    );
    let above = ups[0];
    (lattice, wall, above)
}

#[test]
fn a_void_behind_a_void_at_a_wall_waits_and_surface_voids_still_leave() {
    // Issue 17: a void whose only up-neighbour holds a void that has not moved yet this step
    // used to take that for the free surface and leave, deep inside the packing (here
    // z = 4 d): in about half the orders, since the two voids' order is a fair coin.
    let (lattice, wall, above) = wall_case(4);
    assert!((lattice.positions[wall as usize][2] - 3.96).abs() < 0.01);
    let orders = 200;
    let (mut lost, mut waited, mut wrong) = (0, 0, Vec::new());
    for seed in 0..orders {
        let mut state = VoidState::full(lattice.clone(), Regime::Steady);
        assert!(state.open(above) && state.open(wall));
        let mut rng = rng::stream(seed, 0, 0);
        let inside = inside_exits_of_one_turn(&mut state, &mut rng);
        lost += inside;
        waited += state.waits;
        // Either order keeps both voids: the upper one hops, the lower one follows it into the
        // site it freed (upper first) or waits at the wall (lower first).
        let kept = state.void_count() == 2
            && (state.voids().any(|v| v == above || v == wall))
            && state.particles_in_packing() + 2 == lattice.len();
        if !kept {
            wrong.push(seed);
        }
    }
    eprintln!(
        "wall case: {lost} of {orders} orders lost the void inside the packing, {waited} waited"
    );
    assert_eq!(lost, 0, "of {orders} orders");
    assert!(wrong.is_empty(), "voids not kept with seeds {wrong:?}");
    // The blocked branch was taken (each order is a fair coin: none in 200 has p = 2^-200).
    assert!(waited > 0);

    // The real free surface. Steady: a void in the top layer leaves at once and a drained
    // particle takes its site.
    let (lattice, wall, above) = wall_case(8);
    assert_eq!(lattice.layer_of(above), 9, "the top layer");
    let mut state = VoidState::full(lattice.clone(), Regime::Steady);
    assert!(state.open(above));
    state.move_voids(&mut rng::stream(0, 0, 0), |_, _, _| {});
    assert!(state.void_count() == 0 && state.waiting_count() == 0);
    assert_eq!(state.particles_in_packing(), lattice.len());
    // Draining, a void under a top-layer void: in every order both have left after two turns
    // (the lower one at once if the upper left first, its up-neighbour then being empty space;
    // else it waits one turn), and the packing has lost exactly their two particles.
    for seed in 0..orders {
        let mut state = VoidState::full(lattice.clone(), Regime::Draining);
        assert!(state.open(above) && state.open(wall));
        let mut rng = rng::stream(seed, 0, 0);
        state.move_voids(&mut rng, |_, _, _| {});
        state.move_voids(&mut rng, |_, _, _| {});
        assert!(state.void_count() == 0, "seed {seed}");
        assert!(!state.is_void(wall) && !state.is_void(above));
        assert_eq!(state.particles_in_packing() + 2, lattice.len());
    }
}

#[test]
fn in_dense_steady_flow_voids_leave_from_the_top_layer_only() {
    // One void per step (kappa = 1, the presets' rate), steady: the packing is full but for
    // its voids, so a void may leave only from the top layer. Queues of voids behind voids
    // form all the time at this rate; the old rule let their tails leave from inside.
    // Narrow silos, so that voids often reach the walls where a site has one up-neighbour.
    let cases = [
        (
            LatticeKind::Triangular,
            Silo::new(
                4.0,
                None,
                20.0,
                Orifice::Slot {
                    center_x: 2.0,
                    half_width: 2.0,
                },
            )
            .unwrap(),
        ),
        (
            LatticeKind::Fcc111,
            Silo::new(
                3.0,
                Some(3.0),
                10.0,
                Orifice::Disc {
                    center_x: 1.5,
                    center_y: 1.5,
                    radius: 1.5,
                },
            )
            .unwrap(),
        ),
    ];
    for (kind, silo) in cases {
        let lattice = Lattice::build(kind, &silo, "model[0]").unwrap();
        let mut state = VoidState::full(lattice, Regime::Steady);
        let mut rng = rng::stream(17, 0, 0);
        let mut inside = 0;
        for _ in 0..20_000 {
            state.insert(&mut rng);
            inside += inside_exits_of_one_turn(&mut state, &mut rng);
        }
        eprintln!(
            "{}: {inside} voids left from inside the packing, {} waits, {} moves",
            kind.name(),
            state.waits,
            state.void_moves
        );
        assert_eq!(inside, 0, "{}", kind.name());
        assert!(state.waits > 0, "{}: no void was ever blocked", kind.name());
        assert_eq!(state.waiting_count(), state.void_count());
    }
}

#[test]
fn at_one_void_per_step_the_flow_spreads_with_the_dense_b_of_check_lattices() {
    // The presets run one void per step (kappa = 1), where the dilute test above does not
    // hold: voids queue behind voids and compete for particles, and the flow spreads faster
    // than a lone void's walk (the CKM with the lattice's b misses the kappa = 1 profiles by
    // chi2/dof ~ 900 over rows 10..40 of that test's silo). What holds: the flux profile's
    // variance grows linearly with height, at the dense b that `check lattices` reports (about
    // 1.19 b_lattice in 2D in its silo; it depends on the void density, so on the geometry,
    // and this test uses the check's). The profile is not the CKM with that b from the orifice
    // sites either (it starts from a narrower virtual source: chi2/dof 170-3,000), so the
    // claim tested is the slope: the model is the CKM with b_dense far enough up.
    use siloflow::check::lattices::{DENSE_SEED, PROFILE_VOIDS, b_from_profiles_at, profile_silo};
    let kind = LatticeKind::Triangular;
    assert_eq!(
        LatticeKind::ALL[0],
        kind,
        "the check's seed for this lattice"
    );
    let lattice = Lattice::build(kind, &profile_silo(kind), "check").unwrap();
    let layers = 8..=28usize;
    let (layer_start, positions) = (lattice.layer_start.clone(), lattice.positions.clone());
    let mut state = VoidState::full(lattice, Regime::Steady);
    let mut rng = rng::stream(23, 0, 0);
    for _ in 0..2_000 {
        state.step(&mut rng, 1, |_, _, _| {});
    }
    let (batches, voids_per_batch) = (40usize, 20_000u64);
    let mut b = Vec::with_capacity(batches);
    for _ in 0..batches {
        // Per layer: drops landing in it, sum x, sum x^2 (the landing-site distribution).
        let mut acc = vec![[0.0f64; 3]; layer_start.len() - 1];
        for _ in 0..voids_per_batch {
            state.step(&mut rng, 1, |_, _, to| {
                let k = layer_start.partition_point(|&s| s <= to) - 1;
                let x = positions[to as usize][0];
                acc[k][0] += 1.0;
                acc[k][1] += x;
                acc[k][2] += x * x;
            });
        }
        let points: Vec<(f64, f64)> = layers
            .clone()
            .map(|k| {
                let a = acc[k];
                let var = a[2] / a[0] - (a[1] / a[0]).powi(2);
                (k as f64 * kind.layer_spacing(), var)
            })
            .collect();
        let n = points.len() as f64;
        let mz = points.iter().map(|p| p.0).sum::<f64>() / n;
        let mv = points.iter().map(|p| p.1).sum::<f64>() / n;
        let slope = points.iter().map(|p| (p.0 - mz) * (p.1 - mv)).sum::<f64>()
            / points.iter().map(|p| (p.0 - mz).powi(2)).sum::<f64>();
        b.push(slope / 2.0);
    }
    let n = batches as f64;
    let mean = b.iter().sum::<f64>() / n;
    let sd = (b.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let se = sd / n.sqrt();
    let dense = b_from_profiles_at(kind, PROFILE_VOIDS, DENSE_SEED, 1);
    // The check's single run of PROFILE_VOIDS voids has the batch spread scaled by
    // sqrt(voids_per_batch / PROFILE_VOIDS) (an estimator's variance falls as 1/voids).
    let se_check = sd * (voids_per_batch as f64 / PROFILE_VOIDS as f64).sqrt();
    // Two-sided Student t at 1e-6 with 39 degrees of freedom (40 batch estimates; their
    // spread sets both errors): 5.79. A true agreement fails either bound less than once in
    // a million; the seeds are fixed besides.
    let t = 5.79;
    let geometric = kind.b_geometric();
    eprintln!(
        "kappa = 1: b = {mean:.5} +- {se:.5} d from {batches} batches ({:.3} b_lattice); check lattices' dense fit {dense:.5} +- {se_check:.5} d",
        mean / geometric
    );
    assert!(
        (mean - dense).abs() < t * (se * se + se_check * se_check).sqrt(),
        "b = {mean:.5} +- {se:.5} against the check's {dense:.5} +- {se_check:.5}"
    );
    // The dense-void excess is real: dilute voids give 1.00 b_lattice (the check's dilute fit
    // and the test above), and 1.10 lies halfway to the dense value, far outside the noise.
    assert!(
        mean - 1.10 * geometric > t * se,
        "b / b_lattice = {:.3} +- {:.3}",
        mean / geometric,
        se / geometric
    );
}

/// The void model through a scene at lattice spacing `s` (d): a silo 61 s wide and 45 s high
/// with a one-site slot at 30.5 s, dilute voids (kappa = 60 > the 51 layers, so one void is
/// in flight at a time and its hops are the step's only moves). Returns each void's lateral
/// displacement (d) after `hops` hops, over `voids` voids.
fn void_displacements(s: f64, hops: usize, voids: usize) -> Vec<f64> {
    use siloflow::Scene;
    use siloflow::model::{Needs, Request};
    let text = format!(
        "version = 1\nseed = 9\n[silo]\nwidth = {w}\nheight = {h}\n\
         orifice = {{ type = \"slot\", width = {o}, center = {c} }}\n\
         [[model]]\ntype = \"void\"\nlattice = \"triangular\"\nkappa = 60\nspacing = {s}\n\
         [run]\ndrained = 1.0\n",
        w = 61.0 * s,
        h = 45.0 * s,
        o = 0.8 * s,
        c = 30.5 * s,
    );
    let scene = Scene::parse(&text, "spacing.toml", "spacing").unwrap();
    let mut model = scene.models[0].build();
    let mut rng = rng::stream(17, 0, 0);
    let request = Request {
        needs: Needs::VELOCITY,
        ..Request::default()
    };
    model.setup(&scene.silo, &request, &mut rng).unwrap();
    let mut out = Vec::with_capacity(voids);
    for _ in 0..voids {
        // A void enters on this step; it hops into the particle's site above, so the n-th
        // move's `from` is the void's site after n hops, and the first move's `to` its start.
        let mut start = None;
        for step in 0..60 {
            model.step(&mut rng).unwrap();
            let moves = model.view().moves;
            assert!(moves.len() <= 1, "one void in flight at a time");
            if let Some(m) = moves.first() {
                let x0 = *start.get_or_insert(m.to.x);
                if step + 1 == hops {
                    out.push(m.from.x - x0);
                }
            }
        }
    }
    out
}

#[test]
fn the_void_walks_b_scales_with_the_lattice_spacing() {
    // A void hops +-s/2 per layer of height s sqrt(3)/2, so after n hops (walls ~30 s away,
    // over 9 standard deviations of the 40-hop spread: never touched) Var(dx) = n s^2 / 4 and
    // b = Var(dx) / (2 n dz) = s / (4 sqrt 3) = 0.1443 s. The sample variance of N = 20,000
    // voids has relative standard error at most sqrt(2 / (N - 1)) = 1.0 % (the binomial's
    // kurtosis is below the Gaussian's), so a band of 5.5 of them (5.5 %) fails a true match
    // with probability below 4e-8 per spacing. Measured with this seed: printed below.
    let (hops, voids) = (40usize, 20_000usize);
    let rel_se = (2.0 / (voids as f64 - 1.0)).sqrt();
    let unit = void_displacements(1.0, hops, voids);
    for s in [0.5, 1.0, 2.5] {
        let dx = void_displacements(s, hops, voids);
        assert_eq!(dx.len(), voids);
        // The same seed draws the same walks on the scaled lattice: every displacement is s
        // times the unit lattice's (the rule is scale-free; only lengths change).
        for (a, u) in dx.iter().zip(&unit) {
            assert!(
                (a - s * u).abs() <= 1e-9 * s * 61.0,
                "{a} against {s} x {u}"
            );
        }
        let mean = dx.iter().sum::<f64>() / voids as f64;
        let var = dx.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (voids as f64 - 1.0);
        let dz = hops as f64 * s * LatticeKind::Triangular.layer_spacing();
        let b = var / (2.0 * dz);
        let expected = s * LatticeKind::Triangular.b_geometric();
        let rel = b / expected - 1.0;
        eprintln!(
            "spacing {s} d: b = {b:.5} d, theory {expected:.5} d, {:.2} se",
            rel / rel_se
        );
        assert!(
            rel.abs() < 5.5 * rel_se,
            "spacing {s}: b = {b:.5} d against s b_lattice = {expected:.5} d ({:.2} standard errors)",
            rel / rel_se
        );
    }
}

#[test]
fn a_bad_lattice_spacing_is_refused_in_one_line() {
    use siloflow::Scene;
    for (spacing, needle) in [
        ("0.0", "positive"),
        ("-1.0", "positive"),
        ("nan", "positive"),
        ("inf", "positive"),
        ("4.0", "quarter of the silo's width"),
    ] {
        let text = format!(
            "version = 1\nseed = 1\n[silo]\nwidth = 12.0\nheight = 20.0\n\
             orifice = {{ type = \"slot\", width = 3.0, center = 6.0 }}\n\
             [[model]]\ntype = \"void\"\nlattice = \"triangular\"\nspacing = {spacing}\n\
             [run]\ndrained = 1.0\n"
        );
        let error = Scene::parse(&text, "bad.toml", "bad")
            .err()
            .unwrap()
            .to_string();
        assert!(
            error.contains("model[0].spacing") && error.contains(needle) && !error.contains('\n'),
            "spacing {spacing}: {error}"
        );
    }
}

/// The void model's rules as written in the module docs, on the lattice's own (layer-major)
/// numbering with plain per-site arrays: the reference the working layout must follow draw
/// for draw. Returns every particle's site after `steps` steps and the counters.
fn reference_run(
    lattice: &Lattice,
    regime: Regime,
    kappa: u64,
    steps: u64,
    seed: u64,
) -> (Vec<u32>, [u64; 3]) {
    use rand::RngExt;
    let n = lattice.len();
    let mut occupant: Vec<u32> = (0..n as u32).collect();
    let mut site_of: Vec<u32> = (0..n as u32).collect();
    let mut is_void = vec![false; n];
    let mut voids: Vec<u32> = Vec::new();
    let mut waiting = std::collections::VecDeque::new();
    let (mut drained, mut moves, mut waits) = (0u64, 0u64, 0u64);
    let mut rng = rng::stream(seed, 0, 0);
    for step in 0..steps {
        if step % kappa == 0 {
            let open: Vec<(u32, f64)> = lattice
                .orifice_sites
                .iter()
                .copied()
                .zip(lattice.orifice_weights.iter().copied())
                .filter(|&(s, _)| occupant[s as usize] != EMPTY)
                .collect();
            if !open.is_empty() {
                // In proportion to the sites' shares of the opening; uniform (one bounded
                // draw) when every share is a whole cell.
                let site = if open.iter().all(|o| o.1 == 1.0) {
                    open[rng.random_range(0..open.len())].0
                } else {
                    let total: f64 = open.iter().map(|o| o.1).sum();
                    let u = rng.random::<f64>() * total;
                    let mut cumulative = 0.0;
                    open.iter()
                        .find(|o| {
                            cumulative += o.1;
                            u < cumulative
                        })
                        .unwrap_or(open.last().unwrap())
                        .0
                };
                let p = occupant[site as usize];
                occupant[site as usize] = EMPTY;
                site_of[p as usize] = EMPTY;
                if regime == Regime::Steady {
                    waiting.push_back(p);
                }
                drained += 1;
                voids.push(site);
                is_void[site as usize] = true;
            }
        }
        for i in (1..voids.len()).rev() {
            let j = rng.random_range(0..=i);
            voids.swap(i, j);
        }
        let mut k = 0;
        while k < voids.len() {
            let site = voids[k];
            let ups = lattice.up(site);
            let choice: Vec<u32> = ups
                .iter()
                .copied()
                .filter(|&q| occupant[q as usize] != EMPTY)
                .collect();
            if choice.is_empty() {
                if !ups.is_empty() && ups.iter().all(|&q| is_void[q as usize]) {
                    waits += 1;
                    k += 1;
                    continue;
                }
                moves += 1;
                is_void[site as usize] = false;
                if let Some(p) = waiting.pop_front() {
                    occupant[site as usize] = p;
                    site_of[p as usize] = site;
                }
                voids.swap_remove(k);
                continue;
            }
            let above = if choice.len() == 1 {
                choice[0]
            } else {
                choice[rng.random_range(0..choice.len())]
            };
            let p = occupant[above as usize];
            occupant[site as usize] = p;
            site_of[p as usize] = site;
            occupant[above as usize] = EMPTY;
            is_void[site as usize] = false;
            is_void[above as usize] = true;
            moves += 1;
            voids[k] = above;
            k += 1;
        }
    }
    (site_of, [drained, moves, waits])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    /// The tiled working layout (src/models/void/tiled.rs) changes where the state lives in
    /// memory, not what it does: every particle's site, and the counters, equal the plain
    /// reference's after hundreds of steps, on every lattice, in both regimes, dense and
    /// dilute, in silos wide enough for several tiles and with spacings other than 1.
    #[test]
    fn the_working_layout_follows_the_reference_rules_draw_for_draw(
        width in 3.0f64..70.0, height in 2.0f64..25.0, frac in 0.05f64..1.0,
        lattice in 0usize..4, regime in 0usize..2, kappa in 1u64..4, seed in 0u64..1000,
        spacing in prop::sample::select(vec![1.0, 0.7, 1.9]),
    ) {
        let kind = LatticeKind::ALL[lattice];
        let orifice = Orifice::Slot { center_x: width / 2.0, half_width: frac * width / 2.0 };
        let silo = Silo::new(width, kind.is_3d().then_some(19.0), height, orifice).unwrap();
        let regime = if regime == 0 { Regime::Steady } else { Regime::Draining };
        if let Ok(lattice) = Lattice::build_spaced(kind, &silo, spacing, "model[0]") {
            let steps = 400;
            let (sites, counters) = reference_run(&lattice, regime, kappa, steps, seed);
            // Beside it, a state that keeps only the occupancy (no particle sites, as a run
            // whose probes read no positions) for the first 300 steps, then tracks again: the
            // same drops step by step, and the same sites when read (rebuilt) and after.
            let mut untracked = VoidState::full(lattice.clone(), regime);
            untracked.set_tracking(false);
            let mut rng_untracked = rng::stream(seed, 0, 0);
            let mut state = VoidState::full(lattice, regime);
            let mut rng = rng::stream(seed, 0, 0);
            let (mut drops, mut drops_untracked) = (Vec::new(), Vec::new());
            for step in 0..steps {
                drops.clear();
                drops_untracked.clear();
                state.step(&mut rng, kappa, |p, a, b| drops.push((p, a, b)));
                untracked.step(&mut rng_untracked, kappa, |p, a, b| drops_untracked.push((p, a, b)));
                prop_assert_eq!(&drops, &drops_untracked);
                if step % 100 == 7 {
                    prop_assert_eq!(state.particle_sites(), untracked.particle_sites());
                }
                if step == 300 {
                    untracked.set_tracking(true);
                }
            }
            prop_assert_eq!(counters, [state.drained, state.void_moves, state.waits]);
            prop_assert_eq!(&sites, &state.particle_sites());
            prop_assert_eq!(&sites, &untracked.particle_sites());
        }
    }
}

#[test]
fn the_orifice_shares_sum_to_the_opening_at_any_spacing() {
    // A slot of 12 d on triangular lattices of spacings 1 to 2 d: the entry sites' shares
    // times the row's spacing are the opening's width, where the whole cells whose centres
    // it covers were 12 +- 2 cells (12.5 d at 1.25 d, 13 d at 1.3 d).
    let silo = Silo::new(
        60.0,
        None,
        60.0,
        Orifice::Slot {
            center_x: 30.0,
            half_width: 6.0,
        },
    )
    .unwrap();
    for k in 0..=40 {
        let spacing = 1.0 + 0.025 * k as f64;
        let lattice = Lattice::build_spaced(LatticeKind::Triangular, &silo, spacing, "m").unwrap();
        let total: f64 = lattice.orifice_weights.iter().sum();
        assert!(
            (total * spacing - 12.0).abs() < 1e-9,
            "spacing {spacing}: {} d",
            total * spacing
        );
        assert!(lattice.orifice_weights.iter().all(|&w| w > 0.0));
    }
    // A disc on fcc111: the shares, sampled, are the disc's area in cells within 1 %.
    let silo = Silo::new(
        12.0,
        Some(12.0),
        6.0,
        Orifice::Disc {
            center_x: 6.0,
            center_y: 6.0,
            radius: 2.3,
        },
    )
    .unwrap();
    let lattice = Lattice::build(LatticeKind::Fcc111, &silo, "m").unwrap();
    let bottom = &lattice.positions[..lattice.layer_start[1] as usize];
    let row: Vec<f64> = bottom
        .iter()
        .filter(|p| p[1] == bottom[0][1])
        .map(|p| p[0])
        .collect();
    let mut ys: Vec<f64> = bottom.iter().map(|p| p[1]).collect();
    ys.sort_by(f64::total_cmp);
    ys.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let cell = (row[1] - row[0]) * (ys[1] - ys[0]);
    let total: f64 = lattice.orifice_weights.iter().sum();
    let area = std::f64::consts::PI * 2.3 * 2.3;
    assert!(
        (total * cell / area - 1.0).abs() < 0.01,
        "{} of {area}",
        total * cell
    );
}

#[test]
fn entry_sites_are_drawn_in_proportion_to_their_shares() {
    // 10^6 draws among shares 1, 0.5, 0.25 (probabilities 4/7, 2/7, 1/7): each count within
    // 6 standard deviations (a false failure about 2e-9 a count, fixed seed).
    use siloflow::models::void::lattice::pick_entry;
    let weights = [1.0, 0.5, 0.25];
    let mut rng = rng::stream(5, 0, 0);
    let mut counts = [0u64; 3];
    let n = 1_000_000;
    for _ in 0..n {
        counts[pick_entry(&[0, 1, 2], &weights, &mut rng).unwrap()] += 1;
    }
    for (k, &c) in counts.iter().enumerate() {
        let p = weights[k] / 1.75;
        let sd = (n as f64 * p * (1.0 - p)).sqrt();
        assert!((c as f64 - n as f64 * p).abs() < 6.0 * sd, "{counts:?}");
    }
    // Whole cells only: the plain uniform draw.
    let mut a = rng::stream(9, 0, 0);
    let mut b = rng::stream(9, 0, 0);
    use rand::RngExt;
    for _ in 0..100 {
        assert_eq!(
            pick_entry(&[3, 4, 5], &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0], &mut a),
            Some([3, 4, 5][b.random_range(0..3)])
        );
    }
}

/// A lattice cut by inclined or curved walls: every site at least d/2 inside them, sites
/// reaching to within a spacing of them, no site below the top without an up-neighbour (a
/// void would stall there), and while the silo drains, particles leave only from the
/// orifice's sites and are all accounted for.
#[test]
fn lattices_cut_by_a_cone_and_a_wedge_keep_their_particles_and_their_voids_moving() {
    use siloflow::silo::ShapeKeys;
    let cone = Silo::shaped(
        None,
        None,
        14.0,
        Orifice::Disc {
            center_x: 6.0,
            center_y: 6.0,
            radius: 1.6,
        },
        &ShapeKeys {
            shape: Some("cone".into()),
            radius: Some(6.0),
            half_angle: Some(30.0),
            ..Default::default()
        },
    )
    .unwrap();
    let wedge = Silo::shaped(
        Some(24.0),
        None,
        20.0,
        Orifice::Slot {
            center_x: 12.0,
            half_width: 2.0,
        },
        &ShapeKeys {
            shape: Some("wedge".into()),
            half_angle: Some(20.0),
            ..Default::default()
        },
    )
    .unwrap();
    for (silo, kind) in [
        (&cone, LatticeKind::Fcc001),
        (&cone, LatticeKind::Bcc001),
        (&wedge, LatticeKind::Triangular),
    ] {
        let lattice = Lattice::build(kind, silo, "model[0]").unwrap();
        let top_layer = lattice.layer_of(lattice.len() as u32 - 1);
        let mut nearest = f64::INFINITY;
        for (s, p) in lattice.positions.iter().enumerate() {
            let wall = silo.nearest_wall(p[0], p[1], p[2]).distance;
            assert!(
                wall >= 0.5 - 1e-9,
                "{} site {s} at {p:?}: {wall} d from the wall",
                kind.name()
            );
            nearest = nearest.min(wall);
            if lattice.layer_of(s as u32) < top_layer {
                assert!(
                    !lattice.up(s as u32).is_empty(),
                    "{} site {s} at {p:?} is a dead end",
                    kind.name()
                );
            }
        }
        assert!(
            nearest < 1.0,
            "{}: no site near the walls ({nearest} d)",
            kind.name()
        );
        let sites = lattice.len();
        let orifice: std::collections::HashSet<u32> =
            lattice.orifice_sites.iter().copied().collect();
        let mut state = VoidState::full(lattice, Regime::Draining);
        let mut rng = rng::stream(4, 0, 0);
        for _ in 0..3_000 {
            let before = state.particle_sites();
            state.step(&mut rng, 1, |_, _, _| {});
            for (&a, &b) in before.iter().zip(&state.particle_sites()) {
                assert!(
                    !(a != EMPTY && b == EMPTY) || orifice.contains(&a),
                    "{} left from {a}",
                    kind.name()
                );
            }
            assert_eq!(state.particles_in_packing() + state.drained as usize, sites);
        }
        assert!(
            state.drained > 100,
            "{} drained only {}",
            kind.name(),
            state.drained
        );
    }
}
