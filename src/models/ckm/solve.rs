//! Computing the CKM's steady field once, in `setup`: the method chosen (exact where it
//! applies), finite differences marched from the floor data, and `auto`'s grid refinement
//! until the Richardson estimate meets the tolerance.

use super::bessel::CylinderField;
use super::blaw::BLaw;
use super::compact::CompactMarcher;
use super::config::{CkmConfig, CkmMethod, CkmSource};
use super::disc::DiscSource;
use super::fd::{FdMethod, Grid, Marcher};
use super::field::{ExactField, GridField, source_profile};
use super::mapped::{self, MappedGrid};
use crate::error::{Error, Result};
use crate::model::SteadyField;
use crate::silo::{Orifice, Silo};

mod compact_path;
use compact_path::{solve_auto_compact, solve_compact};

/// The field for `cfg` on `silo`, how it was computed (for the manifest) and the grid-point
/// updates that took: the exact solution where the method allows it and the orifice has one,
/// else finite differences up to `top` (d) that keep levels at `heights` (d) and, with
/// `every_step`, at every z-step (for tracers and paths).
pub(super) fn solve(
    cfg: &CkmConfig,
    silo: &Silo,
    heights: &[f64],
    top: f64,
    every_step: bool,
) -> Result<(Box<dyn SteadyField>, String, u64)> {
    if !silo.is_box() {
        return solve_shaped(cfg, silo, heights, top, every_step);
    }
    let exact = ExactField::of_config(cfg, silo);
    let solved: (Box<dyn SteadyField>, String, u64) = match (cfg.method, exact) {
        (CkmMethod::Auto | CkmMethod::Exact, Some(field)) => (
            Box::new(field),
            "exact (image sum / cosine series)".to_string(),
            0,
        ),
        (CkmMethod::Exact, None) => {
            return Err(cfg.invalid(
                "method",
                "exact needs a slot or rectangular orifice (this silo has a disc); use auto or a finite-difference method",
            ));
        }
        (CkmMethod::Auto, None) => {
            let (field, updates, text) = solve_auto_fd(cfg, silo, heights, top, every_step)?;
            (Box::new(field), text, updates)
        }
        (CkmMethod::Compact, _) => {
            let grid = default_grid(cfg, silo);
            let dz = cfg.dz.unwrap_or(COMPACT_DZ * grid.dx);
            let (field, updates, z_exact) =
                solve_compact(cfg, silo, (grid, dz), heights, top, every_step)?;
            let text = format!(
                "compact-4 on {}x{} cells, dz = {dz:.4} d, exact below z = {z_exact:.4} d",
                grid.nx, grid.ny
            );
            (Box::new(field), text, updates)
        }
        (CkmMethod::Fd(method), _) => {
            let grid = default_grid(cfg, silo);
            let dz = match (cfg.dz, method) {
                (Some(dz), _) => dz,
                (None, FdMethod::Explicit) => {
                    0.9 * Marcher::explicit_limit(grid, cfg.b.max_on(0.0, top))
                }
                (None, _) => grid.dx,
            };
            if !(dz.is_finite() && dz > 0.0) {
                return Err(cfg.invalid("dz", format!("must be a positive length in d (got {dz})")));
            }
            let (field, updates) =
                solve_fd(cfg, silo, (method, grid, dz), heights, top, every_step)?;
            let text = format!(
                "{} on {}x{} cells, dz = {dz:.4} d",
                method.name(),
                grid.nx,
                grid.ny
            );
            (Box::new(field), text, updates)
        }
    };
    Ok(solved)
}

/// Cells across a fitting field's cross-section (`kinematic_field` in a silo other than a
/// box): the mapped scheme's error there is about 1e-4 of the profile (check ckm), far below
/// any model's noise, at a few milliseconds a march.
const FITTING_CELLS: usize = 128;

/// The CKM's field with constant `b` (d) on `silo`, the orifice as its source, good at
/// `heights` (d): exact in a box with a slot or rectangle and in a cylinder, finite volumes
/// on the mapped grid (`FITTING_CELLS` across) in the other shapes the CKM runs in; `None`
/// where there is neither (a box's disc, an orifice off a round silo's axis). What b_fit
/// fits each model's profiles against.
pub fn kinematic_field(silo: &Silo, b: f64, heights: &[f64]) -> Option<Box<dyn SteadyField>> {
    if silo.is_box() {
        return ExactField::of_silo(silo, b).map(|f| Box::new(f) as Box<dyn SteadyField>);
    }
    if let Some(field) = CylinderField::of_silo(silo, BLaw::Constant(b)) {
        return Some(Box::new(field));
    }
    if !mapped::has_the_walls_symmetry(silo) {
        return None;
    }
    let top = heights.iter().copied().fold(0.0, f64::max);
    let grid = MappedGrid::for_silo(silo, FITTING_CELLS);
    let floor = silo.section(0.0).across();
    let (field, _, _) = mapped::march(
        silo,
        &BLaw::Constant(b),
        grid,
        (top.max(floor / 4.0), floor / FITTING_CELLS as f64, 2),
        heights,
        false,
    );
    Some(Box::new(field))
}

