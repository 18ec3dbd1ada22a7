//! Where a model file's coordinates live: the link frames of standard URDF, or, as an explicit
//! opt-in written in the file, the vehicle frame for every link.
//!
//! A [`Description`](crate::Description) holds everything in the vehicle frame at design
//! position. `Frames` maps a file's numbers there:
//!
//! * [`Convention::Urdf`] (the default, what the URDF specification says): a `<joint>`'s
//!   `<origin xyz rpy>` is its child link's frame in the parent link's frame, `xyz` then
//!   fixed-axis roll-pitch-yaw (`R = Rz(yaw) Ry(pitch) Rx(roll)`), so the frames compose along
//!   the tree from the root link (the ground, whose frame is the vehicle frame). The joint sits
//!   at the child frame's origin and its `<axis>` is in the child frame. An inertial origin is in
//!   its link's frame. The roadrec elements give each point and direction in the frame of the
//!   link it is fixed to: a spring's or damper's `point1` in `body1` and `point2` in `body2`, a
//!   bushing's `xyz` and `frame` in `body1`, the tire's `centre` in `body`, a sensor's `xyz` in
//!   `link`, a `<roadrec:joint>`'s `xyz`, `axis`, `axis1` and `point1` in its `parent` and
//!   `axis2` and `point2` in its `child`. The tire's `road_point` and gravity are in the vehicle
//!   frame.
//! * [`Convention::Vehicle`] (`<roadrec:frames convention="vehicle"/>`): every link frame is the
//!   vehicle frame at design, so every number is a hardpoint; joint origins carry no rotation.
//!   The built-in corners are written this way, as their vehicle data are.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// How a model file's coordinates are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Convention {
    /// Standard URDF link frames (the default).
    Urdf,
    /// Every link frame is the vehicle frame at design (`<roadrec:frames convention="vehicle"/>`).
    Vehicle,
}

impl Convention {
    /// Parses the `convention` attribute of `<roadrec:frames>`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "urdf" => Some(Convention::Urdf),
            "vehicle" => Some(Convention::Vehicle),
            _ => None,
        }
    }
}

/// A standard `<joint>` as far as frames go: it places its child's frame in its parent's.
#[derive(Debug, Clone)]
pub(crate) struct TreeJoint<'a> {
    pub name: &'a str,
    pub parent: &'a str,
    pub child: &'a str,
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
    pub line: usize,
}

/// Why the link frames cannot be placed: the line, the element and what to do.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FrameProblem {
    pub line: usize,
    pub element: String,
    pub message: String,
}

/// The design pose of each link frame in the vehicle frame (identity for a link not listed).
#[derive(Debug, Clone, Default)]
pub(crate) struct Frames {
    poses: HashMap<String, Isometry3<f64>>,
}

impl Frames {
    /// Every link frame is the vehicle frame.
    pub fn vehicle() -> Self {
        Frames::default()
    }

    /// The URDF tree's frames from the root link `root` (`links` with their lines).
    ///
    /// # Errors
    /// The root is a joint's child; a link is the child of two joints (loops close through
    /// `<roadrec:joint>`); a link no chain of `<joint>`s from the root reaches.
    pub fn urdf(root: &str, links: &[(&str, usize)], joints: &[TreeJoint]) -> Result<Self, FrameProblem> {
        let mut parent_joint: HashMap<&str, &TreeJoint> = HashMap::new();
        for joint in joints {
            let problem = |message: String| FrameProblem { line: joint.line, element: format!("joint '{}'", joint.name), message };
            if joint.child == root {
                return Err(problem(format!(
                    "has the root link '{root}' (the ground, the first link) as its child: the ground's frame is the vehicle frame; make it the parent"
                )));
            }
            if let Some(other) = parent_joint.insert(joint.child, joint) {
                return Err(problem(format!(
                    "link '{}' is already the child of joint '{}': in a URDF tree each link has one parent joint; close a loop with a <roadrec:joint>",
                    joint.child, other.name
                )));
            }
        }
        let mut poses: HashMap<String, Isometry3<f64>> = HashMap::from([(root.to_string(), Isometry3::identity())]);
        // each pass places the children of placed links; a tree of n links needs at most n
        for _ in 0..=links.len() {
            let before = poses.len();
            for joint in joints {
                if poses.contains_key(joint.child) {
                    continue;
                }
                if let Some(parent) = poses.get(joint.parent).copied() {
                    let [r, p, y] = joint.rpy;
                    let origin =
                        Isometry3::from_parts(Translation3::from(Vector3::from(joint.xyz)), UnitQuaternion::from_euler_angles(r, p, y));
                    poses.insert(joint.child.to_string(), parent * origin);
                }
            }
            if poses.len() == before {
                break;
            }
        }
        if let Some((name, line)) = links.iter().find(|(name, _)| !poses.contains_key(*name)) {
            return Err(FrameProblem {
                line: *line,
                element: format!("link '{name}'"),
                message: format!(
                    "no chain of <joint>s from the ground '{root}' places this link's frame: in standard URDF each link is the child of one <joint> (floating for a link held by bushings only), or write <roadrec:frames convention=\"vehicle\"/> to give every coordinate in the vehicle frame"
                ),
            });
        }
        Ok(Frames { poses })
    }

