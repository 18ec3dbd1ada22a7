//! Reading model files: URDF through urdf-rs, line numbers and roadrec extension elements
//! through roxmltree, then one pass of checks. See `models/README.md` for the format.

mod checks;
use crate::description::{Bushing, Damper, Description, Joint, JointKind, Link, Sensor, Spring, Tire};
use crate::frames::{Convention, FrameProblem, Frames, TreeJoint};
use checks::{check_numbers, check_references};
use nalgebra::{Matrix3, Rotation3, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// The XML namespace of roadrec's extension elements.
pub const NAMESPACE: &str = "https://github.com/roadrec/roadrec/model";

/// Why a model file was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ParseError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Io {
        /// File.
        path: String,
        /// Reason.
        message: String,
    },
    /// Malformed XML.
    #[error("{path}, line {line}: malformed XML: {message}")]
    Xml {
        /// File.
        path: String,
        /// Line.
        line: usize,
        /// Parser message.
        message: String,
    },
    /// An element that is wrong, with what to do about it.
    #[error("{path}, line {line}, {element}: {message}")]
    Element {
        /// File.
        path: String,
        /// Line.
        line: usize,
        /// Element, e.g. `joint 'lca_pivot'`.
        element: String,
        /// What is wrong and the fix.
        message: String,
    },
    /// urdf-rs refused the standard part.
    #[error("{path}: not valid URDF: {message}")]
    Urdf {
        /// File.
        path: String,
        /// urdf-rs's message.
        message: String,
    },
}

/// Reads and checks a model file.
///
/// # Errors
/// See [`parse`].
pub fn read(path: &Path) -> Result<Description, ParseError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ParseError::Io { path: name.clone(), message: e.to_string() })?;
    parse(&text, &name)
}

pub(crate) struct Context<'a> {
    path: &'a str,
    doc: &'a roxmltree::Document<'a>,
}

impl<'a> Context<'a> {
    pub(crate) fn line(&self, node: roxmltree::Node) -> usize {
        self.doc.text_pos_at(node.range().start).row as usize
    }

    pub(crate) fn error(&self, node: roxmltree::Node, message: impl Into<String>) -> ParseError {
        let element = match node.attribute("name") {
            Some(n) => format!("{} '{n}'", node.tag_name().name()),
            None => node.tag_name().name().to_string(),
        };
        ParseError::Element { path: self.path.to_string(), line: self.line(node), element, message: message.into() }
    }

    fn attribute(&self, node: roxmltree::Node<'a, 'a>, name: &str) -> Result<&'a str, ParseError> {
        node.attribute(name).ok_or_else(|| self.error(node, format!("missing attribute {name}")))
    }

    fn number(&self, node: roxmltree::Node<'a, 'a>, name: &str) -> Result<f64, ParseError> {
        let text = self.attribute(node, name)?;
        let v: f64 = text.trim().parse().map_err(|_| self.error(node, format!("{name}=\"{text}\" is not a number")))?;
        if v.is_finite() { Ok(v) } else { Err(self.error(node, format!("{name}={text} is not finite"))) }
    }

    fn number_or(&self, node: roxmltree::Node<'a, 'a>, name: &str, default: f64) -> Result<f64, ParseError> {
        if node.attribute(name).is_some() { self.number(node, name) } else { Ok(default) }
    }

    fn numbers(&self, node: roxmltree::Node<'a, 'a>, name: &str, count: usize) -> Result<Vec<f64>, ParseError> {
        let text = self.attribute(node, name)?;
        let values: Result<Vec<f64>, _> = text.split_whitespace().map(str::parse::<f64>).collect();
        match values {
            Ok(v) if v.len() == count && v.iter().all(|x| x.is_finite()) => Ok(v),
            _ => Err(self.error(node, format!("{name}=\"{text}\": expected {count} finite numbers separated by spaces"))),
        }
    }

    fn vec3(&self, node: roxmltree::Node<'a, 'a>, name: &str) -> Result<Vector3<f64>, ParseError> {
        let v = self.numbers(node, name, 3)?;
        Ok(Vector3::new(v[0], v[1], v[2]))
    }

    fn unit(&self, node: roxmltree::Node<'a, 'a>, name: &str) -> Result<Vector3<f64>, ParseError> {
        let v = self.vec3(node, name)?;
        let norm = v.norm();
        if norm < 1e-12 {
            return Err(self.error(node, format!("{name} is the zero vector: give a direction")));
        }
        Ok(v / norm)
    }

    fn non_negative(&self, node: roxmltree::Node<'a, 'a>, name: &str, value: f64) -> Result<f64, ParseError> {
        if value >= 0.0 {
            Ok(value)
        } else {
            Err(self.error(node, format!("{name} = {value} is negative: stiffness and damping must be >= 0")))
        }
    }
}

