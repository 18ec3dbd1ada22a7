//! roadrec studies: the thesis's section 6.2.1 (linear recovery) reproduced and extended.
//!
//! [`run`] takes a [`StudyConfig`] (the built-in default: ISO A, B-C, C-D, D-E over 250 m, a
//! 1560 m G-class road, a 1560 m D-E road and the real measured profile, 10 m/s, 512 Hz; the
//! multibody corners cannot drive the G-class road, see [`StudyConfig::max_travel_m`]), and for each road
//! generates or reads it, drives the linear quarter car over it (exact, linear hold),
//! recovers it from the accelerations with the recovery system of eq. 4.9, and measures
//! errors, IRI and ISO class of both (section 6.2.1). Then every [`nonlinear::Case`] of section
//! 6.2 (linear pair, double wishbone with its equivalent linear recovery, double-wishbone pair,
//! MacPherson pair, MacPherson offline) runs on every road through the one integrator, and an
//! integrator accuracy study compares BDF, ESDIRK34 and TR-BDF2. The result is a [`Report`]
//! (data first), written as `report.md`, `summary.json`, CSVs and PNG plots ([`plots`]).
//!
//! ```
//! let config = roadrec_study::StudyConfig::default();
//! assert_eq!(config.roads.len(), 7);
//! assert_eq!((config.speed_mps, config.rate_hz), (10.0, 512.0));
//! ```

pub mod drives;
pub mod knowing;
pub mod nonlinear;
pub mod plots;
mod run;

