//! The models a fit can vary: a linear vehicle model by its parameter struct's keys, and the
//! body-to-wheel transmissibility of a quarter car for the road-unknown case, each with the exact
//! derivatives of its state space in its parameters.

use crate::models::{FullCarParams, HalfCarPitchParams, HalfCarRollParams, QuarterCarParams};
use crate::{LinearError, StateSpace, VehicleModel};
use nalgebra::DMatrix;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// The derivative of a state space with respect to one parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Derivative {
    /// `dA/dp`.
    pub a: DMatrix<f64>,
    /// `dB/dp`.
    pub b: DMatrix<f64>,
    /// `dC/dp`.
    pub c: DMatrix<f64>,
    /// `dD/dp`.
    pub d: DMatrix<f64>,
}

/// A linear system whose matrices depend on named parameters.
pub trait Parametrised {
    /// Every parameter's name, with its unit suffix.
    fn keys(&self) -> &[String];
    /// Keys that can be identified (the rest are held at their values).
    fn can_free(&self, key: &str) -> bool;
    /// The system at `values` (one per key) and its derivatives with respect to `free` keys.
    ///
    /// # Errors
    /// Values the model refuses.
    fn system(&self, values: &[f64], free: &[usize]) -> Result<(StateSpace, Vec<Derivative>), LinearError>;
}

/// A linear model's parameter struct.
pub trait ModelParams: Serialize + DeserializeOwned + Clone {
    /// Assembles the model.
    ///
    /// # Errors
    /// Values the model refuses.
    fn assemble(&self) -> Result<VehicleModel, LinearError>;
}

macro_rules! model_params {
    ($($t:ty),*) => {$(
        impl ModelParams for $t {
            fn assemble(&self) -> Result<VehicleModel, LinearError> {
                self.model()
            }
        }
    )*};
}
model_params!(QuarterCarParams, HalfCarPitchParams, HalfCarRollParams, FullCarParams);

/// A linear vehicle model parametrised by its parameter struct's keys.
#[derive(Debug, Clone)]
pub struct VehicleParameters<T> {
    keys: Vec<String>,
    base: T,
}

impl<T: ModelParams> VehicleParameters<T> {
    /// The model with `base` giving every value (and the key order).
    ///
    /// # Errors
    /// A parameter struct that is not a map of numbers.
    pub fn new(base: T) -> Result<Self, LinearError> {
        let map = to_map(&base)?;
        Ok(VehicleParameters { keys: map.keys().cloned().collect(), base })
    }

    /// The values of `base`, in key order.
    ///
    /// # Errors
    /// A parameter struct that is not a map of numbers.
    pub fn values(&self) -> Result<Vec<f64>, LinearError> {
        Ok(to_map(&self.base)?.values().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect())
    }

    fn model(&self, values: &[f64]) -> Result<VehicleModel, LinearError> {
        let mut map = serde_json::Map::new();
        for (k, v) in self.keys.iter().zip(values) {
            map.insert(k.clone(), serde_json::json!(v));
        }
        let params: T = serde_json::from_value(serde_json::Value::Object(map))?;
        params.assemble()
    }
}

fn to_map<T: Serialize>(base: &T) -> Result<serde_json::Map<String, serde_json::Value>, LinearError> {
    match serde_json::to_value(base) {
        Ok(serde_json::Value::Object(map)) => Ok(map),
        Ok(_) => Err(LinearError::Parameters(serde::de::Error::custom("a parameter struct is a map of numbers"))),
        Err(e) => Err(LinearError::Parameters(e)),
    }
}

impl<T: ModelParams> Parametrised for VehicleParameters<T> {
    fn keys(&self) -> &[String] {
        &self.keys
    }

    fn can_free(&self, key: &str) -> bool {
        !key.ends_with("_distance_m")
    }

