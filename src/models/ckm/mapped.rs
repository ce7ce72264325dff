//! The CKM in a silo whose walls are not a box's (a wedge or conical hopper, a round silo, a
//! reactor's funnel): finite volumes on a grid mapped to each height's cross-section.
//!
//! The cross-section at height `z` is a band `lo(z) <= x <= hi(z)` (a 2D or quasi-2D silo)
//! or a disc of radius `R(z)` about the axis; `s` is `x` in a band and the radius in a disc,
//! and the measure across is `s^m ds` with `m = 0` (band) or `1` (disc). The flow is
//! independent of `y` in a band and of the angle in a disc, so the orifice must span the
//! slab's thickness (a slot) or be a disc on the axis. The model `dv/dz = b s^-m (s^m v_s)_s`
//! with no material through the walls (the velocity `(b v_s, -v)` tangent to them: `b v_s +
//! s_w' v = 0` on a wall `s_w(z)`) is, in conservation form over a cell whose faces move
//! with the walls, `d/dz int_cell v s^m ds = [s^m (b v_s + s_f' v)]` over its faces: the
//! faces' fluxes telescope and vanish at the walls, so the discharge through every height is
//! the orifice's to round-off whatever the grid.
//!
//! The grid has `n` equal cells in the mapped coordinate `xi = (s - lo) / (hi - lo)`; the
//! face flux is second order (central difference for `v_s`, the face mean for `v`); the
//! march in `z` is Crank-Nicolson on the cells' contents, its first steps as two
//! backward-Euler half-steps each (Rannacher) against the orifice's discontinuous data. Each
//! step ends on every requested height and every bend of the walls, so the walls' slope is
//! constant over a step. Observed orders are in `siloflow check ckm` (the cylinder, against
//! the Fourier-Bessel series of `bessel.rs`).

use super::blaw::BLaw;
use crate::model::{FieldSample, SteadyField};
use crate::silo::{Orifice, Section, Silo};
use nalgebra::Point3;

/// One height's cross-section in the scheme's coordinate: `s` from `lo` to `lo + width` (d),
/// and the rate (d per d of height) at which each end moves.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Span {
    lo: f64,
    width: f64,
    lo_slope: f64,
    width_slope: f64,
}

impl Span {
    fn of(section: Section) -> Self {
        match section {
            Section::Band {
                lo,
                hi,
                lo_slope,
                hi_slope,
            } => Self {
                lo,
                width: hi - lo,
                lo_slope,
                width_slope: hi_slope - lo_slope,
            },
            Section::Disc { radius, slope, .. } => Self {
                lo: 0.0,
                width: radius,
                lo_slope: 0.0,
                width_slope: slope,
            },
        }
    }
}

/// The mapped grid: `cells` equal cells across each cross-section, radial in a disc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MappedGrid {
    /// Cells across a band, or from the axis to the wall of a disc.
    pub cells: usize,
    /// Whether `s` is a disc's radius (measure `s ds`) rather than `x` across a band.
    pub radial: bool,
}

impl MappedGrid {
    /// `cells` cells across `silo`'s cross-sections (at least 2).
    pub fn for_silo(silo: &Silo, cells: usize) -> Self {
        Self {
            cells: cells.max(2),
            radial: matches!(silo.section(0.0), Section::Disc { .. }),
        }
    }

    /// Face `f`'s position `s` (d) and its rate of motion with height.
    fn face(&self, span: &Span, f: usize) -> (f64, f64) {
        let xi = f as f64 / self.cells as f64;
        (
            span.lo + xi * span.width,
            span.lo_slope + xi * span.width_slope,
        )
    }

    /// The faces' positions `s` (d) across `silo`'s cross-section at `z` (d), `cells + 1` of
    /// them from the inner wall (or the axis) to the outer.
    pub fn faces(&self, silo: &Silo, z: f64) -> Vec<f64> {
        let span = Span::of(silo.section(z));
        (0..=self.cells).map(|f| self.face(&span, f).0).collect()
    }

    /// `s^m` at `s`.
    fn weight(&self, s: f64) -> f64 {
        if self.radial { s } else { 1.0 }
    }

