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
    let cross = cross_welch(&[x], step, segment_len)?;
    Ok(Spectrum { density: cross.density.iter().map(|m| m[0].re).collect(), frequency: cross.frequency, segments: cross.segments })
}

/// One-sided cross-spectral density matrices of several channels on a uniform grid.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossSpectrum {
    /// Frequencies, from 0 to Nyquist, in cycles per unit of the sample interval.
    pub frequency: Vec<f64>,
    /// Per frequency, the `channels x channels` matrix `G_ij` row-major: `G_ii` is channel
    /// `i`'s [`welch`] density, `G_ij = conj(G_ji)`.
    pub density: Vec<Vec<realfft::num_complex::Complex<f64>>>,
    /// Channels.
    pub channels: usize,
    /// Number of segments averaged.
    pub segments: usize,
}

/// Welch cross-spectral densities of `channels` (each sampled every `step`, equal lengths)
/// with segments of `segment_len` samples, half overlapping, as [`welch`] scales them:
/// `G_ij = 2 X_i conj(X_j) / (fs sum w^2)`, averaged.
///
/// # Errors
/// No channel, channels of different lengths, or as [`welch`].
pub fn cross_welch(channels: &[&[f64]], step: f64, segment_len: usize) -> Result<CrossSpectrum, SignalError> {
    if !(step.is_finite() && step > 0.0) {
        return Err(SignalError::InvalidStep { step });
    }
    let Some(first) = channels.first() else { return Err(SignalError::TooShort { len: 0, needed: 8 }) };
    let len = first.len();
    if let Some(other) = channels.iter().find(|c| c.len() != len) {
        return Err(SignalError::TooShort { len: other.len().min(len), needed: other.len().max(len) });
    }
    for c in channels {
        crate::check_finite(c)?;
    }
    let segment_len = segment_len.min(len);
    if segment_len < 8 {
        return Err(SignalError::TooShort { len, needed: 8 });
    }
    let l = channels.len();
    let hop = segment_len / 2;
    let window: Vec<f64> =
        (0..segment_len).map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / segment_len as f64).cos()).collect();
    let window_power: f64 = window.iter().map(|w| w * w).sum();
    let rate = 1.0 / step;
    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(segment_len);
    let mut input = fft.make_input_vec();
    let mut spectra: Vec<Vec<realfft::num_complex::Complex<f64>>> = (0..l).map(|_| fft.make_output_vec()).collect();
    let bins = segment_len / 2 + 1;
    let zero = realfft::num_complex::Complex::new(0.0, 0.0);
    let mut density = vec![vec![zero; l * l]; bins];
    let mut segments = 0;
    let mut start = 0;
    while start + segment_len <= len {
        for (c, out) in channels.iter().zip(spectra.iter_mut()) {
            let segment = &c[start..start + segment_len];
            let mean = segment.iter().sum::<f64>() / segment_len as f64;
            for ((slot, &v), &w) in input.iter_mut().zip(segment).zip(&window) {
                *slot = (v - mean) * w;
            }
            fft.process(&mut input, out).map_err(|_| SignalError::TooShort { len: segment_len, needed: segment_len })?;
        }
        for (k, matrix) in density.iter_mut().enumerate() {
            for i in 0..l {
                for j in 0..l {
                    matrix[i * l + j] += spectra[i][k] * spectra[j][k].conj();
                }
            }
        }
        segments += 1;
        start += hop.max(1);
    }
    let last = bins - 1;
    for (k, matrix) in density.iter_mut().enumerate() {
        let one_sided = if k == 0 || (segment_len.is_multiple_of(2) && k == last) { 1.0 } else { 2.0 };
        for v in matrix.iter_mut() {
            *v *= one_sided / (rate * window_power * segments as f64);
        }
    }
    let df = rate / segment_len as f64;
    let frequency = (0..bins).map(|k| k as f64 * df).collect();
    Ok(CrossSpectrum { frequency, density, channels: l, segments })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The cross spectrum is Hermitian with a real, non-negative diagonal, and a channel against
    /// a copy of itself delayed by one sample has the phase `2 pi f step` at a sine's bin.
    #[test]
    fn cross_spectrum_is_hermitian_and_carries_the_delay() {
        let x: Vec<f64> =
            (0..4096).map(|k| ((k as f64 * 0.37).sin() + (k as f64 * 0.011).cos() * 0.3) * (1.0 + 0.1 * (k % 7) as f64)).collect();
        let delayed: Vec<f64> = std::iter::once(0.0).chain(x.iter().copied()).take(x.len()).collect();
        let c = cross_welch(&[&x, &delayed], 0.01, 512).unwrap();
        for m in &c.density {
            let scale = m[0].re.abs().max(1e-300);
            assert!(m[0].im.abs() <= 1e-12 * scale && m[0].re >= 0.0 && m[3].re >= 0.0);
            assert!((m[1] - m[2].conj()).norm() <= 1e-12 * scale);
        }
        let k = (0.37 / (2.0 * std::f64::consts::PI) * 512.0).round() as usize;
        let phase = c.density[k][1].arg();
        let expected = 2.0 * std::f64::consts::PI * k as f64 / 512.0;
        assert!((phase - expected).abs() < 0.02, "phase {phase} vs {expected}");
        assert!(cross_welch(&[&x, &x[..100]], 0.01, 512).is_err());
    }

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
