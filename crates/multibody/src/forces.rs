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
//!
//! Each element has its law ([`Element::add_wrenches`]), its energy ([`Element::energy`]) and
//! its exact Jacobian ([`Element::add_jacobian`]) here, side by side.

use crate::mechanism::{Attachment, Configuration, Element, Mechanism, TireElement};
use nalgebra::{DMatrix, Matrix3, Matrix3xX, Vector3};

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

/// Which of the table's kinks lie below `v`: the number of inner nodes at or below `v` where
/// the slope changes by more than [`KINK_SLOPE_CHANGE`] of the larger slope.
pub fn table_kinks_below(velocity: &[f64], force: &[f64], v: f64) -> usize {
    let slope = |k: usize| (force[k] - force[k - 1]) / (velocity[k] - velocity[k - 1]);
    (1..velocity.len() - 1)
        .filter(|&k| velocity[k] <= v && (slope(k + 1) - slope(k)).abs() > KINK_SLOPE_CHANGE * slope(k).abs().max(slope(k + 1).abs()))
        .count()
}

/// A table node whose slopes differ by less than this fraction is not a kink.
pub const KINK_SLOPE_CHANGE: f64 = 1e-3;

/// [`table_force`] trying first the segment of the last call along a trajectory (`segment`,
/// updated; any value is a valid start): consecutive evaluations mostly share it, and the
/// check replaces the binary search. The result is `table_force`'s, bit for bit.
pub fn table_force_from(velocity: &[f64], force: &[f64], v: f64, segment: &mut usize) -> f64 {
    let n = velocity.len();
    let k = *segment;
    // the clamped partition point is `k` exactly when v lies in [velocity[k-1], velocity[k]),
    // the first segment open below and the last open above
    let inside = (1..n).contains(&k) && (k == 1 || velocity[k - 1] <= v) && (k == n - 1 || velocity[k] > v);
    let k = if inside { k } else { velocity.partition_point(|&x| x <= v).clamp(1, n - 1) };
    *segment = k;
    let (v0, v1, f0, f1) = (velocity[k - 1], velocity[k], force[k - 1], force[k]);
    f0 + (f1 - f0) * (v - v0) / (v1 - v0)
}

