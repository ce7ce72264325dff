//! `siloflow compare`: every model of a scene on its one silo, run to the same drained volume
//! with only the probes the requested scores need, scored against a reference (another model,
//! literature values, or measured/DEM data) and written up as CSV series, SVG charts and a
//! Markdown report.
//!
//! Models and replicas run in parallel (rayon); each job draws from its own stream
//! (`rng::stream(seed, model, replica)`) and results are gathered in job order, so the output
//! is identical, bit for bit, whatever the number of threads.

use crate::driver::{self, ModelRun};
use crate::error::{Error, Result};
use crate::model::{Model, ParticleSet};
use crate::probe::profile::VelocityProfile;
use crate::probe::streamline::Streamlines;
use crate::probe::tracers::Tracers;
use crate::probe::{Probe, Table};
use crate::report::svg::{self, Chart, STYLES, Series};
use crate::scene::{ProbeSpec, Scene};
use nalgebra::Point3;
use rayon::prelude::*;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Snapshots of the diffusion window per run.
pub const DIFFUSION_SNAPSHOTS: usize = 8;

/// Literature reference values, with their sources.
pub const LITERATURE: [(&str, &str, f64, &str); 3] = [
    (
        "b",
        "",
        1.3,
        "kinematic b of 3 mm glass beads, quasi-2D silo: Choi's experiments, Bazant 2006",
    ),
    ("b_p_ratio", "", 0.0025, "b_p / b from DEM: Bazant 2006"),
    (
        "b_p_ratio",
        "experiment",
        0.0024,
        "b_p / b, Peclet number 321: Choi et al., PRL 2004",
    ),
];

/// One score of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Model name (or `data`, `literature`).
    pub model: String,
    /// Score name.
    pub score: String,
    /// Height (d) for per-height scores.
    pub height: Option<f64>,
    /// Value; NaN when the model does not predict it.
    pub value: f64,
    /// Half-width of the 95 % confidence interval over replicas, when there are 2 or more.
    pub ci95: Option<f64>,
    /// Unit, fit window, source, or "not predicted".
    pub note: String,
}

/// Everything a comparison produced.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// Scores.
    pub scores: Vec<Score>,
    /// Series behind every chart, as CSV tables.
    pub tables: Vec<Table>,
    /// Charts: file name and SVG text.
    pub charts: Vec<(String, String)>,
    /// The Markdown report.
    pub report: String,
    /// Per job: model index, replica, run summary.
    pub runs: Vec<(usize, usize, ModelRun)>,
}

impl Comparison {
    /// The value of `score` for `model` (at `height`), if scored.
    pub fn get(&self, model: &str, score: &str, height: Option<f64>) -> Option<&Score> {
        self.scores.iter().find(|s| {
            s.model == model
                && s.score == score
                && match (s.height, height) {
                    (Some(a), Some(b)) => (a - b).abs() < 1e-9,
                    (None, None) => true,
                    _ => false,
                }
        })
    }

    /// Bands of the scene that the scores break, one message each.
    pub fn band_violations(&self, scene: &Scene) -> Vec<String> {
        scene
            .compare
            .bands
            .iter()
            .filter_map(|b| {
                let found = self.get(&b.model, &b.score, b.height);
                let value = found.map_or(f64::NAN, |s| s.value);
                let ok = value.is_finite()
                    && b.min.is_none_or(|m| value >= m)
                    && b.max.is_none_or(|m| value <= m);
                (!ok).then(|| {
                    format!(
                        "{} {} at {:?}: {value} outside [{:?}, {:?}]",
                        b.model, b.score, b.height, b.min, b.max
                    )
                })
            })
            .collect()
    }
}

/// What one job measured.
struct JobOutcome {
    model: usize,
    replica: usize,
    run: ModelRun,
    /// Per requested height: flux-normalised bin values.
    profiles: Vec<(f64, Vec<(f64, f64)>)>,
    /// Per streamline seed: the paths followed from it (shifted to start at the seed).
    paths: Vec<Vec<Vec<Point3<f64>>>>,
    /// Final particles: (origin, position) of those never put back on top.
    particles: Vec<([f64; 3], [f64; 3])>,
    /// Diffusion snapshots of `(drop, dx)` (d).
    diffusion: Vec<Vec<(f64, f64)>>,
    /// CKM interface tracers at the end: (interface, x, z).
    interface_points: Vec<(usize, f64, f64)>,
    predicts_particles: bool,
    /// Whether the packing fills the slab in y (3D lattice), so interfaces are judged per y column.
    slab_columns: bool,
    /// The packing probe's rows: (quantity, drained, x, z, value).
    packing: Vec<PackingRow>,
}

/// A row of the packing probe's table: quantity, snapshot, drained volume, x (d), z (d), value.
type PackingRow = (String, usize, f64, f64, f64, f64);

/// Key width (d) for matching g(r) bins across replicas: below the probe's 0.02 d bins.
const G_KEY: f64 = 1e-3;

fn heights(scene: &Scene) -> (Vec<f64>, f64) {
    for p in &scene.probes {
        if let ProbeSpec::VelocityProfile { heights, bin } = p {
            return (heights.clone(), *bin);
        }
    }
    (Vec::new(), 1.0)
}

fn interface_seeds(scene: &Scene) -> Vec<(usize, Point3<f64>)> {
    let Some(layer) = scene.compare.layer_thickness else {
        return Vec::new();
    };
    let (w, y) = (
        scene.silo.width(),
        scene.silo.thickness().map_or(0.0, |t| t / 2.0),
    );
    let n = (scene.silo.height() / layer).floor() as usize;
    // Interface k lies between layers k and k + 1, at z = (k + 1) layer, as in `interfaces`.
    (0..n.saturating_sub(1))
        .flat_map(|k| {
            (0..=40).map(move |i| {
                (
                    k,
                    Point3::new(0.5 + (w - 1.0) * i as f64 / 40.0, y, (k + 1) as f64 * layer),
                )
            })
        })
        .collect()
}

fn parse_profiles(table: &Table) -> Vec<(f64, Vec<(f64, f64)>)> {
    let mut out: Vec<(f64, Vec<(f64, f64)>)> = Vec::new();
    for row in &table.rows {
        let v: Vec<f64> = row.iter().map(|c| c.parse().unwrap_or(f64::NAN)).collect();
        match out.iter_mut().find(|(h, _)| *h == v[0]) {
            Some((_, bins)) => bins.push((v[1], v[2])),
            None => out.push((v[0], vec![(v[1], v[2])])),
        }
    }
    out
}

fn parse_paths(table: &Table, seeds: usize) -> Vec<Vec<Point3<f64>>> {
    let mut paths = vec![Vec::new(); seeds];
    for row in &table.rows {
        let v: Vec<f64> = row.iter().map(|c| c.parse().unwrap_or(f64::NAN)).collect();
        paths[v[0] as usize].push(Point3::new(v[1], v[2], v[3]));
    }
    paths
}

