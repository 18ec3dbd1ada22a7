//! Constraint rows of the joints, each a scalar function of the configuration with its
//! gradient with respect to the group twists (world frame, `R <- exp(dtheta) R`).
//!
//! Row laws (points `P = p + R s`, vectors `U = R u` fixed in a group, `e = P2 - P1`):
//! - `Point { axis k }`: `e_k = 0`; gradient `+-[e_k, r x e_k]` for the ends (`r = R s`).
//! - `Dot`: `U . W = 0`; rotational gradient `U x W` for U's group, `W x U` for W's.
//! - `Line`: `e . D = 0`, `D` fixed in the first end's group; gradient `+-[D, r x D]` for the
//!   ends plus `D x e` on the rotation of D's group.
//! - `Distance`: `|e| - L = 0`; gradient `+-[n, r x n]`, `n = e / |e|`.
//! - `Twist`: the relative rotation `R1^T R2` has no component about the bisector `b` of the
//!   two shafts (constant-velocity joint): `vec(q_rel) . b = 0`; its gradient is taken by
//!   central differences (the one row without an analytic gradient).
//!
//! Joint -> rows: spherical 3 Point; revolute 3 Point + 2 Dot (perpendiculars of the axis in the
//! parent against the axis in the child); prismatic 3 Dot (relative rotation locked) + 2 Line;
//! cylindrical 2 Dot + 2 Line; universal 3 Point + 1 Dot; constant velocity 3 Point + 1 Twist;
//! distance 1 Distance; floating none.

use crate::coordinates::{Attachment, Configuration};
use crate::description::JointKind;
use nalgebra::{DMatrix, UnitQuaternion, Vector3};

/// A vector fixed in a group (design coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fixed {
    /// Group (0 = ground).
    pub group: usize,
    /// The vector at design.
    pub vector: Vector3<f64>,
}

/// One scalar constraint.
#[derive(Debug, Clone, PartialEq)]
pub enum Row {
    /// Coordinate `axis` of `P2 - P1`.
    Point {
        /// Ends.
        ends: [Attachment; 2],
        /// 0, 1, 2 for x, y, z.
        axis: usize,
    },
    /// `U . W`.
    Dot {
        /// First vector.
        u: Fixed,
        /// Second vector.
        w: Fixed,
    },
    /// `(P2 - P1) . D`.
    Line {
        /// Ends.
        ends: [Attachment; 2],
        /// Direction fixed in the first end's group.
        direction: Fixed,
    },
    /// `|P2 - P1| - L`.
    Distance {
        /// Ends.
        ends: [Attachment; 2],
        /// Design length, m.
        length_m: f64,
    },
    /// No relative spin about the bisector of a constant-velocity joint.
    Twist {
        /// Groups 1 and 2.
        groups: [usize; 2],
        /// Bisector, design coordinates.
        bisector: Vector3<f64>,
    },
}

fn rotation(c: &Configuration, group: usize) -> UnitQuaternion<f64> {
    if group == 0 { UnitQuaternion::identity() } else { c.rotation[group - 1] }
}

fn world_point(c: &Configuration, a: &Attachment, ground_com: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    if a.group == 0 {
        (ground_com + a.offset_m, Vector3::zeros())
    } else {
        let arm = c.rotation[a.group - 1] * a.offset_m;
        (c.position_m[a.group - 1] + arm, arm)
    }
}

/// A group's twist `(v, omega)` from the stacked twists of the moving groups (zero for ground).
fn twist(v: &[f64], group: usize) -> (Vector3<f64>, Vector3<f64>) {
    if group == 0 {
        return (Vector3::zeros(), Vector3::zeros());
    }
    let t = &v[6 * (group - 1)..6 * group];
    (Vector3::new(t[0], t[1], t[2]), Vector3::new(t[3], t[4], t[5]))
}

/// A point's position, velocity and acceleration at zero group accelerations:
/// `P = p + r`, `P' = v + omega x r`, `P''_0 = omega x (omega x r)`.
fn point_motion(c: &Configuration, a: &Attachment, v: &[f64]) -> [Vector3<f64>; 3] {
    let (p, r) = world_point(c, a, Vector3::zeros());
    let (lin, omega) = twist(v, a.group);
    [p, lin + omega.cross(&r), omega.cross(&omega.cross(&r))]
}