    /// Each cell's measure `int s^m ds` (d, or d^2 in a disc) into `out`.
    fn measures(&self, span: &Span, out: &mut [f64]) {
        for (i, m) in out.iter_mut().enumerate() {
            let (s0, s1) = (self.face(span, i).0, self.face(span, i + 1).0);
            *m = if self.radial {
                0.5 * (s1 * s1 - s0 * s0)
            } else {
                s1 - s0
            };
        }
    }

    /// The face flux `F_f = lower[f] V_{f-1} + upper[f] V_f` of every face `f = 0..=n`
    /// with `b` (d); the walls' (`f = 0` and `n`) are zero.
    fn coefficients(&self, span: &Span, b: f64, lower: &mut [f64], upper: &mut [f64]) {
        let n = self.cells;
        let h = span.width / n as f64;
        lower[0] = 0.0;
        upper[0] = 0.0;
        lower[n] = 0.0;
        upper[n] = 0.0;
        for f in 1..n {
            let (s, rate) = self.face(span, f);
            let w = self.weight(s);
            lower[f] = w * (-b / h + 0.5 * rate);
            upper[f] = w * (b / h + 0.5 * rate);
        }
    }

    /// The flux `int v s^m ds` of cell values `v` on `span`, times the measure of the rest of
    /// the cross-section (the slab's `thickness` in a band, `2 pi` in a disc): d^2 per time
    /// in 3D, d in 2D. `m` is scratch for the cells' measures.
    fn flux(&self, span: &Span, v: &[f64], thickness: f64, m: &mut [f64]) -> f64 {
        self.measures(span, m);
        let sum: f64 = m.iter().zip(v).map(|(m, v)| m * v).sum();
        sum * if self.radial {
            2.0 * std::f64::consts::PI
        } else {
            thickness
        }
    }
}

/// Whether `silo`'s flow has its walls' symmetry, which the mapped grid assumes: a slot
/// through a band's thickness (no y dependence), or a disc on a round silo's axis.
pub fn has_the_walls_symmetry(silo: &Silo) -> bool {
    match (silo.section(0.0), silo.orifice()) {
        (Section::Band { .. }, Orifice::Slot { .. }) => true,
        (
            Section::Disc { cx, cy, radius, .. },
            Orifice::Disc {
                center_x, center_y, ..
            },
        ) => (center_x - cx).hypot(center_y - cy) <= 1e-9 * radius,
        _ => false,
    }
}

/// The orifice's indicator averaged over each floor cell of `grid` (exact overlaps of the
/// slot's interval, or of the axis's disc with each ring).
pub fn floor_data(silo: &Silo, grid: MappedGrid) -> Vec<f64> {
    let span = Span::of(silo.section(0.0));
    let (cx, _) = silo.orifice().center();
    (0..grid.cells)
        .map(|i| {
            let (s0, s1) = (grid.face(&span, i).0, grid.face(&span, i + 1).0);
            match silo.orifice() {
                Orifice::Disc { radius, .. } if grid.radial => {
                    let r = radius.clamp(s0, s1);
                    (r * r - s0 * s0) / (s1 * s1 - s0 * s0)
                }
                o => {
                    let (a, b) = (cx - o.half_x(), cx + o.half_x());
                    ((s1.min(b) - s0.max(a)) / (s1 - s0)).max(0.0)
                }
            }
        })
        .collect()
}

/// The march's scratch and its count of cell updates.
pub struct MappedMarcher {
    grid: MappedGrid,
    measure0: Vec<f64>,
    measure1: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    rhs: Vec<f64>,
    diag: Vec<f64>,
    sub: Vec<f64>,
    sup: Vec<f64>,
    /// Cell updates so far.
    pub updates: u64,
}

impl MappedMarcher {
    /// A marcher on `grid`.
    pub fn new(grid: MappedGrid) -> Self {
        let n = grid.cells;
        Self {
            grid,
            measure0: vec![0.0; n],
            measure1: vec![0.0; n],
            lower: vec![0.0; n + 1],
            upper: vec![0.0; n + 1],
            rhs: vec![0.0; n],
            diag: vec![0.0; n],
            sub: vec![0.0; n],
            sup: vec![0.0; n],
            updates: 0,
        }
    }