fn run_one(
    scene: &Scene,
    model: usize,
    replica: usize,
    seed: u64,
    progress: bool,
) -> Result<JobOutcome> {
    let (hs, bin) = heights(scene);
    let mut probes: Vec<Box<dyn Probe>> = Vec::new();
    if !hs.is_empty() {
        probes.push(Box::new(VelocityProfile::new(
            hs,
            scene.silo.width(),
            scene.silo.thickness(),
            bin,
        )));
    }
    let seeds: Vec<Point3<f64>> = scene
        .compare
        .streamline_seeds
        .as_ref()
        .map_or(Vec::new(), |s| {
            s.iter()
                .map(|c| {
                    if c.len() == 2 {
                        Point3::new(c[0], 0.0, c[1])
                    } else {
                        Point3::new(c[0], c[1], c[2])
                    }
                })
                .collect()
        });
    let is_ckm = scene.models[model].kind() == "ckm";
    // A particle model follows the nine particles nearest a 3 x 3 grid (0.7 d apart, in x and
    // z) about each seed, so one replica already averages several paths; the CKM follows the
    // seed's own streamline.
    let offsets: &[(f64, f64)] = if is_ckm {
        &[(0.0, 0.0)]
    } else {
        &[
            (-0.7, -0.7),
            (0.0, -0.7),
            (0.7, -0.7),
            (-0.7, 0.0),
            (0.0, 0.0),
            (0.7, 0.0),
            (-0.7, 0.7),
            (0.0, 0.7),
            (0.7, 0.7),
        ]
    };
    let tracked: Vec<Point3<f64>> = seeds
        .iter()
        .flat_map(|s| {
            offsets
                .iter()
                .map(move |&(dx, dz)| Point3::new(s.x + dx, s.y, s.z + dz))
        })
        .collect();
    if !seeds.is_empty() {
        probes.push(Box::new(Streamlines::new(tracked.clone(), 1.0, 0.5)));
    }
    let interfaces = if is_ckm {
        interface_seeds(scene)
    } else {
        Vec::new()
    };
    let interface_offset = tracked.len();
    if !interfaces.is_empty() {
        probes.push(Box::new(Tracers::new(
            interfaces.iter().map(|s| s.1).collect(),
            u64::MAX,
        )));
    }
    if let (Some(d), false) = (&scene.compare.diffusion, is_ckm) {
        probes.push(Box::new(crate::probe::diffusion::Diffusion::new(
            d.x,
            d.z,
            scene.drained,
            DIFFUSION_SNAPSHOTS,
        )));
    }
    if let (Some(p), false) = (&scene.compare.packing, is_ckm) {
        // A triangular lattice in a slab is a packing of discs, measured as one.
        let discs = match &scene.models[model] {
            crate::scene::ModelConfig::Spot(c) => {
                matches!(c.packing, crate::models::spot::Packing::Lattice(k) if !k.is_3d())
            }
            crate::scene::ModelConfig::Void(c) => !c.lattice.is_3d(),
            crate::scene::ModelConfig::Ckm(_) => false,
        };
        probes.push(Box::new(crate::probe::packing::PackingProbe::new(
            crate::probe::packing::PackingBox {
                width: scene.silo.width(),
                thickness: if discs { None } else { scene.silo.thickness() },
            },
            scene.drained,
            p.snapshots,
            p.bin,
        )));
    }
    let label = if !is_ckm {
        format!("{}#{replica}", scene.models[model].name())
    } else {
        scene.models[model].name().to_string()
    };
    let bar = driver::progress_bar(scene, &label, progress);
    let (run, final_model): (ModelRun, Box<dyn Model>) =
        driver::run_job(scene, model, replica, seed, probes, &bar)?;
    let profiles = run
        .tables
        .iter()
        .find(|t| t.name == "profiles")
        .map_or(Vec::new(), parse_profiles);
    let per_seed = offsets.len();
    let all_paths = run
        .tables
        .iter()
        .find(|t| t.name == "streamlines")
        .map_or(Vec::new(), |t| parse_paths(t, tracked.len()));
    // Paths grouped by seed: the seed's followed particles, each shifted to start at the seed.
    let paths: Vec<Vec<Vec<Point3<f64>>>> = (0..seeds.len())
        .map(|s| {
            (0..per_seed)
                .filter_map(|k| all_paths.get(s * per_seed + k))
                .map(|p| {
                    let shift = p
                        .first()
                        .map_or(nalgebra::Vector3::zeros(), |start| seeds[s] - start);
                    p.iter().map(|q| q + shift).collect()
                })
                .collect()
        })
        .collect();
    let mut diffusion = vec![Vec::new(); DIFFUSION_SNAPSHOTS];
    if let Some(t) = run.tables.iter().find(|t| t.name == "diffusion_samples") {
        for row in &t.rows {
            let v: Vec<f64> = row.iter().map(|c| c.parse().unwrap_or(f64::NAN)).collect();
            if let Some(snapshot) = diffusion.get_mut(v[0] as usize) {
                snapshot.push((v[1], v[2]));
            }
        }
    }
    let view = final_model.view();
    let particles = view.particles.map_or(Vec::new(), |p: &dyn ParticleSet| {
        (0..p.count())
            .filter(|&id| p.returns(id) == 0)
            .filter_map(|id| {
                p.position(id)
                    .map(|now| (p.origin(id).coords.into(), now.coords.into()))
            })
            .collect()
    });
    let interface_points = view
        .tracers
        .iter()
        .filter(|t| t.seed >= interface_offset && !t.drained)
        .map(|t| {
            (
                interfaces[t.seed - interface_offset].0,
                t.position.x,
                t.position.z,
            )
        })
        .collect();
    let slab_columns = match &scene.models[model] {
        crate::scene::ModelConfig::Spot(c) => match c.packing {
            crate::models::spot::Packing::Lattice(kind) => kind.is_3d(),
            crate::models::spot::Packing::Random => scene.silo.is_3d(),
        },
        crate::scene::ModelConfig::Void(c) => c.lattice.is_3d(),
        crate::scene::ModelConfig::Ckm(_) => false,
    };
    let packing = run
        .tables
        .iter()
        .find(|t| t.name == "packing")
        .map_or(Vec::new(), |t| {
            t.rows
                .iter()
                .map(|r| {
                    let v = |k: usize| r[k].parse().unwrap_or(f64::NAN);
                    (
                        r[0].clone(),
                        r[1].parse().unwrap_or(0),
                        v(2),
                        v(3),
                        v(4),
                        v(5),
                    )
                })
                .collect()
        });
    Ok(JobOutcome {
        model,
        replica,
        predicts_particles: view.particles.is_some(),
        packing,
        run,
        profiles,
        paths,
        particles,
        diffusion,
        interface_points,
        slab_columns,
    })
}

/// Measured or DEM data to score the models against, read from a directory:
/// `profiles.csv` with columns `height,x,v` (d, d, any velocity unit: each height's profile is
/// normalised by its flux) and `diffusion.csv` with columns `drop,variance` (d, d^2: lateral
/// variance of tracer displacement against distance dropped). Either file may be absent.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReferenceData {
    /// Per height (d): `(x, v)` points, sorted by x.
    pub profiles: Vec<(f64, Vec<(f64, f64)>)>,
    /// `(drop, variance)` points.
    pub diffusion: Vec<(f64, f64)>,
}

fn read_columns(path: &Path, header: &[&str]) -> Result<Option<Vec<Vec<f64>>>> {
    if !path.exists() {
        return Ok(None);
    }
    let field = || format!("compare.reference_data ({})", path.display());
    let mut reader = csv::Reader::from_path(path).map_err(|e| Error::io(path, e.into()))?;
    let found: Vec<String> = reader
        .headers()
        .map_err(|e| Error::io(path, e.into()))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    if found != header {
        return Err(Error::Invalid(crate::error::InvalidField::new(
            field(),
            format!(
                "header must be {} (got {})",
                header.join(","),
                found.join(",")
            ),
        )));
    }
    let mut rows = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.map_err(|e| Error::io(path, e.into()))?;
        let values: std::result::Result<Vec<f64>, _> =
            record.iter().map(|v| v.trim().parse::<f64>()).collect();
        match values {
            Ok(v) if v.len() == header.len() && v.iter().all(|x| x.is_finite()) => rows.push(v),
            _ => {
                return Err(Error::Invalid(crate::error::InvalidField::new(
                    field(),
                    format!(
                        "line {}: expected {} finite numbers",
                        line + 2,
                        header.len()
                    ),
                )));
            }
        }
    }
    Ok(Some(rows))
}

