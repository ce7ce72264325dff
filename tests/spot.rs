//! The spot model against exact results: the shift sums to `-alpha d_s`, particles stay in the
//! box, the frozen mean flow is the CKM convolved with the spot, particles diffuse as
//! `b_p = (alpha / |S|) b`, and the void model is its special case.

use siloflow::check::vm_limit;
use siloflow::models::ckm::blaw::BLaw;
use siloflow::models::ckm::exact::Source1d;
use siloflow::models::spot::walk::{Calibration, HeightScale, Walk, WalkKind};
use siloflow::models::spot::{
    Influence, Packing, RelaxConfig, Relaxation, Schedule, SpotConfig, SpotState, SpotWalk,
    WallRule,
};
use siloflow::models::void::Regime;
use siloflow::models::void::lattice::LatticeKind;
use siloflow::rng;
use siloflow::{Orifice, Silo};

fn config(radius: f64, alpha: f64, walk: Walk, influence: Influence) -> SpotConfig {
    // Rycroft's spot with the radius, alpha, walk and influence under test.
    SpotConfig {
        field_path: "model[0]".into(),
        radius,
        alpha,
        walk: SpotWalk::Free(walk),
        height_scale: None,
        influence,
        regime: Regime::Draining,
        ..SpotConfig::rycroft_2010(
            "spot",
            Packing::Lattice(LatticeKind::Fcc001),
            RelaxConfig::OFF,
        )
    }
}

/// A 20 d cube with a disc orifice of radius 3 d in its floor's centre.
fn cube_with_disc() -> Silo {
    Silo::new(
        20.0,
        Some(20.0),
        20.0,
        Orifice::Disc {
            center_x: 10.0,
            center_y: 10.0,
            radius: 3.0,
        },
    )
    .unwrap()
}

#[test]
fn every_shift_sums_to_minus_alpha_d_s() {
    let silo = cube_with_disc();
    let walk = Walk::calibrated(WalkKind::Bn, 1.0, 0.1, Calibration::LongRun, 2);
    for influence in [
        Influence::Step,
        Influence::Bump { cutoff: 3.9 },
        Influence::cone_matched(2.6, 3),
        Influence::gaussian_matched(2.6, 3, 3.0),
    ] {
        let mut state = SpotState::new(
            config(2.6, 0.18, walk, influence),
            &silo,
            None,
            &mut rng::stream(0, 0, 0),
        )
        .unwrap();
        let mut rng = rng::stream(4, 0, 0);
        use rand::RngExt;
        for _ in 0..2_000 {
            let centre = [
                5.0 + 10.0 * rng.random::<f64>(),
                5.0 + 10.0 * rng.random::<f64>(),
                5.0 + 10.0 * rng.random::<f64>(),
            ];
            let d_s = [
                0.3 * (rng.random::<f64>() - 0.5),
                0.3 * (rng.random::<f64>() - 0.5),
                0.1,
            ];
            // Measured from the positions themselves, not from the shift's own bookkeeping:
            // every particle's displacement, summed.
            let n = state.origins.len() as u32;
            let before: Vec<[f64; 3]> = (0..n).map(|id| state.position(id).unwrap()).collect();
            let stats = state.shift(centre, d_s, |_, _, _| {});
            let mut moved = 0;
            let mut sum = [0.0; 3];
            for (id, b) in before.iter().enumerate() {
                let now = state.position(id as u32).unwrap();
                if now != *b {
                    moved += 1;
                }
                for k in 0..3 {
                    sum[k] += now[k] - b[k];
                }
            }
            assert!(moved > 40, "{moved} particles moved");
            assert_eq!(moved, stats.particles, "particles moved vs counted");
            for (total, d) in sum.iter().zip(d_s) {
                let expected = -0.18 * d;
                // Round-off: each of ~10^4 positions near 10 d loses ~1e-15 d when shifted.
                assert!((total - expected).abs() <= 1e-11, "{total} vs {expected}");
            }
        }
    }
}

