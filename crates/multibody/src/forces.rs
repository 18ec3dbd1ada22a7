//! Applied forces as group wrenches: force at the centre of mass and torque about it, world
//! frame, 6 per moving group (the same layout as the twists, so power = f . v).
//!
//! Laws (see `models/README.md`): gravity `m g`; spring `F_compression = k (L0 - L)` along the
//! line of its points; damper `F_tension = table(dL/dt)`, linear interpolation and linear
//! extrapolation of the end segments; bushing `[F; M] = -K [d; theta] - D [v; omega]` on body 2
//! in the bushing frame fixed in body 1 (`theta`: rotation vector of the relative rotation);
//! tire `Fz = kt (R0 - (z_wc - z_road)) - ct z_wc'`, clipped at 0 when lift-off is allowed.

use crate::mechanism::{Attachment, Configuration, Element, Mechanism};
use nalgebra::{Matrix3, Vector3};

/// What the force evaluation needs besides the configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Road height under the tire, m.
    pub road_m: f64,
    /// Whether gravity acts.
    pub gravity: bool,
    /// Whether the tire acts.
    pub tire: bool,
}

impl Default for Inputs {
    fn default() -> Self {
        Inputs { road_m: 0.0, gravity: true, tire: true }
    }
}

/// Damper force of a table at `velocity` (linear inside, end segments extended).
pub fn table_force(velocity: &[f64], force: &[f64], v: f64) -> f64 {
    let n = velocity.len();
    let k = velocity.partition_point(|&x| x <= v).clamp(1, n - 1);
    let (v0, v1, f0, f1) = (velocity[k - 1], velocity[k], force[k - 1], force[k]);
    f0 + (f1 - f0) * (v - v0) / (v1 - v0)
}

fn apply(m: &Mechanism, c: &Configuration, out: &mut [f64], at: &Attachment, force: Vector3<f64>, torque: Vector3<f64>) {
    if at.group == 0 {
        return;
    }
    let arm = c.rotation[at.group - 1] * at.offset_m;
    let _ = m;
    let base = 6 * (at.group - 1);
    let t = torque + arm.cross(&force);
    for k in 0..3 {
        out[base + k] += force[k];
        out[base + 3 + k] += t[k];
    }
}

/// Length and rate of the line between two attachments.
pub fn length_and_rate(m: &Mechanism, c: &Configuration, velocity: &[f64], ends: &[Attachment; 2]) -> (f64, f64, Vector3<f64>) {
    let e = m.point(c, &ends[1]) - m.point(c, &ends[0]);
    let length = e.norm();
    let n = e / length;
    let rate = (m.point_velocity(c, velocity, &ends[1]) - m.point_velocity(c, velocity, &ends[0])).dot(&n);
    (length, rate, n)
}

/// A bushing's force and moment on body 2 at its point (world frame): `[F; M] = -K [d; theta] -
/// D [v; omega]` in the bushing frame fixed in body 1.
fn bushing_wrench(
    m: &Mechanism,
    c: &Configuration,
    velocity: &[f64],
    ends: &[Attachment; 2],
    frame: &Matrix3<f64>,
    stiffness: &[f64; 6],
    damping: &[f64; 6],
) -> (Vector3<f64>, Vector3<f64>) {
    let r1 = if ends[0].group == 0 { Matrix3::identity() } else { *c.rotation[ends[0].group - 1].to_rotation_matrix().matrix() };
    let q1 = if ends[0].group == 0 { nalgebra::UnitQuaternion::identity() } else { c.rotation[ends[0].group - 1] };
    let q2 = if ends[1].group == 0 { nalgebra::UnitQuaternion::identity() } else { c.rotation[ends[1].group - 1] };
    // bushing axes in the world: rows of frame are axes in body-1 design coordinates
    let to_bushing = frame * r1.transpose();
    let d = to_bushing * (m.point(c, &ends[1]) - m.point(c, &ends[0]));
    let theta = frame * (q1.inverse() * q2).scaled_axis();
    let v = to_bushing * (m.point_velocity(c, velocity, &ends[1]) - m.point_velocity(c, velocity, &ends[0]));
    let omega_of = |g: usize| {
        if g == 0 {
            Vector3::zeros()
        } else {
            Vector3::new(velocity[6 * (g - 1) + 3], velocity[6 * (g - 1) + 4], velocity[6 * (g - 1) + 5])
        }
    };
    let w = to_bushing * (omega_of(ends[1].group) - omega_of(ends[0].group));
    let f_local = Vector3::new(
        -stiffness[0] * d[0] - damping[0] * v[0],
        -stiffness[1] * d[1] - damping[1] * v[1],
        -stiffness[2] * d[2] - damping[2] * v[2],
    );
    let m_local = Vector3::new(
        -stiffness[3] * theta[0] - damping[3] * w[0],
        -stiffness[4] * theta[1] - damping[4] * w[1],
        -stiffness[5] * theta[2] - damping[5] * w[2],
    );
    let back = to_bushing.transpose();
    (back * f_local, back * m_local)
}

