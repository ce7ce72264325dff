//! Packing: badness B, close pairs, neighbours kept and the interior solid fraction at the end
//! (and at the start), their course against drained volume, g(r) and the solid-fraction maps
//! at the start and the end, averaged over replicas (snapshots matched by their index), and
//! Rycroft et al. 2010's badness values.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::jobs::JobOutcome;
use crate::compare::stats::mean_ci;
use crate::model::Needs;
use crate::probe::Table;
use crate::probe::packing::CLOSE_PAIR;
use crate::report::svg::{self, Chart, Series};
use crate::scene::{PackingSpec, Scene};
use std::collections::BTreeMap;

/// The packing family.
pub struct PackingScores;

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

/// Key width (d) for matching g(r) bins across replicas: below the probe's 0.02 d bins.
const G_KEY: f64 = 1e-3;

/// The quantities the probe reports per snapshot, and what each means.
const QUANTITIES: [(&str, &str); 4] = [
    (
        "badness",
        "B = (1/p) sum of (overlap / d)^2 over overlapping pairs",
    ),
    ("close_pairs", "pairs closer than 0.99 d per particle"),
    (
        "kept",
        "fraction of the start's neighbour pairs (closer than 1.2 d) still closer than 1.2 d",
    ),
    (
        "solid_fraction",
        "solid fraction 2 d or more from the walls, the floor and the free surface (column by column)",
    ),
];

/// The family's tables and chart series as they are gathered model by model.
struct Gathered {
    series_table: Table,
    g_table: Table,
    map_table: Table,
    badness_series: Vec<Series>,
    g_series: Vec<Series>,
    panels: Vec<svg::HeatPanel>,
}

/// The map's cells as the probe tiles them: the width in whole cells like the velocity grid.
struct MapCells {
    nx: usize,
    /// Cell width (d).
    cell: f64,
}

impl ScoreFamily for PackingScores {
    fn names(&self) -> &'static [&'static str] {
        &[
            "badness",
            "badness_start",
            "close_pairs",
            "close_pairs_start",
            "kept",
            "solid_fraction",
            "solid_fraction_start",
            "g_max_below_0.99",
        ]
    }

    fn needs(&self, scene: &Scene) -> Needs {
        if scene.compare.packing.is_some() {
            Needs::PACKING
        } else {
            Needs::NONE
        }
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let Some(spec) = &o.scene.compare.packing else {
            return out;
        };
        let mut g = Gathered {
            series_table: Table::new(
                "packing_series",
                &["model", "quantity", "drained [V_p]", "value", "ci95"],
            ),
            g_table: Table::new("g_r", &["model", "stage", "r [d]", "g"]),
            map_table: Table::new(
                "solid_fraction_map",
                &["model", "stage", "x [d]", "z [d]", "solid fraction"],
            ),
            badness_series: Vec::new(),
            g_series: Vec::new(),
            panels: Vec::new(),
        };
        let nx = (o.scene.silo.width() / spec.bin).round().max(1.0) as usize;
        let cells = MapCells {
            nx,
            cell: o.scene.silo.width() / nx as f64,
        };
        for m in 0..o.names.len() {
            let jobs: Vec<&JobOutcome> = o
                .of(m)
                .into_iter()
                .filter(|j| !j.packing.is_empty())
                .collect();
            if jobs.is_empty() {
                continue;
            }
            quantities(o, m, &jobs, spec.snapshots, &mut g, &mut out);
            for (stage, index) in [("start", 0), ("end", spec.snapshots)] {
                stage_structure(o, m, &jobs, (stage, index), spec, &cells, &mut g, &mut out);
            }
        }
        for (variant, value, source) in PACKING_LITERATURE {
            out.push_value(
                &format!("literature ({variant})"),
                "badness",
                None,
                value,
                None,
                source,
            );
        }
        charts(o, spec, g, &mut out);
        out
    }
}