    /// One step of the theta scheme (`theta` 1/2: Crank-Nicolson, 1: backward Euler) of the
    /// cell values `v` from `z0` to `z1` (d) in `silo` with `b(z)`; no bend of the walls lies
    /// strictly between the two heights.
    pub fn step(&mut self, silo: &Silo, b: &BLaw, v: &mut [f64], (z0, z1): (f64, f64), theta: f64) {
        let n = self.grid.cells;
        let dz = z1 - z0;
        let (span0, span1) = (Span::of(silo.section(z0)), Span::of(silo.section_below(z1)));
        let g = self.grid;
        g.measures(&span0, &mut self.measure0);
        g.measures(&span1, &mut self.measure1);
        // The explicit part: the cells' contents at z0 and (1 - theta) dz of their flux.
        g.coefficients(&span0, b.at(z0), &mut self.lower, &mut self.upper);
        let explicit = (1.0 - theta) * dz;
        let flux = |lower: &[f64], upper: &[f64], v: &[f64], f: usize| {
            if f == 0 || f == n {
                0.0
            } else {
                lower[f] * v[f - 1] + upper[f] * v[f]
            }
        };
        for i in 0..n {
            let div =
                flux(&self.lower, &self.upper, v, i + 1) - flux(&self.lower, &self.upper, v, i);
            self.rhs[i] = self.measure0[i] * v[i] + explicit * div;
        }
        // The implicit part: measure1 V - theta dz (F_{i+1} - F_i)(V) = rhs.
        g.coefficients(&span1, b.at(z1), &mut self.lower, &mut self.upper);
        let implicit = theta * dz;
        for i in 0..n {
            self.sub[i] = implicit * self.lower[i];
            self.diag[i] = self.measure1[i] - implicit * (self.lower[i + 1] - self.upper[i]);
            self.sup[i] = -implicit * self.upper[i + 1];
        }
        thomas(&self.sub, &mut self.diag, &self.sup, &mut self.rhs);
        v.copy_from_slice(&self.rhs);
        self.updates += n as u64;
    }
}

/// Solves the tridiagonal system (`sub[i]` multiplies `x[i-1]`, `sup[i]` `x[i+1]`) in place:
/// `rhs` becomes the solution; `diag` is overwritten.
fn thomas(sub: &[f64], diag: &mut [f64], sup: &[f64], rhs: &mut [f64]) {
    let n = diag.len();
    for i in 1..n {
        let w = sub[i] / diag[i - 1];
        diag[i] -= w * sup[i - 1];
        rhs[i] -= w * rhs[i - 1];
    }
    rhs[n - 1] /= diag[n - 1];
    for i in (0..n - 1).rev() {
        rhs[i] = (rhs[i] - sup[i] * rhs[i + 1]) / diag[i];
    }
}

/// Where a march stops: every requested height and every bend of the walls up to `top`
/// (d), and equal steps of at most `dz` (d) between them.
pub fn step_heights(silo: &Silo, heights: &[f64], top: f64, dz: f64) -> Vec<f64> {
    let mut stops: Vec<f64> = heights
        .iter()
        .copied()
        .chain(silo.wall_bends())
        .filter(|&z| z > 0.0 && z < top)
        .chain([top])
        .collect();
    stops.sort_by(f64::total_cmp);
    stops.dedup();
    let mut out = Vec::new();
    let mut z = 0.0;
    for stop in stops {
        let steps = ((stop - z) / dz).ceil().max(1.0) as usize;
        for k in 1..=steps {
            out.push(if k == steps {
                stop
            } else {
                z + (stop - z) * k as f64 / steps as f64
            });
        }
        z = stop;
    }
    out
}

/// Levels a march keeps with `every_step`, at most (besides the requested heights): their
/// spacing, at least `top / 1024`, bounds the field's memory on a fine grid (1024 levels of
/// 4096 cells are 32 MiB) while linear interpolation between them stays far below the
/// scheme's error (the field is smooth in z once off the floor).
const KEPT_LEVELS: f64 = 1024.0;