fn is_roadrec(node: &roxmltree::Node) -> bool {
    node.tag_name().namespace() == Some(NAMESPACE)
}

/// URDF joint types roadrec reads from standard `<joint>` elements.
const URDF_JOINT_TYPES: [&str; 6] = ["fixed", "revolute", "continuous", "prismatic", "spherical", "floating"];

/// Parses and checks a model file's text; `path` names it in messages.
///
/// # Errors
/// Malformed XML; an unknown element in the roadrec namespace or an unknown joint type; a joint
/// or force element naming a missing link; a link not connected to the ground; non-positive
/// mass or inertia; in the vehicle convention a joint origin with a rotation, in standard URDF a
/// link whose frame no chain of joints places; negative stiffness or damping; a damper table that is not strictly increasing in
/// velocity; a bushing frame that is not orthonormal. Each names the file, line and element.
pub fn parse(text: &str, path: &str) -> Result<Description, ParseError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| ParseError::Xml {
        path: path.to_string(),
        line: e.pos().row as usize,
        message: e.to_string(),
    })?;
    let cx = Context { path, doc: &doc };
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(cx.error(root, "the root element must be <robot>"));
    }
    check_numbers(&cx, root)?;
    // Pass 1 (roxmltree): lines of standard elements, joint types, extension elements.
    let mut link_lines: HashMap<String, usize> = HashMap::new();
    let mut urdf_joints: Vec<roxmltree::Node> = Vec::new();
    let mut extensions: Vec<roxmltree::Node> = Vec::new();
    for node in root.children().filter(|n| n.is_element()) {
        if is_roadrec(&node) {
            extensions.push(node);
            continue;
        }
        match node.tag_name().name() {
            "link" => {
                let name = cx.attribute(node, "name")?.to_string();
                if link_lines.insert(name.clone(), cx.line(node)).is_some() {
                    return Err(cx.error(node, "a link of this name already exists: link names must be unique"));
                }
            }
            "joint" => {
                let kind = cx.attribute(node, "type")?;
                if !URDF_JOINT_TYPES.contains(&kind) {
                    return Err(cx.error(node, format!("unknown URDF joint type '{kind}': use fixed, revolute, continuous, prismatic, spherical or floating, or a <roadrec:joint> for universal, cylindrical, constant-velocity and distance joints")));
                }
                urdf_joints.push(node);
            }
            // standard URDF elements roadrec does not use
            "material" | "transmission" | "gazebo" => {}
            other => {
                return Err(cx.error(
                    node,
                    format!("unknown element <{other}>: roadrec reads <link>, <joint> and <roadrec:...> extension elements"),
                ));
            }
        }
    }
    let convention = convention(&cx, &extensions)?;
    if convention == Convention::Vehicle {
        for &node in &urdf_joints {
            for origin in node.children().filter(|c| c.has_tag_name("origin")) {
                if let Some(rpy) = origin.attribute("rpy") {
                    let v = cx.numbers(origin, "rpy", 3)?;
                    if v.iter().any(|x| x.abs() > 0.0) {
                        return Err(cx.error(node, format!("origin rpy=\"{rpy}\": this file declares <roadrec:frames convention=\"vehicle\"/> (every link frame is the vehicle frame at design), so joint origins carry no rotation; give rpy=\"0 0 0\" and the axis in vehicle coordinates, or remove the declaration to read the file as standard URDF")));
                    }
                }
            }
        }
    }
    let ground_name = root
        .children()
        .find(|n| n.has_tag_name("link"))
        .and_then(|n| n.attribute("name"))
        .ok_or_else(|| cx.error(root, "no <link>: the first link is the ground"))?
        .to_string();
    // Pass 2 (urdf-rs): links and standard joints.
    // urdf-rs matches elements by local name and would read <roadrec:joint> as a URDF joint:
    // hand it the text with the extension elements blanked out (newlines kept)
    let mut urdf_text = text.as_bytes().to_vec();
    for node in &extensions {
        for byte in &mut urdf_text[node.range()] {
            if *byte != b'\n' {
                *byte = b' ';
            }
        }
    }
    let urdf_text = String::from_utf8(urdf_text).map_err(|e| ParseError::Urdf { path: path.to_string(), message: e.to_string() })?;
    let robot = urdf_rs::read_from_string(&urdf_text).map_err(|e| ParseError::Urdf { path: path.to_string(), message: e.to_string() })?;
    let frames = match convention {
        Convention::Vehicle => Frames::vehicle(),
        Convention::Urdf => {
            let names: Vec<(&str, usize)> =
                robot.links.iter().map(|l| (l.name.as_str(), link_lines.get(&l.name).copied().unwrap_or(0))).collect();
            let tree: Vec<TreeJoint> = robot
                .joints
                .iter()
                .map(|j| TreeJoint {
                    name: &j.name,
                    parent: &j.parent.link,
                    child: &j.child.link,
                    xyz: j.origin.xyz.0,
                    rpy: j.origin.rpy.0,
                    line: urdf_joints.iter().find(|n| n.attribute("name") == Some(j.name.as_str())).map_or(0, |n| cx.line(*n)),
                })
                .collect();
            Frames::urdf(&ground_name, &names, &tree).map_err(|FrameProblem { line, element, message }| ParseError::Element {
                path: path.to_string(),
                line,
                element,
                message,
            })?
        }
    };
    let mut links = Vec::new();
    for link in &robot.links {
        let line = link_lines.get(&link.name).copied().unwrap_or(0);
        let node = root.children().find(|n| n.has_tag_name("link") && n.attribute("name") == Some(link.name.as_str())).unwrap_or(root);
        links.push(read_link(&cx, node, link, &frames, link.name == ground_name, line)?);
    }
    // ground first
    if let Some(index) = links.iter().position(|l| l.name == ground_name) {
        let ground = links.remove(index);
        links.insert(0, ground);
    }
    let mut joints = Vec::new();
    for joint in &robot.joints {
        let node = urdf_joints.iter().copied().find(|n| n.attribute("name") == Some(joint.name.as_str())).unwrap_or(root);
        // the axis is in the joint frame, which is the child's frame
        let axis = frames.direction(&joint.child.link, Vector3::from(joint.axis.xyz.0));
        let unit = || -> Result<Vector3<f64>, ParseError> {
            let n = axis.norm();
            if n < 1e-12 { Err(cx.error(node, "<axis xyz> is the zero vector: give the joint axis")) } else { Ok(axis / n) }
        };
        let kind = match joint.joint_type {
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute { axis: unit()? },
            urdf_rs::JointType::Prismatic => JointKind::Prismatic { axis: unit()? },
            urdf_rs::JointType::Spherical => JointKind::Spherical,
            urdf_rs::JointType::Floating => JointKind::Floating,
            urdf_rs::JointType::Planar => return Err(cx.error(node, "planar joints are not supported")),
        };
        joints.push(Joint {
            name: joint.name.clone(),
            kind,
            parent: joint.parent.link.clone(),
            child: joint.child.link.clone(),
            // the child frame's origin
            origin_m: frames.point(&joint.parent.link, Vector3::from(joint.origin.xyz.0)),
            line: cx.line(node),
        });
    }
    let mut description = Description {
        name: robot.name.clone(),
        path: path.to_string(),
        links,
        joints,
        springs: Vec::new(),
        dampers: Vec::new(),
        bushings: Vec::new(),
        tire: None,
        sensors: Vec::new(),
        gravity_mps2: Vector3::new(0.0, 0.0, -9.81),
    };
    read_extensions(&cx, &extensions, &frames, &mut description)?;
    check_references(&description)?;
    Ok(description)
}

