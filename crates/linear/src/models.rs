//! Quarter, half (pitch; roll with anti-roll bar) and full (7 DOF) car models.
//!
//! Every model is assembled the same way, from its potential and dissipation functions, so
//! the matrices are symmetric by construction (the thesis's printed full-car K, eq. 3.45, is
//! garbled; this derivation is tested against its equations of motion 3.34-3.40):
//! - a corner `i` joins body point `z_Bi = g_i . q_body` to wheel `z_Wi`: suspension deflection
//!   `d_i = z_Bi - z_Wi`, energy `ks_i d_i^2 / 2`, dissipation `cs_i d_i'^2 / 2`;
//! - its tire joins the wheel to the road `w_i`: energy `kt_i (z_Wi - w_i)^2 / 2`, so
//!   `F[wheel_i, road_i] = kt_i`;
//! - an anti-roll bar of torsional stiffness `kR` between wheels `l`, `r` at track `W` stores
//!   `kR (phi - (z_Wl - z_Wr) / W)^2 / 2` (thesis eq. 3.33).
//!
//! Coordinates are deviations from static equilibrium (gravity drops out of a linear model),
//! z up. Body points follow ISO 8855: a point at `(x, y)` from the centre of mass moves
//! `z + y phi - x theta` (roll `phi` about x, left side up; pitch `theta` about y, nose down).

use crate::{LinearError, StateSpace, check_non_negative, check_positive};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// One suspension corner.
#[derive(Debug, Clone, PartialEq)]
pub struct Corner {
    /// Short name: "", "front", "rear", "left", "right", "fl", ...
    pub name: &'static str,
    /// Coefficients of the body coordinates giving the body point's vertical position.
    pub body_point: Vec<f64>,
    /// Index of the wheel coordinate.
    pub wheel: usize,
    /// Suspension stiffness, N/m.
    pub spring_n_per_m: f64,
    /// Suspension damping, N s/m.
    pub damping_ns_per_m: f64,
    /// Tire stiffness, N/m.
    pub tire_n_per_m: f64,
}

/// An assembled linear model `M q'' + C q' + K q = F w`.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleModel {
    /// Model name.
    pub name: &'static str,
    /// Coordinate names.
    pub coordinates: Vec<String>,
    /// Mass matrix, kg (kg m^2 for rotations).
    pub m: DMatrix<f64>,
    /// Damping matrix.
    pub c: DMatrix<f64>,
    /// Stiffness matrix.
    pub k: DMatrix<f64>,
    /// Road input matrix (one column per road input).
    pub f: DMatrix<f64>,
    /// Sensor matrix: sensor accelerations = `S q''` (body points of each corner, then wheels).
    pub sensors: DMatrix<f64>,
    /// Sensor names, CSV column headers (`body_acc_mps2`, `wheel_front_acc_mps2`, ...).
    pub sensor_names: Vec<String>,
    /// Road input names (`road_m`, `road_front_m`, ...).
    pub road_names: Vec<String>,
    /// Corners, in sensor order.
    pub corners: Vec<Corner>,
    /// Longitudinal position of each road input relative to the first, m (behind is
    /// negative): the rear wheels of a car see the front road `wheelbase / speed` later.
    pub road_offsets_m: Vec<f64>,
    /// Which road profile (0: left/only, 1: right) feeds each road input.
    pub road_track: Vec<usize>,
}

/// Checks every field of a parameter struct by its unit: damping (`_ns_per_m`) and anti-roll
/// bars (`anti_roll_`) must be finite and non-negative, every other field (masses, inertias,
/// distances, stiffnesses) finite and positive. Reading the fields through serde keeps the rule
/// in one place for all models.
///
/// # Errors
/// [`LinearError::InvalidParameter`] naming the first offending field.
fn check_params<T: Serialize>(params: &T) -> Result<(), LinearError> {
    let value = serde_json::to_value(params).map_err(|e| LinearError::InvalidParameter {
        name: e.to_string(),
        value: f64::NAN,
        expected: "a serialisable parameter set",
    })?;
    let Some(fields) = value.as_object() else { return Ok(()) };
    for (name, v) in fields {
        // serde_json writes non-finite floats as null
        let v = v.as_f64().unwrap_or(f64::NAN);
        if name.ends_with("_ns_per_m") || name.contains("anti_roll_") {
            check_non_negative(name, v)?;
        } else {
            check_positive(name, v)?;
        }
    }
    Ok(())
}