/// Model `m`'s quantities against drained volume and its scores at the start and the end.
/// Snapshots are matched across replicas by their index (a replica that stopped early or
/// skipped a due point lacks some); the start (0) and the end (`end`) every run has.
fn quantities(
    o: &Outcomes,
    m: usize,
    jobs: &[&JobOutcome],
    end: usize,
    g: &mut Gathered,
    out: &mut Scored,
) {
    let name = &o.names[m];
    for (quantity, note) in QUANTITIES {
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
            g.series_table.rows.push(vec![
                name.clone(),
                quantity.into(),
                drained.to_string(),
                mean.to_string(),
                ci.map_or(String::new(), |c| c.to_string()),
            ]);
            points.push((drained, mean));
            let score = match k {
                0 if quantity != "kept" => format!("{quantity}_start"),
                k if k == end => quantity.to_string(),
                _ => continue,
            };
            out.push_value(
                name,
                &score,
                None,
                mean,
                ci,
                &format!("{note}; at {drained:.0} V_p drained"),
            );
        }
        if quantity == "badness" {
            g.badness_series.push(Series {
                label: name.clone(),
                points: points.iter().map(|&(d, b)| (d, b.max(1e-12))).collect(),
                style: svg::STYLES[m % svg::STYLES.len()],
                markers_only: false,
            });
        }
    }
}

