//! ISO 8608 classification from a profile's Welch PSD.
//!
//! The profile (resampled to uniform if needed, with its straight-line trend removed) gives a
//! Welch PSD ([`roadrec_signal::welch`]) with segments long enough to resolve the lower band
//! edge (`1 / (n_min dx)` samples, rounded up to a power of two, at most the profile). Bins in
//! `[n_lo, n_hi]` (the ISO band 0.011-2.83 cycles/m, raised to two bin widths when the record
//! is short, and capped at half the Nyquist frequency so that a coarsely sampled profile is not
//! fitted where its own sampling filters it: 1 cycle/m for 0.25 m data) are averaged in
//! one-third-octave bands centred on `n0 2^(k/3)`. Two fits follow:
//! - ISO (`w = 2` fixed): `G_d(n0) = exp(mean_b log(P_b / M_b))`, weighted by the bins per band,
//!   where `P_b` is the band's mean PSD and `M_b` the band mean of `(n / n0)^-2` over the same
//!   bins (so an exact power law comes back exactly).
//! - free slope: weighted least squares of `log P_b` on `log(n_b / n0)`, giving `G_d(n0)` and
//!   the waviness `w`.
//!
//! The class is the ISO range holding the fixed-slope `G_d(n0)`.

use crate::iso8608::{DEFAULT_N_MAX, DEFAULT_N_MIN, N0_CYCLES_PER_M, RoadClass};
use crate::{Profile, RoadError};
use roadrec_signal::welch::{Spectrum, welch};
use serde::Serialize;

/// Result of a classification.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Classification {
    /// `G_d(n0)` of the ISO fit with waviness 2, m^3.
    pub gd_n0_m3: f64,
    /// ISO class of `gd_n0_m3`.
    pub class: String,
    /// Waviness of the free-slope fit.
    pub waviness: f64,
    /// `G_d(n0)` of the free-slope fit, m^3.
    pub gd_n0_free_m3: f64,
    /// Fitted band, cycles/m.
    pub band_cycles_per_m: [f64; 2],
    /// Welch segments averaged.
    pub segments: usize,
}

/// The Welch PSD of a profile as used for classification: uniform grid, trend removed.
///
/// # Errors
/// A profile too short for a PSD.
pub fn profile_psd(profile: &Profile) -> Result<Spectrum, RoadError> {
    let uniform = match profile.uniform_step_m() {
        Some(_) => profile.clone(),
        None => {
            let median = median_step(profile);
            profile.resampled(median)?
        }
    };
    let step = uniform.length_m() / (uniform.len() - 1) as f64;
    let detrended = uniform.detrended();
    let wanted = (1.0 / (DEFAULT_N_MIN * step)).ceil() as usize;
    let mut segment = wanted.next_power_of_two();
    while segment > detrended.len() {
        segment /= 2;
    }
    Ok(welch(&detrended.elevation_m, step, segment)?)
}

fn median_step(profile: &Profile) -> f64 {
    let mut steps: Vec<f64> = profile.distance_m.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    steps[steps.len() / 2]
}