#[test]
fn particles_stay_in_the_box_and_runs_repeat_bit_for_bit() {
    let silo = Silo::new(
        12.0,
        Some(8.0),
        16.0,
        Orifice::Slot {
            center_x: 6.0,
            half_width: 2.0,
        },
    )
    .unwrap();
    let walk = Walk::calibrated(
        WalkKind::Cbn { gamma: 0.7 },
        1.0,
        0.2,
        Calibration::LongRun,
        2,
    );
    let run = || {
        let mut state = SpotState::new(
            SpotConfig {
                regime: Regime::Steady,
                ..config(2.0, 0.3, walk, Influence::Step)
            },
            &silo,
            None,
            &mut rng::stream(0, 0, 0),
        )
        .unwrap();
        let mut rng = rng::stream(8, 0, 0);
        for _ in 0..600 {
            state.step(&mut rng, |_, _, _| {});
            for p in (0..state.origins.len() as u32).filter_map(|id| state.position(id)) {
                assert!(p.iter().all(|c| c.is_finite()));
                assert!(
                    (0.5..=11.5).contains(&p[0]) && (0.5..=7.5).contains(&p[1]) && p[2] >= 0.0,
                    "{p:?}"
                );
            }
        }
        assert!(state.drained > 50, "drained {}", state.drained);
        (0..state.origins.len() as u32)
            .map(|id| state.position(id).unwrap_or([f64::NAN; 3]))
            .collect::<Vec<_>>()
    };
    let (a, b) = (run(), run());
    assert!(
        a.iter()
            .zip(&b)
            .all(|(x, y)| x.iter().zip(y).all(|(u, v)| u.to_bits() == v.to_bits()))
    );
}

#[test]
fn particle_diffusion_is_alpha_over_occupancy_times_b() {
    // Plug flow: the orifice is the whole floor, so lateral spread is diffusion alone
    // (Bazant 2006: b_p = w b with w = alpha / |S| for the step influence).
    let silo = Silo::new(
        20.0,
        Some(20.0),
        30.0,
        Orifice::Rect {
            center_x: 10.0,
            center_y: 10.0,
            half_x: 10.0,
            half_y: 10.0,
        },
    )
    .unwrap();
    // b_p = w b assumes a spot crosses a particle without wandering off sideways; here the
    // lateral excursion during a crossing, sqrt(4 b r_s) = 1.5 d, is below r_s = 2 d (measured
    // ratio 1.05-1.08 over seeds). With b = 1 d, r_s = 1.5 d it drops to 0.81-0.85.
    let (b, r_s, seed) = (0.3, 2.0, 6);
    let walk = Walk::calibrated(WalkKind::Bn, b, 0.1, Calibration::LongRun, 2);
    let mut state = SpotState::new(
        config(r_s, 0.5, walk, Influence::Step),
        &silo,
        None,
        &mut rng::stream(0, 0, 0),
    )
    .unwrap();
    let mut rng = rng::stream(seed, 0, 0);
    let mut occupancy = (0.0, 0.0);
    for step in 0..5_000 {
        state.step(&mut rng, |_, _, _| {});
        if step % 100 == 99 {
            // Mean |S| sampled inside the bulk.
            for k in 0..20 {
                let c = [6.0 + 0.4 * k as f64, 9.7, 15.0 + 0.3 * k as f64];
                occupancy.0 += state.shift(c, [0.0; 3], |_, _, _| {}).particles as f64;
                occupancy.1 += 1.0;
            }
        }
    }
    let mean_occupancy = occupancy.0 / occupancy.1;
    let (mut dx2, mut drop) = (0.0, 0.0);
    let mut n = 0;
    for (id, &o) in state.origins.iter().enumerate() {
        let Some(p) = state.position(id as u32) else {
            continue;
        };
        if !(4.0..16.0).contains(&o[0])
            || !(4.0..16.0).contains(&o[1])
            || o[2] < 12.0
            || p[2] > 26.0
        {
            continue;
        }
        dx2 += 0.5 * ((p[0] - o[0]).powi(2) + (p[1] - o[1]).powi(2));
        drop += o[2] - p[2];
        n += 1;
    }
    let b_p = dx2 / (2.0 * drop);
    let predicted = 0.5 / mean_occupancy * b;
    let ratio = b_p / predicted;
    eprintln!(
        "b_p = {b_p:.5} d, alpha/|S| b = {predicted:.5} d (|S| = {mean_occupancy:.1}), ratio {ratio:.3}, {n} particles dropping {:.2} d",
        drop / n as f64
    );
    // Thousands of particles each crossing many spots: the ratio's spread is a few per cent,
    // so the 20 % band is far wider than the statistics.
    assert!(n > 1_000);
    assert!(
        (0.8..1.2).contains(&ratio),
        "b_p / (alpha b / |S|) = {ratio:.3}"
    );
}