/// The field marched on `grid` from the orifice to `top` (d) in steps of at most `dz` (d),
/// keeping the levels at `heights` (d) and, with `every_step`, at every step (at most
/// [`KEPT_LEVELS`] of them, evenly spaced); the first
/// `rannacher` steps are backward-Euler half-steps. Also returns the largest relative
/// change of the discharge over the march.
pub fn march(
    silo: &Silo,
    b: &BLaw,
    grid: MappedGrid,
    steps: (f64, f64, usize),
    heights: &[f64],
    every_step: bool,
) -> (MappedField, u64, f64) {
    march_from(
        silo,
        b,
        grid,
        floor_data(silo, grid),
        steps,
        heights,
        every_step,
    )
}

/// [`march`] from the floor's cell values `v` (any data, not only the orifice's).
pub fn march_from(
    silo: &Silo,
    b: &BLaw,
    grid: MappedGrid,
    mut v: Vec<f64>,
    (top, dz, rannacher): (f64, f64, usize),
    heights: &[f64],
    every_step: bool,
) -> (MappedField, u64, f64) {
    let thickness = silo.thickness().unwrap_or(1.0);
    let q0 = grid.flux(
        &Span::of(silo.section(0.0)),
        &v,
        thickness,
        &mut vec![0.0; grid.cells],
    );
    let mut levels = vec![0.0];
    let mut data = vec![v.clone()];
    let mut marcher = MappedMarcher::new(grid);
    let mut drift = 0.0f64;
    let mut z = 0.0;
    let spacing = top / KEPT_LEVELS;
    let mut measures = vec![0.0; grid.cells];
    for (k, z1) in step_heights(silo, heights, top, dz).into_iter().enumerate() {
        if k < rannacher {
            let mid = 0.5 * (z + z1);
            marcher.step(silo, b, &mut v, (z, mid), 1.0);
            marcher.step(silo, b, &mut v, (mid, z1), 1.0);
        } else {
            marcher.step(silo, b, &mut v, (z, z1), 0.5);
        }
        z = z1;
        let q = grid.flux(&Span::of(silo.section(z)), &v, thickness, &mut measures);
        drift = drift.max(((q - q0) / q0).abs());
        let due = every_step && z - levels[levels.len() - 1] >= spacing * (1.0 - 1e-9);
        if due || heights.contains(&z) || z == top {
            levels.push(z);
            data.push(v.clone());
        }
    }
    let field = MappedField {
        silo: silo.clone(),
        grid,
        levels,
        data,
        b: b.clone(),
    };
    (field, marcher.updates, drift)
}

/// A field known on the mapped grid's levels: Catmull-Rom (C1) across, the walls' ghost
/// cells from the no-penetration condition, linear between levels in z; below the first
/// level and above the last it takes the nearest level; zero outside the silo.
#[derive(Debug, Clone)]
pub struct MappedField {
    silo: Silo,
    grid: MappedGrid,
    /// Heights (d) of the stored levels, increasing, the floor first.
    levels: Vec<f64>,
    /// The downward velocity's cell averages at each level.
    data: Vec<Vec<f64>>,
    b: BLaw,
}

impl MappedField {
    /// The grid the levels are on.
    pub fn grid(&self) -> MappedGrid {
        self.grid
    }

    /// The cell values at the stored level `z` (d), if there is one.
    pub fn level(&self, z: f64) -> Option<&[f64]> {
        let k = self.levels.iter().position(|&l| l == z)?;
        Some(&self.data[k])
    }

