//! The innovation likelihood of a recording, and the estimate of the noise and road intensity
//! that maximises it.

use super::{Augmented, KalmanConfig, check};
use crate::{LinearError, StateSpace, check_positive};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;

/// Innovation log-likelihood of the recording for a noise level and road intensity.
///
/// # Errors
/// As [`smooth`](super::smooth).
pub fn log_likelihood(
    plant: &StateSpace,
    y: &[f64],
    sensors: usize,
    rate_hz: f64,
    speed: &[f64],
    noise_mps2: f64,
    gd_n0_m3: f64,
    config: &KalmanConfig,
) -> Result<f64, LinearError> {
    check(plant, y, sensors, rate_hz, speed)?;
    check_positive("sensor_noise_mps2", noise_mps2)?;
    check_positive("road_gd_n0_m3", gd_n0_m3)?;
    Ok(Augmented::new(plant, rate_hz, noise_mps2, gd_n0_m3, config).run(y, sensors, speed, false).log_likelihood)
}

pub(super) struct Likelihood<'a> {
    pub(super) plant: &'a StateSpace,
    pub(super) y: &'a [f64],
    pub(super) sensors: usize,
    pub(super) rate_hz: f64,
    pub(super) speed: &'a [f64],
    pub(super) config: &'a KalmanConfig,
    pub(super) evaluations: std::cell::Cell<usize>,
    /// A model along a trajectory, shared by every pass.
    pub(super) varying: Option<std::rc::Rc<super::Varying>>,
}

/// Bounds of the estimated parameters, log10: noise 1e-6..10 m/s^2, G_d(n0) 1e-9..1 m^3.
pub(super) const LOG_NOISE: (f64, f64) = (-6.0, 1.0);
pub(super) const LOG_GD: (f64, f64) = (-9.0, 0.0);

impl Likelihood<'_> {
    /// `(noise, gd)` from the free parameters (log10), the given ones fixed.
    pub(super) fn values(&self, p: &[f64]) -> (f64, f64) {
        let mut it = p.iter();
        let noise = self.config.sensor_noise_mps2.unwrap_or_else(|| 10f64.powf(*it.next().unwrap_or(&-2.0)));
        let gd = self.config.road_gd_n0_m3.unwrap_or_else(|| 10f64.powf(*it.next().unwrap_or(&-4.0)));
        (noise, gd)
    }

    pub(super) fn negative(&self, p: &[f64]) -> f64 {
        self.evaluations.set(self.evaluations.get() + 1);
        let mut outside = 0.0;
        let mut it = p.iter();
        if self.config.sensor_noise_mps2.is_none() {
            let v = *it.next().unwrap_or(&0.0);
            outside += (LOG_NOISE.0 - v).max(0.0) + (v - LOG_NOISE.1).max(0.0);
        }
        if self.config.road_gd_n0_m3.is_none() {
            let v = *it.next().unwrap_or(&0.0);
            outside += (LOG_GD.0 - v).max(0.0) + (v - LOG_GD.1).max(0.0);
        }
        if outside > 0.0 {
            return 1e300;
        }
        let (noise, gd) = self.values(p);
        let mut model = Augmented::new(self.plant, self.rate_hz, noise, gd, self.config);
        model.varying = self.varying.clone();
        let value = -model.run(self.y, self.sensors, self.speed, false).log_likelihood;
        if value.is_finite() { value } else { 1e300 }
    }
}

/// The likelihood as argmin's cost (by value, borrowing the problem).
pub(super) struct Cost<'a, 'b>(&'a Likelihood<'b>);

impl CostFunction for Cost<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.0.negative(p))
    }
}

/// The free parameters (log10, along `axes`) that maximise the likelihood: a grid over whole
/// decades, then Nelder-Mead from the best point; empty when nothing is free.
///
/// # Errors
/// No finite likelihood on the grid; the optimiser fails.
pub(super) fn estimate(problem: &Likelihood<'_>, axes: &[(f64, f64)]) -> Result<Vec<f64>, LinearError> {
    let mut best: Vec<f64> = Vec::new();
    if !axes.is_empty() {
        let mut grid: Vec<Vec<f64>> = vec![Vec::new()];
        for (lo, hi) in axes {
            let points: Vec<f64> = (0..=((hi - lo) as usize)).map(|i| lo + i as f64).collect();
            grid = grid.into_iter().flat_map(|g| points.iter().map(move |p| [g.clone(), vec![*p]].concat())).collect();
        }
        let mut best_value = f64::INFINITY;
        for point in grid {
            let value = problem.negative(&point);
            if value < best_value {
                best_value = value;
                best = point;
            }
        }
        if !best_value.is_finite() || best_value >= 1e300 {
            return Err(LinearError::NotFinite { what: "the innovation likelihood", at: "at any noise and road intensity tried" });
        }
        best = nelder_mead(problem, best, 0.5, 1e-6, 200)?;
    }
    Ok(best)
}

/// The free parameters (log10) that maximise the likelihood, by Nelder-Mead from `start`
/// (steps of 0.1 decades, converged to 0.01 decades, 2 % in the values, well inside the
/// estimate's own scatter from one recording to the next): for a start near the optimum, such
/// as the previous step of an iteration; `start` itself when nothing is free.
///
/// # Errors
/// No finite likelihood at the start; the optimiser fails.
pub(super) fn refine(problem: &Likelihood<'_>, start: &[f64]) -> Result<Vec<f64>, LinearError> {
    if start.is_empty() {
        return Ok(Vec::new());
    }
    if problem.negative(start) >= 1e300 {
        return Err(LinearError::NotFinite { what: "the innovation likelihood", at: "at the noise and road intensity it starts from" });
    }
    nelder_mead(problem, start.to_vec(), 0.1, 1e-2, 60)
}

fn nelder_mead(problem: &Likelihood<'_>, start: Vec<f64>, step: f64, tolerance: f64, iterations: u64) -> Result<Vec<f64>, LinearError> {
    let mut simplex = vec![start.clone()];
    for i in 0..start.len() {
        let mut v = start.clone();
        v[i] += step;
        simplex.push(v);
    }
    let failed = |e: argmin::core::Error| LinearError::Optimiser { what: "noise and road intensity estimate", message: e.to_string() };
    let solver = NelderMead::new(simplex).with_sd_tolerance(tolerance).map_err(failed)?;
    let result = Executor::new(Cost(problem), solver).configure(|s| s.max_iters(iterations)).run().map_err(failed)?;
    Ok(result.state.best_param.unwrap_or(start))
}
