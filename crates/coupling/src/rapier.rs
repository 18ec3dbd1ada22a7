//! A mechanism rebuilt in rapier3d (f64), an independent rigid-body engine: for cross-checks of
//! the equations of motion and as a fixed-step point of the accuracy study.
//!
//! One rigid body per group (same mass, centre of mass, inertia), the spanning tree of joints as
//! reduced-coordinate multibody joints, the remaining (loop-closing) joints as impulse joints.
//! Rapier has no massless distance link, so a distance joint becomes a 0.2 kg rod with ball
//! joints at both ends. Force laws are not re-implemented: each step the groups' wrenches come
//! from roadrec's `applied_into` at rapier's poses and velocities (what is checked is
//! kinematics, constraints and integration, not the force laws). Rapier's fixed-step,
//! soft-constraint solver has no error control.

use crate::{CouplingError, PlantProblem};
use nalgebra::{UnitQuaternion, Vector3};
use rapier3d_f64::prelude::*;
use roadrec_multibody::forces::{Inputs, applied_into};
use roadrec_multibody::{Configuration, Description, JointKind, Mechanism};

fn v(x: Vector3<f64>) -> Vector {
    Vector::new(x.x, x.y, x.z)
}

fn frame_with_x(axis: Vector3<f64>, second: Option<Vector3<f64>>) -> Rotation {
    let x = axis.normalize();
    let helper = second.unwrap_or(if x.z.abs() < 0.9 { Vector3::z() } else { Vector3::x() });
    let y = (helper - x * x.dot(&helper)).normalize();
    let z = x.cross(&y);
    Rotation::from_mat3(&Matrix::from_cols(v(x), v(y), v(z)))
}

/// A mechanism rebuilt in rapier.
pub struct World {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse: ImpulseJointSet,
    multibody: MultibodyJointSet,
    handles: Vec<RigidBodyHandle>,
}

/// Rebuilds mechanism `m`, assembled from description `d`, in rapier (see the module
/// documentation).
///
/// # Errors
/// A constant-velocity joint (rapier has none).
pub fn build(d: &Description, m: &Mechanism) -> Result<World, CouplingError> {
    let mut bodies = RigidBodySet::new();
    let mut handles = Vec::new();
    for (g, group) in m.groups.iter().enumerate() {
        let builder = if g == 0 { RigidBodyBuilder::fixed() } else { RigidBodyBuilder::dynamic() };
        let i = group.inertia_kg_m2;
        let inertia = Matrix::from_cols(
            Vector::new(i[(0, 0)], i[(1, 0)], i[(2, 0)]),
            Vector::new(i[(0, 1)], i[(1, 1)], i[(2, 1)]),
            Vector::new(i[(0, 2)], i[(1, 2)], i[(2, 2)]),
        );
        let mut b = builder.translation(v(group.com_m)).can_sleep(false);
        if g != 0 {
            b = b.additional_mass_properties(MassProperties::with_inertia_matrix(Vector::ZERO, group.mass_kg, inertia));
        }
        handles.push(bodies.insert(b.build()));
    }
    let mut impulse = ImpulseJointSet::new();
    let mut multibody = MultibodyJointSet::new();
    let mut in_tree = vec![false; m.groups.len()];
    in_tree[0] = true;
    let group = |name: &str| m.group_of(name).ok_or_else(|| crate::plant_error(&m.name, PlantProblem::RapierLink(name.to_string())));
    // joints in file order; the first joint reaching a new group joins the tree
    for j in d.joints.iter().filter(|j| j.kind != JointKind::Fixed) {
        let (a, b) = (group(&j.parent)?, group(&j.child)?);
        let anchor = |g: usize, p: Vector3<f64>| v(p - m.groups[g].com_m);
        let joint: GenericJoint = match &j.kind {
            JointKind::Spherical => {
                SphericalJointBuilder::new().local_anchor1(anchor(a, j.origin_m)).local_anchor2(anchor(b, j.origin_m)).build().into()
            }
            JointKind::Revolute { axis } => {
                RevoluteJointBuilder::new(v(*axis)).local_anchor1(anchor(a, j.origin_m)).local_anchor2(anchor(b, j.origin_m)).build().into()
            }
            JointKind::Prismatic { axis } => PrismaticJointBuilder::new(v(*axis))
                .local_anchor1(anchor(a, j.origin_m))
                .local_anchor2(anchor(b, j.origin_m))
                .build()
                .into(),
            JointKind::Cylindrical { axis } => {
                let r = frame_with_x(*axis, None);
                GenericJointBuilder::new(JointAxesMask::LIN_Y | JointAxesMask::LIN_Z | JointAxesMask::ANG_Y | JointAxesMask::ANG_Z)
                    .local_frame1(Pose::from_parts(anchor(a, j.origin_m), r))
                    .local_frame2(Pose::from_parts(anchor(b, j.origin_m), r))
                    .build()
            }
            JointKind::Universal { axis1, axis2 } => {
                let r = frame_with_x(*axis1, Some(*axis2));
                GenericJointBuilder::new(JointAxesMask::LIN_X | JointAxesMask::LIN_Y | JointAxesMask::LIN_Z | JointAxesMask::ANG_Z)
                    .local_frame1(Pose::from_parts(anchor(a, j.origin_m), r))
                    .local_frame2(Pose::from_parts(anchor(b, j.origin_m), r))
                    .build()
            }
            JointKind::Floating => continue,
            JointKind::Distance { point1, point2 } => {
                // a light rod with ball joints at both ends
                let centre = 0.5 * (point1 + point2);
                let rod = bodies.insert(
                    RigidBodyBuilder::dynamic()
                        .translation(v(centre))
                        .can_sleep(false)
                        .additional_mass_properties(MassProperties::new(Vector::ZERO, 0.2, Vector::new(1e-4, 1e-4, 1e-4)))
                        .build(),
                );
                let first = SphericalJointBuilder::new().local_anchor1(anchor(a, *point1)).local_anchor2(v(point1 - centre)).build();
                let second = SphericalJointBuilder::new().local_anchor1(v(point2 - centre)).local_anchor2(anchor(b, *point2)).build();
                impulse.insert(handles[a], rod, first, true);
                impulse.insert(rod, handles[b], second, true);
                continue;
            }
            JointKind::Fixed => continue,
            JointKind::ConstantVelocity { .. } => {
                return Err(crate::plant_error(&m.name, PlantProblem::RapierJoint(j.name.clone())));
            }
        };
        // rapier's multibody joints implement the standard lock patterns only: universal and
        // cylindrical joints always close through impulse joints
        let tree_type = matches!(j.kind, JointKind::Spherical | JointKind::Revolute { .. } | JointKind::Prismatic { .. });
        if tree_type && !in_tree[b] && multibody.insert(handles[a], handles[b], joint, true).is_some() {
            in_tree[b] = true;
        } else {
            impulse.insert(handles[a], handles[b], joint, true);
        }
    }
    Ok(World { bodies, colliders: ColliderSet::new(), impulse, multibody, handles })
}

