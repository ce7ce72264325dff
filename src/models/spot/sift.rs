//! The candidate tests of the spot model's hot loops: which entries of a run of a cell lie
//! within range of a point, with their indices and squared distances, in order ([`sift`], the
//! shift's and the queries'); and which points of a relaxation pass's sorted grid overlap a
//! particle ([`overlaps`]).
//!
//! An AVX2 version of each is chosen at run time (x86-64 with AVX2: four entries at a time,
//! for [`sift`] transposed in registers from the cells' array of structures; the hits
//! compressed by a lookup table), a scalar one everywhere else. Both compute every distance
//! with the same operations in the same order, `((x - px)^2 + (y - py)^2) + (z - pz)^2` with
//! no fused multiply-add, so they agree bit for bit (`simd_and_scalar_sifts_agree_bit_for_bit`,
//! `the_overlap_test_finds_exactly_the_points_within_one_diameter_in_order`). The cells stay an
//! array of structures: the relaxation and the shift read whole entries, and the
//! structure-of-arrays cells tried on the `spot-speed` branch made the relaxation slower
//! (BENCHMARKS.md). The relaxation's own grid is a structure of arrays.

use super::cells::Entry;

/// Entries sifted at a time (at most 256: indices are bytes).
pub const BLOCK: usize = 64;

// The AVX2 path reads an entry as four f64 words, its position first.
const _: () =
    assert!(std::mem::size_of::<Entry>() == 32 && std::mem::offset_of!(Entry, position) == 0);

/// What a sift found: the first `count` indices (into the sifted run) and squared
/// distances (d^2) are the hits, in order; the rest is junk.
pub struct Sifted {
    /// Indices of the hits within the run.
    pub index: [u8; BLOCK],
    /// Squared distances (d^2) of the hits.
    pub dist2: [f64; BLOCK],
}

impl Default for Sifted {
    fn default() -> Self {
        Self {
            index: [0; BLOCK],
            dist2: [0.0; BLOCK],
        }
    }
}

/// Squared distance (d^2) between two points: the one formula every path uses.
#[inline(always)]
pub fn distance2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

/// Which CPU path [`sift`] takes, fixed once per query. Only [`Path::detect`] can choose
/// AVX2 (the field is private), so safe code cannot send a CPU without it down that path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Path {
    avx2: bool,
}

impl Path {
    /// The fastest path this CPU has.
    #[inline]
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Path { avx2: true };
        }
        Path::scalar()
    }

    /// One entry at a time, on any CPU.
    pub fn scalar() -> Self {
        Path { avx2: false }
    }
}

/// Writes to `out` the entries of `run` (at most [`BLOCK`]) within squared distance `range2`
/// (d^2) of `p` (d) and returns how many there are.
#[inline(always)]
pub fn sift(path: Path, run: &[Entry], p: [f64; 3], range2: f64, out: &mut Sifted) -> usize {
    debug_assert!(run.len() <= BLOCK);
    #[cfg(target_arch = "x86_64")]
    if path.avx2 {
        // SAFETY: only `Path::detect` sets `avx2`, where the CPU has AVX2.
        return unsafe { avx2::sift(run, p, range2, out) };
    }
    let _ = path;
    sift_scalar(run, 0, 0, p, range2, out)
}

/// The scalar sift of `run[from..]`, writing after the first `count` hits; returns the new
/// count. Branch-free: about a quarter to a half of the candidates are hits, so a branch on
/// it would often be mispredicted.
#[inline(always)]
fn sift_scalar(
    run: &[Entry],
    from: usize,
    mut count: usize,
    p: [f64; 3],
    range2: f64,
    out: &mut Sifted,
) -> usize {
    for (i, e) in run.iter().enumerate().skip(from) {
        let r2 = distance2(e.position, p);
        out.index[count] = i as u8;
        out.dist2[count] = r2;
        count += (r2 <= range2) as usize;
    }
    count
}

/// Runs of a relaxation grid a point's partners lie in: 3 rows in each of 3 layers.
pub const RUNS: usize = 9;

/// Slack past the end of a run for [`overlaps`]' AVX2 path, which reads up to 4 points there
/// (never used) and writes up to 4 indices past its hits: the coordinate arrays must extend
/// this far beyond every run, and the hit buffer this far beyond its hits.
pub const PAD: usize = 8;