/// The field in a silo other than a box (the settings checked what applies): the
/// Fourier-Bessel series in a cylinder, else finite volumes on the mapped grid, doubled from
/// 16 cells across until the Richardson estimate at `heights` (or `top`) meets the tolerance,
/// or on the configured cells.
fn solve_shaped(
    cfg: &CkmConfig,
    silo: &Silo,
    heights: &[f64],
    top: f64,
    every_step: bool,
) -> Result<(Box<dyn SteadyField>, String, u64)> {
    if let Some(field) = CylinderField::of_silo(silo, cfg.b.clone()) {
        return Ok((
            Box::new(field),
            "exact (Fourier-Bessel series in the cylinder)".to_string(),
            0,
        ));
    }
    let floor_width = silo.section(0.0).across();
    let run = |cells: usize, keep: &[f64], every_step: bool| {
        let grid = MappedGrid::for_silo(silo, cells);
        let dz = cfg.dz.unwrap_or(floor_width / grid.cells as f64);
        let (field, updates, _) = mapped::march(
            silo,
            &cfg.b,
            grid,
            (top, dz, cfg.rannacher_steps),
            keep,
            every_step,
        );
        (field, updates)
    };
    let probe_heights: Vec<f64> = if heights.is_empty() {
        vec![top]
    } else {
        heights.iter().copied().filter(|&h| h > 0.0).collect()
    };
    if let Some(cells) = cfg.cells_x {
        let (field, updates) = run(cells, heights, every_step);
        let text = format!(
            "finite volumes on a mapped grid of {} cells",
            field.grid().cells
        );
        return Ok((Box::new(field), text, updates));
    }
    // Doubling 16 -> 4096 cells; the last pair's estimate is reported if never met.
    let (mut coarse, mut updates) = run(16, &probe_heights, false);
    loop {
        let cells = 2 * coarse.grid().cells;
        let (fine, more) = run(cells, &probe_heights, false);
        updates += more;
        let estimate = probe_heights
            .iter()
            .filter_map(|&z| fine.richardson(&coarse, z))
            .fold(0.0, f64::max);
        if estimate < cfg.tolerance || cells >= 4096 {
            let field = if every_step {
                let (field, more) = run(cells, heights, true);
                updates += more;
                field
            } else {
                fine
            };
            let text = format!(
                "auto: finite volumes on a mapped grid of {cells} cells, estimated error {estimate:.2e}"
            );
            return Ok((Box::new(field), text, updates));
        }
        coarse = fine;
    }
}

/// Cell averages of the orifice's indicator: exact overlaps for slots and rectangles, 16 x 16
/// sub-samples per cell for a disc.
pub fn orifice_cell_averages(silo: &Silo, grid: Grid) -> Vec<f64> {
    let overlap = |lo: f64, hi: f64, a: f64, b: f64| ((hi.min(b) - lo.max(a)) / (b - a)).max(0.0);
    let (cx, cy) = silo.orifice().center();
    let mut v = vec![0.0; grid.len()];
    for j in 0..grid.ny {
        let (y0, y1) = (j as f64 * grid.dy, (j + 1) as f64 * grid.dy);
        for i in 0..grid.nx {
            let (x0, x1) = (i as f64 * grid.dx, (i + 1) as f64 * grid.dx);
            v[j * grid.nx + i] = match silo.orifice() {
                Orifice::Slot { half_width, .. } => {
                    overlap(cx - half_width, cx + half_width, x0, x1)
                }
                Orifice::Rect { half_x, half_y, .. } => {
                    overlap(cx - half_x, cx + half_x, x0, x1)
                        * overlap(cy - half_y, cy + half_y, y0, y1)
                }
                Orifice::Disc { .. } => {
                    const SUB: usize = 16;
                    let mut inside = 0;
                    for a in 0..SUB {
                        for c in 0..SUB {
                            let x = x0 + (c as f64 + 0.5) / SUB as f64 * grid.dx;
                            let y = y0 + (a as f64 + 0.5) / SUB as f64 * grid.dy;
                            inside += silo.orifice_contains(x, y) as usize;
                        }
                    }
                    inside as f64 / (SUB * SUB) as f64
                }
            };
        }
    }
    v
}

