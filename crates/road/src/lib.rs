//! Road profiles for roadrec.
//!
//! A [`Profile`] is elevation on a distance grid. It comes from the ISO 8608 generator
//! ([`iso8608`]), deterministic shapes ([`shapes`]) or a file ([`io`]: road CSV, two-column
//! text, ERD, OpenCRG); it is classified by its Welch PSD ([`classify`]), rated by the IRI
//! ([`iri`]) and put on a time grid at a speed ([`Profile::on_time_grid`]).
//!
//! ```
//! use roadrec_road::iso8608::{IsoRoad, RoadClass};
//! let road = IsoRoad::for_class(RoadClass::parse("C").unwrap(), 1).generate(100.0, 0.05).unwrap();
//! assert_eq!(road.elevation_m[0], 0.0);
//! ```

pub mod classify;
pub mod io;
pub mod iri;
pub mod iso8608;
mod profile;
pub mod shapes;

pub use profile::{Profile, TimedRoad};

/// Errors of road construction, analysis and file reading.
#[derive(Debug, thiserror::Error)]
pub enum RoadError {
    /// A parameter outside its admissible range.
    #[error("{name} = {value} is invalid: {expected}")]
    InvalidParameter {
        /// Parameter name with unit suffix.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What is expected.
        expected: &'static str,
    },
    /// A profile that cannot be used.
    #[error("invalid profile: {0}")]
    InvalidProfile(String),
    /// An unknown ISO 8608 class name.
    #[error("unknown road class '{0}': use A..H or a boundary such as B-C")]
    UnknownClass(String),
    /// A file that cannot be read or parsed.
    #[error("{path}{}: {message}", line.map(|l| format!(", line {l}")).unwrap_or_default())]
    File {
        /// Path as given.
        path: String,
        /// 1-based line, when known.
        line: Option<usize>,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A signal-processing failure.
    #[error(transparent)]
    Signal(#[from] roadrec_signal::SignalError),
}

impl RoadError {
    pub(crate) fn file(path: &str, line: Option<usize>, message: impl Into<String>) -> Self {
        RoadError::File { path: path.to_string(), line, message: message.into() }
    }
}

pub(crate) fn check_positive(name: &'static str, value: f64) -> Result<f64, RoadError> {
    roadrec_signal::positive(value).map_err(|expected| RoadError::InvalidParameter { name, value, expected })
}
