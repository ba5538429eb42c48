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
