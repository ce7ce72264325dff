//! The silo's walls by kind: `[silo] shape`'s keys ([`ShapeKeys`]) checked and turned into
//! one half-width profile of a band or a disc ([`Walls`]), the only place the kinds are
//! named. Everything else asks the geometry in `silo.rs`.

use super::{Orifice, Silo, positive};
use crate::error::InvalidField;

/// Whether the cross-sections are bands across x (the whole thickness in y) or discs about
/// the vertical axis through the middle of the bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Form {
    Band,
    Round,
}

/// The walls: their form and the half-width profile `h(z)`, piecewise linear through `knots`
/// `(z, h)` (d), increasing in `z`, the first at the floor, constant above the last. No
/// shape narrows upwards (`h` never decreases: hoppers and funnels widen, the rest are
/// vertical), which the spot model's wall rule relies on ([`Silo::truncate_step`]); a test
/// holds every shape to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Walls {
    pub(super) form: Form,
    pub(super) knots: [(f64, f64); 3],
    pub(super) count: usize,
    /// The shape's name, for messages.
    pub(super) name: &'static str,
}

impl Walls {
    pub(super) fn vertical(form: Form, half: f64, name: &'static str) -> Self {
        Self {
            form,
            knots: [(0.0, half); 3],
            count: 1,
            name,
        }
    }

    pub(super) fn knots(&self) -> &[(f64, f64)] {
        &self.knots[..self.count]
    }

    /// The segment holding `z`: the index `k` of its lower knot (the last knot for the
    /// vertical wall above). A `z` on a knot belongs to the segment above it when `above`.
    fn segment(&self, z: f64, above: bool) -> usize {
        let knots = self.knots();
        let mut k = 0;
        while k + 1 < knots.len() && (z > knots[k + 1].0 || (above && z == knots[k + 1].0)) {
            k += 1;
        }
        k
    }

    /// `h(z)` and `dh/dz` (the slope of the segment above `z` when `above`, below it
    /// otherwise).
    pub(super) fn half_width(&self, z: f64, above: bool) -> (f64, f64) {
        let knots = self.knots();
        let k = self.segment(z, above);
        if k + 1 == knots.len() {
            return (knots[k].1, 0.0);
        }
        let ((z0, h0), (z1, h1)) = (knots[k], knots[k + 1]);
        let slope = (h1 - h0) / (z1 - z0);
        (h0 + slope * (z - z0), slope)
    }
}

/// The keys of `[silo]` that shape the walls, as the scene gives them (lengths in d,
/// angles in degrees); [`Silo::shaped`] checks and applies them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ShapeKeys {
    /// `box` (the default), `wedge`, `cone`, `cylinder` or `funnel`.
    pub shape: Option<String>,
    /// A round silo's radius (d).
    pub radius: Option<f64>,
    /// A hopper's or funnel's wall angle to the vertical (degrees).
    pub half_angle: Option<f64>,
    /// The height (d) above which a hopper's walls are vertical.
    pub hopper_height: Option<f64>,
    /// A funnel's outlet tube radius (d).
    pub outlet_radius: Option<f64>,
    /// A funnel's outlet tube length (d), from the floor to the cone.
    pub outlet_length: Option<f64>,
    /// A funnel's cone height (d), from the tube to the cylinder (instead of `half_angle`).
    pub cone_height: Option<f64>,
}

/// The shapes `[silo] shape` accepts.
pub const SHAPES: [&str; 5] = ["box", "wedge", "cone", "cylinder", "funnel"];

