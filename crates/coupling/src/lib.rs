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
//! let (mut test, mut recovery) = (LinearPlant::new(&model), LinearPlant::new(&model));
//! let road: Vec<f64> = (0..512).map(|k| 0.01 * (k as f64 / 512.0 * 6.0).sin()).collect();
//! let gains = roadrec_linear::recovery::Gains::thesis_quarter_car();
//! let run = cosim(&mut test, &mut recovery, &gains, &road, 512.0, Formulation::Ode, &Measurement::default(),
//!     &SolverConfig::default(), &mut |_| {}).unwrap();
//! let (truth, recovered) = (run.channel("road_true_m").unwrap(), run.channel("road_m").unwrap());
//! let error = truth.iter().zip(&recovered).map(|(t, u)| (t - u).abs()).fold(0.0, f64::max);
//! assert!(error < 1e-4);
//! ```

pub mod block_lu;
pub mod cosim;
pub mod integrate;
pub mod metrics;
pub mod plant;
pub mod rapier;
pub mod reduced;
pub mod smoother;

use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use rand_distr::Distribution;

/// Why a coupling computation could not run or failed.
#[derive(Debug, thiserror::Error)]
pub enum CouplingError {
    /// Radau steps per sample outside their range.
    #[error("{steps} Radau steps per sample: give 1 to {max} (one suffices for a model without stiff modes, 3 for the full corners)")]
    RadauSteps {
        /// Steps asked for.
        steps: usize,
        /// The most allowed.
        max: usize,
    },
    /// A Jacobian refresh interval of zero steps.
    #[error("a Jacobian refresh interval of 0 steps: give at least 1 (every step)")]
    JacobianRefresh,
    /// Solver settings out of range.
    #[error(
        "rtol {rtol} atol {atol} velocity atol scale {velocity_atol_scale_per_s} 1/s max_steps {max_steps}: rtol must lie in (0, 1), atol and the velocity scale be positive and the step budget at least 1"
    )]
    Solver {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// Velocity tolerance scale, 1/s.
        velocity_atol_scale_per_s: f64,
        /// Step budget.
        max_steps: usize,
    },
    /// A series (road or accelerations) whose length does not fit the plant.
    #[error("{found} {series} values for {per_sample} {per}: need a whole number of samples, at least {min_samples}")]
    SeriesLength {
        /// `road` or `acceleration`.
        series: &'static str,
        /// Values given.
        found: usize,
        /// Values per sample.
        per_sample: usize,
        /// `inputs` or `sensors`.
        per: &'static str,
        /// Fewest samples the path takes.
        min_samples: usize,
    },
    /// A run resumed from a state that is not of the plant's size.
    #[error(
        "a start state of {found} values for a plant of {states} states (or roads not one per input): resume from a run of the same plant"
    )]
    StartState {
        /// Values given.
        found: usize,
        /// The plant's states.
        states: usize,
    },
    /// Test and recovery models with different inputs or sensors.
    #[error(
        "test model '{test}' has {test_inputs} road inputs and {test_sensors} sensors, recovery model '{recovery}' {recovery_inputs} and {recovery_sensors}: they must match"
    )]
    Mismatch {
        /// Test model.
        test: String,
        /// Its road inputs.
        test_inputs: usize,
        /// Its sensors.
        test_sensors: usize,
        /// Recovery model.
        recovery: String,
        /// Its road inputs.
        recovery_inputs: usize,
        /// Its sensors.
        recovery_sensors: usize,
    },
    /// The sampled formulation asked of a co-simulation.
    #[error("the sampled formulation is for offline recovery from recorded samples; co-simulation takes ode or dae")]
    SampledCosim,
    /// A per-sensor measurement setting with the wrong count.
    #[error("{setting}: {found} values for {sensors} sensors: give 1 or {sensors}")]
    SensorCount {
        /// The setting.
        setting: &'static str,
        /// Values given.
        found: usize,
        /// Sensors of the plant.
        sensors: usize,
    },
    /// A measurement setting out of range.
    #[error("{setting}: {value} {problem}")]
    Setting {
        /// The setting.
        setting: &'static str,
        /// Its value.
        value: f64,
        /// `is not finite`, `is negative`.
        problem: &'static str,
    },
    /// An array handed to a [`cosim::Problem`] of the wrong size.
    #[error("{what}: {found} values, the problem needs {expected}")]
    ProblemSize {
        /// `y`, `dy`, `jacobian`, `output`.
        what: &'static str,
        /// Values given.
        found: usize,
        /// Values needed.
        expected: usize,
    },
    /// A reduced corner's `--params` value that is not positive and finite.
    #[error("--params: {key} = {value}: give a positive, finite number")]
    ParamValue {
        /// The key.
        key: String,
        /// Its value.
        value: f64,
    },
    /// A reduced corner's `--params` key it does not take.
    #[error("--params: '{key}' is not a parameter of {model}: it takes {known}")]
    ParamKey {
        /// The key.
        key: String,
        /// The model.
        model: String,
        /// The keys it takes.
        known: String,
    },
    /// `H` not roads x sensors.
    #[error("H is {rows}x{cols}, the recovery model '{model}' needs {inputs}x{sensors} (roads x sensors)")]
    GainShape {
        /// Rows of H.
        rows: usize,
        /// Columns of H.
        cols: usize,
        /// Recovery model.
        model: String,
        /// Its road inputs.
        inputs: usize,
        /// Its sensors.
        sensors: usize,
    },
    /// `G` not positive.
    #[error("G = {g_per_s} 1/s: it must be positive")]
    GainG {
        /// G, 1/s.
        g_per_s: f64,
    },
    /// Gains whose recovery system (eq. 4.9) cannot be built or is unstable.
    #[error("gains: {source} (recovery model '{model}')")]
    Unstable {
        /// Recovery model.
        model: String,
        /// The poles or the shape that refuse them.
        source: roadrec_linear::LinearError,
    },
    /// A plant that cannot be built or linearised.
    #[error("{model}: {problem}")]
    Plant {
        /// The model.
        model: String,
        /// What is wrong with it.
        problem: PlantProblem,
    },
    /// A channel a run does not record.
    #[error(transparent)]
    NoChannel(#[from] roadrec_signal::NoChannel),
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
    /// The Kalman smoother.
    #[error("{model}: smoother: {source}")]
    Smoother {
        /// The model.
        model: String,
        /// What failed.
        source: roadrec_linear::LinearError,
    },
    /// The trajectory-linearised smoother asked of a plant whose state is redundant.
    #[error(
        "{model}: a multibody mechanism's state is redundant (body poses tied by its loop constraints), so the smoother cannot be relinearised along its trajectory: smooth it on its linearisation about equilibrium, or use its reduced corner (reduced:{model})"
    )]
    RedundantState {
        /// The model.
        model: String,
    },
}

