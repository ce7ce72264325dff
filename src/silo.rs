//! Silo geometry: a rectangular box with its floor at `z = 0` and an orifice in the floor.
//!
//! Lengths are in particle diameters `d`. `x` runs across the width, `y` through the thickness
//! (3D only) and `z` up from the floor. A 2D silo has no thickness; a 3D silo with a slot orifice
//! is quasi-2D (the slot spans the whole thickness).

use crate::error::InvalidField;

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

/// A validated silo. Construct with [`Silo::new`]; the fields cannot be made inconsistent.
#[derive(Debug, Clone, PartialEq)]
pub struct Silo {
    width: f64,
    thickness: Option<f64>,
    height: f64,
    orifice: Orifice,
}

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
        })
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

    /// Whether the point `(x, y, z)` (d) is inside the box (walls and floor included).
    pub fn contains(&self, x: f64, y: f64, z: f64) -> bool {
        let inside_y = match self.thickness {
            Some(t) => (0.0..=t).contains(&y),
            None => true,
        };
        (0.0..=self.width).contains(&x) && inside_y && z >= 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
