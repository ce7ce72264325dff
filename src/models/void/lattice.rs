//! Lattices of particle sites filling a silo, with "up" edges to the nearest neighbours in the
//! layer above: 2D triangular, FCC with [111] up, FCC with [001] up and BCC with [001] up.
//!
//! The edge set is a petgraph CSR graph (`petgraph::csr::Csr`, `u32` indices): the hot loop of
//! the void model needs exactly "the up-neighbours of site s" as a contiguous slice, which CSR
//! gives with one offset lookup and no per-node allocation. Sites are numbered layer by layer,
//! row by row, so a site's up-neighbours lie close to it in memory.
//!
//! In a silo periodic through its thickness (`silo.periodic_y`) a 3D lattice wraps: its
//! sites fill `0 <= y < T` (no wall clearance in y) and up-edges cross the seam to the
//! nearest image, so every site away from the side walls has its full set of up-neighbours
//! and no void is lost or deflected at a front or back wall. That needs the thickness to be a
//! whole number of the lattice's periods in y (at least two, so that a site's up-neighbours
//! are distinct sites): [`LatticeKind::y_period`]; other thicknesses are refused, naming the
//! nearest valid ones. A 2D lattice in a periodic slab is unchanged (one mid-plane layer:
//! nothing in it depends on y).

use crate::error::InvalidField;
use crate::rng::SimRng;
use crate::silo::{Orifice, Silo};
use petgraph::csr::Csr;
use rand::RngExt;
use std::collections::HashMap;
use std::f64::consts::SQRT_2;

/// The lattice types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatticeKind {
    /// 2D triangular: rows `sqrt(3)/2 d` apart, alternate rows offset by `d/2`.
    Triangular,
    /// FCC with [111] up: triangular layers `sqrt(2/3) d` apart, stacked ABC.
    Fcc111,
    /// FCC with [001] up: square layers of side `d`, `d/sqrt 2` apart, alternately offset.
    Fcc001,
    /// BCC with [001] up: square layers of side `2/sqrt(3) d`, `1/sqrt(3) d` apart.
    Bcc001,
}

impl LatticeKind {
    /// All kinds, for checks.
    pub const ALL: [LatticeKind; 4] = [
        LatticeKind::Triangular,
        LatticeKind::Fcc111,
        LatticeKind::Fcc001,
        LatticeKind::Bcc001,
    ];

    /// The name used in scenes.
    pub fn name(self) -> &'static str {
        match self {
            LatticeKind::Triangular => "triangular",
            LatticeKind::Fcc111 => "fcc111",
            LatticeKind::Fcc001 => "fcc001",
            LatticeKind::Bcc001 => "bcc001",
        }
    }

    /// Parses a scene name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Whether the lattice is three-dimensional.
    pub fn is_3d(self) -> bool {
        self != LatticeKind::Triangular
    }

    /// Vertical distance between layers (d).
    pub fn layer_spacing(self) -> f64 {
        match self {
            LatticeKind::Triangular => 3f64.sqrt() / 2.0,
            LatticeKind::Fcc111 => (2.0f64 / 3.0).sqrt(),
            LatticeKind::Fcc001 => 1.0 / SQRT_2,
            LatticeKind::Bcc001 => 1.0 / 3f64.sqrt(),
        }
    }

    /// Horizontal positions of layer `k`'s sites in an unbounded plane, as a generator over
    /// integer indices: `(x, y)` of site `(i, j)` (d). The caller keeps those inside the box.
    fn site(self, k: usize, i: i64, j: i64) -> (f64, f64) {
        let (i, j) = (i as f64, j as f64);
        match self {
            LatticeKind::Triangular => (i + 0.5 * (k % 2) as f64, 0.0),
            LatticeKind::Fcc111 => {
                // ABC stacking: shifts (0, 0), (1/2, sqrt3/6), (1, sqrt3/3) of a triangular net.
                let h = 3f64.sqrt() / 2.0;
                let s = (k % 3) as f64;
                (i + 0.5 * (j.rem_euclid(2.0)) + 0.5 * s, j * h + s * h / 3.0)
            }
            LatticeKind::Fcc001 => {
                let s = 0.5 * (k % 2) as f64;
                (i + s, j + s)
            }
            LatticeKind::Bcc001 => {
                let a = 2.0 / 3f64.sqrt();
                let s = 0.5 * a * (k % 2) as f64;
                (i * a + s, j * a + s)
            }
        }
    }

    /// The lattice's period through the thickness (d): the triangular net's rectangular cell
    /// `sqrt 3` for fcc111 (the ABC stacking shifts every row alike), the square side for
    /// fcc001 and bcc001; `None` for the 2D lattice.
    pub fn y_period(self) -> Option<f64> {
        match self {
            LatticeKind::Triangular => None,
            LatticeKind::Fcc111 => Some(3f64.sqrt()),
            LatticeKind::Fcc001 => Some(1.0),
            LatticeKind::Bcc001 => Some(2.0 / 3f64.sqrt()),
        }
    }

    /// The spacing of the integer generator in x and y (d), to bound index ranges.
    fn generator_spacing(self) -> (f64, f64) {
        match self {
            LatticeKind::Triangular => (1.0, 1.0),
            LatticeKind::Fcc111 => (1.0, 3f64.sqrt() / 2.0),
            LatticeKind::Fcc001 => (1.0, 1.0),
            LatticeKind::Bcc001 => (2.0 / 3f64.sqrt(), 2.0 / 3f64.sqrt()),
        }
    }

    /// The diffusion length from the geometry alone, `b = <|h|^2> / (2 d_h dz)` (d), for the
    /// unbounded lattice (every site with its full set of up-neighbours).
    pub fn b_geometric(self) -> f64 {
        let (h2, dh) = match self {
            LatticeKind::Triangular => (0.25, 1.0),
            LatticeKind::Fcc111 => (1.0 / 3.0, 2.0),
            LatticeKind::Fcc001 => (0.5, 2.0),
            LatticeKind::Bcc001 => (2.0 / 3.0, 2.0),
        };
        h2 / (2.0 * dh * self.layer_spacing())
    }
}