/// A fixed vector's value, rate and second rate at zero angular acceleration:
/// `U = R u`, `U' = omega x U`, `U''_0 = omega x (omega x U)`.
fn vector_motion(c: &Configuration, f: &Fixed, v: &[f64]) -> [Vector3<f64>; 3] {
    let u = rotation(c, f.group) * f.vector;
    let (_, omega) = twist(v, f.group);
    let rate = omega.cross(&u);
    [u, rate, omega.cross(&rate)]
}

fn add(j: &mut DMatrix<f64>, row: usize, group: usize, translation: Vector3<f64>, rotation: Vector3<f64>) {
    if group == 0 {
        return;
    }
    let base = 6 * (group - 1);
    for k in 0..3 {
        j[(row, base + k)] += translation[k];
        j[(row, base + 3 + k)] += rotation[k];
    }
}

impl Row {
    /// The row's value (m or dimensionless).
    pub fn value(&self, c: &Configuration) -> f64 {
        match self {
            Row::Twist { groups, bisector } => twist_value(c, *groups, bisector),
            _ => self.value_and_gradient(c, |_, _, _| {}),
        }
    }

    /// The row's value, with its gradient handed over end by end as
    /// `block(group, translation, rotation)` (ground included, a group possibly more than once:
    /// the blocks add). The groups handed over depend on the row alone, not on `c`.
    pub fn value_and_gradient(&self, c: &Configuration, block: impl FnMut(usize, Vector3<f64>, Vector3<f64>)) -> f64 {
        self.value_and_gradient_with(c, &mut |ends| end_points(c, ends), block)
    }

    /// [`Row::value_and_gradient`] with the ends' world points and arms from `ends_of`.
    fn value_and_gradient_with(
        &self,
        c: &Configuration,
        ends_of: &mut impl FnMut(&[Attachment; 2]) -> EndPoints,
        mut block: impl FnMut(usize, Vector3<f64>, Vector3<f64>),
    ) -> f64 {
        match self {
            Row::Point { ends, axis } => {
                let ((p1, a1), (p2, a2)) = ends_of(ends);
                let mut e = Vector3::zeros();
                e[*axis] = 1.0;
                block(ends[0].group, -e, -a1.cross(&e));
                block(ends[1].group, e, a2.cross(&e));
                p2[*axis] - p1[*axis]
            }
            Row::Dot { u, w } => {
                let (uu, ww) = (rotation(c, u.group) * u.vector, rotation(c, w.group) * w.vector);
                let cross = uu.cross(&ww);
                block(u.group, Vector3::zeros(), cross);
                block(w.group, Vector3::zeros(), -cross);
                uu.dot(&ww)
            }
            Row::Line { ends, direction } => {
                let d = rotation(c, direction.group) * direction.vector;
                let ((p1, a1), (p2, a2)) = ends_of(ends);
                let e = p2 - p1;
                block(ends[0].group, -d, -a1.cross(&d));
                block(ends[1].group, d, a2.cross(&d));
                block(direction.group, Vector3::zeros(), d.cross(&e));
                e.dot(&d)
            }
            Row::Distance { ends, length_m } => {
                let ((p1, a1), (p2, a2)) = ends_of(ends);
                let e = p2 - p1;
                let length = e.norm();
                let n = e / length;
                block(ends[0].group, -n, -a1.cross(&n));
                block(ends[1].group, n, a2.cross(&n));
                length - length_m
            }
            Row::Twist { groups, bisector } => {
                // central differences over the two groups' rotations (h = 1e-6 rad: error ~h^2)
                let h = 1e-6;
                for &g in groups.iter().filter(|g| **g != 0) {
                    for k in 0..3 {
                        let mut delta = vec![0.0; 6 * c.position_m.len()];
                        delta[6 * (g - 1) + 3 + k] = h;
                        let plus = twist_value(&c.perturbed(&delta), *groups, bisector);
                        delta[6 * (g - 1) + 3 + k] = -h;
                        let minus = twist_value(&c.perturbed(&delta), *groups, bisector);
                        let mut rotation = Vector3::zeros();
                        rotation[k] = (plus - minus) / (2.0 * h);
                        block(g, Vector3::zeros(), rotation);
                    }
                }
                twist_value(c, *groups, bisector)
            }
        }
    }