struct Builder {
    n: usize,
    m: DMatrix<f64>,
    c: DMatrix<f64>,
    k: DMatrix<f64>,
    f: DMatrix<f64>,
    corners: Vec<Corner>,
}

impl Builder {
    fn new(masses: &[f64], roads: usize) -> Self {
        let n = masses.len();
        Builder {
            n,
            m: DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(masses)),
            c: DMatrix::zeros(n, n),
            k: DMatrix::zeros(n, n),
            f: DMatrix::zeros(n, roads),
            corners: Vec::new(),
        }
    }

    /// Adds `coefficient * v v^T` to `matrix`.
    fn add_outer(matrix: &mut DMatrix<f64>, v: &[f64], coefficient: f64) {
        for i in 0..v.len() {
            for j in 0..v.len() {
                matrix[(i, j)] += coefficient * v[i] * v[j];
            }
        }
    }

    fn corner(&mut self, corner: Corner, road: usize) {
        let mut v = vec![0.0; self.n];
        v[..corner.body_point.len()].copy_from_slice(&corner.body_point);
        v[corner.wheel] -= 1.0;
        Self::add_outer(&mut self.k, &v, corner.spring_n_per_m);
        Self::add_outer(&mut self.c, &v, corner.damping_ns_per_m);
        self.k[(corner.wheel, corner.wheel)] += corner.tire_n_per_m;
        self.f[(corner.wheel, road)] += corner.tire_n_per_m;
        self.corners.push(corner);
    }

    fn anti_roll_bar(&mut self, roll: usize, left_wheel: usize, right_wheel: usize, track_m: f64, stiffness: f64) {
        let mut v = vec![0.0; self.n];
        v[roll] = 1.0;
        v[left_wheel] -= 1.0 / track_m;
        v[right_wheel] += 1.0 / track_m;
        Self::add_outer(&mut self.k, &v, stiffness);
    }

    fn finish(
        self,
        name: &'static str,
        coordinates: &[&str],
        road_names: Vec<String>,
        road_offsets_m: Vec<f64>,
        road_track: Vec<usize>,
    ) -> VehicleModel {
        let corners = self.corners;
        let count = corners.len();
        let mut sensors = DMatrix::zeros(2 * count, self.n);
        let mut sensor_names = Vec::with_capacity(2 * count);
        for (i, corner) in corners.iter().enumerate() {
            for (j, &g) in corner.body_point.iter().enumerate() {
                sensors[(i, j)] = g;
            }
            sensors[(count + i, corner.wheel)] = 1.0;
        }
        let suffix = |c: &Corner| {
            if c.name.is_empty() { String::new() } else { format!("_{}", c.name) }
        };
        sensor_names.extend(corners.iter().map(|c| format!("body{}_acc_mps2", suffix(c))));
        sensor_names.extend(corners.iter().map(|c| format!("wheel{}_acc_mps2", suffix(c))));
        VehicleModel {
            name,
            coordinates: coordinates.iter().map(|s| s.to_string()).collect(),
            m: self.m,
            c: self.c,
            k: self.k,
            f: self.f,
            sensors,
            sensor_names,
            road_names,
            corners,
            road_offsets_m,
            road_track,
        }
    }
}

/// Quarter car (thesis Fig. 3.3, eqs. 3.10-3.14), defaults from Table 4.1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuarterCarParams {
    /// (default: 500 kg) sprung mass `ms`.
    pub sprung_mass_kg: f64,
    /// (default: 50 kg) unsprung mass `mu`.
    pub unsprung_mass_kg: f64,
    /// (default: 18000 N/m) suspension stiffness `ks`.
    pub spring_stiffness_n_per_m: f64,
    /// (default: 1500 N s/m) suspension damping `cs`.
    pub damping_ns_per_m: f64,
    /// (default: 150000 N/m) tire stiffness `kt`.
    pub tire_stiffness_n_per_m: f64,
}

