//! International Roughness Index per ASTM E1926-08 (Sayers' golden-car quarter car).
//!
//! Golden car, per unit sprung mass: `k1 = kt/ms = 653 s^-2`, `k2 = ks/ms = 63.3 s^-2`,
//! `c = cs/ms = 6.0 s^-1`, `mu = mu/ms = 0.15`, driven at 80 km/h. States (in slope units,
//! because the input is the profile slope) `Z = [zs', zs'', zu', zu'']` with
//! `Z' = A Z + B s`:
//!
//! ```text
//! A = [[0, 1, 0, 0], [-k2, -c, k2, c], [0, 0, 0, 1], [k2/mu, c/mu, -(k1+k2)/mu, -c/mu]]
//! B = [0, 0, 0, k1/mu]
//! ```
//!
//! Steps (ASTM E1926 sections 8.2-8.4):
//! 1. Smoothing: the slope input at sample `i` is `s_i = (Y(x_i + B) - Y(x_i)) / B`, the
//!    moving average of the profile slope over the base length `B` = 250 mm. On a uniform grid
//!    with `dx < 250 mm`, `B = k dx` with `k = max(1, round(0.25 / dx))`, ASTM's integer
//!    moving average; with `dx >= 250 mm` no smoothing (`k = 1`). On a non-uniform grid `Y` is
//!    the linear interpolant and `B = 0.25 m` exactly.
//! 2. Initialisation: `Z1 = Z3 = (Y(x_0 + 11 m) - Y(x_0)) / 11 m`, `Z2 = Z4 = 0`.
//! 3. For each interval `[x_i, x_{i+1}]`, `Z <- ST Z + PR s_i` with `ST = exp(A dt)`,
//!    `PR = A^-1 (ST - I) B`, `dt = (x_{i+1} - x_i) / V` (the slope held over the interval).
//! 4. The rectified suspension slope `|Z3 - Z1|` after each step, weighted by the step length,
//!    summed and divided by the distance: m/m, reported as m/km (x 1000).
//!
//! Segments: the filter runs continuously over the whole profile from its first sample;
//! segment `j` accumulates the steps ending in `[x_0 + j L, x_0 + (j + 1) L)`. A last partial
//! segment is reported with its real end.

use crate::{Profile, RoadError, check_positive};
use nalgebra::{Matrix4, Vector4};
use serde::Serialize;

/// Golden car `kt / ms`, s^-2 (ASTM E1926).
pub const K1: f64 = 653.0;
/// Golden car `ks / ms`, s^-2.
pub const K2: f64 = 63.3;
/// Golden car `cs / ms`, s^-1.
pub const C: f64 = 6.0;
/// Golden car `mu / ms`.
pub const MU: f64 = 0.15;
/// Simulated speed, m/s (80 km/h).
pub const SPEED_MPS: f64 = 80.0 / 3.6;
/// Moving-average base length, m.
pub const BASE_LENGTH_M: f64 = 0.25;
/// Initialisation length, m.
pub const INITIALISATION_M: f64 = 11.0;

/// One segment's IRI.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Segment {
    /// Start, m.
    pub start_m: f64,
    /// End, m.
    pub end_m: f64,
    /// IRI, m/km.
    pub iri_m_per_km: f64,
}

/// IRI of a profile.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Iri {
    /// Overall IRI, m/km.
    pub iri_m_per_km: f64,
    /// Per segment, when a segment length was asked for.
    pub segments: Vec<Segment>,
    /// Length evaluated, m (the profile less the final base length).
    pub evaluated_length_m: f64,
}

/// The golden car's continuous state matrix and input vector.
pub fn golden_car() -> (Matrix4<f64>, Vector4<f64>) {
    let a = Matrix4::new(
        0.0,
        1.0,
        0.0,
        0.0, //
        -K2,
        -C,
        K2,
        C, //
        0.0,
        0.0,
        0.0,
        1.0, //
        K2 / MU,
        C / MU,
        -(K1 + K2) / MU,
        -C / MU,
    );
    (a, Vector4::new(0.0, 0.0, 0.0, K1 / MU))
}

/// Exact zero-order-hold discretisation of the golden car over `dt` seconds.
fn transition(dt: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let (a, b) = golden_car();
    let st = (a * dt).exp();
    // A is invertible (det = k1 k2 / mu != 0)
    let a_inv = a.try_inverse().unwrap_or_else(Matrix4::zeros);
    let pr = a_inv * (st - Matrix4::identity()) * b;
    (st, pr)
}

