//! The "real drives" section (issue 10): one body accelerometer against body and wheel, the
//! thesis controller against the Kalman smoother, accelerometer noise and bias, on ISO roads;
//! and RIVA's body-only case (`data/riva/`) beside RIVA's own published run.
//!
//! Every case drives the linear quarter car of thesis Table 4.1 (exact, linear hold) over the
//! road and recovers it from the measured series (the clean accelerations plus bias and
//! seeded white noise) with
//! - the controller: body + wheel with the study's gains (the thesis's), body only with gains
//!   tuned on the recording's acceleration misfit ([`roadrec_linear::misfit`], as `roadrec
//!   recover` does when no gains are given; the tuning's time is counted);
//! - the smoother ([`roadrec_linear::kalman`]): noise and road intensity estimated from the
//!   recording by the innovation likelihood, no bias states (`recover`'s default: on bias-free
//!   data a bias state lets a slow road curve stand in for a bias, 46 mm of raw drift on D-E);
//!   where a bias is applied, also with bias states (`kalman+bias`, `--estimate-bias`).
//!
//! Errors unfiltered and after the study's zero-phase high pass, the share of the raw error
//! inside the smoother's 2-sigma band, and IRI per 100 m of the true and the recovered road.

use crate::{StudyError, StudyRoad};
use roadrec_coupling::Measurement;
use roadrec_linear::StateSpace;
use roadrec_linear::kalman::{KalmanConfig, smooth};
use roadrec_linear::misfit::tune_on_misfit;
use roadrec_linear::models::QuarterCarParams;
use roadrec_linear::recovery::{Gains, LinearRecovery, simulate};
use roadrec_road::{Profile, iri};
use roadrec_signal::Hold;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Settings of the real-drives section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveSettings {
    /// Its own roads (default: ISO C and D-E, 250 m each).
    pub roads: Vec<StudyRoad>,
    /// `[noise standard deviation, bias]` pairs on every sensor, m/s^2.
    pub levels: Vec<[f64; 2]>,
    /// Noise seed.
    pub seed: u64,
    /// (default: true) RIVA's body-only case.
    #[serde(default = "yes")]
    pub riva: bool,
}

fn yes() -> bool {
    true
}

impl Default for DriveSettings {
    fn default() -> Self {
        let iso = |name: &str, seed: u64| StudyRoad {
            name: name.into(),
            source: crate::RoadSource::Iso { class: name.into(), length_m: 250.0, seed },
        };
        DriveSettings {
            roads: vec![iso("C", 11), iso("D-E", 4)],
            levels: vec![[0.0, 0.0], [0.001, 0.0], [0.01, 0.0], [0.05, 0.0], [0.01, 0.01]],
            seed: 1,
            riva: true,
        }
    }
}

/// One recovery of the section.
#[derive(Debug, Clone, Serialize)]
pub struct DrivePoint {
    /// Road name.
    pub road: String,
    /// `body+wheel` or `body`.
    pub sensors: &'static str,
    /// `controller`, `kalman` or `kalman+bias`.
    pub estimator: &'static str,
    /// Noise on every sensor, m/s^2.
    pub noise_rms_mps2: f64,
    /// Bias on every sensor, m/s^2.
    pub bias_mps2: f64,
    /// Unfiltered max and RMS error, mm.
    pub max_error_mm: f64,
    /// Unfiltered RMS error, mm.
    pub rms_error_mm: f64,
    /// Max error after the high pass, mm.
    pub max_error_filtered_mm: f64,
    /// RMS error after the high pass, mm.
    pub rms_error_filtered_mm: f64,
    /// Share of the raw error inside the smoother's 2-sigma band.
    pub within_2sigma_fraction: Option<f64>,
    /// The smoother's noise estimate, m/s^2.
    pub sensor_noise_estimate_mps2: Option<f64>,
    /// The controller's `[h_body, h_wheel]`, 1/s.
    pub h_body_wheel_per_s: Option<[f64; 2]>,
    /// IRI per 100 m of the true road, m/km.
    pub iri_true_m_per_km: Vec<f64>,
    /// IRI per 100 m of the recovered road, m/km.
    pub iri_recovered_m_per_km: Vec<f64>,
    /// Wall time of the recovery (with its tuning or estimation), s.
    pub time_s: f64,
}

/// RIVA's case: roadrec's errors beside RIVA's own.
#[derive(Debug, Clone, Serialize)]
pub struct RivaPoint {
    /// `controller` (tuned) or `kalman`.
    pub estimator: &'static str,
    /// RMS error, mm.
    pub rms_error_mm: f64,
    /// Max error, mm.
    pub max_error_mm: f64,
    /// Correlation of recovered and true road.
    pub correlation: f64,
    /// Wall time, s.
    pub time_s: f64,
}