#[test]
fn each_shapes_b_p_over_b_is_bazants_integral_ratio_on_the_packing() {
    // Bazant (2006): b_p / b = int f^2 / int f with f a particle's share of the spot's move.
    // Measured from the code's own shifts of a frozen fcc001 packing (n = sqrt 2 per d^3):
    // a shift by d_s = (0, 0, 1) moves particle i by f_i, so sum f_i = alpha and b_p / b =
    // E_c[sum f_i^2] / alpha over spot centres c uniform in a lattice cell (a 10^3 grid,
    // deterministic). The continuum value is (alpha / n) int w^2 / (int w)^2 (the closed
    // forms); the packing differs from it only by the lattice sum's discreteness and Jensen's
    // E[1/N] (measured 0.05 % or less at r_s = 2.5 d), so 0.5 % holds every shape and tells
    // them apart: the cone and the bump are 13 % below the step, the gaussian 2 %
    // (docs/issue30/design.md).
    let silo = cube_with_disc();
    let (r_s, alpha) = (2.5, 0.4);
    let walk = Walk::calibrated(WalkKind::Bn, 0.3, 0.1, Calibration::LongRun, 2);
    let mut measured = Vec::new();
    for influence in [
        Influence::Step,
        Influence::cone_matched(r_s, 3),
        Influence::Bump {
            cutoff: 3.0 * r_s / 5f64.sqrt(),
        },
        Influence::gaussian_matched(r_s, 3, 3.0),
    ] {
        let cfg = SpotConfig {
            frozen: true,
            ..config(r_s, alpha, walk, influence)
        };
        let mut state = SpotState::new(cfg, &silo, None, &mut rng::stream(0, 0, 0)).unwrap();
        let grid = 10;
        let (mut sum_f2, mut sum_f) = (0.0, 0.0);
        for (i, j, k) in
            (0..grid * grid * grid).map(|n| (n % grid, (n / grid) % grid, n / grid / grid))
        {
            let cell = |m: usize, side: f64| (m as f64 + 0.5) / grid as f64 * side;
            let centre = [
                9.5 + cell(i, 1.0),
                9.5 + cell(j, 1.0),
                9.5 + cell(k, 2f64.sqrt()),
            ];
            state.shift(centre, [0.0, 0.0, 1.0], |_, from, to| {
                let f = from[2] - to[2];
                sum_f += f;
                sum_f2 += f * f;
            });
        }
        let centres = (grid * grid * grid) as f64;
        assert!(
            (sum_f / centres - alpha).abs() < 1e-12,
            "{influence:?}: sum f"
        );
        let packing = sum_f2 / centres / alpha;
        let continuum = influence.moments(r_s, 3).b_p_over_b(alpha, 2f64.sqrt());
        eprintln!("{influence:?}: b_p/b on the packing {packing:.6}, continuum {continuum:.6}");
        assert!(
            (packing / continuum - 1.0).abs() < 0.005,
            "{influence:?}: {packing} vs {continuum}"
        );
        measured.push(packing);
    }
    // The shapes against the step, as the closed forms have them: 0.871, 0.878, 0.981.
    for (packing, factor) in measured[1..].iter().zip([0.87093, 0.87837, 0.98061]) {
        let ratio = packing / measured[0];
        assert!((ratio / factor - 1.0).abs() < 0.005, "{ratio} vs {factor}");
    }
}

#[test]
fn the_void_model_is_the_spot_models_special_case() {
    let mut waits = 0;
    for (kind, silo) in vm_limit::cases() {
        let same = vm_limit::run_pair(kind, &silo, 10_000, 50, 42, 42);
        assert!(same.voids >= 1_000);
        assert_eq!(same.mismatched, 0, "{}", kind.name());
        assert_eq!(same.max_difference, 0.0, "{}", kind.name());
        assert_eq!(same.moves.0, same.moves.1);
        assert_eq!(same.waits.0, same.waits.1);
        waits += same.waits.0;
        // The comparison can see a difference: another seed for the spot model breaks it.
        let other = vm_limit::run_pair(kind, &silo, 2_000, 50, 42, 43);
        assert!(
            other.max_difference > 0.5 || other.mismatched > 0,
            "{}",
            kind.name()
        );
    }
    // Voids blocked behind voids (the narrow case) are part of what matched: without the
    // blocking rule in the lattice walk the narrow case differs by 18 d in 29,209 particles.
    assert!(waits > 1_000, "{waits} waits");
}

/// A frozen spot run whose flux-normalised v_z profiles are compared with the exact CKM.
struct Frozen {
    /// The walk's b(z).
    law: BLaw,
    /// The spot's influence.
    influence: Influence,
    /// Heights of the profiles (d).
    heights: Vec<f64>,
    /// Half width of the slot (d), centred in a 60 d wide silo.
    half_slot: f64,
    /// Width of the profile's bins (d).
    bin: f64,
}

impl Frozen {
    /// The step influence of radius 1.5 d with `law`, 1 d bins over a 6 d slot.
    fn step(law: BLaw, heights: &[f64]) -> Self {
        Frozen {
            law,
            influence: Influence::Step,
            heights: heights.to_vec(),
            half_slot: 3.0,
            bin: 1.0,
        }
    }
}