/// Classifies a profile by ISO 8608.
///
/// # Errors
/// A profile too short to have at least two one-third-octave bands in the ISO band.
pub fn classify(profile: &Profile) -> Result<Classification, RoadError> {
    let spectrum = profile_psd(profile)?;
    let df = spectrum.frequency[1];
    let nyquist = spectrum.frequency[spectrum.frequency.len() - 1];
    let n_lo = DEFAULT_N_MIN.max(2.0 * df);
    if n_lo > N0_CYCLES_PER_M {
        return Err(RoadError::InvalidProfile(format!(
            "{:.1} m is too short to classify: the fitted band must reach n0 = 0.1 cycles/m, which needs at least 20 m",
            profile.length_m()
        )));
    }
    let n_hi = DEFAULT_N_MAX.min(0.5 * nyquist);
    // One-third-octave bands: index k covers [n0 2^((k-1/2)/3), n0 2^((k+1/2)/3)).
    let mut bands: Vec<(f64, f64, f64, usize)> = Vec::new(); // (sum psd, sum model w=2, sum log n, count)
    let mut band_index: Vec<i32> = Vec::new();
    for (&n, &p) in spectrum.frequency.iter().zip(&spectrum.density) {
        if n < n_lo || n > n_hi {
            continue;
        }
        let k = (3.0 * (n / N0_CYCLES_PER_M).log2()).round() as i32;
        let slot = match band_index.iter().position(|&b| b == k) {
            Some(slot) => slot,
            None => {
                band_index.push(k);
                bands.push((0.0, 0.0, 0.0, 0));
                bands.len() - 1
            }
        };
        let band = &mut bands[slot];
        band.0 += p;
        band.1 += (n / N0_CYCLES_PER_M).powi(-2);
        band.2 += (n / N0_CYCLES_PER_M).ln();
        band.3 += 1;
    }
    if bands.len() < 2 {
        return Err(RoadError::InvalidProfile(format!(
            "{:.1} m is too short to classify: the ISO band needs at least two one-third octaves above {n_lo:.3} cycles/m",
            profile.length_m()
        )));
    }
    // Fixed slope: weighted mean of log(P_b / M_b).
    let (mut weighted_log, mut weight_sum) = (0.0, 0.0);
    // Free slope: weighted least squares on (log n_b, log P_b).
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(sum_p, sum_m, sum_log_n, count) in &bands {
        if sum_p <= 0.0 {
            continue;
        }
        let c = count as f64;
        let (mean_p, mean_m) = (sum_p / c, sum_m / c);
        weighted_log += c * (mean_p / mean_m).ln();
        weight_sum += c;
        let (x, y) = (sum_log_n / c, mean_p.ln());
        sw += c;
        sx += c * x;
        sy += c * y;
        sxx += c * x * x;
        sxy += c * x * y;
    }
    if weight_sum == 0.0 {
        return Err(RoadError::InvalidProfile("the profile is flat: its PSD is zero in the ISO band".into()));
    }
    let gd_n0_m3 = (weighted_log / weight_sum).exp();
    let slope = (sw * sxy - sx * sy) / (sw * sxx - sx * sx);
    let intercept = (sy - slope * sx) / sw;
    let class = match RoadClass::of_gd_n0(gd_n0_m3) {
        RoadClass::Class(k) => RoadClass::Class(k).name(),
        boundary => boundary.name(),
    };
    Ok(Classification {
        gd_n0_m3,
        class,
        waviness: -slope,
        gd_n0_free_m3: intercept.exp(),
        band_cycles_per_m: [n_lo, n_hi],
        segments: spectrum.segments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::iso8608::IsoRoad;

    /// A generated road classifies back to its class; `G_d(n0)` within 35 % (one Welch
    /// segment of 160 m has chi-square scatter of several tens of percent per band at the low
    /// end; 35 % is well inside the factor-4 width of a class).
    #[test]
    fn generated_roads_classify_back() {
        for (name, seed) in [("A", 1), ("C", 2), ("D", 3), ("G", 4)] {
            let class = RoadClass::parse(name).unwrap();
            let road = IsoRoad::for_class(class, seed).generate(500.0, 10.0 / 512.0).unwrap();
            let c = classify(&road).unwrap();
            assert_eq!(c.class, name, "{c:?}");
            assert!((c.gd_n0_m3 / class.gd_n0_m3() - 1.0).abs() < 0.35, "{name}: {c:?}");
            assert!((c.waviness - 2.0).abs() < 0.3, "{name}: {c:?}");
        }
    }

    #[test]
    fn short_road_is_refused() {
        let road = IsoRoad::for_class(RoadClass::Class(2), 1).generate(5.0, 0.05).unwrap();
        assert!(classify(&road).is_err());
    }
}
