//! Small statistics shared by the reports: medians with ranges, and Wilson intervals for rates.
//!
//! A sampled planner's single run is not a result, so lengths and times are reported as the
//! median and range over runs; rates come with a Wilson 95% interval, which stays inside
//! [0, 1] and is honest at 0% and 100%, where the normal approximation collapses.

use serde::{Deserialize, Serialize};

/// The real number type of every metric (metres, seconds, rates).
type Real = f64;

/// Median and range of a metric over the runs that have it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    /// Values counted.
    pub n: usize,
    /// Median (the mean of the two middle values for an even count).
    pub median: Option<Real>,
    /// Smallest value.
    pub min: Option<Real>,
    /// Largest value.
    pub max: Option<Real>,
}

impl Stat {
    /// The statistic of `values` (non-finite values are not expected and sort last).
    pub fn of(mut values: Vec<Real>) -> Self {
        values.sort_by(Real::total_cmp);
        Self {
            n: values.len(),
            median: median_sorted(&values),
            min: values.first().copied(),
            max: values.last().copied(),
        }
    }

    /// `median (min-max)` with `digits` decimals, `median` alone when all runs agree, `-` when
    /// there are no values.
    pub fn show(&self, digits: usize) -> String {
        match (self.median, self.min, self.max) {
            (Some(m), Some(lo), Some(hi)) if self.n > 1 && hi - lo > 0.5 * 10f64.powi(-(digits as i32)) => {
                format!("{m:.digits$} ({lo:.digits$}-{hi:.digits$})")
            }
            (Some(m), _, _) => format!("{m:.digits$}"),
            _ => "-".to_string(),
        }
    }
}

/// The median of `values`, if any.
pub fn median(mut values: Vec<Real>) -> Option<Real> {
    values.sort_by(Real::total_cmp);
    median_sorted(&values)
}

fn median_sorted(v: &[Real]) -> Option<Real> {
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

/// Wilson score interval at 95% for `k` successes in `n` trials; (0, 1) for no trials.
pub fn wilson_interval(k: usize, n: usize) -> (Real, Real) {
    if n == 0 {
        return (0.0, 1.0);
    }
    const Z: Real = 1.959_963_984_540_054;
    let (n, p) = (n as Real, k as Real / n as Real);
    let z2 = Z * Z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The interquartile mean: the mean of the middle half of `values` (the lowest and highest
/// quarter, rounded down, left out), as rliable recommends over the median for few seeds.
pub fn interquartile_mean(mut values: Vec<Real>) -> Option<Real> {
    values.sort_by(Real::total_cmp);
    let cut = values.len() / 4;
    let middle = &values[cut..values.len() - cut];
    (!middle.is_empty()).then(|| middle.iter().sum::<Real>() / middle.len() as Real)
}

/// A percentile bootstrap 95% interval of the mean of `values` from `resamples` resamples,
/// drawn from a stream of `seed` (so the same values give the same interval).
pub fn bootstrap_mean_interval(values: &[Real], resamples: usize, seed: u64) -> Option<(Real, Real)> {
    use rand::Rng;
    if values.is_empty() || resamples == 0 {
        return None;
    }
    let mut rng = crate::rng::stream(seed, "bootstrap", values.len() as u64);
    let n = values.len();
    let mut means: Vec<Real> =
        (0..resamples).map(|_| (0..n).map(|_| values[rng.random_range(0..n)]).sum::<Real>() / n as Real).collect();
    means.sort_by(Real::total_cmp);
    let at = |q: Real| means[((q * (resamples - 1) as Real).round() as usize).min(resamples - 1)];
    Some((at(0.025), at(0.975)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interquartile_mean_drops_the_outer_quarters() {
        assert_eq!(interquartile_mean(vec![0.0, 1.0, 2.0, 100.0]), Some(1.5));
        assert_eq!(interquartile_mean(vec![3.0]), Some(3.0));
        assert_eq!(interquartile_mean(Vec::new()), None);
    }

    #[test]
    fn the_bootstrap_interval_holds_the_mean_and_is_reproducible() {
        let v = [0.8, 0.9, 0.85, 0.95, 0.7];
        let (lo, hi) = bootstrap_mean_interval(&v, 2000, 1).unwrap();
        let mean = v.iter().sum::<f64>() / 5.0;
        assert!(lo <= mean && mean <= hi && lo >= 0.7 && hi <= 0.95, "{lo} {hi}");
        assert_eq!(bootstrap_mean_interval(&v, 2000, 1), Some((lo, hi)));
        assert_eq!(bootstrap_mean_interval(&[0.5], 100, 1), Some((0.5, 0.5)));
    }
}
