//! The DEM model on dumps written here with known motion: a lattice of particles sliding
//! down in columns, each column at its own known speed, refilled on top in the three ways DEM
//! runs refill (moved up with the same id, deleted and inserted with a new id, left below the
//! floor for a snapshot first). From it: the flux-normalised profile (each column's speed over
//! the sum), the drained count step by step, zero drift-free diffusion and sharp layers, the
//! same `compare` from a plain file, a gzipped one and a glob of files, and the shipped sample
//! (`tests/data/dem-small/`) as the generator writes it (`SILOFLOW_BLESS=1` rewrites it).

use flate2::Compression;
use flate2::read::MultiGzDecoder;
use flate2::write::GzEncoder;
use siloflow::compare::{self, Comparison};
use siloflow::model::{Request, StopReason};
use siloflow::{Needs, Scene, rng};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("siloflow-dem-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Columns of particles sliding down, in dump units `D` per d, the silo's corner at `ORIGIN`.
struct Lattice {
    nx: usize,
    ny: usize,
    nz: usize,
    /// Downward speed of column i (d per snapshot).
    speed: Vec<f64>,
    snapshots: usize,
    radii: bool,
}

/// d in dump length units, and the dump coordinates of the silo's corner.
const D: f64 = 2.0;
const ORIGIN: [f64; 3] = [-8.0, 1.0, 0.5];

/// One particle of the generator: id, column (i, j), height (d), and whether it sits below
/// the floor waiting to be deleted.
struct P {
    id: u64,
    i: usize,
    j: usize,
    z: f64,
    below: bool,
}

impl Lattice {
    fn small() -> Self {
        Lattice {
            nx: 8,
            ny: 3,
            nz: 12,
            speed: (0..8).map(|i| 0.11 + 0.03 * i as f64).collect(),
            snapshots: 14,
            radii: true,
        }
    }

    /// The dump's snapshots as text, and per snapshot how many particles crossed z = 0.
    fn write(&self) -> (Vec<String>, Vec<u64>) {
        let mut particles = Vec::new();
        for i in 0..self.nx {
            for j in 0..self.ny {
                for k in 0..self.nz {
                    // Irregular phases keep every midpoint off the probe bands' edges.
                    let phase = (0.137 * (i + 1) as f64 + 0.071 * j as f64) % 0.49;
                    particles.push(P {
                        id: (particles.len() + 1) as u64,
                        i,
                        j,
                        z: 0.5 + k as f64 + phase,
                        below: false,
                    });
                }
            }
        }
        let mut next_id = particles.len() as u64 + 1;
        let (mut texts, mut crossings) = (Vec::new(), Vec::new());
        let nz = self.nz as f64;
        for t in 0..self.snapshots {
            let mut crossed = 0;
            if t > 0 {
                for p in &mut particles {
                    let v = self.speed[p.i];
                    if p.below {
                        // Deleted after a snapshot below the floor, inserted again on top.
                        p.z = p.z - v + nz;
                        (p.id, next_id, p.below) = (next_id, next_id + 1, false);
                        continue;
                    }
                    p.z -= v;
                    if p.z < 0.0 {
                        crossed += 1;
                        match p.i % 3 {
                            0 => p.z += nz,
                            1 => {
                                p.z += nz;
                                (p.id, next_id) = (next_id, next_id + 1);
                            }
                            _ => p.below = true,
                        }
                    }
                }
            }
            crossings.push(crossed);
            texts.push(self.snapshot(t, &particles));
        }
        (texts, crossings)
    }

    fn snapshot(&self, t: usize, particles: &[P]) -> String {
        let mut s = format!(
            "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{}\nITEM: BOX BOUNDS ff pp ff\n{} {}\n{} {}\n{} {}\n",
            1000 * t,
            particles.len(),
            ORIGIN[0],
            ORIGIN[0] + D * self.nx as f64,
            ORIGIN[1],
            ORIGIN[1] + D * self.ny as f64,
            ORIGIN[2] - 2.0 * D,
            ORIGIN[2] + D * (self.nz + 1) as f64,
        );
        s += if self.radii {
            "ITEM: ATOMS id type x y z vx vy vz radius\n"
        } else {
            "ITEM: ATOMS id type x y z vx vy vz\n"
        };
        // Every other snapshot in reverse order: the model must follow ids, not lines.
        let order: Vec<&P> = if t.is_multiple_of(2) {
            particles.iter().collect()
        } else {
            particles.iter().rev().collect()
        };
        for p in order {
            let x = ORIGIN[0] + D * (p.i as f64 + 0.5);
            let y = ORIGIN[1] + D * (p.j as f64 + 0.5);
            let z = ORIGIN[2] + D * p.z;
            // Velocity in dump units per time unit, 1000 timesteps of 1e-4 per snapshot.
            let vz = -self.speed[p.i] * D / 0.1;
            s += &format!("{} 1 {x:.6} {y:.6} {z:.6} 0 0 {vz:.6}", p.id);
            s += if self.radii { " 1.0\n" } else { "\n" };
        }
        s
    }
}

fn gzip(text: &str) -> Vec<u8> {
    let mut e = GzEncoder::new(Vec::new(), Compression::best());
    e.write_all(text.as_bytes()).unwrap();
    e.finish().unwrap()
}

fn gunzip(bytes: &[u8]) -> String {
    let mut text = String::new();
    MultiGzDecoder::new(bytes)
        .read_to_string(&mut text)
        .unwrap();
    text
}

/// A scene on the lattice's silo replaying `dump` from the third snapshot, with profiles at
/// two heights, layers, the diffusion window, and `extra` appended.
fn scene_text(dump: &str, drained: f64, extra: &str) -> String {
    format!(
        r#"version = 1
seed = 1
[silo]
width = 8.0
thickness = 3.0
height = 12.0
orifice = {{ type = "slot", width = 4.0 }}

[[model]]
type = "dem"
dump = "{dump}"
origin = [{}, {}, {}]
window = {{ skip = 2 }}
{extra}
[[probe]]
type = "velocity_profile"
heights = [4.0371, 7.0371]
bin = 1.0

[run]
drained = {drained}

[compare]
layer_thickness = 3.0
diffusion = {{ x = [0.0, 8.0], z = [2.0, 10.0], fit_from = 0.0 }}
"#,
        ORIGIN[0], ORIGIN[1], ORIGIN[2]
    )
}

fn load(dir: &Path, text: &str) -> Scene {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    Scene::load(&path).unwrap()
}

/// Particle volumes one drained particle is on the clock: the CKM's FCC bulk density times
/// the cross-section and the top of the window's first snapshot, over its particle count.
fn volume_per_particle(lattice: &Lattice, first: &str) -> f64 {
    let zs: Vec<f64> = first
        .lines()
        .skip(9)
        .map(|l| {
            let z: f64 = l.split_whitespace().nth(4).unwrap().parse().unwrap();
            (z - ORIGIN[2]) / D
        })
        .filter(|z| *z >= 0.0)
        .collect();
    let top = zs.iter().copied().fold(0.0, f64::max) + 0.5;
    2f64.sqrt() * (lattice.nx * lattice.ny) as f64 * top / zs.len() as f64
}

#[test]
fn the_lattice_replays_to_its_clock_particles_and_tracers_step_by_step() {
    let lattice = Lattice::small();
    let (texts, crossings) = lattice.write();
    let dir = scratch("steps");
    std::fs::write(dir.join("dump.txt"), texts.concat()).unwrap();
    let scene = load(&dir, &scene_text("dump.txt", 1e6, ""));
    let mut model = scene.models[0].build();
    assert_eq!(model.kind(), "dem");
    let request = Request {
        needs: Needs::VELOCITY | Needs::TRACERS | Needs::LAYERS,
        tracer_seeds: vec![nalgebra::Point3::new(2.4, 1.6, 6.1)],
        ..Request::default()
    };
    let mut r = rng::stream(1, 0, 0);
    model.setup(&scene.silo, &request, &mut r).unwrap();
    let per_particle = volume_per_particle(&lattice, &texts[2]);
    let view = model.view();
    assert_eq!(view.drained, 0.0);
    assert_eq!(view.particles.unwrap().count(), 288);
    // The tracer is the particle of column 2, row y 1 nearest z = 6.1.
    let t0 = view.tracers[0].position;
    assert_eq!((t0.x, t0.y), (2.5, 1.5));
    assert!((t0.z - 6.1).abs() <= 0.5, "{t0}");
    let mut expected = 0u64;
    for (t, &crossed) in crossings.iter().enumerate().skip(3) {
        let info = model.step(&mut r).unwrap();
        expected += crossed;
        assert!(info.stop.is_none());
        let drained = expected as f64 * per_particle;
        assert!(
            (info.drained - drained).abs() < 1e-9 * drained.max(1.0),
            "snapshot {t}: drained {} against {drained}",
            info.drained
        );
        let view = model.view();
        // Every move is one column's displacement over one snapshot, straight down.
        assert!(!view.moves.is_empty());
        for m in view.moves {
            let column = m.from.x.floor() as usize;
            assert!((m.from.z - m.to.z - lattice.speed[column]).abs() < 1e-5);
            assert_eq!(m.from.x, m.to.x);
        }
        // Particles never put back on top are where their column's speed takes them.
        let steps = (t - 2) as f64;
        let p = view.particles.unwrap();
        let mut followed = 0;
        for k in 0..p.count() {
            if let (0, Some(now)) = (p.returns(k), p.position(k)) {
                let o = p.origin(k);
                let column = o.x.floor() as usize;
                assert!((o.z - now.z - steps * lattice.speed[column]).abs() < 1e-5);
                assert_eq!((o.x, o.y), (now.x, now.y));
                followed += 1;
            }
        }
        assert!(followed > 200, "{followed}");
        let tracer = view.tracers[0];
        assert!((t0.z - tracer.position.z - steps * lattice.speed[2]).abs() < 1e-5);
    }
    let end = model.step(&mut r).unwrap();
    assert_eq!(end.stop, Some(StopReason::EndOfData));
    assert!(end.drained > 0.0 && model.view().moves.is_empty());
    // Refilled particles: 2 of every 3 refills come back as new ids, each holding a return.
    let p = model.view().particles.unwrap();
    assert!(p.count() > 288);
    assert!((288..p.count()).all(|k| p.returns(k) == 1));
    assert!((0..288).any(|k| p.returns(k) == 1 && p.position(k).is_some()));
}

/// The profile table's rows `(height, x, v_z / Q, u_x / Q)`.
fn profile_rows(c: &Comparison) -> Vec<[f64; 4]> {
    let run = &c.runs.iter().find(|r| r.2.kind == "dem").unwrap().2;
    let table = run.tables.iter().find(|t| t.name == "profiles").unwrap();
    table
        .rows
        .iter()
        .map(|r| std::array::from_fn(|k| r[k].parse().unwrap()))
        .collect()
}

/// The scores bit for bit (NaN included), timing apart (it differs from run to run).
fn scores(c: &Comparison) -> Vec<(String, String, Option<f64>, u64)> {
    c.scores
        .iter()
        .filter(|s| !s.score.contains("seconds"))
        .map(|s| {
            (
                s.model.clone(),
                s.score.clone(),
                s.height,
                s.value.to_bits(),
            )
        })
        .collect()
}

#[test]
fn compare_scores_the_dem_as_a_reference_alike_from_plain_gzipped_and_glob_dumps() {
    let lattice = Lattice::small();
    let (texts, crossings) = lattice.write();
    let dir = scratch("compare");
    std::fs::write(dir.join("dump.txt"), texts.concat()).unwrap();
    std::fs::write(dir.join("dump.txt.gz"), gzip(&texts.concat())).unwrap();
    for (t, text) in texts.iter().enumerate() {
        std::fs::write(dir.join(format!("dump.{}.part", 1000 * t)), text).unwrap();
    }
    // The drained volume of the whole window, less a little, so the run ends at its target.
    let total: u64 = crossings[3..].iter().sum();
    let drained = 0.999 * total as f64 * volume_per_particle(&lattice, &texts[2]);
    let ckm = "\n[[model]]\ntype = \"ckm\"\nb = 1.0\nmethod = \"exact\"\n";
    let run = |dump: &str| {
        let text =
            scene_text(dump, drained, ckm).replace("[compare]", "[compare]\nreference = \"dem\"");
        let scene = load(&dir, &text);
        compare::compare(&scene, scene.seed, 1, false).unwrap()
    };
    let plain = run("dump.txt");
    let (gz, glob) = (run("dump.txt.gz"), run("dump.*.part"));
    assert_eq!(scores(&plain), scores(&gz));
    assert_eq!(scores(&plain), scores(&glob));
    let dem = &plain.runs.iter().find(|r| r.2.kind == "dem").unwrap().2;
    assert_eq!(dem.stop, StopReason::Target);
    assert_eq!(plain.runs.len(), 2, "one DEM job, one CKM job");
    // The profile: each column's speed over the sum of speeds, no lateral flow.
    let sum: f64 = lattice.speed.iter().sum();
    let rows = profile_rows(&plain);
    assert_eq!(rows.len(), 16);
    for [_, x, v, u] in rows {
        let column = x.floor() as usize;
        assert!((v - lattice.speed[column] / sum).abs() < 1e-9, "x {x}: {v}");
        assert!(u.abs() < 1e-12);
    }
    // Columns slide without spreading: no diffusion once each start cell's drift is gone,
    // and every interface between layers stays sharp.
    let b_p = plain.get("dem", "b_p", None).unwrap().value;
    assert!(b_p.abs() < 1e-9, "b_p {b_p}");
    let sharp = plain
        .get("dem", "layers_distinguishable", None)
        .unwrap()
        .value;
    assert_eq!(sharp, 1.0);
    // The CKM is scored against the DEM.
    let l2 = plain
        .get("ckm", "mean_flow_l2", Some(4.0371))
        .unwrap()
        .value;
    assert!(l2.is_finite() && l2 > 0.0, "{l2}");

    // Past the dump's end: a short run, flagged in the report, not an error.
    let text = scene_text("dump.txt", 1e6, "");
    let long = compare::compare(&load(&dir, &text), 1, 1, false).unwrap();
    assert_eq!(long.runs[0].2.stop, StopReason::EndOfData);
    assert!(
        long.report.contains("its data (the DEM dump) ended"),
        "{}",
        long.report
    );
}

/// The lattice's dump with each column's dumped velocity multiplied by `1 + i` (column i), so
/// that velocities and displacements disagree.
fn with_scaled_velocities(texts: &[String]) -> String {
    let mut out = String::new();
    for text in texts {
        for line in text.lines() {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() >= 8 && !line.starts_with("ITEM") {
                let x: f64 = f[2].parse().unwrap();
                let column = ((x - ORIGIN[0]) / D).floor();
                let vz: f64 = f[7].parse().unwrap();
                let mut g: Vec<String> = f.iter().map(|v| v.to_string()).collect();
                g[7] = format!("{:.6}", vz * (1.0 + column));
                out += &g.join(" ");
            } else {
                out += line;
            }
            out.push('\n');
        }
    }
    out
}

#[test]
fn with_a_timestep_the_profile_comes_from_the_dumped_velocities() {
    let lattice = Lattice::small();
    let (texts, _) = lattice.write();
    let dir = scratch("velocities");
    std::fs::write(dir.join("dump.txt"), with_scaled_velocities(&texts)).unwrap();
    let sum_displaced: f64 = lattice.speed.iter().sum();
    let sum_dumped: f64 = (0..lattice.nx)
        .map(|i| lattice.speed[i] * (1.0 + i as f64))
        .sum();
    // Snapshots are 1000 timesteps apart: from_time = 0.2 at 1e-4 a timestep is skip = 2.
    for (extra, dumped) in [
        ("", false),
        ("timestep = 1e-4\n", true),
        ("timestep = 1e-4\nwindow = { from_time = 0.2 }\n", true),
    ] {
        let mut text = scene_text("dump.txt", 5.0, extra);
        if extra.contains("from_time") {
            text = text.replace("window = { skip = 2 }\n", "");
        }
        let c = compare::compare(&load(&dir, &text), 1, 1, false).unwrap();
        let rows = profile_rows(&c);
        assert_eq!(rows.len(), 16);
        for [_, x, v, _] in rows {
            let i = x.floor() as usize;
            let expected = if dumped {
                lattice.speed[i] * (1.0 + i as f64) / sum_dumped
            } else {
                lattice.speed[i] / sum_displaced
            };
            assert!(
                (v - expected).abs() < 1e-6,
                "{extra:?} x {x}: {v} against {expected}"
            );
        }
    }
    // from_time without timestep is refused, naming the field.
    let text = scene_text("dump.txt", 5.0, "")
        .replace("window = { skip = 2 }", "window = { from_time = 0.2 }");
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    let err = Scene::load(&path).unwrap_err().to_string();
    assert!(
        err.contains("model[0].window.from_time: needs timestep"),
        "{err}"
    );
}

#[test]
fn a_dem_without_radii_refuses_the_packing_measures() {
    let lattice = Lattice {
        radii: false,
        ..Lattice::small()
    };
    let dir = scratch("no-radii");
    std::fs::write(dir.join("dump.txt"), lattice.write().0.concat()).unwrap();
    let text = scene_text("dump.txt", 5.0, "diameter = 2.0\n")
        + "packing = { snapshots = 2, bin = 2.0 }\n";
    let err = compare::compare(&load(&dir, &text), 1, 1, false).unwrap_err();
    assert_eq!(err.to_string(), "model dem: cannot provide packing");
    // Without diameter, the scene itself is refused.
    let path = dir.join("scene.toml");
    std::fs::write(&path, scene_text("dump.txt", 5.0, "")).unwrap();
    let err = Scene::load(&path).unwrap_err().to_string();
    assert!(err.ends_with("model[0].diameter: the dump has no radius or diameter column: give diameter (d in dump length units)"), "{err}");
}

/// The shipped sample: the lattice's dump gzipped, and a two-snapshot dump without radii.
fn sample_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/dem-small")
}

