//! Butterworth filters of any order (1..=32), low and high pass, analog and digital.
//!
//! Analog prototype poles `p_k = exp(i pi (2k + n - 1) / (2n))`, `k = 1..n`, all in the left
//! half plane. With `wc = 2 pi fc`:
//! - low pass:  `H(s) = wc^n / prod(s - wc p_k)`
//! - high pass: `H(s) = s^n  / prod(s - wc p_k)` (the prototype's `s -> wc / s`; the pole set
//!   maps onto itself because `1 / p_k = conj(p_k)` and `prod(-p_k) = 1`).
//!
//! Digital designs use the bilinear transform `s = 2 fs (z - 1) / (z + 1)` with the cut-off
//! pre-warped (`wa = 2 fs tan(pi fc / fs)`) so the -3 dB point lands exactly on `fc`, and are
//! returned as second-order sections: a 9th-order high pass at 0.1 Hz sampled at 512 Hz has its
//! poles within 1e-3 of z = 1, where a single transfer-function polynomial loses every digit.

use crate::SignalError;
use serde::Serialize;
use std::f64::consts::PI;

/// Which side of the cut-off passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    /// Passes below the cut-off.
    Low,
    /// Passes above the cut-off.
    High,
}

/// An analog transfer function `N(s) / D(s)`, coefficients highest power first, `D` monic.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Butterworth {
    /// Numerator coefficients, highest power of `s` first (same length as the denominator).
    pub numerator: Vec<f64>,
    /// Denominator coefficients, highest power of `s` first, leading coefficient 1.
    pub denominator: Vec<f64>,
}

/// One biquad `(b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Section {
    /// Numerator `[b0, b1, b2]`.
    pub b: [f64; 3],
    /// Denominator `[a1, a2]` (`a0 = 1`).
    pub a: [f64; 2],
}

/// A digital filter as a cascade of second-order sections.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sos {
    /// The sections, applied in order.
    pub sections: Vec<Section>,
    /// Order of the design (number of poles).
    pub order: usize,
    /// Cut-off, Hz.
    pub cutoff_hz: f64,
    /// Sample rate, Hz.
    pub rate_hz: f64,
}

/// Largest order accepted.
pub const MAX_ORDER: usize = 32;

fn check_order(order: usize) -> Result<(), SignalError> {
    if order == 0 || order > MAX_ORDER {
        return Err(SignalError::InvalidOrder { order });
    }
    Ok(())
}

fn check_cutoff(cutoff_hz: f64) -> Result<(), SignalError> {
    if !(cutoff_hz.is_finite() && cutoff_hz > 0.0) {
        return Err(SignalError::InvalidCutoff { cutoff_hz, reason: "it must be positive and finite" });
    }
    Ok(())
}

/// Normalised prototype poles (re, im), `|p| = 1`, left half plane.
fn prototype_poles(order: usize) -> Vec<(f64, f64)> {
    (1..=order)
        .map(|k| {
            let angle = PI * (2 * k + order - 1) as f64 / (2 * order) as f64;
            (angle.cos(), angle.sin())
        })
        .collect()
}

/// Expands `prod(s - r_k)` for a conjugate-closed root set; returns real coefficients, highest
/// power first.
fn expand_roots(roots: &[(f64, f64)]) -> Vec<f64> {
    let mut coefficients: Vec<(f64, f64)> = vec![(1.0, 0.0)];
    for &(re, im) in roots {
        let mut next = vec![(0.0, 0.0); coefficients.len() + 1];
        for (i, &(cr, ci)) in coefficients.iter().enumerate() {
            next[i].0 += cr;
            next[i].1 += ci;
            // - r * c
            next[i + 1].0 -= re * cr - im * ci;
            next[i + 1].1 -= re * ci + im * cr;
        }
        coefficients = next;
    }
    coefficients.into_iter().map(|(re, _)| re).collect()
}

/// Analog Butterworth low pass with cut-off `cutoff_hz`.
///
/// # Errors
/// Order outside 1..=32, cut-off not positive and finite.
pub fn analog_lowpass(order: usize, cutoff_hz: f64) -> Result<Butterworth, SignalError> {
    analog(order, cutoff_hz, Pass::Low)
}

/// Analog Butterworth high pass with cut-off `cutoff_hz` (thesis eqs. 6.1, 6.2).
///
/// # Errors
/// Order outside 1..=32, cut-off not positive and finite.
pub fn analog_highpass(order: usize, cutoff_hz: f64) -> Result<Butterworth, SignalError> {
    analog(order, cutoff_hz, Pass::High)
}