impl Default for QuarterCarParams {
    fn default() -> Self {
        QuarterCarParams {
            sprung_mass_kg: 500.0,
            unsprung_mass_kg: 50.0,
            spring_stiffness_n_per_m: 18000.0,
            damping_ns_per_m: 1500.0,
            tire_stiffness_n_per_m: 150000.0,
        }
    }
}

/// The parameter keys accepted by `--params`, in the order of the design contract.
pub const QUARTER_CAR_KEYS: [&str; 5] =
    ["sprung_mass_kg", "unsprung_mass_kg", "spring_stiffness_n_per_m", "damping_ns_per_m", "tire_stiffness_n_per_m"];

impl QuarterCarParams {
    /// Sets one parameter by its key.
    ///
    /// # Errors
    /// An unknown key (the message lists the known ones).
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), LinearError> {
        match key {
            "sprung_mass_kg" => self.sprung_mass_kg = value,
            "unsprung_mass_kg" => self.unsprung_mass_kg = value,
            "spring_stiffness_n_per_m" => self.spring_stiffness_n_per_m = value,
            "damping_ns_per_m" => self.damping_ns_per_m = value,
            "tire_stiffness_n_per_m" => self.tire_stiffness_n_per_m = value,
            _ => {
                return Err(LinearError::InvalidParameter {
                    name: key.to_string(),
                    value,
                    expected: "a known key: sprung_mass_kg, unsprung_mass_kg, spring_stiffness_n_per_m, damping_ns_per_m, tire_stiffness_n_per_m",
                });
            }
        }
        Ok(())
    }

    /// Values in [`QUARTER_CAR_KEYS`] order.
    pub fn values(&self) -> [f64; 5] {
        [self.sprung_mass_kg, self.unsprung_mass_kg, self.spring_stiffness_n_per_m, self.damping_ns_per_m, self.tire_stiffness_n_per_m]
    }

    /// Checks and assembles the model: `q = [z1 (body), z2 (wheel)]`.
    ///
    /// # Errors
    /// Non-positive masses or stiffnesses, negative damping.
    pub fn model(&self) -> Result<VehicleModel, LinearError> {
        check_params(self)?;
        let mut b = Builder::new(&[self.sprung_mass_kg, self.unsprung_mass_kg], 1);
        b.corner(
            Corner {
                name: "",
                body_point: vec![1.0],
                wheel: 1,
                spring_n_per_m: self.spring_stiffness_n_per_m,
                damping_ns_per_m: self.damping_ns_per_m,
                tire_n_per_m: self.tire_stiffness_n_per_m,
            },
            0,
        );
        Ok(b.finish("quarter-car", &["body_z_m", "wheel_z_m"], vec!["road_m".into()], vec![0.0], vec![0]))
    }
}

mod half_car;
pub use half_car::{HalfCarPitchParams, HalfCarRollParams};

/// Full car, 7 DOF (thesis Fig. 3.6, eqs. 3.34-3.42): `q = [z, phi, theta, z_fl, z_fr, z_rl,
/// z_rr]`, anti-roll bars front and rear.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FullCarParams {
    /// (default: 2000 kg) body mass.
    pub body_mass_kg: f64,
    /// (default: 1201.25 kg m^2) roll inertia `I_x`.
    pub roll_inertia_kg_m2: f64,
    /// (default: 3645 kg m^2) pitch inertia `I_y`.
    pub pitch_inertia_kg_m2: f64,
    /// (default: 1.35 m) centre of mass to front axle `a1`.
    pub front_distance_m: f64,
    /// (default: 1.35 m) centre of mass to rear axle `a2`.
    pub rear_distance_m: f64,
    /// (default: 0.775 m) centre of mass to left wheels `b1`.
    pub left_distance_m: f64,
    /// (default: 0.775 m) centre of mass to right wheels `b2`.
    pub right_distance_m: f64,
    /// (default: 50 kg) each front wheel.
    pub front_unsprung_mass_kg: f64,
    /// (default: 50 kg) each rear wheel.
    pub rear_unsprung_mass_kg: f64,
    /// (default: 18000 N/m) `kf`.
    pub front_spring_stiffness_n_per_m: f64,
    /// (default: 18000 N/m) `kr`.
    pub rear_spring_stiffness_n_per_m: f64,
    /// (default: 1500 N s/m) `cf`.
    pub front_damping_ns_per_m: f64,
    /// (default: 1500 N s/m) `cr`.
    pub rear_damping_ns_per_m: f64,
    /// (default: 150000 N/m) `ktf`.
    pub front_tire_stiffness_n_per_m: f64,
    /// (default: 150000 N/m) `ktr`.
    pub rear_tire_stiffness_n_per_m: f64,
    /// (default: 25000 N m/rad) front anti-roll bar `kR` (the thesis has only this one).
    pub front_anti_roll_stiffness_nm_per_rad: f64,
    /// (default: 0 N m/rad) rear anti-roll bar.
    pub rear_anti_roll_stiffness_nm_per_rad: f64,
}

