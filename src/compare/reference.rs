//! Reference data: measured or DEM profiles and diffusion curves, read from a directory of
//! CSV files and scored like a model, with their standard errors where the data give them.

use crate::error::{Error, InvalidField, Result};
use std::path::Path;

/// One measured profile: the points `(x, v)` at a height, sorted by x, and the standard error
/// of each `v` when the data give one.
#[derive(Debug, Clone, PartialEq)]
pub struct DataProfile {
    /// Height (d).
    pub height: f64,
    /// `(x [d], v [any velocity unit])` points, sorted by x.
    pub points: Vec<(f64, f64)>,
    /// Standard error of each point's `v` (same unit), when given.
    pub se: Option<Vec<f64>>,
}

/// Measured or DEM data to score the models against, read from a directory:
/// `profiles.csv` with columns `height,x,v` or `height,x,v,v_se` (d, d, any velocity unit:
/// each height's profile is normalised by its flux; `v_se` the standard error of `v`), and
/// `diffusion.csv` with columns `drop,variance` or `drop,variance,variance_se` (d, d^2: lateral
/// variance of tracer displacement against distance dropped). Either file may be absent.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReferenceData {
    /// The profiles, by increasing height.
    pub profiles: Vec<DataProfile>,
    /// `(drop, variance)` points.
    pub diffusion: Vec<(f64, f64)>,
    /// Standard error of each diffusion point's variance (d^2), when given.
    pub diffusion_se: Option<Vec<f64>>,
}

/// Heights (d) closer than this are the same height: data rows grouped into one profile, and a
/// probe height matched by the data.
const SAME_HEIGHT: f64 = 1e-6;

/// How the data were matched to a probe height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeightMatch {
    /// The data have this height (within [`SAME_HEIGHT`]).
    Exact,
    /// Interpolated linearly in height between the data's profiles at these heights (d).
    Interpolated(f64, f64),
}

impl HeightMatch {
    /// In words, for score notes.
    pub fn describe(&self) -> String {
        match self {
            HeightMatch::Exact => "at a height of the data".into(),
            HeightMatch::Interpolated(a, b) => {
                format!("interpolated between the data's heights {a} and {b} d")
            }
        }
    }
}

/// A data profile on a model's bins, normalised to unit flux.
#[derive(Debug, Clone, PartialEq)]
pub struct OnBins {
    /// `(x [d], v / Q [1/d])` on the bins asked for (zero outside the data's x range).
    pub bins: Vec<(f64, f64)>,
    /// The standard error of each bin's `v / Q` (NaN outside the data's x range), when the
    /// data give errors. The flux is treated as exact: its relative error, an average over
    /// every point, is far below a single point's.
    pub se: Option<Vec<f64>>,
    /// How the height was matched.
    pub matched: HeightMatch,
}

/// A profile on bins: `(x, v / Q)` per bin and, when the data give errors, each bin's error.
type Binned = (Vec<(f64, f64)>, Option<Vec<f64>>);

/// The columns of a data file: required ones, then one optional error column.
struct Header<'a> {
    required: &'a [&'a str],
    error: &'a str,
}

/// The rows of a data file, each with its line number, and whether the error column is there.
type Rows = (Vec<(usize, Vec<f64>)>, bool);

/// Rows of `path` (None when the file is absent), each holding the required columns and, when
/// the header has it, the error column (which must be finite and >= 0), with its line number.
fn read_columns(path: &Path, header: Header) -> Result<Option<Rows>> {
    if !path.exists() {
        return Ok(None);
    }
    let field = || format!("compare.reference_data ({})", path.display());
    let mut reader = csv::Reader::from_path(path).map_err(|e| Error::io(path, e.into()))?;
    let found: Vec<String> = reader
        .headers()
        .map_err(|e| Error::io(path, e.into()))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    let with_error: Vec<&str> = header
        .required
        .iter()
        .copied()
        .chain([header.error])
        .collect();
    let errors = if found == with_error {
        true
    } else if found == header.required {
        false
    } else {
        return Err(Error::Invalid(InvalidField::new(
            field(),
            format!(
                "header must be {} or {} (got {})",
                header.required.join(","),
                with_error.join(","),
                found.join(",")
            ),
        )));
    };
    let columns = found.len();
    let mut rows = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.map_err(|e| Error::io(path, e.into()))?;
        let values: std::result::Result<Vec<f64>, _> =
            record.iter().map(|v| v.trim().parse::<f64>()).collect();
        match values {
            Ok(v)
                if v.len() == columns
                    && v.iter().all(|x| x.is_finite())
                    && (!errors || v[columns - 1] >= 0.0) =>
            {
                rows.push((line + 2, v))
            }
            _ => {
                return Err(Error::Invalid(InvalidField::new(
                    field(),
                    format!(
                        "line {}: expected {columns} finite numbers{}",
                        line + 2,
                        if errors {
                            format!(", {} >= 0", header.error)
                        } else {
                            String::new()
                        }
                    ),
                )));
            }
        }
    }
    Ok(Some((rows, errors)))
}