/// Analog Butterworth design.
///
/// # Errors
/// Order outside 1..=32, cut-off not positive and finite.
pub fn analog(order: usize, cutoff_hz: f64, pass: Pass) -> Result<Butterworth, SignalError> {
    check_order(order)?;
    check_cutoff(cutoff_hz)?;
    let wc = 2.0 * PI * cutoff_hz;
    let poles: Vec<(f64, f64)> = prototype_poles(order).into_iter().map(|(re, im)| (wc * re, wc * im)).collect();
    let denominator = expand_roots(&poles);
    let mut numerator = vec![0.0; order + 1];
    match pass {
        Pass::Low => numerator[order] = wc.powi(order as i32),
        Pass::High => numerator[0] = 1.0,
    }
    Ok(Butterworth { numerator, denominator })
}

/// Digital Butterworth design by the bilinear transform with pre-warping, as second-order
/// sections (a first-order section last for odd orders).
///
/// # Errors
/// Order outside 1..=32; cut-off not positive, finite and below Nyquist; rate not positive.
pub fn digital(order: usize, cutoff_hz: f64, rate_hz: f64, pass: Pass) -> Result<Sos, SignalError> {
    check_order(order)?;
    check_cutoff(cutoff_hz)?;
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(SignalError::InvalidStep { step: 1.0 / rate_hz });
    }
    if cutoff_hz >= 0.5 * rate_hz {
        return Err(SignalError::InvalidCutoff { cutoff_hz, reason: "it must lie below the Nyquist frequency (half the sample rate)" });
    }
    let k = 2.0 * rate_hz;
    let warped = k * (PI * cutoff_hz / rate_hz).tan();
    let poles = prototype_poles(order);
    let mut sections = Vec::with_capacity(order.div_ceil(2));
    // Conjugate pairs: prototype poles k and n+1-k are conjugates; take the upper ones.
    for &(re, im) in poles.iter().filter(|p| p.1 > 1e-12) {
        let (pr, pi) = (warped * re, warped * im);
        // z = (k + p) / (k - p) for the pole p = pr + i pi
        let (nr, ni) = (k + pr, pi);
        let (dr, di) = (k - pr, -pi);
        let den = dr * dr + di * di;
        let (zr, zi) = ((nr * dr + ni * di) / den, (ni * dr - nr * di) / den);
        let a1 = -2.0 * zr;
        let a2 = zr * zr + zi * zi;
        let b = match pass {
            Pass::Low => [1.0, 2.0, 1.0],
            Pass::High => [1.0, -2.0, 1.0],
        };
        sections.push(normalise(Section { b, a: [a1, a2] }, pass));
    }
    if order % 2 == 1 {
        let p = -warped;
        let z = (k + p) / (k - p);
        let b = match pass {
            Pass::Low => [1.0, 1.0, 0.0],
            Pass::High => [1.0, -1.0, 0.0],
        };
        sections.push(normalise(Section { b, a: [-z, 0.0] }, pass));
    }
    Ok(Sos { sections, order, cutoff_hz, rate_hz })
}

/// Scales a section to unit gain in its pass band (z = 1 for low pass, z = -1 for high pass).
fn normalise(mut section: Section, pass: Pass) -> Section {
    let z: f64 = match pass {
        Pass::Low => 1.0,
        Pass::High => -1.0,
    };
    let numerator = section.b[0] + section.b[1] * z + section.b[2] * z * z;
    let denominator = 1.0 + section.a[0] * z + section.a[1] * z * z;
    let gain = denominator / numerator;
    for b in &mut section.b {
        *b *= gain;
    }
    section
}

impl Butterworth {
    /// Frequency response `(magnitude, phase_rad)` at `frequency_hz`.
    pub fn response(&self, frequency_hz: f64) -> (f64, f64) {
        let w = 2.0 * PI * frequency_hz;
        let eval = |c: &[f64]| {
            // Horner in s = i w
            let (mut re, mut im) = (0.0, 0.0);
            for &coefficient in c {
                let (r, i) = (-im * w, re * w);
                re = r + coefficient;
                im = i;
            }
            (re, im)
        };
        let (nr, ni) = eval(&self.numerator);
        let (dr, di) = eval(&self.denominator);
        let magnitude = (nr.hypot(ni)) / (dr.hypot(di));
        (magnitude, ni.atan2(nr) - di.atan2(dr))
    }
}

