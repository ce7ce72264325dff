//! Particle snapshots for OVITO and ParaView: every particle every `N` steps (or every `V`
//! particle volumes drained), at the start and at the end, written as
//!
//! - a LAMMPS text dump, `snapshots.dump` (or `snapshots.dump.gz`): per snapshot
//!   `ITEM: TIMESTEP` (the model's step), `ITEM: NUMBER OF ATOMS`, `ITEM: BOX BOUNDS ff ff ff`
//!   (the silo in d, walls on every side, but `pp` in y for a silo periodic there; a 2D silo's y is -0.5 to 0.5) and
//!   `ITEM: ATOMS id type x y z vx vy vz`, which OVITO, ParaView and `src/dump.rs` read;
//! - VTK XML PolyData, `snapshots_NNNN.vtp` (one vertex per particle with point data `id`,
//!   `type`, `radius` and `velocity`), listed with their steps in the time series
//!   `snapshots.pvd`, ParaView's own format.
//!
//! Ids are the model's particle ids plus one (LAMMPS ids start at 1); the type is the layer
//! colour, 1 + the start height divided by `layer` (d), as the mixing pictures colour them.
//! Positions are in d; velocities in d per step: the displacement since the previous snapshot
//! over the steps between them, 0 at the first snapshot and for a particle that has been put
//! back on top since (steady runs), whose displacement is no flow. Drained particles are
//! absent, so the number of atoms can fall between snapshots. A model without particles (the
//! CKM) writes no snapshots.

use super::{Probe, Table};
use crate::model::{MoveFilter, Needs, ParticleSet, Request, View};
use crate::silo::Silo;
use flate2::Compression;
use flate2::write::GzEncoder;
use nalgebra::Point3;
use std::fmt::Write as _;
use std::io::Write as _;

/// When snapshots are taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Every {
    /// Every this many steps.
    Steps(u64),
    /// Every time this many more particle volumes have drained.
    Drained(f64),
}

/// One snapshot's particles: LAMMPS id, type, position (d), velocity (d per step).
type Row = (u64, u32, Point3<f64>, [f64; 3]);

/// The snapshots probe of one model's run.
pub struct Snapshots {
    every: Every,
    layer: f64,
    gzip: bool,
    silo: Silo,
    /// Whether the model has particles (the probe goes quiet otherwise).
    active: bool,
    steps: u64,
    /// The drained volume at which the next snapshot is due (`Every::Drained`).
    next_drained: f64,
    last_step: Option<u64>,
    /// Per particle: position and returns at the previous snapshot.
    previous: Vec<Option<(Point3<f64>, u32)>>,
    dump: Vec<u8>,
    vtp: Vec<(u64, String)>,
    table: Table,
}

impl Snapshots {
    /// Snapshots of `silo`'s particles `every` steps or volume, coloured by `layer` (d), the
    /// dump gzipped when `gzip`.
    pub fn new(silo: &Silo, every: Every, layer: f64, gzip: bool) -> Self {
        Self {
            every,
            layer,
            gzip,
            silo: silo.clone(),
            active: true,
            steps: 0,
            next_drained: 0.0,
            last_step: None,
            previous: Vec::new(),
            dump: Vec::new(),
            vtp: Vec::new(),
            table: Table::new(
                "snapshots",
                &["snapshot", "step", "drained [V_p]", "particles"],
            ),
        }
    }

    /// The dump's file name.
    fn dump_name(&self) -> &'static str {
        if self.gzip {
            "snapshots.dump.gz"
        } else {
            "snapshots.dump"
        }
    }

    /// The particles now, with velocities since the previous snapshot.
    fn rows(&mut self, set: &dyn ParticleSet) -> Vec<Row> {
        let elapsed = self.last_step.map_or(0, |s| self.steps - s) as f64;
        self.previous.resize(set.count(), None);
        let mut rows = Vec::new();
        for id in 0..set.count() {
            let now = set.position(id).map(|p| (p, set.returns(id)));
            if let Some((p, returns)) = now {
                let v = match self.previous[id] {
                    Some((q, r)) if r == returns && elapsed > 0.0 => {
                        let d = (p - q) / elapsed;
                        [d.x, d.y, d.z]
                    }
                    _ => [0.0; 3],
                };
                let colour = (set.origin(id).z / self.layer).floor().max(0.0) as u32 + 1;
                rows.push((id as u64 + 1, colour, p, v));
            }
            self.previous[id] = now;
        }
        rows
    }

    /// Takes a snapshot of `view` now.
    fn take(&mut self, view: &View<'_>) {
        let Some(set) = view.particles else {
            return;
        };
        let rows = self.rows(set);
        let k = self.vtp.len();
        self.dump
            .extend_from_slice(lammps(self.steps, &self.silo, &rows).as_bytes());
        self.vtp.push((self.steps, vtp(&rows)));
        self.table
            .push(&[k as f64, self.steps as f64, view.drained, rows.len() as f64]);
        self.last_step = Some(self.steps);
        if let Every::Drained(v) = self.every {
            while self.next_drained <= view.drained {
                self.next_drained += v;
            }
        }
    }

    fn due(&self, view: &View<'_>) -> bool {
        match self.every {
            Every::Steps(n) => self.steps.is_multiple_of(n),
            Every::Drained(_) => view.drained >= self.next_drained,
        }
    }
}

