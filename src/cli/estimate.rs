//! Sensor subsets and the Kalman smoother for `roadrec recover`.

use super::{CliError, CliResult, Kind, usage};
use roadrec_linear::StateSpace;
use roadrec_linear::kalman::{KalmanConfig, Smoothed, smooth};
use roadrec_linear::recovery::Gains;

/// Which estimator a recovery uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimator {
    /// The thesis controller `u' = -G u + H (r - y)` (ODE, DAE or sampled).
    Controller,
    /// Kalman filter + RTS smoother with the road as augmented state.
    Kalman,
}

impl Estimator {
    /// `--estimator`, or the default for the sensors: the controller with every sensor (exact
    /// data come back to micrometres), the smoother for a subset (one body accelerometer: no
    /// gains to choose, noise estimated from the data).
    pub fn choose(flag: Option<&str>, subset: bool) -> CliResult<Self> {
        match flag {
            None if subset => Ok(Estimator::Kalman),
            None => Ok(Estimator::Controller),
            Some("controller") => Ok(Estimator::Controller),
            Some("kalman") => Ok(Estimator::Kalman),
            Some(other) => Err(usage(format!("--estimator {other}: choose controller or kalman"))),
        }
    }
}

/// Resolves `--sensors` against the model's sensor columns: `body` and `wheel` name every
/// corner's body or wheel sensor, `body_fl` (any column without `_acc_mps2`) or the full column
/// name one sensor. Returns the indices in the model's order.
pub fn resolve_sensors(all: &[String], spec: Option<&str>) -> CliResult<Vec<usize>> {
    let Some(spec) = spec else { return Ok((0..all.len()).collect()) };
    let mut chosen = vec![false; all.len()];
    for token in spec.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        let matches: Vec<usize> = all
            .iter()
            .enumerate()
            .filter(|(_, name)| {
                let short = name.trim_end_matches("_acc_mps2");
                short == token || name.as_str() == token || (token == "body" || token == "wheel") && short.split('_').next() == Some(token)
            })
            .map(|(i, _)| i)
            .collect();
        if matches.is_empty() {
            // body and wheel, then every column's own name not already listed (a quarter car's
            // are body and wheel themselves)
            let mut names = vec!["body", "wheel"];
            for name in all.iter().map(|n| n.trim_end_matches("_acc_mps2")) {
                if !names.contains(&name) {
                    names.push(name);
                }
            }
            return Err(usage(format!("--sensors: '{token}' is not a sensor of this model: choose from {}", names.join(", "))));
        }
        for i in matches {
            chosen[i] = true;
        }
    }
    let indices: Vec<usize> = (0..all.len()).filter(|&i| chosen[i]).collect();
    if indices.is_empty() {
        return Err(usage("--sensors: no sensor named: give body, wheel or body,wheel"));
    }
    Ok(indices)
}

/// Gains over every sensor with the columns of sensors not used set to zero: the controller
/// then runs on the subset (their readings never enter), through every formulation unchanged.
pub fn subset_gains(gains: &Gains, used: &[usize]) -> Gains {
    let mut h = gains.h_per_s.clone();
    for j in 0..h.ncols() {
        if !used.contains(&j) {
            h.column_mut(j).fill(0.0);
        }
    }
    Gains { g_per_s: gains.g_per_s, h_per_s: h }
}

/// The recorded subset (row-major, `used.len()` per sample) widened to every sensor, zeros
/// where a sensor was not recorded (their gains are zero).
pub fn widen(data: &[f64], used: &[usize], sensors: usize) -> Vec<f64> {
    let mut out = vec![0.0; data.len() / used.len().max(1) * sensors];
    for (k, row) in data.chunks(used.len()).enumerate() {
        for (value, &j) in row.iter().zip(used) {
            out[k * sensors + j] = *value;
        }
    }
    out
}

/// Options of the smoother from the command line.
pub struct KalmanOptions {
    pub sensor_noise_mps2: Option<f64>,
    pub road_class: Option<String>,
    pub bias: bool,
}

impl KalmanOptions {
    pub fn config(&self) -> CliResult<KalmanConfig> {
        if let Some(v) = self.sensor_noise_mps2 {
            if !(v.is_finite() && v > 0.0) {
                return Err(usage(format!(
                    "--sensor-noise-mps2 {v}: give the accelerometer noise as a positive number of m/s^2, or leave it out to estimate it"
                )));
            }
        }
        let gd = match &self.road_class {
            Some(class) => Some(roadrec_road::iso8608::RoadClass::parse(class)?.gd_n0_m3()),
            None => None,
        };
        let defaults = KalmanConfig::default();
        Ok(KalmanConfig {
            sensor_noise_mps2: self.sensor_noise_mps2,
            road_gd_n0_m3: gd,
            bias_prior_mps2: if self.bias { defaults.bias_prior_mps2 } else { 0.0 },
            ..defaults
        })
    }
}

/// Runs the smoother on the plant's sensors `used`.
pub fn kalman(
    plant: &StateSpace,
    used: &[usize],
    data: &[f64],
    rate_hz: f64,
    speed_mps: &[f64],
    config: &KalmanConfig,
) -> CliResult<Smoothed> {
    let subset = plant.select_outputs(used);
    smooth(&subset, data, used.len(), rate_hz, speed_mps, config).map_err(|e| CliError { kind: Kind::Computation, message: e.to_string() })
}
