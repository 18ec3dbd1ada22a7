//! Applied forces as group wrenches: force at the centre of mass and torque about it, world
//! frame, 6 per moving group (the same layout as the twists, so power = f . v).
//!
//! Laws (see `models/README.md`): gravity `m g`; spring `F_compression = k (L0 - L)` along the
//! line of its points; damper `F_tension = table(dL/dt)`, linear interpolation and linear
//! extrapolation of the end segments; bushing `[F; M] = -K [d; theta] - D [v; omega]` on body 2
//! in the bushing frame fixed in body 1 (`theta`: rotation vector of the relative rotation; the
//! elastic moment is the exact gradient of `k theta^2 / 2`, `-J_l^-T(theta) K theta`, which equals
//! `-K theta` to first order);
//! tire `Fz = kt (R0 - (z_wc - z_road)) - ct z_wc'`, clipped at 0 when lift-off is allowed.

use crate::mechanism::{Attachment, Configuration, Element, Mechanism, TireElement};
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
    // bushing axes in the world: rows of frame are axes in body-1 design coordinates
    let to_bushing = frame * r1.transpose();
    let (d, theta) = bushing_deflection(m, c, ends, frame);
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
    let elastic = Vector3::new(-stiffness[3] * theta[0], -stiffness[4] * theta[1], -stiffness[5] * theta[2]);
    let viscous = Vector3::new(-damping[3] * w[0], -damping[4] * w[1], -damping[5] * w[2]);
    let back = to_bushing.transpose();
    // the elastic moment is minus the gradient of k theta^2 / 2 in a rotation of body 2: the
    // rotation vector moves by J_l^-1(theta) times a small rotation, so the moment carries
    // J_l^-T (in body-1 coordinates), which -K theta alone misses at second order in theta
    let theta_body1 = frame.transpose() * theta;
    let elastic_world = r1 * (inverse_left_jacobian_transposed(&theta_body1) * (frame.transpose() * elastic));
    (back * f_local, elastic_world + back * viscous)
}

/// `J_l^-T(phi) = I + [phi]x / 2 + c [phi]x^2`, `c = 1/|phi|^2 - (1 + cos|phi|) / (2 |phi| sin|phi|)`
/// (the transposed inverse of SO(3)'s left Jacobian; `c -> 1/12` as `phi -> 0`).
fn inverse_left_jacobian_transposed(phi: &Vector3<f64>) -> Matrix3<f64> {
    let angle = phi.norm();
    let c = if angle < 1e-4 {
        1.0 / 12.0 + angle * angle / 720.0
    } else {
        1.0 / (angle * angle) - (1.0 + angle.cos()) / (2.0 * angle * angle.sin())
    };
    let cross = phi.cross_matrix();
    Matrix3::identity() + 0.5 * cross + c * cross * cross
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
        if inputs.tire || !matches!(element, Element::Tire(_)) {
            element.add_wrenches(m, c, velocity, inputs.road_m, out);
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
        element.push_outputs(m, c, velocity, road_m, out);
    }
}

/// Total mechanical energy, J: kinetic `v^T M v / 2`, gravity `-m g . p`, and what each element
/// stores ([`Element::energy`]). With every damping coefficient zero and a constant road it is
/// conserved: the energy-balance test of the integrator.
pub fn energy(m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64) -> f64 {
    let mass = m.mass_matrix(c);
    let v = nalgebra::DVector::from_column_slice(velocity);
    let mut e = 0.5 * v.dot(&(&mass * &v));
    for i in 0..m.moving() {
        e -= m.groups[i + 1].mass_kg * m.gravity_mps2.dot(&c.position_m[i]);
    }
    e + m.elements.iter().map(|element| element.energy(m, c, road_m)).sum::<f64>()
}

/// A spring's compression force at `length_m`, N.
fn spring_force(stiffness_n_per_m: f64, free_length_m: f64, length_m: f64) -> f64 {
    stiffness_n_per_m * (free_length_m - length_m)
}

/// A bushing's deflection `d` (translation, bushing axes) and relative rotation vector `theta`.
fn bushing_deflection(m: &Mechanism, c: &Configuration, ends: &[Attachment; 2], frame: &Matrix3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let q1 = if ends[0].group == 0 { nalgebra::UnitQuaternion::identity() } else { c.rotation[ends[0].group - 1] };
    let q2 = if ends[1].group == 0 { nalgebra::UnitQuaternion::identity() } else { c.rotation[ends[1].group - 1] };
    let r1 = *q1.to_rotation_matrix().matrix();
    let d = frame * r1.transpose() * (m.point(c, &ends[1]) - m.point(c, &ends[0]));
    (d, frame * (q1.inverse() * q2).scaled_axis())
}

impl TireElement {
    /// Radial deflection `R0 - (z_wc - z_road)`, m (negative: the tire is off the road).
    pub fn deflection_m(&self, m: &Mechanism, c: &Configuration, road_m: f64) -> f64 {
        self.unloaded_radius_m - (m.point(c, &self.centre).z - road_m)
    }

    /// Vertical force on the wheel `kt deflection - ct z_wc'`, N, clipped at 0 when lift-off is
    /// allowed.
    pub fn force_n(&self, deflection_m: f64, rate_mps: f64) -> f64 {
        let fz = self.stiffness_n_per_m * deflection_m - self.damping_ns_per_m * rate_mps;
        if self.lift_off { fz.max(0.0) } else { fz }
    }

    fn vertical_force_n(&self, m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64) -> f64 {
        self.force_n(self.deflection_m(m, c, road_m), m.point_velocity(c, velocity, &self.centre).z)
    }
}

