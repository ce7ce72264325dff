//! The compact scheme's path of the CKM's solve: the height below which it takes the exact
//! solution, the floor's data, one solve on a grid and `auto`'s refinement with its
//! pointwise Richardson estimate (fourth order, so the grids it needs are few).

use super::*;

/// The height (d) below which the compact scheme takes the exact solution: the configured
/// start height, or where the floor's edges have spread over the source's smallest half-extent
/// (`sqrt(4 tau) = a`: the orifice's half-width, a rectangle's shorter half-side, a disc's
/// radius, half a `source_width`), the data smooth on the grid scale that reaches fourth
/// order; 0 if a sunken source has spread that far at the floor.
pub(super) fn compact_start_height(cfg: &CkmConfig, silo: &Silo) -> Result<f64> {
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
pub(super) fn source_half_extent(cfg: &CkmConfig, silo: &Silo) -> f64 {
    match (cfg.source_width, silo.orifice()) {
        (Some(w), _) => 0.5 * w,
        (None, Orifice::Slot { half_width, .. }) => half_width,
        (None, Orifice::Rect { half_x, half_y, .. }) => half_x.min(half_y),
        (None, Orifice::Disc { radius, .. }) => radius,
    }
}

/// The floor data (cell averages) of an orifice source at `z = 0` with no diffusion time:
/// the orifice's indicator, or the `source_width` strip's across the orifice.
pub(super) fn floor_data(cfg: &CkmConfig, silo: &Silo, grid: Grid) -> Vec<f64> {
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
pub(super) fn solve_compact(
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
pub(super) fn solve_auto_compact(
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
pub(super) fn midpoint6(f: [f64; 6]) -> f64 {
    (3.0 * (f[0] + f[5]) - 25.0 * (f[1] + f[4]) + 150.0 * (f[2] + f[3])) / 256.0
}

/// A twice-finer grid's point values (`n_fine = 2 n` cells) at the coarse cell centres, which
/// lie midway between fine ones: sixth-order interpolation, mirrored at the walls (the
/// solution's even extension is smooth there, as the compact scheme assumes). `at(k)` is the
/// index in `fine` of the line's `k`-th value.
pub(super) fn restrict_line(fine: &[f64], n_fine: usize, at: impl Fn(usize) -> usize) -> Vec<f64> {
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
pub(super) fn richardson_estimate_point(
    coarse: &GridField,
    fine: &GridField,
    heights: &[f64],
) -> f64 {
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