impl ReferenceData {
    /// Reads the data directory `dir`.
    pub fn load(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(Error::Invalid(crate::error::InvalidField::new(
                "compare.reference_data",
                format!("{} is not a directory", dir.display()),
            )));
        }
        let mut data = ReferenceData::default();
        for row in
            read_columns(&dir.join("profiles.csv"), &["height", "x", "v"])?.unwrap_or_default()
        {
            match data
                .profiles
                .iter_mut()
                .find(|(h, _)| (*h - row[0]).abs() < 1e-9)
            {
                Some((_, points)) => points.push((row[1], row[2])),
                None => data.profiles.push((row[0], vec![(row[1], row[2])])),
            }
        }
        for (_, points) in &mut data.profiles {
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        data.diffusion = read_columns(&dir.join("diffusion.csv"), &["drop", "variance"])?
            .unwrap_or_default()
            .into_iter()
            .map(|r| (r[0], r[1]))
            .collect();
        Ok(data)
    }

    /// The profile at `height` on the bins of `like` (linear interpolation, zero outside the
    /// data), normalised to unit flux; `None` without data at that height.
    pub fn profile_on(&self, height: f64, like: &[(f64, f64)]) -> Option<Vec<(f64, f64)>> {
        let (_, points) = self
            .profiles
            .iter()
            .find(|(h, _)| (h - height).abs() < 1e-6)?;
        let at = |x: f64| -> f64 {
            let k = points.partition_point(|p| p.0 < x);
            if k == 0 || k == points.len() {
                return if k < points.len() && points[k].0 == x {
                    points[k].1
                } else {
                    0.0
                };
            }
            let (a, b) = (points[k - 1], points[k]);
            a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
        };
        let bins: Vec<(f64, f64)> = like.iter().map(|&(x, _)| (x, at(x))).collect();
        let width = if like.len() > 1 {
            like[1].0 - like[0].0
        } else {
            1.0
        };
        let flux: f64 = bins.iter().map(|b| b.1).sum::<f64>() * width;
        (flux > 0.0).then(|| bins.iter().map(|&(x, v)| (x, v / flux)).collect())
    }
}

/// Whether the orifice spans the whole floor, so the mean flow is uniform and has no b to fit.
fn plug_flow(scene: &Scene) -> bool {
    let (cx, _) = scene.silo.orifice().center();
    let half = scene.silo.orifice().half_x();
    cx - half <= 1e-9 && cx + half >= scene.silo.width() - 1e-9
}

/// Mean and 95 % half-width (Student t) of replica values; no interval for one replica.
pub fn mean_ci(values: &[f64]) -> (f64, Option<f64>) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, None);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let t = StudentsT::new(0.0, 1.0, n - 1.0)
        .expect("n > 1")
        .inverse_cdf(0.975);
    (mean, Some(t * (var / n).sqrt()))
}

/// Relative L2 distance between two flux-normalised profiles on the same bins.
pub fn profile_distance(a: &[(f64, f64)], b: &[(f64, f64)]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(p, q)| (p.1 - q.1).powi(2)).sum();
    let den: f64 = b.iter().map(|q| q.1 * q.1).sum();
    (num / den).sqrt()
}

/// Variance (d^2) of a flux-normalised profile about its mean.
pub fn profile_variance(bins: &[(f64, f64)]) -> f64 {
    let total: f64 = bins.iter().map(|b| b.1).sum();
    let mean = bins.iter().map(|b| b.0 * b.1).sum::<f64>() / total;
    bins.iter().map(|b| (b.0 - mean).powi(2) * b.1).sum::<f64>() / total
}

/// Least-squares line `y = slope x + intercept`.
pub fn fit_line(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (mx, my) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let slope = if sxx > 0.0 {
        points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx
    } else {
        f64::NAN
    };
    (slope, my - slope * mx)
}

/// b (d) per height and overall from profile variances: `sigma^2 = 2 b z + c` fitted over
/// all heights, then `b(h) = (sigma^2(h) - c) / (2 h)`.
pub fn b_from_variances(points: &[(f64, f64)]) -> (f64, Vec<f64>) {
    if points.len() < 2 {
        return (f64::NAN, vec![f64::NAN; points.len()]);
    }
    let (slope, c) = fit_line(points);
    (
        slope / 2.0,
        points.iter().map(|&(h, v)| (v - c) / (2.0 * h)).collect(),
    )
}

/// Lateral diffusion from snapshots of `(drop, dx)` (d) of the window's particles: within each
/// snapshot, particles are binned by drop (1 d bins, at least 10 particles) and each bin gives
/// a point (mean drop, variance of dx about the bin's mean); `b_p` (d) is half the slope of
/// the least-squares line through the points from a drop of `fit_from` on. Returns the points
/// `(drop, variance, count)` and `b_p`. The window should sit where the mean flow is near
/// uniform: converging streamlines bias the lateral steps (a void model's particle then steps
/// inward with probability p != 1/2 and spreads by 4p(1-p) of the uniform rate).
pub fn diffusion(snapshots: &[Vec<(f64, f64)>], fit_from: f64) -> (Vec<(f64, f64, usize)>, f64) {
    let mut points = Vec::new();
    for sample in snapshots {
        // (sum drop, sum dx, sum dx^2, count) per 1 d bin of drop.
        let mut bins: Vec<(f64, f64, f64, usize)> = Vec::new();
        for &(drop, dx) in sample.iter().filter(|s| s.0 >= 0.0) {
            let k = drop.floor() as usize;
            if bins.len() <= k {
                bins.resize(k + 1, (0.0, 0.0, 0.0, 0));
            }
            bins[k].0 += drop;
            bins[k].1 += dx;
            bins[k].2 += dx * dx;
            bins[k].3 += 1;
        }
        for b in bins.iter().filter(|b| b.3 >= 10) {
            let n = b.3 as f64;
            let mean = b.1 / n;
            points.push((b.0 / n, (b.2 / n - mean * mean) * n / (n - 1.0), b.3));
        }
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let fit: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.0 >= fit_from)
        .map(|p| (p.0, p.1))
        .collect();
    let b_p = if fit.len() >= 2 {
        fit_line(&fit).0 / 2.0
    } else {
        f64::NAN
    };
    (points, b_p)
}