    /// The row's second time derivative along twists `v` (6 per moving group) with zero group
    /// accelerations: `Jdot v`, the velocity term of the acceleration-level constraint
    /// `J a + Jdot v = 0`. Analytic for every row but `Twist` (a central difference of its
    /// gradient along the motion, step 1e-6 s).
    pub fn acceleration_bias(&self, c: &Configuration, v: &[f64]) -> f64 {
        self.acceleration_bias_with(c, v, &mut |ends| relative_motion(c, ends, v))
    }

    /// [`Row::acceleration_bias`] with the ends' relative motion from `ends_motion`.
    fn acceleration_bias_with(&self, c: &Configuration, v: &[f64], ends_motion: &mut impl FnMut(&[Attachment; 2]) -> Motion) -> f64 {
        match self {
            Row::Point { ends, axis } => ends_motion(ends).2[*axis],
            Row::Dot { u, w } => {
                let ([u0, u1, u2], [w0, w1, w2]) = (vector_motion(c, u, v), vector_motion(c, w, v));
                u2.dot(&w0) + 2.0 * u1.dot(&w1) + u0.dot(&w2)
            }
            Row::Line { ends, direction } => {
                let (e0, e1, e2) = ends_motion(ends);
                let [d0, d1, d2] = vector_motion(c, direction, v);
                e2.dot(&d0) + 2.0 * e1.dot(&d1) + e0.dot(&d2)
            }
            Row::Distance { ends, .. } => {
                // d/dt |e| = n . e',  d2/dt2 |e| = n . e'' + (|e'|^2 - (n . e')^2) / |e|
                let (e0, e1, e2) = ends_motion(ends);
                let length = e0.norm();
                let n = e0 / length;
                n.dot(&e2) + (e1.norm_squared() - n.dot(&e1).powi(2)) / length
            }
            Row::Twist { .. } => {
                let h = 1e-6;
                let moving = c.position_m.len();
                let along = |dt: f64| {
                    let delta: Vec<f64> = v.iter().map(|x| x * dt).collect();
                    let mut j = DMatrix::zeros(1, 6 * moving);
                    self.gradient_into(&c.perturbed(&delta), &mut j, 0);
                    j.row(0).iter().zip(v).map(|(a, b)| a * b).sum::<f64>()
                };
                (along(h) - along(-h)) / (2.0 * h)
            }
        }
    }

    /// Writes the gradient into row `row` of `j`.
    pub fn gradient_into(&self, c: &Configuration, j: &mut DMatrix<f64>, row: usize) {
        self.value_and_gradient(c, |group, translation, rotation| add(j, row, group, translation, rotation));
    }
}

/// The world points `P = p + R s` and arms `R s` of two ends.
type EndPoints = ((Vector3<f64>, Vector3<f64>), (Vector3<f64>, Vector3<f64>));

/// The relative position, velocity and zero-acceleration acceleration of two ends, `P2 - P1`.
type Motion = (Vector3<f64>, Vector3<f64>, Vector3<f64>);

fn end_points(c: &Configuration, ends: &[Attachment; 2]) -> EndPoints {
    // the ground's points are stored as offsets from the origin
    (world_point(c, &ends[0], Vector3::zeros()), world_point(c, &ends[1], Vector3::zeros()))
}

fn relative_motion(c: &Configuration, ends: &[Attachment; 2], v: &[f64]) -> Motion {
    let ([p1, v1, a1], [p2, v2, a2]) = (point_motion(c, &ends[0], v), point_motion(c, &ends[1], v));
    (p2 - p1, v2 - v1, a2 - a1)
}

/// What was computed for the last pair of ends, kept for the next row with the same ends (a
/// joint's rows are consecutive and share theirs).
struct LastEnds<T> {
    ends: Option<[Attachment; 2]>,
    value: T,
}

impl<T: Copy> LastEnds<T> {
    fn new(value: T) -> Self {
        LastEnds { ends: None, value }
    }