impl ShapeKeys {
    /// The shape's name (a box when none is given), one of [`SHAPES`].
    fn name(&self) -> Result<&'static str, InvalidField> {
        let given = self.shape.as_deref().unwrap_or("box");
        SHAPES.iter().copied().find(|s| *s == given).ok_or_else(|| {
            InvalidField::new(
                "silo.shape",
                format!(
                    "unknown shape {given:?} (choose one of {})",
                    SHAPES.join(", ")
                ),
            )
        })
    }

    /// Whether the shape is round (its cross-sections discs).
    fn is_round(&self) -> bool {
        matches!(self.shape.as_deref(), Some("cone" | "cylinder" | "funnel"))
    }

    /// The shape's own keys, with the value the scene gave each.
    fn given(&self) -> [(&'static str, Option<f64>); 6] {
        [
            ("radius", self.radius),
            ("half_angle", self.half_angle),
            ("hopper_height", self.hopper_height),
            ("outlet_radius", self.outlet_radius),
            ("outlet_length", self.outlet_length),
            ("cone_height", self.cone_height),
        ]
    }

    /// The bounding box's width and thickness (d) from the scene's `width`, `thickness` and
    /// these keys: a box's and a wedge's as given, a round silo's its diameter in both.
    pub fn bounding_box(
        &self,
        width: Option<f64>,
        thickness: Option<f64>,
    ) -> Result<(f64, Option<f64>), InvalidField> {
        let name = self.name()?;
        if !self.is_round() {
            let width = width.ok_or_else(|| {
                InvalidField::new(
                    "silo.width",
                    format!("missing: a {name} needs its width in d"),
                )
            })?;
            return Ok((width, thickness));
        }
        for (field, given) in [("width", width), ("thickness", thickness)] {
            if given.is_some() {
                return Err(InvalidField::new(
                    format!("silo.{field}"),
                    format!("a {name}'s {field} is its diameter: give silo.radius instead"),
                ));
            }
        }
        let radius = self.radius.ok_or_else(|| {
            InvalidField::new(
                "silo.radius",
                format!("missing: a {name} needs its radius in d"),
            )
        })?;
        positive("silo.radius", radius)?;
        Ok((2.0 * radius, Some(2.0 * radius)))
    }
}

impl Silo {
    /// A silo of `keys`' shape `height` (d) high draining through `orifice`: the bounding
    /// box from `width` and `thickness` (d; a box's or a wedge's) or from `keys.radius`.
    pub fn shaped(
        width: Option<f64>,
        thickness: Option<f64>,
        height: f64,
        orifice: Orifice,
        keys: &ShapeKeys,
    ) -> Result<Self, InvalidField> {
        let (width, thickness) = keys.bounding_box(width, thickness)?;
        Silo::new(width, thickness, height, orifice)?.with_shape(keys)
    }

    /// The same silo with the walls `keys` give it (`[silo] shape` and its keys); a box
    /// (no `shape`, or `box`) is this silo unchanged. Errors name the field: a key the shape
    /// does not take, a half-angle outside (0, 90) degrees, walls that meet above the floor,
    /// a funnel whose cone cannot meet its cylinder, an orifice beyond the shape's floor.
    pub fn with_shape(mut self, keys: &ShapeKeys) -> Result<Self, InvalidField> {
        let name = keys.name()?;
        let takes: &[&str] = match name {
            "box" => &[],
            "cylinder" => &["radius"],
            "wedge" => &["half_angle", "hopper_height"],
            "cone" => &["radius", "half_angle", "hopper_height"],
            _ => &[
                "radius",
                "half_angle",
                "outlet_radius",
                "outlet_length",
                "cone_height",
            ],
        };
        for (key, value) in keys.given() {
            if value.is_some() && !takes.contains(&key) {
                return Err(InvalidField::new(
                    format!("silo.{key}"),
                    format!("a {name} has no {key}"),
                ));
            }
        }
        let half = self.width / 2.0;
        self.walls = match name {
            "box" => return Ok(self),
            "cylinder" => Walls::vertical(Form::Round, half, name),
            "wedge" | "cone" => self.hopper_walls(keys, name, half)?,
            _ => funnel_walls(keys, half)?,
        };
        self.check_orifice_on_floor()?;
        Ok(self)
    }