/// The table's slope at `v`, N s/m: its segment's; at an inner node, the mean of the two
/// segments that meet there (the symmetric derivative: what a linearisation at rest, where the
/// damper's velocity is the table's 0 node, takes as the equivalent linear damper).
pub fn table_slope(velocity: &[f64], force: &[f64], v: f64) -> f64 {
    let n = velocity.len();
    let slope = |k: usize| (force[k] - force[k - 1]) / (velocity[k] - velocity[k - 1]);
    let k = velocity.partition_point(|&x| x <= v).clamp(1, n - 1);
    if k >= 2 && velocity[k - 1] == v { 0.5 * (slope(k - 1) + slope(k)) } else { slope(k) }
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

/// The derivatives of a bushing's wrenches ([`bushing_wrench`], applied as in
/// [`Element::add_wrenches`]). With `T = A R1^T` (`A`: the frame), `e = p2 - p1`:
/// `dT y = T [y]x dtheta1`; the relative rotation `Q = q1^-1 q2` takes the left perturbation
/// `R1^T (dtheta2 - dtheta1)`, so its rotation vector moves by `J_l^-1(phi)` times that; the
/// elastic moment `R1 J_l^-T(psi) A^T (-K theta)` is differentiated through `R1`, `psi` and
/// `theta`; the reaction on body 1 is `-F` at `p1` with torque `-M - e x F`.
#[allow(clippy::too_many_arguments)]
fn bushing_jacobian(
    m: &Mechanism,
    c: &Configuration,
    velocity: &[f64],
    ends: &[Attachment; 2],
    frame: &Matrix3<f64>,
    stiffness: &[f64; 6],
    damping: &[f64; 6],
    jacobian: &mut WrenchJacobian<'_>,
) {
    let columns = 6 * m.moving();
    let rotation = |g: usize| if g == 0 { nalgebra::UnitQuaternion::identity() } else { c.rotation[g - 1] };
    let omega_of = |g: usize| {
        if g == 0 {
            Vector3::zeros()
        } else {
            Vector3::new(velocity[6 * (g - 1) + 3], velocity[6 * (g - 1) + 4], velocity[6 * (g - 1) + 5])
        }
    };
    let (q1, q2) = (rotation(ends[0].group), rotation(ends[1].group));
    let r1 = *q1.to_rotation_matrix().matrix();
    let a = frame;
    let t = a * r1.transpose();
    let e = m.point(c, &ends[1]) - m.point(c, &ends[0]);
    let e_dot = m.point_velocity(c, velocity, &ends[1]) - m.point_velocity(c, velocity, &ends[0]);
    let relative_omega = omega_of(ends[1].group) - omega_of(ends[0].group);
    let (p1, r1_rate) = point_derivatives(m, c, velocity, &ends[0]);
    let (p2, r2_rate) = point_derivatives(m, c, velocity, &ends[1]);
    let (phi1, phi2) = (rotation_derivative(columns, ends[0].group), rotation_derivative(columns, ends[1].group));
    let de = p2.minus(&p1);
    let only_position = |x: Matrix3xX<f64>| Derivative { position: x, velocity: Matrix3xX::zeros(columns) };
    // deflection d = T e, rate v = T edot, relative angular velocity w = T (omega2 - omega1)
    let d = t * e;
    let dd = only_position(t * e.cross_matrix() * &phi1.position)
        .plus(&Derivative { position: t * &de.position, velocity: Matrix3xX::zeros(columns) });
    let v = t * e_dot;
    let dv = Derivative {
        position: t * e_dot.cross_matrix() * &phi1.position + t * (&r2_rate.position - &r1_rate.position),
        velocity: t * &de.position,
    };
    let w = t * relative_omega;
    let dw = Derivative { position: t * relative_omega.cross_matrix() * &phi1.position, velocity: t * (&phi2.velocity - &phi1.velocity) };
    // rotation vector of Q (body-1 axes) and theta = A phi (bushing axes)
    let phi = (q1.inverse() * q2).scaled_axis();
    let dphi = only_position(inverse_left_jacobian_transposed(&phi).transpose() * r1.transpose() * (&phi2.position - &phi1.position));
    let theta = a * phi;
    let dtheta = dphi.times(a);
    let diagonal = |k: &[f64; 6], from: usize| Matrix3::from_diagonal(&Vector3::new(k[from], k[from + 1], k[from + 2]));
    let (kd, dd_, kr, dr) = (diagonal(stiffness, 0), diagonal(damping, 0), diagonal(stiffness, 3), diagonal(damping, 3));
    // force on body 2: F = T^T f, f = -Kd d - Dd v; dT^T y = -[T^T y]x dtheta1
    let f_local = -(kd * d) - dd_ * v;
    let df_local = dd.times(&-kd).minus(&dv.times(&dd_));
    let force = t.transpose() * f_local;
    let dforce = only_position(-force.cross_matrix() * &phi1.position).plus(&df_local.times(&t.transpose()));
    // elastic moment Me = R1 J(psi) y, psi = A^T theta, y = A^T (-Kr theta)
    let psi = a.transpose() * theta;
    let y = a.transpose() * (-(kr * theta));
    let elastic = r1 * (inverse_left_jacobian_transposed(&psi) * y);
    let dpsi = dtheta.times(&a.transpose());
    let dy = dtheta.times(&(a.transpose() * -kr));
    let delastic = only_position(-elastic.cross_matrix() * &phi1.position)
        .plus(&dpsi.times(&(r1 * inverse_left_jacobian_transposed_derivative(&psi, &y))))
        .plus(&dy.times(&(r1 * inverse_left_jacobian_transposed(&psi))));
    // viscous moment Mv = T^T (-Dr w)
    let viscous = t.transpose() * (-(dr * w));
    let dviscous = only_position(-viscous.cross_matrix() * &phi1.position).plus(&dw.times(&(t.transpose() * -dr)));
    let dmoment = delastic.plus(&dviscous);
    jacobian.apply(c, &ends[1], &force, &dforce, &dmoment);
    // body 1: -F at p1, torque -M - e x F; d(e x F) = -[F]x de + [e]x dF
    let torque_one = Derivative {
        position: -&dmoment.position + force.cross_matrix() * &de.position - e.cross_matrix() * &dforce.position,
        velocity: -&dmoment.velocity - e.cross_matrix() * &dforce.velocity,
    };
    jacobian.apply(c, &ends[0], &-force, &dforce.times(&-Matrix3::identity()), &torque_one);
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
/// Their names are [`element_force_names`]; the values go into `out` (cleared: a buffer reused
/// from row to row allocates nothing).
pub fn element_forces(m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64, out: &mut Vec<f64>) {
    out.clear();
    for element in &m.elements {
        element.push_outputs(m, c, velocity, road_m, out);
    }
}

/// The names of [`element_forces`]' values, in their order.
pub fn element_force_names(m: &Mechanism) -> Vec<String> {
    let mut names = Vec::new();
    for element in &m.elements {
        element.push_output_names(&mut names);
    }
    names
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

/// Derivatives of a wrench vector (6 per moving group) in the coordinates of
/// [`Configuration::perturbed`] (`position`: world translation and rotation of each group) and
/// in the twists (`velocity`), both `6 n x 6 n`.
pub struct WrenchJacobian<'j> {
    /// `d wrench / d (dp, dtheta)`.
    pub position: &'j mut DMatrix<f64>,
    /// `d wrench / d (v, omega)`.
    pub velocity: &'j mut DMatrix<f64>,
}

/// A 3-vector's derivatives in the configuration and the twists (`3 x 6 n` each).
#[derive(Clone)]
struct Derivative {
    position: Matrix3xX<f64>,
    velocity: Matrix3xX<f64>,
}

impl Derivative {
    fn zeros(columns: usize) -> Self {
        Derivative { position: Matrix3xX::zeros(columns), velocity: Matrix3xX::zeros(columns) }
    }
    /// `a * self`.
    fn times(&self, a: &Matrix3<f64>) -> Derivative {
        Derivative { position: a * &self.position, velocity: a * &self.velocity }
    }
    fn plus(&self, other: &Derivative) -> Derivative {
        Derivative { position: &self.position + &other.position, velocity: &self.velocity + &other.velocity }
    }
    fn minus(&self, other: &Derivative) -> Derivative {
        Derivative { position: &self.position - &other.position, velocity: &self.velocity - &other.velocity }
    }
}

/// An attachment's point `p = x + R r` and its velocity `v + omega x R r`, differentiated:
/// `dp = dx - [s]x dtheta`, `d pdot = dv - [s]x domega - [omega]x [s]x dtheta` (`s = R r`).
fn point_derivatives(m: &Mechanism, c: &Configuration, velocity: &[f64], a: &Attachment) -> (Derivative, Derivative) {
    let columns = 6 * m.moving();
    let (mut point, mut rate) = (Derivative::zeros(columns), Derivative::zeros(columns));
    if a.group > 0 {
        let base = 6 * (a.group - 1);
        let arm = (c.rotation[a.group - 1] * a.offset_m).cross_matrix();
        let omega = Vector3::new(velocity[base + 3], velocity[base + 4], velocity[base + 5]).cross_matrix();
        point.position.fixed_view_mut::<3, 3>(0, base).fill_with_identity();
        point.position.fixed_view_mut::<3, 3>(0, base + 3).copy_from(&(-arm));
        rate.velocity.copy_from(&point.position);
        rate.position.fixed_view_mut::<3, 3>(0, base + 3).copy_from(&(-(omega * arm)));
    }
    (point, rate)
}

/// A group's rotation and angular velocity, differentiated (the identity on its `dtheta` and
/// `omega` columns; nothing for the ground).
fn rotation_derivative(columns: usize, group: usize) -> Derivative {
    let mut d = Derivative::zeros(columns);
    if group > 0 {
        let base = 6 * (group - 1) + 3;
        d.position.fixed_view_mut::<3, 3>(0, base).fill_with_identity();
        d.velocity.fixed_view_mut::<3, 3>(0, base).fill_with_identity();
    }
    d
}

impl WrenchJacobian<'_> {
    /// The derivative of [`apply`]: force `f` and torque `t` at attachment `a` add `[f; t + s x f]`
    /// to its group's wrench, whose derivative is `[df; dt + [s]x df + [f]x [s]x dtheta]`.
    fn apply(&mut self, c: &Configuration, a: &Attachment, force: &Vector3<f64>, df: &Derivative, dt: &Derivative) {
        if a.group == 0 {
            return;
        }
        let base = 6 * (a.group - 1);
        let arm = (c.rotation[a.group - 1] * a.offset_m).cross_matrix();
        for (out, d_force, d_torque) in
            [(&mut *self.position, &df.position, &dt.position), (&mut *self.velocity, &df.velocity, &dt.velocity)]
        {
            let mut rows = out.rows_mut(base, 3);
            rows += d_force;
            let mut rows = out.rows_mut(base + 3, 3);
            rows += d_torque + arm * d_force;
        }
        let mut block = self.position.fixed_view_mut::<3, 3>(base + 3, base + 3);
        block += force.cross_matrix() * arm;
    }
}

/// `c(a)` of [`inverse_left_jacobian_transposed`] and `c'(a) / a`.
fn jacobian_coefficient(angle: f64) -> (f64, f64) {
    if angle < 1e-4 {
        return (1.0 / 12.0 + angle * angle / 720.0, 1.0 / 360.0);
    }
    let half = 0.5 * angle;
    let cot = half.cos() / half.sin();
    let c = 1.0 / (angle * angle) - cot / (2.0 * angle);
    // c = 1/a^2 - g, g = cot(a/2) / (2a), g' = (-a / sin^2(a/2) - 2 cot(a/2)) / (4 a^2)
    let g_prime = (-angle / (half.sin() * half.sin()) - 2.0 * cot) / (4.0 * angle * angle);
    (c, (-2.0 / angle.powi(3) - g_prime) / angle)
}

/// `d (J_l^-T(psi) y) / d psi` for a fixed `y` (`J_l^-T = I + [psi]x / 2 + c [psi]x^2`).
fn inverse_left_jacobian_transposed_derivative(psi: &Vector3<f64>, y: &Vector3<f64>) -> Matrix3<f64> {
    let (c, dc_over_a) = jacobian_coefficient(psi.norm());
    let (px, yx) = (psi.cross_matrix(), y.cross_matrix());
    -0.5 * yx + c * (-(px * y).cross_matrix() - px * yx) + (px * px * y) * (dc_over_a * psi.transpose())
}

/// A line element's force on its second end, `sigma(L, Ldot) u`, differentiated (`u` the unit
/// vector from end 1 to end 2): `dF = u dsigma + sigma (I - u u^T) / L de`.
fn line_force_derivative(
    m: &Mechanism,
    c: &Configuration,
    velocity: &[f64],
    ends: &[Attachment; 2],
    sigma: f64,
    sigma_per_length: f64,
    sigma_per_rate: f64,
) -> (Vector3<f64>, Derivative) {
    let (length, _, u) = length_and_rate(m, c, velocity, ends);
    let (p1, r1) = point_derivatives(m, c, velocity, &ends[0]);
    let (p2, r2) = point_derivatives(m, c, velocity, &ends[1]);
    let de = p2.minus(&p1);
    let e_dot = m.point_velocity(c, velocity, &ends[1]) - m.point_velocity(c, velocity, &ends[0]);
    let transverse = (Matrix3::identity() - u * u.transpose()) / length;
    // dLdot = edot^T (I - u u^T) / L de + u^T d(edot); d(edot) in the twists is de's map
    let d_rate_position = (e_dot.transpose() * transverse) * &de.position + u.transpose() * (&r2.position - &r1.position);
    let d_rate_velocity = u.transpose() * &de.position;
    let d_length = u.transpose() * &de.position;
    let force = sigma * u;
    let df = Derivative {
        position: u * (sigma_per_length * d_length + sigma_per_rate * d_rate_position) + sigma * transverse * &de.position,
        velocity: u * (sigma_per_rate * d_rate_velocity),
    };
    (force, df)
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
    /// Which side of its law's kinks the element is on: a damper, how many of its table's
    /// kinks lie below its rate ([`table_kinks_below`]); a tire that may lift off, whether it
    /// pushes (1) or not (0); `None` for the smooth laws.
    pub fn kink_side(&self, m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64) -> Option<u64> {
        match self {
            Element::Damper { ends, velocity_mps, force_n, .. } => {
                let (_, rate, _) = length_and_rate(m, c, velocity, ends);
                Some(table_kinks_below(velocity_mps, force_n, rate) as u64)
            }
            Element::Tire(tire) if tire.lift_off => {
                let pushing = tire.stiffness_n_per_m * tire.deflection_m(m, c, road_m)
                    - tire.damping_ns_per_m * m.point_velocity(c, velocity, &tire.centre).z
                    > 0.0;
                Some(u64::from(pushing))
            }
            _ => None,
        }
    }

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

    /// Adds the exact derivatives of [`Element::add_wrenches`] in the configuration and the
    /// twists to `jacobian` (see [`WrenchJacobian`]). Where the law has a kink the derivative is
    /// one-sided, except a damper table's node, where it is the mean of the two segments
    /// ([`table_slope`]); a tire off the road has none.
    pub fn add_jacobian(&self, m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64, jacobian: &mut WrenchJacobian<'_>) {
        let columns = 6 * m.moving();
        let none = Derivative::zeros(columns);
        let mut line = |ends: &[Attachment; 2], sigma: f64, per_length: f64, per_rate: f64| {
            let (force, df) = line_force_derivative(m, c, velocity, ends, sigma, per_length, per_rate);
            jacobian.apply(c, &ends[1], &force, &df, &none);
            jacobian.apply(c, &ends[0], &-force, &df.times(&-Matrix3::identity()), &none);
        };
        match self {
            Element::Spring { ends, stiffness_n_per_m, free_length_m, .. } => {
                let (length, _, _) = length_and_rate(m, c, velocity, ends);
                line(ends, spring_force(*stiffness_n_per_m, *free_length_m, length), -stiffness_n_per_m, 0.0);
            }
            Element::Damper { ends, velocity_mps, force_n, .. } => {
                let (_, rate, _) = length_and_rate(m, c, velocity, ends);
                line(ends, -table_force(velocity_mps, force_n, rate), 0.0, -table_slope(velocity_mps, force_n, rate));
            }
            Element::Bushing { ends, frame, stiffness, damping, .. } => {
                bushing_jacobian(m, c, velocity, ends, frame, stiffness, damping, jacobian)
            }
            Element::Tire(tire) => {
                let (point, rate) = point_derivatives(m, c, velocity, &tire.centre);
                let fz = tire.vertical_force_n(m, c, velocity, road_m);
                let raw = tire.stiffness_n_per_m * tire.deflection_m(m, c, road_m)
                    - tire.damping_ns_per_m * m.point_velocity(c, velocity, &tire.centre).z;
                let mut df = Derivative::zeros(columns);
                if !tire.lift_off || raw >= 0.0 {
                    let (kt, ct) = (tire.stiffness_n_per_m, tire.damping_ns_per_m);
                    df.position.set_row(2, &(-kt * point.position.row(2) - ct * rate.position.row(2)));
                    df.velocity.set_row(2, &(-ct * rate.velocity.row(2)));
                }
                jacobian.apply(c, &tire.centre, &Vector3::new(0.0, 0.0, fz), &df, &none);
            }
        }
    }

    /// The element's output values (see [`element_forces`]).
    pub fn push_outputs(&self, m: &Mechanism, c: &Configuration, velocity: &[f64], road_m: f64, out: &mut Vec<f64>) {
        match self {
            Element::Spring { ends, stiffness_n_per_m, free_length_m, .. } => {
                let (length, _, _) = length_and_rate(m, c, velocity, ends);
                out.push(spring_force(*stiffness_n_per_m, *free_length_m, length));
            }
            Element::Damper { ends, velocity_mps, force_n, .. } => {
                let (_, rate, _) = length_and_rate(m, c, velocity, ends);
                out.push(table_force(velocity_mps, force_n, rate));
            }
            Element::Bushing { ends, frame, stiffness, damping, .. } => {
                let (f, t) = bushing_wrench(m, c, velocity, ends, frame, stiffness, damping);
                out.extend([f.norm(), t.norm()]);
            }
            Element::Tire(tire) => out.push(tire.vertical_force_n(m, c, velocity, road_m)),
        }
    }

    /// The names of [`Element::push_outputs`]' values, unit-suffixed.
    pub fn push_output_names(&self, out: &mut Vec<String>) {
        match self {
            Element::Spring { name, .. } | Element::Damper { name, .. } => out.push(format!("{name}_force_n")),
            Element::Bushing { name, .. } => out.extend([format!("{name}_force_n"), format!("{name}_moment_nm")]),
            Element::Tire(_) => out.push("tire_force_n".into()),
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
    /// The exact derivatives of [`applied_into`]'s wrenches in the configuration and in the twists
    /// (`6 n x 6 n` each, [`WrenchJacobian`]): the sum of [`Element::add_jacobian`] (gravity is
    /// constant).
    pub fn applied_jacobian(&self, c: &Configuration, velocity: &[f64], inputs: &Inputs) -> (DMatrix<f64>, DMatrix<f64>) {
        let columns = 6 * self.moving();
        let (mut position, mut rates) = (DMatrix::zeros(columns, columns), DMatrix::zeros(columns, columns));
        let mut jacobian = WrenchJacobian { position: &mut position, velocity: &mut rates };
        for element in &self.elements {
            if inputs.tire || !matches!(element, Element::Tire(_)) {
                element.add_jacobian(self, c, velocity, inputs.road_m, &mut jacobian);
            }
        }
        (position, rates)
    }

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
mod tests;