/// Sites and their up-edges for one silo.
#[derive(Debug, Clone)]
pub struct Lattice {
    /// The kind.
    pub kind: LatticeKind,
    /// Nearest-neighbour distance (d): 1 for a lattice of particles, another value for a
    /// lattice of cells of that size ([`Lattice::build_spaced`]); every length of the lattice
    /// (positions, layer spacing, b) scales with it.
    pub spacing: f64,
    /// Site positions `(x, y, z)` (d), layer by layer.
    pub positions: Vec<[f64; 3]>,
    /// First site of each layer, plus the total at the end.
    pub layer_start: Vec<u32>,
    /// Up-edges: site -> nearest neighbours in the layer above.
    pub up: Csr<(), (), petgraph::Directed, u32>,
    /// Bottom-layer sites whose cells lie over the orifice, wholly or in part (the opening
    /// must also hold one site's centre).
    pub orifice_sites: Vec<u32>,
    /// Per orifice site, the fraction of its cell over the opening, in (0, 1]: voids enter
    /// at a site in proportion to it ([`pick_entry`]), so the source is the opening itself
    /// whatever the spacing, not the whole cells whose centres it covers (which made the
    /// effective opening, its width and its number of columns, jump as the spacing changed).
    pub orifice_weights: Vec<f64>,
    /// The period in y (d) when the lattice wraps there (a 3D lattice in a periodic silo).
    pub period_y: Option<f64>,
}