    /// A wedge's or cone's walls (`name`): inclined at `keys.half_angle` from the floor up to
    /// the hopper height, `half` (d) from the axis or mid-plane above it.
    fn hopper_walls(
        &self,
        keys: &ShapeKeys,
        name: &'static str,
        half: f64,
    ) -> Result<Walls, InvalidField> {
        let form = if name == "cone" {
            Form::Round
        } else {
            Form::Band
        };
        let tan = half_angle_tan(keys.half_angle)?;
        let floor = match keys.hopper_height {
            Some(h) => {
                positive("silo.hopper_height", h)?;
                let floor = half - h * tan;
                if floor <= 0.0 {
                    return Err(InvalidField::new(
                        "silo.hopper_height",
                        format!(
                            "walls at {} degrees from a half-width of {} d meet at z = {} d, above the floor; lower the hopper or the angle",
                            crate::settings::num(keys.half_angle.unwrap_or(0.0)),
                            crate::settings::num(half),
                            shown(h - half / tan)
                        ),
                    ));
                }
                floor
            }
            // Down to the orifice: the floor's edge at the orifice's farthest point.
            None => self.orifice_reach(form),
        };
        let top = (half - floor) / tan;
        if top.is_nan() || top <= 0.0 {
            return Err(InvalidField::new(
                "silo.half_angle",
                format!("the orifice spans the {name}'s whole width: no wall is left to incline"),
            ));
        }
        Ok(Walls {
            form,
            knots: [(0.0, floor), (top, half), (top, half)],
            count: 2,
            name,
        })
    }

    /// How far the orifice reaches from the mid-plane (a band) or the axis (round), d.
    fn orifice_reach(&self, form: Form) -> f64 {
        let mid = self.width / 2.0;
        let axis_y = self.thickness.unwrap_or(0.0) / 2.0;
        let (cx, cy) = self.orifice.center();
        match (form, self.orifice) {
            (Form::Band, o) => (cx - mid).abs() + o.half_x(),
            (Form::Round, Orifice::Disc { radius, .. }) => (cx - mid).hypot(cy - axis_y) + radius,
            (Form::Round, Orifice::Rect { half_x, half_y, .. }) => {
                ((cx - mid).abs() + half_x).hypot((cy - axis_y).abs() + half_y)
            }
            // A slot spans the thickness: as far as the bounding box's corner.
            (Form::Round, Orifice::Slot { half_width, .. }) => {
                ((cx - mid).abs() + half_width).hypot(axis_y)
            }
        }
    }

    /// Refuses an orifice that does not lie on the shape's floor.
    fn check_orifice_on_floor(&self) -> Result<(), InvalidField> {
        let floor = self.walls.knots[0].1;
        let name = self.walls.name;
        let field = match self.orifice {
            Orifice::Disc { .. } => "silo.orifice.radius",
            _ => "silo.orifice.width",
        };
        // Rounding of lengths derived from angles: a floor meant to end at the orifice's
        // edge may fall short of it by an ulp or two.
        let slack = 1e-9 * self.width;
        let reach = self.orifice_reach(self.walls.form);
        match self.walls.form {
            Form::Round if matches!(self.orifice, Orifice::Slot { .. }) => Err(InvalidField::new(
                "silo.orifice.type",
                format!("a {name}'s floor is a disc: give a disc or rect orifice"),
            )),
            Form::Round if reach > floor + slack => Err(InvalidField::new(
                field,
                format!(
                    "the orifice reaches {} d from the axis, beyond the {name}'s floor of radius {} d",
                    shown(reach),
                    shown(floor)
                ),
            )),
            Form::Band if reach > floor + slack => {
                let (cx, _) = self.orifice.center();
                let mid = self.width / 2.0;
                let half = self.orifice.half_x();
                Err(InvalidField::new(
                    field,
                    format!(
                        "the orifice spans x = {}..{} d, beyond the {name}'s floor x = {}..{} d",
                        shown(cx - half),
                        shown(cx + half),
                        shown(mid - floor),
                        shown(mid + floor)
                    ),
                ))
            }
            _ => Ok(()),
        }
    }
}

/// A length derived through angles (d), for messages: rounded to 1e-9 d so that a wall
/// meant to meet at 2 d does not show as 1.9999999999999982 d.
fn shown(x: f64) -> String {
    crate::settings::num((x * 1e9).round() / 1e9)
}

/// The tangent of a half-angle given in degrees, checked to lie in (0, 90).
fn half_angle_tan(degrees: Option<f64>) -> Result<f64, InvalidField> {
    let field = "silo.half_angle";
    let Some(a) = degrees else {
        return Err(InvalidField::new(
            field,
            "missing: the walls' angle to the vertical, in degrees",
        ));
    };
    if !(a.is_finite() && a > 0.0 && a < 90.0) {
        return Err(InvalidField::new(
            field,
            format!(
                "must lie in (0, 90) degrees from the vertical (got {})",
                crate::settings::num(a)
            ),
        ));
    }
    Ok(a.to_radians().tan())
}

