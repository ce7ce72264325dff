//! Silo geometry: the walls (a box, a wedge or conical hopper, a round silo, a reactor's
//! funnel), the floor at `z = 0` and an orifice in the floor.
//!
//! Lengths are in particle diameters `d`. `x` runs across the width, `y` through the thickness
//! (3D only) and `z` up from the floor. A 2D silo has no thickness; a 3D silo with a slot orifice
//! is quasi-2D (the slot spans the whole thickness). Every silo has a bounding box `0..width`,
//! `0..thickness`, which is the silo itself for a box.
//!
//! Its `shape` module is the only one that knows the shapes by kind (`[silo] shape`). Everything
//! else asks the geometry: [`Silo::contains`], [`Silo::nearest_wall`], the cross-section at a
//! height ([`Silo::section`]: a band across x, or a disc about the axis, with the walls' slopes),
//! the heights where the walls bend and whether they are vertical everywhere
//! ([`Silo::is_prismatic`]). The walls are described by one half-width profile `h(z)`, piecewise
//! linear: the distance from the axis (a round silo's) or the mid-plane `x = width / 2` (a band's)
//! to the wall.
//!
//! A 3D silo may be periodic through its thickness (`[silo] periodic_y = true`), as DEM silos
//! usually are: `y` then lives on a circle of circumference `T`, the front and back walls are
//! gone, and every model sees the images of the silo at `y + k T`. The orifice still lies
//! inside one period `0..T` (a rect of depth `T` spans it, as a slot does), and the period is
//! at least 2 d so that a particle can touch at most one image of another (the particle
//! models' relaxation and the void lattices' up-edges rely on it).

use crate::error::InvalidField;

mod shape;
use shape::{Form, Walls, profile_distance};
pub use shape::{SHAPES, ShapeKeys};

/// The hole in the floor through which material drains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Orifice {
    /// A slot across the whole thickness, `|x - center_x| < half_width`.
    Slot {
        /// Centre of the slot across the width (d).
        center_x: f64,
        /// Half of the slot's width (d).
        half_width: f64,
    },
    /// A rectangle `|x - center_x| < half_x`, `|y - center_y| < half_y` (3D only).
    Rect {
        /// Centre across the width (d).
        center_x: f64,
        /// Centre through the thickness (d).
        center_y: f64,
        /// Half-extent across the width (d).
        half_x: f64,
        /// Half-extent through the thickness (d).
        half_y: f64,
    },
    /// A disc of radius `radius` (3D only).
    Disc {
        /// Centre across the width (d).
        center_x: f64,
        /// Centre through the thickness (d).
        center_y: f64,
        /// Radius (d).
        radius: f64,
    },
}

impl Orifice {
    /// Centre of the orifice `(x, y)` (d); `y` is 0 for a slot in 2D.
    pub fn center(&self) -> (f64, f64) {
        match *self {
            Orifice::Slot { center_x, .. } => (center_x, 0.0),
            Orifice::Rect {
                center_x, center_y, ..
            }
            | Orifice::Disc {
                center_x, center_y, ..
            } => (center_x, center_y),
        }
    }

    /// Half-extent across the width (d).
    pub fn half_x(&self) -> f64 {
        match *self {
            Orifice::Slot { half_width, .. } => half_width,
            Orifice::Rect { half_x, .. } => half_x,
            Orifice::Disc { radius, .. } => radius,
        }
    }
}

/// A validated silo. Construct with [`Silo::new`] (a box) and [`Silo::with_shape`]; the
/// fields cannot be made inconsistent.
#[derive(Debug, Clone, PartialEq)]
pub struct Silo {
    width: f64,
    thickness: Option<f64>,
    height: f64,
    orifice: Orifice,
    /// Whether `y` is periodic with period `thickness` (3D only).
    periodic_y: bool,
    /// The walls' form and profile.
    walls: Walls,
}

/// A horizontal cross-section of the silo at one height, with the walls' slopes there
/// (their outward displacement per unit height, dimensionless).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Section {
    /// `lo <= x <= hi`, through the whole thickness (if any).
    Band {
        /// The left wall's x (d).
        lo: f64,
        /// The right wall's x (d).
        hi: f64,
        /// `d lo / dz`.
        lo_slope: f64,
        /// `d hi / dz`.
        hi_slope: f64,
    },
    /// The disc of `radius` about `(cx, cy)`.
    Disc {
        /// The axis's x (d).
        cx: f64,
        /// The axis's y (d).
        cy: f64,
        /// The radius (d).
        radius: f64,
        /// `d radius / dz`.
        slope: f64,
    },
}

impl Section {
    /// The extent (d) across which the flow varies: a band's width, a disc's radius (from
    /// the axis to the wall).
    pub fn across(&self) -> f64 {
        match *self {
            Section::Band { lo, hi, .. } => hi - lo,
            Section::Disc { radius, .. } => radius,
        }
    }
}

/// The wall nearest a point: its signed distance (d; positive inside the silo) and the
/// wall's inward unit normal there `(x, y, z)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// Distance to the wall (d), negative outside the silo.
    pub distance: f64,
    /// Inward unit normal.
    pub normal: [f64; 3],
}

