//! Multibody suspension models for roadrec.
//!
//! This first stage reads model files: standard URDF (links, inertias, tree joints; read with
//! urdf-rs) plus roadrec extension elements in the `roadrec` XML namespace (joints URDF lacks,
//! springs, tabulated dampers, bushings, the tire, gravity, sensors), into a checked
//! [`Description`]: plain data, exactly what the file says, with the line of every element for
//! error messages. The format is documented in `models/README.md`.
//!
//! A [`Mechanism`] is assembled from it (loops closed, fixed joints merged); [`statics`] finds
//! static equilibrium, prescribed-travel kinematics and the linearisation; [`dynamics`] gives the
//! equations of motion as a first-order system (integrated by `roadrec-coupling` with diffsol),
//! [`minimal`] the same in minimal coordinates;
//! [`envelope`] computes a tire-enveloped effective road with parry3d.
//!
//! ```
//! let model = roadrec_multibody::parse(roadrec_multibody::models::DOUBLE_WISHBONE, "double_wishbone.urdf").unwrap();
//! assert_eq!(model.links.len(), 6);
//! assert_eq!(model.degrees_of_freedom_estimate(), 2);
//! ```

mod constraints;
mod coordinates;
pub mod decay;
mod description;
pub mod dynamics;
pub mod envelope;
pub mod forces;
pub mod frames;
pub mod kinematics;
mod mechanism;
pub mod minimal;
pub mod models;
pub mod params;
mod parse;
pub mod statics;

pub use constraints::Row;
pub use description::{Bushing, Damper, Description, Joint, JointKind, Link, Sensor, Spring, Tire};
pub use mechanism::{AssemblyError, Attachment, Configuration, Element, Group, Mechanism, TireElement};
pub use parse::{ParseError, parse, read};