/// The overlap test of a relaxation pass: writes to `hits` the indices of the points in
/// `runs` of the coordinate arrays `xyz` (d) at squared distance `0 < r2 < 1` (d^2) from `p`
/// (d), run by run and in order, and returns how many there are. `xyz`'s arrays must reach
/// [`PAD`] past every run's end and `hits` must hold [`PAD`] more than all the runs' points;
/// the AVX2 path reads and writes there, and what it leaves past the returned count is junk.
#[inline(always)]
pub fn overlaps(
    path: Path,
    xyz: [&[f64]; 3],
    runs: &[std::ops::Range<usize>; RUNS],
    p: [f64; 3],
    hits: &mut [u32],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if path.avx2 {
        // SAFETY: only `Path::detect` sets `avx2`, where the CPU has AVX2.
        return unsafe { avx2::overlaps(xyz, runs, p, hits) };
    }
    let _ = path;
    let mut count = 0;
    for run in runs {
        count = overlaps_scalar(xyz, run.clone(), p, hits, count);
    }
    count
}

/// The scalar [`overlaps`] of one run, writing after the first `count` hits; returns the new
/// count. Branch-free, as about a quarter of a relaxed packing's candidates are contacts
/// overlapping by a hair (each pass leaves a fifth of an overlap), too many and too random
/// for a branch on the overlap to be predicted.
#[inline(always)]
fn overlaps_scalar(
    [xs, ys, zs]: [&[f64]; 3],
    run: std::ops::Range<usize>,
    p: [f64; 3],
    hits: &mut [u32],
    mut count: usize,
) -> usize {
    for k in run {
        let dx = p[0] - xs[k];
        let dy = p[1] - ys[k];
        let dz = p[2] - zs[k];
        let r2 = dx * dx + dy * dy + dz * dz;
        hits[count] = k as u32;
        // r2 == 0 is the point itself (or an exact duplicate: no line of centres).
        count += (r2 < 1.0 && r2 > 0.0) as usize;
    }
    count
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{BLOCK, Entry, PAD, RUNS, Sifted, sift_scalar};
    use std::arch::x86_64::*;

    /// For each 4-bit mask of hits: the 32-bit lanes that move the hits' f64 distances to the
    /// front, in order.
    const COMPRESS: [[i32; 8]; 16] = {
        let mut table = [[0i32; 8]; 16];
        let mut mask = 0;
        while mask < 16 {
            let (mut lane, mut k) = (0i32, 0);
            while lane < 4 {
                if mask & (1 << lane) != 0 {
                    table[mask][2 * k] = 2 * lane;
                    table[mask][2 * k + 1] = 2 * lane + 1;
                    k += 1;
                }
                lane += 1;
            }
            mask += 1;
        }
        table
    };

    /// For each 4-bit mask of hits: their lane numbers as the bytes of a word, in order.
    const LANES: [u32; 16] = {
        let mut table = [0u32; 16];
        let mut mask = 0;
        while mask < 16 {
            let (mut lane, mut k) = (0, 0);
            while lane < 4 {
                if mask & (1 << lane) != 0 {
                    table[mask] |= (lane as u32) << (8 * k);
                    k += 1;
                }
                lane += 1;
            }
            mask += 1;
        }
        table
    };

    /// For each 4-bit mask of hits: their lane numbers as four u32s, in order.
    const LANES32: [[u32; 4]; 16] = {
        let mut table = [[0u32; 4]; 16];
        let mut mask = 0;
        while mask < 16 {
            let (mut lane, mut k) = (0, 0);
            while lane < 4 {
                if mask & (1 << lane) != 0 {
                    table[mask][k] = lane as u32;
                    k += 1;
                }
                lane += 1;
            }
            mask += 1;
        }
        table
    };

    /// [`super::overlaps`] four points of a run at a time (the lanes past a run's end masked
    /// off): a run of the relaxation's grid (three cells of 1 d) holds about three points, so
    /// the loop over a run mostly runs once. (Two groups of four a run, always, measured
    /// slower: 44 us a relaxation against 39 us.)
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn overlaps(
        [xs, ys, zs]: [&[f64]; 3],
        runs: &[std::ops::Range<usize>; RUNS],
        p: [f64; 3],
        hits: &mut [u32],
    ) -> usize {
        // Over a fixed number of runs these bounds are a few straight-line instructions (over
        // a slice, a vectorised loop with remainders: about a fifth of the test's instructions).
        let (mut points, mut end) = (0, 0);
        for r in runs {
            points += r.len();
            end = end.max(r.end);
        }
        assert!(end + PAD <= xs.len().min(ys.len()).min(zs.len()));
        assert!(points + PAD <= hits.len());
        let (px, py, pz) = (
            _mm256_set1_pd(p[0]),
            _mm256_set1_pd(p[1]),
            _mm256_set1_pd(p[2]),
        );
        let (one, zero) = (_mm256_set1_pd(1.0), _mm256_setzero_pd());
        // The lanes of a group of four that lie inside a run with this many points left.
        const INSIDE: [usize; 5] = [0, 0b1, 0b11, 0b111, 0b1111];
        let mut count = 0;
        let mut test = |at: usize, left: usize| {
            // SAFETY: `at` is a run's start or below its end, so `at + 4 <= end + 4 <= end +
            // PAD`, within every array (asserted).
            let (x, y, z) = unsafe {
                (
                    _mm256_loadu_pd(xs.as_ptr().add(at)),
                    _mm256_loadu_pd(ys.as_ptr().add(at)),
                    _mm256_loadu_pd(zs.as_ptr().add(at)),
                )
            };
            let dx = _mm256_sub_pd(px, x);
            let dy = _mm256_sub_pd(py, y);
            let dz = _mm256_sub_pd(pz, z);
            let r2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            let hit = _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_LT_OQ>(r2, one),
                _mm256_cmp_pd::<_CMP_GT_OQ>(r2, zero),
            );
            let mask = _mm256_movemask_pd(hit) as usize & INSIDE[left.min(4)];
            // SAFETY: the `count` hits so far are distinct points of the runs tested, so the
            // four u32s written at `count` end by `points + PAD` at most, within `hits`.
            unsafe {
                let lanes = _mm_loadu_si128(LANES32[mask].as_ptr().cast());
                let index = _mm_add_epi32(lanes, _mm_set1_epi32(at as i32));
                _mm_storeu_si128(hits.as_mut_ptr().add(count).cast(), index);
            }
            count += mask.count_ones() as usize;
        };
        for run in runs {
            let len = run.len();
            let mut k = 0;
            loop {
                test(run.start + k, len.saturating_sub(k));
                k += 4;
                if k >= len {
                    break;
                }
            }
        }
        count
    }

    /// [`super::sift`] four entries at a time.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn sift(run: &[Entry], p: [f64; 3], range2: f64, out: &mut Sifted) -> usize {
        assert!(run.len() <= BLOCK);
        let (px, py, pz) = (
            _mm256_set1_pd(p[0]),
            _mm256_set1_pd(p[1]),
            _mm256_set1_pd(p[2]),
        );
        let limit = _mm256_set1_pd(range2);
        let words = run.as_ptr().cast::<f64>();
        let quads = run.len() / 4;
        let mut count = 0;
        for q in 0..quads {
            // SAFETY: entries 4q..4q+4 exist (q < run.len() / 4) and each is four f64 words,
            // its position first (the assertion on `Entry`'s layout); the fourth word (id
            // and drift) is read as an f64 and dropped.
            let [e0, e1, e2, e3] =
                [0, 1, 2, 3].map(|j| unsafe { _mm256_loadu_pd(words.add(4 * (4 * q + j))) });
            let lo01 = _mm256_unpacklo_pd(e0, e1); // x0 x1 z0 z1
            let hi01 = _mm256_unpackhi_pd(e0, e1); // y0 y1 . .
            let lo23 = _mm256_unpacklo_pd(e2, e3); // x2 x3 z2 z3
            let hi23 = _mm256_unpackhi_pd(e2, e3); // y2 y3 . .
            let dx = _mm256_sub_pd(_mm256_permute2f128_pd::<0x20>(lo01, lo23), px);
            let dy = _mm256_sub_pd(_mm256_permute2f128_pd::<0x20>(hi01, hi23), py);
            let dz = _mm256_sub_pd(_mm256_permute2f128_pd::<0x31>(lo01, lo23), pz);
            let r2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            let mask = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(r2, limit)) as usize;
            // SAFETY: `count <= 4 q`, so the four distances and four index bytes written at
            // `count` end by 4 q + 4 <= run.len() <= BLOCK; the table rows are 8 i32s.
            unsafe {
                let lanes = _mm256_loadu_si256(COMPRESS[mask].as_ptr().cast());
                let packed = _mm256_permutevar8x32_epi32(_mm256_castpd_si256(r2), lanes);
                _mm256_storeu_si256(out.dist2.as_mut_ptr().add(count).cast(), packed);
                // Lane numbers plus 4 q in every byte (at most 63: no carries between bytes).
                let index = LANES[mask] + (4 * q as u32) * 0x0101_0101;
                out.index
                    .as_mut_ptr()
                    .add(count)
                    .cast::<u32>()
                    .write_unaligned(index);
            }
            count += mask.count_ones() as usize;
        }
        sift_scalar(run, 4 * quads, count, p, range2, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SimRng;
    use rand::{RngExt, SeedableRng};

    fn entries(n: usize, rng: &mut SimRng) -> Vec<Entry> {
        (0..n)
            .map(|i| Entry {
                position: [0, 1, 2].map(|_| rng.random_range(-4.0..4.0)),
                id: i as u32 * 7919,
                drift: rng.random_range(0.0..0.05),
            })
            .collect()
    }

    /// The hits, as (index, distance bits).
    fn hits(path: Path, run: &[Entry], p: [f64; 3], range2: f64) -> Vec<(u8, u64)> {
        let mut out = Sifted::default();
        let count = sift(path, run, p, range2, &mut out);
        (0..count)
            .map(|k| (out.index[k], out.dist2[k].to_bits()))
            .collect()
    }

    #[test]
    fn the_scalar_sift_finds_exactly_the_entries_in_range_in_order() {
        let mut rng = SimRng::seed_from_u64(1);
        for n in [0, 1, 3, 4, 5, 17, 63, 64] {
            let run = entries(n, &mut rng);
            let p = [0.3, -0.2, 0.7];
            let expected: Vec<(u8, u64)> = run
                .iter()
                .enumerate()
                .map(|(i, e)| (i as u8, distance2(e.position, p)))
                .filter(|&(_, r2)| r2 <= 9.0)
                .map(|(i, r2)| (i, r2.to_bits()))
                .collect();
            assert_eq!(hits(Path::scalar(), &run, p, 9.0), expected, "{n} entries");
        }
    }

    #[test]
    fn simd_and_scalar_sifts_agree_bit_for_bit() {
        let simd = Path::detect();
        if simd == Path::scalar() {
            eprintln!("no AVX2 on this CPU: only the scalar path runs here");
            return;
        }
        let mut rng = SimRng::seed_from_u64(2);
        for trial in 0..2000 {
            let n = trial % (BLOCK + 1);
            let mut run = entries(n, &mut rng);
            let p = [0, 1, 2].map(|_| rng.random_range(-2.0..2.0));
            let range2: f64 = rng.random_range(0.5..20.0);
            // Some entries exactly on the boundary.
            if n > 2 {
                run[1].position = [p[0] + range2.sqrt(), p[1], p[2]];
            }
            assert_eq!(
                hits(simd, &run, p, range2),
                hits(Path::scalar(), &run, p, range2),
                "trial {trial}: {n} entries"
            );
        }
    }

    /// Coordinate arrays of `n` points (with the padding) and disjoint ascending runs over
    /// them of 0 to 19 points, for the overlap test.
    fn grid_case(n: usize, rng: &mut SimRng) -> ([Vec<f64>; 3], [std::ops::Range<usize>; RUNS]) {
        let xyz = [0, 1, 2].map(|_| {
            (0..n + PAD)
                .map(|_| rng.random_range(-1.5..1.5))
                .collect::<Vec<f64>>()
        });
        let mut runs = Vec::new();
        let mut at = 0;
        while runs.len() < RUNS {
            let start = (at + rng.random_range(0..4)).min(n);
            let end = (start + rng.random_range(0..20)).min(n);
            runs.push(start..end);
            at = end;
        }
        (xyz, runs.try_into().expect("RUNS runs"))
    }

    #[test]
    fn the_overlap_test_finds_exactly_the_points_within_one_diameter_in_order() {
        let mut rng = SimRng::seed_from_u64(3);
        let paths = [Path::scalar(), Path::detect()];
        for trial in 0..3000 {
            let n = 1 + trial % 90;
            let (mut xyz, runs) = grid_case(n, &mut rng);
            let p = [0, 1, 2].map(|_| rng.random_range(-1.0..1.0));
            // The point itself (r2 = 0, never a partner) and one exactly 1 d away (r2 = 1,
            // not overlapping) among the candidates.
            for (a, v) in xyz.iter_mut().enumerate() {
                v[0] = p[a];
                v[n / 2] = p[a] + if a == 0 { 1.0 } else { 0.0 };
            }
            let expected: Vec<u32> = runs
                .iter()
                .flat_map(|r| r.clone())
                .filter(|&k| {
                    let r2 = distance2([xyz[0][k], xyz[1][k], xyz[2][k]], p);
                    r2 > 0.0 && r2 < 1.0
                })
                .map(|k| k as u32)
                .collect();
            let xyz = [&xyz[0][..], &xyz[1][..], &xyz[2][..]];
            for path in paths {
                let mut hits = vec![0; n + PAD];
                let count = overlaps(path, xyz, &runs, p, &mut hits);
                assert_eq!(&hits[..count], &expected[..], "trial {trial}, {path:?}");
            }
        }
    }
}
