//! Zero-phase (forward-backward) filtering with second-order sections.
//!
//! The filter runs forwards, then backwards over the reversed result, so the phase cancels and
//! the magnitude is squared (a 9th-order Butterworth applied this way attenuates `1/sqrt(1 +
//! (fc/f)^36)` squared: -6 dB at `fc`).
//!
//! # Edge handling
//! Each end is extended by an odd reflection about its end sample (`2 x_0 - x_k`), which keeps
//! the value and the slope continuous, and each pass starts from the sections' steady state for
//! the first extended sample (as if the signal had been constant before). The extension is
//! `padding` samples long: by default ten time constants of the slowest pole
//! ([`Sos::slowest_time_constant_s`]), which leaves `e^-10 ~ 5e-5` of the start-up transient at
//! the first real sample, capped at `len - 1`. When the cap bites (records shorter than ten
//! time constants: 92 s for a 9th-order 0.1 Hz high pass) samples within a few time constants of
//! either end still carry edge transient. The reflection is smooth in value and slope but its
//! curvature jumps, which a high pass answers with a transient of relative size about
//! `(f_c / f)^2` of the signal's curvature content, decaying over a few slowest time constants
//! into the record: reports that compare filtered signals say so.

use crate::SignalError;
use crate::butterworth::{Section, Sos};

/// Time constants of the slowest pole in the default padding.
pub const PADDING_TIME_CONSTANTS: f64 = 10.0;

/// Default pad length in samples for `sos`, capped at `len - 1`.
pub fn default_padding(sos: &Sos, len: usize) -> usize {
    let wanted = (PADDING_TIME_CONSTANTS * sos.slowest_time_constant_s() * sos.rate_hz).ceil() as usize;
    wanted.min(len.saturating_sub(1))
}

/// Steady-state direct-form-II-transposed states of one section for a constant unit input.
fn steady_state(section: &Section) -> ([f64; 2], f64) {
    let gain = (section.b[0] + section.b[1] + section.b[2]) / (1.0 + section.a[0] + section.a[1]);
    let z2 = section.b[2] - section.a[1] * gain;
    let z1 = section.b[1] - section.a[0] * gain + z2;
    ([z1, z2], gain)
}

/// Runs the cascade over `x` in place, starting from the steady state for `x[0]`.
fn filter_in_place(sos: &Sos, x: &mut [f64]) {
    let Some(&first) = x.first() else { return };
    let mut level = first;
    for section in &sos.sections {
        let (unit_state, gain) = steady_state(section);
        let (mut z1, mut z2) = (unit_state[0] * level, unit_state[1] * level);
        let [b0, b1, b2] = section.b;
        let [a1, a2] = section.a;
        for v in x.iter_mut() {
            let input = *v;
            let output = b0 * input + z1;
            z1 = b1 * input - a1 * output + z2;
            z2 = b2 * input - a2 * output;
            *v = output;
        }
        level *= gain;
    }
}

/// Zero-phase filtering of `x` with `sos`, odd-reflection padding of `padding` samples.
///
/// # Errors
/// Fewer than 2 samples; a non-finite sample; `padding >= len`.
pub fn filtfilt(sos: &Sos, x: &[f64], padding: usize) -> Result<Vec<f64>, SignalError> {
    if x.len() < 2 {
        return Err(SignalError::TooShort { len: x.len(), needed: 2 });
    }
    crate::check_finite(x)?;
    if padding >= x.len() {
        return Err(SignalError::TooShort { len: x.len(), needed: padding + 1 });
    }
    let n = x.len();
    let mut extended = Vec::with_capacity(n + 2 * padding);
    extended.extend((1..=padding).rev().map(|k| 2.0 * x[0] - x[k]));
    extended.extend_from_slice(x);
    extended.extend((1..=padding).map(|k| 2.0 * x[n - 1] - x[n - 1 - k]));
    filter_in_place(sos, &mut extended);
    extended.reverse();
    filter_in_place(sos, &mut extended);
    extended.reverse();
    Ok(extended[padding..padding + n].to_vec())
}

/// Zero-phase filtering with [`default_padding`].
///
/// # Errors
/// As [`filtfilt`].
pub fn filtfilt_default(sos: &Sos, x: &[f64]) -> Result<Vec<f64>, SignalError> {
    filtfilt(sos, x, default_padding(sos, x.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::butterworth::{Pass, digital};

    /// A pass-band sine comes through a zero-phase high pass unchanged in phase and amplitude
    /// (|H|^2 at 4 fc for order 9: 1 - 4^-18 ~ 1); a DC offset is removed.
    #[test]
    fn highpass_keeps_passband_sine_in_phase_and_removes_offset() {
        let rate = 512.0;
        let sos = digital(9, 0.3, rate, Pass::High).unwrap();
        let f = 2.0;
        // 60 s plus one sample: both ends sit on a zero of the sine, where its curvature
        // vanishes, so the odd reflection is smooth to second order. (At an end with curvature
        // the reflection has a jump in x'', whose transient a 0.3 Hz high pass carries about
        // 15 s into the record at the 1e-5 level: the documented edge effect.)
        let x: Vec<f64> = (0..=(60.0 * rate) as usize).map(|k| 0.5 + (2.0 * std::f64::consts::PI * f * k as f64 / rate).sin()).collect();
        let y = filtfilt_default(&sos, &x).unwrap();
        // 15 s from the edges: padding (10 tau = 30 s) plus 15 s is 15 slowest time constants
        // (tau = 3.07 s), so the start-up transient is below e^-15 ~ 3e-7 of the amplitude;
        // the analytic pass-band error is 1 - |H(2 Hz)|^2 ~ 1.5e-15. Tolerance 1e-6.
        let interior = (15.0 * rate) as usize..x.len() - (15.0 * rate) as usize;
        let worst = interior.map(|k| (y[k] - (x[k] - 0.5)).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-6, "worst deviation {worst}");
    }

    /// A stop-band sine is removed.
    #[test]
    fn lowpass_removes_stopband_sine() {
        let rate = 512.0;
        let sos = digital(4, 5.0, rate, Pass::Low).unwrap();
        // 4097 samples: both ends on zeros of the sine (see the high-pass test)
        let x: Vec<f64> = (0..=4096).map(|k| (2.0 * std::f64::consts::PI * 100.0 * k as f64 / rate).sin()).collect();
        let y = filtfilt_default(&sos, &x).unwrap();
        let worst = y[512..3584].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // |H(100 Hz)|^2 = 1/(1+20^8) ~ 4e-11; tolerance 1e-6 leaves room for edge transients
        assert!(worst < 1e-6, "worst {worst}");
    }

    #[test]
    fn rejects_short_and_non_finite() {
        let sos = digital(2, 1.0, 100.0, Pass::High).unwrap();
        assert!(filtfilt(&sos, &[1.0], 0).is_err());
        assert!(matches!(filtfilt(&sos, &[1.0, f64::NAN, 2.0], 1), Err(SignalError::NonFinite { index: 1, .. })));
    }
}