/// The value of the piecewise-linear `points` at `x` (zero outside them) and, with `se`, its
/// standard error (independent point errors; NaN outside).
fn interpolate(points: &[(f64, f64)], se: Option<&[f64]>, x: f64) -> (f64, f64) {
    let k = points.partition_point(|p| p.0 < x);
    if k < points.len() && points[k].0 == x {
        return (points[k].1, se.map_or(f64::NAN, |s| s[k]));
    }
    if k == 0 || k == points.len() {
        return (0.0, f64::NAN);
    }
    let (a, b) = (points[k - 1], points[k]);
    let t = (x - a.0) / (b.0 - a.0);
    let error = se.map_or(f64::NAN, |s| {
        ((1.0 - t).powi(2) * s[k - 1].powi(2) + t.powi(2) * s[k].powi(2)).sqrt()
    });
    (a.1 + (b.1 - a.1) * t, error)
}

impl DataProfile {
    /// This profile on the bins of `like`, normalised to unit flux, with its errors; `None`
    /// when it carries no flux there.
    fn on_bins(&self, like: &[(f64, f64)]) -> Option<Binned> {
        let values: Vec<(f64, f64)> = like
            .iter()
            .map(|&(x, _)| interpolate(&self.points, self.se.as_deref(), x))
            .collect();
        let width = if like.len() > 1 {
            like[1].0 - like[0].0
        } else {
            1.0
        };
        let flux: f64 = values.iter().map(|v| v.0).sum::<f64>() * width;
        (flux > 0.0).then(|| {
            let bins = like
                .iter()
                .zip(&values)
                .map(|(&(x, _), v)| (x, v.0 / flux))
                .collect();
            let se = self
                .se
                .as_ref()
                .map(|_| values.iter().map(|v| v.1 / flux).collect());
            (bins, se)
        })
    }
}

