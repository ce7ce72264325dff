//! Lattices and small helpers shared by the packing measurements' tests.

// Nearest neighbours at 1 + 1e-9 rather than 1: at exactly 1 the computed distances of
// about half the pairs round to just below 1 and give a badness of ~1e-30, not 0.
pub(super) const FCC_SPACING: f64 = 1.0 + 1e-9;

/// FCC sites: `cells` cubic cells of side `sqrt(2) * spacing` (nearest neighbours at
/// `spacing`), 4 sites each, the lowest site at `offset`.
pub(super) fn fcc(cells: [usize; 3], spacing: f64, offset: [f64; 3]) -> Vec<[f64; 3]> {
    let a = 2f64.sqrt() * spacing;
    let basis = [
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.0],
        [0.5, 0.0, 0.5],
        [0.0, 0.5, 0.5],
    ];
    let mut out = Vec::new();
    for k in 0..cells[2] {
        for j in 0..cells[1] {
            for i in 0..cells[0] {
                for b in basis {
                    let cell = [i, j, k];
                    out.push([0, 1, 2].map(|ax| offset[ax] + (cell[ax] as f64 + b[ax]) * a));
                }
            }
        }
    }
    out
}

/// Triangular lattice of spacing 1 in the x-z plane: `rows` rows `sqrt(3)/2` apart of
/// `per_row` discs, odd rows shifted by 1/2, the first disc at `offset` (x, z).
pub(super) fn triangular(rows: usize, per_row: usize, offset: [f64; 2]) -> Vec<[f64; 3]> {
    let row_gap = 3f64.sqrt() / 2.0;
    (0..rows)
        .flat_map(|r| {
            let shift = if r % 2 == 1 { 0.5 } else { 0.0 };
            (0..per_row).map(move |m| {
                [
                    offset[0] + m as f64 + shift,
                    0.0,
                    offset[1] + r as f64 * row_gap,
                ]
            })
        })
        .collect()
}

/// How many pairs each particle is in.
pub(super) fn degrees(n: usize, pairs: &[(u32, u32)]) -> Vec<usize> {
    let mut degree = vec![0; n];
    for &(i, j) in pairs {
        degree[i as usize] += 1;
        degree[j as usize] += 1;
    }
    degree
}

/// Relative difference `|a - b| / |b|`.
pub(super) fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}
