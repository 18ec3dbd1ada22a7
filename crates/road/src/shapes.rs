//! Deterministic road shapes: isolated 1-cos bump, ramp, sine, repeated rectangular planks.

use crate::{Profile, RoadError, check_positive};
use std::f64::consts::PI;

/// A deterministic shape on an otherwise flat road (elevation 0 before it starts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// `z = h/2 (1 - cos(2 pi (x - start) / length))` on `[start, start + length]`.
    Bump {
        /// Peak height, m (negative for a pothole).
        height_m: f64,
        /// Base length, m.
        length_m: f64,
        /// Start distance, m.
        start_m: f64,
    },
    /// Linear rise from 0 to `height` over `[start, start + length]`, then level.
    Ramp {
        /// Final height, m.
        height_m: f64,
        /// Rise length, m.
        length_m: f64,
        /// Start distance, m.
        start_m: f64,
    },
    /// `z = a sin(2 pi (x - start) / wavelength)` from `start` on.
    Sine {
        /// Amplitude, m.
        amplitude_m: f64,
        /// Wavelength, m.
        wavelength_m: f64,
        /// Start distance, m.
        start_m: f64,
    },
    /// `count` rectangular planks of `height` and `length`, one every `pitch` from `start`.
    Planks {
        /// Plank height, m.
        height_m: f64,
        /// Plank length along the road, m.
        length_m: f64,
        /// Distance from one plank's start to the next, m (at least the plank length).
        pitch_m: f64,
        /// Start of the first plank, m.
        start_m: f64,
        /// Number of planks.
        count: usize,
    },
}

impl Shape {
    /// Checks the shape's parameters.
    ///
    /// # Errors
    /// Non-finite values, non-positive lengths, a plank pitch shorter than the plank.
    pub fn check(&self) -> Result<(), RoadError> {
        let finite = |name: &'static str, v: f64| {
            if v.is_finite() { Ok(()) } else { Err(RoadError::InvalidParameter { name, value: v, expected: "a finite number" }) }
        };
        match *self {
            Shape::Bump { height_m, length_m, start_m } | Shape::Ramp { height_m, length_m, start_m } => {
                finite("height_m", height_m)?;
                finite("start_m", start_m)?;
                check_positive("length_m", length_m)?;
            }
            Shape::Sine { amplitude_m, wavelength_m, start_m } => {
                finite("amplitude_m", amplitude_m)?;
                finite("start_m", start_m)?;
                check_positive("wavelength_m", wavelength_m)?;
            }
            Shape::Planks { height_m, length_m, pitch_m, start_m, count } => {
                finite("height_m", height_m)?;
                finite("start_m", start_m)?;
                check_positive("length_m", length_m)?;
                check_positive("pitch_m", pitch_m)?;
                if pitch_m < length_m {
                    return Err(RoadError::InvalidParameter { name: "pitch_m", value: pitch_m, expected: "at least the plank length" });
                }
                if count == 0 {
                    return Err(RoadError::InvalidParameter { name: "count", value: 0.0, expected: "at least one plank" });
                }
            }
        }
        Ok(())
    }

    /// Elevation at distance `x`, m.
    pub fn elevation_at(&self, x: f64) -> f64 {
        match *self {
            Shape::Bump { height_m, length_m, start_m } => {
                let s = x - start_m;
                if (0.0..=length_m).contains(&s) { 0.5 * height_m * (1.0 - (2.0 * PI * s / length_m).cos()) } else { 0.0 }
            }
            Shape::Ramp { height_m, length_m, start_m } => height_m * ((x - start_m) / length_m).clamp(0.0, 1.0),
            Shape::Sine { amplitude_m, wavelength_m, start_m } => {
                if x < start_m {
                    0.0
                } else {
                    amplitude_m * (2.0 * PI * (x - start_m) / wavelength_m).sin()
                }
            }
            Shape::Planks { height_m, length_m, pitch_m, start_m, count } => {
                let s = x - start_m;
                if s < 0.0 {
                    return 0.0;
                }
                let index = (s / pitch_m).floor();
                if index < count as f64 && s - index * pitch_m < length_m { height_m } else { 0.0 }
            }
        }
    }

    /// The shape sampled every `step_m` over `[0, length_m]`.
    ///
    /// # Errors
    /// As [`Shape::check`]; non-positive length or step.
    pub fn generate(&self, length_m: f64, step_m: f64) -> Result<Profile, RoadError> {
        self.check()?;
        check_positive("length_m", length_m)?;
        check_positive("step_m", step_m)?;
        let samples = crate::profile::grid_samples(length_m, step_m)?;
        Profile::uniform(0.0, step_m, (0..samples).map(|k| self.elevation_at(k as f64 * step_m)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid beyond the samples a timed road may hold is refused before it is allocated, by
    /// the shapes and the ISO generator alike.
    #[test]
    fn grids_beyond_the_sample_limit_are_refused() {
        let bump = Shape::Bump { height_m: 0.05, length_m: 0.5, start_m: 5.0 };
        let e = bump.generate(1e12, 0.02).unwrap_err().to_string();
        assert!(e.contains("more than 268435456"), "{e}");
        let iso = crate::iso8608::IsoRoad::for_gd_n0(256e-6, 1);
        assert!(iso.generate(1e9, 0.02).unwrap_err().to_string().contains("more than 268435456"));
    }

    #[test]
    fn bump_peak_and_support() {
        let bump = Shape::Bump { height_m: 0.05, length_m: 0.5, start_m: 5.0 };
        assert_eq!(bump.elevation_at(4.99), 0.0);
        assert!((bump.elevation_at(5.25) - 0.05).abs() < 1e-15);
        assert_eq!(bump.elevation_at(5.51), 0.0);
    }

    #[test]
    fn planks_repeat() {
        let planks = Shape::Planks { height_m: 0.02, length_m: 0.2, pitch_m: 1.0, start_m: 1.0, count: 3 };
        assert_eq!(planks.elevation_at(1.1), 0.02);
        assert_eq!(planks.elevation_at(1.5), 0.0);
        assert_eq!(planks.elevation_at(3.1), 0.02);
        assert_eq!(planks.elevation_at(4.1), 0.0);
        assert!(Shape::Planks { height_m: 0.02, length_m: 2.0, pitch_m: 1.0, start_m: 0.0, count: 1 }.check().is_err());
    }
}
