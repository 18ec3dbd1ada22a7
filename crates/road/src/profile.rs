//! Elevation on a distance grid, and its image on a time grid at a constant speed.

use crate::{RoadError, check_positive};
use roadrec_signal::hold::interpolate_linear;

/// A longitudinal road profile: elevation (m, positive up) at strictly increasing distances
/// (m). Between samples the profile is linear (the hold convention of `docs/conventions.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Distance along the path, m, strictly increasing.
    pub distance_m: Vec<f64>,
    /// Elevation, m, positive up.
    pub elevation_m: Vec<f64>,
}

/// A profile driven at a constant speed, sampled on a uniform time grid.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedRoad {
    /// Time, s, `k / rate_hz`.
    pub time_s: Vec<f64>,
    /// Distance, m.
    pub distance_m: Vec<f64>,
    /// Elevation, m.
    pub elevation_m: Vec<f64>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
}

/// Relative tolerance on sample intervals for a grid to count as uniform: rounding of decimal
/// distances in files (six significant digits) stays well inside it.
pub const UNIFORM_TOLERANCE: f64 = 1e-4;

/// The most samples a timed road may hold (2^28: 6 GiB as three columns of f64, three days at
/// 1 kHz): a longer grid comes from a typo in a distance, not from a drive.
pub const MAX_TIME_SAMPLES: usize = 1 << 28;

impl Profile {
    /// A checked profile.
    ///
    /// # Errors
    /// Fewer than 2 samples, unequal lengths, non-finite values, distance not strictly
    /// increasing (the message names the sample).
    pub fn new(distance_m: Vec<f64>, elevation_m: Vec<f64>) -> Result<Self, RoadError> {
        if distance_m.len() != elevation_m.len() {
            return Err(RoadError::InvalidProfile(format!("{} distances but {} elevations", distance_m.len(), elevation_m.len())));
        }
        if distance_m.len() < 2 {
            return Err(RoadError::InvalidProfile(format!("{} samples: at least 2 are needed", distance_m.len())));
        }
        for (i, (&d, &z)) in distance_m.iter().zip(&elevation_m).enumerate() {
            if !d.is_finite() || !z.is_finite() {
                return Err(RoadError::InvalidProfile(format!("sample {i} is not finite (distance {d:?}, elevation {z:?})")));
            }
            if i > 0 && d <= distance_m[i - 1] {
                return Err(RoadError::InvalidProfile(format!(
                    "distance is not strictly increasing at sample {i} ({:?} then {d:?})",
                    distance_m[i - 1]
                )));
            }
        }
        let span = distance_m[distance_m.len() - 1] - distance_m[0];
        if !span.is_finite() {
            return Err(RoadError::InvalidProfile(format!(
                "the distances span from {:e} to {:e} m, more than a number can hold",
                distance_m[0],
                distance_m[distance_m.len() - 1]
            )));
        }
        Ok(Profile { distance_m, elevation_m })
    }

    /// A profile on the uniform grid `start_m + k step_m`.
    ///
    /// # Errors
    /// As [`Profile::new`]; a non-positive step.
    pub fn uniform(start_m: f64, step_m: f64, elevation_m: Vec<f64>) -> Result<Self, RoadError> {
        check_positive("step_m", step_m)?;
        let distance_m = (0..elevation_m.len()).map(|k| start_m + k as f64 * step_m).collect();
        Profile::new(distance_m, elevation_m)
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.distance_m.len()
    }

    /// Whether the profile has no samples (never true for a checked profile).
    pub fn is_empty(&self) -> bool {
        self.distance_m.is_empty()
    }

    /// Length from first to last sample, m.
    pub fn length_m(&self) -> f64 {
        self.distance_m[self.len() - 1] - self.distance_m[0]
    }

    /// The sample interval if the grid is uniform within `UNIFORM_TOLERANCE`.
    pub fn uniform_step_m(&self) -> Option<f64> {
        let step = self.length_m() / (self.len() - 1) as f64;
        let uniform = self.distance_m.windows(2).all(|w| ((w[1] - w[0]) - step).abs() <= UNIFORM_TOLERANCE * step);
        uniform.then_some(step)
    }

    /// Elevation at distance `d` (linear between samples, clamped outside).
    pub fn elevation_at(&self, d: f64) -> f64 {
        interpolate_linear(&self.distance_m, &self.elevation_m, d)
    }

    /// The profile resampled on a uniform grid of `step_m` from its first sample.
    ///
    /// # Errors
    /// A non-positive step, or one longer than the profile.
    pub fn resampled(&self, step_m: f64) -> Result<Profile, RoadError> {
        check_positive("step_m", step_m)?;
        let count = grid_samples(self.length_m(), step_m)?;
        if count < 2 {
            return Err(RoadError::InvalidParameter { name: "step_m", value: step_m, expected: "shorter than the profile" });
        }
        let start = self.distance_m[0];
        let elevation = (0..count).map(|k| self.elevation_at(start + k as f64 * step_m)).collect();
        Profile::uniform(start, step_m, elevation)
    }

    /// The profile with its least-squares straight line removed (grade and offset).
    pub fn detrended(&self) -> Profile {
        let n = self.len() as f64;
        let mean_d = self.distance_m.iter().sum::<f64>() / n;
        let mean_z = self.elevation_m.iter().sum::<f64>() / n;
        let (mut sdd, mut sdz) = (0.0, 0.0);
        for (&d, &z) in self.distance_m.iter().zip(&self.elevation_m) {
            sdd += (d - mean_d) * (d - mean_d);
            sdz += (d - mean_d) * (z - mean_z);
        }
        let slope = sdz / sdd;
        let elevation_m = self.distance_m.iter().zip(&self.elevation_m).map(|(&d, &z)| z - mean_z - slope * (d - mean_d)).collect();
        Profile { distance_m: self.distance_m.clone(), elevation_m }
    }

