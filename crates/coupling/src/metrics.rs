//! Recovery errors: max and RMS of `recovered - true`, raw and after the same zero-phase
//! high-pass Butterworth applied to both (thesis section 6.2: 9th order at 0.1 or 0.3 Hz removes
//! the drift of the slow recovery poles).

use roadrec_signal::SignalError;
use roadrec_signal::butterworth::{Pass, Sos, digital};
use roadrec_signal::zero_phase::filtfilt_default;
use serde::Serialize;

/// A high-pass drift filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Highpass {
    /// Butterworth order.
    pub order: usize,
    /// Cut-off, Hz.
    pub cutoff_hz: f64,
}

impl Highpass {
    /// Its digital design at `rate_hz`.
    ///
    /// # Errors
    /// Order or cut-off out of range.
    pub fn design(&self, rate_hz: f64) -> Result<Sos, SignalError> {
        digital(self.order, self.cutoff_hz, rate_hz, Pass::High)
    }
}

/// Max and RMS of an error, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ErrorFigures {
    /// Largest absolute error, m.
    pub max_error_m: f64,
    /// RMS error, m.
    pub rms_error_m: f64,
}

impl ErrorFigures {
    /// Of `recovered - truth`.
    pub fn of(truth: &[f64], recovered: &[f64]) -> Self {
        let n = truth.len().min(recovered.len()).max(1);
        let (mut max, mut sum) = (0.0f64, 0.0);
        for (t, r) in truth.iter().zip(recovered) {
            let e = r - t;
            max = max.max(e.abs());
            sum += e * e;
        }
        ErrorFigures { max_error_m: max, rms_error_m: (sum / n as f64).sqrt() }
    }
}

/// Raw and filtered errors with the filtered series.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadComparison {
    /// Unfiltered.
    pub raw: ErrorFigures,
    /// After the high pass, when one was asked for.
    pub filtered: Option<ErrorFigures>,
    /// The high-passed true road.
    pub truth_filtered: Option<Vec<f64>>,
    /// The high-passed recovered road.
    pub recovered_filtered: Option<Vec<f64>>,
}

/// Compares a recovered road with the truth, both at `rate_hz`.
///
/// # Errors
/// A filter that cannot be designed or a series too short for it.
pub fn compare(truth: &[f64], recovered: &[f64], rate_hz: f64, highpass: Option<Highpass>) -> Result<RoadComparison, SignalError> {
    let raw = ErrorFigures::of(truth, recovered);
    match highpass {
        None => Ok(RoadComparison { raw, filtered: None, truth_filtered: None, recovered_filtered: None }),
        Some(h) => {
            let sos = h.design(rate_hz)?;
            let t = filtfilt_default(&sos, truth)?;
            let r = filtfilt_default(&sos, recovered)?;
            Ok(RoadComparison { raw, filtered: Some(ErrorFigures::of(&t, &r)), truth_filtered: Some(t), recovered_filtered: Some(r) })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_and_filter_remove_a_constant_offset() {
        let truth: Vec<f64> = (0..4096).map(|k| 0.01 * (k as f64 * 0.05).sin()).collect();
        let recovered: Vec<f64> = truth.iter().map(|v| v + 0.002).collect();
        let c = compare(&truth, &recovered, 512.0, Some(Highpass { order: 9, cutoff_hz: 0.3 })).unwrap();
        assert!((c.raw.max_error_m - 0.002).abs() < 1e-15 && (c.raw.rms_error_m - 0.002).abs() < 1e-15);
        // a constant is removed by the high pass up to the edge transients of filtfilt's padding
        assert!(c.filtered.unwrap().rms_error_m < 1e-4, "{:?}", c.filtered);
    }
}