pub use run::{Report, RoadResult, run};

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors of a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A configuration file that cannot be read.
    #[error("{path}: cannot read: {source}")]
    ConfigRead {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A configuration file that is not a study configuration.
    #[error("{path}, line {}, column {}: {source}", .source.line(), .source.column())]
    ConfigJson {
        /// The file.
        path: String,
        /// The JSON error (with its line and column).
        source: serde_json::Error,
    },
    /// A configuration value out of range.
    #[error("{key} {value}: {expected}")]
    Setting {
        /// The key.
        key: &'static str,
        /// Its value as given.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
    /// A road name that is not one of the study's roads.
    #[error("{key} '{road}' is not one of the study's roads")]
    UnknownRoad {
        /// The key naming it (`noise.road`, `accuracy.road`).
        key: &'static str,
        /// The name given.
        road: String,
    },
    /// A built-in model that does not load (a build defect).
    #[error("built-in model {name}: {message}")]
    BuiltIn {
        /// The model.
        name: &'static str,
        /// Why.
        message: String,
    },
    /// A multibody query (sweep, sensors).
    #[error(transparent)]
    Query(#[from] roadrec_multibody::kinematics::QueryError),
    /// A road that cannot be built or read.
    #[error(transparent)]
    Road(#[from] roadrec_road::RoadError),
    /// A model or recovery failure.
    #[error(transparent)]
    Linear(#[from] roadrec_linear::LinearError),
    /// A signal-processing failure.
    #[error(transparent)]
    Signal(#[from] roadrec_signal::SignalError),
    /// A co-simulation failure.
    #[error("co-simulation: {0}")]
    Coupling(#[from] roadrec_coupling::CouplingError),
    /// An output that could not be written.
    #[error("{path}: {message}")]
    Output {
        /// File.
        path: String,
        /// What failed.
        message: String,
    },
}

/// Where a study road comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum RoadSource {
    /// An ISO 8608 random road.
    Iso {
        /// Class or boundary (A..H, A-B..G-H).
        class: String,
        /// Length, m.
        length_m: f64,
        /// Seed.
        seed: u64,
    },
    /// The real measured profile shipped with roadrec (544 m, 0.25 m), detrended.
    MeasuredProfile,
    /// A road file (any format `roadrec road import` reads), detrended.
    File {
        /// Path.
        path: String,
    },
}

/// One road of a study. In a configuration file: `{"name": "C", "kind": "iso", "class": "C",
/// "length_m": 250, "seed": 1}`, `{"name": "m", "kind": "measured-profile"}` or
/// `{"name": "f", "kind": "file", "path": "road.csv"}`; unknown keys are refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawRoad")]
pub struct StudyRoad {
    /// Name used in the report and file names.
    pub name: String,
    /// Source.
    #[serde(flatten)]
    pub source: RoadSource,
}

/// A road as written in a configuration (serde's `flatten` cannot refuse unknown keys).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRoad {
    name: String,
    kind: String,
    class: Option<String>,
    length_m: Option<f64>,
    seed: Option<u64>,
    path: Option<String>,
}

impl TryFrom<RawRoad> for StudyRoad {
    type Error = String;
    fn try_from(r: RawRoad) -> Result<Self, String> {
        let source = match r.kind.as_str() {
            "iso" => RoadSource::Iso {
                class: r.class.ok_or_else(|| format!("road '{}': kind iso needs class", r.name))?,
                length_m: r.length_m.ok_or_else(|| format!("road '{}': kind iso needs length_m", r.name))?,
                seed: r.seed.unwrap_or(1),
            },
            "measured-profile" => RoadSource::MeasuredProfile,
            "file" => RoadSource::File { path: r.path.ok_or_else(|| format!("road '{}': kind file needs path", r.name))? },
            other => return Err(format!("road '{}': kind '{other}': choose iso, measured-profile or file", r.name)),
        };
        Ok(StudyRoad { name: r.name, source })
    }
}

/// A study's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StudyConfig {
    /// (default: 10 m/s) speed.
    pub speed_mps: f64,
    /// (default: 512 Hz) sample rate.
    pub rate_hz: f64,
    /// (default: 2 1/s) controller G.
    pub g_per_s: f64,
    /// (default: thesis) controller H `[body, wheel]`, 1/s.
    pub h_per_s: [f64; 2],
    /// (default: 0.1 Hz) cut-off of the 9th-order zero-phase high pass for the filtered errors.
    pub highpass_hz: f64,
    /// (default: 9) its order.
    pub highpass_order: usize,
    /// (default: 20 m) IRI segment length.
    pub iri_segment_m: f64,
    /// The roads.
    pub roads: Vec<StudyRoad>,
    /// (default: all seven) section 6.2 cases run on every road through the integrator.
    pub cases: Vec<nonlinear::Case>,
    /// (default: the MacPherson pair on 4 s of the D-E road) the integrator accuracy study;
    /// `null` skips it.
    pub accuracy: Option<AccuracySettings>,
    /// (default: the linear pair on the D-E road, noise 0 to 0.1 m/s^2, bias 0 and 0.01 m/s^2)
    /// the measurement-realism study; `null` skips it.
    pub noise: Option<NoiseSettings>,
    /// (default: ISO C and D-E, noise 0 to 0.05 m/s^2, bias 0.01 m/s^2, RIVA's case) the real
    /// drives section; `null` skips it.
    pub drives: Option<drives::DriveSettings>,
    /// (default: on) the "knowing the vehicle" section: identification and the recovery of
    /// the multibody corners by reduced and equivalent models; `null` skips it.
    pub knowing: Option<knowing::KnowingSettings>,
    /// (default: 0 = one per core) worker threads for the cases.
    pub threads: usize,
    /// (default: bdf) integrator of the cases: bdf, esdirk34 or tr-bdf2.
    pub method: String,
    /// (default: 1e-6) its relative and absolute tolerance (m, rad).
    pub rtol: f64,
    /// (default: 100 1/s) velocity tolerance as a multiple of the absolute tolerance
    /// (`SolverConfig::velocity_atol_scale_per_s`) for the pairs; the offline case always holds
    /// velocities to the position tolerance (`OFFLINE_VELOCITY_ATOL_SCALE_PER_S`: its
    /// integration error turns into drift).
    pub velocity_atol_scale_per_s: f64,
    /// (default: true) stop at every sample (true: each kink of the held inputs is a step
    /// boundary, consistent with the hold; the offline case needs it: with free steps its
    /// recording's interpolation error turns into drift, 2.1 mm instead of 0.7 mm on D-E) or step
    /// freely and interpolate (false).
    pub stop_at_samples: bool,
    /// (default: 20) step budget per sample of each case: drivable roads take 2 to 8 steps per
    /// sample; a case that needs more is stopped and reported as failed instead of running for
    /// minutes.
    pub max_steps_per_sample: usize,
    /// (default: 0.16 m, twice the vehicle files' +-0.08 m kinematics sweep) largest suspension
    /// travel, estimated with the double wishbone's equivalent linear quarter car, for which the
    /// multibody cases run on a road; beyond it (no bump stops are modelled) they are reported
    /// as not run.
    pub max_travel_m: f64,
}

/// The measurement-realism study's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSettings {
    /// Case.
    pub case: nonlinear::Case,
    /// Name of one of the study's roads.
    pub road: String,
    /// `[noise standard deviation, bias]` pairs, m/s^2, on both sensors.
    pub levels: Vec<[f64; 2]>,
    /// Noise seed.
    pub seed: u64,
}

/// The integrator accuracy (work-precision) study's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccuracySettings {
    /// Case.
    pub case: nonlinear::Case,
    /// Name of one of the study's roads.
    pub road: String,
    /// Seconds of it used.
    pub duration_s: f64,
    /// Relative (and absolute) tolerances tried.
    pub rtols: Vec<f64>,
    /// (default: 4, 16, 64) rapier's fixed steps per sample for the test model alone (rapier
    /// has no controller: it runs the test corner only, against the same reference).
    #[serde(default = "default_rapier_substeps")]
    pub rapier_substeps: Vec<usize>,
}

fn default_rapier_substeps() -> Vec<usize> {
    vec![4, 16, 64]
}

impl Default for StudyConfig {
    fn default() -> Self {
        let iso = |name: &str, length_m: f64, seed: u64| StudyRoad {
            name: name.to_string(),
            source: RoadSource::Iso { class: name.to_string(), length_m, seed },
        };
        StudyConfig {
            speed_mps: 10.0,
            rate_hz: 512.0,
            g_per_s: roadrec_linear::recovery::THESIS_G_PER_S,
            h_per_s: roadrec_linear::recovery::THESIS_H_PER_S,
            highpass_hz: 0.1,
            highpass_order: 9,
            iri_segment_m: 20.0,
            roads: vec![
                iso("A", 250.0, 1),
                iso("B-C", 250.0, 2),
                iso("C-D", 250.0, 3),
                iso("D-E", 250.0, 4),
                StudyRoad { name: "G-1560m".into(), source: RoadSource::Iso { class: "G".into(), length_m: 1560.0, seed: 5 } },
                // the thesis's 156 s at the roughest class the corners can drive (the G-class
                // road needs 0.8 m of suspension travel): drift over the long run
                StudyRoad { name: "D-E-1560m".into(), source: RoadSource::Iso { class: "D-E".into(), length_m: 1560.0, seed: 6 } },
                StudyRoad { name: "measured".into(), source: RoadSource::MeasuredProfile },
            ],
            cases: nonlinear::Case::ALL.to_vec(),
            accuracy: Some(AccuracySettings {
                case: nonlinear::Case::MacphersonPair,
                road: "D-E".into(),
                duration_s: 4.0,
                rtols: vec![1e-4, 1e-5, 1e-6, 1e-7, 1e-8],
                rapier_substeps: default_rapier_substeps(),
            }),
            noise: Some(NoiseSettings {
                case: nonlinear::Case::LinearPair,
                road: "D-E".into(),
                levels: vec![[0.0, 0.0], [0.001, 0.0], [0.01, 0.0], [0.1, 0.0], [0.0, 0.01], [0.01, 0.01]],
                seed: 1,
            }),
            drives: Some(drives::DriveSettings::default()),
            knowing: Some(knowing::KnowingSettings::default()),
            threads: 0,
            method: "bdf".into(),
            rtol: 1e-6,
            velocity_atol_scale_per_s: roadrec_coupling::integrate::DEFAULT_VELOCITY_ATOL_SCALE_PER_S,
            stop_at_samples: true,
            max_steps_per_sample: 20,
            max_travel_m: 0.16,
        }
    }
}

impl StudyConfig {
    /// The integrator settings of the cases (an unknown method falls back to BDF; checked by
    /// [`StudyConfig::check`]).
    pub fn solver(&self, samples: usize) -> roadrec_coupling::integrate::SolverConfig {
        roadrec_coupling::integrate::SolverConfig {
            max_steps: self.max_steps_per_sample.max(1) * samples.max(1),
            method: roadrec_coupling::integrate::Method::parse(&self.method).unwrap_or(roadrec_coupling::integrate::Method::Bdf),
            rtol: self.rtol,
            atol: self.rtol,
            velocity_atol_scale_per_s: self.velocity_atol_scale_per_s,
            stop_at_samples: self.stop_at_samples,
            ..Default::default()
        }
    }

    /// Checks the settings that reading alone does not.
    ///
    /// # Errors
    /// Non-positive speed or rate, an unknown method, a tolerance outside (0, 1), a
    /// non-positive velocity tolerance scale.
    pub fn check(&self) -> Result<(), StudyError> {
        if !(self.speed_mps > 0.0 && self.rate_hz > 0.0) {
            let value = format!("{} and rate_hz {}", self.speed_mps, self.rate_hz);
            return Err(StudyError::Setting { key: "speed_mps", value, expected: "speed and rate must be positive" });
        }
        if roadrec_coupling::integrate::Method::parse(&self.method).is_none() {
            return Err(StudyError::Setting {
                key: "method",
                value: format!("'{}'", self.method),
                expected: "choose bdf, esdirk34 or tr-bdf2",
            });
        }
        if !(self.rtol > 0.0 && self.rtol < 1.0) {
            return Err(StudyError::Setting { key: "rtol", value: self.rtol.to_string(), expected: "it must lie in (0, 1)" });
        }
        if !(self.velocity_atol_scale_per_s > 0.0 && self.velocity_atol_scale_per_s.is_finite()) {
            return Err(StudyError::Setting {
                key: "velocity_atol_scale_per_s",
                value: self.velocity_atol_scale_per_s.to_string(),
                expected: "it must be positive (default 100)",
            });
        }
        Ok(())
    }

    /// Reads a JSON configuration (unknown keys rejected, missing keys default).
    ///
    /// # Errors
    /// Unreadable file or invalid JSON, naming the file, line and column.
    pub fn read(path: &Path) -> Result<Self, StudyError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| StudyError::ConfigRead { path: name.clone(), source })?;
        serde_json::from_str(&text).map_err(|source| StudyError::ConfigJson { path: name, source })
    }
}