/// The frozen spot model's flux-normalised v_z profiles at the case's heights against the
/// exact CKM of the slot at `tau(h) + offset`: chi^2 per degree of freedom from 20 batches
/// (the batch means' standard errors). Frozen particles: the velocity at a particle is the
/// spot density convolved with the normalised influence; spot centres diffuse from a uniform
/// source on the orifice with the walk's b(z), and the influence adds its lateral second
/// moment M to the profile's variance per axis (`offset = M / 2` in tau; r_s^2 / 10 for a
/// uniform ball of radius r_s = 1.5 d). 2D mode in a slab twice the influence's range thick,
/// walls far away.
fn frozen_profile_chi2(case: &Frozen, tau_of: impl Fn(f64) -> f64, offset: f64) -> Vec<f64> {
    let r_s = 1.5;
    let (width, centre) = (60.0, 30.0);
    let silo = Silo::new(
        width,
        Some(2.0 * case.influence.extent(r_s)),
        30.0,
        Orifice::Slot {
            center_x: centre,
            half_width: case.half_slot,
        },
    )
    .unwrap();
    let dz = 0.1;
    let walk = Walk::calibrated(WalkKind::Bn, case.law.at(0.0), dz, Calibration::LongRun, 1);
    let cfg = SpotConfig {
        frozen: true,
        planar: true,
        regime: Regime::Steady,
        walls: WallRule::Truncate { buffer: 0.0 },
        height_scale: HeightScale::new(case.law.clone(), &walk, Calibration::LongRun),
        ..config(r_s, 0.5, walk, case.influence)
    };
    // Spots retire above this plus their range: the profiles' windows reach 0.5 d above
    // their heights.
    let top = case.heights.iter().cloned().fold(0.0, f64::max) + 0.5;
    let mut state = SpotState::new(cfg, &silo, Some(top), &mut rng::stream(0, 0, 0)).unwrap();
    let mut rng = rng::stream(12, 0, 0);
    let batches = 20;
    let bins = (width / case.bin) as usize;
    let heights = &case.heights;
    let mut hist = vec![vec![vec![0.0; bins]; heights.len()]; batches];
    for _ in 0..300 {
        state.step(&mut rng, |_, _, _| {});
    }
    for batch in hist.iter_mut() {
        for _ in 0..400 {
            state.step(&mut rng, |_, from, to| {
                let z = 0.5 * (from[2] + to[2]);
                for (k, &h) in heights.iter().enumerate() {
                    if (z - h).abs() < 0.5 {
                        batch[k][(0.5 * (from[0] + to[0]) / case.bin) as usize] += from[2] - to[2];
                    }
                }
            });
        }
    }
    heights
        .iter()
        .enumerate()
        .map(|(k, &h)| {
            let norm: Vec<Vec<f64>> = hist
                .iter()
                .map(|b| {
                    let total: f64 = b[k].iter().sum();
                    b[k].iter().map(|v| v / total).collect()
                })
                .collect();
            let tau = tau_of(h) + offset;
            let slot = Source1d::Interval {
                lo: centre - case.half_slot,
                hi: centre + case.half_slot,
            };
            let (mut chi2, mut dof) = (0.0, 0);
            for i in 0..bins {
                let xs: Vec<f64> = norm.iter().map(|b| b[i]).collect();
                let mean = xs.iter().sum::<f64>() / batches as f64;
                let se = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>()
                    / ((batches - 1) * batches) as f64)
                    .sqrt();
                // Bin average of the exact profile, normalised to unit flux.
                let ckm: f64 = (0..8)
                    .map(|q| {
                        let x = (i as f64 + (q as f64 + 0.5) / 8.0) * case.bin;
                        slot.eval(x, tau, width).0 / 8.0
                    })
                    .sum::<f64>()
                    * case.bin
                    / (2.0 * case.half_slot);
                if ckm > 2e-3 * case.bin {
                    chi2 += ((mean - ckm) / se).powi(2);
                    dof += 1;
                }
            }
            let reduced = chi2 / dof as f64;
            eprintln!(
                "{:?} at height {h}: chi2/dof = {reduced:.2} over {dof} bins",
                case.influence
            );
            reduced
        })
        .collect()
}

/// The uniform ball's offset in tau (d^2): `M / 2 = r_s^2 / 10` for r_s = 1.5 d.
const BALL_OFFSET: f64 = 1.5 * 1.5 / 10.0;

#[test]
fn frozen_mean_flow_is_the_ckm_convolved_with_the_spot() {
    let b = 0.8;
    let case = Frozen::step(BLaw::Constant(b), &[10.0, 20.0]);
    for (h, reduced) in case
        .heights
        .iter()
        .zip(frozen_profile_chi2(&case, |z| b * z, BALL_OFFSET))
    {
        assert!(reduced < 4.0, "height {h}: chi2/dof = {reduced:.2}");
    }
}