/// Passes of [`Silo::keep_off_side_walls`] along the normals before it falls back to the
/// horizontal: one is exact off one wall; near a bend each pass leaves the cosine of the bend's
/// angle of the shortfall.
const PROJECTION_PASSES: usize = 8;

/// The smallest periodic thickness (d): with `T >= 2 d` a particle overlaps at most one image
/// of another, so nearest-image distances are the only contacts.
pub const MIN_PERIODIC_THICKNESS: f64 = 2.0;

fn positive(field: &str, value: f64) -> Result<(), InvalidField> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(InvalidField::new(
            field,
            format!(
                "must be a positive finite length in d (got {})",
                crate::settings::num(value)
            ),
        ))
    }
}

/// Checks that the interval `center +- half` lies inside `[0, extent]`.
fn fits(
    field: &str,
    axis: &str,
    center: f64,
    half: f64,
    extent: f64,
    what: &str,
) -> Result<(), InvalidField> {
    if 2.0 * half > extent {
        return Err(InvalidField::new(
            field,
            format!(
                "orifice is {} d wide in {axis}, wider than the silo's {what} of {extent} d",
                2.0 * half
            ),
        ));
    }
    if !center.is_finite() || center - half < 0.0 || center + half > extent {
        return Err(InvalidField::new(
            field,
            format!(
                "orifice spans {axis} = {}..{} d, outside the silo's 0..{extent} d",
                center - half,
                center + half
            ),
        ));
    }
    Ok(())
}

impl Silo {
    /// A silo `width` x `height` (d), 3D when `thickness` (d) is given.
    /// Errors name the field (`silo.width`, `silo.orifice.width`, ...) and the problem.
    pub fn new(
        width: f64,
        thickness: Option<f64>,
        height: f64,
        orifice: Orifice,
    ) -> Result<Self, InvalidField> {
        positive("silo.width", width)?;
        positive("silo.height", height)?;
        if let Some(t) = thickness {
            positive("silo.thickness", t)?;
        }
        match (orifice, thickness) {
            (
                Orifice::Slot {
                    center_x,
                    half_width,
                },
                _,
            ) => {
                positive("silo.orifice.width", 2.0 * half_width)?;
                fits(
                    "silo.orifice.width",
                    "x",
                    center_x,
                    half_width,
                    width,
                    "width",
                )?;
            }
            (Orifice::Rect { .. } | Orifice::Disc { .. }, None) => {
                return Err(InvalidField::new(
                    "silo.orifice.type",
                    "a rect or disc orifice needs a 3D silo (give silo.thickness) or use a slot",
                ));
            }
            (
                Orifice::Rect {
                    center_x,
                    center_y,
                    half_x,
                    half_y,
                },
                Some(t),
            ) => {
                positive("silo.orifice.width", 2.0 * half_x)?;
                positive("silo.orifice.depth", 2.0 * half_y)?;
                fits("silo.orifice.width", "x", center_x, half_x, width, "width")?;
                fits("silo.orifice.depth", "y", center_y, half_y, t, "thickness")?;
            }
            (
                Orifice::Disc {
                    center_x,
                    center_y,
                    radius,
                },
                Some(t),
            ) => {
                positive("silo.orifice.radius", radius)?;
                fits("silo.orifice.radius", "x", center_x, radius, width, "width")?;
                fits("silo.orifice.radius", "y", center_y, radius, t, "thickness")?;
            }
        }
        Ok(Self {
            width,
            thickness,
            height,
            orifice,
            periodic_y: false,
            walls: Walls::vertical(Form::Band, width / 2.0, "box"),
        })
    }

    /// The same silo, periodic through its thickness when `periodic` (`silo.periodic_y`).
    /// Errors: a 2D silo (no `y`), a period below [`MIN_PERIODIC_THICKNESS`].
    pub fn with_periodic_y(mut self, periodic: bool) -> Result<Self, InvalidField> {
        if periodic {
            if self.walls.form == Form::Round {
                return Err(InvalidField::new(
                    "silo.periodic_y",
                    format!("a {} has no flat front and back to join", self.walls.name),
                ));
            }
            let Some(t) = self.thickness else {
                return Err(InvalidField::new(
                    "silo.periodic_y",
                    "a 2D silo has no y to be periodic in (give silo.thickness)",
                ));
            };
            if t < MIN_PERIODIC_THICKNESS {
                return Err(InvalidField::new(
                    "silo.thickness",
                    format!(
                        "a periodic thickness must be at least {MIN_PERIODIC_THICKNESS} d, so that a particle touches at most one image of another (got {} d)",
                        crate::settings::num(t)
                    ),
                ));
            }
        }
        self.periodic_y = periodic;
        Ok(self)
    }

    /// The cross-section at height `z` (d), with the slopes of the wall segments above `z`
    /// (at a bend, the segment it starts).
    pub fn section(&self, z: f64) -> Section {
        self.section_on(z, true)
    }

    /// The cross-section at height `z` (d), with the slopes of the wall segments below `z`
    /// (at a bend, the segment it ends): a march in z that ends a step on a bend uses these.
    pub fn section_below(&self, z: f64) -> Section {
        self.section_on(z, false)
    }