/// A URDF link in the vehicle frame (its inertial in its own frame, the link's in `frames`),
/// with its mass and inertia checked unless it is the ground (non-negative and physical here;
/// positive per rigid group in `checks::check_masses`).
fn read_link(
    cx: &Context,
    node: roxmltree::Node,
    link: &urdf_rs::Link,
    frames: &Frames,
    is_ground: bool,
    line: usize,
) -> Result<Link, ParseError> {
    let i = &link.inertial;
    let rpy = i.origin.rpy.0;
    let rotation = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    let local = Matrix3::new(
        i.inertia.ixx,
        i.inertia.ixy,
        i.inertia.ixz,
        i.inertia.ixy,
        i.inertia.iyy,
        i.inertia.iyz,
        i.inertia.ixz,
        i.inertia.iyz,
        i.inertia.izz,
    );
    // the inertial frame in the link frame, the link frame in the vehicle frame
    let to_vehicle = frames.rotation(&link.name) * rotation.matrix();
    let inertia = to_vehicle * local * to_vehicle.transpose();
    let com = frames.point(&link.name, Vector3::from(i.origin.xyz.0));
    if !is_ground {
        // a link may be massless (a frame such as a ROS `sensor_mount`): the mass that must be
        // positive is its rigid group's, checked in `checks::check_masses`
        if !(i.mass.value >= 0.0) {
            return Err(
                cx.error(node, format!("mass {} kg is negative: give <inertial><mass value=.../> a mass of zero or more", i.mass.value))
            );
        }
        let eigen = inertia.symmetric_eigenvalues();
        let (a, b, c) = (eigen[0], eigen[1], eigen[2]);
        let tol = 1e-12 * (a.abs() + b.abs() + c.abs());
        if a < -tol || b < -tol || c < -tol || a + b < c * (1.0 - 1e-9) || a + c < b * (1.0 - 1e-9) || b + c < a * (1.0 - 1e-9) {
            return Err(cx.error(node, format!("inertia with principal moments {a:.6}, {b:.6}, {c:.6} kg m^2 is not physical: none may be negative and each must be at most the sum of the other two")));
        }
    }
    Ok(Link { name: link.name.clone(), mass_kg: i.mass.value, com_m: com, inertia_kg_m2: inertia, line })
}

