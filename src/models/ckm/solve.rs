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

/// The height (d) below which the compact scheme takes the exact solution: the configured
/// start height, or where the floor's edges have spread over the source's smallest half-extent
/// (`sqrt(4 tau) = a`: the orifice's half-width, a rectangle's shorter half-side, a disc's
/// radius, half a `source_width`), the data smooth on the grid scale that reaches fourth
/// order; 0 if a sunken source has spread that far at the floor.
fn compact_start_height(cfg: &CkmConfig, silo: &Silo) -> Result<f64> {
    if cfg.start_height > 0.0 {
        return Ok(cfg.start_height);
    }
    if cfg.source == CkmSource::Point {
        return Err(cfg.invalid(
            "start_height",
            "a point source is singular at the floor: finite differences must start above it (start_height > 0)",
        ));
    }
    let a = source_half_extent(cfg, silo);
    let tau_smooth = 0.25 * a * a;
    if cfg.tau(0.0) >= tau_smooth {
        return Ok(0.0);
    }
    // tau(z) increases with z (b > 0): bisection to round-off.
    let (mut lo, mut hi) = (0.0, silo.height());
    if cfg.tau(hi) <= tau_smooth {
        return Ok(hi);
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if cfg.tau(mid) < tau_smooth {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(hi)
}

/// The smallest half-extent (d) of an orifice source: the slot's half-width, a rectangle's
/// shorter half-side, a disc's radius, or half a `source_width`.
fn source_half_extent(cfg: &CkmConfig, silo: &Silo) -> f64 {
    match (cfg.source_width, silo.orifice()) {
        (Some(w), _) => 0.5 * w,
        (None, Orifice::Slot { half_width, .. }) => half_width,
        (None, Orifice::Rect { half_x, half_y, .. }) => half_x.min(half_y),
        (None, Orifice::Disc { radius, .. }) => radius,
    }
}

/// The floor data (cell averages) of an orifice source at `z = 0` with no diffusion time:
/// the orifice's indicator, or the `source_width` strip's across the orifice.
fn floor_data(cfg: &CkmConfig, silo: &Silo, grid: Grid) -> Vec<f64> {
    let Some(width) = cfg.source_width else {
        return orifice_cell_averages(silo, grid);
    };
    let (cx, _) = silo.orifice().center();
    let narrowed = match silo.orifice() {
        Orifice::Slot { .. } => Orifice::Slot {
            center_x: cx,
            half_width: 0.5 * width,
        },
        Orifice::Rect {
            center_y, half_y, ..
        } => Orifice::Rect {
            center_x: cx,
            center_y,
            half_x: 0.5 * width,
            half_y,
        },
        Orifice::Disc { .. } => unreachable!("source_width is refused for a disc"),
    };
    let silo = Silo::new(silo.width(), silo.thickness(), silo.height(), narrowed)
        .expect("a validated source_width fits the silo");
    orifice_cell_averages(&silo, grid)
}

/// The compact scheme on `grid` with z-steps of at most `dz` (d): the exact solution at the
/// levels below [`compact_start_height`] (the floor's cell averages at z = 0), the compact
/// march above it from the exact data there, levels kept at `heights` and, with
/// `every_step`, every z-step. Returns the field, the grid-point updates (three per point
/// and compact step, one per exactly evaluated point) and the start height (d).
fn solve_compact(
    cfg: &CkmConfig,
    silo: &Silo,
    (grid, dz): (Grid, f64),
    heights: &[f64],
    top: f64,
    every_step: bool,
) -> Result<(GridField, u64, f64)> {
    if !(dz.is_finite() && dz > 0.0) {
        return Err(cfg.invalid("dz", format!("must be a positive length in d (got {dz})")));
    }
    let z_exact = compact_start_height(cfg, silo)?.min(top);
    let exact = |z: f64| -> Result<Vec<f64>> {
        let tau = cfg.tau(z);
        if tau <= 0.0 {
            return Ok(floor_data(cfg, silo, grid));
        }
        exact_on_grid(cfg, silo, grid, tau).ok_or_else(|| {
            cfg.invalid(
                "dz",
                format!(
                    "the level at z = {z} d is too close to the floor for the disc's exact solution (its quadrature needs a spread sqrt(4 tau) of at least 1/200 of the radius); use a larger dz"
                ),
            )
        })
    };
    let mut targets: Vec<f64> = heights.iter().copied().filter(|&h| h < top).collect();
    targets.push(top);
    targets.sort_by(f64::total_cmp);
    targets.dedup();
    // Exact levels: from the start (the floor, or a configured start height) up to z_exact.
    let first = if cfg.start_height > 0.0 || cfg.source == CkmSource::Point {
        z_exact
    } else {
        0.0
    };
    let mut exact_levels: Vec<f64> = vec![first];
    if every_step && z_exact > first {
        let steps = (z_exact / dz).ceil() as usize;
        exact_levels.extend((1..steps).map(|s| z_exact * s as f64 / steps as f64));
    }
    exact_levels.extend(
        targets
            .iter()
            .copied()
            .filter(|&h| h > first && h < z_exact),
    );
    exact_levels.push(z_exact);
    exact_levels.sort_by(f64::total_cmp);
    exact_levels.dedup();
    let mut levels = Vec::with_capacity(exact_levels.len());
    let mut data = Vec::with_capacity(exact_levels.len());
    let mut updates = 0u64;
    for &z in &exact_levels {
        levels.push(z);
        data.push(exact(z)?);
        updates += grid.len() as u64;
    }
    let mut marcher = CompactMarcher::new(
        grid,
        silo.periodic_y(),
        data.last().expect("z_exact is a level").clone(),
    );
    let mut v = vec![0.0; grid.len()];
    let constant_b = cfg.b.is_constant().then(|| cfg.b.at(0.0));
    let mut z = z_exact;
    for target in targets {
        if target <= z {
            continue;
        }
        let steps = ((target - z) / dz).ceil().max(1.0) as usize;
        let step = (target - z) / steps as f64;
        for s in 0..steps {
            let za = z + s as f64 * step;
            let zb = if s + 1 == steps { target } else { za + step };
            // With a constant b every step has the same dtau to the last bit, so the
            // factorisations are reused (as in the Marcher).
            let dtau = constant_b.map_or_else(|| cfg.b.tau(zb) - cfg.b.tau(za), |b| b * step);
            marcher.step(dtau);
            updates += 3 * grid.len() as u64;
            if every_step || s + 1 == steps {
                marcher.value_into(&mut v);
                levels.push(zb);
                data.push(v.clone());
            }
        }
        z = target;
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
        z_exact,
    ))
}

/// `auto` by the compact scheme: dz = 2 dx, the grid doubled from 16 cells across the shorter
/// side until the Richardson estimate of the finer grid's error, `|u_2h - u_h| / 15` (fourth
/// order) at the requested heights, is below the tolerance.
fn solve_auto_compact(
    cfg: &CkmConfig,
    silo: &Silo,
    heights: &[f64],
    top: f64,
    every_step: bool,
) -> Result<(GridField, u64, String)> {
    let probe_heights: Vec<f64> = if heights.is_empty() {
        vec![top]
    } else {
        heights.to_vec()
    };
    // The coarsest grid resolves the source's smallest half-extent `a` by START_CELLS_PER_A
    // cells (at least 16 across), every next one exactly twice as fine in both directions, so
    // that the estimate compares the same points (rounding each grid's own counts would not
    // always double).
    let shorter = silo
        .thickness()
        .map_or(silo.width(), |t| t.min(silo.width()));
    let first = ((START_CELLS_PER_A * shorter / source_half_extent(cfg, silo)).ceil() as usize)
        .clamp(16, AUTO_MAX_CELLS_3D / 4);
    let mut cells = first;
    let mut previous: Option<GridField> = None;
    let mut updates = 0;
    let base = grid_with_cells(silo, first);
    loop {
        let m = cells / first;
        let grid = grid_over(silo, base.nx * m, silo.thickness().map(|_| base.ny * m));
        let dz = COMPACT_DZ * grid.dx.min(grid.dy);
        let (field, work, z_exact) =
            solve_compact(cfg, silo, (grid, dz), &probe_heights, top, false)?;
        updates += work;
        if let Some(coarse) = &previous {
            let estimate = richardson_estimate_point(coarse, &field, &probe_heights);
            if estimate < cfg.tolerance {
                let (field, work) = if every_step {
                    let (f, w, _) = solve_compact(cfg, silo, (grid, dz), heights, top, true)?;
                    (f, w)
                } else {
                    (field, 0)
                };
                updates += work;
                let text = format!(
                    "auto: compact-4 on {}x{} cells, dz = {dz:.4} d, exact below z = {z_exact:.4} d, estimated error {estimate:.2e}",
                    grid.nx, grid.ny
                );
                return Ok((field, updates, text));
            }
            if cells * 2 > AUTO_MAX_CELLS_3D {
                return Err(tolerance_not_reached(cfg, estimate, cells));
            }
        }
        previous = Some(field);
        cells *= 2;
    }
}

/// Cells per half-extent of the source on `auto`'s coarsest compact grid: on coarser grids
/// the error falls faster than fourth order (16 to 32 cells over a 2 d disc's radius in a
/// 20 d silo: by 180), so the estimate from them overstates the finer grid's error 5-fold.
const START_CELLS_PER_A: f64 = 4.0;

/// The finest grid `auto` refines to in 3D, in cells across the shorter side.
pub(super) const AUTO_MAX_CELLS_3D: usize = 512;

/// The midpoint of six values, sixth-order: `(3, -25, 150, 150, -25, 3) / 256`.
fn midpoint6(f: [f64; 6]) -> f64 {
    (3.0 * (f[0] + f[5]) - 25.0 * (f[1] + f[4]) + 150.0 * (f[2] + f[3])) / 256.0
}

/// A twice-finer grid's point values (`n_fine = 2 n` cells) at the coarse cell centres, which
/// lie midway between fine ones: sixth-order interpolation, mirrored at the walls (the
/// solution's even extension is smooth there, as the compact scheme assumes). `at(k)` is the
/// index in `fine` of the line's `k`-th value.
fn restrict_line(fine: &[f64], n_fine: usize, at: impl Fn(usize) -> usize) -> Vec<f64> {
    let mirror = |k: i64| -> usize {
        let n = n_fine as i64;
        let k = if k < 0 { -k - 1 } else { k };
        (if k >= n { 2 * n - 1 - k } else { k }).clamp(0, n - 1) as usize
    };
    (0..n_fine / 2)
        .map(|i| {
            let c = 2 * i as i64;
            midpoint6(std::array::from_fn(|k| fine[at(mirror(c - 2 + k as i64))]))
        })
        .collect()
}

/// Relative L2 difference between a coarse and a twice-finer solution of point values at
/// `heights`, the fine one interpolated to the coarse centres to sixth order (an average of
/// point values would add an O(h^2) error of its own), over 15: the fourth-order estimate of
/// the finer solution's error.
fn richardson_estimate_point(coarse: &GridField, fine: &GridField, heights: &[f64]) -> f64 {
    let (cg, fg) = (coarse.grid, fine.grid);
    let mut worst: f64 = 0.0;
    for &h in heights {
        fn at(f: &GridField, h: f64) -> Option<&[f64]> {
            f.levels
                .iter()
                .position(|&z| (z - h).abs() < 1e-9)
                .map(|k| &f.data[k][..])
        }
        let (Some(c), Some(f)) = (at(coarse, h), at(fine, h)) else {
            continue;
        };
        // Along x row by row (fine rows), then along y column by column.
        let rows: Vec<Vec<f64>> = (0..fg.ny)
            .map(|j| restrict_line(f, fg.nx, |i| j * fg.nx + i))
            .collect();
        let restricted: Vec<f64> = if cg.is_3d() {
            let mut out = vec![0.0; cg.len()];
            for i in 0..cg.nx {
                let column: Vec<f64> = rows.iter().map(|r| r[i]).collect();
                for (j, v) in restrict_line(&column, fg.ny, |k| k).into_iter().enumerate() {
                    out[j * cg.nx + i] = v;
                }
            }
            out
        } else {
            rows.concat()
        };
        let (mut num, mut den) = (0.0, 0.0);
        for (r, c) in restricted.iter().zip(c) {
            num += (r - c).powi(2);
            den += r * r;
        }
        worst = worst.max((num / den).sqrt() / 15.0);
    }
    worst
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