/// One snapshot as LAMMPS text-dump lines.
pub fn lammps(step: u64, silo: &Silo, rows: &[Row]) -> String {
    let (ylo, yhi) = silo.thickness().map_or((-0.5, 0.5), |t| (0.0, t));
    let mut out = format!(
        "ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{}\nITEM: BOX BOUNDS ff {} ff\n0 {}\n{ylo} {yhi}\n0 {}\nITEM: ATOMS id type x y z vx vy vz\n",
        rows.len(),
        // A slab periodic in y is a periodic axis to other tools too.
        if silo.periodic_y() { "pp" } else { "ff" },
        silo.width(),
        silo.height()
    );
    for (id, kind, p, v) in rows {
        let _ = writeln!(
            out,
            "{id} {kind} {} {} {} {} {} {}",
            p.x, p.y, p.z, v[0], v[1], v[2]
        );
    }
    out
}

/// One snapshot as a VTK XML PolyData file (ASCII), one vertex per particle.
pub fn vtp(rows: &[Row]) -> String {
    let n = rows.len();
    let mut out = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<PolyData>\n<Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n<PointData Scalars=\"type\" Vectors=\"velocity\">\n"
    );
    let array = |out: &mut String, head: &str, values: &mut dyn Iterator<Item = String>| {
        out.push_str(head);
        for v in values {
            out.push_str(&v);
            out.push(' ');
        }
        out.push_str("\n</DataArray>\n");
    };
    array(
        &mut out,
        "<DataArray type=\"Int64\" Name=\"id\" format=\"ascii\">\n",
        &mut rows.iter().map(|r| r.0.to_string()),
    );
    array(
        &mut out,
        "<DataArray type=\"Int32\" Name=\"type\" format=\"ascii\">\n",
        &mut rows.iter().map(|r| r.1.to_string()),
    );
    array(
        &mut out,
        "<DataArray type=\"Float64\" Name=\"radius\" format=\"ascii\">\n",
        &mut rows.iter().map(|_| "0.5".to_string()),
    );
    array(
        &mut out,
        "<DataArray type=\"Float64\" Name=\"velocity\" NumberOfComponents=\"3\" format=\"ascii\">\n",
        &mut rows
            .iter()
            .map(|r| format!("{} {} {}", r.3[0], r.3[1], r.3[2])),
    );
    out.push_str("</PointData>\n<Points>\n");
    array(
        &mut out,
        "<DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" format=\"ascii\">\n",
        &mut rows
            .iter()
            .map(|r| format!("{} {} {}", r.2.x, r.2.y, r.2.z)),
    );
    out.push_str("</Points>\n<Verts>\n");
    array(
        &mut out,
        "<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n",
        &mut (0..n).map(|i| i.to_string()),
    );
    array(
        &mut out,
        "<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n",
        &mut (1..=n).map(|i| i.to_string()),
    );
    out.push_str("</Verts>\n</Piece>\n</PolyData>\n</VTKFile>\n");
    out
}

/// The `.pvd` time series of `(step, file)` pairs.
pub fn pvd(files: &[(u64, String)]) -> String {
    let mut out = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n",
    );
    for (step, file) in files {
        let _ = writeln!(
            out,
            "<DataSet timestep=\"{step}\" group=\"\" part=\"0\" file=\"{file}\"/>"
        );
    }
    out.push_str("</Collection>\n</VTKFile>\n");
    out
}

impl Probe for Snapshots {
    fn fit(&mut self, provides: Needs) {
        // Particles come with the coloured layers: a model without them has none to write.
        self.active = provides.contains(Needs::LAYERS);
    }

    fn request(&self) -> Request {
        Request {
            needs: if self.active {
                Needs::LAYERS
            } else {
                Needs::NONE
            },
            heights: Vec::new(),
            tracer_seeds: Vec::new(),
            tracer_every: u64::MAX,
            moves: MoveFilter::default(),
            top_of_interest: self.silo.height(),
        }
    }

    fn start(&mut self, view: &View<'_>) {
        self.take(view);
    }

    fn observe(&mut self, view: &View<'_>) {
        self.steps += 1;
        if self.due(view) {
            self.take(view);
        }
    }

    fn finish(&mut self, view: &View<'_>) -> Table {
        if self.last_step != Some(self.steps) {
            self.take(view);
        }
        std::mem::replace(&mut self.table, Table::new("snapshots", &[]))
    }

    fn files(&mut self) -> Vec<(String, Vec<u8>)> {
        if self.vtp.is_empty() {
            return Vec::new();
        }
        let dump = std::mem::take(&mut self.dump);
        let dump = if self.gzip {
            let mut gz = GzEncoder::new(Vec::new(), Compression::default());
            gz.write_all(&dump)
                .and_then(|_| gz.finish())
                .expect("writing to memory cannot fail")
        } else {
            dump
        };
        let mut files = vec![(self.dump_name().to_string(), dump)];
        let mut series = Vec::new();
        for (k, (step, text)) in std::mem::take(&mut self.vtp).into_iter().enumerate() {
            let name = format!("snapshots_{k:04}.vtp");
            series.push((step, name.clone()));
            files.push((name, text.into_bytes()));
        }
        files.push(("snapshots.pvd".into(), pvd(&series).into_bytes()));
        files
    }
}