impl Default for FullCarParams {
    fn default() -> Self {
        FullCarParams {
            body_mass_kg: 2000.0,
            roll_inertia_kg_m2: 2000.0 * 0.775 * 0.775,
            pitch_inertia_kg_m2: 2000.0 * 1.35 * 1.35,
            front_distance_m: 1.35,
            rear_distance_m: 1.35,
            left_distance_m: 0.775,
            right_distance_m: 0.775,
            front_unsprung_mass_kg: 50.0,
            rear_unsprung_mass_kg: 50.0,
            front_spring_stiffness_n_per_m: 18000.0,
            rear_spring_stiffness_n_per_m: 18000.0,
            front_damping_ns_per_m: 1500.0,
            rear_damping_ns_per_m: 1500.0,
            front_tire_stiffness_n_per_m: 150000.0,
            rear_tire_stiffness_n_per_m: 150000.0,
            front_anti_roll_stiffness_nm_per_rad: 25000.0,
            rear_anti_roll_stiffness_nm_per_rad: 0.0,
        }
    }
}

impl FullCarParams {
    /// Checks and assembles the model. Road inputs: fl, fr, rl, rr (left track feeds the left
    /// wheels, the rear ones `a1 + a2` behind).
    ///
    /// # Errors
    /// Non-positive masses, inertias, distances or stiffnesses; negative damping or bars.
    pub fn model(&self) -> Result<VehicleModel, LinearError> {
        check_params(self)?;
        let (a1, a2, b1, b2) = (self.front_distance_m, self.rear_distance_m, self.left_distance_m, self.right_distance_m);
        let mu = self.front_unsprung_mass_kg;
        let mr = self.rear_unsprung_mass_kg;
        let mut b = Builder::new(&[self.body_mass_kg, self.roll_inertia_kg_m2, self.pitch_inertia_kg_m2, mu, mu, mr, mr], 4);
        let (kf, cf, ktf) = (self.front_spring_stiffness_n_per_m, self.front_damping_ns_per_m, self.front_tire_stiffness_n_per_m);
        let (kr, cr, ktr) = (self.rear_spring_stiffness_n_per_m, self.rear_damping_ns_per_m, self.rear_tire_stiffness_n_per_m);
        b.corner(
            Corner { name: "fl", body_point: vec![1.0, b1, -a1], wheel: 3, spring_n_per_m: kf, damping_ns_per_m: cf, tire_n_per_m: ktf },
            0,
        );
        b.corner(
            Corner { name: "fr", body_point: vec![1.0, -b2, -a1], wheel: 4, spring_n_per_m: kf, damping_ns_per_m: cf, tire_n_per_m: ktf },
            1,
        );
        b.corner(
            Corner { name: "rl", body_point: vec![1.0, b1, a2], wheel: 5, spring_n_per_m: kr, damping_ns_per_m: cr, tire_n_per_m: ktr },
            2,
        );
        b.corner(
            Corner { name: "rr", body_point: vec![1.0, -b2, a2], wheel: 6, spring_n_per_m: kr, damping_ns_per_m: cr, tire_n_per_m: ktr },
            3,
        );
        b.anti_roll_bar(1, 3, 4, b1 + b2, self.front_anti_roll_stiffness_nm_per_rad);
        b.anti_roll_bar(1, 5, 6, b1 + b2, self.rear_anti_roll_stiffness_nm_per_rad);
        Ok(b.finish(
            "full-car",
            &["body_z_m", "roll_rad", "pitch_rad", "wheel_fl_z_m", "wheel_fr_z_m", "wheel_rl_z_m", "wheel_rr_z_m"],
            vec!["road_fl_m".into(), "road_fr_m".into(), "road_rl_m".into(), "road_rr_m".into()],
            vec![0.0, 0.0, -(a1 + a2), -(a1 + a2)],
            vec![0, 1, 0, 1],
        ))
    }
}

