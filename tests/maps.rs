//! Velocity maps and residence times against exact results, and the map's estimators against
//! statistics:
//! - the CKM's map is its exact field (the image sum of erf differences for a slot between
//!   walls, written out here from the formula, not from `exact.rs`), cell-averaged, in d per
//!   step; every row carries the whole drain (flux conservation in the map's own unit);
//! - plug flow (an orifice as wide as the silo): a particle at height h leaves after the
//!   volume below it drains, h times the bulk particles per unit height, for the CKM along its
//!   streamlines and for a particle model stepped by hand;
//! - a synthetic particle model with Gaussian step displacements of known mean and spread:
//!   every cell's mean and standard deviation within bounds a false failure crosses with
//!   probability below 1e-6 (normal and chi-square quantiles, Bonferroni over cells);
//! - the void model's map through `compare`: its log-log slope of std(v_x) against v_z is
//!   1/2 (independent hops of one size: E[d_x^2] is proportional to E[d_z]).

use nalgebra::Point3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use siloflow::driver;
use siloflow::model::{Move, ParticleSet, View};
use siloflow::probe::Probe;
use siloflow::probe::residence::{Release, Residence};
use siloflow::probe::velocity_map::{MapGrid, VelocityMap};
use siloflow::{Orifice, Scene, Silo};
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal as StatNormal};

fn rows(run: &driver::ModelRun, name: &str) -> Vec<Vec<f64>> {
    run.tables
        .iter()
        .find(|t| t.name == name)
        .unwrap_or_else(|| panic!("no {name} table"))
        .rows
        .iter()
        .map(|r| r.iter().map(|c| c.parse().unwrap()).collect())
        .collect()
}

/// The exact downward speed of a slot of half-width `r` at `xh` between walls at 0 and `w`,
/// speed 1 on the orifice: the image sum of erf differences (PHYSICS: the CKM's exact
/// solutions), images at `xh + 2kw` and `-xh + 2kw`.
fn exact_down(x: f64, z: f64, (w, xh, r, b): (f64, f64, f64, f64)) -> f64 {
    let s = (4.0 * b * z).sqrt();
    (-6..=6)
        .flat_map(|k| [xh + 2.0 * k as f64 * w, -xh + 2.0 * k as f64 * w])
        .map(|c| 0.5 * (libm::erf((x - c + r) / s) - libm::erf((x - c - r) / s)))
        .sum()
}

#[test]
fn the_ckm_map_is_its_exact_field_cell_averaged_in_d_per_step() {
    let text = r#"version = 1
seed = 1
[silo]
width = 20.0
height = 30.0
orifice = { type = "slot", width = 4.0, center = 8.0 }
[[model]]
type = "ckm"
b = 1.1
[[probe]]
type = "velocity_map"
cell = 2.0
[run]
drained = 3.0
"#;
    let scene = Scene::parse(text, "map.toml", "map").unwrap();
    let run = driver::run_model(&scene, 0, 1, false).unwrap();
    let map = rows(&run, "velocity_map");
    assert_eq!(map.len(), 10 * 15);
    let geometry = (20.0, 8.0, 2.0, 1.1);
    // One step drains 1 particle volume: at the discs' close packing 2 / sqrt 3 per d^2 the
    // orifice's flux 4 d x 1 drains 8 / sqrt 3 an (field) time unit.
    let density = 2.0 / 3f64.sqrt();
    let step = 1.0 / (4.0 * density);
    let mut worst: f64 = 0.0;
    for row in &map {
        let (x, z) = (row[0], row[2]);
        assert!(
            row[3].is_nan() && row[6].is_nan(),
            "the CKM predicts no spread: {row:?}"
        );
        // The cell average by a 40 x 40 midpoint rule: an error of order (2/40)^2 f'' / 24.
        let n = 40;
        let mut sum = 0.0;
        for i in 0..n {
            for k in 0..n {
                let px = x - 1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
                let pz = z - 1.0 + 2.0 * (k as f64 + 0.5) / n as f64;
                sum += exact_down(px, pz, geometry);
            }
        }
        let expected = sum / (n * n) as f64 * step;
        if z > 2.0 {
            worst = worst.max((row[5] - expected).abs() / step);
        }
    }
    // The midpoint rule's error above the bottom row is below 1e-4 of the orifice speed.
    assert!(
        worst < 1e-4,
        "the map's v_z is off the exact field by {worst:e} (orifice speeds)"
    );
    // Every row carries the whole drain: sum of v_z x cell width x density = 1 per step.
    for z in 0..15 {
        let flux: f64 = map
            .iter()
            .filter(|r| ((r[2] - 1.0) / 2.0).round() as usize == z)
            .map(|r| r[5] * 2.0 * density)
            .sum();
        assert!(
            (flux - 1.0).abs() < 1e-6,
            "row {z} carries {flux} particle volumes a step"
        );
    }
}

