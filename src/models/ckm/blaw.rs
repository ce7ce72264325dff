//! The kinematic parameter `b` as a function of height: constant, linear, or a table.
//!
//! Choi et al. (2005) measured `b` growing with height in a quasi-2D silo; the model only ever
//! needs `b(z)` and its integral `tau(z) = int_0^z b dz'`, which maps the kinematic model onto
//! the heat equation.

use crate::error::InvalidField;

/// `b(z)` in d, with `z` in d.
#[derive(Debug, Clone, PartialEq)]
pub enum BLaw {
    /// The same `b` (d) at every height.
    Constant(f64),
    /// `b = at_floor + slope * z`: `at_floor` in d, `slope` dimensionless (d of b per d).
    Linear {
        /// `b` at the floor (d).
        at_floor: f64,
        /// Growth of `b` per unit height (dimensionless).
        slope: f64,
    },
    /// Piecewise linear through `(z[i], b[i])` (both d), constant beyond the ends.
    Table {
        /// Heights, strictly increasing (d).
        z: Vec<f64>,
        /// `b` at those heights (d), all positive.
        b: Vec<f64>,
    },
}

impl BLaw {
    /// Checks the law is positive everywhere on `[0, height]`; `field` names it in errors.
    pub fn validate(&self, field: &str, height: f64) -> Result<(), InvalidField> {
        let bad = |problem: String| Err(InvalidField::new(field, problem));
        match self {
            BLaw::Constant(b) if !(b.is_finite() && *b > 0.0) => {
                bad(format!("b must be a positive finite length in d (got {b})"))
            }
            BLaw::Linear { at_floor, slope } => {
                let top = at_floor + slope * height;
                if !(at_floor.is_finite() && slope.is_finite()) || *at_floor <= 0.0 || top <= 0.0 {
                    bad(format!(
                        "b must stay positive over the silo: b(0) = {at_floor} d, b({height}) = {top} d"
                    ))
                } else {
                    Ok(())
                }
            }
            BLaw::Table { z, b } => {
                if z.is_empty() || z.len() != b.len() {
                    return bad(format!(
                        "the table needs as many b values as heights, at least one (got {} heights, {} values)",
                        z.len(),
                        b.len()
                    ));
                }
                if let Some(i) = (1..z.len()).find(|&i| z[i] <= z[i - 1] || z[i].is_nan()) {
                    return bad(format!(
                        "heights must increase strictly (z[{i}] = {} after {})",
                        z[i],
                        z[i - 1]
                    ));
                }
                if let Some(v) = b.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                    return bad(format!(
                        "every b must be a positive finite length in d (got {v})"
                    ));
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// Whether `b` is the same at every height.
    pub fn is_constant(&self) -> bool {
        match self {
            BLaw::Constant(_) => true,
            BLaw::Linear { slope, .. } => *slope == 0.0,
            BLaw::Table { b, .. } => b.windows(2).all(|w| w[0] == w[1]),
        }
    }

    /// `b` at height `z` (d).
    pub fn at(&self, z: f64) -> f64 {
        match self {
            BLaw::Constant(b) => *b,
            BLaw::Linear { at_floor, slope } => at_floor + slope * z,
            BLaw::Table { z: zs, b } => {
                let i = zs.partition_point(|&zi| zi <= z);
                if i == 0 {
                    b[0]
                } else if i == zs.len() {
                    b[zs.len() - 1]
                } else {
                    let t = (z - zs[i - 1]) / (zs[i] - zs[i - 1]);
                    b[i - 1] + t * (b[i] - b[i - 1])
                }
            }
        }
    }

    /// The largest `b` on `[z0, z1]` (d), for stability limits.
    pub fn max_on(&self, z0: f64, z1: f64) -> f64 {
        let mut best = self.at(z0).max(self.at(z1));
        if let BLaw::Table { z, b } = self {
            for (zi, bi) in z.iter().zip(b) {
                if (z0..=z1).contains(zi) {
                    best = best.max(*bi);
                }
            }
        }
        best
    }

    /// `tau(z) = int_0^z b dz'` (d^2).
    pub fn tau(&self, z: f64) -> f64 {
        match self {
            BLaw::Constant(b) => b * z,
            BLaw::Linear { at_floor, slope } => at_floor * z + 0.5 * slope * z * z,
            BLaw::Table { z: zs, b } => {
                // Constant b[0] below the first node, trapezoids between nodes, constant after.
                let mut total = b[0] * z.min(zs[0]);
                let mut prev = zs[0];
                for i in 1..zs.len() {
                    if z <= prev {
                        break;
                    }
                    let top = z.min(zs[i]);
                    total += 0.5 * (b[i - 1] + self.at(top)) * (top - prev);
                    prev = zs[i];
                }
                if z > prev {
                    total += b[b.len() - 1] * (z - prev);
                }
                total
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn table_integral_matches_quadrature() {
        let law = BLaw::Table {
            z: vec![5.0, 10.0, 30.0],
            b: vec![1.0, 1.5, 2.5],
        };
        for &z in &[2.0, 7.0, 10.0, 21.0, 45.0] {
            let n = 200_000;
            let h = z / n as f64;
            let quad: f64 = (0..n).map(|i| law.at((i as f64 + 0.5) * h) * h).sum();
            assert_relative_eq!(law.tau(z), quad, max_relative = 1e-9);
        }
    }

    #[test]
    fn linear_integral() {
        let law = BLaw::Linear {
            at_floor: 1.0,
            slope: 0.02,
        };
        assert_relative_eq!(law.tau(10.0), 11.0);
        assert!(!law.is_constant());
    }
}