/// The applied wrenches into `out` (resized to 6 per moving group).
pub fn applied_into(m: &Mechanism, c: &Configuration, velocity: &[f64], inputs: &Inputs, out: &mut Vec<f64>) {
    out.clear();
    out.resize(6 * m.moving(), 0.0);
    if inputs.gravity {
        for i in 0..m.moving() {
            let w = m.groups[i + 1].mass_kg * m.gravity_mps2;
            for k in 0..3 {
                out[6 * i + k] += w[k];
            }
        }
    }
    for element in &m.elements {
        match element {
            Element::Spring { ends, stiffness_n_per_m, free_length_m, .. } => {
                let (length, _, n) = length_and_rate(m, c, velocity, ends);
                let compression_force = stiffness_n_per_m * (free_length_m - length);
                apply(m, c, out, &ends[1], compression_force * n, Vector3::zeros());
                apply(m, c, out, &ends[0], -compression_force * n, Vector3::zeros());
            }
            Element::Damper { ends, velocity_mps, force_n, .. } => {
                let (_, rate, n) = length_and_rate(m, c, velocity, ends);
                let tension = table_force(velocity_mps, force_n, rate);
                apply(m, c, out, &ends[1], -tension * n, Vector3::zeros());
                apply(m, c, out, &ends[0], tension * n, Vector3::zeros());
            }
            Element::Bushing { ends, frame, stiffness, damping, .. } => {
                let (f, t) = bushing_wrench(m, c, velocity, ends, frame, stiffness, damping);
                // both act at the body-2 point; the reaction on body 1 is equal and opposite
                let at = m.point(c, &ends[1]);
                let on_one = Attachment { group: ends[0].group, offset_m: ends[0].offset_m };
                let moment_shift = (at - m.point(c, &on_one)).cross(&(-f));
                apply(m, c, out, &ends[1], f, t);
                apply(m, c, out, &on_one, -f, -t + moment_shift);
            }
        }
    }
    if inputs.tire {
        if let Some(tire) = &m.tire {
            let centre = m.point(c, &tire.centre);
            let rate = m.point_velocity(c, velocity, &tire.centre).z;
            let mut fz = tire.stiffness_n_per_m * (tire.unloaded_radius_m - (centre.z - inputs.road_m)) - tire.damping_ns_per_m * rate;
            if tire.lift_off {
                fz = fz.max(0.0);
            }
            apply(m, c, out, &tire.centre, Vector3::new(0.0, 0.0, fz), Vector3::zeros());
        }
    }
}

