//! The half cars: in pitch (front and rear axle) and in roll (left and right wheel with an
//! anti-roll bar).

use super::*;

/// Half car in pitch (thesis Fig. 3.4, eqs. 3.15-3.23): `q = [z, theta, z_front, z_rear]`.
///
/// Defaults: Table 4.1 at each end with `I_y = m a1 a2` (dynamic index 1), so that with these
/// defaults each axle behaves as the thesis quarter car (a check in the tests).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HalfCarPitchParams {
    /// (default: 1000 kg) half body mass `m`.
    pub body_mass_kg: f64,
    /// (default: 1822.5 kg m^2) pitch inertia `I_y`.
    pub pitch_inertia_kg_m2: f64,
    /// (default: 1.35 m) centre of mass to front axle `a1`.
    pub front_distance_m: f64,
    /// (default: 1.35 m) centre of mass to rear axle `a2`.
    pub rear_distance_m: f64,
    /// (default: 50 kg) front wheel mass `m1`.
    pub front_unsprung_mass_kg: f64,
    /// (default: 50 kg) rear wheel mass `m2`.
    pub rear_unsprung_mass_kg: f64,
    /// (default: 18000 N/m) `k1`.
    pub front_spring_stiffness_n_per_m: f64,
    /// (default: 18000 N/m) `k2`.
    pub rear_spring_stiffness_n_per_m: f64,
    /// (default: 1500 N s/m) `c1`.
    pub front_damping_ns_per_m: f64,
    /// (default: 1500 N s/m) `c2`.
    pub rear_damping_ns_per_m: f64,
    /// (default: 150000 N/m) `kt1`.
    pub front_tire_stiffness_n_per_m: f64,
    /// (default: 150000 N/m) `kt2`.
    pub rear_tire_stiffness_n_per_m: f64,
}

impl Default for HalfCarPitchParams {
    fn default() -> Self {
        HalfCarPitchParams {
            body_mass_kg: 1000.0,
            pitch_inertia_kg_m2: 1000.0 * 1.35 * 1.35,
            front_distance_m: 1.35,
            rear_distance_m: 1.35,
            front_unsprung_mass_kg: 50.0,
            rear_unsprung_mass_kg: 50.0,
            front_spring_stiffness_n_per_m: 18000.0,
            rear_spring_stiffness_n_per_m: 18000.0,
            front_damping_ns_per_m: 1500.0,
            rear_damping_ns_per_m: 1500.0,
            front_tire_stiffness_n_per_m: 150000.0,
            rear_tire_stiffness_n_per_m: 150000.0,
        }
    }
}

impl HalfCarPitchParams {
    /// Checks and assembles the model. Road inputs: front, rear (the rear `a1 + a2` behind).
    ///
    /// # Errors
    /// Non-positive masses, inertias, distances or stiffnesses; negative damping.
    pub fn model(&self) -> Result<VehicleModel, LinearError> {
        check_params(self)?;
        let (a1, a2) = (self.front_distance_m, self.rear_distance_m);
        let mut b =
            Builder::new(&[self.body_mass_kg, self.pitch_inertia_kg_m2, self.front_unsprung_mass_kg, self.rear_unsprung_mass_kg], 2);
        b.corner(
            Corner {
                name: "front",
                body_point: vec![1.0, -a1],
                wheel: 2,
                spring_n_per_m: self.front_spring_stiffness_n_per_m,
                damping_ns_per_m: self.front_damping_ns_per_m,
                tire_n_per_m: self.front_tire_stiffness_n_per_m,
            },
            0,
        );
        b.corner(
            Corner {
                name: "rear",
                body_point: vec![1.0, a2],
                wheel: 3,
                spring_n_per_m: self.rear_spring_stiffness_n_per_m,
                damping_ns_per_m: self.rear_damping_ns_per_m,
                tire_n_per_m: self.rear_tire_stiffness_n_per_m,
            },
            1,
        );
        Ok(b.finish(
            "half-car-pitch",
            &["body_z_m", "pitch_rad", "wheel_front_z_m", "wheel_rear_z_m"],
            vec!["road_front_m".into(), "road_rear_m".into()],
            vec![0.0, -(a1 + a2)],
            vec![0, 0],
        ))
    }
}