#[test]
fn influences_of_the_balls_second_moment_give_the_same_mean_flow() {
    // Where the influence's width shows: b = 0.1 d, so at 3 and 6 d the offset M / 2 =
    // 0.225 d^2 is 43 % and 27 % of tau. Every moment-matched shape keeps b, the spot volume
    // and the profile: its frozen profiles are the uniform ball's CKM (chi2/dof < 4, as the
    // step's own test; measured: step 1.93 / 0.86, cone 0.47 / 1.90, gaussian 0.58 / 0.40).
    let b = 0.1;
    let heights = [3.0, 6.0];
    let chi2 = |influence| {
        let case = Frozen {
            influence,
            ..Frozen::step(BLaw::Constant(b), &heights)
        };
        frozen_profile_chi2(&case, |z| b * z, BALL_OFFSET)
    };
    for influence in [
        Influence::Step,
        Influence::cone_matched(1.5, 3),
        Influence::gaussian_matched(1.5, 3, 3.0),
    ] {
        for (h, reduced) in heights.iter().zip(chi2(influence)) {
            assert!(
                reduced < 4.0,
                "{influence:?} at {h}: chi2/dof = {reduced:.2}"
            );
        }
    }
    // It sees a width a third off either way: cones of range r_s (M = 2 r_s^2 / 15, two
    // thirds of the ball's) and 1.5 r_s (1.5 times it), measured 6.5 and 24 at 3 d.
    for (range, at_least) in [(1.5, 5.0), (2.25, 15.0)] {
        let worst = chi2(Influence::Cone { range })
            .into_iter()
            .fold(0.0, f64::max);
        assert!(
            worst > at_least,
            "cone of range {range}: chi2/dof = {worst:.2}"
        );
    }
}

#[test]
fn a_walk_with_b_growing_with_height_gives_the_ckm_with_the_same_b_z() {
    // b(z) = 0.4 + 0.04 z: 0.8 d at 10 d and 1.2 d at 20 d, tau = 0.4 z + 0.02 z^2; the same
    // bound as the constant-b test (measured 1.28 and 1.35). Broken either way it fails:
    // these profiles against the constant b(0)'s tau = 0.4 z give 131 and 279, a walk of
    // constant b 0.4 against this law's tau 192 and 693.
    let law = BLaw::Linear {
        at_floor: 0.4,
        slope: 0.04,
    };
    let tau = law.clone();
    let case = Frozen::step(law, &[10.0, 20.0]);
    for (h, reduced) in
        case.heights
            .iter()
            .zip(frozen_profile_chi2(&case, |z| tau.tau(z), BALL_OFFSET))
    {
        assert!(reduced < 4.0, "height {h}: chi2/dof = {reduced:.2}");
    }
}

#[test]
fn walk_check_passes() {
    // 4e5 paths per walk: the standard error is ~0.2 % (1D) and ~0.15 % (2D), so the 2 %
    // criterion sits ~10 standard errors out and the 5.5-SE consistency test fails any of 14
    // true calibrations with p < 1e-6; the b(z) walks' 6-SE test any of 25 heights with
    // p < 1e-7, and their exact expectation must match the law within 1 % from 3 d up
    // (deterministic: the CBN walk without its lead is 1.5-4 % low there, broken once by hand); seeds fixed besides.
    let report = siloflow::check::walks::run();
    assert!(report.passed, "{}", report.text);
    assert!(report.text.contains("CD, thesis rho = sqrt(4 b dz)"));
    assert!(report.text.contains("5 walks with b(z)"));
}