#[test]
fn the_shipped_sample_is_what_the_generator_writes() {
    let full = Lattice::small().write().0.concat();
    let bare = Lattice {
        nx: 2,
        ny: 1,
        nz: 2,
        speed: vec![0.1, 0.2],
        snapshots: 2,
        radii: false,
    }
    .write()
    .0
    .concat();
    let dir = sample_dir();
    if std::env::var_os("SILOFLOW_BLESS").is_some() {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("dump.gz"), gzip(&full)).unwrap();
        std::fs::write(dir.join("no-radii.dump"), &bare).unwrap();
    }
    let shipped = std::fs::read(dir.join("dump.gz")).unwrap();
    assert!(shipped.len() < 100_000);
    assert_eq!(gunzip(&shipped), full);
    assert_eq!(
        std::fs::read_to_string(dir.join("no-radii.dump")).unwrap(),
        bare
    );
}

/// The shipped LAMMPS sample (`data/dem-silo/`, made by `tools/dem/run.sh`), read here
/// directly: per snapshot `(timestep, rows of id radius x y z vx vy vz)`, in timestep order.
fn dem_silo_snapshots() -> Vec<(u64, Vec<[f64; 8]>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/dem-silo");
    let mut files: Vec<(u64, PathBuf)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?.to_string();
            let step = name
                .strip_prefix("dump.")?
                .strip_suffix(".gz")?
                .parse()
                .ok()?;
            Some((step, p))
        })
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|(step, path)| {
            let text = gunzip(&std::fs::read(path).unwrap());
            let lines: Vec<&str> = text.lines().collect();
            assert_eq!(lines[8], "ITEM: ATOMS id radius x y z vx vy vz");
            let rows = lines[9..]
                .iter()
                .map(|l| {
                    let v: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
                    std::array::from_fn(|k| v[k])
                })
                .collect();
            (step, rows)
        })
        .collect()
}