/// Plug flow: the CKM's residence along its streamlines (straight down at unit speed) is
/// h times the bulk particles per unit height, 2D and 3D.
#[test]
fn plug_flow_residence_is_height_times_cross_section_for_the_ckm() {
    for (silo, per_height) in [
        (
            "width = 12.0\nheight = 30.0\norifice = { type = \"slot\", width = 12.0 }",
            12.0 * 2.0 / 3f64.sqrt(),
        ),
        (
            "width = 12.0\nthickness = 5.0\nheight = 30.0\norifice = { type = \"slot\", width = 12.0 }",
            12.0 * 5.0 * 2f64.sqrt(),
        ),
    ] {
        let text = format!(
            "version = 1\nseed = 1\n[silo]\n{silo}\n[[model]]\ntype = \"ckm\"\nb = 1.0\n[[probe]]\ntype = \"residence\"\nheights = [3.0, 11.5, 25.0]\nspacing = 2.0\n[run]\ndrained = 10.0\n"
        );
        let scene = Scene::parse(&text, "plug.toml", "plug").unwrap();
        let run = driver::run_model(&scene, 0, 1, false).unwrap();
        let table = rows(&run, "residence");
        assert_eq!(table.len(), 3 * 6);
        for r in &table {
            let expected = r[0] * per_height;
            assert!(
                (r[5] - expected).abs() < 1e-6 * expected,
                "released at {} d: {} V_p, plug flow drains {expected}",
                r[0],
                r[5]
            );
        }
    }
}

/// A column model in plug flow, stepped by hand: `w` particles a row, rows 1 d apart; each
/// step the bottom row drains and every other row drops 1 d.
struct Column {
    w: usize,
    z: Vec<Option<f64>>,
}
impl ParticleSet for Column {
    fn count(&self) -> usize {
        self.z.len()
    }
    fn position(&self, id: usize) -> Option<Point3<f64>> {
        self.z[id].map(|z| Point3::new((id % self.w) as f64 + 0.5, 0.0, z))
    }
    fn origin(&self, id: usize) -> Point3<f64> {
        Point3::new((id % self.w) as f64 + 0.5, 0.0, (id / self.w) as f64 + 0.5)
    }
    fn returns(&self, _: usize) -> u32 {
        0
    }
}

fn view<'a>(set: &'a dyn ParticleSet, moves: &'a [Move], drained: f64) -> View<'a> {
    View::of_particles(set, moves, drained)
}

#[test]
fn plug_flow_residence_is_the_volume_below_for_a_particle_model() {
    let (w, rows_n) = (6, 20);
    let silo = Silo::new(
        w as f64,
        None,
        rows_n as f64,
        Orifice::Slot {
            center_x: 3.0,
            half_width: 3.0,
        },
    )
    .unwrap();
    let mut probe = Residence::new(
        &silo,
        Release {
            heights: vec![0.5, 4.5, 9.5, 17.5],
            layer: 1.0,
            spacing: 1.0,
        },
    );
    let mut set = Column {
        w,
        z: (0..w * rows_n)
            .map(|id| Some((id / w) as f64 + 0.5))
            .collect(),
    };
    probe.start(&view(&set, &[], 0.0));
    // Each drained particle is one particle volume; 12 steps drain rows 0 to 11.
    let mut drained = 0.0;
    for _ in 0..12 {
        for z in set.z.iter_mut() {
            *z = z.and_then(|v| (v > 1.0).then_some(v - 1.0));
        }
        drained += w as f64;
        probe.observe(&view(&set, &[], drained));
    }
    let table = probe.finish(&view(&set, &[], drained));
    assert_eq!(table.rows.len(), 4 * w);
    for r in &table.rows {
        let v: Vec<f64> = r.iter().map(|c| c.parse().unwrap()).collect();
        // A particle in row h leaves with the step that drains rows 0..=h: (h + 1) w.
        let expected = (v[0] - 0.5 + 1.0) * w as f64;
        if expected <= drained {
            assert_eq!(v[5], expected, "released at {} d", v[0]);
        } else {
            assert!(v[5].is_nan(), "still inside at the end: {r:?}");
        }
    }
}

