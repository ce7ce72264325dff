//! `check ckm`'s cases in silos other than a box: the mapped finite volumes (`mapped.rs`)
//! against the Fourier-Bessel series in a cylinder and against the similarity solution in a
//! wedge and a cone hopper (the error tables and their orders), and the discharge through
//! every height kept in every shape.

use super::ckm::{B, CkmFigures};
use crate::models::ckm::bessel::CylinderSeries;
use crate::models::ckm::blaw::BLaw;
use crate::models::ckm::mapped::{self, MappedGrid};
use crate::silo::{Orifice, Section, ShapeKeys, Silo};
use std::fmt::Write;

/// The cylinder case: radius (d), orifice radius (d), the height compared (d).
const CYLINDER: (f64, f64, f64) = (10.0, 2.0, 10.0);

/// Three-point Gauss-Legendre nodes and weights on [-1, 1].
const GAUSS3: [(f64, f64); 3] = [
    (-0.774_596_669_241_483_4, 5.0 / 9.0),
    (0.0, 8.0 / 9.0),
    (0.774_596_669_241_483_4, 5.0 / 9.0),
];

fn keys(shape: &str) -> ShapeKeys {
    ShapeKeys {
        shape: Some(shape.to_string()),
        ..Default::default()
    }
}

/// The cylinder of [`CYLINDER`], 30 d high, its disc on the axis.
pub fn cylinder() -> Silo {
    let (r, a, _) = CYLINDER;
    let orifice = Orifice::Disc {
        center_x: r,
        center_y: r,
        radius: a,
    };
    let k = ShapeKeys {
        radius: Some(r),
        ..keys("cylinder")
    };
    Silo::shaped(None, None, 30.0, orifice, &k).expect("valid cylinder")
}

/// Every shape the mapped grid solves, with a name: a 2D and a quasi-2D wedge at 30
/// degrees, a cone at 20, the cylinder, a funnel at 45 over a 4 d tube.
pub fn shapes() -> Vec<(&'static str, Silo)> {
    let slot = Orifice::Slot {
        center_x: 15.0,
        half_width: 2.0,
    };
    let wedge = ShapeKeys {
        half_angle: Some(30.0),
        ..keys("wedge")
    };
    let disc = |r: f64, a: f64| Orifice::Disc {
        center_x: r,
        center_y: r,
        radius: a,
    };
    let cone = ShapeKeys {
        radius: Some(12.0),
        half_angle: Some(20.0),
        ..keys("cone")
    };
    let funnel = ShapeKeys {
        radius: Some(12.0),
        half_angle: Some(45.0),
        outlet_radius: Some(3.0),
        outlet_length: Some(4.0),
        ..keys("funnel")
    };
    let silo = |w, t, o, k: &ShapeKeys| Silo::shaped(w, t, 40.0, o, k).expect("valid shape");
    vec![
        ("wedge 2D", silo(Some(30.0), None, slot, &wedge)),
        ("wedge slab", silo(Some(30.0), Some(6.0), slot, &wedge)),
        ("cone", silo(None, None, disc(12.0, 2.0), &cone)),
        ("cylinder", cylinder()),
        ("funnel", silo(None, None, disc(12.0, 3.0), &funnel)),
    ]
}

/// The exact series' cell averages (by measure `r dr`) on `cells` rings of the cylinder.
fn exact_rings(series: &CylinderSeries, cells: usize, tau: f64) -> Vec<f64> {
    let (r_wall, _, _) = CYLINDER;
    let h = r_wall / cells as f64;
    (0..cells)
        .map(|i| {
            let (mut num, mut den) = (0.0, 0.0);
            for (x, w) in GAUSS3 {
                let r = (i as f64 + 0.5 + 0.5 * x) * h;
                num += w * r * series.eval(r, tau).0;
                den += w * r;
            }
            num / den
        })
        .collect()
}

/// Relative L2 error by measure of ring averages `got` against `want` on `cells` rings.
fn ring_error(got: &[f64], want: &[f64]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let m = ((i + 1) as f64).powi(2) - (i as f64).powi(2);
        num += m * (g - w).powi(2);
        den += m * w * w;
    }
    (num / den).sqrt()
}

/// The cylinder's error table against the series and its order (finest pair), into `fig`.
fn cylinder_order(out: &mut String, fig: &mut CkmFigures) {
    let (r, a, z) = CYLINDER;
    let silo = cylinder();
    let series = CylinderSeries::new(a, r);
    let b = BLaw::Constant(B);
    let _ = writeln!(
        out,
        "\ncylinder (radius {r} d, disc {a} d on the axis, b = {B} d): mapped finite volumes against the Fourier-Bessel series at z = {z} d, dz = dr"
    );
    let mut last: Option<f64> = None;
    for cells in [20, 40, 80, 160, 320] {
        let grid = MappedGrid::for_silo(&silo, cells);
        let dz = r / cells as f64;
        let (field, _, _) = mapped::march(&silo, &b, grid, (z, dz, 2), &[z], false);
        let got = field.level(z).expect("level at z");
        let err = ring_error(got, &exact_rings(&series, cells, B * z));
        let order = last.map(|e| (e / err).log2());
        if let Some(o) = order {
            fig.cylinder_order = o;
        }
        let _ = writeln!(
            out,
            "{cells:>6} rings: relative L2 {err:.3e}{}",
            order.map_or(String::new(), |o| format!("  order {o:.3}"))
        );
        last = Some(err);
    }
}

