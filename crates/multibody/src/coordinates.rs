//! The coordinates of a mechanism, a leaf module that the constraint rows, the force elements
//! and the mechanism all use.
//!
//! Each moving group `i` has a pose `(p_i, R_i)`, `p_i` its centre of mass in the vehicle frame
//! and `R_i` its rotation from design (identity at design); variations and velocities are
//! world-frame twists `[dp; dtheta]`, 6 per group, with `R <- exp(dtheta) R`. Group 0 is the
//! ground (no coordinates). A body-fixed point `s` (its design position minus the design centre
//! of mass) is at `p + R s`.

use nalgebra::{UnitQuaternion, Vector3};

/// A point fixed in a group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attachment {
    /// Group index (0 = ground).
    pub group: usize,
    /// Body-fixed offset from the group's design centre of mass, m.
    pub offset_m: Vector3<f64>,
}

/// Poses of the moving groups (index `i - 1` for group `i`).
#[derive(Debug, Clone, PartialEq)]
pub struct Configuration {
    /// Centres of mass, m.
    pub position_m: Vec<Vector3<f64>>,
    /// Rotations from design.
    pub rotation: Vec<UnitQuaternion<f64>>,
}

impl Configuration {
    /// Applies a variation `delta` (6 per moving group: dp, dtheta in the world frame).
    pub fn perturbed(&self, delta: &[f64]) -> Configuration {
        let mut c = self.clone();
        for i in 0..c.position_m.len() {
            let d = &delta[6 * i..6 * i + 6];
            c.position_m[i] += Vector3::new(d[0], d[1], d[2]);
            c.rotation[i] = UnitQuaternion::from_scaled_axis(Vector3::new(d[3], d[4], d[5])) * c.rotation[i];
        }
        c
    }
}