/// The best separating height of two sets of heights: where the fewest lower ones lie above
/// and upper ones below. Returns the height and the squared distances of those misplaced.
fn separate(lower: &[f64], upper: &[f64]) -> (f64, Vec<f64>) {
    let mut all: Vec<(f64, bool)> = lower
        .iter()
        .map(|&z| (z, false))
        .chain(upper.iter().map(|&z| (z, true)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    // A split after position s puts [0, s) below; start with everything above (s = 0).
    let (mut wrong, mut best, mut best_split) = (lower.len(), lower.len(), 0);
    for (s, &(_, is_upper)) in all.iter().enumerate() {
        wrong = if is_upper { wrong + 1 } else { wrong - 1 };
        if wrong < best {
            (best, best_split) = (wrong, s + 1);
        }
    }
    let h = match best_split {
        0 => all[0].0,
        s if s == all.len() => all[s - 1].0,
        s => 0.5 * (all[s - 1].0 + all[s].0),
    };
    let misplaced = all
        .iter()
        .enumerate()
        .filter(|&(s, &(_, is_upper))| (s < best_split) == is_upper)
        .map(|(_, &(z, _))| (z - h).powi(2))
        .collect();
    (h, misplaced)
}

/// Per interface between layers k and k+1 (each `layer` d thick at the start): per 1 d column
/// in x (and in y, for 3D packings: the flow varies through a slab, so interfaces are judged
/// plane by plane), the interface height `h` and its thickness. `h` is where the two layers'
/// particles are best separated (fewest on the wrong side), found after removing the local
/// tilt (from the neighbouring columns' first estimates). The thickness is the RMS, over both
/// layers' particles in the column, of the distance from `h` of those on the wrong side: 0 for
/// a sharp interface however kinked or stretched, growing with mixing. Rows are
/// `(interface, x, h, thickness)`, averaged over the y columns.
pub fn interfaces(
    particles: &[([f64; 3], [f64; 3])],
    layer: f64,
    width: f64,
    thickness: f64,
) -> Vec<(usize, f64, f64, f64)> {
    let nx = width.ceil() as usize;
    let ny = (thickness.ceil() as usize).max(1);
    let layers = particles
        .iter()
        .map(|(o, _)| (o[2] / layer) as usize)
        .max()
        .unwrap_or(0)
        + 1;
    let column = |p: [f64; 3]| ((p[1] as usize).min(ny - 1), (p[0] as usize).min(nx - 1));
    // Particles `(x, z)` per layer, y column and x column.
    type Columns = Vec<Vec<Vec<(f64, f64)>>>;
    let mut cells: Vec<Columns> = vec![vec![vec![Vec::new(); nx]; ny]; layers];
    for &(o, p) in particles {
        let (j, i) = column(p);
        cells[(o[2] / layer) as usize][j][i].push((p[0], p[2]));
    }
    let zs = |v: &[(f64, f64)]| v.iter().map(|p| p.1).collect::<Vec<_>>();
    let mut out = Vec::new();
    for k in 0..layers.saturating_sub(1) {
        // Per x column: sums of h and thickness over the y columns that have both layers.
        let mut acc = vec![(0.0, 0.0, 0usize); nx];
        for (lo, up) in cells[k].iter().zip(&cells[k + 1]) {
            let usable = |i: usize| lo[i].len() >= 3 && up[i].len() >= 3;
            let first: Vec<Option<f64>> = (0..nx)
                .map(|i| usable(i).then(|| separate(&zs(&lo[i]), &zs(&up[i])).0))
                .collect();
            for i in 0..nx {
                let Some(h0) = first[i] else { continue };
                let left = if i > 0 { first[i - 1] } else { None };
                let right = first.get(i + 1).copied().flatten();
                let slope = match (left, right) {
                    (Some(l), Some(r)) => 0.5 * (r - l),
                    (Some(l), None) => h0 - l,
                    (None, Some(r)) => r - h0,
                    (None, None) => 0.0,
                };
                let centre = i as f64 + 0.5;
                let detrend = |v: &[(f64, f64)]| {
                    v.iter()
                        .map(|p| p.1 - slope * (p.0 - centre))
                        .collect::<Vec<_>>()
                };
                let (lower, upper) = (detrend(&lo[i]), detrend(&up[i]));
                let (h, misplaced) = separate(&lower, &upper);
                acc[i].0 += h;
                acc[i].1 +=
                    (misplaced.iter().sum::<f64>() / (lower.len() + upper.len()) as f64).sqrt();
                acc[i].2 += 1;
            }
        }
        for (i, a) in acc.iter().enumerate().filter(|(_, a)| a.2 > 0) {
            out.push((k, i as f64 + 0.5, a.0 / a.2 as f64, a.1 / a.2 as f64));
        }
    }
    out
}

/// Runs the comparison of `scene` with `seed` on `threads` threads (0: all cores).
pub fn compare(scene: &Scene, seed: u64, threads: usize, progress: bool) -> Result<Comparison> {
    let data = match &scene.reference_dir {
        Some(dir) => Some(ReferenceData::load(dir).map_err(|e| scene.attribute(e))?),
        None => None,
    };
    let replicas = scene.compare.replicas;
    let jobs: Vec<(usize, usize)> = (0..scene.models.len())
        .flat_map(|m| {
            let n = match scene.models[m].kind() {
                "ckm" => 1,
                _ => scene
                    .compare
                    .model_replicas
                    .get(scene.models[m].name())
                    .copied()
                    .unwrap_or(replicas),
            };
            (0..n).map(move |r| (m, r))
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Model {
            model: "compare".into(),
            message: e.to_string(),
        })?;
    let outcomes: Vec<JobOutcome> = pool.install(|| {
        jobs.par_iter()
            .map(|&(m, r)| run_one(scene, m, r, seed, progress))
            .collect::<Result<Vec<_>>>()
    })?;
    Ok(score(scene, outcomes, data.as_ref()))
}

fn score(scene: &Scene, outcomes: Vec<JobOutcome>, data: Option<&ReferenceData>) -> Comparison {
    let c = &scene.compare;
    let names: Vec<String> = scene.models.iter().map(|m| m.name().to_string()).collect();
    let reference = c.reference.clone().or_else(|| {
        scene
            .models
            .iter()
            .find(|m| m.kind() == "ckm")
            .map(|m| m.name().to_string())
    });
    let ref_index = reference
        .as_ref()
        .and_then(|r| names.iter().position(|n| n == r));
    let of = |m: usize| {
        outcomes
            .iter()
            .filter(move |o| o.model == m)
            .collect::<Vec<_>>()
    };
    let mean_profile = |m: usize, k: usize| -> Vec<(f64, f64)> {
        let jobs = of(m);
        let n = jobs.len() as f64;
        let mut acc = jobs[0].profiles[k].1.clone();
        for (i, bin) in acc.iter_mut().enumerate() {
            bin.1 = jobs.iter().map(|o| o.profiles[k].1[i].1).sum::<f64>() / n;
        }
        acc
    };
    let mut scores = Vec::new();
    let mut tables = Vec::new();
    let mut charts = Vec::new();
    let push = |scores: &mut Vec<Score>,
                model: &str,
                score: &str,
                height: Option<f64>,
                values: &[f64],
                note: &str| {
        let (value, ci95) = mean_ci(values);
        scores.push(Score {
            model: model.into(),
            score: score.into(),
            height,
            value,
            ci95,
            note: note.into(),
        });
    };
    let (hs, _) = heights(scene);
    // Mean flow.
    let mut profile_table = Table::new(
        "profiles",
        &[
            "model",
            "height [d]",
            "x [d]",
            "v_z / Q [1/d]",
            "ci95 [1/d]",
        ],
    );
    let mut b_fits = vec![f64::NAN; names.len()];
    for (k, &h) in hs.iter().enumerate() {
        let mut series = Vec::new();
        for (m, name) in names.iter().enumerate() {
            let mean = mean_profile(m, k);
            let jobs = of(m);
            for (i, bin) in mean.iter().enumerate() {
                let (_, ci) = mean_ci(
                    &jobs
                        .iter()
                        .map(|o| o.profiles[k].1[i].1)
                        .collect::<Vec<_>>(),
                );
                profile_table.rows.push(vec![
                    name.clone(),
                    h.to_string(),
                    bin.0.to_string(),
                    bin.1.to_string(),
                    ci.map_or(String::new(), |c| c.to_string()),
                ]);
            }
            let own_reference = c
                .model_references
                .get(name)
                .and_then(|r| names.iter().position(|n| n == r));
            let distances = |reference: &[(f64, f64)]| -> Vec<f64> {
                jobs.iter()
                    .map(|o| profile_distance(&o.profiles[k].1, reference))
                    .collect()
            };
            if let Some(r) = own_reference.or(ref_index).filter(|&r| r != m) {
                let values = distances(&mean_profile(r, k));
                push(
                    &mut scores,
                    name,
                    "mean_flow_l2",
                    Some(h),
                    &values,
                    &format!("relative L2 from {}", names[r]),
                );
            }
            if let Some(reference) = data.and_then(|d| d.profile_on(h, &mean)) {
                let values = distances(&reference);
                push(
                    &mut scores,
                    name,
                    "data_l2",
                    Some(h),
                    &values,
                    "relative L2 from the reference data",
                );
            }
            series.push(Series {
                label: name.clone(),
                points: mean,
                style: STYLES[m % STYLES.len()],
                markers_only: false,
            });
        }
        if let Some(reference) = data.and_then(|d| d.profile_on(h, &series[0].points)) {
            for bin in &reference {
                profile_table.rows.push(vec![
                    "data".into(),
                    h.to_string(),
                    bin.0.to_string(),
                    bin.1.to_string(),
                    String::new(),
                ]);
            }
            series.push(Series {
                label: "reference data".into(),
                points: reference,
                style: STYLES[5],
                markers_only: true,
            });
        }
        charts.push((
            format!("profile_{h}.svg"),
            Chart {
                title: format!("Flux-normalised v_z at z = {h} d"),
                x_label: "x [d]".into(),
                y_label: "v_z / Q [1/d]".into(),
                series,
                log_x: false,
                log_y: false,
            }
            .to_svg(),
        ));
    }
    if !hs.is_empty() {
        for (m, name) in names.iter().enumerate() {
            let jobs = of(m);
            let per_replica: Vec<(f64, Vec<f64>)> = jobs
                .iter()
                .map(|o| {
                    b_from_variances(
                        &o.profiles
                            .iter()
                            .map(|(h, bins)| (*h, profile_variance(bins)))
                            .collect::<Vec<_>>(),
                    )
                })
                .collect();
            let overall: Vec<f64> = per_replica.iter().map(|p| p.0).collect();
            push(
                &mut scores,
                name,
                "b_fit",
                None,
                &overall,
                "d, sigma^2 = 2 b z + c over all heights",
            );
            b_fits[m] = mean_ci(&overall).0;
            for (k, &h) in hs.iter().enumerate() {
                let values: Vec<f64> = per_replica.iter().map(|p| p.1[k]).collect();
                push(
                    &mut scores,
                    name,
                    "b_fit",
                    Some(h),
                    &values,
                    "d, (sigma^2(h) - c) / 2h",
                );
            }
        }
    }
    tables.push(profile_table);
    // Diffusivity.
    if let Some(d) = &c.diffusion {
        let mut table = Table::new(
            "diffusion",
            &["model", "replica", "drop [d]", "var x [d^2]", "particles"],
        );
        let mut series = Vec::new();
        for (m, name) in names.iter().enumerate() {
            let jobs = of(m);
            if !jobs[0].predicts_particles {
                scores.push(Score {
                    model: name.clone(),
                    score: "b_p".into(),
                    height: None,
                    value: f64::NAN,
                    ci95: None,
                    note: "not predicted (no particle diffusion in a continuum model)".into(),
                });
                scores.push(Score {
                    model: name.clone(),
                    score: "b_p_ratio".into(),
                    height: None,
                    value: f64::NAN,
                    ci95: None,
                    note: "not predicted".into(),
                });
                continue;
            }
            // Pool the replicas (statistically identical, same starting packing) for the fit;
            // the interval is the jackknife's over replicas.
            let pooled = |skip: Option<usize>| -> Vec<Vec<(f64, f64)>> {
                (0..DIFFUSION_SNAPSHOTS)
                    .map(|k| {
                        jobs.iter()
                            .filter(|o| Some(o.replica) != skip)
                            .flat_map(|o| o.diffusion[k].iter().copied())
                            .collect()
                    })
                    .collect()
            };
            let (bins, b_p) = diffusion(&pooled(None), d.fit_from);
            for b in &bins {
                table.rows.push(vec![
                    name.clone(),
                    "all".into(),
                    b.0.to_string(),
                    b.1.to_string(),
                    b.2.to_string(),
                ]);
            }
            series.push(Series {
                label: name.clone(),
                points: bins.iter().map(|b| (b.0, b.1)).collect(),
                style: STYLES[m % STYLES.len()],
                markers_only: true,
            });
            series.push(Series {
                label: format!("{name} fit, b_p = {b_p:.4} d"),
                points: bins
                    .iter()
                    .filter(|b| b.0 >= d.fit_from)
                    .map(|b| (b.0, 2.0 * b_p * b.0))
                    .collect(),
                style: STYLES[m % STYLES.len()],
                markers_only: false,
            });
            let ci = (jobs.len() > 1).then(|| {
                let leave_one_out: Vec<f64> = jobs
                    .iter()
                    .map(|o| diffusion(&pooled(Some(o.replica)), d.fit_from).1)
                    .collect();
                let n = leave_one_out.len() as f64;
                let mean = leave_one_out.iter().sum::<f64>() / n;
                1.96 * ((n - 1.0) / n
                    * leave_one_out
                        .iter()
                        .map(|v| (v - mean).powi(2))
                        .sum::<f64>())
                .sqrt()
            });
            let window = format!(
                "d; particles from x in {:?}, z in {:?} d, all replicas pooled; fit of var x = 2 b_p drop + c from a drop of {} d; 95 % jackknife interval",
                d.x, d.z, d.fit_from
            );
            scores.push(Score {
                model: name.clone(),
                score: "b_p".into(),
                height: None,
                value: b_p,
                ci95: ci,
                note: window,
            });
            // b from the mean flow where it can be fitted; in plug flow (no profile to fit)
            // the model's own parameter.
            let (b, which) = if b_fits[m].is_finite()
                && b_fits[m] > 0.0
                && hs.len() >= 2
                && c.diffusion.is_some()
                && !plug_flow(scene)
            {
                (b_fits[m], "the model's b fitted from its mean flow")
            } else {
                (
                    scene.models[m].nominal_b(),
                    "the model's nominal b (its parameter: no converging flow to fit)",
                )
            };
            scores.push(Score {
                model: name.clone(),
                score: "b_p_ratio".into(),
                height: None,
                value: b_p / b,
                ci95: ci.map(|c| c / b),
                note: format!("b_p over {which}, {b:.4} d"),
            });
        }
        tables.push(table);
        charts.push((
            "diffusion.svg".into(),
            Chart {
                title: "Lateral variance against distance dropped".into(),
                x_label: "drop [d]".into(),
                y_label: "var x [d^2]".into(),
                series,
                log_x: false,
                log_y: false,
            }
            .to_svg(),
        ));
    }
    // Mixing.
    if let Some(layer) = c.layer_thickness {
        let mut table = Table::new(
            "interfaces",
            &[
                "model",
                "replica",
                "interface",
                "x [d]",
                "height [d]",
                "thickness [d]",
            ],
        );
        let mut panels = Vec::new();
        for (m, name) in names.iter().enumerate() {
            let jobs = of(m);
            if !jobs[0].predicts_particles {
                // The CKM advects sharp interfaces: shape predicted, thickness zero by construction.
                let o = &jobs[0];
                for &(k, x, z) in &o.interface_points {
                    table.rows.push(vec![
                        name.clone(),
                        "0".into(),
                        k.to_string(),
                        x.to_string(),
                        z.to_string(),
                        String::new(),
                    ]);
                }
                panels.push((
                    name.clone(),
                    o.interface_points
                        .iter()
                        .map(|&(k, x, z)| (x, z, k))
                        .collect::<Vec<_>>(),
                ));
                scores.push(Score {
                    model: name.clone(),
                    score: "interface_thickness".into(),
                    height: None,
                    value: f64::NAN,
                    ci95: None,
                    note: "not predicted (advected interfaces stay sharp)".into(),
                });
                continue;
            }
            let (mut thick, mut clear) = (Vec::new(), Vec::new());
            for o in &jobs {
                let rows = interfaces(
                    &o.particles,
                    layer,
                    scene.silo.width(),
                    if o.slab_columns {
                        scene.silo.thickness().unwrap_or(1.0)
                    } else {
                        1.0
                    },
                );
                for r in &rows {
                    table.rows.push(vec![
                        name.clone(),
                        o.replica.to_string(),
                        r.0.to_string(),
                        r.1.to_string(),
                        r.2.to_string(),
                        r.3.to_string(),
                    ]);
                }
                let mut per_interface: Vec<(usize, f64, usize)> = Vec::new();
                for r in &rows {
                    match per_interface.iter_mut().find(|p| p.0 == r.0) {
                        Some(p) => {
                            p.1 += r.3;
                            p.2 += 1;
                        }
                        None => per_interface.push((r.0, r.3, 1)),
                    }
                }
                let means: Vec<f64> = per_interface.iter().map(|p| p.1 / p.2 as f64).collect();
                // No column held enough of two layers: nothing was measured, so no number.
                if means.is_empty() {
                    thick.push(f64::NAN);
                    clear.push(f64::NAN);
                    continue;
                }
                thick.push(means.iter().sum::<f64>() / means.len() as f64);
                // An interface is distinguishable while even its most mixed column is thinner
                // than half a layer.
                let worst = |k: usize| {
                    rows.iter()
                        .filter(|r| r.0 == k)
                        .map(|r| r.3)
                        .fold(0.0, f64::max)
                };
                clear.push(
                    per_interface
                        .iter()
                        .filter(|p| worst(p.0) < 0.5 * layer)
                        .count() as f64
                        / per_interface.len() as f64,
                );
                if o.replica == 0 {
                    // A slab is drawn as seen through its front wall: the particles against it.
                    let front = |p: &[f64; 3]| !o.slab_columns || p[1] < 1.0;
                    panels.push((
                        name.clone(),
                        o.particles
                            .iter()
                            .filter(|(_, p)| front(p))
                            .map(|(o, p)| (p[0], p[2], (o[2] / layer) as usize))
                            .collect(),
                    ));
                }
            }
            push(
                &mut scores,
                name,
                "interface_thickness",
                None,
                &thick,
                "d, mean over interfaces and 1 d bins of the RMS wrong-side distance from the interface",
            );
            push(
                &mut scores,
                name,
                "layers_distinguishable",
                None,
                &clear,
                &format!(
                    "fraction of interfaces thinner than {} d in every column",
                    0.5 * layer
                ),
            );
        }
        tables.push(table);
        let mut picture = Table::new("layers", &["model", "x [d]", "z [d]", "layer"]);
        for (name, points) in &panels {
            for &(x, z, layer) in points {
                picture.rows.push(vec![
                    name.clone(),
                    x.to_string(),
                    z.to_string(),
                    layer.to_string(),
                ]);
            }
        }
        tables.push(picture);
        charts.push((
            "layers.svg".into(),
            svg::layer_panels(
                &format!(
                    "Coloured {layer} d layers after {} particle volumes drained",
                    scene.drained
                ),
                scene.silo.width(),
                scene.silo.height(),
                &panels,
            ),
        ));
    }
    if let Some(p) = &c.packing {
        score_packing(
            scene,
            p,
            &names,
            &outcomes,
            &mut scores,
            &mut tables,
            &mut charts,
        );
    }
    // Streamlines.
    if let Some(seeds) = &c.streamline_seeds {
        let mut table = Table::new("streamlines", &["model", "seed", "z [d]", "mean x [d]"]);
        let mut series = Vec::new();
        let (xh, _) = scene.silo.orifice().center();
        let levels = |z0: f64| -> Vec<f64> {
            (1..)
                .map(|k| z0 - k as f64)
                .take_while(|&z| z >= 1.0)
                .collect()
        };
        let crossing = |path: &[Point3<f64>], z: f64| -> Option<f64> {
            path.windows(2)
                .find(|w| w[0].z >= z && w[1].z < z)
                .map(|w| w[0].x + (w[1].x - w[0].x) * (w[0].z - z) / (w[0].z - w[1].z))
        };
        let mean_paths = |m: usize| -> Vec<Vec<(f64, f64)>> {
            let jobs = of(m);
            (0..seeds.len())
                .map(|s| {
                    let z0 = *seeds[s].last().expect("seed has z");
                    levels(z0)
                        .into_iter()
                        .filter_map(|z| {
                            let xs: Vec<f64> = jobs
                                .iter()
                                .flat_map(|o| o.paths[s].iter().filter_map(|p| crossing(p, z)))
                                .collect();
                            (!xs.is_empty()).then(|| (z, xs.iter().sum::<f64>() / xs.len() as f64))
                        })
                        .collect()
                })
                .collect()
        };
        for (m, name) in names.iter().enumerate() {
            let paths = mean_paths(m);
            let reference_index = c
                .model_references
                .get(name)
                .and_then(|r| names.iter().position(|n| n == r))
                .or(ref_index)
                .filter(|&r| r != m);
            let reference_paths = reference_index.map(mean_paths);
            let (mut distance, mut parabola) = (Vec::new(), Vec::new());
            for (s, path) in paths.iter().enumerate() {
                for &(z, x) in path {
                    table.rows.push(vec![
                        name.clone(),
                        s.to_string(),
                        z.to_string(),
                        x.to_string(),
                    ]);
                }
                let consts: Vec<f64> = path.iter().map(|&(z, x)| (x - xh).powi(2) / z).collect();
                // A seed on the centreline has no parabola to fit (x = x_h all the way down).
                let off_centre = path.first().is_some_and(|&(_, x)| (x - xh).abs() >= 1.0);
                if consts.len() > 2 && off_centre {
                    let (mean, _) = mean_ci(&consts);
                    let sd = (consts.iter().map(|c| (c - mean).powi(2)).sum::<f64>()
                        / consts.len() as f64)
                        .sqrt();
                    parabola.push(sd / mean);
                }
                if let Some(refs) = &reference_paths {
                    let d: Vec<f64> = path
                        .iter()
                        .filter_map(|&(z, x)| {
                            refs[s]
                                .iter()
                                .find(|p| (p.0 - z).abs() < 1e-9)
                                .map(|p| (x - p.1).abs())
                        })
                        .collect();
                    if !d.is_empty() {
                        distance.push(d.iter().sum::<f64>() / d.len() as f64);
                    }
                }
                series.push(Series {
                    label: if s == 0 { name.clone() } else { String::new() },
                    points: path.iter().map(|&(z, x)| (x, z)).collect(),
                    style: STYLES[m % STYLES.len()],
                    markers_only: false,
                });
            }
            if !parabola.is_empty() {
                let (v, _) = mean_ci(&parabola);
                scores.push(Score {
                    model: name.clone(),
                    score: "parabola_spread".into(),
                    height: None,
                    value: v,
                    ci95: None,
                    note:
                        "relative spread of (x - x_h)^2 / z along the mean paths (0 for a parabola)"
                            .into(),
                });
            }
            if !distance.is_empty() {
                let (v, _) = mean_ci(&distance);
                scores.push(Score {
                    model: name.clone(),
                    score: "streamline_distance".into(),
                    height: None,
                    value: v,
                    ci95: None,
                    note: format!(
                        "d, mean |x - x_ref| along the paths, reference {}",
                        reference_index.map_or(String::new(), |r| names[r].clone())
                    ),
                });
            }
        }
        series.retain(|s| !s.points.is_empty());
        tables.push(table);
        charts.push((
            "streamlines.svg".into(),
            Chart {
                title: "Mean tracer paths from common seeds".into(),
                x_label: "x [d]".into(),
                y_label: "z [d]".into(),
                series,
                log_x: false,
                log_y: false,
            }
            .to_svg(),
        ));
    }
    if let Some(d) = data {
        let variances: Vec<(f64, f64)> = hs
            .iter()
            .filter_map(|&h| {
                let like: Vec<(f64, f64)> = outcomes
                    .first()?
                    .profiles
                    .iter()
                    .find(|p| p.0 == h)?
                    .1
                    .clone();
                d.profile_on(h, &like).map(|p| (h, profile_variance(&p)))
            })
            .collect();
        if variances.len() >= 2 {
            scores.push(Score {
                model: "data".into(),
                score: "b_fit".into(),
                height: None,
                value: b_from_variances(&variances).0,
                ci95: None,
                note: "d, from the reference data's profiles".into(),
            });
        }
        let from = c.diffusion.as_ref().map_or(1.0, |w| w.fit_from);
        let fit: Vec<(f64, f64)> = d
            .diffusion
            .iter()
            .copied()
            .filter(|p| p.0 >= from)
            .collect();
        if fit.len() >= 2 {
            scores.push(Score {
                model: "data".into(),
                score: "b_p".into(),
                height: None,
                value: fit_line(&fit).0 / 2.0,
                ci95: None,
                note: format!("d, from the reference data, fit from a drop of {from} d"),
            });
        }
    }
    // Cost.
    for (m, name) in names.iter().enumerate() {
        let jobs = of(m);
        let cpu: f64 = jobs.iter().map(|o| o.run.cpu_seconds).sum();
        let work = jobs.iter().fold(String::new(), |acc, o| {
            let w: Vec<String> = o
                .run
                .work
                .entries()
                .iter()
                .filter(|e| e.1 > 0)
                .map(|e| format!("{} {}", e.0, e.1))
                .collect();
            if acc.is_empty() { w.join(", ") } else { acc }
        });
        scores.push(Score {
            model: name.clone(),
            score: "cpu_seconds".into(),
            height: None,
            value: cpu,
            ci95: None,
            note: format!("all {} replica(s); replica 0: {work}", jobs.len()),
        });
    }
    for (score, variant, value, source) in LITERATURE {
        scores.push(Score {
            model: if variant.is_empty() {
                "literature".into()
            } else {
                format!("literature ({variant})")
            },
            score: score.into(),
            height: None,
            value,
            ci95: None,
            note: source.into(),
        });
    }
    let mut score_table = Table::new(
        "scores",
        &["model", "score", "height [d]", "value", "ci95", "note"],
    );
    for s in &scores {
        score_table.rows.push(vec![
            s.model.clone(),
            s.score.clone(),
            s.height.map_or(String::new(), |h| h.to_string()),
            s.value.to_string(),
            s.ci95.map_or(String::new(), |c| c.to_string()),
            s.note.clone(),
        ]);
    }
    tables.insert(0, score_table);
    let runs = outcomes
        .into_iter()
        .map(|o| (o.model, o.replica, o.run))
        .collect();
    let mut comparison = Comparison {
        scores,
        tables,
        charts,
        report: String::new(),
        runs,
    };
    comparison.report = report(scene, &comparison);
    comparison
}

/// Packing badness reported by Rycroft et al. 2010 for their spot model and DEM.
pub const PACKING_LITERATURE: [(&str, f64, &str); 4] = [
    (
        "none",
        0.50,
        "spot model without relaxation: Rycroft et al. 2010",
    ),
    (
        "1 in 10",
        0.008,
        "spot model relaxed after 1 in 10 moves: Rycroft et al. 2010",
    ),
    (
        "every move",
        0.0011,
        "spot model relaxed after every move: Rycroft et al. 2010",
    ),
    ("DEM", 0.0037, "DEM of the same silo: Rycroft et al. 2010"),
];

/// Packing scores, series and pictures: B, close pairs, neighbours kept and the interior solid
/// fraction at the end (and at the start), their course against drained volume, g(r) and the
/// solid-fraction maps at the start and the end, averaged over replicas (snapshots are matched
/// by their order).
fn score_packing(
    scene: &Scene,
    spec: &crate::scene::PackingSpec,
    names: &[String],
    outcomes: &[JobOutcome],
    scores: &mut Vec<Score>,
    tables: &mut Vec<Table>,
    charts: &mut Vec<(String, String)>,
) {
    let mut series_table = Table::new(
        "packing_series",
        &["model", "quantity", "drained [V_p]", "value", "ci95"],
    );
    let mut g_table = Table::new("g_r", &["model", "stage", "r [d]", "g"]);
    let mut map_table = Table::new(
        "solid_fraction_map",
        &["model", "stage", "x [d]", "z [d]", "solid fraction"],
    );
    let mut badness_series = Vec::new();
    let mut g_series = Vec::new();
    let mut panels = Vec::new();
    // The probe's map cells tile the width as the velocity grid does.
    let nx = (scene.silo.width() / spec.bin).round().max(1.0) as usize;
    let cell = scene.silo.width() / nx as f64;
    let end = spec.snapshots;
    for (m, name) in names.iter().enumerate() {
        let jobs: Vec<&JobOutcome> = outcomes
            .iter()
            .filter(|o| o.model == m && !o.packing.is_empty())
            .collect();
        if jobs.is_empty() {
            continue;
        }
        // Snapshots are matched across replicas by their index (a replica that stopped early or
        // skipped a due point lacks some); the start (0) and the end (`end`) every run has.
        for quantity in ["badness", "close_pairs", "kept", "solid_fraction"] {
            let per_job: Vec<BTreeMap<usize, (f64, f64)>> = jobs
                .iter()
                .map(|j| {
                    j.packing
                        .iter()
                        .filter(|r| r.0 == quantity)
                        .map(|r| (r.1, (r.2, r.5)))
                        .collect()
                })
                .collect();
            let mut points = Vec::new();
            for &k in per_job[0].keys() {
                let Some(at): Option<Vec<(f64, f64)>> =
                    per_job.iter().map(|s| s.get(&k).copied()).collect()
                else {
                    continue;
                };
                let values: Vec<f64> = at.iter().map(|a| a.1).collect();
                let drained = at.iter().map(|a| a.0).sum::<f64>() / at.len() as f64;
                let (mean, ci) = mean_ci(&values);
                series_table.rows.push(vec![
                    name.clone(),
                    quantity.into(),
                    drained.to_string(),
                    mean.to_string(),
                    ci.map_or(String::new(), |c| c.to_string()),
                ]);
                points.push((drained, mean));
                let note = match quantity {
                    "badness" => "B = (1/p) sum of (overlap / d)^2 over overlapping pairs",
                    "close_pairs" => "pairs closer than 0.99 d per particle",
                    "kept" => {
                        "fraction of the start's neighbour pairs (closer than 1.2 d) still closer than 1.2 d"
                    }
                    _ => {
                        "solid fraction 2 d or more from the walls, the floor and the free surface (column by column)"
                    }
                };
                let score = match k {
                    0 if quantity != "kept" => format!("{quantity}_start"),
                    k if k == end => quantity.to_string(),
                    _ => continue,
                };
                scores.push(Score {
                    model: name.clone(),
                    score,
                    height: None,
                    value: mean,
                    ci95: ci,
                    note: format!("{note}; at {drained:.0} V_p drained"),
                });
            }
            if quantity == "badness" {
                badness_series.push(Series {
                    label: name.clone(),
                    points: points.iter().map(|&(d, b)| (d, b.max(1e-12))).collect(),
                    style: svg::STYLES[m % svg::STYLES.len()],
                    markers_only: false,
                });
            }
        }
        // g(r) and maps at the start and the end: replica means keyed by the bin (r) or the
        // cell (x, z); a map cell a replica lacks lies above its packing, so counts as empty.
        for (stage, index) in [("start", 0), ("end", end)] {
            let key = |v: f64, width: f64| (v / width).floor() as i64;
            let average = |quantity: &str, missing_is_zero: bool| -> Vec<(f64, f64, f64)> {
                let mut sums: BTreeMap<(i64, i64), (f64, f64, f64, usize)> = BTreeMap::new();
                for job in &jobs {
                    for r in job
                        .packing
                        .iter()
                        .filter(|r| r.0 == quantity && r.1 == index)
                    {
                        let k = (
                            key(r.3, G_KEY),
                            if r.4.is_nan() { 0 } else { key(r.4, cell) },
                        );
                        let e = sums.entry(k).or_insert((r.3, r.4, 0.0, 0));
                        e.2 += r.5;
                        e.3 += 1;
                    }
                }
                sums.into_values()
                    .map(|(x, z, sum, n)| {
                        let over = if missing_is_zero { jobs.len() } else { n };
                        (x, z, sum / over as f64)
                    })
                    .collect()
            };
            let g = average("g", false);
            for &(r, _, v) in &g {
                g_table.rows.push(vec![
                    name.clone(),
                    stage.into(),
                    r.to_string(),
                    v.to_string(),
                ]);
            }
            if index == end {
                // No bin: no centre was far enough from walls and surface to measure g.
                let below: Vec<f64> = g
                    .iter()
                    .filter(|p| p.0 < crate::probe::packing::CLOSE_PAIR)
                    .map(|p| p.2)
                    .collect();
                let (value, note) = if below.is_empty() {
                    (
                        f64::NAN,
                        "not measured: no particle 3.5 d from the walls, floor and surface",
                    )
                } else {
                    (
                        below.iter().copied().fold(0.0, f64::max),
                        "largest g(r) of the 0.02 d bins below 0.99 d, replica mean, at the end",
                    )
                };
                scores.push(Score {
                    model: name.clone(),
                    score: "g_max_below_0.99".into(),
                    height: None,
                    value,
                    ci95: None,
                    note: note.into(),
                });
            }
            if index == end || m == 0 {
                g_series.push(Series {
                    label: format!("{name}, {stage}"),
                    points: g.iter().map(|p| (p.0, p.2)).collect(),
                    style: if index == end {
                        svg::STYLES[m % svg::STYLES.len()]
                    } else {
                        svg::STYLES[svg::STYLES.len() - 1]
                    },
                    markers_only: false,
                });
            }
            let map = average("phi", true);
            for &(x, z, v) in &map {
                map_table.rows.push(vec![
                    name.clone(),
                    stage.into(),
                    x.to_string(),
                    z.to_string(),
                    v.to_string(),
                ]);
            }
            if index == end || m == 0 {
                // Row-major from the floor up, as the panels want it.
                let nz = map
                    .iter()
                    .map(|p| key(p.1, cell) + 1)
                    .max()
                    .unwrap_or(0)
                    .max(0) as usize;
                let mut values = vec![f64::NAN; nx * nz];
                for &(x, z, v) in &map {
                    let (ix, iz) = (key(x, cell), key(z, cell));
                    if (0..nx as i64).contains(&ix) && iz >= 0 {
                        values[iz as usize * nx + ix as usize] = v;
                    }
                }
                panels.push(svg::HeatPanel {
                    title: format!("{name}, {stage}"),
                    nx,
                    bin: cell,
                    values,
                });
            }
        }
    }
    for (variant, value, source) in PACKING_LITERATURE {
        scores.push(Score {
            model: format!("literature ({variant})"),
            score: "badness".into(),
            height: None,
            value,
            ci95: None,
            note: source.into(),
        });
    }
    let mut badness_chart = Chart {
        title: "Packing badness B against drained volume".into(),
        x_label: "drained volume [particle volumes]".into(),
        y_label: "B = (1/p) sum (delta / d)^2".into(),
        series: badness_series,
        log_x: false,
        log_y: true,
    };
    for (k, (variant, value, _)) in PACKING_LITERATURE.iter().enumerate() {
        badness_chart.series.push(Series {
            label: format!("Rycroft 2010: {variant}"),
            points: vec![(scene.drained * 0.5, *value), (scene.drained, *value)],
            style: svg::Style {
                marker: 0,
                ..svg::STYLES[(k + 2) % svg::STYLES.len()]
            },
            markers_only: false,
        });
    }
    charts.push(("badness.svg".into(), badness_chart.to_svg()));
    charts.push((
        "g_r.svg".into(),
        Chart {
            title: "Radial distribution function".into(),
            x_label: "r [d]".into(),
            y_label: "g(r)".into(),
            series: g_series,
            log_x: false,
            log_y: false,
        }
        .to_svg(),
    ));
    charts.push((
        "solid_fraction.svg".into(),
        svg::heat_panels(
            &format!(
                "Solid fraction on {} d cells, averaged through the thickness, at the start and after {} V_p drained",
                spec.bin, scene.drained
            ),
            scene.silo.width(),
            scene.silo.height(),
            &panels,
            (0.3, 0.75),
            "solid fraction",
        ),
    ));
    tables.push(series_table);
    tables.push(g_table);
    tables.push(map_table);
}

fn report(scene: &Scene, c: &Comparison) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# siloflow comparison: {}\n", scene.name);
    let _ = writeln!(
        md,
        "Silo {} d wide{}, {} d high; every model run to {} particle volumes drained; {} replica(s) per stochastic model, 95 % intervals from their spread (Student t).\n",
        scene.silo.width(),
        scene
            .silo
            .thickness()
            .map_or(String::new(), |t| format!(", {t} d thick")),
        scene.silo.height(),
        scene.drained,
        scene.compare.replicas
    );
    let _ = writeln!(
        md,
        "## Scores\n\n| model | score | height [d] | value | 95 % CI | note |\n|---|---|---|---|---|---|"
    );
    for s in &c.scores {
        let value = match (s.value.is_nan(), s.note.starts_with("not predicted")) {
            (true, true) => "not predicted".to_string(),
            (true, false) => "not measured".to_string(),
            _ => format!("{:.5}", s.value),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {value} | {} | {} |",
            s.model,
            s.score,
            s.height.map_or(String::new(), |h| h.to_string()),
            s.ci95.map_or(String::new(), |v| format!("+- {v:.5}")),
            s.note
        );
    }
    let violations = c.band_violations(scene);
    if !scene.compare.bands.is_empty() {
        let _ = writeln!(
            md,
            "\n## Bands\n\n{} of {} bands hold.{}",
            scene.compare.bands.len() - violations.len(),
            scene.compare.bands.len(),
            violations
                .iter()
                .map(|v| format!("\n- outside: {v}"))
                .collect::<String>()
        );
    }
    let _ = writeln!(md, "\n## Figures\n");
    for (file, _) in &c.charts {
        let _ = writeln!(
            md,
            "![{file}]({file}) (also as [PNG]({}))\n",
            file.replace(".svg", ".png")
        );
    }
    let _ = writeln!(
        md,
        "Every plotted series is in a CSV beside this report: {}.\n",
        c.tables
            .iter()
            .map(|t| format!("`{}.csv`", t.name))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let short: Vec<String> = c
        .runs
        .iter()
        .filter(|(_, _, run)| run.drained < scene.drained)
        .map(|(m, r, run)| {
            format!(
                "{} (replica {r}) stopped {:?} at {} V_p",
                scene.models[*m].name(),
                run.stop,
                run.drained
            )
        })
        .collect();
    if !short.is_empty() {
        let _ = writeln!(
            md,
            "**Not every model reached the drained volume, so these scores compare unequal drainage:** {}.\n",
            short.join("; ")
        );
    }
    let _ = writeln!(md, "## Models\n");
    for (m, r, run) in &c.runs {
        let _ = writeln!(
            md,
            "- {} (replica {r}): {}; drained {} V_p, {:.2} CPU s",
            scene.models[*m].name(),
            run.description,
            run.drained,
            run.cpu_seconds
        );
    }
    md
}

/// Writes scores, series, charts and report to `base/<scene name>/`, atomically.
pub fn write(scene: &Scene, seed: u64, c: &Comparison, base: &Path) -> Result<PathBuf> {
    let runs: Vec<ModelRun> = c.runs.iter().map(|(_, _, r)| r.clone()).collect();
    let mut files: Vec<(String, String)> = c.charts.clone();
    files.push(("report.md".into(), c.report.clone()));
    driver::write_directory(scene, base, |dir| {
        let mut names = Vec::new();
        for t in &c.tables {
            let file = format!("{}.csv", t.name);
            driver::write_csv(&dir.join(&file), t)?;
            names.push(file);
        }
        for (file, text) in &files {
            let path = dir.join(file);
            std::fs::write(&path, text).map_err(|e| Error::io(&path, e))?;
            names.push(file.clone());
        }
        let renderer = crate::report::png::Renderer::new();
        for (file, svg) in &c.charts {
            let png = file.replace(".svg", ".png");
            let path = dir.join(&png);
            let bytes = renderer
                .render(svg)
                .map_err(|e| Error::io(&path, std::io::Error::other(e)))?;
            std::fs::write(&path, bytes).map_err(|e| Error::io(&path, e))?;
            names.push(png);
        }
        let path = dir.join("manifest.toml");
        std::fs::write(&path, driver::manifest(scene, seed, &runs, &names))
            .map_err(|e| Error::io(&path, e))
    })
}
