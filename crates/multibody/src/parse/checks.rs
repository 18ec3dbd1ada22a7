//! The checks a model file passes once, at parse time: every number finite and physical in
//! size before anything is built from it, and every reference, name and connection sound in the
//! parsed description (see `models/README.md`).

use super::{Context, ParseError};
use crate::description::{Description, JointKind};
use nalgebra::Vector3;
use std::collections::HashSet;

/// Largest coordinate accepted in an origin or attachment, m: a vehicle corner is metres across.
const MAX_COORDINATE_M: f64 = 1e3;
/// Largest mass (kg) and moment of inertia (kg m^2) accepted.
const MAX_MASS: f64 = 1e6;
/// Shortest spring, damper or distance joint accepted, m.
const MIN_ELEMENT_LENGTH_M: f64 = 1e-6;
/// Largest magnitude of any number (stiffness up to rigid-contact 1e15 N/m and below).
const MAX_ANY: f64 = 1e15;

/// Every number in every attribute of the file, before anything is built from it: non-finite
/// values (`inf`, `nan`) anywhere, positions and lengths beyond `MAX_COORDINATE_M`, masses and
/// inertias beyond `MAX_MASS`. urdf-rs reads the
/// standard elements without these checks; a `mass="inf"` or a `1e308` in a joint origin made
/// the static solve run for minutes without an answer.
pub(crate) fn check_numbers(cx: &Context, root: roxmltree::Node) -> Result<(), ParseError> {
    for node in root.descendants().filter(|n| n.is_element()) {
        for attribute in node.attributes() {
            let (name, text) = (attribute.name(), attribute.value());
            let tokens: Vec<&str> = text.split_whitespace().collect();
            let numbers: Vec<f64> = tokens.iter().filter_map(|t| t.parse::<f64>().ok()).collect();
            if tokens.is_empty() || numbers.len() != tokens.len() {
                // not numeric (a name, a type, a file)
                continue;
            }
            if let Some(bad) = numbers.iter().find(|v| !v.is_finite()) {
                return Err(cx.error(node, format!("{name}=\"{text}\": {bad} is not a finite number")));
            }
            let largest = numbers.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if largest > MAX_ANY {
                return Err(
                    cx.error(node, format!("{name}=\"{text}\": {largest:e} is beyond {MAX_ANY:e}: not a physical value in SI units"))
                );
            }
            // positions: origins and the extension elements' points and lengths
            let coordinate = matches!(name, "xyz" | "point1" | "point2" | "centre" | "road_point" | "free_length_m" | "unloaded_radius_m");
            let inertia = node.has_tag_name("mass") || node.has_tag_name("inertia");
            if coordinate && largest > MAX_COORDINATE_M {
                return Err(
                    cx.error(node, format!("{name}=\"{text}\": {largest:e} m is beyond {MAX_COORDINATE_M} m; give positions in metres"))
                );
            }
            if inertia && largest > MAX_MASS {
                return Err(cx.error(node, format!("{name}=\"{text}\": {largest:e} is beyond {MAX_MASS:e} (kg, kg m^2); give SI units")));
            }
        }
    }
    Ok(())
}