/// RIVA's published figures for its case (its GNU Octave run on this machine class):
/// RMS mm, max mm, correlation, wall time s.
pub const RIVA_OWN: (f64, f64, f64, f64) = (0.351, 4.56, 0.99945, 237.6);

/// What the section produced.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Drives {
    /// Every ISO case.
    pub points: Vec<DrivePoint>,
    /// RIVA's case.
    pub riva: Vec<RivaPoint>,
}

/// One recovery's road and band.
struct Recovered {
    road: Vec<f64>,
    sigma: Option<Vec<f64>>,
    noise: Option<f64>,
    h: Option<[f64; 2]>,
    time_s: f64,
}

/// Recovers with `estimator` from the sensors `used` of `measured` (row-major, both sensors).
fn recover(
    plant: &StateSpace,
    measured: &[f64],
    used: &[usize],
    estimator: &str,
    gains: &Gains,
    rate_hz: f64,
    speed_mps: f64,
) -> Result<Recovered, StudyError> {
    let start = Instant::now();
    let samples = measured.len() / 2;
    if estimator.starts_with("kalman") {
        let subset = plant.select_outputs(used);
        let data: Vec<f64> = (0..samples).flat_map(|k| used.iter().map(move |&j| measured[2 * k + j])).collect();
        let defaults = KalmanConfig::default();
        let bias_prior_mps2 = if estimator == "kalman+bias" { defaults.bias_prior_mps2 } else { 0.0 };
        let config = KalmanConfig { bias_prior_mps2, ..defaults };
        let s = smooth(&subset, &data, used.len(), rate_hz, &vec![speed_mps; samples], &config)?;
        return Ok(Recovered {
            road: s.roads_m,
            sigma: Some(s.road_sigma_m),
            noise: Some(s.sensor_noise_mps2),
            h: None,
            time_s: start.elapsed().as_secs_f64(),
        });
    }
    let (gains, h) = if used.len() == 2 {
        (gains.clone(), [gains.h_per_s[(0, 0)], gains.h_per_s[(0, 1)]])
    } else {
        let g = gains.g_per_s;
        let pattern = |h: [f64; 2]| Gains::per_corner_sized(1, 2, 1, g, h);
        let t = tune_on_misfit(plant, measured, used, &|j| j == 0, rate_hz, &pattern)?;
        (t.gains, t.h_body_wheel_per_s)
    };
    let mut road = Vec::new();
    LinearRecovery::new(plant, &gains, rate_hz, Hold::Linear)?.recover_into(measured, 2, &mut road)?;
    Ok(Recovered { road, sigma: None, noise: None, h: Some(h), time_s: start.elapsed().as_secs_f64() })
}

fn iri_per_100m(distance_m: &[f64], road: &[f64]) -> Result<Vec<f64>, StudyError> {
    let profile = Profile::new(distance_m.to_vec(), road.to_vec())?;
    Ok(iri::iri(&profile, Some(100.0))?.segments.iter().map(|s| s.iri_m_per_km).collect())
}