mod random_scenes {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Any valid spot model on any valid silo either refuses with a field error or runs
        /// without panicking, keeping every particle finite and inside the box.
        #[test]
        fn valid_scenes_run_or_refuse_cleanly(
            width in 3.0f64..16.0, thickness in 2.0f64..8.0, height in 2.0f64..14.0,
            orifice in 0.05f64..1.0, radius in 0.4f64..4.0, alpha in 0.05f64..1.0,
            walk in 0usize..4, incompressible in any::<bool>(), disc in any::<bool>(), planar in any::<bool>(),
        ) {
            let o = if disc {
                Orifice::Disc { center_x: width / 2.0, center_y: thickness / 2.0, radius: orifice * thickness.min(width) / 2.0 }
            } else {
                Orifice::Slot { center_x: width / 2.0, half_width: orifice * width / 2.0 }
            };
            let silo = Silo::new(width, Some(thickness), height, o).unwrap();
            let kind = [WalkKind::Bn, WalkKind::Cd, WalkKind::Cbn { gamma: 0.6 }, WalkKind::Discrete { dx: 0.3, dy: 0.3 }][walk];
            let w = Walk::calibrated(kind, 0.8, 0.2, Calibration::LongRun, if planar { 1 } else { 2 });
            let cfg = SpotConfig {
                walls: if incompressible { WallRule::Incompressible } else { WallRule::Truncate { buffer: 0.5 } },
                planar,
                regime: Regime::Steady,
                ..config(radius, alpha, w, Influence::Bump { cutoff: 1.5 * radius })
            };
            match SpotState::new(cfg, &silo, None, &mut rng::stream(0, 0, 0)) {
                Ok(mut state) => {
                    let mut rng = rng::stream(2, 0, 0);
                    for _ in 0..60 {
                        state.step(&mut rng, |_, _, _| {});
                    }
                    for p in (0..state.origins.len() as u32).filter_map(|id| state.position(id)) {
                        prop_assert!(p.iter().all(|c| c.is_finite()));
                        prop_assert!(p[0] >= 0.5 && p[0] <= width - 0.5 && p[1] >= 0.5 && p[1] <= thickness - 0.5 && p[2] >= 0.0);
                    }
                }
                Err(e) => prop_assert!(e.field.starts_with("model[0].") || e.field.starts_with("silo"), "{}", e.field),
            }
        }
    }
}

#[test]
fn a_jammed_packing_stops_the_run_instead_of_hanging() {
    // Without relaxation a small draining silo compacts until nothing is left over the
    // orifice; the model then says Jammed (no drainage for ten spot transits).
    let text = r#"
version = 1
seed = 11
[silo]
width = 12.0
thickness = 6.0
height = 14.0
orifice = { type = "slot", width = 4.0 }
[[model]]
type = "spot"
radius = 1.5
alpha = 0.3
dz = 0.2
walk = "cbn"
gamma = 0.99
b = 0.6
wall_buffer = 0.5
regime = "draining"
[run]
drained = 1700.0
"#;
    // The target is nearly the whole fill (about 1,729 V_p): the run must jam before it. The
    // budget is raised so that the estimate of a run that long is not what stops it.
    let budget = siloflow::budget::Budget {
        steps: 1e10,
        work: 1e15,
        ..Default::default()
    };
    let scene = siloflow::Scene::parse_with(text, "jam.toml", "jam", &budget).unwrap();
    let run = siloflow::driver::run_model(&scene, 0, scene.seed, false).unwrap();
    assert_eq!(run.stop, siloflow::StopReason::Jammed);
    assert!(
        run.drained > 100.0 && run.drained < 1700.0,
        "{}",
        run.drained
    );
}

#[test]
fn steady_flow_keeps_every_particle() {
    // In the steady regime every drained particle returns on top at the end of its step, so
    // after each step every particle is in the packing; particles also do drain and return.
    let silo = Silo::new(
        12.0,
        Some(6.0),
        16.0,
        Orifice::Slot {
            center_x: 6.0,
            half_width: 2.0,
        },
    )
    .unwrap();
    let walk = Walk::calibrated(WalkKind::Bn, 0.6, 0.2, Calibration::LongRun, 2);
    let mut steady = config(1.5, 0.3, walk, Influence::Step);
    steady.regime = Regime::Steady;
    let mut state = SpotState::new(steady, &silo, None, &mut rng::stream(0, 0, 0)).unwrap();
    let n = state.origins.len() as u32;
    let mut rng = rng::stream(5, 0, 0);
    for step in 0..400 {
        state.step(&mut rng, |_, _, _| {});
        let missing = (0..n).filter(|&id| state.position(id).is_none()).count();
        assert_eq!(missing, 0, "step {step}: {missing} particles lost");
    }
    assert!(state.drained > 50, "only {} drained", state.drained);
    assert!(state.returns.iter().filter(|&&r| r > 0).count() > 50);
}