    /// The profile shifted so that its first elevation is 0 and its first distance is 0.
    pub fn starting_at_zero(&self) -> Profile {
        let (d0, z0) = (self.distance_m[0], self.elevation_m[0]);
        Profile {
            distance_m: self.distance_m.iter().map(|d| d - d0).collect(),
            elevation_m: self.elevation_m.iter().map(|z| z - z0).collect(),
        }
    }

    /// The profile driven at `speed_mps`, sampled at `rate_hz` from its first sample to its
    /// end (linear interpolation between profile samples).
    ///
    /// # Errors
    /// Non-positive speed or rate; fewer than 2 time samples.
    pub fn on_time_grid(&self, speed_mps: f64, rate_hz: f64) -> Result<TimedRoad, RoadError> {
        let count = time_grid_samples(self.length_m(), speed_mps, rate_hz)?;
        let d0 = self.distance_m[0];
        let time_s: Vec<f64> = (0..count).map(|k| k as f64 / rate_hz).collect();
        let distance_m: Vec<f64> = time_s.iter().map(|t| d0 + speed_mps * t).collect();
        let elevation_m = distance_m.iter().map(|&d| self.elevation_at(d)).collect();
        Ok(TimedRoad { time_s, distance_m, elevation_m, rate_hz, speed_mps })
    }
}

impl TimedRoad {
    /// The distance-domain profile of this road.
    ///
    /// # Errors
    /// Never for a road built by [`Profile::on_time_grid`].
    pub fn profile(&self) -> Result<Profile, RoadError> {
        Profile::new(self.distance_m.clone(), self.elevation_m.clone())
    }

    /// Builds a timed road from elevation samples at `rate_hz`, distance from `speed_mps`.
    ///
    /// # Errors
    /// Non-positive speed or rate; fewer than 2 samples.
    pub fn from_samples(elevation_m: Vec<f64>, speed_mps: f64, rate_hz: f64) -> Result<Self, RoadError> {
        check_positive("speed_mps", speed_mps)?;
        check_positive("rate_hz", rate_hz)?;
        if elevation_m.len() < 2 {
            return Err(RoadError::InvalidProfile("at least 2 samples are needed".into()));
        }
        let time_s: Vec<f64> = (0..elevation_m.len()).map(|k| k as f64 / rate_hz).collect();
        let distance_m = time_s.iter().map(|t| speed_mps * t).collect();
        Ok(TimedRoad { time_s, distance_m, elevation_m, rate_hz, speed_mps })
    }
}

/// Samples of a uniform grid of `step_m` over `length_m` from its start (at most
/// [`MAX_TIME_SAMPLES`] + 1, refused before anything is allocated: a generated road of 1e9 m
/// at 2 cm steps grew to 14 GB before).
///
/// # Errors
/// More than [`MAX_TIME_SAMPLES`] intervals.
pub(crate) fn grid_samples(length_m: f64, step_m: f64) -> Result<usize, RoadError> {
    let intervals = (length_m / step_m * (1.0 + 1e-12)).floor();
    if !(intervals <= MAX_TIME_SAMPLES as f64) {
        return Err(RoadError::InvalidProfile(format!(
            "{length_m:.6e} m at {step_m} m steps would be {intervals:.3e} samples, more than {MAX_TIME_SAMPLES}: check the distances for a typo, or give a shorter road or a longer step (a lower rate, a higher speed)"
        )));
    }
    Ok(intervals as usize + 1)
}

/// Samples of a road `length_m` long driven at `speed_mps` on a grid at `rate_hz` from its
/// start ([`Profile::on_time_grid`]).
///
/// # Errors
/// A non-positive speed or rate; more than [`MAX_TIME_SAMPLES`]; less than one sample.
pub(crate) fn time_grid_samples(length_m: f64, speed_mps: f64, rate_hz: f64) -> Result<usize, RoadError> {
    check_positive("speed_mps", speed_mps)?;
    check_positive("rate_hz", rate_hz)?;
    let duration = length_m / speed_mps;
    let intervals = (duration * rate_hz * (1.0 + 1e-12)).floor();
    if !(intervals <= MAX_TIME_SAMPLES as f64) {
        return Err(RoadError::InvalidProfile(format!(
            "{length_m:.6e} m at {speed_mps} m/s and {rate_hz} Hz would be {intervals:.3e} samples, more than the {MAX_TIME_SAMPLES} a timed road may hold: check the distances for a typo, or lower the rate"
        )));
    }
    let count = intervals as usize + 1;
    if count < 2 {
        return Err(RoadError::InvalidProfile(format!("{length_m:.3} m at {speed_mps} m/s lasts less than one sample at {rate_hz} Hz")));
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_non_increasing_distance() {
        let err = Profile::new(vec![0.0, 1.0, 1.0], vec![0.0; 3]).unwrap_err();
        assert!(err.to_string().contains("sample 2"), "{err}");
    }

    #[test]
    fn detrend_removes_a_line_exactly() {
        let p = Profile::uniform(3.0, 0.5, (0..20).map(|k| 2.0 + 0.01 * k as f64).collect()).unwrap();
        // identity up to rounding of sums of 20 terms
        assert!(p.detrended().elevation_m.iter().all(|z| z.abs() < 1e-12));
    }

    #[test]
    fn time_grid_covers_the_profile() {
        let p = Profile::uniform(0.0, 0.25, vec![0.0; 41]).unwrap();
        let road = p.on_time_grid(10.0, 512.0).unwrap();
        assert_eq!(road.time_s.len(), 513);
        assert!((road.distance_m[512] - 10.0).abs() < 1e-12);
    }
}