/// IRI of `profile`, overall and per `segment_m` (if given).
///
/// # Errors
/// A profile shorter than 11.25 m (initialisation plus base length); a non-positive segment.
pub fn iri(profile: &Profile, segment_m: Option<f64>) -> Result<Iri, RoadError> {
    if let Some(s) = segment_m {
        check_positive("segment_m", s)?;
    }
    let x = &profile.distance_m;
    let n = x.len();
    if profile.length_m() < INITIALISATION_M + BASE_LENGTH_M {
        return Err(RoadError::InvalidProfile(format!(
            "{:.2} m is too short for the IRI: ASTM E1926 needs at least 11.25 m (11 m initialisation + 250 mm base)",
            profile.length_m()
        )));
    }
    let uniform = profile.uniform_step_m();
    // Smoothed slope input per sample, and the number of usable samples.
    let (slopes, usable): (Vec<f64>, usize) = match uniform {
        Some(dx) => {
            let k = if dx < BASE_LENGTH_M { ((BASE_LENGTH_M / dx).round() as usize).max(1) } else { 1 };
            let usable = n - k;
            let y = &profile.elevation_m;
            ((0..usable).map(|i| (y[i + k] - y[i]) / (x[i + k] - x[i])).collect(), usable)
        }
        None => {
            let end = x[n - 1] - BASE_LENGTH_M;
            let usable = x.partition_point(|&d| d <= end);
            (
                (0..usable).map(|i| (profile.elevation_at(x[i] + BASE_LENGTH_M) - profile.elevation_at(x[i])) / BASE_LENGTH_M).collect(),
                usable,
            )
        }
    };
    let x0 = x[0];
    let initial_slope = (profile.elevation_at(x0 + INITIALISATION_M) - profile.elevation_at(x0)) / INITIALISATION_M;
    let mut z = Vector4::new(initial_slope, 0.0, initial_slope, 0.0);
    let mut cached: Option<(f64, Matrix4<f64>, Vector4<f64>)> = None;
    let mut total = 0.0;
    let mut segments: Vec<Segment> = Vec::new();
    let mut segment_sum = 0.0;
    let mut segment_index = 0usize;
    let evaluated_end = x[usable - 1];
    for i in 0..usable - 1 {
        let dx = x[i + 1] - x[i];
        let (st, pr) = match cached {
            // reuse the discretisation while the interval is the same to 1e-9 relative
            Some((cdx, st, pr)) if (cdx - dx).abs() <= 1e-9 * dx => (st, pr),
            _ => {
                let (st, pr) = transition(dx / SPEED_MPS);
                cached = Some((dx, st, pr));
                (st, pr)
            }
        };
        z = st * z + pr * slopes[i];
        let contribution = (z[2] - z[0]).abs() * dx;
        total += contribution;
        if let Some(length) = segment_m {
            let index = ((x[i + 1] - x0) / length * (1.0 - 1e-12)).floor() as usize;
            while index > segment_index {
                let start = x0 + segment_index as f64 * length;
                segments.push(Segment { start_m: start, end_m: start + length, iri_m_per_km: 1000.0 * segment_sum / length });
                segment_sum = 0.0;
                segment_index += 1;
            }
            segment_sum += contribution;
        }
    }
    if let Some(length) = segment_m {
        let start = x0 + segment_index as f64 * length;
        let end = evaluated_end.min(start + length);
        if end - start > 1e-9 * length {
            segments.push(Segment { start_m: start, end_m: end, iri_m_per_km: 1000.0 * segment_sum / (end - start) });
        }
    }
    let evaluated_length_m = evaluated_end - x0;
    Ok(Iri { iri_m_per_km: 1000.0 * total / evaluated_length_m, segments, evaluated_length_m })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Closed-form steady-state amplitude of the golden car's suspension slope `Z3 - Z1` for a
    /// unit-amplitude slope input at angular frequency `w`, solved from the two force balances
    /// (independent of the state-space and matrix exponential code):
    /// `(-w^2 + i w c + k2) zs - (i w c + k2) zu = 0`,
    /// `-(i w c + k2) zs + (-mu w^2 + i w c + k2 + k1) zu = k1`.
    fn golden_relative_gain(w: f64) -> f64 {
        let (ar, ai) = (-w * w + K2, w * C);
        let (br, bi) = (-K2, -w * C);
        let (dr, di) = (-MU * w * w + K2 + K1, w * C);
        // det = a d - b^2
        let det_r = ar * dr - ai * di - (br * br - bi * bi);
        let det_i = ar * di + ai * dr - 2.0 * br * bi;
        // zs = -b k1 / det, zu = a k1 / det  ->  zu - zs = (a + b) k1 / det
        let (nr, ni) = ((ar + br) * K1, (ai + bi) * K1);
        (nr * nr + ni * ni).sqrt() / (det_r * det_r + det_i * det_i).sqrt()
    }

    /// Analytic IRI of a sinusoid `a sin(2 pi x / L)`: slope amplitude `2 pi a / L`, attenuated
    /// by the 250 mm moving average `sinc(pi B / L)`, times the golden car's gain at
    /// `w = 2 pi V / L`; the mean of a rectified sine is `2 / pi` of its amplitude.
    fn analytic_iri(a: f64, wavelength: f64, base: f64) -> f64 {
        let slope = 2.0 * PI * a / wavelength;
        let arg = PI * base / wavelength;
        let smoothing = arg.sin() / arg;
        1000.0 * (2.0 / PI) * slope * smoothing * golden_relative_gain(2.0 * PI * SPEED_MPS / wavelength)
    }

    /// Segments far from the start (transients decay with the body mode's 0.33 s, 7 m) and
    /// holding whole half-wavelengths match the analytic IRI. Tolerance 2e-4 relative: the
    /// linear interpolation of a sampled sine and the held slope differ from the continuous
    /// sine by `(2 pi dx / L)^2 / 8`, 2e-5 at L = 1 m and dx = 5 mm, and the rectified mean by
    /// the same order.
    #[test]
    fn sinusoid_segments_match_analytic_iri() {
        for wavelength in [1.0, 2.5, 5.0, 10.0, 20.0, 25.0] {
            let dx = 0.005;
            let a = 0.002;
            let profile =
                Profile::uniform(0.0, dx, (0..=(400.0 / dx) as usize).map(|k| a * (2.0 * PI * k as f64 * dx / wavelength).sin()).collect())
                    .unwrap();
            let result = iri(&profile, Some(100.0)).unwrap();
            let want = analytic_iri(a, wavelength, 0.25);
            for segment in &result.segments[1..3] {
                let rel = segment.iri_m_per_km / want - 1.0;
                assert!(rel.abs() < 2e-4, "L {wavelength}: segment {:?} vs analytic {want} (rel {rel:e})", segment);
            }
        }
    }

    /// Non-uniform sampling of the same sinusoid gives the same IRI (the smoothing there uses
    /// the exact 250 mm base on the interpolant). Tolerance 2e-3: the grid alternates 4 and 6
    /// mm, so linear interpolation errors are up to (2 pi 6mm / L)^2 / 8.
    #[test]
    fn non_uniform_sampling_agrees() {
        let wavelength = 5.0;
        let a = 0.002;
        let mut x = Vec::new();
        let mut d = 0.0;
        let mut k = 0;
        while d <= 400.0 {
            x.push(d);
            d += if k % 2 == 0 { 0.004 } else { 0.006 };
            k += 1;
        }
        let y = x.iter().map(|&d| a * (2.0 * PI * d / wavelength).sin()).collect();
        let profile = Profile::new(x, y).unwrap();
        assert!(profile.uniform_step_m().is_none());
        let result = iri(&profile, Some(100.0)).unwrap();
        let want = analytic_iri(a, wavelength, 0.25);
        let rel = result.segments[2].iri_m_per_km / want - 1.0;
        assert!(rel.abs() < 2e-3, "{:?} vs {want}", result.segments[2]);
    }

    /// A flat and a constant-grade road have IRI 0 (the initialisation matches the grade).
    #[test]
    fn grade_has_zero_iri() {
        let profile = Profile::uniform(0.0, 0.25, (0..400).map(|k| 0.03 * k as f64 * 0.25).collect()).unwrap();
        let result = iri(&profile, Some(20.0)).unwrap();
        assert!(result.iri_m_per_km.abs() < 1e-9, "{result:?}");
    }

    #[test]
    fn short_profile_refused() {
        let profile = Profile::uniform(0.0, 0.25, vec![0.0; 40]).unwrap();
        assert!(iri(&profile, None).is_err());
    }
}
