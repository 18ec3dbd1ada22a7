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
    /// Matrix or signal sizes that do not fit together.
    #[error("size mismatch: {0}")]
    Dimension(String),
    /// A singular matrix where an inverse is needed.
    #[error("singular matrix: {0}")]
    Singular(&'static str),
    /// An optimiser failure.
    #[error("optimisation failed: {0}")]
    Optimisation(String),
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

fn format_poles(poles: &[(f64, f64)]) -> String {
    poles.iter().map(|(re, im)| format!("{re:.6e}{im:+.6e}i")).collect::<Vec<_>>().join(", ")
}

pub(crate) fn check_positive(name: &str, value: f64) -> Result<f64, LinearError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(LinearError::InvalidParameter { name: name.to_string(), value, expected: "a positive, finite number" })
    }
}

pub(crate) fn check_non_negative(name: &str, value: f64) -> Result<f64, LinearError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(LinearError::InvalidParameter { name: name.to_string(), value, expected: "a non-negative, finite number" })
    }
}