#[test]
fn the_shipped_lammps_sample_gives_the_profiles_and_drained_count_of_a_direct_computation() {
    // Independently of the model: d is twice the mean radius of the first snapshot; from the
    // second snapshot on, every particle at or above the floor within half a bin of a height
    // adds its dumped -v_z to the bin of its x (1 d bins of the 40 d width, in d); each
    // height's bins are divided by their sum times the bin width. The drained count: a
    // particle of one snapshot at z >= 0 that is below the floor or absent in the next
    // (lifted while in free fall and cut from the sample), or back above by more than half
    // the silo's height.
    let snapshots = dem_silo_snapshots();
    assert!(snapshots.len() >= 20, "{} snapshots", snapshots.len());
    let first = &snapshots[0].1;
    let d = 2.0 * first.iter().map(|r| r[1]).sum::<f64>() / first.len() as f64;
    let heights = [3.0, 10.0, 20.0];
    let mut sums = vec![[0.0f64; 40]; heights.len()];
    let mut drained = 0u64;
    for pair in snapshots.windows(2) {
        let before: std::collections::HashMap<u64, f64> =
            pair[0].1.iter().map(|r| (r[0] as u64, r[4] / d)).collect();
        let now: std::collections::HashMap<u64, f64> =
            pair[1].1.iter().map(|r| (r[0] as u64, r[4] / d)).collect();
        for (id, &z0) in &before {
            if z0 < 0.0 {
                continue;
            }
            match now.get(id) {
                None => drained += 1,
                Some(&z1) if z1 < 0.0 || z1 - z0 > 25.0 => drained += 1,
                _ => {}
            }
        }
        for r in &pair[1].1 {
            let (x, z) = (r[2] / d, r[4] / d);
            for (k, &h) in heights.iter().enumerate() {
                if z >= 0.0 && (z - h).abs() < 0.5 {
                    sums[k][(x as usize).min(39)] += -r[7];
                }
            }
        }
    }
    let dir = scratch("lammps-sample");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/dem-silo/dump.*.gz");
    let text = format!(
        r#"version = 1
seed = 1
[silo]
width = 40.0
thickness = 4.0
height = 50.0
orifice = {{ type = "slot", width = 6.0 }}
[[model]]
type = "dem"
dump = "{}"
timestep = 4e-4
[[probe]]
type = "velocity_profile"
heights = [3.0, 10.0, 20.0]
[run]
drained = 1e9
"#,
        data.display()
    );
    let c = compare::compare(&load(&dir, &text), 1, 1, false).unwrap();
    let run = &c.runs[0].2;
    assert_eq!(run.stop, StopReason::EndOfData);
    let rows = profile_rows(&c);
    assert_eq!(rows.len(), 3 * 40);
    for (k, h) in heights.iter().enumerate() {
        let total: f64 = sums[k].iter().sum();
        for [height, x, v, _] in rows.iter().copied().filter(|r| r[0] == *h) {
            let expected = sums[k][x as usize] / total;
            assert!(
                (v - expected).abs() < 1e-12,
                "z {height} x {x}: {v} against {expected}"
            );
        }
    }
    // The clock: the drained count converted as every particle model converts it.
    // The packing of the first snapshot: up to the first 1 d slab above the median height
    // holding under half the bulk's (the median slab below the median height) particles.
    let mut z: Vec<f64> = first
        .iter()
        .map(|r| r[4] / d)
        .filter(|z| *z >= 0.0)
        .collect();
    z.sort_by(f64::total_cmp);
    let median = z[z.len() / 2];
    let slab = |s: usize| z.iter().filter(|h| h.floor() as usize == s).count();
    let mut bulk: Vec<usize> = (0..median.floor() as usize).map(slab).collect();
    bulk.sort_unstable();
    let bulk = bulk[bulk.len() / 2];
    let cut = (median.floor() as usize + 1..)
        .find(|&s| 2 * slab(s) < bulk)
        .unwrap() as f64;
    let packed: Vec<f64> = z.iter().copied().filter(|&h| h < cut).collect();
    let top = packed.iter().copied().fold(0.0, f64::max) + 0.5;
    assert!(
        packed.len() < z.len(),
        "the sample's first snapshot has particles falling on top"
    );
    let per_particle = 2f64.sqrt() * 40.0 * 4.0 * top / packed.len() as f64;
    let expected = drained as f64 * per_particle;
    assert!(
        (run.drained - expected).abs() < 1e-9 * expected,
        "drained {} against {expected} ({drained} particles)",
        run.drained
    );
}

