//! roadrec studies: the thesis's section 6.2.1 (linear recovery) reproduced and extended.
//!
//! [`run`] takes a [`StudyConfig`] (the built-in default: ISO A, B-C, C-D, D-E over 250 m, a
//! 1560 m G-class road and the real measured profile, 10 m/s, 512 Hz), and for each road
//! generates or reads it, drives the linear quarter car over it (exact, linear hold),
//! recovers it from the accelerations with the recovery system of eq. 4.9, and measures
//! errors, IRI and ISO class of both. The result is a [`Report`] (data first), written as
//! `report.md`, `summary.json`, CSVs and PNG plots ([`plots`]).
//!
//! ```
//! let config = roadrec_study::StudyConfig::default();
//! assert_eq!(config.roads.len(), 6);
//! assert_eq!((config.speed_mps, config.rate_hz), (10.0, 512.0));
//! ```

pub mod plots;
mod run;

pub use run::{Report, RoadResult, run};

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors of a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A bad configuration file.
    #[error("{0}")]
    Config(String),
    /// A road that cannot be built or read.
    #[error(transparent)]
    Road(#[from] roadrec_road::RoadError),
    /// A model or recovery failure.
    #[error(transparent)]
    Linear(#[from] roadrec_linear::LinearError),
    /// A signal-processing failure.
    #[error(transparent)]
    Signal(#[from] roadrec_signal::SignalError),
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

/// One road of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyRoad {
    /// Name used in the report and file names.
    pub name: String,
    /// Source.
    #[serde(flatten)]
    pub source: RoadSource,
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
                StudyRoad { name: "measured".into(), source: RoadSource::MeasuredProfile },
            ],
        }
    }
}

impl StudyConfig {
    /// Reads a JSON configuration (unknown keys rejected, missing keys default).
    ///
    /// # Errors
    /// Unreadable file or invalid JSON, naming the file, line and column.
    pub fn read(path: &Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyError::Config(format!("{}: cannot read: {e}", path.display())))?;
        serde_json::from_str(&text)
            .map_err(|e| StudyError::Config(format!("{}, line {}, column {}: {e}", path.display(), e.line(), e.column())))
    }
}

/// The real measured profile (F. Sroubek, M. Sorel, J. Zak 2021; michalsorel/iri, MIT; see
/// `data/roads/`), built into the binary so the default study runs anywhere.
pub const MEASURED_PROFILE: &str = include_str!("../../../data/roads/iri_example_profile_1.txt");