/// The signed distance (positive inside, `s` below the profile) from the point `(s, z)` of
/// the half-plane to the wall profile through `knots`, vertical above the last, and the
/// wall's inward unit normal `(n_s, n_z)` there.
pub(super) fn profile_distance(knots: &[(f64, f64)], s: f64, z: f64) -> (f64, [f64; 2]) {
    // The segments (h0, z0) -> (h1, z1), the last one running straight up.
    let last = knots[knots.len() - 1];
    let top = last.0.max(z) + 1.0;
    let mut best = (f64::INFINITY, [-1.0, 0.0]);
    for k in 0..knots.len() {
        let (z0, h0) = knots[k];
        let (z1, h1) = if k + 1 < knots.len() {
            knots[k + 1]
        } else {
            (top, last.1)
        };
        let (ds, dz) = (h1 - h0, z1 - z0);
        let len2 = ds * ds + dz * dz;
        if len2 == 0.0 {
            continue;
        }
        let t = (((s - h0) * ds + (z - z0) * dz) / len2).clamp(0.0, 1.0);
        let (qs, qz) = (h0 + t * ds, z0 + t * dz);
        let dist = (s - qs).hypot(z - qz);
        if dist < best.0.abs() {
            // The segment's own inward normal (towards smaller s), which is also the
            // direction from the nearest point to an inside point off the segment's ends.
            let len = len2.sqrt();
            let inward = [-dz / len, ds / len];
            let side = (s - qs) * inward[0] + (z - qz) * inward[1];
            let normal = if dist > 0.0 && (t == 0.0 || t == 1.0) {
                let sign = if side >= 0.0 { 1.0 } else { -1.0 };
                [sign * (s - qs) / dist, sign * (z - qz) / dist]
            } else {
                inward
            };
            best = (if side >= 0.0 { dist } else { -dist }, normal);
        }
    }
    best
}

/// A funnel's walls: the outlet tube, the cone (by `half_angle` or `cone_height`) and the
/// cylinder of radius `half` (d).
fn funnel_walls(keys: &ShapeKeys, half: f64) -> Result<Walls, InvalidField> {
    let name = "funnel";
    let outlet = keys.outlet_radius.ok_or_else(|| {
        InvalidField::new(
            "silo.outlet_radius",
            "missing: a funnel needs its outlet tube's radius",
        )
    })?;
    positive("silo.outlet_radius", outlet)?;
    if outlet >= half {
        return Err(InvalidField::new(
            "silo.outlet_radius",
            format!(
                "{} d is not below silo.radius ({} d): the funnel's cone cannot widen to meet its cylinder",
                crate::settings::num(outlet),
                crate::settings::num(half)
            ),
        ));
    }
    let tube = keys.outlet_length.unwrap_or(0.0);
    if !(tube.is_finite() && tube >= 0.0) {
        return Err(InvalidField::new(
            "silo.outlet_length",
            format!(
                "must be a non-negative finite length in d (got {})",
                crate::settings::num(tube)
            ),
        ));
    }
    let cone = match (keys.half_angle, keys.cone_height) {
        (Some(_), Some(_)) => {
            return Err(InvalidField::new(
                "silo.cone_height",
                "give half_angle or cone_height, not both: each sets where the cone meets the cylinder",
            ));
        }
        (None, None) => {
            return Err(InvalidField::new(
                "silo.half_angle",
                "missing: a funnel needs its cone's half_angle (or cone_height)",
            ));
        }
        (None, Some(h)) => {
            positive("silo.cone_height", h)?;
            h
        }
        (angle, None) => (half - outlet) / half_angle_tan(angle)?,
    };
    let mut knots = [(0.0, outlet), (tube, outlet), (tube + cone, half)];
    let count = if tube > 0.0 {
        3
    } else {
        knots[1] = knots[2];
        2
    };
    Ok(Walls {
        form: Form::Round,
        knots,
        count,
        name,
    })
}
