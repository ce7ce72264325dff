//! Computing the CKM's steady field once, in `setup`: the method chosen (exact where it
//! applies), finite differences marched from the floor data, and `auto`'s grid refinement
//! until the Richardson estimate meets the tolerance.

use super::config::{CkmConfig, CkmMethod, CkmSource};
use super::fd::{FdMethod, Grid, Marcher};
use super::field::{ExactField, GridField, source_profile};
use crate::error::Result;
use crate::model::SteadyField;
use crate::silo::{Orifice, Silo};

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
        let (exact, _) = source_profile(cfg, silo).ok_or_else(|| {
            cfg.invalid(
                "start_height",
                "starting above the floor needs the exact solution, which a disc orifice lacks",
            )
        })?;
        let xs: Vec<f64> = (0..grid.nx).map(|i| grid.x(i)).collect();
        let ys: Vec<f64> = (0..grid.ny).map(|j| grid.y(j)).collect();
        exact.on_grid(&xs, &ys, cfg.tau(z0))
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

/// `auto` without an exact solution: ADI (3D) or Crank-Nicolson (2D) with dz = dx, the grid
/// doubled until the Richardson estimate of the error at the requested heights is below the
/// tolerance.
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
    let mut cells = 16usize;
    let mut previous: Option<GridField> = None;
    let mut updates = 0;
    const MAX_CELLS: usize = 4096;
    loop {
        let grid = grid_with_cells(silo, cells);
        let (field, work) = solve_fd(
            cfg,
            silo,
            (method, grid, grid.dx),
            &probe_heights,
            top,
            false,
        )?;
        updates += work;
        if let Some(coarse) = &previous {
            let estimate = richardson_estimate(coarse, &field, &probe_heights);
            if estimate < cfg.tolerance {
                let (field, work) = if every_step {
                    solve_fd(cfg, silo, (method, grid, grid.dx), heights, top, true)?
                } else {
                    (field, 0)
                };
                updates += work;
                let text = format!(
                    "auto: {} on {}x{} cells, dz = {:.4} d, estimated error {estimate:.2e}",
                    method.name(),
                    grid.nx,
                    grid.ny,
                    grid.dx
                );
                return Ok((field, updates, text));
            }
            if cells * 2 > MAX_CELLS || (silo.is_3d() && cells * 2 > 512) {
                return Err(cfg.invalid(
                    "tolerance",
                    format!(
                        "{} not reached: {estimate:.2e} on the finest grid tried ({} cells across)",
                        cfg.tolerance, cells
                    ),
                ));
            }
        }
        previous = Some(field);
        cells *= 2;
    }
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
