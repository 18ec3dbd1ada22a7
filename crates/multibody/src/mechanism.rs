//! The assembled mechanism: rigid groups (links joined by fixed joints merged), constraint
//! rows from the joints, force elements with resolved bodies and body-fixed points.
//!
//! The coordinates ([`Configuration`], [`Attachment`]) are in `coordinates.rs`, a leaf that
//! both this module and the constraint rows use.

use crate::ParseError;
use crate::constraints::Row;
pub use crate::coordinates::{Attachment, Configuration};
pub use crate::description::Group;
use crate::description::{Description, JointKind};
use nalgebra::{DMatrix, Matrix3, UnitQuaternion, Vector3};

/// Why a description cannot be assembled.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AssemblyError {
    /// The closed loops do not close at design position.
    #[error(
        "{path}: joint '{joint}' (line {line}) does not close at design position: constraint residual {residual:.3e} (m or rad); check its hardpoints"
    )]
    LoopDoesNotClose {
        /// File.
        path: String,
        /// Joint.
        joint: String,
        /// Line.
        line: usize,
        /// Largest residual.
        residual: f64,
    },
    /// A description that parsed but cannot be built.
    #[error(transparent)]
    Description(#[from] ParseError),
}

/// Force elements with resolved attachments.
#[derive(Debug, Clone, PartialEq)]
pub enum Element {
    /// Coil spring `F_compression = k (L0 - L)`.
    Spring {
        /// Name.
        name: String,
        /// Ends.
        ends: [Attachment; 2],
        /// N/m.
        stiffness_n_per_m: f64,
        /// m.
        free_length_m: f64,
    },
    /// Tabulated damper `F_tension = table(dL/dt)`.
    Damper {
        /// Name.
        name: String,
        /// Ends.
        ends: [Attachment; 2],
        /// Strictly increasing velocities, m/s.
        velocity_mps: Vec<f64>,
        /// Forces, N.
        force_n: Vec<f64>,
    },
    /// Linear 6-DOF bushing.
    Bushing {
        /// Name.
        name: String,
        /// The point in body 1 and in body 2 (coincident at design).
        ends: [Attachment; 2],
        /// Rows: bushing axes in body-1 coordinates at design.
        frame: Matrix3<f64>,
        /// Stiffness diagonal.
        stiffness: [f64; 6],
        /// Damping diagonal.
        damping: [f64; 6],
    },
    /// The tire: a vertical point-follower spring and damper on the road under the wheel centre.
    Tire(TireElement),
}

/// The tire as assembled.
#[derive(Debug, Clone, PartialEq)]
pub struct TireElement {
    /// The wheel centre.
    pub centre: Attachment,
    /// N/m.
    pub stiffness_n_per_m: f64,
    /// N s/m.
    pub damping_ns_per_m: f64,
    /// m.
    pub unloaded_radius_m: f64,
    /// Lift-off allowed.
    pub lift_off: bool,
}

/// An assembled mechanism: immutable topology and parameters.
#[derive(Debug, Clone)]
pub struct Mechanism {
    /// Model name.
    pub name: String,
    /// Groups; 0 is the ground.
    pub groups: Vec<Group>,
    /// Constraint rows, with the joint each comes from.
    pub rows: Vec<(Row, usize)>,
    /// Joint names and lines, indexed by `rows[k].1`.
    pub joints: Vec<(String, usize)>,
    /// Force elements, the tire last.
    pub elements: Vec<Element>,
    /// Sensors: name and point.
    pub sensors: Vec<(String, Attachment)>,
    /// Gravity, m/s^2.
    pub gravity_mps2: Vector3<f64>,
    /// Group index of each link name.
    link_group: Vec<(String, usize)>,
}