/// The velocity map of the lattice: each 1 d column of cells holds one column of particles
/// sliding down at its own speed, so every cell's mean v_z is that speed per snapshot (the
/// DEM's step), v_x is 0, and both spreads are 0 up to the dump's 6 printed decimals (a
/// refilled particle gives no sample: it is put back on top, not moved).
#[test]
fn the_dem_velocity_map_is_each_column_speed_with_zero_temperature() {
    let lattice = Lattice::small();
    let (texts, _) = lattice.write();
    let dir = scratch("map");
    std::fs::write(dir.join("dump.txt"), texts.concat()).unwrap();
    // The map's `[[probe]]` goes before `[run]` (after `[compare]` it would belong to it).
    let text = scene_text("dump.txt", 1e6, "").replace(
        "[run]",
        "[[probe]]\ntype = \"velocity_map\"\ncell = 1.0\n\n[run]",
    );
    let scene = load(&dir, &text);
    let run = siloflow::driver::run_model(&scene, 0, 1, false).unwrap();
    let map = run
        .tables
        .iter()
        .find(|t| t.name == "velocity_map")
        .unwrap();
    let mut cells = 0;
    for row in &map.rows {
        let v: Vec<f64> = row.iter().map(|c| c.parse().unwrap()).collect();
        if v[3] == 0.0 {
            continue;
        }
        cells += 1;
        let column = v[0].floor() as usize;
        assert!((v[5] - lattice.speed[column]).abs() < 1e-5, "{row:?}");
        assert!(v[4].abs() < 1e-9, "{row:?}");
        if v[3] > 1.0 {
            assert!(v[6] < 1e-9 && v[7] < 1e-5, "zero temperature: {row:?}");
        }
    }
    assert!(cells >= 8 * 10, "{cells} cells with samples");
    let _ = std::fs::remove_dir_all(&dir);
}