/// The bottom-layer sites (`bottom`, d) whose cells lie over the orifice, wholly or in part,
/// and each one's share: the fraction of its cell over the opening. A site's cell is the
/// rectangle reaching half-way to the next site of its row and to the next row (a brick tiling of the layer, as the rows are offset), the
/// whole thickness for a single row through the slab. Slots and rectangles overlap cells
/// exactly; a disc is sampled at 64 x 64 points of the cell.
fn orifice_cells(bottom: &[[f64; 3]], silo: &Silo) -> (Vec<u32>, Vec<f64>) {
    let row_y = bottom.first().map_or(0.0, |p| p[1]);
    let row_x: Vec<f64> = bottom
        .iter()
        .filter(|p| (p[1] - row_y).abs() < EPS)
        .map(|p| p[0])
        .collect();
    let ys: Vec<f64> = bottom.iter().map(|p| p[1]).collect();
    let gx = smallest_gap(row_x, EPS).min(silo.width());
    let gy = smallest_gap(ys, EPS);
    let thickness = silo.thickness().unwrap_or(1.0);
    let overlap = |a: f64, b: f64, c: f64, d: f64| (b.min(d) - a.max(c)).max(0.0);
    let fraction = |p: [f64; 3]| -> f64 {
        let (x0, x1) = (p[0] - gx / 2.0, p[0] + gx / 2.0);
        let (y0, y1) = if gy.is_finite() {
            (p[1] - gy / 2.0, p[1] + gy / 2.0)
        } else {
            (0.0, thickness)
        };
        match silo.orifice() {
            Orifice::Slot {
                center_x,
                half_width,
            } => overlap(x0, x1, center_x - half_width, center_x + half_width) / gx,
            Orifice::Rect {
                center_x,
                center_y,
                half_x,
                half_y,
            } => {
                overlap(x0, x1, center_x - half_x, center_x + half_x) / gx
                    * overlap(y0, y1, center_y - half_y, center_y + half_y)
                    / (y1 - y0)
            }
            Orifice::Disc { .. } => {
                const N: usize = 64;
                let inside = (0..N * N)
                    .filter(|k| {
                        let u = (k % N) as f64 + 0.5;
                        let v = (k / N) as f64 + 0.5;
                        silo.orifice_contains(
                            x0 + u * (x1 - x0) / N as f64,
                            y0 + v * (y1 - y0) / N as f64,
                        )
                    })
                    .count();
                inside as f64 / (N * N) as f64
            }
        }
    };
    bottom
        .iter()
        .enumerate()
        .filter_map(|(s, &p)| {
            let f = fraction(p);
            // Whole cells exactly 1, so an opening of whole cells draws as it always did.
            (f > 1e-12).then_some((s as u32, if f > 1.0 - 1e-12 { 1.0 } else { f }))
        })
        .unzip()
}

/// The smallest gap above `eps` (d) between the sorted `values` (d); infinite when there is
/// none (a single distinct value).
fn smallest_gap(mut values: Vec<f64>, eps: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&gap| gap > eps)
        .fold(f64::INFINITY, f64::min)
}

/// One of `candidates` (indices into the orifice list) with probability proportional to
/// `weights[candidate]`: uniform, with the same draw as before weights existed, when every
/// candidate's cell lies wholly over the opening. `None` without candidates.
pub fn pick_entry(candidates: &[usize], weights: &[f64], rng: &mut SimRng) -> Option<usize> {
    if candidates.is_empty() {
        return None;
    }
    if candidates.iter().all(|&c| weights[c] == 1.0) {
        return Some(candidates[rng.random_range(0..candidates.len())]);
    }
    let total: f64 = candidates.iter().map(|&c| weights[c]).sum();
    let mut u = rng.random::<f64>() * total;
    for &c in candidates {
        u -= weights[c];
        if u < 0.0 {
            return Some(c);
        }
    }
    candidates.last().copied()
}

/// The sites of `kind` in `silo` (d), layer by layer for `layers` layers, with the index of
/// each layer's first site (and one past the last): centres at least `d/2` from the walls
/// (inclined or curved ones included: the lattice is cut by the shape, so a void only moves
/// to up-neighbours inside) and floor; with `period_y` (d), one period in y, half open.
fn sites(
    kind: LatticeKind,
    silo: &Silo,
    period_y: Option<f64>,
    layers: usize,
) -> (Vec<[f64; 3]>, Vec<u32>) {
    let (w, t) = (silo.width(), silo.thickness().unwrap_or(1.0));
    let boxed = silo.is_box();
    let inside = |x: f64, y: f64, z: f64| {
        let inside_y = match period_y {
            // One period, half open: the site at y = T is the image of the one at 0.
            Some(t) => y >= -EPS && y < t - EPS,
            None => !kind.is_3d() || (y >= 0.5 - EPS && y <= t - 0.5 + EPS),
        };
        if boxed {
            x >= 0.5 - EPS && x <= w - 0.5 + EPS && inside_y
        } else {
            // Cut by the walls: a particle's centre at least d/2 from every wall.
            inside_y && silo.nearest_wall(x, y, z).distance >= 0.5 - EPS
        }
    };
    let mid_plane = silo.thickness().map_or(0.0, |t| t / 2.0);
    let dz = kind.layer_spacing();
    let (sx, sy) = kind.generator_spacing();
    let (ni, nj) = (
        (w / sx).ceil() as i64 + 2,
        if kind.is_3d() {
            (t / sy).ceil() as i64 + 2
        } else {
            0
        },
    );
    let mut positions = Vec::new();
    let mut layer_start = vec![0u32];
    for k in 0..layers {
        let z = 0.5 + k as f64 * dz;
        for j in -2..=nj {
            for i in -2..=ni {
                let (x, y) = kind.site(k, i, j);
                // Shift so the first column sits at x = 1/2 (and y = 1/2).
                let (x, y) = (x + 0.5, if kind.is_3d() { y + 0.5 } else { mid_plane });
                if inside(x, y, z) {
                    // A periodic row within EPS below 0 is the row at 0.
                    let y = if period_y.is_some() { y.max(0.0) } else { y };
                    positions.push([x, y, z]);
                }
            }
            if !kind.is_3d() {
                break;
            }
        }
        layer_start.push(positions.len() as u32);
    }
    (positions, layer_start)
}

