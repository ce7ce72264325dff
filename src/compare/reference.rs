//! Reference data: measured or DEM profiles and diffusion curves, read from a directory of
//! CSV files and scored like a model.

use crate::error::{Error, InvalidField, Result};
use std::path::Path;

/// Measured or DEM data to score the models against, read from a directory:
/// `profiles.csv` with columns `height,x,v` (d, d, any velocity unit: each height's profile is
/// normalised by its flux) and `diffusion.csv` with columns `drop,variance` (d, d^2: lateral
/// variance of tracer displacement against distance dropped). Either file may be absent.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReferenceData {
    /// Per height (d): `(x, v)` points, sorted by x.
    pub profiles: Vec<(f64, Vec<(f64, f64)>)>,
    /// `(drop, variance)` points.
    pub diffusion: Vec<(f64, f64)>,
}

fn read_columns(path: &Path, header: &[&str]) -> Result<Option<Vec<Vec<f64>>>> {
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
    if found != header {
        return Err(Error::Invalid(InvalidField::new(
            field(),
            format!(
                "header must be {} (got {})",
                header.join(","),
                found.join(",")
            ),
        )));
    }
    let mut rows = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.map_err(|e| Error::io(path, e.into()))?;
        let values: std::result::Result<Vec<f64>, _> =
            record.iter().map(|v| v.trim().parse::<f64>()).collect();
        match values {
            Ok(v) if v.len() == header.len() && v.iter().all(|x| x.is_finite()) => rows.push(v),
            _ => {
                return Err(Error::Invalid(InvalidField::new(
                    field(),
                    format!(
                        "line {}: expected {} finite numbers",
                        line + 2,
                        header.len()
                    ),
                )));
            }
        }
    }
    Ok(Some(rows))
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
        for row in
            read_columns(&dir.join("profiles.csv"), &["height", "x", "v"])?.unwrap_or_default()
        {
            match data
                .profiles
                .iter_mut()
                .find(|(h, _)| (*h - row[0]).abs() < 1e-9)
            {
                Some((_, points)) => points.push((row[1], row[2])),
                None => data.profiles.push((row[0], vec![(row[1], row[2])])),
            }
        }
        for (_, points) in &mut data.profiles {
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        data.diffusion = read_columns(&dir.join("diffusion.csv"), &["drop", "variance"])?
            .unwrap_or_default()
            .into_iter()
            .map(|r| (r[0], r[1]))
            .collect();
        Ok(data)
    }

    /// The profile at `height` on the bins of `like` (linear interpolation, zero outside the
    /// data), normalised to unit flux; `None` without data at that height.
    pub fn profile_on(&self, height: f64, like: &[(f64, f64)]) -> Option<Vec<(f64, f64)>> {
        let (_, points) = self
            .profiles
            .iter()
            .find(|(h, _)| (h - height).abs() < 1e-6)?;
        let at = |x: f64| -> f64 {
            let k = points.partition_point(|p| p.0 < x);
            if k == 0 || k == points.len() {
                return if k < points.len() && points[k].0 == x {
                    points[k].1
                } else {
                    0.0
                };
            }
            let (a, b) = (points[k - 1], points[k]);
            a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
        };
        let bins: Vec<(f64, f64)> = like.iter().map(|&(x, _)| (x, at(x))).collect();
        let width = if like.len() > 1 {
            like[1].0 - like[0].0
        } else {
            1.0
        };
        let flux: f64 = bins.iter().map(|b| b.1).sum::<f64>() * width;
        (flux > 0.0).then(|| bins.iter().map(|&(x, v)| (x, v / flux)).collect())
    }
}