    /// The relative L2 difference (by measure) between this field's level at `z` (d) and
    /// `coarse`'s, on a grid half as fine (this one's cells averaged in pairs), over 3:
    /// Richardson's estimate of this field's error for a second-order scheme.
    pub fn richardson(&self, coarse: &MappedField, z: f64) -> Option<f64> {
        let (fine, coarse_v) = (self.level(z)?, coarse.level(z)?);
        let span = Span::of(self.silo.section(z));
        let mut mf = vec![0.0; self.grid.cells];
        self.grid.measures(&span, &mut mf);
        let mut mc = vec![0.0; coarse.grid.cells];
        coarse.grid.measures(&span, &mut mc);
        let (mut num, mut den) = (0.0, 0.0);
        for (i, (&c, &m)) in coarse_v.iter().zip(&mc).enumerate() {
            let restricted = (mf[2 * i] * fine[2 * i] + mf[2 * i + 1] * fine[2 * i + 1]) / m;
            num += m * (restricted - c).powi(2);
            den += m * restricted * restricted;
        }
        Some((num / den).sqrt() / 3.0)
    }

    /// `(v, dv/ds)` at `s` (d) on level `k`.
    fn at_level(&self, k: usize, s: f64) -> (f64, f64) {
        let z = self.levels[k];
        let span = Span::of(self.silo.section(z));
        let v = &self.data[k];
        let n = self.grid.cells;
        let h = span.width / n as f64;
        let b = self.b.at(z);
        // Two ghost cells beyond each wall. The first from the scheme's own wall condition,
        // b (V_g - V_w) / h + s_w' (V_g + V_w) / 2 = 0; the second so that the Catmull-Rom
        // interpolant meets the condition b v_s + s_w' v = 0 exactly on the wall (its value
        // there 9/16 (p1 + p2) - 1/16 (p0 + p3), its slope (11/8 (p2 - p1) - 1/8 (p3 - p0))
        // / h); with vertical walls these are the mirror images. The axis is a mirror.
        let k = b / h;
        let (out_slope, in_slope) = (span.lo_slope + span.width_slope, span.lo_slope);
        let (near, next) = (v[n - 1], v[n - 2]);
        let out1 = near * (k - 0.5 * out_slope) / (k + 0.5 * out_slope);
        let out2 = (k * (1.375 * (out1 - near) + 0.125 * next)
            + out_slope * (0.5625 * (near + out1) - 0.0625 * next))
            / (0.125 * k + 0.0625 * out_slope);
        let (in1, in2) = if self.grid.radial {
            (v[0], v[1])
        } else {
            let (near, next) = (v[0], v[1]);
            let in1 = near * (k + 0.5 * in_slope) / (k - 0.5 * in_slope);
            let in2 = -(k * (1.375 * (near - in1) - 0.125 * next)
                + in_slope * (0.5625 * (in1 + near) - 0.0625 * next))
                / (0.125 * k - 0.0625 * in_slope);
            (in1, in2)
        };
        let value = |j: i64| -> f64 {
            match j - n as i64 {
                0 => out1,
                1 => out2,
                _ if j == -1 => in1,
                _ if j == -2 => in2,
                _ => v[j as usize],
            }
        };
        let u = ((s - span.lo) / h - 0.5).clamp(-0.5, n as f64 - 0.5);
        let i = u.floor();
        let (w, dw) = super::field::catmull_rom(u - i);
        let i = i as i64;
        let (mut val, mut der) = (0.0, 0.0);
        for (off, (w, dw)) in w.iter().zip(dw).enumerate() {
            let x = value(i - 1 + off as i64);
            val += w * x;
            der += dw * x;
        }
        (val, der / h)
    }
}