impl CouplingError {
    /// Whether the input is at fault (settings, shapes, gains, a model that cannot be a plant)
    /// rather than a computation that failed on good input.
    pub fn is_input(&self) -> bool {
        match self {
            CouplingError::Smoother { source, .. } => !source.is_computation(),
            _ => !matches!(self, CouplingError::Dynamics(_) | CouplingError::Statics(_) | CouplingError::Integration(_)),
        }
    }
}

/// What makes a model unfit to be a plant.
#[derive(Debug, thiserror::Error)]
pub enum PlantProblem {
    /// A linear model with a singular `A`.
    #[error("no static equilibrium (A singular)")]
    NoEquilibrium,
    /// The mass matrix reduced to the free motions is singular.
    #[error("singular reduced mass matrix")]
    SingularMass,
    /// A sensor the recovery needs.
    #[error("no sensor '{0}': add <roadrec:sensor name=\"{0}\" .../>")]
    NoSensor(&'static str),
    /// An element the derivation needs.
    #[error("no {0}")]
    NoElement(&'static str),
    /// Too few oscillatory modes for a body and a wheel mode.
    #[error("fewer than two oscillatory modes, no body and wheel mode to match")]
    FewModes,
    /// A suspension that carries no load or has no rate at equilibrium.
    #[error("the suspension carries {load_n:.1} N at rate {rate_n_per_m:.1} N/m at equilibrium: not a sprung corner")]
    NotSprung {
        /// Load, N.
        load_n: f64,
        /// Wheel rate, N/m.
        rate_n_per_m: f64,
    },
    /// No unsprung mass gives the linearised wheel-hop frequency.
    #[error("no unsprung mass gives the wheel-hop frequency {frequency_hz:.3} Hz")]
    WheelHop {
        /// The target frequency, Hz.
        frequency_hz: f64,
    },
    /// A static solve over the wheel travel.
    #[error("travel {travel_m:+.3} m: {source}")]
    Travel {
        /// Travel, m.
        travel_m: f64,
        /// Why.
        source: roadrec_multibody::statics::SolveError,
    },
    /// A kinematic query (corner, loaded equilibrium).
    #[error(transparent)]
    Query(#[from] roadrec_multibody::kinematics::QueryError),
    /// A static solve.
    #[error(transparent)]
    Statics(#[from] roadrec_multibody::statics::SolveError),
    /// A linear computation on the plant (modes, equivalent, fitted).
    #[error(transparent)]
    Linear(#[from] roadrec_linear::LinearError),
    /// A link the rapier cross-check needs.
    #[error("rapier: no link '{0}'")]
    RapierLink(String),
    /// A joint rapier does not have.
    #[error("rapier: joint '{0}' is constant-velocity, which rapier does not have")]
    RapierJoint(String),
    /// Minimal coordinates.
    #[error(transparent)]
    Minimal(#[from] roadrec_multibody::minimal::MinimalError),
}

/// A [`CouplingError::Plant`] of model `model`.
pub fn plant_error(model: &str, problem: impl Into<PlantProblem>) -> CouplingError {
    CouplingError::Plant { model: model.to_string(), problem: problem.into() }
}

/// Accelerometer imperfections added to the measured (test) accelerations: a constant bias and
/// white Gaussian noise drawn per sample (ChaCha8 from `seed`, `rand_distr`'s normal), held linearly between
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

fn per_sensor(setting: &'static str, values: &[f64], sensors: usize) -> Result<Vec<f64>, CouplingError> {
    if let Some(&value) = values.iter().find(|v| !v.is_finite()) {
        return Err(CouplingError::Setting { setting, value, problem: "is not finite" });
    }
    match values.len() {
        0 => Ok(vec![0.0; sensors]),
        1 => Ok(vec![values[0]; sensors]),
        n if n == sensors => Ok(values.to_vec()),
        found => Err(CouplingError::SensorCount { setting, found, sensors }),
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
        if let Some(&value) = sigma.iter().find(|s| **s < 0.0) {
            return Err(CouplingError::Setting { setting: "noise_rms_mps2", value, problem: "is negative" });
        }
        if sigma.iter().all(|s| *s == 0.0) {
            return Ok(None);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut out = Vec::with_capacity(samples * sensors);
        for _ in 0..samples {
            for s in &sigma {
                let z: f64 = rand_distr::StandardNormal.sample(&mut rng);
                out.push(s * z);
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