/// One way of damaging the lattice's dump, in snapshot `s` at atom `a` (both taken modulo
/// what the dump has): the kinds of damage of issue 34 and more.
fn damage(texts: &[String], kind: usize, s: usize, a: usize) -> (String, &'static str) {
    let s = s % texts.len();
    let mut snaps: Vec<Vec<String>> = texts
        .iter()
        .map(|t| t.lines().map(str::to_string).collect())
        .collect();
    // Lines 0-8 are the header; atoms follow.
    let atoms = snaps[s].len() - 9;
    let line = 9 + a % atoms;
    let set = |snaps: &mut Vec<Vec<String>>, column: usize, value: &str| {
        let mut w: Vec<String> = snaps[s][line]
            .split_whitespace()
            .map(str::to_string)
            .collect();
        w[column] = value.into();
        snaps[s][line] = w.join(" ");
    };
    let what = match kind {
        0 => {
            // Truncated inside snapshot s (at an atom line, or in its header).
            snaps[s].truncate(line - (a % 9));
            snaps.truncate(s + 1);
            "truncated"
        }
        1 => {
            set(&mut snaps, 4, "NaN");
            "NaN z"
        }
        2 => {
            set(&mut snaps, 4, "1e13");
            "z = 1e13"
        }
        3 => {
            set(&mut snaps, 2, "-1e300");
            "x = -1e300"
        }
        4 => {
            snaps[s][3] = "1000000000000".into();
            "NUMBER OF ATOMS 10^12"
        }
        5 => {
            snaps[s][3] = u64::MAX.to_string();
            "NUMBER OF ATOMS 2^64-1"
        }
        6 => {
            snaps[s][3] = "1e12".into();
            "NUMBER OF ATOMS 1e12"
        }
        7 => {
            // A timestep at or before the previous snapshot's (or after the next one's).
            let other = if s > 0 { s - 1 } else { 1 };
            snaps[s][1] = snaps[other][1].clone();
            if a % 2 == 1 && s > 0 {
                snaps.swap(s, s - 1);
            }
            "reversed or repeated timestep"
        }
        8 => {
            let copy = snaps[s].clone();
            snaps.insert(s, copy);
            "duplicate snapshot"
        }
        9 => {
            snaps[s][line] = "1".repeat(100 * 1024);
            "a 100 KiB line"
        }
        10 => {
            set(&mut snaps, 7, "inf");
            "infinite velocity"
        }
        11 => {
            set(
                &mut snaps,
                0,
                if a.is_multiple_of(2) { "1.5" } else { "-3" },
            );
            "an id that is no whole number"
        }
        12 => {
            set(&mut snaps, 3, "y");
            "a word for a number"
        }
        _ => {
            snaps[s][line] = snaps[s][line]
                .rsplit_once(' ')
                .map(|(head, _)| head.to_string())
                .unwrap();
            "a missing column"
        }
    };
    let text: String = snaps.iter().map(|l| l.join("\n") + "\n").collect();
    (text, what)
}

