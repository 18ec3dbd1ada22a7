//! Welch's averaged, modified periodogram: one-sided power spectral density.
//!
//! Segments of `segment_len` samples overlap by half, each has its mean removed and is
//! multiplied by a periodic Hann window `w`; the estimate is `2 |X_k|^2 / (fs sum w^2)` averaged
//! over segments (no doubling at 0 and Nyquist), so that `sum G_k df` equals the variance of the
//! signal (Parseval). With `fs` in samples per metre the result is in m^2 / (cycles/m) = m^3,
//! the unit of ISO 8608's `G_d(n)`.

use crate::SignalError;
use realfft::RealFftPlanner;

/// A one-sided spectrum on a uniform frequency grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    /// Frequencies, from 0 to Nyquist, in cycles per unit of the sample interval.
    pub frequency: Vec<f64>,
    /// Power spectral density, (signal unit)^2 per (cycles per unit).
    pub density: Vec<f64>,
    /// Number of segments averaged.
    pub segments: usize,
}

/// Welch PSD of `x` sampled every `step` (units: s or m) with segments of `segment_len`
/// samples (at most `x.len()`), half overlapping.
///
/// # Errors
/// Fewer than 8 samples, `segment_len < 8`, a non-finite sample or a bad `step`.
pub fn welch(x: &[f64], step: f64, segment_len: usize) -> Result<Spectrum, SignalError> {
    if !(step.is_finite() && step > 0.0) {
        return Err(SignalError::InvalidStep { step });
    }
    crate::check_finite(x)?;
    let segment_len = segment_len.min(x.len());
    if segment_len < 8 {
        return Err(SignalError::TooShort { len: x.len(), needed: 8 });
    }
    let hop = segment_len / 2;
    let window: Vec<f64> =
        (0..segment_len).map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / segment_len as f64).cos()).collect();
    let window_power: f64 = window.iter().map(|w| w * w).sum();
    let rate = 1.0 / step;
    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(segment_len);
    let mut input = fft.make_input_vec();
    let mut output = fft.make_output_vec();
    let mut density = vec![0.0; segment_len / 2 + 1];
    let mut segments = 0;
    let mut start = 0;
    while start + segment_len <= x.len() {
        let segment = &x[start..start + segment_len];
        let mean = segment.iter().sum::<f64>() / segment_len as f64;
        for ((slot, &v), &w) in input.iter_mut().zip(segment).zip(&window) {
            *slot = (v - mean) * w;
        }
        // lengths match by construction: make_input_vec / make_output_vec
        fft.process(&mut input, &mut output).map_err(|_| SignalError::TooShort { len: segment_len, needed: segment_len })?;
        for (d, c) in density.iter_mut().zip(&output) {
            *d += c.norm_sqr();
        }
        segments += 1;
        start += hop.max(1);
    }
    let last = density.len() - 1;
    for (k, d) in density.iter_mut().enumerate() {
        let one_sided = if k == 0 || (segment_len.is_multiple_of(2) && k == last) { 1.0 } else { 2.0 };
        *d *= one_sided / (rate * window_power * segments as f64);
    }
    let df = rate / segment_len as f64;
    let frequency = (0..density.len()).map(|k| k as f64 * df).collect();
    Ok(Spectrum { frequency, density, segments })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        // Law: a PSD integrates to the variance. For a sine on an exact bin the Hann-windowed
        // estimate is exact up to rounding, so the tolerance is 1e-9 relative.
        #[test]
        fn psd_integrates_to_variance_of_a_sine(bin in 3usize..100, amplitude in 0.01f64..10.0) {
            let n = 1024;
            let step = 0.05;
            let f = bin as f64 / (n as f64 * step);
            let x: Vec<f64> = (0..4 * n).map(|k| amplitude * (2.0 * std::f64::consts::PI * f * k as f64 * step).sin()).collect();
            let s = welch(&x, step, n).unwrap();
            let df = s.frequency[1];
            let power: f64 = s.density.iter().sum::<f64>() * df;
            let variance = amplitude * amplitude / 2.0;
            prop_assert!((power - variance).abs() <= 1e-9 * variance, "power {power} variance {variance}");
        }
    }
}
