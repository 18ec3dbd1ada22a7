//! Linear vehicle models and the linear road-recovery system of F. Hu (2015).
//!
//! Data flow: a parameter struct ([`models`]) assembles a [`VehicleModel`] (`M q'' + C q' + K q
//! = F w`, thesis eq. 3.13) -> its [`StateSpace`] (eq. 4.4, outputs: the vertical
//! accelerations of each corner's body point and wheel) -> modes ([`modal`]) and exact
//! discretisation ([`discretize`]) -> the recovery system of eq. 4.9 ([`recovery`]): poles,
//! frequency response and recovery from sampled accelerations -> equivalent parameters and the
//! Appendix A eigenvalue fit ([`equivalent`]) -> gain tuning ([`tune`]).
//!
//! ```
//! use roadrec_linear::{models::QuarterCarParams, recovery::{Gains, RecoverySystem}};
//! let model = QuarterCarParams::default().model().unwrap();
//! let system = RecoverySystem::new(&model.state_space(), &Gains::thesis_quarter_car()).unwrap();
//! let fastest = system.poles().iter().map(|p| p.re).fold(0.0, f64::min);
//! assert!(fastest < -3.0e9); // thesis gains: a real pole near -3.2e9 rad/s
//! ```

pub mod discretize;
pub mod equivalent;
pub mod identify;
pub mod kalman;
pub mod misfit;
pub mod modal;
pub mod model_gains;
pub mod models;
pub mod recovery;
mod state_space;
pub mod stepper;
pub mod tune;

pub use models::VehicleModel;
pub use nalgebra::Complex;
pub use state_space::StateSpace;