/// Damage anywhere in a dump, at any snapshot (the two before the window included, and the
/// last), plain or gzipped: `run` exits 2 with one line of bounded length naming the dump
/// file and its line, before any work (nothing in `--out`), never a panic, an abort or a
/// huge allocation (issue 34: z = 1e300 panicked, 1e13 aborted on 40 TB).
#[test]
fn a_damaged_dump_is_refused_in_one_line_before_any_work() {
    let lattice = Lattice::small();
    let (texts, _) = lattice.write();
    let dir = scratch("damaged");
    let run = |name: &str, text: &[u8]| run_dump(&dir, name, text);
    // The undamaged dump runs, so each refusal below is the damage's.
    let (code, stderr, _) = run("dump.txt", texts.concat().as_bytes());
    assert_eq!(code, Some(0), "{stderr}");
    let mut cases = Vec::new();
    for kind in 0..14 {
        for s in [0, 2, 7, texts.len() - 1] {
            cases.push((kind, s, 3 * kind + s, kind % 2 == 1));
        }
    }
    // And a deterministic spread of other atoms and snapshots, gzipped or not.
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for _ in 0..40 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        cases.push((
            (x % 14) as usize,
            (x >> 8) as usize,
            (x >> 20) as usize,
            x >> 40 & 1 == 1,
        ));
    }
    for (kind, s, a, gz) in cases {
        refused_in_one_line(&dir, &texts, kind, s, a, gz);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `run` on a scene replaying the dump `name` (written with `bytes`) in `dir`: the exit
/// status, standard error and whether `--out` was written.
fn run_dump(dir: &Path, name: &str, bytes: &[u8]) -> (Option<i32>, String, bool) {
    std::fs::write(dir.join(name), bytes).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, scene_text(name, 1e6, "")).unwrap();
    let out = dir.join("out");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_siloflow"))
        .arg("run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    let left = out.exists();
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_file(dir.join(name));
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        left,
    )
}