/// The spot model records only the moves the probes' filter asks for (bands about the
/// profile heights; everything on a velocity map's sampled steps): the profiles are those of
/// recording every move, bit for bit, and far fewer moves are recorded. Deterministic (fixed
/// seeds, the dynamics do not depend on what is recorded); relaxation after 1 in 2 moves and
/// the bump influence exercise both of the model's move paths.
#[test]
fn band_filtered_moves_give_the_same_profiles() {
    use siloflow::model::{Model, MoveFilter, Needs, Request, View};
    use siloflow::models::spot::{Relaxation, SpotModel};
    use siloflow::probe::Probe;
    use siloflow::probe::profile::VelocityProfile;
    let silo = Silo::new(
        12.0,
        Some(6.0),
        16.0,
        Orifice::Slot {
            center_x: 6.0,
            half_width: 2.0,
        },
    )
    .unwrap();
    let walk = Walk::calibrated(WalkKind::Bn, 1.0, 0.1, Calibration::LongRun, 2);
    let cfg = SpotConfig {
        relax: RelaxConfig {
            when: Relaxation::OneIn(2),
            push: 0.8,
        },
        regime: Regime::Steady,
        ..config(2.0, 0.3, walk, Influence::Bump { cutoff: 2.5 })
    };
    let heights = vec![2.5, 9.0, 6.3];
    let make_probe = || VelocityProfile::new(heights.clone(), 12.0, Some(6.0), 1.0);
    let filtered = {
        let mut f = MoveFilter::none();
        f.union(&make_probe().request().moves);
        f.union(&MoveFilter::every(7));
        f
    };
    let run = |moves: MoveFilter| {
        let mut model = SpotModel::new(cfg.clone());
        let request = Request {
            needs: Needs::VELOCITY,
            heights: heights.clone(),
            moves,
            ..Request::default()
        };
        let mut r = rng::stream(5, 0, 0);
        model.setup(&silo, &request, &mut r).unwrap();
        let mut probe = make_probe();
        let mut recorded = Vec::new();
        for _ in 0..150 {
            model.step(&mut r).unwrap();
            let view: View<'_> = model.view();
            recorded.push(view.moves.len());
            probe.observe(&view);
        }
        (probe.finish(&model.view()), recorded)
    };
    let (all, all_counts) = run(MoveFilter::all());
    let (banded, banded_counts) = run(filtered);
    assert_eq!(all, banded, "profiles differ");
    // Step n = k + 1 records everything when (n - 1) % 7 == 0, else a fraction.
    for (k, (&a, &b)) in all_counts.iter().zip(&banded_counts).enumerate() {
        if k % 7 == 0 {
            assert_eq!(a, b, "step {}", k + 1);
        } else {
            assert!(b <= a, "step {}", k + 1);
        }
    }
    let (a, b): (usize, usize) = (all_counts.iter().sum(), banded_counts.iter().sum());
    assert!(
        b > 0 && (b as f64) < 0.6 * a as f64,
        "{b} of {a} moves recorded"
    );
    // The profiles are not trivial: every height saw moves.
    for &h in &heights {
        let flux: f64 = all
            .rows
            .iter()
            .filter(|r| r[0].parse::<f64>().unwrap() == h)
            .map(|r| r[2].parse::<f64>().unwrap())
            .sum();
        assert!(flux > 0.5, "height {h}: {flux}");
    }
}

/// The striped schedule's result is a function of the seed alone: on 1, 2 and 3 threads the
/// same run leaves every particle, every recorded move and every counter the same, bit for
/// bit, on a lattice packing between walls and in a periodic slab and on a random packing. No
/// move carries a particle out of its stripe's window. The silo is 40 d high, so each colour
/// has two or three stripes moving at once (Rycroft's relaxed spot: stripes 6.4 d high, one
/// colour's 12.8 d apart), and the relaxation after every move gives the batches the most to
/// race over; the unrelaxed case checks that every batch's moves reach the sink.
#[test]
fn striped_runs_are_the_same_on_any_number_of_threads() {
    let walk = Walk::calibrated(
        WalkKind::Discrete {
            dx: 1.1709,
            dy: 1.1709,
        },
        1.0,
        0.3,
        Calibration::LongRun,
        2,
    );
    let every = RelaxConfig {
        when: Relaxation::Every,
        push: 0.8,
    };
    let fcc = Packing::Lattice(LatticeKind::Fcc001);
    for (periodic, packing, relax) in [
        (false, fcc, every),
        (true, fcc, every),
        (false, Packing::Random, every),
        (false, fcc, RelaxConfig::OFF),
    ] {
        let silo = Silo::new(
            16.0,
            Some(6.0),
            40.0,
            Orifice::Slot {
                center_x: 8.0,
                half_width: 3.0,
            },
        )
        .unwrap()
        .with_periodic_y(periodic)
        .unwrap();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut state = SpotState::new(
                    SpotConfig {
                        regime: Regime::Steady,
                        relax,
                        schedule: Schedule::Stripes,
                        packing,
                        ..config(2.6, 0.18, walk, Influence::Step)
                    },
                    &silo,
                    None,
                    &mut rng::stream(0, 0, 0),
                )
                .unwrap();
                let mut rng = rng::stream(19, 0, 0);
                let mut moves = std::collections::hash_map::DefaultHasher::new();
                let mut recorded = 0;
                for _ in 0..100 {
                    state.step(&mut rng, |id, from, to| {
                        use std::hash::Hash;
                        (id, from.map(f64::to_bits), to.map(f64::to_bits)).hash(&mut moves);
                        recorded += 1;
                    });
                }
                // Without relaxation every particle update is one move: every task's moves
                // reach the sink.
                if relax == RelaxConfig::OFF {
                    assert_eq!(recorded, state.particle_updates, "moves lost");
                }
                assert!(state.drained > 20, "drained {}", state.drained);
                assert_eq!(state.spill_count, 0, "a move left its stripe's window");
                let positions: Vec<_> = (0..state.origins.len() as u32)
                    .map(|id| state.position(id).map(|p| p.map(f64::to_bits)))
                    .collect();
                let counters = [
                    state.steps,
                    state.spots_inserted,
                    state.drained,
                    state.spot_moves,
                    state.particle_updates,
                    state.relaxations,
                    state.relaxed_particles,
                ];
                (positions, std::hash::Hasher::finish(&moves), counters)
            })
        };
        let one = run(1);
        for threads in [2, 3] {
            let other = run(threads);
            assert!(one.0 == other.0, "positions differ on {threads} threads");
            assert_eq!(one.1, other.1, "moves differ on {threads} threads");
            assert_eq!(one.2, other.2, "counters differ on {threads} threads");
        }
    }
}