/// Errors of model assembly, analysis and recovery.
#[derive(Debug, thiserror::Error)]
pub enum LinearError {
    /// A parameter outside its admissible range.
    #[error("{name} = {value} is invalid: {expected}")]
    InvalidParameter {
        /// Parameter name with unit suffix.
        name: String,
        /// Value given.
        value: f64,
        /// What is expected.
        expected: &'static str,
    },
    /// Gains that make the recovery system unstable.
    #[error("the gains make the recovery system unstable: poles with non-negative real part {}; lower H or raise G", format_poles(.poles))]
    Unstable {
        /// The offending poles (re, im), rad/s.
        poles: Vec<(f64, f64)>,
    },
    /// A count that does not fit the model (channels, road inputs, speeds, samples).
    #[error("{found} {what} given, the model {expected}")]
    Count {
        /// What is counted (`acceleration channels`, `road inputs`, ...).
        what: &'static str,
        /// How many were given.
        found: usize,
        /// What the model takes (`has 2 sensors`, `needs at least 2`).
        expected: String,
    },
    /// An `H` list of a length no gain pattern takes.
    #[error(
        "{found} H values: give 2 (body, wheel, applied at every corner) or {roads} x {sensors} = {} (roads x sensors, row by row)",
        .roads * .sensors
    )]
    GainCount {
        /// Values given.
        found: usize,
        /// Road inputs of the model.
        roads: usize,
        /// Sensors of the model.
        sensors: usize,
    },
    /// An `H` matrix of the wrong shape.
    #[error("H is {rows}x{cols}, the model needs {roads}x{sensors} (roads x sensors)")]
    GainShape {
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
        /// Road inputs of the model.
        roads: usize,
        /// Sensors of the model.
        sensors: usize,
    },
    /// Inputs and measurements that do not describe the same samples.
    #[error(
        "{inputs_found} input values for {inputs} inputs and {measured_found} measured values for {channels} channels do not describe the same samples"
    )]
    Samples {
        /// Input values given.
        inputs_found: usize,
        /// Inputs per sample.
        inputs: usize,
        /// Measured values given.
        measured_found: usize,
        /// Channels per sample.
        channels: usize,
    },
    /// A sensor subset that does not fit the plant.
    #[error("sensors {used:?} for a plant of {sensors} sensors: choose at least one of 0..{sensors}")]
    Sensors {
        /// Sensor indices asked for.
        used: Vec<usize>,
        /// Sensors of the plant.
        sensors: usize,
    },
    /// A square matrix expected.
    #[error("eigenvalues of a {rows}x{cols} matrix: it must be square")]
    NotSquare {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// A fit with no free parameter.
    #[error("every parameter is fixed: leave at least one free")]
    AllFixed,
    /// A geometric parameter asked to be free.
    #[error("{key} is geometry and is held at its given value: drop it from the free set")]
    Geometry {
        /// The parameter.
        key: String,
    },
    /// Parameters that do not convert to the model's parameter struct.
    #[error("parameters: {0}")]
    Parameters(#[from] serde_json::Error),
    /// A singular matrix where an inverse is needed.
    #[error("singular matrix: {0}")]
    Singular(&'static str),
    /// The optimiser (argmin) refused its set-up or failed.
    #[error("{what}: the optimiser failed: {message}")]
    Optimiser {
        /// The optimisation.
        what: &'static str,
        /// argmin's message.
        message: String,
    },
    /// An optimisation that ended without a best point.
    #[error("{what}: the optimiser found no point")]
    NoOptimum {
        /// The optimisation.
        what: &'static str,
    },
    /// Gains designed from the model that come out unstable.
    #[error("the designed gains are unstable")]
    DesignedUnstable,
    /// A computed quantity that is not finite.
    #[error("{what} is not finite {at}")]
    NotFinite {
        /// The quantity.
        what: &'static str,
        /// Where (`at these parameters`, `at any noise and road intensity tried`).
        at: &'static str,
    },
    /// The Kalman filter's innovation covariance is not positive definite.
    #[error(
        "the Kalman filter broke down (innovation covariance not positive definite) at noise {noise_mps2:e} m/s^2, G_d(n0) {gd_n0_m3:e} m^3"
    )]
    FilterBreakdown {
        /// Sensor noise, m/s^2.
        noise_mps2: f64,
        /// Road intensity, m^3.
        gd_n0_m3: f64,
    },
    /// A least-squares fit that stopped before converging.
    #[error("the fit stopped: {termination}")]
    Stopped {
        /// Why (levenberg-marquardt's termination reason).
        termination: String,
    },
    /// A model's simulation inside a fit failed.
    #[error("the model's simulation failed: {0}")]
    Simulation(Box<dyn std::error::Error + Send + Sync>),
    /// A recording that does not determine the parameters asked for.
    #[error("cannot identify {}: {reason}", .parameters.join(", "))]
    Unidentifiable {
        /// The parameters concerned.
        parameters: Vec<String>,
        /// Why, and the fix.
        reason: String,
    },
    /// No gain within the search bounds gives a stable recovery system.
    #[error("no gains within [{:e}, {:e}] 1/s give a stable recovery system", .bounds_h_per_s[0], .bounds_h_per_s[1])]
    NoStableGains {
        /// The bounds searched, 1/s.
        bounds_h_per_s: [f64; 2],
    },
}

impl LinearError {
    /// Whether a computation failed on good input (rather than the input being at fault).
    pub fn is_computation(&self) -> bool {
        matches!(
            self,
            LinearError::Singular(_)
                | LinearError::NoStableGains { .. }
                | LinearError::Unidentifiable { .. }
                | LinearError::Optimiser { .. }
                | LinearError::NoOptimum { .. }
                | LinearError::DesignedUnstable
                | LinearError::NotFinite { .. }
                | LinearError::FilterBreakdown { .. }
                | LinearError::Stopped { .. }
                | LinearError::Simulation(_)
        )
    }
}

fn format_poles(poles: &[(f64, f64)]) -> String {
    poles.iter().map(|(re, im)| format!("{re:.6e}{im:+.6e}i")).collect::<Vec<_>>().join(", ")
}

pub(crate) fn check_positive(name: &str, value: f64) -> Result<f64, LinearError> {
    roadrec_signal::positive(value).map_err(|expected| LinearError::InvalidParameter { name: name.to_string(), value, expected })
}

pub(crate) fn check_non_negative(name: &str, value: f64) -> Result<f64, LinearError> {
    roadrec_signal::non_negative(value).map_err(|expected| LinearError::InvalidParameter { name: name.to_string(), value, expected })
}