    fn section_on(&self, z: f64, above: bool) -> Section {
        let (h, slope) = self.walls.half_width(z, above);
        let mid = self.width / 2.0;
        match self.walls.form {
            Form::Band => Section::Band {
                lo: mid - h,
                hi: mid + h,
                lo_slope: -slope,
                hi_slope: slope,
            },
            Form::Round => Section::Disc {
                cx: mid,
                cy: self.thickness.unwrap_or(0.0) / 2.0,
                radius: h,
                slope,
            },
        }
    }

    /// The cross-section's measure at `z` (d): d in 2D, d^2 in 3D.
    pub fn section_measure(&self, z: f64) -> f64 {
        match self.section(z) {
            Section::Band { lo, hi, .. } => (hi - lo) * self.thickness.unwrap_or(1.0),
            Section::Disc { radius, .. } => std::f64::consts::PI * radius * radius,
        }
    }

    /// The silo's volume from the floor up to `z` (d): d^2 in 2D, d^3 in 3D; exact for the
    /// piecewise-linear walls (the trapezoid rule on a band, Simpson's on a disc, segment by
    /// segment).
    pub fn volume_below(&self, z: f64) -> f64 {
        let mut cuts: Vec<f64> = self.wall_bends().into_iter().filter(|&b| b < z).collect();
        cuts.insert(0, 0.0);
        cuts.push(z.max(0.0));
        cuts.windows(2)
            .map(|w| {
                let (a, b) = (w[0], w[1]);
                let (lo, mid, hi) = (
                    self.section(a),
                    self.section_measure(0.5 * (a + b)),
                    self.section_below(b),
                );
                let measure = |s: Section| match s {
                    Section::Band { lo, hi, .. } => (hi - lo) * self.thickness.unwrap_or(1.0),
                    Section::Disc { radius, .. } => std::f64::consts::PI * radius * radius,
                };
                (b - a) * (measure(lo) + 4.0 * mid + measure(hi)) / 6.0
            })
            .sum()
    }

    /// Heights (d) above the floor where the walls bend, increasing; empty for vertical walls.
    pub fn wall_bends(&self) -> Vec<f64> {
        self.walls.knots().iter().skip(1).map(|k| k.0).collect()
    }

    /// Whether every cross-section is the same (the walls are vertical everywhere).
    pub fn is_prismatic(&self) -> bool {
        self.walls.count == 1
    }

    /// Whether the silo is the rectangular box its bounding box is (vertical flat walls),
    /// as every model was first written for.
    pub fn is_box(&self) -> bool {
        self.is_prismatic() && self.walls.form == Form::Band
    }