/// The hoppers' exact case: with `b = beta zeta` growing from the walls' apex (`zeta` the
/// height above it, the floor at `zeta = floor / tan`), `v = zeta^-(m+1) exp(-s^2 / (2 beta
/// zeta^2))` (`s` from the mid-plane or the axis; `m` 0 in a wedge, 1 in a cone) solves the
/// model and its wall condition exactly: the similarity variable `s / zeta` is the same on
/// every wall, where `beta v_eta + eta v = 0` is the Gaussian's own slope. Marched from its
/// cell averages at the floor to `z`, into `fig` the order of the finest pair.
fn hopper_exact(out: &mut String, fig: &mut CkmFigures) {
    let (z, beta) = (10.0, 0.3);
    let _ = writeln!(
        out,
        "\nhoppers: the similarity solution with b = {beta} x the height above the walls' apex, at z = {z} d (dz = floor width / n)"
    );
    for (name, silo) in shapes()
        .into_iter()
        .filter(|(n, _)| *n == "wedge 2D" || *n == "cone")
    {
        let (mid, floor, tan, radial) = match (silo.section(0.0), silo.section(0.0)) {
            (
                Section::Band {
                    lo, hi, hi_slope, ..
                },
                _,
            ) => (0.5 * (lo + hi), 0.5 * (hi - lo), hi_slope, false),
            (Section::Disc { radius, slope, .. }, _) => (0.0, radius, slope, true),
        };
        let apex = floor / tan;
        let b = BLaw::Linear {
            at_floor: beta * apex,
            slope: beta,
        };
        let grid_at = |cells: usize| MappedGrid::for_silo(&silo, cells);
        // The exact solution's average over each cell (by measure) at height z.
        let averages = |grid: MappedGrid, z: f64| -> Vec<f64> {
            let zeta = z + apex;
            let w = (2.0 * beta).sqrt() * zeta;
            let faces = grid.faces(&silo, z);
            faces
                .windows(2)
                .map(|f| {
                    let (s0, s1) = (f[0] - mid, f[1] - mid);
                    if radial {
                        // int r exp(-r^2 / w^2) dr over the ring / int r dr.
                        let int =
                            0.5 * w * w * ((-(s0 / w).powi(2)).exp() - (-(s1 / w).powi(2)).exp());
                        int / (0.5 * (s1 * s1 - s0 * s0)) / zeta.powi(2)
                    } else {
                        let int = 0.5
                            * std::f64::consts::PI.sqrt()
                            * w
                            * (libm::erf(s1 / w) - libm::erf(s0 / w));
                        int / (s1 - s0) / zeta
                    }
                })
                .collect()
        };
        let measure_error = |grid: MappedGrid, got: &[f64], want: &[f64]| {
            let faces = grid.faces(&silo, z);
            let (mut num, mut den) = (0.0, 0.0);
            for (f, (g, w)) in faces.windows(2).zip(got.iter().zip(want)) {
                let m = if radial {
                    f[1] * f[1] - f[0] * f[0]
                } else {
                    f[1] - f[0]
                };
                num += m * (g - w).powi(2);
                den += m * w * w;
            }
            (num / den).sqrt()
        };
        let mut row = format!("{name:>10}:");
        let mut last: Option<f64> = None;
        for cells in [20, 40, 80, 160, 320] {
            let grid = grid_at(cells);
            let start = averages(grid, 0.0);
            let dz = 2.0 * floor / cells as f64;
            let (field, _, _) = mapped::march_from(&silo, &b, grid, start, (z, dz, 2), &[z], false);
            let err = measure_error(
                grid,
                field.level(z).expect("level at z"),
                &averages(grid, z),
            );
            let _ = write!(row, "  {cells}: {err:.2e}");
            if let Some(prev) = last {
                let o = (prev / err).log2();
                let _ = write!(row, " ({o:.2})");
                // The pair farthest from second order, over both hoppers.
                if fig.hopper_order == 0.0 || (o - 2.0).abs() > (fig.hopper_order - 2.0).abs() {
                    fig.hopper_order = o;
                }
            }
            last = Some(err);
        }
        let _ = writeln!(out, "{row}");
    }
}

/// The discharge through every height from the orifice to 40 d, in every shape: the
/// largest relative change over the march, into `fig`.
fn shape_discharge(out: &mut String, fig: &mut CkmFigures) {
    let _ = writeln!(
        out,
        "\ndischarge through every height, 0 to 40 d, 128 cells, dz = 0.05 d: largest |dQ/Q|"
    );
    for (name, silo) in shapes() {
        let grid = MappedGrid::for_silo(&silo, 128);
        let b = BLaw::Linear {
            at_floor: B,
            slope: 0.02,
        };
        let (_, _, drift) = mapped::march(&silo, &b, grid, (40.0, 0.05, 2), &[], false);
        fig.shape_flux_drift = fig.shape_flux_drift.max(drift);
        let _ = writeln!(out, "{name:>12}: {drift:.2e}");
    }
}

/// Runs the three parts into `out` and `fig`.
pub fn run(out: &mut String, fig: &mut CkmFigures) {
    cylinder_order(out, fig);
    hopper_exact(out, fig);
    shape_discharge(out, fig);
}
