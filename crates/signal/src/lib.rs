//! Sampled signals for roadrec.
//!
//! Data flows one way: a uniformly sampled series ([`hold`]) is interpolated between samples with
//! a documented [`Hold`] convention; [`butterworth`] designs analog and digital Butterworth
//! filters; [`zero_phase`] applies a digital design forwards and backwards; [`welch`] estimates a
//! one-sided power spectral density.
//!
//! ```
//! use roadrec_signal::butterworth::{analog_highpass, Butterworth};
//! // Thesis eq. 6.1: 9th-order high pass at 0.3 Hz.
//! let filter: Butterworth = analog_highpass(9, 0.3).unwrap();
//! assert!((filter.denominator[9] - 300.4).abs() < 0.1);
//! ```

pub mod butterworth;
pub mod hold;
pub mod record;
pub mod welch;
pub mod zero_phase;

pub use hold::Hold;
pub use record::{NoChannel, Record};

/// The largest absolute value and the RMS of a series (`(0, 0)` for an empty one).
pub fn peak_rms(values: &[f64]) -> (f64, f64) {
    let peak = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (peak, (values.iter().map(|v| v * v).sum::<f64>() / values.len().max(1) as f64).sqrt())
}

/// Errors of signal design and processing.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SignalError {
    /// A filter order outside 1..=32.
    #[error("filter order {order} is outside 1..=32: choose an order between 1 and 32")]
    InvalidOrder {
        /// The order asked for.
        order: usize,
    },
    /// A cut-off frequency that is not positive and finite, or at or above Nyquist.
    #[error("cut-off frequency {cutoff_hz} Hz is invalid: {reason}")]
    InvalidCutoff {
        /// The cut-off asked for, Hz.
        cutoff_hz: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// A signal too short for the operation.
    #[error("signal of {len} samples is too short: {needed} needed")]
    TooShort {
        /// Samples given.
        len: usize,
        /// Samples needed.
        needed: usize,
    },
    /// A non-finite sample.
    #[error("sample {index} is not finite ({value})")]
    NonFinite {
        /// Index of the offending sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A sample interval that is not positive and finite.
    #[error("sample interval {step} is not positive and finite")]
    InvalidStep {
        /// The interval given.
        step: f64,
    },
}

/// `value` when it is finite and positive, else what a parameter such as a length, a rate or a
/// stiffness must be (the crates' `check_positive` wrap it in their own typed errors).
///
/// # Errors
/// The expectation, for the caller's error.
pub fn positive(value: f64) -> Result<f64, &'static str> {
    if value.is_finite() && value > 0.0 { Ok(value) } else { Err("a positive, finite number") }
}

/// `value` when it is finite and at least zero, else what a parameter such as a damping must be.
///
/// # Errors
/// The expectation, for the caller's error.
pub fn non_negative(value: f64) -> Result<f64, &'static str> {
    if value.is_finite() && value >= 0.0 { Ok(value) } else { Err("a non-negative, finite number") }
}

/// Checks that every sample is finite.
///
/// # Errors
/// [`SignalError::NonFinite`] naming the first offending sample.
pub fn check_finite(values: &[f64]) -> Result<(), SignalError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(SignalError::NonFinite { index, value: values[index] }),
        None => Ok(()),
    }
}