/// Half car in roll with an anti-roll bar (thesis Fig. 3.5, eqs. 3.24-3.33):
/// `q = [z, phi, z_left, z_right]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HalfCarRollParams {
    /// (default: 1000 kg) body mass of this axle's half `m`.
    pub body_mass_kg: f64,
    /// (default: 600.625 kg m^2 = m b^2) roll inertia `I_x`.
    pub roll_inertia_kg_m2: f64,
    /// (default: 0.775 m) centre of mass to left wheel `b1`.
    pub left_distance_m: f64,
    /// (default: 0.775 m) centre of mass to right wheel `b2`.
    pub right_distance_m: f64,
    /// (default: 50 kg) left wheel mass.
    pub left_unsprung_mass_kg: f64,
    /// (default: 50 kg) right wheel mass.
    pub right_unsprung_mass_kg: f64,
    /// (default: 18000 N/m) suspension stiffness `k`, both sides.
    pub spring_stiffness_n_per_m: f64,
    /// (default: 1500 N s/m) suspension damping `c`, both sides.
    pub damping_ns_per_m: f64,
    /// (default: 150000 N/m) tire stiffness `kt`, both sides.
    pub tire_stiffness_n_per_m: f64,
    /// (default: 25000 N m/rad) anti-roll bar torsional stiffness `kR`.
    pub anti_roll_stiffness_nm_per_rad: f64,
}

impl Default for HalfCarRollParams {
    fn default() -> Self {
        HalfCarRollParams {
            body_mass_kg: 1000.0,
            roll_inertia_kg_m2: 1000.0 * 0.775 * 0.775,
            left_distance_m: 0.775,
            right_distance_m: 0.775,
            left_unsprung_mass_kg: 50.0,
            right_unsprung_mass_kg: 50.0,
            spring_stiffness_n_per_m: 18000.0,
            damping_ns_per_m: 1500.0,
            tire_stiffness_n_per_m: 150000.0,
            anti_roll_stiffness_nm_per_rad: 25000.0,
        }
    }
}

impl HalfCarRollParams {
    /// Checks and assembles the model. Road inputs: left, right (two tracks).
    ///
    /// # Errors
    /// Non-positive masses, inertias, distances or stiffnesses; negative damping or bar.
    pub fn model(&self) -> Result<VehicleModel, LinearError> {
        check_params(self)?;
        let (b1, b2) = (self.left_distance_m, self.right_distance_m);
        let (k, c, kt) = (self.spring_stiffness_n_per_m, self.damping_ns_per_m, self.tire_stiffness_n_per_m);
        let mut b = Builder::new(&[self.body_mass_kg, self.roll_inertia_kg_m2, self.left_unsprung_mass_kg, self.right_unsprung_mass_kg], 2);
        b.corner(Corner { name: "left", body_point: vec![1.0, b1], wheel: 2, spring_n_per_m: k, damping_ns_per_m: c, tire_n_per_m: kt }, 0);
        b.corner(
            Corner { name: "right", body_point: vec![1.0, -b2], wheel: 3, spring_n_per_m: k, damping_ns_per_m: c, tire_n_per_m: kt },
            1,
        );
        b.anti_roll_bar(1, 2, 3, b1 + b2, self.anti_roll_stiffness_nm_per_rad);
        Ok(b.finish(
            "half-car-roll",
            &["body_z_m", "roll_rad", "wheel_left_z_m", "wheel_right_z_m"],
            vec!["road_left_m".into(), "road_right_m".into()],
            vec![0.0, 0.0],
            vec![0, 1],
        ))
    }
}