/// A built-in multibody corner, assembled.
///
/// # Errors
/// [`StudyError::BuiltIn`]: the model does not load (a defect of the build, not of the input).
pub fn builtin_mechanism(name: &'static str) -> Result<roadrec_multibody::Mechanism, StudyError> {
    Ok(builtin_model(name)?.1)
}

/// A built-in multibody corner: its description and its assembled mechanism.
///
/// # Errors
/// As [`builtin_mechanism`].
pub fn builtin_model(name: &'static str) -> Result<(roadrec_multibody::Description, roadrec_multibody::Mechanism), StudyError> {
    let fail = |message: String| StudyError::BuiltIn { name, message };
    let (text, path) = roadrec_multibody::models::builtin(name).ok_or_else(|| fail("not built in".into()))?;
    let description = roadrec_multibody::parse(text, path).map_err(|e| fail(e.to_string()))?;
    let mechanism = roadrec_multibody::Mechanism::assemble(&description).map_err(|e| fail(e.to_string()))?;
    Ok((description, mechanism))
}

/// The real measured profile (F. Sroubek, M. Sorel, J. Zak 2021; michalsorel/iri, MIT; see
/// `data/roads/`), built into the binary so the default study runs anywhere.
pub const MEASURED_PROFILE: &str = include_str!("../../../data/roads/iri_example_profile_1.txt");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configuration_roads_parse_and_unknown_keys_are_refused() {
        let ok: StudyConfig = serde_json::from_str(
            r#"{"roads": [{"name": "C", "kind": "iso", "class": "C", "length_m": 50}, {"name": "m", "kind": "measured-profile"}]}"#,
        )
        .unwrap();
        assert_eq!(ok.roads[0].source, RoadSource::Iso { class: "C".into(), length_m: 50.0, seed: 1 });
        assert_eq!(ok.roads[1].source, RoadSource::MeasuredProfile);
        let typo = serde_json::from_str::<StudyConfig>(r#"{"roads": [{"name": "C", "kind": "iso", "class": "C", "length": 50}]}"#);
        assert!(typo.unwrap_err().to_string().contains("length"));
        let missing = serde_json::from_str::<StudyConfig>(r#"{"roads": [{"name": "C", "kind": "iso", "class": "C"}]}"#);
        assert!(missing.unwrap_err().to_string().contains("length_m"));
        assert!(serde_json::from_str::<StudyConfig>(r#"{"speed": 3}"#).is_err());
    }
}