impl Mechanism {
    /// Assembles a description: merges fixed joints ([`Description::rigid_groups`]), resolves names, builds constraint rows and
    /// checks that every loop closes at design position (residual below 1e-6 m or rad).
    ///
    /// # Errors
    /// [`AssemblyError::LoopDoesNotClose`] naming the joint and its residual.
    pub fn assemble(d: &Description) -> Result<Self, AssemblyError> {
        let (groups, link_group) = d.rigid_groups();
        let group_of = |name: &str| link_group.iter().find(|(l, _)| l == name).map(|(_, g)| *g).unwrap_or(0);
        let attach = |name: &str, point: Vector3<f64>| {
            let g = group_of(name);
            Attachment { group: g, offset_m: point - groups[g].com_m }
        };
        let mut rows = Vec::new();
        let mut joints = Vec::new();
        for j in d.joints.iter().filter(|j| j.kind != JointKind::Fixed) {
            let (a, b) = (group_of(&j.parent), group_of(&j.child));
            let joint_index = joints.len();
            joints.push((j.name.clone(), j.line));
            let _ = (a, b);
            let parent_side = |p: Vector3<f64>| attach(&j.parent, p);
            let child_side = |p: Vector3<f64>| attach(&j.child, p);
            for row in crate::constraints::rows_for(&j.kind, j.origin_m, &parent_side, &child_side) {
                rows.push((row, joint_index));
            }
        }
        let mut elements = Vec::new();
        for s in &d.springs {
            elements.push(Element::Spring {
                name: s.name.clone(),
                ends: [attach(&s.body1, s.point1_m), attach(&s.body2, s.point2_m)],
                stiffness_n_per_m: s.stiffness_n_per_m,
                free_length_m: s.free_length_m,
            });
        }
        for s in &d.dampers {
            elements.push(Element::Damper {
                name: s.name.clone(),
                ends: [attach(&s.body1, s.point1_m), attach(&s.body2, s.point2_m)],
                velocity_mps: s.velocity_mps.clone(),
                force_n: s.force_n.clone(),
            });
        }
        for b in &d.bushings {
            elements.push(Element::Bushing {
                name: b.name.clone(),
                ends: [attach(&b.body1, b.location_m), attach(&b.body2, b.location_m)],
                frame: b.frame,
                stiffness: b.stiffness,
                damping: b.damping,
            });
        }
        if let Some(t) = &d.tire {
            elements.push(Element::Tire(TireElement {
                centre: attach(&t.body, t.centre_m),
                stiffness_n_per_m: t.stiffness_n_per_m,
                damping_ns_per_m: t.damping_ns_per_m,
                unloaded_radius_m: t.unloaded_radius_m,
                lift_off: t.lift_off,
            }));
        }
        let sensors = d.sensors.iter().map(|s| (s.name.clone(), attach(&s.link, s.point_m))).collect();
        let mechanism =
            Mechanism { name: d.name.clone(), groups, rows, joints, elements, sensors, gravity_mps2: d.gravity_mps2, link_group };
        // loops must close at design
        let design = mechanism.design();
        let mut worst: Vec<f64> = vec![0.0; mechanism.joints.len()];
        for (row, joint) in &mechanism.rows {
            worst[*joint] = worst[*joint].max(row.value(&design).abs());
        }
        if let Some((k, &residual)) = worst.iter().enumerate().find(|(_, r)| **r > 1e-6) {
            return Err(AssemblyError::LoopDoesNotClose {
                path: d.path.clone(),
                joint: mechanism.joints[k].0.clone(),
                line: mechanism.joints[k].1,
                residual,
            });
        }
        Ok(mechanism)
    }

    /// Moving groups.
    pub fn moving(&self) -> usize {
        self.groups.len() - 1
    }

    /// The group holding a link.
    pub fn group_of(&self, link: &str) -> Option<usize> {
        self.link_group.iter().find(|(l, _)| l == link).map(|(_, g)| *g)
    }

    /// The tire, if the model has one.
    pub fn tire(&self) -> Option<&TireElement> {
        self.elements.iter().find_map(|e| if let Element::Tire(t) = e { Some(t) } else { None })
    }

    /// The tire, to change its parameters.
    pub fn tire_mut(&mut self) -> Option<&mut TireElement> {
        self.elements.iter_mut().find_map(|e| if let Element::Tire(t) = e { Some(t) } else { None })
    }

    /// The design configuration.
    pub fn design(&self) -> Configuration {
        Configuration {
            position_m: self.groups[1..].iter().map(|g| g.com_m).collect(),
            rotation: vec![UnitQuaternion::identity(); self.moving()],
        }
    }

    /// World position of an attachment.
    pub fn point(&self, c: &Configuration, a: &Attachment) -> Vector3<f64> {
        if a.group == 0 { a.offset_m } else { c.position_m[a.group - 1] + c.rotation[a.group - 1] * a.offset_m }
    }

    /// World velocity of an attachment for group twists `velocity` (6 per moving group).
    pub fn point_velocity(&self, c: &Configuration, velocity: &[f64], a: &Attachment) -> Vector3<f64> {
        if a.group == 0 {
            return Vector3::zeros();
        }
        let v = &velocity[6 * (a.group - 1)..6 * a.group];
        let arm = c.rotation[a.group - 1] * a.offset_m;
        Vector3::new(v[0], v[1], v[2]) + Vector3::new(v[3], v[4], v[5]).cross(&arm)
    }

    /// Constraint values, one per row.
    pub fn constraint_values(&self, c: &Configuration) -> Vec<f64> {
        self.rows.iter().map(|(r, _)| r.value(c)).collect()
    }

    /// Constraint Jacobian with respect to the group twists (rows x 6 moving).
    pub fn constraint_jacobian(&self, c: &Configuration) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(self.rows.len(), 6 * self.moving());
        for (k, (row, _)) in self.rows.iter().enumerate() {
            row.gradient_into(c, &mut j, k);
        }
        j
    }

    /// The mass matrix for the twists (block diagonal: `m I`, `R I R^T`).
    pub fn mass_matrix(&self, c: &Configuration) -> DMatrix<f64> {
        let n = self.moving();
        let mut m = DMatrix::zeros(6 * n, 6 * n);
        for i in 0..n {
            let g = &self.groups[i + 1];
            let r = c.rotation[i].to_rotation_matrix();
            let inertia = r.matrix() * g.inertia_kg_m2 * r.matrix().transpose();
            for k in 0..3 {
                m[(6 * i + k, 6 * i + k)] = g.mass_kg;
            }
            m.view_mut((6 * i + 3, 6 * i + 3), (3, 3)).copy_from(&inertia);
        }
        m
    }
}