/// The grid of a finite-difference method given by name: the configured cells, by default 8
/// per d across (and through), at least 2.
fn default_grid(cfg: &CkmConfig, silo: &Silo) -> Grid {
    let cells =
        |given: Option<usize>, extent: f64| given.unwrap_or((8.0 * extent).ceil() as usize).max(2);
    let nx = cells(cfg.cells_x, silo.width());
    grid_over(silo, nx, silo.thickness().map(|t| cells(cfg.cells_y, t)))
}

/// Marches finite differences on `grid` and keeps levels at `heights` (all steps when
/// `every_step`). Returns the field and the grid-point updates.
fn solve_fd(
    cfg: &CkmConfig,
    silo: &Silo,
    (method, grid, dz): (FdMethod, Grid, f64),
    heights: &[f64],
    top: f64,
    every_step: bool,
) -> Result<(GridField, u64)> {
    let z0 = cfg.start_height;
    // A sunken source or a source narrower than the orifice starts from the exact solution
    // even at the floor (there it is smooth, or the orifice's cell averages are not its data).
    let exact_start = z0 > 0.0 || cfg.source_depth > 0.0 || cfg.source_width.is_some();
    let mut v = if exact_start {
        exact_on_grid(cfg, silo, grid, cfg.tau(z0)).ok_or_else(|| {
            cfg.invalid(
                "start_height",
                "too close to the floor for the disc's exact start (its quadrature needs a spread sqrt(4 tau) of at least 1/200 of the radius)",
            )
        })?
    } else if cfg.source == CkmSource::Point {
        return Err(cfg.invalid(
            "start_height",
            "a point source is singular at the floor: finite differences must start above it (start_height > 0)",
        ));
    } else {
        orifice_cell_averages(silo, grid)
    };
    let mut marcher = Marcher::new(grid, method, cfg.rannacher_steps)
        .map_err(|e| cfg.invalid(&e.field, e.problem))?
        .with_periodic_y(silo.periodic_y() && grid.is_3d());
    let mut levels = vec![z0];
    let mut data = vec![v.clone()];
    let mut targets: Vec<f64> = heights.iter().copied().filter(|&h| h > z0).collect();
    targets.push(top);
    targets.sort_by(f64::total_cmp);
    targets.dedup();
    let mut z = z0;
    let mut updates = 0;
    for target in targets {
        if target <= z {
            continue;
        }
        let work = marcher
            .march(
                &mut v,
                &cfg.b,
                z,
                target,
                dz,
                z == z0 && z0 == 0.0,
                |zs, vs| {
                    if every_step && zs < target {
                        levels.push(zs);
                        data.push(vs.to_vec());
                    }
                },
            )
            .map_err(|e| cfg.invalid(&e.field, e.problem))?;
        updates += work.point_updates;
        z = target;
        levels.push(z);
        data.push(v.clone());
    }
    Ok((
        GridField {
            grid,
            levels,
            data,
            b: cfg.b.clone(),
            periodic_y: silo.periodic_y(),
        },
        updates,
    ))
}

/// `auto` without an exact solution (a disc orifice): ADI (3D) or Crank-Nicolson (2D) with
/// dz = dx on 16 and 32 cells, kept if their Richardson estimate of the error at the requested
/// heights is below the tolerance (the cheapest answer to a loose tolerance: 16^2 and 32^2 ADI
/// cost 0.5 ms, the compact ladder's first pair tens of ms); else the compact scheme
/// ([`solve_auto_compact`]), which reaches any tolerance on far fewer cells, between walls and
/// in a silo periodic in y alike.
fn solve_auto_fd(
    cfg: &CkmConfig,
    silo: &Silo,
    heights: &[f64],
    top: f64,
    every_step: bool,
) -> Result<(GridField, u64, String)> {
    let method = if silo.is_3d() {
        FdMethod::Adi
    } else {
        FdMethod::CrankNicolson
    };
    let probe_heights: Vec<f64> = if heights.is_empty() {
        vec![top]
    } else {
        heights.to_vec()
    };
    let solve_on = |cells: usize, heights: &[f64], every_step: bool| {
        let grid = grid_with_cells(silo, cells);
        solve_fd(cfg, silo, (method, grid, grid.dx), heights, top, every_step)
    };
    let (coarse, coarse_work) = solve_on(16, &probe_heights, false)?;
    let (fine, fine_work) = solve_on(32, &probe_heights, false)?;
    let mut updates = coarse_work + fine_work;
    let estimate = richardson_estimate(&coarse, &fine, &probe_heights);
    if estimate >= cfg.tolerance {
        let (field, more, text) = solve_auto_compact(cfg, silo, heights, top, every_step)?;
        return Ok((field, updates + more, text));
    }
    let field = if every_step {
        let (field, work) = solve_on(32, heights, true)?;
        updates += work;
        field
    } else {
        fine
    };
    let grid = field.grid;
    let text = format!(
        "auto: {} on {}x{} cells, dz = {:.4} d, estimated error {estimate:.2e}",
        method.name(),
        grid.nx,
        grid.ny,
        grid.dx
    );
    Ok((field, updates, text))
}

