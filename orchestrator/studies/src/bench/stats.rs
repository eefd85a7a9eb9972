//! Summary statistics of step counts and the log-log least-squares fit.

use serde::Serialize;

/// Statistics of the steps of one row's trials.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepStats {
    /// Number of trials.
    pub trials: usize,
    /// Mean steps.
    pub mean: f64,
    /// Sample standard deviation (0 for one trial).
    pub std: f64,
    /// Standard error of the mean, `std / sqrt(trials)`.
    pub se: f64,
    /// Median (mean of the two middle values for an even count).
    pub median: f64,
    /// 95th percentile, nearest rank: the `ceil(0.95 · K)`-th smallest value.
    pub p95: f64,
    /// Largest value.
    pub max: f64,
}

impl StepStats {
    /// The statistics of `steps` (`None` when empty).
    pub fn of(steps: &[u64]) -> Option<Self> {
        if steps.is_empty() {
            return None;
        }
        let mut v: Vec<f64> = steps.iter().map(|&s| s as f64).collect();
        v.sort_by(f64::total_cmp);
        let k = v.len();
        let mean = v.iter().sum::<f64>() / k as f64;
        let std = if k > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (k - 1) as f64).sqrt()
        } else {
            0.0
        };
        let median = if k % 2 == 1 {
            v[k / 2]
        } else {
            (v[k / 2 - 1] + v[k / 2]) / 2.0
        };
        let rank = ((0.95 * k as f64).ceil() as usize).clamp(1, k);
        Some(Self {
            trials: k,
            mean,
            std,
            se: std / (k as f64).sqrt(),
            median,
            p95: v[rank - 1],
            max: v[k - 1],
        })
    }
}

/// A least-squares line `ln y = intercept + slope · ln x`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LogLogFit {
    /// The fitted growth exponent.
    pub slope: f64,
    /// The intercept (`y ≈ e^intercept · x^slope`).
    pub intercept: f64,
    /// Points used.
    pub points: usize,
    /// Smallest `x` used.
    pub x_min: f64,
    /// Largest `x` used.
    pub x_max: f64,
}

/// Fits `ln y` against `ln x` over the points with `x > 0`, `y > 0` (finite); `None` with fewer
/// than two distinct `x`.
pub fn loglog_fit(points: &[(f64, f64)]) -> Option<LogLogFit> {
    let p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let mx = p.iter().map(|q| q.0).sum::<f64>() / n;
    let my = p.iter().map(|q| q.1).sum::<f64>() / n;
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let slope = sxy / sxx;
    let xs = points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .map(|q| q.0);
    Some(LogLogFit {
        slope,
        intercept: my - slope * mx,
        points: p.len(),
        x_min: xs.clone().fold(f64::INFINITY, f64::min),
        x_max: xs.fold(f64::NEG_INFINITY, f64::max),
    })
}

/// `N³ ln N`, the shape of Etesami and Başar's bound.
pub fn n3_log_n(n: f64) -> f64 {
    n.powi(3) * n.ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn statistics_of_a_known_sample_are_exact() -> Result<(), String> {
        let s = StepStats::of(&[4, 1, 3, 2, 10]).ok_or("empty")?;
        assert_eq!(s.mean, 4.0);
        assert_eq!(s.median, 3.0);
        assert_eq!(s.max, 10.0);
        assert_eq!(s.p95, 10.0);
        assert!((s.std - 12.5f64.sqrt()).abs() < 1e-12);
        let e = StepStats::of(&[1, 2, 3, 4]).ok_or("empty")?;
        assert_eq!(e.median, 2.5);
        assert!(StepStats::of(&[]).is_none());
        Ok(())
    }

    #[test]
    fn the_95th_percentile_is_the_nearest_rank() -> Result<(), String> {
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(StepStats::of(&v).ok_or("empty")?.p95, 95.0);
        let v: Vec<u64> = (1..=10).collect();
        assert_eq!(StepStats::of(&v).ok_or("empty")?.p95, 10.0);
        Ok(())
    }

    proptest! {
        #[test]
        fn a_power_law_is_fitted_with_its_exponent(c in 0.01f64..100.0, k in -2.0f64..5.0) {
            let pts: Vec<(f64, f64)> = [2.0, 4.0, 8.0, 16.0, 1024.0]
                .iter()
                .map(|&x: &f64| (x, c * x.powf(k)))
                .collect();
            let f = loglog_fit(&pts).ok_or_else(|| TestCaseError::fail("no fit"))?;
            prop_assert!((f.slope - k).abs() < 1e-9);
            prop_assert!((f.intercept - c.ln()).abs() < 1e-8);
        }

        #[test]
        fn the_median_and_p95_lie_between_the_extremes(v in proptest::collection::vec(0u64..1_000_000, 1..200)) {
            let s = StepStats::of(&v).ok_or_else(|| TestCaseError::fail("empty"))?;
            let lo = *v.iter().min().unwrap_or(&0) as f64;
            prop_assert!(lo <= s.median && s.median <= s.p95 && s.p95 <= s.max);
            prop_assert!(lo <= s.mean && s.mean <= s.max);
        }
    }
}