impl VehicleModel {
    /// Names of the states `[q, q']`, unit-suffixed: the coordinates (`body_z_m`, `pitch_rad`)
    /// and their rates (`body_z_rate_mps`, `pitch_rate_rad_per_s`).
    pub fn state_names(&self) -> Vec<String> {
        let mut names = self.coordinates.clone();
        names.extend(self.coordinates.iter().map(|c| {
            if let Some(base) = c.strip_suffix("_m") {
                format!("{base}_rate_mps")
            } else if let Some(base) = c.strip_suffix("_rad") {
                format!("{base}_rate_rad_per_s")
            } else {
                format!("{c}_rate")
            }
        }));
        names
    }

    /// Number of coordinates.
    pub fn dof(&self) -> usize {
        self.m.nrows()
    }

    /// Number of road inputs.
    pub fn roads(&self) -> usize {
        self.f.ncols()
    }

    /// Number of sensor outputs.
    pub fn outputs(&self) -> usize {
        self.sensors.nrows()
    }

    /// The state-space form of thesis eq. 4.4 with sensor outputs.
    pub fn state_space(&self) -> StateSpace {
        StateSpace::from_model(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_matrix_eq(got: &DMatrix<f64>, want: &DMatrix<f64>, what: &str) {
        // exact arithmetic on products of parameters: 1e-12 relative to the largest entry
        let scale = want.amax().max(1.0);
        assert!((got - want).amax() <= 1e-12 * scale, "{what}: got {got}, want {want}");
    }

    /// Thesis eq. 3.14 verbatim.
    #[test]
    fn quarter_car_matches_eq_3_14() {
        let p = QuarterCarParams::default();
        let model = p.model().unwrap();
        let (ks, cs, kt) = (18000.0, 1500.0, 150000.0);
        assert_matrix_eq(&model.k, &DMatrix::from_row_slice(2, 2, &[ks, -ks, -ks, ks + kt]), "K");
        assert_matrix_eq(&model.c, &DMatrix::from_row_slice(2, 2, &[cs, -cs, -cs, cs]), "C");
        assert_matrix_eq(&model.f, &DMatrix::from_row_slice(2, 1, &[0.0, kt]), "F");
    }

    /// Thesis eqs. 3.21-3.23 verbatim, with unequal front and rear values.
    #[test]
    fn half_car_pitch_matches_eqs_3_21_to_3_23() {
        let p = HalfCarPitchParams {
            front_distance_m: 1.1,
            rear_distance_m: 1.6,
            front_spring_stiffness_n_per_m: 17000.0,
            rear_spring_stiffness_n_per_m: 21000.0,
            front_damping_ns_per_m: 1300.0,
            rear_damping_ns_per_m: 1700.0,
            front_tire_stiffness_n_per_m: 160000.0,
            rear_tire_stiffness_n_per_m: 170000.0,
            ..Default::default()
        };
        let model = p.model().unwrap();
        let (a1, a2, k1, k2, c1, c2, kt1, kt2) = (1.1, 1.6, 17000.0, 21000.0, 1300.0, 1700.0, 160000.0, 170000.0);
        #[rustfmt::skip]
        let c = DMatrix::from_row_slice(4, 4, &[
            c1 + c2, a2 * c2 - a1 * c1, -c1, -c2,
            a2 * c2 - a1 * c1, c1 * a1 * a1 + c2 * a2 * a2, a1 * c1, -a2 * c2,
            -c1, a1 * c1, c1, 0.0,
            -c2, -a2 * c2, 0.0, c2]);
        #[rustfmt::skip]
        let k = DMatrix::from_row_slice(4, 4, &[
            k1 + k2, a2 * k2 - a1 * k1, -k1, -k2,
            a2 * k2 - a1 * k1, k1 * a1 * a1 + k2 * a2 * a2, a1 * k1, -a2 * k2,
            -k1, a1 * k1, k1 + kt1, 0.0,
            -k2, -a2 * k2, 0.0, k2 + kt2]);
        assert_matrix_eq(&model.c, &c, "C (3.21)");
        assert_matrix_eq(&model.k, &k, "K (3.22)");
        assert_matrix_eq(&model.f, &DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 0.0, 0.0, kt1, 0.0, 0.0, kt2]), "F (3.23)");
    }