    /// The shape's name as scenes write it (`box`, `wedge`, ...), for messages.
    pub fn shape_name(&self) -> &'static str {
        self.walls.name
    }

    /// The wall nearest `(x, y, z)` (d): the side walls (and the front and back of a walled
    /// 3D band), not the floor. Its distance is negative outside the silo.
    pub fn nearest_wall(&self, x: f64, y: f64, z: f64) -> Wall {
        let mut wall = self.nearest_side_wall(x, y, z);
        if let (Form::Band, Some(t), false) = (self.walls.form, self.thickness, self.periodic_y) {
            for (d, n) in [(y, 1.0), (t - y, -1.0)] {
                if d < wall.distance {
                    wall = Wall {
                        distance: d,
                        normal: [0.0, n, 0.0],
                    };
                }
            }
        }
        wall
    }

    /// The side wall nearest `(x, y, z)` (d): one of the walls the profile shapes (vertical,
    /// inclined or curved), not the front and back of a band (flat, the bounding box's own)
    /// or the floor. Its distance is negative outside them.
    pub fn nearest_side_wall(&self, x: f64, y: f64, z: f64) -> Wall {
        let mid = self.width / 2.0;
        // The horizontal unit vector away from the mid-plane or the axis, and the distance
        // along it.
        let (s, away) = match self.walls.form {
            Form::Band => ((x - mid).abs(), [if x >= mid { 1.0 } else { -1.0 }, 0.0]),
            Form::Round => {
                let (dx, dy) = (x - mid, y - self.thickness.unwrap_or(0.0) / 2.0);
                let s = dx.hypot(dy);
                (
                    s,
                    if s > 0.0 {
                        [dx / s, dy / s]
                    } else {
                        [1.0, 0.0]
                    },
                )
            }
        };
        let (distance, [ns, nz]) = profile_distance(self.walls.knots(), s, z);
        Wall {
            distance,
            normal: [ns * away[0], ns * away[1], nz],
        }
    }

    /// Whether `p` (d) is at least `margin` (d) from every side wall.
    #[inline]
    pub fn clear_of_side_walls(&self, p: [f64; 3], margin: f64) -> bool {
        self.nearest_side_wall(p[0], p[1], p[2]).distance >= margin
    }

    /// `p` (d) moved off the side walls until it is at least `margin` (d) from each, for a
    /// particle pushed into one: along the nearest wall's inward normal (the nearest clear
    /// point when one wall is in reach; a few passes at a bend, where two are), and if that
    /// has not converged, horizontally towards the axis (or the mid-plane) at its height.
    /// Unchanged when already clear.
    pub fn keep_off_side_walls(&self, p: [f64; 3], margin: f64) -> [f64; 3] {
        let mut q = p;
        for _ in 0..PROJECTION_PASSES {
            let wall = self.nearest_side_wall(q[0], q[1], q[2]);
            if wall.distance >= margin {
                return q;
            }
            // A hair beyond the margin, so that rounding leaves the point clear.
            let push = (margin - wall.distance) * (1.0 + 1e-12) + 1e-12;
            for (q, n) in q.iter_mut().zip(wall.normal) {
                *q += push * n;
            }
        }
        if self.clear_of_side_walls(q, margin) {
            return q;
        }
        let axis = self.axis_at(q);
        self.truncate_step(axis, q, margin)
    }

    /// The point of the axis (a round silo's) or of the mid-plane (a band's) at `p`'s
    /// height (d): a band keeps `p`'s y.
    fn axis_at(&self, p: [f64; 3]) -> [f64; 3] {
        match self.walls.form {
            Form::Band => [self.width / 2.0, p[1], p[2]],
            Form::Round => [self.width / 2.0, self.thickness.unwrap_or(0.0) / 2.0, p[2]],
        }
    }

    /// A horizontal step from `from` (d) to `to` (d, at its own height) cut short where it
    /// would come within `margin` (d) of a side wall: `from`'s horizontal position moved the
    /// largest fraction of the way to `to`'s that keeps the margin, at `to`'s height (to
    /// 1e-12 of the step, by bisection). `to` itself when it is clear. A spot's step
    /// truncated at an inclined or curved wall (Rycroft's rule, which at a vertical wall is
    /// the box's clamp): its rise is kept whole, which is safe because no shape narrows
    /// upwards (a clear `from` raised straight up stays clear).
    pub fn truncate_step(&self, from: [f64; 3], to: [f64; 3], margin: f64) -> [f64; 3] {
        if self.clear_of_side_walls(to, margin) {
            return to;
        }
        let at = |f: f64| {
            [
                from[0] + f * (to[0] - from[0]),
                from[1] + f * (to[1] - from[1]),
                to[2],
            ]
        };
        let (mut lo, mut hi) = (0.0, 1.0);
        while hi - lo > 1e-12 {
            let f = 0.5 * (lo + hi);
            if self.clear_of_side_walls(at(f), margin) {
                lo = f;
            } else {
                hi = f;
            }
        }
        at(lo)
    }

    /// Width across `x` (d).
    pub fn width(&self) -> f64 {
        self.width
    }
    /// Thickness across `y` (d), `None` for a 2D silo.
    pub fn thickness(&self) -> Option<f64> {
        self.thickness
    }
    /// Height of the fill (d).
    pub fn height(&self) -> f64 {
        self.height
    }
    /// The orifice.
    pub fn orifice(&self) -> Orifice {
        self.orifice
    }
    /// Whether `y` is periodic (with period [`Silo::thickness`]).
    pub fn periodic_y(&self) -> bool {
        self.periodic_y
    }
    /// The period in `y` (d): the thickness of a periodic silo, `None` otherwise.
    pub fn period_y(&self) -> Option<f64> {
        if self.periodic_y {
            self.thickness
        } else {
            None
        }
    }
    /// `y` (d) brought into one period `[0, T)` of a periodic silo; unchanged otherwise.
    #[inline]
    pub fn wrap_y(&self, y: f64) -> f64 {
        match self.period_y() {
            Some(t) => wrap(y, t),
            None => y,
        }
    }
    /// Whether the silo is 3D (has a thickness).
    pub fn is_3d(&self) -> bool {
        self.thickness.is_some()
    }
    /// Number of horizontal dimensions: 1 in 2D, 2 in 3D.
    pub fn horizontal_dims(&self) -> usize {
        if self.is_3d() { 2 } else { 1 }
    }

    /// Whether the floor point `(x, y)` (d) is open.
    pub fn orifice_contains(&self, x: f64, y: f64) -> bool {
        match self.orifice {
            Orifice::Slot {
                center_x,
                half_width,
            } => (x - center_x).abs() < half_width,
            Orifice::Rect {
                center_x,
                center_y,
                half_x,
                half_y,
            } => (x - center_x).abs() < half_x && (y - center_y).abs() < half_y,
            Orifice::Disc {
                center_x,
                center_y,
                radius,
            } => (x - center_x).powi(2) + (y - center_y).powi(2) < radius * radius,
        }
    }

    /// Open floor area: d in 2D (a length), d^2 in 3D.
    pub fn orifice_measure(&self) -> f64 {
        match (self.orifice, self.thickness) {
            (Orifice::Slot { half_width, .. }, None) => 2.0 * half_width,
            (Orifice::Slot { half_width, .. }, Some(t)) => 2.0 * half_width * t,
            (Orifice::Rect { half_x, half_y, .. }, _) => 4.0 * half_x * half_y,
            (Orifice::Disc { radius, .. }, _) => std::f64::consts::PI * radius * radius,
        }
    }

    /// The same silo with every length measured in units of `unit` (d): the void model's
    /// lattice of spacing `unit` is built as the unit lattice in this silo and scaled back.
    /// Dividing every length by one positive factor keeps every check of [`Silo::new`] true
    /// up to rounding, so the silo is copied rather than re-validated (which could refuse an
    /// orifice spanning the width by one ulp).
    pub fn in_units_of(&self, unit: f64) -> Silo {
        let mut out = self.clone();
        out.width /= unit;
        out.thickness = self.thickness.map(|t| t / unit);
        out.height /= unit;
        for knot in &mut out.walls.knots {
            *knot = (knot.0 / unit, knot.1 / unit);
        }
        out.orifice = match self.orifice {
            Orifice::Slot {
                center_x,
                half_width,
            } => Orifice::Slot {
                center_x: center_x / unit,
                half_width: half_width / unit,
            },
            Orifice::Rect {
                center_x,
                center_y,
                half_x,
                half_y,
            } => Orifice::Rect {
                center_x: center_x / unit,
                center_y: center_y / unit,
                half_x: half_x / unit,
                half_y: half_y / unit,
            },
            Orifice::Disc {
                center_x,
                center_y,
                radius,
            } => Orifice::Disc {
                center_x: center_x / unit,
                center_y: center_y / unit,
                radius: radius / unit,
            },
        };
        out
    }

    /// Whether the point `(x, y, z)` (d) is inside the silo (walls and floor included).
    pub fn contains(&self, x: f64, y: f64, z: f64) -> bool {
        if z.is_nan() || z < 0.0 {
            return false;
        }
        match self.section(z) {
            Section::Band { lo, hi, .. } => {
                let inside_y = match self.thickness {
                    Some(t) => (0.0..=t).contains(&y),
                    None => true,
                };
                (lo..=hi).contains(&x) && inside_y
            }
            Section::Disc { cx, cy, radius, .. } => (x - cx).hypot(y - cy) <= radius,
        }
    }
}