impl ReferenceData {
    /// Reads the data directory `dir`.
    pub fn load(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(Error::Invalid(InvalidField::new(
                "compare.reference_data",
                format!("{} is not a directory", dir.display()),
            )));
        }
        let mut data = ReferenceData::default();
        let profiles = Header {
            required: &["height", "x", "v"],
            error: "v_se",
        };
        let path = dir.join("profiles.csv");
        let refuse = |problem: String| {
            Error::Invalid(InvalidField::new(
                format!("compare.reference_data ({})", path.display()),
                problem,
            ))
        };
        // (profile, x, line) of every row, to name a repeated point's lines.
        let mut lines: Vec<(usize, f64, usize)> = Vec::new();
        if let Some((rows, errors)) = read_columns(&path, profiles)? {
            for (line, row) in rows {
                let at = data
                    .profiles
                    .iter()
                    .position(|p| (p.height - row[0]).abs() < SAME_HEIGHT);
                let k = at.unwrap_or_else(|| {
                    data.profiles.push(DataProfile {
                        height: row[0],
                        points: Vec::new(),
                        se: errors.then(Vec::new),
                    });
                    data.profiles.len() - 1
                });
                let p = &mut data.profiles[k];
                lines.push((k, row[1], line));
                p.points.push((row[1], row[2]));
                if let Some(se) = &mut p.se {
                    se.push(row[3]);
                }
            }
        }
        for p in &mut data.profiles {
            let mut order: Vec<usize> = (0..p.points.len()).collect();
            order.sort_by(|&a, &b| p.points[a].0.total_cmp(&p.points[b].0));
            p.points = order.iter().map(|&k| p.points[k]).collect();
            if let Some(se) = &mut p.se {
                *se = order.iter().map(|&k| se[k]).collect();
            }
        }
        // A repeated point (x again at the same height, within 1e-6 d) would keep one of its
        // values silently: refused, naming both lines. Sorted, repeats are neighbours.
        lines.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        for w in lines.windows(2) {
            if w[0].0 == w[1].0 && w[0].1 == w[1].1 {
                let (first, again) = (w[0].2.min(w[1].2), w[0].2.max(w[1].2));
                return Err(refuse(format!(
                    "line {again}: height {} d, x {} d again (first on line {first}): each point once",
                    data.profiles[w[0].0].height, w[0].1
                )));
            }
        }
        data.profiles.sort_by(|a, b| a.height.total_cmp(&b.height));
        // A profile that cannot be normalised by its flux would be passed over without a
        // word (no data_l2 at its height): refused, saying why.
        for p in &data.profiles {
            let h = p.height;
            if p.points.len() < 2 {
                return Err(refuse(format!(
                    "its profile at height {h} d has one point: a profile needs v at two x positions at least"
                )));
            }
            if p.points.iter().all(|q| q.1 == 0.0) {
                return Err(refuse(format!(
                    "its profile at height {h} d has v = 0 at every point: no flux to normalise by"
                )));
            }
            let flux: f64 = p
                .points
                .windows(2)
                .map(|w| (w[1].0 - w[0].0) * (w[0].1 + w[1].1) / 2.0)
                .sum();
            if flux <= 0.0 {
                return Err(refuse(format!(
                    "its profile at height {h} d carries no downward flux (v integrates to {flux:.6}): v is the downward speed, positive; a DEM's v_z (negative downward) must be given as -v_z"
                )));
            }
        }
        let path = dir.join("diffusion.csv");
        let diffusion = Header {
            required: &["drop", "variance"],
            error: "variance_se",
        };
        if let Some((rows, errors)) = read_columns(&path, diffusion)? {
            let mut order: Vec<usize> = (0..rows.len()).collect();
            order.sort_by(|&a, &b| rows[a].1[0].total_cmp(&rows[b].1[0]));
            for pair in order.windows(2) {
                let ((la, a), (lb, b)) = (&rows[pair[0]], &rows[pair[1]]);
                if a[0] == b[0] {
                    return Err(Error::Invalid(InvalidField::new(
                        format!("compare.reference_data ({})", path.display()),
                        format!(
                            "line {}: drop {} d again (first on line {}): each drop once",
                            la.max(lb),
                            a[0],
                            la.min(lb)
                        ),
                    )));
                }
            }
            data.diffusion = rows.iter().map(|r| (r.1[0], r.1[1])).collect();
            data.diffusion_se = errors.then(|| rows.iter().map(|r| r.1[2]).collect());
        }
        Ok(data)
    }

    /// How the data reach `height` (d): a profile there, or the two around it; `None` outside
    /// the data's heights (the data are never extrapolated).
    pub fn match_height(&self, height: f64) -> Option<(usize, usize, HeightMatch)> {
        let p = &self.profiles;
        if let Some(k) = p
            .iter()
            .position(|d| (d.height - height).abs() < SAME_HEIGHT)
        {
            return Some((k, k, HeightMatch::Exact));
        }
        let k = p.partition_point(|d| d.height < height);
        (k > 0 && k < p.len()).then(|| {
            (
                k - 1,
                k,
                HeightMatch::Interpolated(p[k - 1].height, p[k].height),
            )
        })
    }

    /// The profile at `height` (d) on the bins of `like`, normalised to unit flux: the data's
    /// profile at that height, or the interpolation in height between the two around it (each
    /// first put on the bins and normalised); `None` outside the data's heights or without
    /// flux.
    pub fn profile_on(&self, height: f64, like: &[(f64, f64)]) -> Option<OnBins> {
        let (lo, hi, matched) = self.match_height(height)?;
        let (a, a_se) = self.profiles[lo].on_bins(like)?;
        if lo == hi {
            return Some(OnBins {
                bins: a,
                se: a_se,
                matched,
            });
        }
        let (b, b_se) = self.profiles[hi].on_bins(like)?;
        let t = (height - self.profiles[lo].height)
            / (self.profiles[hi].height - self.profiles[lo].height);
        let bins = a
            .iter()
            .zip(&b)
            .map(|(p, q)| (p.0, (1.0 - t) * p.1 + t * q.1))
            .collect();
        let se = a_se.zip(b_se).map(|(sa, sb)| {
            sa.iter()
                .zip(&sb)
                .map(|(x, y)| ((1.0 - t).powi(2) * x * x + t.powi(2) * y * y).sqrt())
                .collect()
        });
        Some(OnBins { bins, se, matched })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(heights: &[f64], se: bool) -> ReferenceData {
        ReferenceData {
            profiles: heights
                .iter()
                .map(|&h| DataProfile {
                    height: h,
                    // A triangle whose peak grows with height: v = h (1 - |x - 2| / 2).
                    points: (0..=4)
                        .map(|i| (i as f64, h * (1.0 - (i as f64 - 2.0).abs() / 2.0)))
                        .collect(),
                    se: se.then(|| vec![0.1 * h; 5]),
                })
                .collect(),
            ..ReferenceData::default()
        }
    }

    #[test]
    fn a_repeated_drop_or_point_is_refused_naming_both_lines() {
        let dir = std::env::temp_dir().join(format!("siloflow-ref-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("diffusion.csv"),
            "drop,variance\n1,0.1\n2,0.2\n1,0.3\n",
        )
        .unwrap();
        let e = ReferenceData::load(&dir).unwrap_err().to_string();
        assert!(
            e.ends_with("diffusion.csv): line 4: drop 1 d again (first on line 2): each drop once"),
            "{e}"
        );
        std::fs::write(dir.join("diffusion.csv"), "drop,variance\n1,0.1\n2,0.2\n").unwrap();
        // The same point at heights within 1e-6 d of each other is the same point.
        std::fs::write(
            dir.join("profiles.csv"),
            "height,x,v\n10,0.5,1\n10.0000001,0.5,2\n10,1.5,1\n",
        )
        .unwrap();
        let e = ReferenceData::load(&dir).unwrap_err().to_string();
        assert!(
            e.contains("line 3: height 10 d, x 0.5 d again (first on line 2)"),
            "{e}"
        );
        std::fs::write(dir.join("profiles.csv"), "height,x,v\n10,0.5,1\n10,1.5,1\n").unwrap();
        assert_eq!(ReferenceData::load(&dir).unwrap().diffusion.len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn heights_are_matched_interpolated_or_refused() {
        let d = data(&[2.0, 6.0], true);
        let like: Vec<(f64, f64)> = (0..=4).map(|i| (i as f64, 0.0)).collect();
        let exact = d.profile_on(2.0, &like).unwrap();
        assert_eq!(exact.matched, HeightMatch::Exact);
        // Flux of the triangle on unit bins is 2 h: peak 1/2, errors 0.1 h / 2 h = 0.05.
        assert_eq!(exact.bins[2], (2.0, 0.5));
        assert!((exact.se.as_ref().unwrap()[2] - 0.05).abs() < 1e-15);
        let between = d.profile_on(3.0, &like).unwrap();
        assert_eq!(between.matched, HeightMatch::Interpolated(2.0, 6.0));
        // Both normalised profiles are the same shape, so the interpolation is too; the error
        // of (3/4) a + (1/4) b with independent errors 0.05 each.
        assert!((between.bins[2].1 - 0.5).abs() < 1e-15);
        let se = (0.75f64.powi(2) + 0.25f64.powi(2)).sqrt() * 0.05;
        assert!((between.se.unwrap()[2] - se).abs() < 1e-15);
        assert!(d.profile_on(1.0, &like).is_none());
        assert!(d.profile_on(7.0, &like).is_none());
        assert!(
            data(&[2.0], false)
                .profile_on(2.0, &like)
                .unwrap()
                .se
                .is_none()
        );
    }
}