    /// Thesis eqs. 3.30-3.32 verbatim, asymmetric b1 != b2.
    #[test]
    fn half_car_roll_matches_eqs_3_30_to_3_32() {
        let p = HalfCarRollParams { left_distance_m: 0.7, right_distance_m: 0.8, ..Default::default() };
        let model = p.model().unwrap();
        let (b1, b2, k, c, kt, kr) = (0.7, 0.8, 18000.0, 1500.0, 150000.0, 25000.0);
        let w = b1 + b2;
        #[rustfmt::skip]
        let cm = DMatrix::from_row_slice(4, 4, &[
            2.0 * c, c * b1 - c * b2, -c, -c,
            c * b1 - c * b2, c * b1 * b1 + c * b2 * b2, -c * b1, c * b2,
            -c, -c * b1, c, 0.0,
            -c, c * b2, 0.0, c]);
        #[rustfmt::skip]
        let km = DMatrix::from_row_slice(4, 4, &[
            2.0 * k, k * b1 - k * b2, -k, -k,
            k * b1 - k * b2, k * b1 * b1 + k * b2 * b2 + kr, -k * b1 - kr / w, k * b2 + kr / w,
            -k, -k * b1 - kr / w, k + kt + kr / (w * w), -kr / (w * w),
            -k, k * b2 + kr / w, -kr / (w * w), k + kt + kr / (w * w)]);
        assert_matrix_eq(&model.c, &cm, "C (3.30)");
        assert_matrix_eq(&model.k, &km, "K (3.31)");
    }

