//! Models by name: `quarter-car`, `half-car-pitch`, `half-car-roll`, `full-car`, with
//! `key=value` parameter overrides checked against each model's parameter struct; the multibody
//! corners `double-wishbone`, `macpherson` or a model file; and `equivalent:M`, the equivalent
//! linear quarter car of mechanism `M` (thesis Table 6.1); `fitted:M`, a quarter car fitted to
//! `M`'s linearised road-to-sensor response (sensor participation matched too).

use roadrec_linear::VehicleModel;
use roadrec_linear::models::{FullCarParams, HalfCarPitchParams, HalfCarRollParams, QuarterCarParams};

/// The linear model names.
pub const LINEAR_MODELS: [&str; 4] = ["quarter-car", "half-car-pitch", "half-car-roll", "full-car"];

/// Why a model could not be chosen.
#[derive(Debug, thiserror::Error)]
pub enum ModelChoiceError {
    /// An unknown model name.
    #[error(
        "unknown model '{0}': choose quarter-car, half-car-pitch, half-car-roll, full-car, double-wishbone, macpherson, a model file (.urdf), or reduced:M, fitted:M, equivalent:M of a multibody M"
    )]
    Unknown(String),
    /// A multibody model that this build does not have yet.
    #[error(
        "model '{0}' is a multibody model and this path takes a linear model: use quarter-car, half-car-pitch, half-car-roll or full-car"
    )]
    NotBuilt(String),
    /// A `--params` entry that is not `key=value`.
    #[error("--params: '{entry}' is not key=value")]
    NotKeyValue {
        /// The entry.
        entry: String,
    },
    /// A `--params` value that is not a number.
    #[error("--params: '{value}' in '{entry}' is not a number")]
    NotANumber {
        /// The entry.
        entry: String,
        /// Its value text.
        value: String,
    },
    /// A `--params` key the model does not take.
    #[error("--params: unknown key '{key}': this model takes {known}")]
    UnknownKey {
        /// The key given.
        key: String,
        /// The keys the model takes, comma separated.
        known: String,
    },
    /// A `--params` value that is not finite.
    #[error("--params: {key} = {value} is not finite")]
    NotFinite {
        /// The key.
        key: String,
        /// Its value.
        value: f64,
    },
    /// A model file that cannot be read or parsed.
    #[error(transparent)]
    ModelFile(#[from] roadrec_multibody::ParseError),
    /// A model file whose joints and links do not assemble.
    #[error(transparent)]
    Assembly(#[from] roadrec_multibody::AssemblyError),
    /// Multibody `--params` that cannot be applied (the message names the key).
    #[error(transparent)]
    Multibody(#[from] roadrec_multibody::params::ParamsError),
    /// A model derived from a multibody corner (`reduced:`, `fitted:`, `equivalent:`) that cannot
    /// be derived.
    #[error("{kind}:{base}: {source}")]
    Derived {
        /// `reduced`, `fitted` or `equivalent`.
        kind: &'static str,
        /// The corner it is derived from.
        base: String,
        /// Why.
        source: Box<roadrec_coupling::CouplingError>,
    },
    /// Gains a single corner cannot take.
    #[error("--g-per-s {g_per_s} --h-per-s {h_per_s:?}: a single corner takes G > 0 and two finite gains (body,wheel)")]
    CornerGains {
        /// G given, 1/s.
        g_per_s: f64,
        /// H given, 1/s.
        h_per_s: Vec<f64>,
    },
    /// Parameters that do not convert to the model's parameter struct.
    #[error("--params: {0}")]
    Conversion(#[from] serde_json::Error),
    /// A parameter value the model rejects.
    #[error(transparent)]
    Model(#[from] roadrec_linear::LinearError),
}

/// A multibody model by name (`double-wishbone`, `macpherson`; `quarter-car` maps to
/// `models/quarter_car.urdf`, Table 4.1's values, for commands that need geometry) or by path.
/// `None` for the linear-only names.
///
/// # Errors
/// A model file that cannot be read, parsed or assembled.
pub fn mechanism(name: &str) -> Option<Result<roadrec_multibody::Mechanism, ModelChoiceError>> {
    use roadrec_multibody::{Mechanism, models, parse, read};
    let description = match name {
        "double-wishbone" | "macpherson" | "quarter-car" => {
            let key = if name == "quarter-car" { "quarter-car-urdf" } else { name };
            let (text, path) = models::builtin(key)?;
            parse(text, path)
        }
        other if other.ends_with(".urdf") || std::path::Path::new(other).is_file() => read(std::path::Path::new(other)),
        _ => return None,
    };
    Some(description.map_err(ModelChoiceError::from).and_then(|d| Ok(Mechanism::assemble(&d)?)))
}

/// Parses `key=value,key=value` into pairs.
///
/// # Errors
/// An entry without `=` or with a value that is not a number.
pub fn parse_params(text: &str) -> Result<Vec<(String, f64)>, ModelChoiceError> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|entry| {
            let (key, value) = entry.split_once('=').ok_or_else(|| ModelChoiceError::NotKeyValue { entry: entry.to_string() })?;
            let v: f64 = value
                .trim()
                .parse()
                .map_err(|_| ModelChoiceError::NotANumber { entry: entry.to_string(), value: value.trim().to_string() })?;
            Ok((key.trim().to_string(), v))
        })
        .collect()
}

fn apply<T: serde::Serialize + serde::de::DeserializeOwned>(base: T, params: &[(String, f64)]) -> Result<T, ModelChoiceError> {
    let mut value = serde_json::to_value(base)?;
    if let Some(map) = value.as_object_mut() {
        for (key, v) in params {
            if !map.contains_key(key) {
                let known = map.keys().map(String::as_str).collect::<Vec<_>>().join(", ");
                return Err(ModelChoiceError::UnknownKey { key: key.clone(), known });
            }
            if !v.is_finite() {
                return Err(ModelChoiceError::NotFinite { key: key.clone(), value: *v });
            }
            map.insert(key.clone(), serde_json::json!(v));
        }
    }
    Ok(serde_json::from_value(value)?)
}

/// The quarter-car parameters after overrides (for commands that need them).
///
/// # Errors
/// Unknown keys or bad values.
pub fn quarter_car_params(params: &[(String, f64)]) -> Result<QuarterCarParams, ModelChoiceError> {
    apply(QuarterCarParams::default(), params)
}

/// Builds the named model with overrides.
///
/// # Errors
/// Unknown model; a multibody model; bad parameters.
pub fn resolve(name: &str, params: &[(String, f64)]) -> Result<VehicleModel, ModelChoiceError> {
    Ok(match name {
        "quarter-car" => quarter_car_params(params)?.model()?,
        "half-car-pitch" => apply(HalfCarPitchParams::default(), params)?.model()?,
        "half-car-roll" => apply(HalfCarRollParams::default(), params)?.model()?,
        "full-car" => apply(FullCarParams::default(), params)?.model()?,
        "double-wishbone" | "macpherson" => {
            return Err(ModelChoiceError::NotBuilt(name.to_string()));
        }
        other if other.ends_with(".urdf") || other.contains('/') => {
            return Err(ModelChoiceError::NotBuilt(other.to_string()));
        }
        other => return Err(ModelChoiceError::Unknown(other.to_string())),
    })
}

/// A model for the commands that run dynamics: linear or multibody.
#[allow(clippy::large_enum_variant)] // one per command run
pub enum Chosen {
    /// A linear model.
    Linear(VehicleModel),
    /// A multibody mechanism.
    Mechanism(roadrec_multibody::Mechanism),
    /// A reduced corner derived from a mechanism (`reduced:M`).
    Reduced(roadrec_coupling::reduced::ReducedCorner),
}

impl Chosen {
    /// Resolves a model name (see the module documentation) with `--params` overrides, which
    /// only linear models take.
    ///
    /// # Errors
    /// Unknown names, bad parameters, unreadable model files, mechanisms without an equivalent.
    pub fn resolve(name: &str, params: &[(String, f64)]) -> Result<Chosen, ModelChoiceError> {
        if LINEAR_MODELS.contains(&name) {
            return Ok(Chosen::Linear(resolve(name, params)?));
        }
        // a multibody corner (alone or as the base of reduced:, fitted:, equivalent:) takes the
        // multibody --params keys
        let corner = |base: &str| -> Result<roadrec_multibody::Mechanism, ModelChoiceError> {
            let m = mechanism(base).ok_or_else(|| ModelChoiceError::Unknown(base.to_string()))??;
            Ok(roadrec_multibody::params::apply(&m, params)?)
        };
        if let Some(base) = name.strip_prefix("reduced:") {
            let m = corner(base)?;
            let r = roadrec_coupling::reduced::ReducedCorner::derive(&m).map_err(|e| ModelChoiceError::Derived {
                kind: "reduced",
                base: base.to_string(),
                source: Box::new(e),
            })?;
            return Ok(Chosen::Reduced(r));
        }
        if let Some(base) = name.strip_prefix("fitted:") {
            let m = corner(base)?;
            let (p, _) = roadrec_coupling::plant::fitted_quarter_car(&m).map_err(|e| ModelChoiceError::Derived {
                kind: "fitted",
                base: base.to_string(),
                source: Box::new(e),
            })?;
            let mut model = p.model()?;
            model.name = "fitted-quarter-car";
            return Ok(Chosen::Linear(model));
        }
        if let Some(base) = name.strip_prefix("equivalent:") {
            let m = corner(base)?;
            let (p, _) = roadrec_coupling::plant::equivalent_quarter_car(&m).map_err(|e| ModelChoiceError::Derived {
                kind: "equivalent",
                base: base.to_string(),
                source: Box::new(e),
            })?;
            let mut model = p.model()?;
            model.name = "equivalent-quarter-car";
            return Ok(Chosen::Linear(model));
        }
        match name {
            "double-wishbone" | "macpherson" => {}
            other if other.ends_with(".urdf") || std::path::Path::new(other).is_file() => {}
            other => return Err(ModelChoiceError::Unknown(other.to_string())),
        }
        Ok(Chosen::Mechanism(corner(name)?))
    }

    /// The model as a plant.
    ///
    /// # Errors
    /// A mechanism without `body` and `wheel` sensors.
    pub fn plant(&self) -> Result<roadrec_coupling::cosim::OwnedPlant<'_>, roadrec_coupling::CouplingError> {
        Ok(match self {
            Chosen::Linear(model) => Box::new(roadrec_coupling::plant::LinearPlant::new(model)),
            Chosen::Mechanism(m) => Box::new(roadrec_coupling::plant::MechanismPlant::new(m)?),
            Chosen::Reduced(r) => Box::new(r.clone()),
        })
    }

    /// Default gains for this model: the thesis's `G = 2`, `H = [8.998e6, 1.075e6]` per corner.
    ///
    /// # Errors
    /// `h` of a length the model cannot take.
    pub fn gains(&self, g_per_s: f64, h: &[f64]) -> Result<roadrec_linear::recovery::Gains, ModelChoiceError> {
        match self {
            Chosen::Linear(model) => Ok(roadrec_linear::recovery::Gains::from_list(model, g_per_s, h)?),
            Chosen::Mechanism(_) | Chosen::Reduced(_) => {
                if h.len() != 2 || !(g_per_s > 0.0 && g_per_s.is_finite()) || h.iter().any(|v| !v.is_finite()) {
                    return Err(ModelChoiceError::CornerGains { g_per_s, h_per_s: h.to_vec() });
                }
                Ok(roadrec_linear::recovery::Gains::per_corner_sized(1, 2, 1, g_per_s, [h[0], h[1]]))
            }
        }
    }
}