/// The configuration and twists of `m` at rapier's current poses and velocities.
pub fn configuration(m: &Mechanism, w: &World) -> (Configuration, Vec<f64>) {
    let mut c = m.design();
    let mut velocity = vec![0.0; 6 * m.moving()];
    for g in 1..m.groups.len() {
        let b = &w.bodies[w.handles[g]];
        let p = b.translation();
        let q = b.rotation();
        c.position_m[g - 1] = Vector3::new(p.x, p.y, p.z);
        c.rotation[g - 1] = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
        let (lv, av) = (b.linvel(), b.angvel());
        velocity[6 * (g - 1)..6 * g].copy_from_slice(&[lv.x, lv.y, lv.z, av.x, av.y, av.z]);
    }
    (c, velocity)
}

/// Runs rapier over `road` (sampled at `rate`, linear between samples) with `substeps` fixed
/// steps per sample, returning the configuration at every sample.
pub fn run(m: &Mechanism, w: &mut World, road: &[f64], rate: f64, substeps: usize) -> Vec<Configuration> {
    let params = IntegrationParameters { dt: 1.0 / (rate * substeps as f64), num_solver_iterations: 8, ..Default::default() };
    let mut pipeline = PhysicsPipeline::new();
    let mut islands = IslandManager::new();
    let mut broad = DefaultBroadPhase::new();
    let mut narrow = NarrowPhase::new();
    let mut soft = SoftBodySet::new();
    let mut ccd = CCDSolver::new();
    let mut out = Vec::with_capacity(road.len());
    let mut wrench = Vec::new();
    for k in 0..road.len() {
        out.push(configuration(m, w).0);
        for s in 0..substeps {
            let t_fraction = s as f64 / substeps as f64;
            let road_now = if k + 1 < road.len() { road[k] + t_fraction * (road[k + 1] - road[k]) } else { road[k] };
            let (c, velocity) = configuration(m, w);
            applied_into(m, &c, &velocity, &Inputs { road_m: road_now, gravity: true, tire: true }, &mut wrench);
            for g in 1..m.groups.len() {
                let b = &mut w.bodies[w.handles[g]];
                b.reset_forces(true);
                b.reset_torques(true);
                let f = &wrench[6 * (g - 1)..6 * g];
                // roadrec's wrenches include gravity; rapier's gravity is set to zero
                b.add_force(Vector::new(f[0], f[1], f[2]), true);
                b.add_torque(Vector::new(f[3], f[4], f[5]), true);
            }
            pipeline.step(
                Vector::ZERO,
                &params,
                &mut islands,
                &mut broad,
                &mut narrow,
                &mut w.bodies,
                &mut w.colliders,
                &mut w.impulse,
                &mut w.multibody,
                &mut soft,
                &mut ccd,
                &(),
                &(),
            );
        }
    }
    out
}
