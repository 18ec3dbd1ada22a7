//! The model description: plain data, exactly what the file says, with source lines.
//!
//! Every point, axis and inertia in a description is in the vehicle frame at design position
//! (ISO 8855, x forward, y left, z up), m: the parser maps the file's link frames there
//! ([`crate::frames`]).

use nalgebra::{Matrix3, Vector3};

/// A rigid group: one link or several joined by fixed joints.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Links in the group.
    pub links: Vec<String>,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Design centre of mass, m.
    pub com_m: Vector3<f64>,
    /// Inertia about the centre of mass, design axes, kg m^2.
    pub inertia_kg_m2: Matrix3<f64>,
}

/// A rigid body.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Name.
    pub name: String,
    /// Mass, kg (0 for the ground link).
    pub mass_kg: f64,
    /// Centre of mass at design position, m.
    pub com_m: Vector3<f64>,
    /// Inertia about the centre of mass in vehicle axes, kg m^2.
    pub inertia_kg_m2: Matrix3<f64>,
    /// Line in the file.
    pub line: usize,
}

/// Joint types. Each constrains the child relative to the parent as stated.
#[derive(Debug, Clone, PartialEq)]
pub enum JointKind {
    /// Rigid connection (6 constraints).
    Fixed,
    /// Rotation about `axis` through the origin only (5).
    Revolute {
        /// Unit axis, vehicle frame.
        axis: Vector3<f64>,
    },
    /// Translation along `axis` only, no rotation (5).
    Prismatic {
        /// Unit axis.
        axis: Vector3<f64>,
    },
    /// Translation along and rotation about `axis` through the origin (4).
    Cylindrical {
        /// Unit axis.
        axis: Vector3<f64>,
    },
    /// Points coincide at the origin (3).
    Spherical,
    /// Points coincide; `axis1` fixed in the parent stays perpendicular to `axis2` fixed in the
    /// child (4).
    Universal {
        /// Parent axis.
        axis1: Vector3<f64>,
        /// Child axis.
        axis2: Vector3<f64>,
    },
    /// Points coincide and the two shafts `axis1`, `axis2` keep equal angles to the bisector
    /// plane (4).
    ConstantVelocity {
        /// Parent shaft axis.
        axis1: Vector3<f64>,
        /// Child shaft axis.
        axis2: Vector3<f64>,
    },
    /// Massless rigid link with ball joints: `|p2 - p1|` stays at its design length (1).
    Distance {
        /// Point on the parent, m.
        point1: Vector3<f64>,
        /// Point on the child, m.
        point2: Vector3<f64>,
    },
    /// No constraint (0): a body held by force elements only (a link on bushings).
    Floating,
}

impl JointKind {
    /// Number of scalar constraints.
    pub fn constraints(&self) -> usize {
        match self {
            JointKind::Fixed => 6,
            JointKind::Revolute { .. } | JointKind::Prismatic { .. } => 5,
            JointKind::Cylindrical { .. } | JointKind::Universal { .. } | JointKind::ConstantVelocity { .. } => 4,
            JointKind::Spherical => 3,
            JointKind::Distance { .. } => 1,
            JointKind::Floating => 0,
        }
    }

    /// The name used in model files.
    pub fn name(&self) -> &'static str {
        match self {
            JointKind::Fixed => "fixed",
            JointKind::Revolute { .. } => "revolute",
            JointKind::Prismatic { .. } => "prismatic",
            JointKind::Cylindrical { .. } => "cylindrical",
            JointKind::Spherical => "spherical",
            JointKind::Universal { .. } => "universal",
            JointKind::ConstantVelocity { .. } => "constant-velocity",
            JointKind::Distance { .. } => "distance",
            JointKind::Floating => "floating",
        }
    }
}

/// A joint between two links.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name.
    pub name: String,
    /// Type and axes.
    pub kind: JointKind,
    /// Parent link.
    pub parent: String,
    /// Child link.
    pub child: String,
    /// Joint location (hardpoint), m.
    pub origin_m: Vector3<f64>,
    /// Line in the file.
    pub line: usize,
}

/// A linear coil spring between two points: `F_compression = k (L0 - L)` along the line of the
/// points.
#[derive(Debug, Clone, PartialEq)]
pub struct Spring {
    /// Name.
    pub name: String,
    /// First link and point.
    pub body1: String,
    /// Point on `body1`, m.
    pub point1_m: Vector3<f64>,
    /// Second link.
    pub body2: String,
    /// Point on `body2`, m.
    pub point2_m: Vector3<f64>,
    /// Stiffness, N/m (linear law).
    pub stiffness_n_per_m: f64,
    /// Free length, m.
    pub free_length_m: f64,
    /// Line in the file.
    pub line: usize,
}

/// A damper with a tabulated force-velocity curve: `F = table(dL/dt)`, `dL/dt > 0` extension
/// (rebound), `F > 0` tension; linear interpolation, linear extrapolation of the end segments.
#[derive(Debug, Clone, PartialEq)]
pub struct Damper {
    /// Name.
    pub name: String,
    /// First link.
    pub body1: String,
    /// Point on `body1`, m.
    pub point1_m: Vector3<f64>,
    /// Second link.
    pub body2: String,
    /// Point on `body2`, m.
    pub point2_m: Vector3<f64>,
    /// Strictly increasing velocities, m/s.
    pub velocity_mps: Vec<f64>,
    /// Forces, N.
    pub force_n: Vec<f64>,
    /// Line in the file.
    pub line: usize,
}