impl Sos {
    /// Time constant of the slowest-decaying pole, s: `1 / (wc sin(pi / 2n))` for a Butterworth
    /// (the analog prototype's pole nearest the imaginary axis).
    pub fn slowest_time_constant_s(&self) -> f64 {
        let wc = 2.0 * PI * self.cutoff_hz;
        1.0 / (wc * (PI / (2 * self.order) as f64).sin())
    }

    /// Magnitude of the digital response at `frequency_hz`.
    pub fn magnitude(&self, frequency_hz: f64) -> f64 {
        let w = 2.0 * PI * frequency_hz / self.rate_hz;
        let (c1, s1, c2, s2) = (w.cos(), -w.sin(), (2.0 * w).cos(), -(2.0 * w).sin());
        self.sections.iter().fold(1.0, |gain, s| {
            let nr = s.b[0] + s.b[1] * c1 + s.b[2] * c2;
            let ni = s.b[1] * s1 + s.b[2] * s2;
            let dr = 1.0 + s.a[0] * c1 + s.a[1] * c2;
            let di = s.a[0] * s1 + s.a[1] * s2;
            gain * nr.hypot(ni) / dr.hypot(di)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Thesis eq. 6.1 (0.3 Hz) and 6.2 (0.1 Hz), printed to four significant digits: the
    /// tolerance is half a unit in the last printed digit.
    #[test]
    fn reproduces_thesis_equations_6_1_and_6_2() {
        let eq_6_1: [f64; 10] = [1.0, 10.86, 58.92, 208.7, 530.0, 999.1, 1398.0, 1402.0, 917.8, 300.4];
        let eq_6_2: [f64; 10] = [1.0, 3.618, 6.546, 7.73, 6.544, 4.112, 1.917, 0.641, 0.1399, 0.01526];
        for (cutoff, printed) in [(0.3, eq_6_1), (0.1, eq_6_2)] {
            let filter = analog_highpass(9, cutoff).unwrap();
            for (got, want) in filter.denominator.iter().zip(printed) {
                let digits = 4.0 - want.abs().log10().floor() - 1.0;
                let half_unit = 0.5 * 10f64.powf(-digits);
                assert!((got - want).abs() <= half_unit, "fc {cutoff}: got {got}, printed {want}, tolerance {half_unit}");
            }
            assert_eq!(filter.numerator[0], 1.0);
        }
    }

    /// Butterworth law: |H| = 1/sqrt(1 + (f/fc)^(2n)) (low pass), -3 dB at fc.
    #[test]
    fn analog_magnitude_law() {
        for order in 1..=12 {
            let lp = analog_lowpass(order, 2.0).unwrap();
            let hp = analog_highpass(order, 2.0).unwrap();
            for f in [0.1, 1.0, 2.0, 3.0, 10.0] {
                let r: f64 = f / 2.0;
                let want_lp = 1.0 / (1.0 + r.powi(2 * order as i32)).sqrt();
                let want_hp = 1.0 / (1.0 + r.powi(-2 * order as i32)).sqrt();
                assert!((lp.response(f).0 - want_lp).abs() < 1e-9, "order {order} f {f}");
                assert!((hp.response(f).0 - want_hp).abs() < 1e-9, "order {order} f {f}");
            }
        }
    }

    /// Pre-warped bilinear: exactly -3 dB at the cut-off, unit gain in the pass band.
    #[test]
    fn digital_cutoff_is_minus_3_db() {
        for order in [1, 2, 5, 9] {
            for pass in [Pass::Low, Pass::High] {
                let sos = digital(order, 0.3, 512.0, pass).unwrap();
                assert!((sos.magnitude(0.3) - 0.5f64.sqrt()).abs() < 1e-9, "order {order} {pass:?}: {}", sos.magnitude(0.3));
                let pass_f = if pass == Pass::Low { 3e-4 } else { 150.0 };
                // order 1 is the least flat: 1 - |H| ~ (3e-4/0.3)^2 / 2 = 5e-7
                assert!((sos.magnitude(pass_f) - 1.0).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn rejects_bad_designs() {
        assert!(matches!(analog_highpass(0, 1.0), Err(SignalError::InvalidOrder { .. })));
        assert!(matches!(analog_highpass(3, -1.0), Err(SignalError::InvalidCutoff { .. })));
        assert!(matches!(digital(3, 300.0, 512.0, Pass::Low), Err(SignalError::InvalidCutoff { .. })));
    }
}