impl SteadyField for MappedField {
    fn sample(&self, p: Point3<f64>) -> FieldSample {
        let zero = FieldSample {
            down: 0.0,
            horizontal: [0.0; 2],
        };
        if !self.silo.contains(p.x, p.y, p.z.max(0.0)) {
            return zero;
        }
        let (s, away) = match self.silo.section(p.z.max(0.0)) {
            Section::Band { .. } => (p.x, [1.0, 0.0]),
            Section::Disc { cx, cy, .. } => {
                let (dx, dy) = (p.x - cx, p.y - cy);
                let r = dx.hypot(dy);
                (r, if r > 0.0 { [dx / r, dy / r] } else { [0.0; 2] })
            }
        };
        let last = self.levels.len() - 1;
        let k = self
            .levels
            .partition_point(|&l| l <= p.z)
            .clamp(1, last.max(1))
            - 1;
        let (v, dv) = if last == 0 || p.z <= self.levels[0] {
            self.at_level(0, s)
        } else if p.z >= self.levels[last] {
            self.at_level(last, s)
        } else {
            let (z0, z1) = (self.levels[k], self.levels[k + 1]);
            let t = (p.z - z0) / (z1 - z0);
            let (a, b) = (self.at_level(k, s), self.at_level(k + 1, s));
            ((1.0 - t) * a.0 + t * b.0, (1.0 - t) * a.1 + t * b.1)
        };
        let u = self.b.at(p.z.max(0.0)) * dv;
        FieldSample {
            down: v,
            horizontal: [u * away[0], u * away[1]],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::silo::ShapeKeys;

    fn shaped(
        width: Option<f64>,
        thickness: Option<f64>,
        orifice: Orifice,
        keys: ShapeKeys,
    ) -> Silo {
        let (w, t) = keys.bounding_box(width, thickness).unwrap();
        Silo::new(w, t, 60.0, orifice)
            .unwrap()
            .with_shape(&keys)
            .unwrap()
    }

    #[test]
    fn the_flow_runs_along_an_inclined_wall_and_is_zero_outside() {
        let wedge = shaped(
            Some(30.0),
            None,
            Orifice::Slot {
                center_x: 15.0,
                half_width: 2.0,
            },
            ShapeKeys {
                shape: Some("wedge".into()),
                half_angle: Some(30.0),
                ..Default::default()
            },
        );
        let grid = MappedGrid::for_silo(&wedge, 256);
        let (field, _, _) = march(
            &wedge,
            &BLaw::Constant(1.0),
            grid,
            (12.0, 0.02, 2),
            &[10.0],
            false,
        );
        let Section::Band { hi, hi_slope, .. } = wedge.section(10.0) else {
            panic!("a band")
        };
        // At the right wall the velocity (u, -v) is along the wall's tangent (slope, 1):
        // u = -slope v, which the interpolant meets on the wall to rounding.
        let at = field.sample(Point3::new(hi, 0.0, 10.0));
        let along = at.horizontal[0] + hi_slope * at.down;
        assert!(at.down > 0.0 && along.abs() < 1e-9 * at.down, "{at:?}");
        let Section::Band { lo, lo_slope, .. } = wedge.section(10.0) else {
            panic!("a band")
        };
        let left = field.sample(Point3::new(lo, 0.0, 10.0));
        let along = left.horizontal[0] + lo_slope * left.down;
        assert!(along.abs() < 1e-9 * left.down, "{left:?}");
        // Towards the axis on the way down, and nothing outside the walls.
        let inside = field.sample(Point3::new(hi - 1.0, 0.0, 10.0));
        assert!(inside.horizontal[0] < 0.0, "{inside:?}");
        let outside = field.sample(Point3::new(hi + 0.5, 0.0, 10.0));
        assert_eq!((outside.down, outside.horizontal), (0.0, [0.0; 2]));
    }

    #[test]
    fn the_discharge_is_kept_through_a_wedge_and_a_funnel() {
        let wedge = shaped(
            Some(30.0),
            None,
            Orifice::Slot {
                center_x: 15.0,
                half_width: 2.0,
            },
            ShapeKeys {
                shape: Some("wedge".into()),
                half_angle: Some(30.0),
                ..Default::default()
            },
        );
        let funnel = shaped(
            None,
            None,
            Orifice::Disc {
                center_x: 12.0,
                center_y: 12.0,
                radius: 3.0,
            },
            ShapeKeys {
                shape: Some("funnel".into()),
                radius: Some(12.0),
                half_angle: Some(45.0),
                outlet_radius: Some(3.0),
                outlet_length: Some(4.0),
                ..Default::default()
            },
        );
        for silo in [wedge, funnel] {
            let grid = MappedGrid::for_silo(&silo, 64);
            let (_, _, drift) = march(
                &silo,
                &BLaw::Constant(1.0),
                grid,
                (40.0, 0.1, 2),
                &[],
                false,
            );
            assert!(drift < 1e-12, "{} drift {drift:e}", silo.shape_name());
        }
    }
}