/// Replica means of `quantity` at snapshot `index`, keyed by the bin (r) or the cell (x, z):
/// `(r or x, z, mean)`. With `missing_is_zero` a cell a replica lacks counts as empty (it lies
/// above that replica's packing).
fn average(
    jobs: &[&JobOutcome],
    quantity: &str,
    index: usize,
    cell: f64,
    missing_is_zero: bool,
) -> Vec<(f64, f64, f64)> {
    let key = |v: f64, width: f64| (v / width).floor() as i64;
    let mut sums: BTreeMap<(i64, i64), (f64, f64, f64, usize)> = BTreeMap::new();
    for job in jobs {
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
}

/// Model `m`'s g(r) and solid-fraction map at one stage (name, snapshot index), with the
/// largest g below contact at the end.
#[allow(clippy::too_many_arguments)] // the stage's inputs and the two collections it fills
fn stage_structure(
    o: &Outcomes,
    m: usize,
    jobs: &[&JobOutcome],
    (stage, index): (&str, usize),
    spec: &PackingSpec,
    cells: &MapCells,
    g: &mut Gathered,
    out: &mut Scored,
) {
    let name = &o.names[m];
    let end = spec.snapshots;
    let g_r = average(jobs, "g", index, cells.cell, false);
    for &(r, _, v) in &g_r {
        g.g_table.rows.push(vec![
            name.clone(),
            stage.into(),
            r.to_string(),
            v.to_string(),
        ]);
    }
    if index == end {
        // No bin: no centre was far enough from walls and surface to measure g.
        let below: Vec<f64> = g_r
            .iter()
            .filter(|p| p.0 < CLOSE_PAIR)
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
        out.push_value(name, "g_max_below_0.99", None, value, None, note);
    }
    if index == end || m == 0 {
        g.g_series.push(Series {
            label: format!("{name}, {stage}"),
            points: g_r.iter().map(|p| (p.0, p.2)).collect(),
            // The start's curve in the style after the models', so it looks like none of them.
            style: if index == end {
                svg::STYLES[m % svg::STYLES.len()]
            } else {
                svg::STYLES[o.names.len() % svg::STYLES.len()]
            },
            markers_only: false,
        });
    }
    let map = average(jobs, "phi", index, cells.cell, true);
    for &(x, z, v) in &map {
        g.map_table.rows.push(vec![
            name.clone(),
            stage.into(),
            x.to_string(),
            z.to_string(),
            v.to_string(),
        ]);
    }
    if index == end || m == 0 {
        g.panels.push(svg::HeatPanel {
            title: format!("{name}, {stage}"),
            nx: cells.nx,
            bin: cells.cell,
            values: raster(&map, cells),
        });
    }
}

/// The map's values row-major from the floor up, as the heat panels want them; NaN where
/// there is no cell.
fn raster(map: &[(f64, f64, f64)], cells: &MapCells) -> Vec<f64> {
    let key = |v: f64| (v / cells.cell).floor() as i64;
    let nz = map.iter().map(|p| key(p.1) + 1).max().unwrap_or(0).max(0) as usize;
    let mut values = vec![f64::NAN; cells.nx * nz];
    for &(x, z, v) in map {
        let (ix, iz) = (key(x), key(z));
        if (0..cells.nx as i64).contains(&ix) && iz >= 0 {
            values[iz as usize * cells.nx + ix as usize] = v;
        }
    }
    values
}

/// The badness, g(r) and solid-fraction charts, and the family's tables.
fn charts(o: &Outcomes, spec: &PackingSpec, g: Gathered, out: &mut Scored) {
    let drained = o.scene.drained;
    let mut badness_chart = Chart {
        title: "Packing badness B against drained volume".into(),
        x_label: "drained volume [particle volumes]".into(),
        y_label: "B = (1/p) sum (delta / d)^2".into(),
        series: g.badness_series,
        log_x: false,
        log_y: true,
        scatter: false,
    };
    for (k, (variant, value, _)) in PACKING_LITERATURE.iter().enumerate() {
        badness_chart.series.push(Series {
            label: format!("Rycroft 2010: {variant}"),
            points: vec![(drained * 0.5, *value), (drained, *value)],
            // Styles after the models' and the start's, so no line looks like a model.
            style: svg::STYLES[(o.names.len() + 1 + k) % svg::STYLES.len()],
            markers_only: false,
        });
    }
    out.charts
        .push(("badness.svg".into(), badness_chart.to_svg()));
    out.charts.push((
        "g_r.svg".into(),
        Chart {
            title: "Radial distribution function".into(),
            x_label: "r [d]".into(),
            y_label: "g(r)".into(),
            series: g.g_series,
            log_x: false,
            log_y: false,
            scatter: false,
        }
        .to_svg(),
    ));
    out.charts.push((
        "solid_fraction.svg".into(),
        svg::heat_panels(
            &format!(
                "Solid fraction on {} d cells, averaged through the thickness, at the start and after {} V_p drained",
                spec.bin, drained
            ),
            o.scene.silo.width(),
            o.scene.silo.height(),
            &g.panels,
            (0.3, 0.75),
            "solid fraction",
        ),
    ));
    let n = |v: f64| crate::report::number::plain(v);
    out.captions.push((
        "badness.svg".into(),
        format!(
            "Packing badness B (overlaps' squared depth per particle) against drained volume, replica means, on a logarithmic axis: each labelled decade is ten times the one below, and B = 0 cannot be drawn (values below 1e-12 are drawn at 1e-12). The horizontal lines are Rycroft et al. 2010's values (spot model unrelaxed, relaxed after 1 in 10 moves and after every move, and DEM), drawn over the second half of the run only to be labelled: they are levels, not runs. A curve decades below them is a packing with far fewer overlaps than any of theirs, not one off the scale of the physics; DEM's {} is the physical mark.",
            n(PACKING_LITERATURE[3].1)
        ),
    ));
    out.captions.push((
        "g_r.svg".into(),
        "Radial distribution function g(r) at the end of each model's run (replica means), and the first model's at the start. g below r = 0.99 d counts overlapping pairs, which a physical packing has almost none of; `g_max_below_0.99` is its largest bin there.".into(),
    ));
    out.captions.push((
        "solid_fraction.svg".into(),
        format!(
            "Solid fraction on {} d cells, averaged through the thickness and over replicas (a cell a replica lacks counts as empty), for the first model at the start and every model after {} particle volumes drained. The colour bar runs from {} (white) to {} (near black), in lightness as in colour.",
            n(spec.bin),
            n(drained),
            0.3,
            0.75
        ),
    ));
    out.tables.push(g.series_table);
    out.tables.push(g.g_table);
    out.tables.push(g.map_table);
}