/// A grid of square cells, `cells_across_shorter` across the shorter horizontal side.
fn grid_with_cells(silo: &Silo, cells_across_shorter: usize) -> Grid {
    // Square cells, `cells_across_shorter` across the shorter horizontal side.
    let shorter = silo
        .thickness()
        .map_or(silo.width(), |t| t.min(silo.width()));
    let h = shorter / cells_across_shorter as f64;
    let count = |extent: f64| (extent / h).round().max(2.0) as usize;
    grid_over(silo, count(silo.width()), silo.thickness().map(count))
}

/// A grid of `nx` cells across the silo and `ny` through its thickness (3D only).
fn grid_over(silo: &Silo, nx: usize, ny: Option<usize>) -> Grid {
    let (ny, dy) = match (ny, silo.thickness()) {
        (Some(ny), Some(t)) => (ny, t / ny as f64),
        _ => (1, 1.0),
    };
    Grid {
        nx,
        ny,
        dx: silo.width() / nx as f64,
        dy,
    }
}

/// Relative L2 difference between a coarse and a twice-finer solution at `heights`, the fine
/// one restricted to the coarse cells (finite-volume averages), over 3 (second order).
fn richardson_estimate(coarse: &GridField, fine: &GridField, heights: &[f64]) -> f64 {
    let (cg, fg) = (coarse.grid, fine.grid);
    let rx = fg.nx / cg.nx;
    let ry = (fg.ny / cg.ny).max(1);
    let mut worst: f64 = 0.0;
    for &h in heights {
        let at = |f: &GridField| {
            f.levels
                .iter()
                .position(|&z| (z - h).abs() < 1e-9)
                .map(|k| f.data[k].clone())
        };
        let (Some(c), Some(f)) = (at(coarse), at(fine)) else {
            continue;
        };
        let (mut num, mut den) = (0.0, 0.0);
        for j in 0..cg.ny {
            for i in 0..cg.nx {
                let mut avg = 0.0;
                for a in 0..ry {
                    for b in 0..rx {
                        avg += f[(j * ry + a) * fg.nx + i * rx + b];
                    }
                }
                avg /= (rx * ry) as f64;
                num += (avg - c[j * cg.nx + i]).powi(2);
                den += avg * avg;
            }
        }
        worst = worst.max((num / den).sqrt() / 3.0);
    }
    worst
}

/// z-step of the compact scheme in cell widths, by default and in `auto`: the cheapest for an
/// error in the ladder of BENCHMARKS.md (dz = 2-4 dx; at 8 dx Crank-Nicolson's barely damped
/// stiff modes spoil the extrapolation).
const COMPACT_DZ: f64 = 2.0;

/// The exact solution on `grid`'s cell centres after diffusion time `tau > 0` (d^2): the
/// product solution of a slot, rectangle or point source, or the quadrature over a disc
/// orifice's chords. `None` only where the disc's quadrature does not converge (a spread far
/// below its radius).
fn exact_on_grid(cfg: &CkmConfig, silo: &Silo, grid: Grid, tau: f64) -> Option<Vec<f64>> {
    let xs: Vec<f64> = (0..grid.nx).map(|i| grid.x(i)).collect();
    let ys: Vec<f64> = (0..grid.ny).map(|j| grid.y(j)).collect();
    if let Some((exact, _)) = source_profile(cfg, silo) {
        return Some(exact.on_grid(&xs, &ys, tau));
    }
    let Orifice::Disc {
        center_x,
        center_y,
        radius,
    } = silo.orifice()
    else {
        unreachable!("only a disc orifice source lacks a product solution")
    };
    let disc = DiscSource {
        cx: center_x,
        cy: center_y,
        radius,
        width: silo.width(),
        thickness: silo.thickness().unwrap_or(1.0),
        periodic_y: silo.periodic_y(),
    };
    disc.on_grid(&xs, &ys, tau).map(|(v, _)| v)
}

/// `auto`'s refinement stopped at its finest grid, `cells` across, with `estimate` still
/// above the tolerance.
fn tolerance_not_reached(cfg: &CkmConfig, estimate: f64, cells: usize) -> Error {
    cfg.invalid(
        "tolerance",
        format!(
            "{} not reached: {estimate:.2e} on the finest grid tried ({cells} cells across)",
            cfg.tolerance
        ),
    )
}
