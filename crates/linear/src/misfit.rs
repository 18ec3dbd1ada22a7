//! Controller gains for a sensor subset, tuned on the recording itself (RIVA's method, Skar &
//! Levenberg 2023, and thesis section 5.1): with one body accelerometer there are no thesis
//! gains to reuse, so the gains are chosen to make the recovered road reproduce the measured
//! accelerations.
//!
//! The gains keep the per-corner pattern `[h_body, h_wheel]` of [`Gains::per_corner`] (supplied
//! by the caller as `pattern`), the columns of sensors not used set to zero; the free
//! parameters are `log10` of the used kinds' gains. For a candidate, the recovery runs (exact
//! discretisation, eq. 4.9), the model is driven with the recovered road, and the cost is the
//! RMS misfit of the used sensors' accelerations. Nelder-Mead (argmin) minimises it from the
//! best point of a coarse grid (1e3..1e9 1/s by decades). Unstable gains cost +inf. The misfit
//! does not see a slow drift of the road (accelerations carry almost none); `G` and the high
//! pass handle that, as they do for the thesis gains.

use crate::recovery::{Gains, LinearRecovery, simulate};
use crate::{LinearError, StateSpace};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use roadrec_signal::Hold;

/// Tuned gains and what the tuning measured.
#[derive(Debug, Clone)]
pub struct MisfitTuning {
    /// The gains (unused sensors' columns zero).
    pub gains: Gains,
    /// `[h_body, h_wheel]`, 1/s (0 for a kind not used).
    pub h_body_wheel_per_s: [f64; 2],
    /// RMS acceleration misfit of the used sensors at the tuned gains, m/s^2.
    pub misfit_rms_mps2: f64,
    /// Recoveries run.
    pub evaluations: usize,
}

struct Problem<'a> {
    plant: &'a StateSpace,
    accelerations: &'a [f64],
    used: &'a [usize],
    kinds: [bool; 2],
    rate_hz: f64,
    pattern: &'a dyn Fn([f64; 2]) -> Gains,
    evaluations: std::cell::Cell<usize>,
}

impl Problem<'_> {
    fn h(&self, p: &[f64]) -> [f64; 2] {
        let mut it = p.iter();
        let mut h = [0.0; 2];
        for (kind, value) in self.kinds.iter().zip(h.iter_mut()) {
            if *kind {
                *value = 10f64.powf(*it.next().unwrap_or(&6.0));
            }
        }
        h
    }

    fn gains(&self, h: [f64; 2]) -> Gains {
        let mut gains = (self.pattern)(h);
        for j in 0..gains.h_per_s.ncols() {
            if !self.used.contains(&j) {
                gains.h_per_s.column_mut(j).fill(0.0);
            }
        }
        gains
    }

    fn misfit(&self, p: &[f64]) -> f64 {
        self.evaluations.set(self.evaluations.get() + 1);
        if p.iter().any(|v| !(3.0..=10.0).contains(v)) {
            return f64::INFINITY;
        }
        let sensors = self.plant.outputs();
        let Ok(recovery) = LinearRecovery::new(self.plant, &self.gains(self.h(p)), self.rate_hz, Hold::Linear) else {
            return f64::INFINITY;
        };
        let mut roads = Vec::new();
        if recovery.recover_into(self.accelerations, sensors, &mut roads).is_err() {
            return f64::INFINITY;
        }
        let Ok(run) = simulate(self.plant, &roads, self.plant.inputs(), self.rate_hz, Hold::Linear) else {
            return f64::INFINITY;
        };
        let samples = self.accelerations.len() / sensors;
        let mut sum = 0.0;
        for k in 0..samples {
            for &j in self.used {
                sum += (run.outputs[k * sensors + j] - self.accelerations[k * sensors + j]).powi(2);
            }
        }
        let value = (sum / (samples * self.used.len()).max(1) as f64).sqrt();
        if value.is_finite() { value } else { f64::INFINITY }
    }
}

struct Cost<'a, 'b>(&'a Problem<'b>);

impl CostFunction for Cost<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.0.misfit(p).min(1e300))
    }
}

/// Tunes `[h_body, h_wheel]` for the sensors `used` (indices into the plant's outputs; their
/// kind from `is_body`) on accelerations `accelerations` (row-major, every sensor of the plant;
/// unused columns are ignored).
///
/// # Errors
/// No used sensor; no stable gains on the grid; an optimiser failure.
pub fn tune_on_misfit(
    plant: &StateSpace,
    accelerations: &[f64],
    used: &[usize],
    is_body: &dyn Fn(usize) -> bool,
    rate_hz: f64,
    pattern: &dyn Fn([f64; 2]) -> Gains,
) -> Result<MisfitTuning, LinearError> {
    if used.is_empty() {
        return Err(LinearError::Sensors { used: Vec::new(), sensors: plant.outputs() });
    }
    let kinds = [used.iter().any(|&j| is_body(j)), used.iter().any(|&j| !is_body(j))];
    let problem = Problem { plant, accelerations, used, kinds, rate_hz, pattern, evaluations: std::cell::Cell::new(0) };
    let dims = kinds.iter().filter(|k| **k).count();
    let decades: Vec<f64> = (3..=9).map(f64::from).collect();
    let mut grid: Vec<Vec<f64>> = vec![Vec::new()];
    for _ in 0..dims {
        grid = grid.into_iter().flat_map(|g| decades.iter().map(move |d| [g.clone(), vec![*d]].concat())).collect();
    }
    let (mut best, mut best_value) = (Vec::new(), f64::INFINITY);
    for point in grid {
        let value = problem.misfit(&point);
        if value < best_value {
            (best, best_value) = (point, value);
        }
    }
    if !best_value.is_finite() {
        return Err(LinearError::NoStableGains { bounds_h_per_s: [1e3, 1e9] });
    }
    let mut simplex = vec![best.clone()];
    for i in 0..dims {
        let mut v = best.clone();
        v[i] -= 0.5;
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-4)
        .map_err(|e| LinearError::Optimiser { what: "gains tuned on the acceleration misfit", message: e.to_string() })?;
    let result = Executor::new(Cost(&problem), solver)
        .configure(|s| s.max_iters(60))
        .run()
        .map_err(|e| LinearError::Optimiser { what: "gains tuned on the acceleration misfit", message: e.to_string() })?;
    if let Some(p) = result.state.best_param {
        if problem.misfit(&p) <= best_value {
            best = p;
        }
    }
    let h = problem.h(&best);
    let misfit_rms_mps2 = problem.misfit(&best);
    Ok(MisfitTuning { gains: problem.gains(h), h_body_wheel_per_s: h, misfit_rms_mps2, evaluations: problem.evaluations.get() })
}