    /// The full car against its equations of motion 3.34-3.40, evaluated at random
    /// coordinates: `K q` and `C q'` must equal the equations' spring and damper terms. The
    /// thesis's printed wheel numbering puts wheel 3 at `-b1` and wheel 4 at `+b2`; with `b1 =
    /// b2` (so the numbering question does not arise) wheel 3 is rear-right and 4 rear-left.
    /// The rear anti-roll bar is off, as in the thesis.
    #[test]
    fn full_car_matches_equations_of_motion_3_34_to_3_40() {
        let p = FullCarParams {
            front_distance_m: 1.2,
            rear_distance_m: 1.5,
            left_distance_m: 0.8,
            right_distance_m: 0.8,
            front_spring_stiffness_n_per_m: 17000.0,
            rear_spring_stiffness_n_per_m: 19000.0,
            front_damping_ns_per_m: 1400.0,
            rear_damping_ns_per_m: 1600.0,
            ..Default::default()
        };
        let model = p.model().unwrap();
        let (a1, a2, b1, b2) = (1.2, 1.5, 0.8, 0.8);
        let (kf, kr, cf, cr, ktf, ktr, k_r) = (17000.0, 19000.0, 1400.0, 1600.0, 150000.0, 150000.0, 25000.0);
        let w = b1 + b2;
        // thesis coordinates [x, phi, theta, x1 (fl), x2 (fr), x3 (rr), x4 (rl)]
        let q = [0.013, -0.021, 0.017, 0.005, -0.008, 0.011, -0.004];
        let (x, ph, th, x1, x2, x3, x4) = (q[0], q[1], q[2], q[3], q[4], q[5], q[6]);
        let d1 = x - x1 + b1 * ph - a1 * th;
        let d2 = x - x2 - b2 * ph - a1 * th;
        let d3 = x - x3 - b1 * ph + a2 * th;
        let d4 = x - x4 + b2 * ph + a2 * th;
        let bar = ph - (x1 - x2) / w;
        let eom = [
            kf * d1 + kf * d2 + kr * d3 + kr * d4,
            b1 * kf * d1 - b2 * kf * d2 - b1 * kr * d3 + b2 * kr * d4 + k_r * bar,
            -a1 * kf * d1 - a1 * kf * d2 + a2 * kr * d3 + a2 * kr * d4,
            -kf * d1 - k_r / w * bar + ktf * x1,
            -kf * d2 + k_r / w * bar + ktf * x2,
            -kr * d3 + ktr * x3,
            -kr * d4 + ktr * x4,
        ];
        // our order: [z, phi, theta, fl, fr, rl, rr] -> thesis x3 = rr (index 6), x4 = rl (5)
        let ours = nalgebra::DVector::from_column_slice(&[x, ph, th, x1, x2, x4, x3]);
        let kq = &model.k * &ours;
        let mapped = [kq[0], kq[1], kq[2], kq[3], kq[4], kq[6], kq[5]];
        for i in 0..7 {
            assert!((mapped[i] - eom[i]).abs() <= 1e-9 * (1.0 + eom[i].abs()), "row {i}: K q = {} vs EoM {}", mapped[i], eom[i]);
        }
        // damping rows: the same with c in place of k and no tire or bar terms
        let cq = &model.c * &ours;
        let ceom = [
            cf * d1 + cf * d2 + cr * d3 + cr * d4,
            b1 * cf * d1 - b2 * cf * d2 - b1 * cr * d3 + b2 * cr * d4,
            -a1 * cf * d1 - a1 * cf * d2 + a2 * cr * d3 + a2 * cr * d4,
            -cf * d1,
            -cf * d2,
            -cr * d3,
            -cr * d4,
        ];
        let cmapped = [cq[0], cq[1], cq[2], cq[3], cq[4], cq[6], cq[5]];
        for i in 0..7 {
            assert!((cmapped[i] - ceom[i]).abs() <= 1e-9 * (1.0 + ceom[i].abs()), "row {i}: C q' = {} vs EoM {}", cmapped[i], ceom[i]);
        }
        assert_eq!(model.k.transpose(), model.k);
    }

    /// Every default assembles, and the unit-based check names the offending field of any model.
    #[test]
    fn defaults_assemble_and_checks_name_the_field() {
        QuarterCarParams::default().model().unwrap();
        HalfCarPitchParams::default().model().unwrap();
        HalfCarRollParams::default().model().unwrap();
        FullCarParams::default().model().unwrap();
        let p = FullCarParams { rear_tire_stiffness_n_per_m: 0.0, ..Default::default() };
        assert!(p.model().unwrap_err().to_string().contains("rear_tire_stiffness_n_per_m"));
        let p = HalfCarRollParams { anti_roll_stiffness_nm_per_rad: -1.0, ..Default::default() };
        assert!(p.model().unwrap_err().to_string().contains("anti_roll_stiffness_nm_per_rad"));
        // zero damping and zero bars are admissible
        FullCarParams { front_damping_ns_per_m: 0.0, front_anti_roll_stiffness_nm_per_rad: 0.0, ..Default::default() }.model().unwrap();
    }

    #[test]
    fn rejects_non_physical_parameters() {
        let p = QuarterCarParams { sprung_mass_kg: -1.0, ..Default::default() };
        assert!(p.model().unwrap_err().to_string().contains("sprung_mass_kg"));
        let p = QuarterCarParams { damping_ns_per_m: f64::NAN, ..Default::default() };
        assert!(p.model().is_err());
        let mut p = QuarterCarParams::default();
        assert!(p.set("mass", 3.0).is_err());
    }
}
