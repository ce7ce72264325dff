//! The objective's residuals bin by bin: for each per-height distance term, the residual of
//! every profile bin (scaled so that, for a deterministic model against a reference of one
//! replica, their squares sum to the term), so a deterministic fit's interval can take the
//! misfit's own spread and its correlation between neighbouring bins (the sandwich of
//! [`super::sandwich`]) instead of taking the summed misfit as independent noise. Each bin
//! also carries what the reference's normalisation by its own flux does to it: a bin's
//! error moves that flux, so every bin of the profile with it (`Bin::sigma`, `Bin::flux`).

use super::problem::Problem;
use crate::compare::scores::Outcomes;
use crate::compare::stats::bin_means;

/// One bin's residual `r = (m - d) / sigma` and its share of the reference's flux.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bin {
    /// The residual (dimensionless).
    pub r: f64,
    /// Its divisor `sigma` (the reference's unit, 1/d).
    pub sigma: f64,
    /// `d dx / sigma`: the residual's change per unit relative change of the reference's
    /// flux (dimensionless).
    pub flux: f64,
}

/// The bins' relative residuals `(m_i - r_i) / sqrt(sum (r^2 - var r))` of the replica means
/// of `model` from those of `reference`: their squares sum to the squared relative L2
/// distance (the debiased one when neither set has replica noise).
fn relative(model: &[&[(f64, f64)]], reference: &[&[(f64, f64)]]) -> Vec<Bin> {
    let (m, r) = (bin_means(model), bin_means(reference));
    let den: f64 = r.iter().map(|q| q.0 * q.0 - q.1).sum();
    if den.is_nan() || den <= 0.0 {
        return Vec::new();
    }
    let dx = width(reference[0]);
    m.iter()
        .zip(&r)
        .map(|(p, q)| Bin {
            r: (p.0 - q.0) / den.sqrt(),
            sigma: den.sqrt(),
            flux: q.0 * dx / den.sqrt(),
        })
        .collect()
}

/// The bin width (d) of a profile's bins.
fn width(bins: &[(f64, f64)]) -> f64 {
    if bins.len() > 1 {
        bins[1].0 - bins[0].0
    } else {
        1.0
    }
}

/// The bins' residuals of `data_chi2`: `(m_i - d_i) / sqrt(se_i^2 + se_m^2) / sqrt(n - 1)`
/// over the n bins where the data give a positive error (their squares sum to the reduced
/// chi-squared, as `mean_flow`'s `chi_squared` makes it).
fn weighted(model: &[&[(f64, f64)]], data: &[(f64, f64)], se: &[f64]) -> Vec<Bin> {
    let m = bin_means(model);
    let dx = width(data);
    let kept: Vec<(f64, f64, f64)> = m
        .iter()
        .zip(data)
        .zip(se)
        .filter(|(_, e)| e.is_finite() && **e > 0.0)
        .map(|((p, d), e)| (p.0 - d.1, (e * e + p.1).sqrt(), d.1))
        .collect();
    let dof = kept.len().saturating_sub(1);
    if dof == 0 {
        return Vec::new();
    }
    let root = (dof as f64).sqrt();
    kept.iter()
        .map(|&(diff, s, d)| Bin {
            r: diff / (s * root),
            sigma: s * root,
            flux: d * dx / (s * root),
        })
        .collect()
}

impl Problem<'_> {
    /// Per per-height score (`mean_flow_l2`, `data_l2`, `data_chi2`) and profile height (d),
    /// the bins' residuals of the fitted model against the reference (model or data).
    pub(super) fn bin_residuals(&self, o: &Outcomes) -> Vec<(&'static str, f64, Vec<Bin>)> {
        let mut out = Vec::new();
        let fitted = o.of(self.fitted);
        for (k, &h) in o.heights.iter().enumerate() {
            let replicas: Vec<&[(f64, f64)]> =
                fitted.iter().map(|j| j.profiles[k].1.as_slice()).collect();
            if replicas.is_empty() {
                continue;
            }
            if let Some(r) = self.reference {
                let reference: Vec<&[(f64, f64)]> =
                    o.of(r).iter().map(|j| j.profiles[k].1.as_slice()).collect();
                if !reference.is_empty() {
                    out.push(("mean_flow_l2", h, relative(&replicas, &reference)));
                }
            }
            if let Some(bins) = self
                .data
                .as_ref()
                .and_then(|d| d.profile_on(h, &o.mean_profile(self.fitted, k)))
            {
                out.push(("data_l2", h, relative(&replicas, &[bins.bins.as_slice()])));
                if let Some(se) = &bins.se {
                    out.push(("data_chi2", h, weighted(&replicas, &bins.bins, se)));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bins_residuals_square_to_the_scores() {
        let model = [(0.0, 1.0), (1.0, 3.0), (2.0, 2.0)];
        let data = [(0.0, 2.0), (1.0, 2.0), (2.0, 2.0)];
        let r = relative(&[&model], &[&data]);
        let l2: f64 = r.iter().map(|v| v.r * v.r).sum();
        assert!((l2 - 2.0 / 12.0).abs() < 1e-12, "{l2}");
        let w = weighted(&[&model], &data, &[0.5, 1.0, 0.5]);
        let chi2: f64 = w.iter().map(|v| v.r * v.r).sum();
        assert!((chi2 - (4.0 + 1.0) / 2.0).abs() < 1e-12, "{chi2}");
    }
}