    fn system(&self, values: &[f64], free: &[usize]) -> Result<(StateSpace, Vec<Derivative>), LinearError> {
        let model = self.model(values)?;
        let ss = model.state_space();
        let m_inv = DMatrix::from_diagonal(&model.m.diagonal().map(|v| 1.0 / v));
        let n = model.dof();
        let mut derivatives = Vec::with_capacity(free.len());
        for &j in free {
            // affine in p: the central difference is the derivative to rounding
            let h = 1e-3 * values[j].abs().max(1e-300);
            let (mut up, mut down) = (values.to_vec(), values.to_vec());
            up[j] += h;
            down[j] -= h;
            let (hi, lo) = (self.model(&up)?, self.model(&down)?);
            let dm = (&hi.m - &lo.m) / (2.0 * h);
            let dc = (&hi.c - &lo.c) / (2.0 * h);
            let dk = (&hi.k - &lo.k) / (2.0 * h);
            let df = (&hi.f - &lo.f) / (2.0 * h);
            let dm_inv = -(&m_inv * dm * &m_inv);
            let d_mk = -(&dm_inv * &model.k + &m_inv * dk);
            let d_mc = -(&dm_inv * &model.c + &m_inv * dc);
            let d_mf = &dm_inv * &model.f + &m_inv * df;
            let mut a = DMatrix::zeros(2 * n, 2 * n);
            a.view_mut((n, 0), (n, n)).copy_from(&d_mk);
            a.view_mut((n, n), (n, n)).copy_from(&d_mc);
            let mut b = DMatrix::zeros(2 * n, model.roads());
            b.view_mut((n, 0), (n, model.roads())).copy_from(&d_mf);
            let mut acceleration = DMatrix::zeros(n, 2 * n);
            acceleration.view_mut((0, 0), (n, n)).copy_from(&d_mk);
            acceleration.view_mut((0, n), (n, n)).copy_from(&d_mc);
            derivatives.push(Derivative { a, b, c: &model.sensors * acceleration, d: &model.sensors * d_mf });
        }
        Ok((ss, derivatives))
    }
}

/// The body of a quarter car driven by its wheel's acceleration (see the module
/// documentation): input `z_w''`, output `z_s''`, keys `sprung_mass_kg`,
/// `spring_stiffness_n_per_m`, `damping_ns_per_m`. Only the ratios to the sprung mass matter,
/// so the mass must be held.
#[derive(Debug, Clone)]
pub struct Transmissibility {
    keys: Vec<String>,
}

impl Default for Transmissibility {
    fn default() -> Self {
        Transmissibility { keys: ["sprung_mass_kg", "spring_stiffness_n_per_m", "damping_ns_per_m"].map(String::from).to_vec() }
    }
}

impl Parametrised for Transmissibility {
    fn keys(&self) -> &[String] {
        &self.keys
    }

    fn can_free(&self, _key: &str) -> bool {
        true
    }

    fn system(&self, values: &[f64], free: &[usize]) -> Result<(StateSpace, Vec<Derivative>), LinearError> {
        let ms = crate::check_positive("sprung_mass_kg", values[0])?;
        let k = crate::check_positive("spring_stiffness_n_per_m", values[1])?;
        let c = crate::check_non_negative("damping_ns_per_m", values[2])?;
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / ms, -c / ms]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, -1.0]);
        let out = DMatrix::from_row_slice(1, 2, &[-k / ms, -c / ms]);
        let ss = StateSpace { a, b, c: out, d: DMatrix::zeros(1, 1) };
        let derivative = |dk: f64, dc: f64| Derivative {
            a: DMatrix::from_row_slice(2, 2, &[0.0, 0.0, -dk, -dc]),
            b: DMatrix::zeros(2, 1),
            c: DMatrix::from_row_slice(1, 2, &[-dk, -dc]),
            d: DMatrix::zeros(1, 1),
        };
        let derivatives = free
            .iter()
            .map(|&j| match j {
                0 => derivative(-k / (ms * ms), -c / (ms * ms)),
                1 => derivative(1.0 / ms, 0.0),
                _ => derivative(0.0, 1.0 / ms),
            })
            .collect();
        Ok((ss, derivatives))
    }
}
