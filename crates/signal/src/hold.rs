//! Hold conventions: how a uniformly sampled signal is continued between its samples.
//!
//! The recovery system of thesis eq. 4.9 has a real pole near -3.2e9 rad/s: it inverts the
//! vehicle almost instantly, so whatever the input does between samples appears in the
//! recovered road. roadrec therefore treats the hold as part of the model (see
//! `docs/conventions.md`): roads and accelerations are continued linearly between samples
//! ([`Hold::Linear`], first-order hold) unless asked otherwise.

use serde::{Deserialize, Serialize};

/// How a sampled signal is continued between samples `k` and `k + 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Hold {
    /// Zero-order hold: `x(t) = x_k` on `[t_k, t_{k+1})`. A staircase; its mean lags by half a
    /// sample.
    Zero,
    /// First-order (linear) hold: `x(t) = x_k + (t - t_k) / dt (x_{k+1} - x_k)`. Exact for
    /// piecewise-linear signals; error `dt^2/8 max|x''|` for smooth ones.
    #[default]
    Linear,
}

impl Hold {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Hold::Zero => "zero",
            Hold::Linear => "linear",
        }
    }
}

/// Fraction of a sample within which a time counts as the sample instant itself.
const NODE_SNAP: f64 = 1e-9;

/// Value at `t` of a series sampled at `t0 + k dt`, continued with `hold`; clamped to the
/// first and last samples outside the record. Empty series give 0.
pub fn sample_at(values: &[f64], t0: f64, dt: f64, t: f64, hold: Hold) -> f64 {
    let Some(&last) = values.last() else {
        return 0.0;
    };
    let position = (t - t0) / dt;
    if position <= 0.0 {
        return values[0];
    }
    // Snap to a node when `t` is a node up to rounding of `t0 + k dt` (1e-9 of a sample).
    let index = (position + NODE_SNAP).floor() as usize;
    if index + 1 >= values.len() {
        return last;
    }
    match hold {
        Hold::Zero => values[index],
        Hold::Linear => {
            let fraction = (position - index as f64).max(0.0);
            values[index] + fraction * (values[index + 1] - values[index])
        }
    }
}

/// Linear interpolation of `(x, y)` nodes (strictly increasing `x`) at `xq`, clamped at the ends
/// (NaN at a NaN `xq`).
pub fn interpolate_linear(x: &[f64], y: &[f64], xq: f64) -> f64 {
    debug_assert_eq!(x.len(), y.len());
    if x.is_empty() {
        return 0.0;
    }
    if xq.is_nan() {
        return f64::NAN;
    }
    if xq <= x[0] {
        return y[0];
    }
    if xq >= x[x.len() - 1] {
        return y[y.len() - 1];
    }
    // partition_point: first node strictly greater than xq
    let upper = x.partition_point(|&v| v <= xq);
    let lower = upper - 1;
    let fraction = (xq - x[lower]) / (x[upper] - x[lower]);
    y[lower] + fraction * (y[upper] - y[lower])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        // Law: both holds reproduce the samples exactly at the sample instants.
        #[test]
        fn holds_are_exact_at_nodes(values in proptest::collection::vec(-1e3f64..1e3, 2..50), t0 in -5.0f64..5.0) {
            let dt = 0.01;
            for (k, &v) in values.iter().enumerate() {
                let t = t0 + k as f64 * dt;
                for hold in [Hold::Zero, Hold::Linear] {
                    let got = sample_at(&values, t0, dt, t, hold);
                    // the node snap leaves at most 1e-9 of a sample of slope: 1e-9 * 2e3
                    prop_assert!((got - v).abs() <= 1e-5, "k {k} hold {hold:?} got {got} want {v}");
                }
            }
        }

        #[test]
        fn linear_interpolation_exact_at_nodes(y in proptest::collection::vec(-1e3f64..1e3, 2..40)) {
            let x: Vec<f64> = (0..y.len()).map(|i| i as f64 * 0.25 + (i * i) as f64 * 1e-3).collect();
            for i in 0..y.len() {
                prop_assert!((interpolate_linear(&x, &y, x[i]) - y[i]).abs() <= 1e-12 * (1.0 + y[i].abs()));
            }
        }
    }

    #[test]
    fn linear_hold_midpoint() {
        let v = [0.0, 2.0, 4.0];
        assert_eq!(sample_at(&v, 0.0, 1.0, 0.5, Hold::Linear), 1.0);
        assert_eq!(sample_at(&v, 0.0, 1.0, 0.5, Hold::Zero), 0.0);
        assert_eq!(sample_at(&v, 0.0, 1.0, 9.0, Hold::Linear), 4.0);
    }

    /// A NaN query gives NaN (it used to index below the first node), infinities clamp.
    #[test]
    fn linear_interpolation_of_non_finite_queries() {
        let (x, y) = ([0.0, 1.0, 2.0], [5.0, 6.0, 7.0]);
        assert!(interpolate_linear(&x, &y, f64::NAN).is_nan());
        assert_eq!(interpolate_linear(&x, &y, f64::INFINITY), 7.0);
        assert_eq!(interpolate_linear(&x, &y, f64::NEG_INFINITY), 5.0);
    }
}