/// A linear 6-DOF bushing: `[F; M] = -K [d; theta] - D [v; omega]` on `body2` in the bushing
/// frame (fixed in `body1`), zero at design position.
#[derive(Debug, Clone, PartialEq)]
pub struct Bushing {
    /// Name.
    pub name: String,
    /// Link carrying the bushing frame.
    pub body1: String,
    /// Other link.
    pub body2: String,
    /// Location, m.
    pub location_m: Vector3<f64>,
    /// Rows are the bushing x, y, z axes in vehicle axes at design.
    pub frame: Matrix3<f64>,
    /// Stiffness diagonal: N/m (x, y, z), N m/rad (rx, ry, rz).
    pub stiffness: [f64; 6],
    /// Damping diagonal: N s/m, N m s/rad.
    pub damping: [f64; 6],
    /// Line in the file.
    pub line: usize,
}

/// The tire: a vertical spring at the wheel centre against the road height at a fixed point,
/// `Fz = kt (R0 - (z_wc - z_road)) (+ damping)`; bilateral unless `lift_off`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tire {
    /// Wheel link.
    pub body: String,
    /// Wheel centre at design, m.
    pub centre_m: Vector3<f64>,
    /// Vertical stiffness, N/m.
    pub stiffness_n_per_m: f64,
    /// Vertical damping, N s/m (default 0).
    pub damping_ns_per_m: f64,
    /// Unloaded radius, m.
    pub unloaded_radius_m: f64,
    /// Road contact point (x, y fixed; z ignored), m.
    pub road_point_m: Vector3<f64>,
    /// Whether the tire may leave the road (force clipped at 0); default false.
    pub lift_off: bool,
    /// Line in the file.
    pub line: usize,
}

/// An accelerometer: vertical kinematic acceleration of a point fixed in a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    /// Name ("body", "wheel"): the CSV column is `{name}_acc_mps2`.
    pub name: String,
    /// Link.
    pub link: String,
    /// Point, m.
    pub point_m: Vector3<f64>,
    /// Line in the file.
    pub line: usize,
}

/// A parsed, checked model file.
#[derive(Debug, Clone, PartialEq)]
pub struct Description {
    /// Model name.
    pub name: String,
    /// File path, for messages.
    pub path: String,
    /// Links (the first is the ground).
    pub links: Vec<Link>,
    /// All joints, tree and loop-closing alike: the spanning tree is the mechanism's business.
    pub joints: Vec<Joint>,
    /// Springs.
    pub springs: Vec<Spring>,
    /// Dampers.
    pub dampers: Vec<Damper>,
    /// Bushings.
    pub bushings: Vec<Bushing>,
    /// The tire.
    pub tire: Option<Tire>,
    /// Sensors.
    pub sensors: Vec<Sensor>,
    /// Gravity, m/s^2.
    pub gravity_mps2: Vector3<f64>,
}

impl Description {
    /// `6 (moving rigid groups) - constraints`, with links joined by fixed joints counted as
    /// one group (Gruebler's count; redundant constraints would make it too low).
    pub fn degrees_of_freedom_estimate(&self) -> i64 {
        let fixed = self.joints.iter().filter(|j| j.kind == JointKind::Fixed).count() as i64;
        let moving = self.links.len() as i64 - 1 - fixed;
        let constraints: i64 = self.joints.iter().filter(|j| j.kind != JointKind::Fixed).map(|j| j.kind.constraints() as i64).sum();
        6 * moving - constraints
    }

    /// A link by name.
    pub fn link(&self, name: &str) -> Option<&Link> {
        self.links.iter().find(|l| l.name == name)
    }

    /// The rigid groups: links joined by fixed joints merged into one body (union-find), the
    /// ground's group first, then in order of first appearance; with each link's group index.
    /// A group's mass and inertia are its links' summed (parallel-axis about the group's centre
    /// of mass), so a massless link fixed to a massive one (a ROS `sensor_mount`) is valid. The
    /// ground group's centre is the origin: its points are absolute (`Mechanism::point`).
    pub fn rigid_groups(&self) -> (Vec<Group>, Vec<(String, usize)>) {
        let n = self.links.len();
        let index = |name: &str| self.links.iter().position(|l| l.name == name).unwrap_or(0);
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for j in self.joints.iter().filter(|j| j.kind == JointKind::Fixed) {
            let (a, b) = (find(&mut parent, index(&j.parent)), find(&mut parent, index(&j.child)));
            // the ground's root stays the ground
            if a != b {
                if b == find(&mut parent, 0) { parent[a] = b } else { parent[b] = a }
            }
        }
        let ground_root = find(&mut parent, 0);
        let mut roots: Vec<usize> = vec![ground_root];
        for i in 0..n {
            let r = find(&mut parent, i);
            if !roots.contains(&r) {
                roots.push(r);
            }
        }
        let mut link_group = Vec::with_capacity(n);
        let mut groups = Vec::with_capacity(roots.len());
        for (g, &root) in roots.iter().enumerate() {
            let members: Vec<usize> = (0..n).filter(|&i| find(&mut parent, i) == root).collect();
            let mass: f64 = members.iter().map(|&i| self.links[i].mass_kg).sum();
            let com = if g > 0 && mass > 0.0 {
                members.iter().map(|&i| self.links[i].com_m * self.links[i].mass_kg).sum::<Vector3<f64>>() / mass
            } else {
                Vector3::zeros()
            };
            let mut inertia = Matrix3::zeros();
            for &i in &members {
                let l = &self.links[i];
                let r = l.com_m - com;
                inertia += l.inertia_kg_m2 + l.mass_kg * (Matrix3::identity() * r.dot(&r) - r * r.transpose());
            }
            link_group.extend(members.iter().map(|&i| (self.links[i].name.clone(), g)));
            groups.push(Group {
                links: members.iter().map(|&i| self.links[i].name.clone()).collect(),
                mass_kg: mass,
                com_m: com,
                inertia_kg_m2: inertia,
            });
        }
        (groups, link_group)
    }
}