/// Quantiles for a two-sided bound crossed with probability `p` in all.
fn normal_quantile(p: f64) -> f64 {
    StatNormal::new(0.0, 1.0)
        .unwrap()
        .inverse_cdf(1.0 - p / 2.0)
}

#[test]
fn gaussian_steps_give_their_mean_and_spread_within_one_in_a_million() {
    // 8 x 8 cells of 1 d, 4 particles a cell that never leave it (frozen, as the thesis ran
    // the spot model): each step every particle gets an independent N(mu, sigma^2) step in x
    // and in z, split over two moves as a spot model splits it over spots.
    let silo = Silo::new(
        8.0,
        None,
        8.0,
        Orifice::Slot {
            center_x: 4.0,
            half_width: 1.0,
        },
    )
    .unwrap();
    let grid = MapGrid::new(&silo, 1.0, None);
    let mut probe = VelocityMap::new(&silo, grid, 1);
    let set = Column {
        w: 8,
        z: (0..8 * 8 * 4)
            .map(|id| Some(((id % 64) / 8) as f64 + 0.5))
            .collect(),
    };
    struct Frozen<'a>(&'a Column);
    impl ParticleSet for Frozen<'_> {
        fn count(&self) -> usize {
            self.0.z.len()
        }
        fn position(&self, id: usize) -> Option<Point3<f64>> {
            Some(Point3::new(
                (id % 8) as f64 + 0.5,
                0.0,
                self.0.z[id].unwrap(),
            ))
        }
        fn origin(&self, id: usize) -> Point3<f64> {
            self.position(id).unwrap()
        }
        fn returns(&self, _: usize) -> u32 {
            0
        }
    }
    let frozen = Frozen(&set);
    let (mx, sx, mz, sz) = (0.003, 0.02, -0.01, 0.005);
    let mut rng = rand::rngs::StdRng::seed_from_u64(15);
    let (nx, nz) = (Normal::new(mx, sx).unwrap(), Normal::new(mz, sz).unwrap());
    probe.start(&view(&frozen, &[], 0.0));
    let steps = 500;
    for _ in 0..steps {
        let mut moves = Vec::new();
        for id in 0..frozen.count() {
            let p = frozen.position(id).unwrap();
            let (dx, dz) = (nx.sample(&mut rng), nz.sample(&mut rng));
            let half = Point3::new(p.x + 0.3 * dx, 0.0, p.z + 0.3 * dz);
            moves.push(Move {
                id: id as u32,
                from: p,
                to: half,
            });
            moves.push(Move {
                id: id as u32,
                from: half,
                to: Point3::new(half.x + 0.7 * dx, 0.0, half.z + 0.7 * dz),
            });
        }
        probe.observe(&view(&frozen, &moves, 0.0));
    }
    let table = probe.finish(&view(&frozen, &[], 0.0));
    // 64 cells x 4 statistics: each bound crossed with probability 1e-6 / 256.
    let p = 1e-6 / 256.0;
    let n = (steps * 4) as f64;
    let z = normal_quantile(p);
    let chi = ChiSquared::new(n - 1.0).unwrap();
    let (lo, hi) = (
        chi.inverse_cdf(p / 2.0) / n,
        chi.inverse_cdf(1.0 - p / 2.0) / n,
    );
    for row in &table.rows {
        let v: Vec<f64> = row.iter().map(|c| c.parse().unwrap()).collect();
        assert_eq!(v[3], n);
        assert!((v[4] - mx).abs() < z * sx / n.sqrt(), "mean v_x {row:?}");
        // v_z is the downward speed: the drop is -d_z.
        assert!((v[5] + mz).abs() < z * sz / n.sqrt(), "mean v_z {row:?}");
        // The population variance (over n) is sigma^2 chi^2_{n-1} / n.
        let (rx, rz) = ((v[6] / sx).powi(2), (v[7] / sz).powi(2));
        assert!(lo < rx && rx < hi, "std v_x {} against {sx}", v[6]);
        assert!(lo < rz && rz < hi, "std v_z {} against {sz}", v[7]);
    }
}

