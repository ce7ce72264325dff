//! Tracer advection and streamlines through a steady field, by the Dormand-Prince 5(4) pair
//! with adaptive steps (error per step held below a length tolerance).
//!
//! Tracers move in time (`dx/dt = b grad_h v`, `dz/dt = -v`) so they line up with the drained-
//! volume clock; streamlines are integrated with height as the variable
//! (`dx/dz = -u / v` with `u = b grad_h v`), which needs no time scale and ends exactly at a chosen height.

use crate::model::SteadyField;
use nalgebra::{Point3, Vector3};

const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// Fifth-order weights (the last stage row of `A`, first-same-as-last).
const B5: [f64; 7] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
    0.0,
];
/// Fourth-order embedded weights.
const B4: [f64; 7] = [
    5179.0 / 57600.0,
    0.0,
    7571.0 / 16695.0,
    393.0 / 640.0,
    -92097.0 / 339200.0,
    187.0 / 2100.0,
    1.0 / 40.0,
];

/// One Dormand-Prince step of `y' = f(t, y)`: the fifth-order result and the error estimate.
fn dopri_step(
    f: &impl Fn(f64, Vector3<f64>) -> Vector3<f64>,
    t: f64,
    y: Vector3<f64>,
    h: f64,
) -> (Vector3<f64>, f64) {
    let mut k = [Vector3::zeros(); 7];
    for s in 0..7 {
        let mut ys = y;
        for (j, kj) in k.iter().enumerate().take(s) {
            ys += h * A[s][j] * kj;
        }
        k[s] = f(t + C[s] * h, ys);
    }
    let mut y5 = y;
    let mut err = Vector3::zeros();
    for s in 0..7 {
        y5 += h * B5[s] * k[s];
        err += h * (B5[s] - B4[s]) * k[s];
    }
    (y5, err.norm())
}

/// Integrates `y' = f(t, y)` from `t0` to `t1` (either direction) with the local error per step
/// below `tolerance` (d). `stop(y)` ends the integration early (returns true at the point where
/// it fired, to within the step control). Returns the end state, the time reached and the
/// number of steps tried.
pub fn integrate(
    f: impl Fn(f64, Vector3<f64>) -> Vector3<f64>,
    y0: Vector3<f64>,
    t0: f64,
    t1: f64,
    tolerance: f64,
    stop: impl Fn(&Vector3<f64>) -> bool,
    mut on_accept: impl FnMut(f64, &Vector3<f64>),
) -> (Vector3<f64>, f64, u64) {
    let direction = (t1 - t0).signum();
    let span = (t1 - t0).abs();
    let mut h = span.min(0.1 * span.max(1e-3));
    let (mut t, mut y, mut tries) = (t0, y0, 0u64);
    while (t1 - t) * direction > 0.0 {
        h = h.min((t1 - t).abs());
        if h <= 1e-14 * span.max(1.0) {
            break;
        }
        tries += 1;
        let (next, err) = dopri_step(&f, t, y, direction * h);
        if err <= tolerance && !next.iter().any(|c| !c.is_finite()) {
            if stop(&next) {
                // Halve towards the event so the stop lands on it to within the step size.
                if h > 1e-9 {
                    h *= 0.5;
                    continue;
                }
                t += direction * h;
                y = next;
                on_accept(t, &y);
                return (y, t, tries);
            }
            t += direction * h;
            y = next;
            on_accept(t, &y);
        }
        // A step so long the error is not a number must shrink: NaN would otherwise make h
        // NaN, which `min` above turns back into the whole span, and loop for ever.
        let factor = if err == 0.0 {
            5.0
        } else if err.is_nan() {
            0.2
        } else {
            (0.9 * (tolerance / err).powf(0.2)).clamp(0.2, 5.0)
        };
        h *= factor;
    }
    (y, t, tries)
}

/// Advances a tracer at `p` (d) through `field` for `dt` time units. Returns the new position,
/// whether it reached the floor, and the number of steps tried.
pub fn advect(
    field: &dyn SteadyField,
    p: Point3<f64>,
    dt: f64,
    tolerance: f64,
) -> (Point3<f64>, bool, u64) {
    let rhs = |_t: f64, y: Vector3<f64>| {
        let s = field.sample(Point3::from(y));
        Vector3::new(s.horizontal[0], s.horizontal[1], -s.down)
    };
    // Stop a hair above the floor: the field is discontinuous on it at the orifice edges.
    let floor = 1e-9;
    let (y, _, tries) = integrate(
        rhs,
        p.coords,
        0.0,
        dt,
        tolerance,
        |y| y.z <= floor,
        |_, _| {},
    );
    let drained = y.z <= floor;
    (Point3::from(y), drained, tries)
}

/// The right-hand side of a streamline with height as the variable: the state is `(x, y, t)`,
/// `t` the travel time, so the streamline carries its own clock (going down, `t` grows).
fn height_rhs(field: &dyn SteadyField) -> impl Fn(f64, Vector3<f64>) -> Vector3<f64> + '_ {
    move |z: f64, y: Vector3<f64>| {
        let s = field.sample(Point3::new(y.x, y.y, z));
        let down = s.down.max(f64::MIN_POSITIVE);
        Vector3::new(
            -s.horizontal[0] / down,
            -s.horizontal[1] / down,
            -1.0 / down,
        )
    }
}

/// The time (the field's unit) a particle at `seed` (d) takes down its streamline to the
/// floor (a hair above it, where the field is discontinuous at the orifice's edges), and the
/// number of steps tried.
pub fn travel_time(field: &dyn SteadyField, seed: Point3<f64>, tolerance: f64) -> (f64, u64) {
    let state = Vector3::new(seed.x, seed.y, 0.0);
    let (y, _, tries) = integrate(
        height_rhs(field),
        state,
        seed.z,
        1e-9,
        tolerance,
        |_| false,
        |_, _| {},
    );
    (y.z, tries)
}

/// The streamline from `seed` (d) down to height `z_end` (d), as points every `spacing` (d) of
/// height (plus the ends). Returns the points and the number of steps tried.
pub fn streamline(
    field: &dyn SteadyField,
    seed: Point3<f64>,
    z_end: f64,
    spacing: f64,
    tolerance: f64,
) -> (Vec<Point3<f64>>, u64) {
    let rhs = height_rhs(field);
    let mut points = vec![seed];
    let mut next_out = seed.z - spacing;
    let mut total_tries = 0;
    let mut state = Vector3::new(seed.x, seed.y, 0.0);
    let mut z = seed.z;
    while next_out > z_end {
        let (y, _, tries) = integrate(&rhs, state, z, next_out, tolerance, |_| false, |_, _| {});
        total_tries += tries;
        state = y;
        z = next_out;
        points.push(Point3::new(y.x, y.y, z));
        next_out -= spacing;
    }
    let (y, _, tries) = integrate(&rhs, state, z, z_end, tolerance, |_| false, |_, _| {});
    total_tries += tries;
    points.push(Point3::new(y.x, y.y, z_end));
    (points, total_tries)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn exponential_decay_to_tolerance() {
        let (y, t, _) = integrate(
            |_, y| -y,
            Vector3::new(1.0, 2.0, 0.0),
            0.0,
            3.0,
            1e-12,
            |_| false,
            |_, _| {},
        );
        assert_relative_eq!(t, 3.0);
        assert_relative_eq!(y.x, (-3.0f64).exp(), max_relative = 1e-9);
        assert_relative_eq!(y.y, 2.0 * (-3.0f64).exp(), max_relative = 1e-9);
    }
}