/// Every named link exists, names are unique, and every link reaches the ground through joints.
pub(crate) fn check_references(d: &Description) -> Result<(), ParseError> {
    let names: HashSet<&str> = d.links.iter().map(|l| l.name.as_str()).collect();
    let fail = |line: usize, element: String, message: String| ParseError::Element { path: d.path.clone(), line, element, message };
    let known = || d.links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>().join(", ");
    let mut joint_names = HashSet::new();
    for j in &d.joints {
        if !joint_names.insert(j.name.as_str()) {
            return Err(fail(
                j.line,
                format!("joint '{}'", j.name),
                "a joint of this name already exists: joint names must be unique".into(),
            ));
        }
        for link in [&j.parent, &j.child] {
            if !names.contains(link.as_str()) {
                return Err(fail(
                    j.line,
                    format!("joint '{}'", j.name),
                    format!("names link '{link}', which does not exist (links: {})", known()),
                ));
            }
        }
        if j.parent == j.child {
            return Err(fail(j.line, format!("joint '{}'", j.name), "joins a link to itself".into()));
        }
    }
    let mut pairs: Vec<(usize, String, [&str; 2])> = Vec::new();
    pairs.extend(d.springs.iter().map(|s| (s.line, format!("spring '{}'", s.name), [s.body1.as_str(), s.body2.as_str()])));
    pairs.extend(d.dampers.iter().map(|s| (s.line, format!("damper '{}'", s.name), [s.body1.as_str(), s.body2.as_str()])));
    pairs.extend(d.bushings.iter().map(|s| (s.line, format!("bushing '{}'", s.name), [s.body1.as_str(), s.body2.as_str()])));
    pairs.extend(d.tire.iter().map(|t| (t.line, "tire".to_string(), [t.body.as_str(), t.body.as_str()])));
    pairs.extend(d.sensors.iter().map(|s| (s.line, format!("sensor '{}'", s.name), [s.link.as_str(), s.link.as_str()])));
    // names unique among the force elements and among the sensors (results and forces are
    // reported by name)
    let mut seen: HashSet<String> = HashSet::new();
    for (line, element, _) in &pairs {
        if element != "tire" && !seen.insert(element.clone()) {
            return Err(fail(*line, element.clone(), "an element of this kind and name already exists: names must be unique".into()));
        }
    }
    // elements along a line between two points need the points apart: their direction is the
    // unit vector between them (NaN for a zero length)
    let mut lines: Vec<(usize, String, Vector3<f64>, Vector3<f64>)> = Vec::new();
    lines.extend(d.springs.iter().map(|s| (s.line, format!("spring '{}'", s.name), s.point1_m, s.point2_m)));
    lines.extend(d.dampers.iter().map(|s| (s.line, format!("damper '{}'", s.name), s.point1_m, s.point2_m)));
    for j in &d.joints {
        if let JointKind::Distance { point1, point2 } = j.kind {
            lines.push((j.line, format!("joint '{}'", j.name), point1, point2));
        }
    }
    for (line, element, a, b) in lines {
        if (a - b).norm() < MIN_ELEMENT_LENGTH_M {
            return Err(fail(
                line,
                element,
                format!(
                    "point1 and point2 are {:.3e} m apart: an element between two points needs them apart (at least {MIN_ELEMENT_LENGTH_M} m) to have a direction",
                    (a - b).norm()
                ),
            ));
        }
    }
    for (line, element, bodies) in pairs {
        for b in bodies {
            if !names.contains(b) {
                return Err(fail(line, element.clone(), format!("names link '{b}', which does not exist (links: {})", known())));
            }
        }
    }
    // connectivity from the ground through joints (force elements do not hold a link: a link on
    // bushings only needs a floating joint)
    let mut reached: HashSet<&str> = HashSet::from([d.links[0].name.as_str()]);
    loop {
        let before = reached.len();
        for j in &d.joints {
            if reached.contains(j.parent.as_str()) || reached.contains(j.child.as_str()) {
                reached.insert(j.parent.as_str());
                reached.insert(j.child.as_str());
            }
        }
        if reached.len() == before {
            break;
        }
    }
    if let Some(link) = d.links.iter().find(|l| !reached.contains(l.name.as_str())) {
        return Err(fail(
            link.line,
            format!("link '{}'", link.name),
            format!(
                "is not connected to the ground '{}' by any chain of joints: add a joint (a floating joint for a link held by bushings only)",
                d.links[0].name
            ),
        ));
    }
    check_masses(d)
}

/// Every moving rigid group (links joined by fixed joints, [`Description::rigid_groups`]) has a
/// positive mass and a positive-definite inertia: its mass matrix block is inverted. A massless
/// link fixed to a massive one, or to the ground, is valid.
fn check_masses(d: &Description) -> Result<(), ParseError> {
    let (groups, _) = d.rigid_groups();
    for group in &groups[1..] {
        let moments = group.inertia_kg_m2.symmetric_eigenvalues();
        let smallest = moments.min();
        if group.mass_kg > 0.0 && smallest > 1e-12 * moments.max() && smallest > 0.0 {
            continue;
        }
        // name the group's first massless link (or its first link) and its line
        let link = group
            .links
            .iter()
            .filter_map(|name| d.link(name))
            .find(|l| l.mass_kg == 0.0)
            .or_else(|| d.link(&group.links[0]))
            .expect("group links exist");
        let with = if group.links.len() > 1 { format!(" (with the links fixed to it: {})", group.links.join(", ")) } else { String::new() };
        let message = if group.mass_kg > 0.0 {
            format!(
                "moves as a rigid body{with} whose inertia has principal moments {:.3e}, {:.3e}, {:.3e} kg m^2: a moving body needs all three positive; give its <inertial><inertia .../> positive moments",
                moments[0], moments[1], moments[2]
            )
        } else {
            format!(
                "moves as a rigid body{with} of mass {} kg: a moving link, or the links joined to it by fixed joints, needs a positive mass in <inertial><mass value=.../> (a massless frame must be fixed to a link with mass)",
                group.mass_kg
            )
        };
        return Err(ParseError::Element { path: d.path.clone(), line: link.line, element: format!("link '{}'", link.name), message });
    }
    Ok(())
}