    fn pose(&self, link: &str) -> Isometry3<f64> {
        self.poses.get(link).copied().unwrap_or_else(Isometry3::identity)
    }

    /// A point given in `link`'s frame, in the vehicle frame.
    pub fn point(&self, link: &str, p: Vector3<f64>) -> Vector3<f64> {
        self.pose(link).transform_point(&Point3::from(p)).coords
    }

    /// A direction given in `link`'s frame, in the vehicle frame.
    pub fn direction(&self, link: &str, v: Vector3<f64>) -> Vector3<f64> {
        self.pose(link).rotation * v
    }

    /// The rotation from `link`'s frame to the vehicle frame.
    pub fn rotation(&self, link: &str) -> Matrix3<f64> {
        self.pose(link).rotation.to_rotation_matrix().into_inner()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn joint<'a>(name: &'a str, parent: &'a str, child: &'a str, xyz: [f64; 3], rpy: [f64; 3]) -> TreeJoint<'a> {
        TreeJoint { name, parent, child, xyz, rpy, line: 1 }
    }

    /// Hand-computed: `a` at (1, 0, 0) turned 90 degrees about z (its x axis is the vehicle's
    /// y); `b` 1 m along `a`'s x, so at (1, 1, 0), turned 90 degrees about its own x after that
    /// (`Rz(90) Rx(90)`: its x, y, z axes are the vehicle's y, z, x).
    #[test]
    fn frames_compose_along_the_tree_with_fixed_axis_rpy() {
        let links = [("ground", 1), ("a", 2), ("b", 3)];
        let joints = [
            joint("jb", "a", "b", [1.0, 0.0, 0.0], [FRAC_PI_2, 0.0, 0.0]),
            joint("ja", "ground", "a", [1.0, 0.0, 0.0], [0.0, 0.0, FRAC_PI_2]),
        ];
        let f = Frames::urdf("ground", &links, &joints).unwrap();
        let close = |a: Vector3<f64>, b: [f64; 3]| assert!((a - Vector3::from(b)).amax() < 1e-15, "{a:?} vs {b:?}");
        close(f.point("a", Vector3::zeros()), [1.0, 0.0, 0.0]);
        close(f.direction("a", Vector3::x()), [0.0, 1.0, 0.0]);
        close(f.point("b", Vector3::zeros()), [1.0, 1.0, 0.0]);
        close(f.direction("b", Vector3::x()), [0.0, 1.0, 0.0]);
        close(f.direction("b", Vector3::y()), [0.0, 0.0, 1.0]);
        close(f.direction("b", Vector3::z()), [1.0, 0.0, 0.0]);
        close(f.point("b", Vector3::new(0.0, 0.0, 1.0)), [2.0, 1.0, 0.0]);
        // roll, pitch and yaw together about the fixed axes: R = Rz(y) Ry(p) Rx(r)
        let (r, p, y) = (0.3, -0.4, 1.1);
        let f = Frames::urdf("ground", &links[..2], &[joint("ja", "ground", "a", [0.0; 3], [r, p, y])]).unwrap();
        let (rx, ry, rz) = (
            Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos()),
            Matrix3::new(p.cos(), 0.0, p.sin(), 0.0, 1.0, 0.0, -p.sin(), 0.0, p.cos()),
            Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0),
        );
        assert!((f.rotation("a") - rz * ry * rx).amax() < 1e-15);
    }

    #[test]
    fn a_second_parent_an_unplaced_link_and_a_child_root_are_refused() {
        let links = [("ground", 1), ("a", 2), ("b", 3)];
        let twice = [joint("j1", "ground", "a", [0.0; 3], [0.0; 3]), joint("j2", "ground", "a", [0.0; 3], [0.0; 3])];
        assert!(Frames::urdf("ground", &links[..2], &twice).unwrap_err().message.contains("already the child of joint 'j1'"));
        let loose = [joint("j1", "ground", "a", [0.0; 3], [0.0; 3])];
        let e = Frames::urdf("ground", &links, &loose).unwrap_err();
        assert_eq!((e.line, e.element.as_str()), (3, "link 'b'"));
        let root = [joint("j1", "a", "ground", [0.0; 3], [0.0; 3])];
        assert!(Frames::urdf("ground", &links[..2], &root).unwrap_err().message.contains("root link"));
    }
}