/// The shaped silos of the wall tests (d): a walled wedge slab, a cone and a funnel, each
/// small enough for a quick run.
fn shaped_silos() -> Vec<Silo> {
    use siloflow::silo::ShapeKeys;
    let keys = |shape: &str| ShapeKeys {
        shape: Some(shape.into()),
        ..Default::default()
    };
    let slot = Orifice::Slot {
        center_x: 8.0,
        half_width: 2.5,
    };
    let disc = Orifice::Disc {
        center_x: 7.0,
        center_y: 7.0,
        radius: 2.5,
    };
    let wedge = ShapeKeys {
        half_angle: Some(25.0),
        ..keys("wedge")
    };
    let cone = ShapeKeys {
        radius: Some(7.0),
        half_angle: Some(30.0),
        ..keys("cone")
    };
    let funnel = ShapeKeys {
        radius: Some(7.0),
        half_angle: Some(40.0),
        outlet_radius: Some(3.0),
        outlet_length: Some(2.0),
        ..keys("funnel")
    };
    vec![
        Silo::shaped(Some(16.0), Some(5.0), 10.0, slot, &wedge).unwrap(),
        Silo::shaped(None, None, 10.0, disc, &cone).unwrap(),
        Silo::shaped(None, None, 10.0, disc, &funnel).unwrap(),
    ]
}

#[test]
fn particles_and_spots_keep_off_inclined_and_curved_walls() {
    // Every shape with each packing and the relaxation on: after every step each particle
    // is inside the silo and R_P = 0.5 d off every side wall, each spot is its wall buffer
    // (1 d) off them, and the silo drains. Broken once each: without the side walls'
    // confinement in the particle shift, a particle of the wedge's lattice packing is 0.4988 d
    // off its wall at step 16; without the spots' truncated step, a spot 0.577 d at step 2.
    const STEPS: usize = 60;
    let relaxed = RelaxConfig {
        when: Relaxation::Every,
        push: 0.8,
    };
    for silo in shaped_silos() {
        for packing in [Packing::Lattice(LatticeKind::Fcc001), Packing::Random] {
            // The relaxation (the costly part) with the random packing only.
            let relax = match packing {
                Packing::Random => relaxed,
                Packing::Lattice(_) => RelaxConfig::OFF,
            };
            let cfg = SpotConfig {
                regime: Regime::Steady,
                ..SpotConfig::rycroft_2010("spot", packing, relax)
            };
            let mut state = SpotState::new(cfg, &silo, None, &mut rng::stream(0, 0, 0)).unwrap();
            let what = format!("{} {}", silo.shape_name(), packing.name());
            let check = |state: &SpotState, step: usize| {
                for id in 0..state.origins.len() as u32 {
                    let Some(p) = state.position(id) else {
                        continue;
                    };
                    let wall = silo.nearest_side_wall(p[0], p[1], p[2]).distance;
                    assert!(
                        silo.contains(p[0], p[1], p[2]) && wall >= 0.5 - 1e-9,
                        "{what}: particle {id} at {p:?} is {wall} d off the wall at step {step}"
                    );
                }
                for spot in &state.spots {
                    let p = spot.position;
                    let wall = silo.nearest_side_wall(p[0], p[1], p[2]).distance;
                    assert!(
                        wall >= 1.0 - 1e-9,
                        "{what}: a spot {wall} d off the wall at step {step}"
                    );
                }
            };
            check(&state, 0);
            let mut rng = rng::stream(3, 0, 0);
            for step in 1..=STEPS {
                state.step(&mut rng, |_, _, _| {});
                check(&state, step);
            }
            assert!(state.drained > 20, "{what}: drained {}", state.drained);
        }
    }
}