    fn get(&mut self, ends: &[Attachment; 2], compute: impl FnOnce() -> T) -> T {
        if self.ends.as_ref() != Some(ends) {
            self.value = compute();
            self.ends = Some(*ends);
        }
        self.value
    }
}

/// Every row's value and gradient in turn ([`Row::value_and_gradient`]): `value(k, value)` and
/// `block(k, group, translation, rotation)` for row `k`, the world points of ends shared by
/// consecutive rows computed once.
pub fn values_and_gradients<'r>(
    rows: impl IntoIterator<Item = &'r Row>,
    c: &Configuration,
    mut value: impl FnMut(usize, f64),
    mut block: impl FnMut(usize, usize, Vector3<f64>, Vector3<f64>),
) {
    let zero = Vector3::zeros();
    let mut last = LastEnds::new(((zero, zero), (zero, zero)));
    for (k, row) in rows.into_iter().enumerate() {
        let x = row.value_and_gradient_with(c, &mut |ends| last.get(ends, || end_points(c, ends)), |g, t, r| block(k, g, t, r));
        value(k, x);
    }
}

/// Every row's [`Row::acceleration_bias`] into `out`, the motion of ends shared by consecutive
/// rows computed once.
pub fn acceleration_biases<'r>(rows: impl IntoIterator<Item = &'r Row>, c: &Configuration, v: &[f64], out: &mut [f64]) {
    let zero = Vector3::zeros();
    let mut last = LastEnds::new((zero, zero, zero));
    for (row, o) in rows.into_iter().zip(out) {
        *o = row.acceleration_bias_with(c, v, &mut |ends| last.get(ends, || relative_motion(c, ends, v)));
    }
}

/// A constant-velocity joint's row: the vector part of the relative rotation along the bisector.
fn twist_value(c: &Configuration, groups: [usize; 2], bisector: &Vector3<f64>) -> f64 {
    let relative = rotation(c, groups[0]).inverse() * rotation(c, groups[1]);
    relative.as_ref().imag().dot(bisector)
}

/// Two unit vectors perpendicular to `axis` and to each other.
pub fn perpendiculars(axis: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = axis.normalize();
    let least = if a.x.abs() <= a.y.abs() && a.x.abs() <= a.z.abs() {
        Vector3::x()
    } else if a.y.abs() <= a.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let b = a.cross(&least).normalize();
    (b, a.cross(&b))
}

