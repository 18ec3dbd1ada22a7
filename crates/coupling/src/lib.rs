//! Plants, the recovery controller and their co-simulation in one diffsol problem.
//!
//! * [`plant`]: the `Plant` seam (road in, accelerations out) for linear models and mechanisms.
//! * [`integrate`]: the one diffsol driver (BDF, ESDIRK34, TR-BDF2; ODE or index-1 DAE), records
//!   on the sample grid, statistics, failures with partial records.
//! * [`cosim`]: simulation, offline recovery, co-simulation (ODE controller or its high-gain
//!   algebraic limit), gain checks.
//! * [`Measurement`]: accelerometer bias and noise; [`metrics`]: errors, filtered and not.
//!
//! ```
//! use roadrec_coupling::{cosim::{cosim, Formulation}, integrate::SolverConfig, plant::LinearPlant, Measurement};
//! let model = roadrec_linear::models::QuarterCarParams::default().model().unwrap();
//! let (test, recovery) = (LinearPlant::new(&model), LinearPlant::new(&model));
//! let road: Vec<f64> = (0..512).map(|k| 0.01 * (k as f64 / 512.0 * 6.0).sin()).collect();
//! let gains = roadrec_linear::recovery::Gains::thesis_quarter_car();
//! let run = cosim(&test, &recovery, &gains, &road, 512.0, Formulation::Ode, &Measurement::default(),
//!     &SolverConfig::default(), &mut |_| {}).unwrap();
//! let error = run.column(0).iter().zip(run.column(1)).map(|(t, u)| (t - u).abs()).fold(0.0, f64::max);
//! assert!(error < 1e-4);
//! ```

pub mod block_lu;
pub mod cosim;
pub mod integrate;
pub mod metrics;
pub mod plant;
pub mod rapier;
pub mod reduced;

use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// Why a coupling computation could not run or failed.
#[derive(Debug, thiserror::Error)]
pub enum CouplingError {
    /// Settings or inputs that do not fit.
    #[error("{0}")]
    Config(String),
    /// Gains of the wrong shape or that make the recovery unstable.
    #[error("gains: {0}")]
    Gains(String),
    /// A plant that cannot be built or linearised.
    #[error("{0}")]
    Plant(String),
    /// A mechanism's dynamics.
    #[error(transparent)]
    Dynamics(#[from] roadrec_multibody::dynamics::DynamicsError),
    /// A static solve.
    #[error(transparent)]
    Statics(#[from] roadrec_multibody::statics::SolveError),
    /// The integrator failed (with partial records).
    #[error(transparent)]
    Integration(integrate::Failure),
    /// Filtering.
    #[error(transparent)]
    Signal(#[from] roadrec_signal::SignalError),
}

/// Accelerometer imperfections added to the measured (test) accelerations: a constant bias and
/// white Gaussian noise drawn per sample (ChaCha8 from `seed`, Box-Muller), held linearly between
/// samples like the signals themselves.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Measurement {
    /// Noise standard deviation per sensor, m/s^2 (one value: every sensor; empty: none).
    pub noise_rms_mps2: Vec<f64>,
    /// Bias per sensor, m/s^2 (one value: every sensor; empty: none).
    pub bias_mps2: Vec<f64>,
    /// Noise seed.
    pub seed: u64,
}

fn per_sensor(name: &str, values: &[f64], sensors: usize) -> Result<Vec<f64>, CouplingError> {
    if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
        return Err(CouplingError::Config(format!("{name}: {bad} is not finite")));
    }
    match values.len() {
        0 => Ok(vec![0.0; sensors]),
        1 => Ok(vec![values[0]; sensors]),
        n if n == sensors => Ok(values.to_vec()),
        n => Err(CouplingError::Config(format!("{name}: {n} values for {sensors} sensors: give 1 or {sensors}"))),
    }
}

impl Measurement {
    /// Whether it changes anything.
    pub fn is_ideal(&self) -> bool {
        self.noise_rms_mps2.iter().chain(&self.bias_mps2).all(|v| *v == 0.0)
    }

    /// Bias per sensor.
    ///
    /// # Errors
    /// Wrong count or non-finite values.
    pub fn bias_for(&self, sensors: usize) -> Result<Vec<f64>, CouplingError> {
        per_sensor("bias_mps2", &self.bias_mps2, sensors)
    }

    /// Noise samples (row-major, `sensors` per sample), `None` without noise.
    ///
    /// # Errors
    /// Wrong count, negative or non-finite values.
    pub fn noise_samples(&self, samples: usize, sensors: usize) -> Result<Option<Vec<f64>>, CouplingError> {
        let sigma = per_sensor("noise_rms_mps2", &self.noise_rms_mps2, sensors)?;
        if let Some(bad) = sigma.iter().find(|s| **s < 0.0) {
            return Err(CouplingError::Config(format!("noise_rms_mps2: {bad} is negative")));
        }
        if sigma.iter().all(|s| *s == 0.0) {
            return Ok(None);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut uniform = move || ((rng.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64);
        let mut out = Vec::with_capacity(samples * sensors);
        for _ in 0..samples {
            for s in &sigma {
                let (a, b) = (uniform(), uniform());
                out.push(s * (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos());
            }
        }
        Ok(Some(out))
    }

    /// The measured series: `clean` (row-major, `sensors` per sample) with bias and noise added.
    ///
    /// # Errors
    /// As [`Measurement::noise_samples`].
    pub fn apply(&self, clean: &[f64], sensors: usize) -> Result<Vec<f64>, CouplingError> {
        let bias = self.bias_for(sensors)?;
        let noise = self.noise_samples(clean.len() / sensors, sensors)?;
        Ok(clean.iter().enumerate().map(|(k, v)| v + bias[k % sensors] + noise.as_ref().map_or(0.0, |n| n[k])).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_the_asked_spread_and_is_reproducible() {
        let m = Measurement { noise_rms_mps2: vec![0.1, 2.0], bias_mps2: vec![0.5], seed: 3 };
        let a = m.noise_samples(20_000, 2).unwrap().unwrap();
        assert_eq!(Some(a.clone()), m.noise_samples(20_000, 2).unwrap());
        for (k, sigma) in [(0, 0.1), (1, 2.0)] {
            let x: Vec<f64> = a.iter().skip(k).step_by(2).copied().collect();
            let mean = x.iter().sum::<f64>() / x.len() as f64;
            let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
            // 20000 samples: the standard error of the SD is sigma / sqrt(2 n) = 0.5 % of sigma
            assert!((sd / sigma - 1.0).abs() < 0.025, "sd {sd} for {sigma}");
            assert!(mean.abs() < 4.0 * sigma / (x.len() as f64).sqrt(), "mean {mean}");
        }
        let clean = vec![1.0; 4];
        let ideal = Measurement { bias_mps2: vec![0.5], ..Default::default() }.apply(&clean, 2).unwrap();
        assert_eq!(ideal, vec![1.5; 4]);
        assert!(Measurement { noise_rms_mps2: vec![1.0; 3], ..Default::default() }.noise_samples(5, 2).is_err());
    }
}