/// The dump `texts` damaged by [`damage`]`(kind, s, a)`, gzipped or not, is refused: exit 2,
/// one line under 400 bytes naming the file, nothing in `--out`.
fn refused_in_one_line(dir: &Path, texts: &[String], kind: usize, s: usize, a: usize, gz: bool) {
    let (text, what) = damage(texts, kind, s, a);
    let (name, bytes) = if gz {
        ("dump.txt.gz", gzip(&text))
    } else {
        ("dump.txt", text.into_bytes())
    };
    let (code, stderr, left) = run_dump(dir, name, &bytes);
    let case = format!("{what} in snapshot {} (atom {a}, {name})", s % texts.len());
    assert_eq!(code, Some(2), "{case}: {stderr}");
    let line = stderr.trim_end();
    assert_eq!(line.lines().count(), 1, "{case}: {stderr}");
    assert!(line.len() < 400, "{case}: {} bytes", line.len());
    assert!(line.contains(&format!("{name}:")), "{case}: {line}");
    assert!(!left, "{case}: --out was written");
}

mod random_damage {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Drawn damage (kind, snapshot, atom, gzip), as the enumerated cases above but
        /// anywhere: never a panic, an abort or exit 0, always one short line.
        #[test]
        fn a_randomly_damaged_dump_is_refused_in_one_line(
            kind in 0usize..14,
            s in 0usize..64,
            a in 0usize..10_000,
            gz in any::<bool>(),
        ) {
            let (texts, _) = Lattice::small().write();
            let dir = scratch(&format!("random-{kind}-{s}-{a}-{gz}"));
            refused_in_one_line(&dir, &texts, kind, s, a, gz);
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}

/// The shipped LAMMPS run as the reference of a copy of itself and of the CKM: the copy is at
/// `mean_flow_l2` 0 with an interval from 0 up to the DEM's own noise floor (the null case of
/// the block bootstrap over its snapshots), and the CKM, deterministic, gets an interval from
/// the DEM's noise alone, which holds its value. Without the bootstrap neither had one.
#[test]
fn a_dem_reference_gives_every_distance_from_it_an_interval_with_its_own_noise() {
    let dir = scratch("noise");
    let dump = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/dem-silo/dump.*.gz");
    let dem = |name: &str| {
        format!(
            "[[model]]\ntype = \"dem\"\nname = \"{name}\"\ndump = \"{}\"\ntimestep = 4e-4\ndiameter = 1.0\norigin = [0.0, 0.0, 0.0]\n",
            dump.display()
        )
    };
    let text = format!(
        "version = 1\nseed = 1\n[silo]\nwidth = 40.0\nthickness = 4.0\nheight = 50.0\norifice = {{ type = \"slot\", width = 6.0 }}\n{}{}[[model]]\npreset = \"ckm\"\n[[probe]]\ntype = \"velocity_profile\"\nheights = [5.0, 10.0, 20.0]\n[run]\ndrained = 5500.0\n[compare]\nreference = \"dem\"\n",
        dem("dem"),
        dem("copy")
    );
    let c = compare::compare(&load(&dir, &text), 1, 1, false).unwrap();
    for h in [5.0, 10.0, 20.0] {
        let copy = c.get("copy", "mean_flow_l2", Some(h)).unwrap();
        let (lo, hi) = copy.interval.expect("an interval from the DEM's noise");
        assert_eq!((copy.value, lo), (0.0, 0.0), "{h}: {copy:?}");
        // The noise floor: of order the 0.03-0.06 by which runs of 40 and 341 snapshots differ.
        assert!(hi > 0.005 && hi < 0.2, "{h}: noise floor {hi}");
        let ckm = c.get("ckm", "mean_flow_l2", Some(h)).unwrap();
        let (lo, hi) = ckm.interval.expect("an interval from the DEM's noise");
        assert!(
            lo <= ckm.value && ckm.value <= hi && hi > lo,
            "{h}: {ckm:?}"
        );
        assert!(ckm.note.contains("block bootstrap"), "{}", ckm.note);
    }
}