impl Element {
    /// Adds the element's wrenches on its bodies to `out` (6 per moving group).
    pub fn add_wrenches(&self, m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64, out: &mut [f64]) {
        match self {
            Element::Spring { ends, stiffness_n_per_m, free_length_m, .. } => {
                let (length, _, n) = length_and_rate(m, c, velocity, ends);
                let compression = spring_force(*stiffness_n_per_m, *free_length_m, length);
                apply(m, c, out, &ends[1], compression * n, Vector3::zeros());
                apply(m, c, out, &ends[0], -compression * n, Vector3::zeros());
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
            Element::Tire(tire) => {
                let fz = tire.vertical_force_n(m, c, velocity, road_m);
                apply(m, c, out, &tire.centre, Vector3::new(0.0, 0.0, fz), Vector3::zeros());
            }
        }
    }

    /// The element's output channels (see [`element_forces`]).
    pub fn push_outputs(&self, m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64, out: &mut Vec<(String, f64)>) {
        match self {
            Element::Spring { name, ends, stiffness_n_per_m, free_length_m } => {
                let (length, _, _) = length_and_rate(m, c, velocity, ends);
                out.push((format!("{name}_force_n"), spring_force(*stiffness_n_per_m, *free_length_m, length)));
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
            Element::Tire(tire) => out.push(("tire_force_n".into(), tire.vertical_force_n(m, c, velocity, road_m))),
        }
    }

    /// The potential energy the element stores, J: spring `k (L0 - L)^2 / 2`, bushing
    /// `sum k d^2 / 2 + sum k_theta theta^2 / 2`, tire `kt deflection^2 / 2` (none once it has
    /// lifted off, when lift-off is allowed); a damper stores none.
    pub fn energy(&self, m: &Mechanism, c: &Configuration, road_m: f64) -> f64 {
        match self {
            Element::Spring { ends, stiffness_n_per_m, free_length_m, .. } => {
                let length = (m.point(c, &ends[1]) - m.point(c, &ends[0])).norm();
                0.5 * stiffness_n_per_m * (free_length_m - length).powi(2)
            }
            Element::Damper { .. } => 0.0,
            Element::Bushing { ends, frame, stiffness, .. } => {
                let (d, theta) = bushing_deflection(m, c, ends, frame);
                (0..3).map(|k| 0.5 * stiffness[k] * d[k] * d[k] + 0.5 * stiffness[3 + k] * theta[k] * theta[k]).sum()
            }
            Element::Tire(tire) => {
                let deflection = tire.deflection_m(m, c, road_m);
                if !tire.lift_off || deflection > 0.0 { 0.5 * tire.stiffness_n_per_m * deflection * deflection } else { 0.0 }
            }
        }
    }

    /// Whether the element's force is minus the gradient of its energy (at rest).
    pub fn is_conservative(&self) -> bool {
        !matches!(self, Element::Damper { .. })
    }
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
        if let Some(t) = m.tire_mut() {
            t.damping_ns_per_m = 0.0;
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corner(name: &str) -> Mechanism {
        let (text, path) = crate::models::builtin(name).unwrap();
        Mechanism::assemble(&crate::parse(text, path).unwrap()).unwrap()
    }

    /// Every conservative element's wrench is minus the gradient of its energy, by central
    /// differences of [`Element::energy`] along each of the 6 n coordinates of
    /// [`Configuration::perturbed`] (world-frame translation and rotation of each group), at
    /// configurations displaced from design by up to 8 mm and 0.04 rad per group, with the road
    /// 1 cm into the tire. Tolerance 1e-8 of the element's largest wrench component: the
    /// difference quotient with step 1e-6 m (rad) is exact to well below it (truncation
    /// h^2 E''' and rounding eps E / h; the check passes at 1e-9), while the bushing's former
    /// `-K theta` moment, conservative only to first order in the rotation, missed by 3e-4 of
    /// the MacPherson front bushing's largest component.
    #[test]
    fn every_conservative_force_is_minus_the_gradient_of_its_energy() {
        let mut checked = 0;
        for name in ["double-wishbone", "macpherson", "quarter-car-urdf"] {
            let m = corner(name);
            let zero = vec![0.0; 6 * m.moving()];
            let mut state = 0x2545_f491_4f6c_dd1du64;
            let mut uniform = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
            };
            for _ in 0..4 {
                let delta: Vec<f64> = (0..6 * m.moving()).map(|k| if k % 6 < 3 { 0.008 * uniform() } else { 0.04 * uniform() }).collect();
                let c = m.design().perturbed(&delta);
                let road_m = m.tire().map_or(0.0, |t| m.point(&c, &t.centre).z - t.unloaded_radius_m + 0.01);
                for element in m.elements.iter().filter(|e| e.is_conservative()) {
                    let mut wrench = vec![0.0; 6 * m.moving()];
                    element.add_wrenches(&m, &c, &zero, road_m, &mut wrench);
                    let scale = wrench.iter().fold(0.0f64, |a, w| a.max(w.abs()));
                    let h = 1e-6;
                    for j in 0..wrench.len() {
                        let mut step = zero.clone();
                        step[j] = h;
                        let plus = element.energy(&m, &c.perturbed(&step), road_m);
                        step[j] = -h;
                        let minus = element.energy(&m, &c.perturbed(&step), road_m);
                        let gradient = (plus - minus) / (2.0 * h);
                        assert!(
                            (wrench[j] + gradient).abs() <= 1e-8 * scale.max(1e-3),
                            "{name}, {element:?}: coordinate {j}: wrench {} but -dE/dq {}",
                            wrench[j],
                            -gradient
                        );
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked >= 4 * (2 + 2 + 2), "{checked} elements checked");
    }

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