/// Pass 3: the roadrec extension elements, read in the link frames `frames` into `d`.
fn read_extensions<'a>(
    cx: &Context<'a>,
    extensions: &[roxmltree::Node<'a, 'a>],
    frames: &Frames,
    d: &mut Description,
) -> Result<(), ParseError> {
    for &node in extensions {
        let line = cx.line(node);
        match node.tag_name().name() {
            "joint" => {
                let (parent, child) = (cx.attribute(node, "parent")?, cx.attribute(node, "child")?);
                let in_parent = |name: &str| cx.unit(node, name).map(|v| frames.direction(parent, v));
                let in_child = |name: &str| cx.unit(node, name).map(|v| frames.direction(child, v));
                let kind = match cx.attribute(node, "type")? {
                    "universal" => JointKind::Universal { axis1: in_parent("axis1")?, axis2: in_child("axis2")? },
                    "constant-velocity" => JointKind::ConstantVelocity { axis1: in_parent("axis1")?, axis2: in_child("axis2")? },
                    "cylindrical" => JointKind::Cylindrical { axis: in_parent("axis")? },
                    "revolute" => JointKind::Revolute { axis: in_parent("axis")? },
                    "prismatic" => JointKind::Prismatic { axis: in_parent("axis")? },
                    "spherical" => JointKind::Spherical,
                    "fixed" => JointKind::Fixed,
                    "distance" => JointKind::Distance {
                        point1: frames.point(parent, cx.vec3(node, "point1")?),
                        point2: frames.point(child, cx.vec3(node, "point2")?),
                    },
                    other => return Err(cx.error(node, format!("unknown joint type '{other}': use universal, constant-velocity, cylindrical, revolute, prismatic, spherical, fixed or distance"))),
                };
                let origin_m = match &kind {
                    JointKind::Distance { point1, .. } => *point1,
                    _ => frames.point(parent, cx.vec3(node, "xyz")?),
                };
                d.joints.push(Joint {
                    name: cx.attribute(node, "name")?.to_string(),
                    kind,
                    parent: parent.to_string(),
                    child: child.to_string(),
                    origin_m,
                    line,
                });
            }
            "spring" => {
                let stiffness = cx.non_negative(node, "stiffness_n_per_m", cx.number(node, "stiffness_n_per_m")?)?;
                let free_length = cx.number(node, "free_length_m")?;
                if !(free_length > 0.0) {
                    return Err(cx.error(node, format!("free_length_m = {free_length} must be positive")));
                }
                let (body1, body2) = (cx.attribute(node, "body1")?, cx.attribute(node, "body2")?);
                d.springs.push(Spring {
                    name: cx.attribute(node, "name")?.to_string(),
                    body1: body1.to_string(),
                    point1_m: frames.point(body1, cx.vec3(node, "point1")?),
                    body2: body2.to_string(),
                    point2_m: frames.point(body2, cx.vec3(node, "point2")?),
                    stiffness_n_per_m: stiffness,
                    free_length_m: free_length,
                    line,
                });
            }
            "damper" => {
                let (mut velocity, mut force) = (Vec::new(), Vec::new());
                for point in node.children().filter(|c| c.is_element()) {
                    if !(is_roadrec(&point) && point.tag_name().name() == "point") {
                        return Err(cx.error(point, "a damper holds only <roadrec:point velocity_mps=... force_n=.../> rows"));
                    }
                    let v = cx.number(point, "velocity_mps")?;
                    if let Some(&last) = velocity.last() {
                        if v <= last {
                            return Err(cx.error(point, format!("velocity_mps {v:?} does not increase (previous {last:?}): the damper table must be strictly increasing in velocity")));
                        }
                    }
                    let f = cx.number(point, "force_n")?;
                    if let Some(&last) = force.last() {
                        if f < last {
                            return Err(cx.error(
                                point,
                                format!("force_n {f:?} falls from {last:?} as the velocity rises: a damper's force must not fall with the velocity (that segment would be negative damping, feeding energy into the corner)"),
                            ));
                        }
                    }
                    velocity.push(v);
                    force.push(f);
                }
                if velocity.len() < 2 {
                    return Err(cx.error(node, "a damper table needs at least two <roadrec:point> rows"));
                }
                let (body1, body2) = (cx.attribute(node, "body1")?, cx.attribute(node, "body2")?);
                d.dampers.push(Damper {
                    name: cx.attribute(node, "name")?.to_string(),
                    body1: body1.to_string(),
                    point1_m: frames.point(body1, cx.vec3(node, "point1")?),
                    body2: body2.to_string(),
                    point2_m: frames.point(body2, cx.vec3(node, "point2")?),
                    velocity_mps: velocity,
                    force_n: force,
                    line,
                });
            }
            "bushing" => {
                let f = cx.numbers(node, "frame", 9)?;
                let frame = Matrix3::from_row_slice(&f);
                if (frame * frame.transpose() - Matrix3::identity()).amax() > 1e-6 {
                    return Err(cx.error(node, "frame is not orthonormal (rows x, y, z of the bushing axes, to 1e-6)"));
                }
                let stiffness = cx.numbers(node, "stiffness", 6)?;
                let damping = cx.numbers(node, "damping", 6)?;
                for (i, v) in stiffness.iter().chain(&damping).enumerate() {
                    cx.non_negative(node, if i < 6 { "stiffness" } else { "damping" }, *v)?;
                }
                let body1 = cx.attribute(node, "body1")?;
                d.bushings.push(Bushing {
                    name: cx.attribute(node, "name")?.to_string(),
                    body1: body1.to_string(),
                    body2: cx.attribute(node, "body2")?.to_string(),
                    location_m: frames.point(body1, cx.vec3(node, "xyz")?),
                    // rows are axes given in body1's frame: a^T R^T in the vehicle frame
                    frame: frame * frames.rotation(body1).transpose(),
                    stiffness: [stiffness[0], stiffness[1], stiffness[2], stiffness[3], stiffness[4], stiffness[5]],
                    damping: [damping[0], damping[1], damping[2], damping[3], damping[4], damping[5]],
                    line,
                });
            }
            "tire" => {
                if d.tire.is_some() {
                    return Err(cx.error(node, "a second tire: a corner model has one"));
                }
                let stiffness = cx.number(node, "stiffness_n_per_m")?;
                let radius = cx.number(node, "unloaded_radius_m")?;
                if !(stiffness > 0.0 && radius > 0.0) {
                    return Err(cx.error(node, "stiffness_n_per_m and unloaded_radius_m must be positive"));
                }
                let lift_off = match node.attribute("lift_off") {
                    None | Some("false") => false,
                    Some("true") => true,
                    Some(other) => return Err(cx.error(node, format!("lift_off=\"{other}\": use true or false"))),
                };
                let body = cx.attribute(node, "body")?;
                d.tire = Some(Tire {
                    body: body.to_string(),
                    centre_m: frames.point(body, cx.vec3(node, "centre")?),
                    stiffness_n_per_m: stiffness,
                    damping_ns_per_m: cx.non_negative(node, "damping_ns_per_m", cx.number_or(node, "damping_ns_per_m", 0.0)?)?,
                    unloaded_radius_m: radius,
                    road_point_m: cx.vec3(node, "road_point")?,
                    lift_off,
                    line,
                });
            }
            "sensor" => {
                let link = cx.attribute(node, "link")?;
                d.sensors.push(Sensor {
                    name: cx.attribute(node, "name")?.to_string(),
                    link: link.to_string(),
                    point_m: frames.point(link, cx.vec3(node, "xyz")?),
                    line,
                })
            }
            "gravity" => d.gravity_mps2 = cx.vec3(node, "xyz")?,
            // read before the others (it decides how they are read)
            "frames" => {}
            other => {
                return Err(cx.error(
                    node,
                    format!("unknown roadrec element <roadrec:{other}>: see models/README.md for the elements roadrec knows"),
                ));
            }
        }
    }
    Ok(())
}

/// The file's frame convention: standard URDF unless one `<roadrec:frames convention="vehicle"/>`
/// says otherwise.
fn convention(cx: &Context, extensions: &[roxmltree::Node]) -> Result<Convention, ParseError> {
    let mut found: Option<Convention> = None;
    for &node in extensions.iter().filter(|n| n.tag_name().name() == "frames") {
        if found.is_some() {
            return Err(cx.error(node, "a second <roadrec:frames>: a file has one frame convention"));
        }
        let text = cx.attribute(node, "convention")?;
        found = Some(Convention::parse(text).ok_or_else(|| {
            cx.error(
                node,
                format!("convention=\"{text}\": use urdf (link frames as the URDF specification defines them) or vehicle (every coordinate a hardpoint in the vehicle frame)"),
            )
        })?);
    }
    Ok(found.unwrap_or(Convention::Urdf))
}
