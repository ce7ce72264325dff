//! Mixing: coloured horizontal layers, their interfaces' heights and thicknesses per column
//! (`interface_thickness`), the fraction of interfaces still sharp in every column
//! (`layers_distinguishable`), and the layer pictures.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::jobs::JobOutcome;
use crate::model::Needs;
use crate::probe::Table;
use crate::report::svg;
use crate::scene::Scene;

/// The mixing family.
pub struct Mixing;

/// A layer picture: the model's name and its particles `(x [d], z [d], layer)`.
type Panel = (String, Vec<(f64, f64, usize)>);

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

impl ScoreFamily for Mixing {
    fn names(&self) -> &'static [&'static str] {
        &["interface_thickness", "layers_distinguishable"]
    }

    fn needs(&self, scene: &Scene) -> Needs {
        if scene.compare.layer_thickness.is_some() {
            Needs::LAYERS
        } else {
            Needs::NONE
        }
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let Some(layer) = o.scene.compare.layer_thickness else {
            return out;
        };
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
        for (m, name) in o.names.iter().enumerate() {
            let jobs = o.of(m);
            if jobs[0].predicts_particles {
                particle_model(o, name, &jobs, layer, &mut table, &mut panels, &mut out);
            } else {
                advected_interfaces(name, jobs[0], &mut table, &mut panels, &mut out);
            }
        }
        out.tables.push(table);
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
        out.tables.push(picture);
        let slab = o.scene.silo.thickness().is_some() && o.jobs.iter().any(|j| j.slab_columns);
        out.captions.push((
            "layers.svg".into(),
            format!(
                "Particles coloured by the {} d layer they started in (black and white alternating) after {} particle volumes drained, replica 0 of each particle model; the continuum's panel shows its advected interfaces as points.{} The interfaces of every replica, through the whole thickness, are what `interface_thickness` and `layers_distinguishable` measure.",
                crate::report::number::short(layer),
                crate::report::number::short(o.scene.drained),
                if slab {
                    " The silo is a slab, drawn as seen through its front wall: only the particles within 1 d of it. Particles at a wall need not move like those in the mid-plane (in the spot model's 2D mode they move much less), so the picture can show less deformation and mixing than the scores measure."
                } else {
                    ""
                }
            ),
        ));
        out.charts.push((
            "layers.svg".into(),
            svg::layer_panels(
                &format!(
                    "Coloured {layer} d layers after {} particle volumes drained",
                    o.scene.drained
                ),
                o.scene.silo.width(),
                o.scene.silo.height(),
                &panels,
            ),
        ));
        out
    }
}

/// The CKM advects sharp interfaces: shape predicted, thickness zero by construction.
fn advected_interfaces(
    name: &str,
    job: &JobOutcome,
    table: &mut Table,
    panels: &mut Vec<Panel>,
    out: &mut Scored,
) {
    for &(k, x, z) in &job.interface_points {
        table.rows.push(vec![
            name.to_string(),
            "0".into(),
            k.to_string(),
            x.to_string(),
            z.to_string(),
            String::new(),
        ]);
    }
    panels.push((
        name.to_string(),
        job.interface_points
            .iter()
            .map(|&(k, x, z)| (x, z, k))
            .collect::<Vec<_>>(),
    ));
    out.push_value(
        name,
        "interface_thickness",
        None,
        f64::NAN,
        None,
        "not predicted (advected interfaces stay sharp)",
    );
}

/// A particle model's interfaces, replica by replica, and its layer picture (replica 0).
fn particle_model(
    o: &Outcomes,
    name: &str,
    jobs: &[&JobOutcome],
    layer: f64,
    table: &mut Table,
    panels: &mut Vec<Panel>,
    out: &mut Scored,
) {
    let (mut thick, mut clear) = (Vec::new(), Vec::new());
    for j in jobs {
        let rows = interfaces(
            &j.particles,
            layer,
            o.scene.silo.width(),
            if j.slab_columns {
                o.scene.silo.thickness().unwrap_or(1.0)
            } else {
                1.0
            },
        );
        for r in &rows {
            table.rows.push(vec![
                name.to_string(),
                j.replica.to_string(),
                r.0.to_string(),
                r.1.to_string(),
                r.2.to_string(),
                r.3.to_string(),
            ]);
        }
        // No column held enough of two layers: nothing was measured, so no number.
        let Some((thickness, distinguishable)) = judge(&rows, layer) else {
            thick.push(f64::NAN);
            clear.push(f64::NAN);
            continue;
        };
        thick.push(thickness);
        clear.push(distinguishable);
        if j.replica == 0 {
            // A slab is drawn as seen through its front wall: the particles against it.
            let front = |p: &[f64; 3]| !j.slab_columns || p[1] < 1.0;
            panels.push((
                name.to_string(),
                j.particles
                    .iter()
                    .filter(|(_, p)| front(p))
                    .map(|(o, p)| (p[0], p[2], (o[2] / layer) as usize))
                    .collect(),
            ));
        }
    }
    out.push(
        name,
        "interface_thickness",
        None,
        &thick,
        "d, mean over interfaces and 1 d bins of the RMS wrong-side distance from the interface",
    );
    out.push(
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

/// One replica's mean interface thickness (d) and the fraction of its interfaces that are
/// distinguishable; none when no column held enough of two layers.
fn judge(rows: &[(usize, f64, f64, f64)], layer: f64) -> Option<(f64, f64)> {
    let mut per_interface: Vec<(usize, f64, usize)> = Vec::new();
    for r in rows {
        match per_interface.iter_mut().find(|p| p.0 == r.0) {
            Some(p) => {
                p.1 += r.3;
                p.2 += 1;
            }
            None => per_interface.push((r.0, r.3, 1)),
        }
    }
    let means: Vec<f64> = per_interface.iter().map(|p| p.1 / p.2 as f64).collect();
    if means.is_empty() {
        return None;
    }
    // An interface is distinguishable while even its most mixed column is thinner than half a
    // layer.
    let worst = |k: usize| {
        rows.iter()
            .filter(|r| r.0 == k)
            .map(|r| r.3)
            .fold(0.0, f64::max)
    };
    Some((
        means.iter().sum::<f64>() / means.len() as f64,
        per_interface
            .iter()
            .filter(|p| worst(p.0) < 0.5 * layer)
            .count() as f64
            / per_interface.len() as f64,
    ))
}