#[test]
fn the_void_model_fluctuates_as_independent_hops_slope_one_half() {
    // Hops of one size on the triangular lattice, (+-1/2, -sqrt 3 / 2) d: E[d_x^2] = p / 4
    // and E[d_z] = (sqrt 3 / 2) p for a hop probability p per step, so std(v_x) =
    // sqrt(v_z / (2 sqrt 3) - v_x^2): a log-log slope of 1/2 where v_x^2 is small, which it
    // is on the centreline. A particle taken twice in one step (two voids) departs from it,
    // rarely with one void per step; the fit over the cells is held to 1/2 within 0.02.
    let text = r#"version = 1
seed = 3
[silo]
width = 20.0
height = 30.0
orifice = { type = "slot", width = 4.0 }
[[model]]
preset = "void-triangular"
[[model]]
preset = "ckm"
[run]
drained = 400.0
[compare]
replicas = 6
velocity_map = { cell = 2.0, min_samples = 200 }
"#;
    let scene = Scene::parse(text, "void-map.toml", "void-map").unwrap();
    let c = siloflow::compare::compare(&scene, 3, 0, false).unwrap();
    let slope = c.get("void", "temperature_slope", None).unwrap();
    assert!(
        (slope.value - 0.5).abs() < 0.02,
        "void slope {}",
        slope.value
    );
    let (lo, hi) = slope.interval.expect("six replicas give an interval");
    assert!(lo < slope.value && slope.value < hi);
    let l2 = c.get("void", "velocity_map_l2", None).unwrap();
    assert!(l2.value.is_finite() && l2.value > 0.0);
    let ckm = c.get("ckm", "temperature_slope", None).unwrap();
    assert!(ckm.value.is_nan() && ckm.note.contains("not predicted"));
    assert!(c.charts.iter().any(|(f, _)| f == "map_std_v_x.svg"));
}

/// The spot model sums each particle's moves of a sampled step as it moves
/// ([`siloflow::model::View::totals`]) and records only the profile's band moves, so that it
/// need not keep every move of the step; the map and the profiles it then gives are those of
/// the same run recording every move, bit for bit: serially and on the striped schedule
/// (whose tasks' moves are summed in stripe order as they are taken back), with relaxation
/// (whose moves count too), near the walls and floor, and on the map's sampled steps (every
/// second) and the others. Seen failing with every seventh particle's moves left out of the
/// sums, and with the band moves of the sampled steps left unrecorded. Not a guard on the order of a task's moves: summing them in reverse went unseen,
/// since a particle's moves within one task are mostly two (a shift and the relaxation after
/// it), whose sum is the same in either order.
#[test]
fn the_spot_models_summed_moves_give_the_map_its_moves_give() {
    use siloflow::model::{MoveFilter, Needs, Request};
    use siloflow::probe::profile::VelocityProfile;
    for schedule in ["serial", "stripes"] {
        let text = format!(
            r#"version = 1
seed = 3
[silo]
width = 14.0
thickness = 8.0
height = 36.0
orifice = {{ type = "slot", width = 5.0 }}
[[model]]
preset = "spot-rycroft-2010-relaxed"
dz = 0.5
schedule = "{schedule}"
[run]
drained = 100.0
"#
        );
        let scene = Scene::parse(&text, "totals.toml", "totals").unwrap();
        let silo = &scene.silo;
        let probes = || -> Vec<Box<dyn Probe>> {
            let grid = MapGrid::new(silo, 1.0, None);
            vec![
                Box::new(VelocityMap::new(silo, grid, 2)),
                Box::new(VelocityProfile::new(
                    vec![4.0, 10.0, 20.0],
                    silo.width(),
                    silo.thickness(),
                    1.0,
                )),
            ]
        };
        // As the driver asks: the union of the probes' filters (the map's particle-steps,
        // the profile's bands); against it, every move of every step.
        let mut asked = MoveFilter::none();
        for p in probes() {
            asked.union(&p.request().moves);
        }
        let run = |moves: MoveFilter| {
            let mut model = driver::build_model(&scene.models[0]);
            let request = Request {
                needs: Needs::VELOCITY | Needs::MAP | Needs::TEMPERATURE,
                moves,
                ..Request::default()
            };
            let mut rng = siloflow::rng::stream(3, 0, 0);
            model.setup(silo, &request, &mut rng).unwrap();
            let mut probes = probes();
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .unwrap();
            let mut summed_steps = 0;
            pool.install(|| {
                for p in probes.iter_mut() {
                    p.start(&model.view());
                }
                // Spots rise 30 d: the striped schedule has several stripes a colour.
                for _ in 0..60 {
                    model.step(&mut rng).unwrap();
                    let view = model.view();
                    summed_steps += view.totals.is_some() as usize;
                    for p in probes.iter_mut() {
                        p.observe(&view);
                    }
                }
            });
            let view = model.view();
            let tables: Vec<_> = probes.iter_mut().map(|p| p.finish(&view).rows).collect();
            (tables, summed_steps)
        };
        let (summed, steps) = run(asked);
        let (recorded, none) = run(MoveFilter::all());
        assert_eq!(
            (steps, none),
            (30, 0),
            "{schedule}: steps summed by the model"
        );
        assert!(
            summed[0].iter().any(|r| r[3] != "0"),
            "{schedule}: no samples"
        );
        assert_eq!(summed[0], recorded[0], "{schedule}: the map differs");
        assert_eq!(summed[1], recorded[1], "{schedule}: the profiles differ");
    }
}