/// The up-edges `(site, site above)` of the sites `positions` (d) in layers `layer_start`,
/// sorted: pairs 1 d apart in consecutive layers (across the seam when periodic with
/// `period_y`, d), found by a hash of the layer above on a unit grid.
fn up_edges(positions: &[[f64; 3]], layer_start: &[u32], period_y: Option<f64>) -> Vec<(u32, u32)> {
    let cell = |x: f64, y: f64| ((x.floor()) as i64, (y.floor()) as i64);
    let mut edges: Vec<(u32, u32)> = Vec::new();
    for k in 0..layer_start.len() - 2 {
        let above = layer_start[k + 1]..layer_start[k + 2];
        let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        for s in above.clone() {
            let p = positions[s as usize];
            grid.entry(cell(p[0], p[1])).or_default().push(s);
        }
        // The images of a site to look from: itself, and across the seam when periodic
        // (with two periods or more a neighbour is found through one image only).
        let shifts: &[f64] = match period_y {
            Some(t) => &[-t, 0.0, t],
            None => &[0.0],
        };
        for s in layer_start[k]..layer_start[k + 1] {
            let p0 = positions[s as usize];
            let mut ups = Vec::new();
            for &shift in shifts {
                let p = [p0[0], p0[1] + shift, p0[2]];
                let (cx, cy) = cell(p[0], p[1]);
                for gy in cy - 1..=cy + 1 {
                    for gx in cx - 1..=cx + 1 {
                        for &q in grid.get(&(gx, gy)).map_or(&[][..], |v| v.as_slice()) {
                            let r = positions[q as usize];
                            let d2 = (r[0] - p[0]).powi(2)
                                + (r[1] - p[1]).powi(2)
                                + (r[2] - p[2]).powi(2);
                            if (d2 - 1.0).abs() < 1e-6 {
                                ups.push(q);
                            }
                        }
                    }
                }
            }
            ups.sort_unstable();
            debug_assert!(ups.windows(2).all(|w| w[0] != w[1]), "an up-edge twice");
            edges.extend(ups.into_iter().map(|q| (s, q)));
        }
    }
    edges
}

/// Tolerance (d) when matching neighbour distances and wall clearances: far below any lattice
/// spacing, far above round-off.
const EPS: f64 = 1e-9;