/// `v` (d) brought into `[0, period)`: `rem_euclid`, with the one value it can round up to
/// (`period` itself, for a tiny negative `v`) folded back to 0.
#[inline]
pub fn wrap(v: f64, period: f64) -> f64 {
    let w = v.rem_euclid(period);
    if w >= period { 0.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slot(width: f64) -> Orifice {
        Orifice::Slot {
            center_x: width / 2.0,
            half_width: 1.0,
        }
    }

    #[test]
    fn periodic_y_needs_a_thickness_of_at_least_two_diameters() {
        let err = Silo::new(10.0, None, 20.0, slot(10.0))
            .unwrap()
            .with_periodic_y(true)
            .unwrap_err();
        assert_eq!(err.field, "silo.periodic_y");
        let err = Silo::new(10.0, Some(1.5), 20.0, slot(10.0))
            .unwrap()
            .with_periodic_y(true)
            .unwrap_err();
        assert_eq!(err.field, "silo.thickness");
        assert!(err.problem.contains("at least 2 d"), "{}", err.problem);
        let s = Silo::new(10.0, Some(4.0), 20.0, slot(10.0))
            .unwrap()
            .with_periodic_y(true)
            .unwrap();
        assert_eq!(s.period_y(), Some(4.0));
        assert_eq!(s.wrap_y(-0.5), 3.5);
        assert_eq!(s.wrap_y(4.25), 0.25);
        assert_eq!(s.wrap_y(-1e-300), 0.0);
        // Off by default, and then nothing wraps.
        let walled = Silo::new(10.0, Some(4.0), 20.0, slot(10.0)).unwrap();
        assert_eq!((walled.period_y(), walled.wrap_y(-0.5)), (None, -0.5));
    }

    #[test]
    fn orifice_wider_than_silo_is_named() {
        let err = Silo::new(
            10.0,
            None,
            20.0,
            Orifice::Slot {
                center_x: 5.0,
                half_width: 6.0,
            },
        )
        .unwrap_err();
        assert_eq!(err.field, "silo.orifice.width");
        assert_eq!(
            err.problem,
            "orifice is 12 d wide in x, wider than the silo's width of 10 d"
        );
    }

    #[test]
    fn disc_in_2d_is_refused() {
        let err = Silo::new(
            10.0,
            None,
            20.0,
            Orifice::Disc {
                center_x: 5.0,
                center_y: 0.0,
                radius: 1.0,
            },
        )
        .unwrap_err();
        assert_eq!(err.field, "silo.orifice.type");
    }

    fn keys(shape: &str) -> ShapeKeys {
        ShapeKeys {
            shape: Some(shape.to_string()),
            ..Default::default()
        }
    }

    fn wedge(half_angle: f64, hopper_height: Option<f64>) -> Result<Silo, InvalidField> {
        let k = ShapeKeys {
            half_angle: Some(half_angle),
            hopper_height,
            ..keys("wedge")
        };
        Silo::shaped(Some(20.0), None, 40.0, slot(20.0), &k)
    }

    fn disc(center: f64, radius: f64) -> Orifice {
        Orifice::Disc {
            center_x: center,
            center_y: center,
            radius,
        }
    }

    #[test]
    fn a_wedge_narrows_to_the_orifice_and_its_walls_face_inwards() {
        // 45 degrees from a half-width of 10 d down to the orifice's edge at 1 d: vertical
        // above 9 d.
        let w = wedge(45.0, None).unwrap();
        assert!((w.wall_bends()[0] - 9.0).abs() < 1e-12);
        assert!(!w.is_prismatic() && !w.is_box());
        let Section::Band {
            lo,
            hi,
            lo_slope,
            hi_slope,
        } = w.section(4.0)
        else {
            panic!("a band")
        };
        assert!((lo - 5.0).abs() < 1e-12 && (hi - 15.0).abs() < 1e-12);
        assert!((hi_slope - 1.0).abs() < 1e-12 && (lo_slope + 1.0).abs() < 1e-12);
        // At the bend the slope of the segment above (vertical) or below (the incline).
        let bend = w.wall_bends()[0];
        assert!(matches!(w.section(bend), Section::Band { hi_slope, .. } if hi_slope == 0.0));
        assert!(
            matches!(w.section_below(bend), Section::Band { hi_slope, .. } if (hi_slope - 1.0).abs() < 1e-12)
        );
        assert!(
            w.contains(10.0, 0.0, 0.5) && !w.contains(3.0, 0.0, 0.5) && w.contains(3.0, 0.0, 30.0)
        );
        assert!((w.section_measure(4.0) - 10.0).abs() < 1e-12);
        // From (13, 2): the right incline x = 11 + z is 2 / sqrt 2 away, facing (-1, 1) / sqrt 2.
        let wall = w.nearest_wall(13.0, 0.0, 4.0);
        let r = std::f64::consts::FRAC_1_SQRT_2;
        assert!((wall.distance - 2.0 * r).abs() < 1e-12, "{wall:?}");
        assert!((wall.normal[0] + r).abs() < 1e-12 && (wall.normal[2] - r).abs() < 1e-12);
        // The mirror image on the left, and outside a negative distance.
        let left = w.nearest_wall(7.0, 0.0, 4.0);
        assert!((left.normal[0] - r).abs() < 1e-12 && (left.distance - 2.0 * r).abs() < 1e-12);
        assert!(w.nearest_wall(17.0, 0.0, 4.0).distance < 0.0);
        // High up the vertical wall at x = 20.
        let top = w.nearest_wall(19.5, 0.0, 30.0);
        assert!((top.distance - 0.5).abs() < 1e-12 && top.normal == [-1.0, 0.0, 0.0]);
    }

    #[test]
    fn a_funnel_is_a_tube_a_cone_and_a_cylinder() {
        let k = ShapeKeys {
            radius: Some(10.0),
            half_angle: Some(45.0),
            outlet_radius: Some(2.0),
            outlet_length: Some(3.0),
            ..keys("funnel")
        };
        let f = Silo::shaped(None, None, 40.0, disc(10.0, 2.0), &k).unwrap();
        assert_eq!((f.width(), f.thickness()), (20.0, Some(20.0)));
        let bends = f.wall_bends();
        assert!(bends.len() == 2 && bends[0] == 3.0 && (bends[1] - 11.0).abs() < 1e-12);
        let radius = |z| match f.section(z) {
            Section::Disc { radius, .. } => radius,
            Section::Band { .. } => panic!("a disc"),
        };
        assert!((radius(1.0) - 2.0).abs() < 1e-12);
        assert!((radius(7.0) - 6.0).abs() < 1e-12);
        assert!((radius(20.0) - 10.0).abs() < 1e-12);
        assert!((f.section_measure(20.0) - std::f64::consts::PI * 100.0).abs() < 1e-9);
        assert!(f.contains(11.0, 11.0, 1.0) && !f.contains(13.0, 10.0, 1.0));
        // Radially outwards along y from the axis: in the cylinder 1 d from the wall.
        let wall = f.nearest_wall(10.0, 19.0, 30.0);
        assert!((wall.distance - 1.0).abs() < 1e-12 && (wall.normal[1] + 1.0).abs() < 1e-12);
        // The same with cone_height instead of the angle.
        let by_height = ShapeKeys {
            half_angle: None,
            cone_height: Some(8.0),
            ..k
        };
        let g = Silo::shaped(None, None, 40.0, disc(10.0, 2.0), &by_height).unwrap();
        assert_eq!(g.wall_bends(), vec![3.0, 11.0]);
    }

    /// Every shape the tests build, for properties all must have.
    fn every_shape() -> Vec<Silo> {
        let funnel = ShapeKeys {
            radius: Some(10.0),
            half_angle: Some(45.0),
            outlet_radius: Some(2.0),
            outlet_length: Some(3.0),
            ..keys("funnel")
        };
        let cone = ShapeKeys {
            radius: Some(10.0),
            half_angle: Some(20.0),
            ..keys("cone")
        };
        let cylinder = ShapeKeys {
            radius: Some(10.0),
            ..keys("cylinder")
        };
        vec![
            wedge(45.0, None).unwrap(),
            wedge(15.0, Some(12.0)).unwrap(),
            Silo::shaped(None, None, 40.0, disc(10.0, 2.0), &funnel).unwrap(),
            Silo::shaped(None, None, 40.0, disc(10.0, 2.0), &cone).unwrap(),
            Silo::shaped(None, None, 40.0, disc(10.0, 2.0), &cylinder).unwrap(),
            Silo::new(20.0, Some(6.0), 40.0, slot(20.0)).unwrap(),
        ]
    }

    #[test]
    fn no_shape_narrows_upwards() {
        // The spot model's truncated step keeps a spot's rise whole on this (truncate_step).
        for silo in every_shape() {
            let mut last = 0.0;
            for k in 0..=400 {
                let across = silo.section(0.1 * k as f64).across();
                assert!(
                    across >= last,
                    "{} at {} d",
                    silo.shape_name(),
                    0.1 * k as f64
                );
                last = across;
            }
        }
    }

    #[test]
    fn points_kept_off_the_side_walls_are_clear_and_clear_points_stay() {
        // Points on a grid through each shape's bounding box, inside and out, from the floor
        // to above the bends: each comes back at least the margin from every side wall (to
        // 1e-9 d), and a point already clear comes back unmoved.
        let margin = 0.5;
        for silo in every_shape() {
            let (w, t) = (silo.width(), silo.thickness().unwrap_or(0.0));
            for i in 0..=20 {
                for j in 0..=4 {
                    for k in 0..=30 {
                        let p = [w * i as f64 / 20.0, t * j as f64 / 4.0, 0.5 * k as f64];
                        let q = silo.keep_off_side_walls(p, margin);
                        let clear = silo.nearest_side_wall(q[0], q[1], q[2]).distance;
                        assert!(
                            clear >= margin - 1e-9,
                            "{} {p:?} -> {q:?}",
                            silo.shape_name()
                        );
                        if silo.clear_of_side_walls(p, margin) {
                            assert_eq!(q, p);
                        }
                    }
                }
            }
        }
        // Off the 45 degree wedge's right incline x = 11 + z along its normal (-1, 1) / sqrt 2:
        // from (13, 4), 2 / sqrt 2 = 1.414 d inside, to 2 d inside.
        let w = wedge(45.0, None).unwrap();
        let q = w.keep_off_side_walls([13.0, 0.0, 4.0], 2.0);
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let shortfall = 2.0 - 2.0 * r;
        assert!(
            (q[0] - (13.0 - shortfall * r)).abs() < 1e-9
                && (q[2] - (4.0 + shortfall * r)).abs() < 1e-9
        );
    }

    #[test]
    fn a_step_is_truncated_at_the_margin_and_keeps_its_rise() {
        // From the wedge's centre line at 4 d towards the right incline (x = 11 + z): at 4.5 d
        // the margin 1 d is reached at x = 15.5 - sqrt 2.
        let w = wedge(45.0, None).unwrap();
        let to = w.truncate_step([10.0, 0.0, 4.0], [20.0, 0.0, 4.5], 1.0);
        assert!(
            (to[0] - (15.5 - std::f64::consts::SQRT_2)).abs() < 1e-9,
            "{to:?}"
        );
        assert_eq!(to[2], 4.5);
        // A clear step is kept as it is.
        assert_eq!(
            w.truncate_step([10.0, 0.0, 4.0], [11.0, 0.0, 4.5], 1.0),
            [11.0, 0.0, 4.5]
        );
        // In a cylinder the step's direction is kept: from the axis along (3, 4) / 5, stopped
        // 1 d inside the 10 d wall.
        let k = ShapeKeys {
            radius: Some(10.0),
            ..keys("cylinder")
        };
        let c = Silo::shaped(None, None, 40.0, disc(10.0, 2.0), &k).unwrap();
        let to = c.truncate_step([10.0, 10.0, 3.0], [16.0, 18.0, 3.1], 1.0);
        assert!(
            (to[0] - 15.4).abs() < 1e-9 && (to[1] - 17.2).abs() < 1e-9,
            "{to:?}"
        );
    }

    #[test]
    fn volumes_are_the_solids_of_elementary_geometry() {
        use std::f64::consts::PI;
        // A 2D wedge at 45 degrees from a 2 d floor (half-width 1) to 20 d: a trapezoid 9 d
        // high, then a rectangle.
        let w = wedge(45.0, None).unwrap();
        let bend = w.wall_bends()[0];
        let want = 0.5 * (2.0 + 20.0) * bend + 20.0 * (30.0 - bend);
        assert!((w.volume_below(30.0) - want).abs() < 1e-9 * want);
        // A cone frustum (radii 2 and 10 over 8 d at 45 degrees) under a cylinder.
        let k = ShapeKeys {
            radius: Some(10.0),
            half_angle: Some(45.0),
            hopper_height: Some(8.0),
            ..keys("cone")
        };
        let c = Silo::shaped(None, None, 40.0, disc(10.0, 2.0), &k).unwrap();
        let frustum = PI * 8.0 / 3.0 * (4.0 + 20.0 + 100.0);
        assert!((c.volume_below(8.0) - frustum).abs() < 1e-9 * frustum);
        let half_frustum = PI * 4.0 / 3.0 * (4.0 + 12.0 + 36.0);
        assert!((c.volume_below(4.0) - half_frustum).abs() < 1e-9 * half_frustum);
        let total = frustum + PI * 100.0 * 12.0;
        assert!((c.volume_below(20.0) - total).abs() < 1e-9 * total);
        // A box: width x thickness x height.
        let b = Silo::new(20.0, Some(6.0), 40.0, slot(20.0)).unwrap();
        assert_eq!(b.volume_below(10.0), 1200.0);
    }

    #[test]
    fn bad_shapes_are_named() {
        let field = |r: Result<Silo, InvalidField>| r.unwrap_err().field;
        assert_eq!(field(wedge(90.0, None)), "silo.half_angle");
        assert_eq!(field(wedge(0.0, None)), "silo.half_angle");
        assert_eq!(field(wedge(f64::NAN, None)), "silo.half_angle");
        // Walls at 45 degrees from 10 d meet at 10 d: a hopper 12 d high cannot have a floor.
        let err = wedge(45.0, Some(12.0)).unwrap_err();
        assert_eq!(err.field, "silo.hopper_height");
        assert!(
            err.problem.contains("meet at z = 2 d, above"),
            "{}",
            err.problem
        );
        // A floor 2 d wide under a 4 d slot.
        let k = ShapeKeys {
            half_angle: Some(45.0),
            hopper_height: Some(9.5),
            ..keys("wedge")
        };
        let slot4 = Orifice::Slot {
            center_x: 10.0,
            half_width: 2.0,
        };
        let err = Silo::shaped(Some(20.0), None, 40.0, slot4, &k).unwrap_err();
        assert_eq!(err.field, "silo.orifice.width");
        assert_eq!(
            err.problem,
            "the orifice spans x = 8..12 d, beyond the wedge's floor x = 9.5..10.5 d"
        );
        let cone = ShapeKeys {
            radius: Some(10.0),
            half_angle: Some(30.0),
            hopper_height: Some(10.0),
            ..keys("cone")
        };
        let err = Silo::shaped(None, None, 40.0, disc(10.0, 5.0), &cone).unwrap_err();
        assert_eq!(err.field, "silo.orifice.radius");
        assert!(
            err.problem.contains("beyond the cone's floor"),
            "{}",
            err.problem
        );
        let slab = Orifice::Slot {
            center_x: 10.0,
            half_width: 1.0,
        };
        assert_eq!(
            field(Silo::shaped(None, None, 40.0, slab, &cone)),
            "silo.orifice.type"
        );
        // A funnel whose outlet is as wide as the cylinder, or given two ways.
        let funnel = ShapeKeys {
            radius: Some(10.0),
            half_angle: Some(30.0),
            outlet_radius: Some(10.0),
            ..keys("funnel")
        };
        assert_eq!(
            field(Silo::shaped(None, None, 40.0, disc(10.0, 1.0), &funnel)),
            "silo.outlet_radius"
        );
        let both = ShapeKeys {
            outlet_radius: Some(2.0),
            cone_height: Some(3.0),
            ..funnel.clone()
        };
        assert_eq!(
            field(Silo::shaped(None, None, 40.0, disc(10.0, 1.0), &both)),
            "silo.cone_height"
        );
        // Keys a shape does not take; a round silo's width; an unknown shape.
        let boxy = ShapeKeys {
            half_angle: Some(30.0),
            ..Default::default()
        };
        assert_eq!(
            field(Silo::shaped(Some(20.0), None, 40.0, slot(20.0), &boxy)),
            "silo.half_angle"
        );
        let cyl = ShapeKeys {
            radius: Some(10.0),
            ..keys("cylinder")
        };
        assert_eq!(
            field(Silo::shaped(Some(20.0), None, 40.0, disc(10.0, 1.0), &cyl)),
            "silo.width"
        );
        assert_eq!(
            field(Silo::shaped(
                None,
                None,
                40.0,
                disc(10.0, 1.0),
                &keys("cylinder")
            )),
            "silo.radius"
        );
        assert_eq!(
            field(Silo::shaped(
                Some(20.0),
                None,
                40.0,
                slot(20.0),
                &keys("hourglass")
            )),
            "silo.shape"
        );
        let round = Silo::shaped(None, None, 40.0, disc(10.0, 1.0), &cyl).unwrap();
        assert_eq!(
            round.with_periodic_y(true).unwrap_err().field,
            "silo.periodic_y"
        );
    }

    #[test]
    fn a_box_is_unchanged_by_the_shape_keys() {
        let plain = Silo::new(20.0, Some(6.0), 40.0, slot(20.0)).unwrap();
        let boxed = Silo::shaped(Some(20.0), Some(6.0), 40.0, slot(20.0), &keys("box")).unwrap();
        assert_eq!(plain, boxed);
        assert!(boxed.is_box() && boxed.wall_bends().is_empty());
        // Its walls: x at 0 and 20, y at 0 and 6 (the front, 1 d away, is nearest).
        let wall = boxed.nearest_wall(5.0, 1.0, 3.0);
        assert_eq!((wall.distance, wall.normal), (1.0, [0.0, 1.0, 0.0]));
        // Periodic in y, the front and back are gone.
        let periodic = boxed.with_periodic_y(true).unwrap();
        assert_eq!(periodic.nearest_wall(5.0, 1.0, 3.0).distance, 5.0);
    }

    #[test]
    fn measures() {
        let s = Silo::new(
            10.0,
            Some(4.0),
            20.0,
            Orifice::Rect {
                center_x: 5.0,
                center_y: 2.0,
                half_x: 1.0,
                half_y: 0.5,
            },
        )
        .unwrap();
        assert_eq!(s.orifice_measure(), 2.0);
        assert!(s.orifice_contains(5.5, 2.2));
        assert!(!s.orifice_contains(5.5, 2.6));
    }
}