/// The velocity map computed from the particles' own positions: each step, every particle
/// still in the packing since the last step (same return count) is one sample of the cell
/// its position at the start of the step lies in, its sample the change of position over
/// the step. This is the map's definition with nothing taken from the moves the model
/// reports.
struct PositionMap {
    grid: MapGrid,
    last: Vec<Option<(Point3<f64>, u32)>>,
    /// Per cell: samples, sum of v_x, sum of the drop (d per step).
    cells: Vec<[f64; 3]>,
}

impl PositionMap {
    fn new(grid: MapGrid) -> Self {
        Self {
            grid,
            last: Vec::new(),
            cells: vec![[0.0; 3]; grid.len()],
        }
    }

    fn take(&mut self, set: &dyn ParticleSet) {
        self.last = (0..set.count())
            .map(|id| set.position(id).map(|p| (p, set.returns(id))))
            .collect();
    }

    fn observe(&mut self, set: &dyn ParticleSet) {
        for id in 0..set.count() {
            let (Some((from, returns)), Some(now)) = (self.last[id], set.position(id)) else {
                continue;
            };
            if set.returns(id) != returns {
                continue;
            }
            if let Some(c) = self.grid.cell(&from) {
                self.cells[c][0] += 1.0;
                self.cells[c][1] += now.x - from.x;
                self.cells[c][2] += from.z - now.z;
            }
        }
        self.take(set);
    }
}