/// Runs every ISO case on `roads` (name, distance, elevation on the time grid).
///
/// # Errors
/// A recovery, estimation or filter that fails.
pub fn run_iso(
    settings: &DriveSettings,
    roads: &[(String, Vec<f64>, Vec<f64>)],
    config: &crate::StudyConfig,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Vec<DrivePoint>, StudyError> {
    let plant = QuarterCarParams::default().model()?.state_space();
    let gains = Gains::per_corner_sized(1, 2, 1, config.g_per_s, config.h_per_s);
    let highpass = Some(roadrec_coupling::metrics::Highpass { order: config.highpass_order, cutoff_hz: config.highpass_hz });
    let mut jobs = Vec::new();
    for (r, _) in roads.iter().enumerate() {
        for level in &settings.levels {
            for sensors in ["body+wheel", "body"] {
                for estimator in ["controller", "kalman"] {
                    jobs.push((r, *level, sensors, estimator));
                }
                if level[1] != 0.0 {
                    jobs.push((r, *level, sensors, "kalman+bias"));
                }
            }
        }
    }
    let clean: Vec<Vec<f64>> =
        roads.iter().map(|(_, _, z)| simulate(&plant, z, 1, config.rate_hz, Hold::Linear).map(|s| s.outputs)).collect::<Result<_, _>>()?;
    let run = |&(r, level, sensors, estimator): &(usize, [f64; 2], &'static str, &'static str)| -> Result<DrivePoint, StudyError> {
        let (name, distance, truth) = &roads[r];
        let measurement = Measurement { noise_rms_mps2: vec![level[0]], bias_mps2: vec![level[1]], seed: settings.seed };
        let measured = measurement.apply(&clean[r], 2)?;
        let used: &[usize] = if sensors == "body" { &[0] } else { &[0, 1] };
        let out = recover(&plant, &measured, used, estimator, &gains, config.rate_hz, config.speed_mps)?;
        let diff: Vec<f64> = out.road.iter().zip(truth).map(|(u, w)| u - w).collect();
        let comparison = roadrec_coupling::metrics::compare(truth, &out.road, config.rate_hz, highpass)?;
        let (raw, filtered) = (comparison.raw, comparison.filtered.unwrap_or_default());
        let within =
            out.sigma.as_ref().map(|s| diff.iter().zip(s).filter(|(d, s)| d.abs() <= 2.0 * **s).count() as f64 / diff.len() as f64);
        progress(&format!("real drives: {name} {sensors} {estimator} noise {} bias {}", level[0], level[1]));
        Ok(DrivePoint {
            road: name.clone(),
            sensors,
            estimator,
            noise_rms_mps2: level[0],
            bias_mps2: level[1],
            max_error_mm: raw.max_error_m * 1e3,
            rms_error_mm: raw.rms_error_m * 1e3,
            max_error_filtered_mm: filtered.max_error_m * 1e3,
            rms_error_filtered_mm: filtered.rms_error_m * 1e3,
            within_2sigma_fraction: within,
            sensor_noise_estimate_mps2: out.noise,
            h_body_wheel_per_s: out.h,
            iri_true_m_per_km: iri_per_100m(distance, truth)?,
            iri_recovered_m_per_km: iri_per_100m(distance, &out.road)?,
            time_s: out.time_s,
        })
    };
    let threads = if config.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { config.threads };
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<(usize, Result<DrivePoint, StudyError>)>> = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(job) = jobs.get(i) else { break };
                    let outcome = run(job);
                    results.lock().unwrap_or_else(|e| e.into_inner()).push((i, outcome));
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

/// RIVA's data, built into the binary so the default study runs anywhere.
const RIVA_ACC: &str = include_str!("../../../data/riva/riva_body_acc.csv");
const RIVA_TRUTH: &str = include_str!("../../../data/riva/riva_truth.csv");

fn columns(text: &str, width: usize) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new(); width];
    for line in text.lines().skip(1) {
        for (c, v) in out.iter_mut().zip(line.split(',')) {
            c.push(v.trim().parse::<f64>().unwrap_or(f64::NAN));
        }
    }
    out
}

/// RIVA's case with both estimators: the golden car per unit sprung mass, 1000 Hz, body only.
/// Returns the points and, for the plot, distance, truth, the smoother's road and sigma.
///
/// # Errors
/// A recovery that fails.
pub fn run_riva() -> Result<(Vec<RivaPoint>, [Vec<f64>; 4]), StudyError> {
    let acc = columns(RIVA_ACC, 3);
    let truth = columns(RIVA_TRUTH, 2);
    let (time, distance, body) = (&acc[0], &acc[1], &acc[2]);
    let rate_hz = 1.0 / (time[1] - time[0]);
    let speed_mps = (distance[1] - distance[0]) * rate_hz;
    let road = Profile::new(truth[0].clone(), truth[1].clone())?;
    let start = road.elevation_at(distance[0]);
    let true_road: Vec<f64> = distance.iter().map(|d| road.elevation_at(*d) - start).collect();
    let golden = QuarterCarParams {
        sprung_mass_kg: 1.0,
        unsprung_mass_kg: roadrec_road::iri::MU,
        spring_stiffness_n_per_m: roadrec_road::iri::K2,
        damping_ns_per_m: roadrec_road::iri::C,
        tire_stiffness_n_per_m: roadrec_road::iri::K1,
    };
    let plant = golden.model()?.state_space();
    let measured: Vec<f64> = body.iter().flat_map(|b| [*b, 0.0]).collect();
    let gains = Gains::per_corner_sized(1, 2, 1, roadrec_linear::recovery::THESIS_G_PER_S, roadrec_linear::recovery::THESIS_H_PER_S);
    let mut points = Vec::new();
    let mut band = [distance.clone(), true_road.clone(), Vec::new(), Vec::new()];
    for estimator in ["kalman", "controller"] {
        let out = recover(&plant, &measured, &[0], estimator, &gains, rate_hz, speed_mps)?;
        let error = roadrec_coupling::metrics::ErrorFigures::of(&true_road, &out.road);
        points.push(RivaPoint {
            estimator,
            rms_error_mm: error.rms_error_m * 1e3,
            max_error_mm: error.max_error_m * 1e3,
            correlation: correlation(&out.road, &true_road),
            time_s: out.time_s,
        });
        if let Some(sigma) = out.sigma {
            band[2] = out.road;
            band[3] = sigma;
        }
    }
    Ok((points, band))
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let sab: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let saa: f64 = a.iter().map(|x| (x - ma) * (x - ma)).sum();
    let sbb: f64 = b.iter().map(|y| (y - mb) * (y - mb)).sum();
    sab / (saa * sbb).sqrt()
}
