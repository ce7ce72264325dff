//! Statistics shared by the score families: means with Student-t intervals, the jackknife,
//! least-squares lines, and the distances and variances of flux-normalised profiles.

use statrs::distribution::{ContinuousCDF, StudentsT};

/// Mean and 95 % half-width (Student t) of replica values; no interval for one replica.
pub fn mean_ci(values: &[f64]) -> (f64, Option<f64>) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, None);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let t = StudentsT::new(0.0, 1.0, n - 1.0)
        .expect("n > 1")
        .inverse_cdf(0.975);
    (mean, Some(t * (var / n).sqrt()))
}

/// 95 % half-width of the jackknife from the leave-one-out estimates (normal quantile 1.96).
pub fn jackknife_ci(leave_one_out: &[f64]) -> f64 {
    let n = leave_one_out.len() as f64;
    let mean = leave_one_out.iter().sum::<f64>() / n;
    1.96 * ((n - 1.0) / n
        * leave_one_out
            .iter()
            .map(|v| (v - mean).powi(2))
            .sum::<f64>())
    .sqrt()
}

/// Relative L2 distance between two flux-normalised profiles on the same bins.
pub fn profile_distance(a: &[(f64, f64)], b: &[(f64, f64)]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(p, q)| (p.1 - q.1).powi(2)).sum();
    let den: f64 = b.iter().map(|q| q.1 * q.1).sum();
    (num / den).sqrt()
}

/// Variance (d^2) of a flux-normalised profile about its mean.
pub fn profile_variance(bins: &[(f64, f64)]) -> f64 {
    let total: f64 = bins.iter().map(|b| b.1).sum();
    let mean = bins.iter().map(|b| b.0 * b.1).sum::<f64>() / total;
    bins.iter().map(|b| (b.0 - mean).powi(2) * b.1).sum::<f64>() / total
}

/// Least-squares line `y = slope x + intercept`.
pub fn fit_line(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (mx, my) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let slope = if sxx > 0.0 {
        points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx
    } else {
        f64::NAN
    };
    (slope, my - slope * mx)
}

/// b (d) per height and overall from profile variances: `sigma^2 = 2 b z + c` fitted over
/// all heights, then `b(h) = (sigma^2(h) - c) / (2 h)`.
pub fn b_from_variances(points: &[(f64, f64)]) -> (f64, Vec<f64>) {
    if points.len() < 2 {
        return (f64::NAN, vec![f64::NAN; points.len()]);
    }
    let (slope, c) = fit_line(points);
    (
        slope / 2.0,
        points.iter().map(|&(h, v)| (v - c) / (2.0 * h)).collect(),
    )
}