/// The map the spot model's moves give is the map of the particles' own displacements, cell
/// for cell, the bottom row beside the opening included: the moves offered to probes are
/// those the particles made, after the floor and the walls confined them (issue 33: they
/// were offered before, and the bottom row's v_z beside the opening read +34 % for the
/// thesis preset and 4.3x for the relaxed Rycroft preset). Deterministic for its seed: both
/// maps are of one run, so they agree to the rounding of summing a particle's moves (a few
/// ulps of a displacement; 1e-9 d per step is far above that and far below any real
/// difference). Seen failing with the moves recorded before `place` confines them.
#[test]
fn the_spot_models_map_is_the_particles_own_displacements_bottom_row_included() {
    use siloflow::model::{Needs, Request};
    for (preset, thickness, extra) in [
        ("spot-thesis-2003", 7.0, ""),
        ("spot-rycroft-2010-relaxed", 8.0, "dz = 0.5\n"),
    ] {
        let text = format!(
            r#"version = 1
seed = 5
[silo]
width = 16.0
thickness = {thickness}
height = 24.0
orifice = {{ type = "slot", width = 5.0 }}
[[model]]
preset = "{preset}"
{extra}[run]
drained = 100.0
"#
        );
        let scene = Scene::parse(&text, "made.toml", "made").unwrap();
        let silo = &scene.silo;
        let grid = MapGrid::new(silo, 1.0, None);
        let mut map = VelocityMap::new(silo, grid, 1);
        let mut own = PositionMap::new(grid);
        let mut model = driver::build_model(&scene.models[0]);
        let request = Request {
            needs: Needs::VELOCITY | Needs::MAP | Needs::TEMPERATURE,
            moves: map.request().moves,
            ..Request::default()
        };
        let mut rng = siloflow::rng::stream(5, 0, 0);
        model.setup(silo, &request, &mut rng).unwrap();
        map.start(&model.view());
        own.take(model.view().particles.unwrap());
        for _ in 0..80 {
            model.step(&mut rng).unwrap();
            let view = model.view();
            map.observe(&view);
            own.observe(view.particles.unwrap());
        }
        let table = map.finish(&model.view());
        // The bottom row beside the opening (cells wholly outside the slot), pooled: the
        // figure issue 33 quotes, printed for `--nocapture`.
        let beside = |row: &[String]| {
            let (x, z): (f64, f64) = (row[0].parse().unwrap(), row[2].parse().unwrap());
            z < 1.0 && (x - 8.0).abs() > 3.0
        };
        let (mut pooled_map, mut pooled_own, mut samples) = (0.0, 0.0, 0.0);
        for (k, row) in table.rows.iter().enumerate().filter(|(_, r)| beside(r)) {
            let n: f64 = row[3].parse().unwrap();
            pooled_map += n * row[5].parse::<f64>().unwrap();
            pooled_own += own.cells[k][2];
            samples += n;
        }
        eprintln!(
            "{preset}: bottom row beside the opening, v_z: map {:.4e}, positions {:.4e} d/step",
            pooled_map / samples,
            pooled_own / samples
        );
        let mut bottom_moving = 0;
        for (k, row) in table.rows.iter().enumerate() {
            let row: Vec<f64> = row.iter().map(|c| c.parse().unwrap()).collect();
            let [n, sx, sz] = own.cells[k];
            assert_eq!(row[3], n, "{preset}: samples of cell {k}");
            if n == 0.0 {
                continue;
            }
            let (vx, vz) = (sx / n, sz / n);
            assert!(
                (row[4] - vx).abs() < 1e-9 && (row[5] - vz).abs() < 1e-9,
                "{preset}: cell {k} at x {} z {}: map v_x {} v_z {}, positions {vx} {vz}",
                row[0],
                row[2],
                row[4],
                row[5]
            );
            bottom_moving += usize::from(row[2] < 1.0 && vz > 1e-3);
        }
        assert!(bottom_moving > 2, "{preset}: the bottom row barely moves");
    }
}

#[test]
fn a_steady_fields_map_is_masked_by_the_walls() {
    // The CKM in a 20 degree wedge from a 4 d slot (half-width 2 + z tan 20 about x = 12):
    // every cell whose centre lies outside the walls is NaN, every one inside finite (without
    // the mask the field's zero velocity filled them, and the map's figure drew the walls'
    // outside as flow at rest).
    let text = r#"version = 1
seed = 1
[silo]
shape = "wedge"
width = 24.0
height = 30.0
half_angle = 20.0
orifice = { type = "slot", width = 4.0 }
[[model]]
type = "ckm"
b = 1.0
tolerance = 1e-4
[[probe]]
type = "velocity_map"
cell = 2.0
[run]
drained = 3.0
"#;
    let scene = Scene::parse(text, "map.toml", "map").unwrap();
    let run = driver::run_model(&scene, 0, 1, false).unwrap();
    let map = rows(&run, "velocity_map");
    assert_eq!(map.len(), 12 * 15);
    let tan = 20f64.to_radians().tan();
    let (mut inside, mut outside) = (0, 0);
    for row in &map {
        let (x, z) = (row[0], row[2]);
        if (x - 12.0).abs() <= (2.0 + z * tan).min(12.0) {
            assert!(row[4].is_finite() && row[5].is_finite(), "{row:?}");
            inside += 1;
        } else {
            assert!(row[4].is_nan() && row[5].is_nan(), "{row:?}");
            outside += 1;
        }
    }
    assert!(inside > 50 && outside > 30, "{inside} {outside}");
}