/// The rows of one joint. `parent`/`child` give the attachment of a design point to each side.
pub fn rows_for(
    kind: &JointKind,
    origin: Vector3<f64>,
    parent: &dyn Fn(Vector3<f64>) -> Attachment,
    child: &dyn Fn(Vector3<f64>) -> Attachment,
) -> Vec<Row> {
    let ends = [parent(origin), child(origin)];
    let (ga, gb) = (ends[0].group, ends[1].group);
    let points = || (0..3).map(|axis| Row::Point { ends, axis }).collect::<Vec<_>>();
    let fixed = |group: usize, vector: Vector3<f64>| Fixed { group, vector };
    match kind {
        JointKind::Fixed | JointKind::Floating => Vec::new(),
        JointKind::Spherical => points(),
        JointKind::Revolute { axis } => {
            let (b, c) = perpendiculars(*axis);
            let mut rows = points();
            rows.push(Row::Dot { u: fixed(ga, b), w: fixed(gb, *axis) });
            rows.push(Row::Dot { u: fixed(ga, c), w: fixed(gb, *axis) });
            rows
        }
        JointKind::Prismatic { axis } => {
            let (b, c) = perpendiculars(*axis);
            vec![
                Row::Dot { u: fixed(ga, Vector3::x()), w: fixed(gb, Vector3::y()) },
                Row::Dot { u: fixed(ga, Vector3::y()), w: fixed(gb, Vector3::z()) },
                Row::Dot { u: fixed(ga, Vector3::z()), w: fixed(gb, Vector3::x()) },
                Row::Line { ends, direction: fixed(ga, b) },
                Row::Line { ends, direction: fixed(ga, c) },
            ]
        }
        JointKind::Cylindrical { axis } => {
            let (b, c) = perpendiculars(*axis);
            vec![
                Row::Dot { u: fixed(ga, b), w: fixed(gb, *axis) },
                Row::Dot { u: fixed(ga, c), w: fixed(gb, *axis) },
                Row::Line { ends, direction: fixed(ga, b) },
                Row::Line { ends, direction: fixed(ga, c) },
            ]
        }
        JointKind::Universal { axis1, axis2 } => {
            let mut rows = points();
            rows.push(Row::Dot { u: fixed(ga, *axis1), w: fixed(gb, *axis2) });
            rows
        }
        JointKind::ConstantVelocity { axis1, axis2 } => {
            let mut rows = points();
            rows.push(Row::Twist { groups: [ga, gb], bisector: (axis1 + axis2).normalize() });
            rows
        }
        JointKind::Distance { point1, point2 } => {
            vec![Row::Distance { ends: [parent(*point1), child(*point2)], length_m: (point2 - point1).norm() }]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every analytic gradient matches central differences of its value at a random
    /// configuration (tolerance 1e-7: h = 1e-6 gives truncation ~h^2 and rounding ~eps/h).
    #[test]
    fn gradients_match_finite_differences() {
        let a = Attachment { group: 1, offset_m: Vector3::new(0.1, -0.2, 0.3) };
        let b = Attachment { group: 2, offset_m: Vector3::new(-0.3, 0.1, 0.05) };
        let g = Attachment { group: 0, offset_m: Vector3::new(0.2, 0.0, 0.4) };
        let rows = [
            Row::Point { ends: [a, b], axis: 0 },
            Row::Point { ends: [g, b], axis: 2 },
            Row::Dot {
                u: Fixed { group: 1, vector: Vector3::new(0.0, 1.0, 0.0) },
                w: Fixed { group: 2, vector: Vector3::new(0.6, 0.0, 0.8) },
            },
            Row::Line { ends: [a, b], direction: Fixed { group: 1, vector: Vector3::new(0.0, 0.6, 0.8) } },
            Row::Distance { ends: [a, b], length_m: 0.3 },
        ];
        let c = Configuration {
            position_m: vec![Vector3::new(0.01, 0.02, -0.03), Vector3::new(0.5, 0.1, 0.2)],
            rotation: vec![
                UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.05, 0.2)),
                UnitQuaternion::from_scaled_axis(Vector3::new(-0.2, 0.1, 0.05)),
            ],
        };
        let h = 1e-6;
        for (r, row) in rows.iter().enumerate() {
            let mut j = DMatrix::zeros(1, 12);
            row.gradient_into(&c, &mut j, 0);
            for k in 0..12 {
                let mut d = vec![0.0; 12];
                d[k] = h;
                let plus = row.value(&c.perturbed(&d));
                d[k] = -h;
                let minus = row.value(&c.perturbed(&d));
                let fd = (plus - minus) / (2.0 * h);
                assert!((j[(0, k)] - fd).abs() < 1e-7, "row {r} column {k}: analytic {} vs fd {fd}", j[(0, k)]);
            }
        }
    }

    /// The constant-velocity row: spinning the child about the bisector violates it at first
    /// order, bending about an axis perpendicular to the bisector does not.
    #[test]
    fn constant_velocity_row_blocks_spin_only() {
        let row = rows_for(
            &JointKind::ConstantVelocity { axis1: Vector3::z(), axis2: Vector3::new(0.0, 0.6, 0.8) },
            Vector3::zeros(),
            &|p| Attachment { group: 0, offset_m: p },
            &|p| Attachment { group: 1, offset_m: p },
        )
        .pop()
        .unwrap();
        let bisector = (Vector3::z() + Vector3::new(0.0, 0.6, 0.8)).normalize();
        let spin = Configuration { position_m: vec![Vector3::zeros()], rotation: vec![UnitQuaternion::from_scaled_axis(bisector * 1e-3)] };
        let bend =
            Configuration { position_m: vec![Vector3::zeros()], rotation: vec![UnitQuaternion::from_scaled_axis(Vector3::x() * 1e-3)] };
        // vec(q) . b = sin(angle / 2) for a pure spin: 5e-4
        assert!((row.value(&spin) - 5e-4).abs() < 1e-9, "{}", row.value(&spin));
        assert!(row.value(&bend).abs() < 1e-12, "{}", row.value(&bend));
    }
}
