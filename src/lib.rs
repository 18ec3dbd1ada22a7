//! roadrec: road profile recovery from vertical body and wheel accelerations.
//!
//! The binary `roadrec` is the user-facing contract (see `README.md` and `docs/`); this
//! library is its thin facade: model selection by name, acceleration and output CSV files.
//! The work happens in the crates it re-exports:
//!
//! - [`signal`]: holds, Butterworth filters, zero-phase filtering, Welch PSD;
//! - [`road`]: profiles, ISO 8608, shapes, classification, IRI, road files;
//! - [`linear`]: linear vehicle models and the recovery system of thesis eq. 4.9;
//! - [`study`]: the default study, its report and plots.
//!
//! ```
//! let params = roadrec::model_choice::parse_params("sprung_mass_kg=450").unwrap();
//! let model = roadrec::model_choice::resolve("quarter-car", &params).unwrap();
//! assert_eq!(model.m[(0, 0)], 450.0);
//! ```

pub use roadrec_coupling as coupling;
pub use roadrec_linear as linear;
pub use roadrec_multibody as multibody;
pub use roadrec_road as road;
pub use roadrec_signal as signal;
pub use roadrec_study as study;

pub mod cli;
pub mod files;
pub mod model_choice;