/// Element forces for output, with unit-suffixed names: per spring its compression force
/// (`{name}_force_n`, positive compressing), per damper its tension force (positive in rebound),
/// per bushing the magnitudes of its force and moment (`{name}_force_n`, `{name}_moment_nm`), and
/// the tire's vertical force (`tire_force_n`, positive pushing the wheel up).
pub fn element_forces(m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64, out: &mut Vec<(String, f64)>) {
    out.clear();
    for element in &m.elements {
        match element {
            Element::Spring { name, ends, stiffness_n_per_m, free_length_m } => {
                let (length, _, _) = length_and_rate(m, c, velocity, ends);
                out.push((format!("{name}_force_n"), stiffness_n_per_m * (free_length_m - length)));
            }
            Element::Damper { name, ends, velocity_mps, force_n } => {
                let (_, rate, _) = length_and_rate(m, c, velocity, ends);
                out.push((format!("{name}_force_n"), table_force(velocity_mps, force_n, rate)));
            }
            Element::Bushing { name, ends, frame, stiffness, damping } => {
                let (f, t) = bushing_wrench(m, c, velocity, ends, frame, stiffness, damping);
                out.push((format!("{name}_force_n"), f.norm()));
                out.push((format!("{name}_moment_nm"), t.norm()));
            }
        }
    }
    if let Some(tire) = &m.tire {
        let centre = m.point(c, &tire.centre);
        let rate = m.point_velocity(c, velocity, &tire.centre).z;
        let mut fz = tire.stiffness_n_per_m * (tire.unloaded_radius_m - (centre.z - road_m)) - tire.damping_ns_per_m * rate;
        if tire.lift_off {
            fz = fz.max(0.0);
        }
        out.push(("tire_force_n".into(), fz));
    }
}

/// Total mechanical energy, J: kinetic `v^T M v / 2`, gravity `-m g . p`, springs
/// `k (L0 - L)^2 / 2`, bushings `sum k d^2 / 2 + sum k_theta theta^2 / 2`, tire
/// `kt (R0 - (z_wc - road))^2 / 2`. Dampers store none. With every damping coefficient zero and
/// a constant road it is conserved: the energy-balance test of the integrator.
pub fn energy(m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64) -> f64 {
    let mass = m.mass_matrix(c);
    let v = nalgebra::DVector::from_column_slice(velocity);
    let mut e = 0.5 * v.dot(&(&mass * &v));
    for i in 0..m.moving() {
        e -= m.groups[i + 1].mass_kg * m.gravity_mps2.dot(&c.position_m[i]);
    }
    for element in &m.elements {
        match element {
            Element::Spring { ends, stiffness_n_per_m, free_length_m, .. } => {
                let length = (m.point(c, &ends[1]) - m.point(c, &ends[0])).norm();
                e += 0.5 * stiffness_n_per_m * (free_length_m - length).powi(2);
            }
            Element::Damper { .. } => {}
            Element::Bushing { ends, frame, stiffness, .. } => {
                let q1 = if ends[0].group == 0 { nalgebra::UnitQuaternion::identity() } else { c.rotation[ends[0].group - 1] };
                let q2 = if ends[1].group == 0 { nalgebra::UnitQuaternion::identity() } else { c.rotation[ends[1].group - 1] };
                let r1 = *q1.to_rotation_matrix().matrix();
                let d = frame * r1.transpose() * (m.point(c, &ends[1]) - m.point(c, &ends[0]));
                let theta = frame * (q1.inverse() * q2).scaled_axis();
                for k in 0..3 {
                    e += 0.5 * stiffness[k] * d[k] * d[k] + 0.5 * stiffness[3 + k] * theta[k] * theta[k];
                }
            }
        }
    }
    if let Some(tire) = &m.tire {
        let deflection = tire.unloaded_radius_m - (m.point(c, &tire.centre).z - road_m);
        if !tire.lift_off || deflection > 0.0 {
            e += 0.5 * tire.stiffness_n_per_m * deflection * deflection;
        }
    }
    e
}

impl Mechanism {
    /// The same mechanism with every damper removed and every bushing's and the tire's damping
    /// set to zero (for energy-balance checks).
    pub fn without_damping(&self) -> Mechanism {
        let mut m = self.clone();
        m.elements.retain(|e| !matches!(e, Element::Damper { .. }));
        for e in &mut m.elements {
            if let Element::Bushing { damping, .. } = e {
                *damping = [0.0; 6];
            }
        }
        if let Some(t) = &mut m.tire {
            t.damping_ns_per_m = 0.0;
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damper_table_interpolates_and_extrapolates_linearly() {
        let v = [-1.0, 0.0, 1.0];
        let f = [-100.0, 0.0, 300.0];
        assert_eq!(table_force(&v, &f, 0.5), 150.0);
        assert_eq!(table_force(&v, &f, -0.5), -50.0);
        assert_eq!(table_force(&v, &f, 2.0), 600.0);
        assert_eq!(table_force(&v, &f, -3.0), -300.0);
    }
}