impl Lattice {
    /// Fills `silo` with `kind`: particle centres at least `d/2` from walls and floor, layers up
    /// to `d/2` below the top; a 2D lattice in a 3D silo fills the mid-plane (quasi-2D).
    /// Errors: a 3D lattice in a 2D silo, a silo too small for one site, an orifice over no site.
    pub fn build(kind: LatticeKind, silo: &Silo, field: &str) -> Result<Self, InvalidField> {
        // A 2D lattice in a 3D silo is the quasi-2D case: one layer in the slab's mid-plane.
        if kind.is_3d() && !silo.is_3d() {
            return Err(InvalidField::new(
                format!("{field}.lattice"),
                format!(
                    "{} is a 3D lattice but the silo is 2D (give silo.thickness)",
                    kind.name()
                ),
            ));
        }
        let (w, t) = (silo.width(), silo.thickness().unwrap_or(1.0));
        let period_y = if kind.is_3d() { silo.period_y() } else { None };
        if let Some(t) = period_y {
            check_whole_periods(kind, t, field)?;
        }
        let dz = kind.layer_spacing();
        let layers = ((silo.height() - 1.0) / dz).floor() as i64 + 1;
        if layers < 1 || w < 1.0 || (kind.is_3d() && t < 1.0) {
            return Err(InvalidField::new(
                "silo",
                "too small for one particle site (width, thickness and height must be at least 1 d)",
            ));
        }
        let (positions, layer_start) = sites(kind, silo, period_y, layers as usize);
        let edges = up_edges(&positions, &layer_start, period_y);
        let mut up = Csr::from_sorted_edges(&edges).expect("edges are generated in sorted order");
        while up.node_count() < positions.len() {
            up.add_node(());
        }
        let bottom = &positions[..layer_start[1] as usize];
        let (orifice_sites, orifice_weights) = orifice_cells(bottom, silo);
        // An opening must hold a site's centre: one narrower than a cell drains nothing.
        if !bottom.iter().any(|p| silo.orifice_contains(p[0], p[1])) {
            return Err(InvalidField::new(
                "silo.orifice",
                format!(
                    "no site of the {} lattice's bottom layer lies over the orifice (site centres are 1/2 d from the walls, 1 d apart)",
                    kind.name()
                ),
            ));
        }
        Ok(Self {
            kind,
            spacing: 1.0,
            positions,
            layer_start,
            up,
            orifice_sites,
            orifice_weights,
            period_y,
        })
    }

    /// Fills `silo` with `kind` at nearest-neighbour distance `spacing` (d): sites are cells
    /// of that size, centred `spacing / 2` from the walls and floor, so the lattice's b is
    /// `spacing` times the unit lattice's. Built as the unit lattice in the silo measured in
    /// units of `spacing`, then scaled back; `spacing = 1` is exactly [`Lattice::build`].
    /// `spacing` must be positive and finite (the scene's validation also bounds it by the
    /// silo); errors as [`Lattice::build`], with the spacing named where it is the cause.
    pub fn build_spaced(
        kind: LatticeKind,
        silo: &Silo,
        spacing: f64,
        field: &str,
    ) -> Result<Self, InvalidField> {
        if spacing == 1.0 {
            return Self::build(kind, silo, field);
        }
        let mut lattice = Self::build(kind, &silo.in_units_of(spacing), field).map_err(|e| {
            if e.field.ends_with(".lattice") {
                e
            } else {
                InvalidField::new(
                    format!("{field}.spacing"),
                    format!(
                        "a {} lattice of spacing {} d leaves no site {}",
                        kind.name(),
                        crate::settings::num(spacing),
                        if e.field == "silo.orifice" {
                            "of its bottom layer over the orifice (site centres are spacing / 2 from the walls, spacing apart)"
                        } else {
                            "in the silo"
                        }
                    ),
                )
            }
        })?;
        for p in &mut lattice.positions {
            for c in p.iter_mut() {
                *c *= spacing;
            }
        }
        lattice.spacing = spacing;
        lattice.period_y = lattice.period_y.map(|t| t * spacing);
        Ok(lattice)
    }

    /// `to - from` (d) between two points of the lattice's box, across the seam to the nearest
    /// image when the lattice wraps in y.
    #[inline]
    pub fn displacement(&self, from: [f64; 3], to: [f64; 3]) -> [f64; 3] {
        let mut d = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
        if let Some(t) = self.period_y {
            d[1] -= t * (d[1] / t).round();
        }
        d
    }

    /// The cell a site stands for in the velocity profile's lattice coarse-graining:
    /// `[x period, layer spacing]` (d). The x period is the smallest gap between distinct
    /// columns (`spacing / 2` on the triangular lattice, whose rows are offset by half a
    /// spacing); every column lies a whole number of periods from the first on the lattices
    /// built here, so spreading each move over one period makes the x-density of columns
    /// uniform, and over one layer spacing the density of layers. A period is 0 where there
    /// is a single column or layer.
    pub fn cell(&self) -> [f64; 2] {
        let first_layer = |k: usize| {
            self.positions
                .get(self.layer_start[k] as usize)
                .map(|p| p[2])
        };
        let layer = match (first_layer(0), self.layer_start.get(2).and(first_layer(1))) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        [
            Some(smallest_gap(
                self.positions.iter().map(|p| p[0]).collect(),
                EPS * self.spacing,
            ))
            .filter(|g| g.is_finite())
            .unwrap_or(0.0),
            layer,
        ]
    }

    /// Number of sites.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no sites (never, for a built lattice).
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The up-neighbours of `site`.
    #[inline]
    pub fn up(&self, site: u32) -> &[u32] {
        self.up.neighbors_slice(site)
    }

    /// Layer index of `site`.
    pub fn layer_of(&self, site: u32) -> usize {
        self.layer_start.partition_point(|&s| s <= site) - 1
    }

    /// `<|h|^2> / (2 d_h dz)` (d) averaged over the sites whose up-edges are complete (away
    /// from the walls): the geometric b measured on the built graph.
    pub fn b_from_graph(&self) -> f64 {
        let full = (0..self.len() as u32)
            .map(|s| self.up(s).len())
            .max()
            .unwrap_or(0);
        let (mut sum, mut count) = (0.0, 0usize);
        for s in 0..self.layer_start[self.layer_start.len() - 2] {
            let ups = self.up(s);
            if ups.len() != full {
                continue;
            }
            let p = self.positions[s as usize];
            for &q in ups {
                let h = self.displacement(p, self.positions[q as usize]);
                sum += h[0] * h[0] + h[1] * h[1];
                count += 1;
            }
        }
        let dh = if self.kind.is_3d() { 2.0 } else { 1.0 };
        sum / count as f64 / (2.0 * dh * self.kind.layer_spacing() * self.spacing)
    }
}

/// Refuses a periodic thickness `t` (d) that is not a whole number (at least 2) of `kind`'s
/// periods in y, naming the nearest thicknesses that are; `field` is the model's table
/// (`model[k]`). Scene validation calls it (before anything is built) and so does
/// [`Lattice::build`].
pub fn check_whole_periods(kind: LatticeKind, t: f64, field: &str) -> Result<(), InvalidField> {
    let Some(p) = kind.y_period() else {
        return Ok(());
    };
    let n = t / p;
    let whole = n.round();
    if whole >= 2.0 && (n - whole).abs() < 1e-9 * n.max(1.0) {
        return Ok(());
    }
    let below = n.floor().max(2.0);
    let above = (below + 1.0).max(n.ceil());
    let nearest = if n.floor() >= 2.0 && below != above {
        format!("{:.4} d or {:.4} d", below * p, above * p)
    } else {
        format!("{:.4} d or more", 2.0 * p)
    };
    Err(InvalidField::new(
        "silo.thickness",
        format!(
            "{} d is not a whole number (at least 2) of the {} lattice's periods in y ({:.4} d) of {field}, which a periodic thickness needs; the nearest that are: {nearest}",
            crate::settings::num(t),
            kind.name(),
            p
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::silo::Orifice;
    use approx::assert_relative_eq;

    fn silo(kind: LatticeKind) -> Silo {
        let orifice = Orifice::Slot {
            center_x: 6.0,
            half_width: 1.5,
        };
        Silo::new(12.0, kind.is_3d().then_some(8.0), 10.0, orifice).unwrap()
    }

    #[test]
    fn neighbour_counts_and_geometric_b() {
        for (kind, ups, b) in [
            (LatticeKind::Triangular, 2, 1.0 / (4.0 * 3f64.sqrt())),
            (LatticeKind::Fcc111, 3, 0.102),
            (LatticeKind::Fcc001, 4, 0.177),
            (LatticeKind::Bcc001, 4, 1.0 / (2.0 * 3f64.sqrt())),
        ] {
            let lattice = Lattice::build(kind, &silo(kind), "model[0]").unwrap();
            let most = (0..lattice.len() as u32)
                .map(|s| lattice.up(s).len())
                .max()
                .unwrap();
            assert_eq!(most, ups, "{}", kind.name());
            assert_relative_eq!(
                lattice.b_from_graph(),
                kind.b_geometric(),
                max_relative = 1e-12
            );
            assert_relative_eq!(kind.b_geometric(), b, max_relative = 5e-3);
            for p in &lattice.positions {
                assert!(p[0] >= 0.5 - EPS && p[0] <= 11.5 + EPS && p[2] >= 0.5);
            }
        }
    }
}
