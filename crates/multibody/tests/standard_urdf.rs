//! Standard URDF frames (`models/README.md`, "Frames"): a file without
//! `<roadrec:frames convention="vehicle"/>` is read as the URDF specification defines it.
//! Checked against hand-computed frames, against the same mechanism written in the vehicle
//! convention, and against two closed forms: an inclined spring-mass slider's static deflection
//! and a compound pendulum's frequency.

use nalgebra::{Matrix3, Vector3};
use roadrec_multibody::statics::{Problem, equilibrium, linearise};
use roadrec_multibody::{JointKind, Mechanism, parse};
use std::f64::consts::{FRAC_PI_2, PI};

const NS: &str = r#"xmlns:roadrec="https://github.com/roadrec/roadrec/model""#;

fn close(a: Vector3<f64>, b: [f64; 3], what: &str) {
    assert!((a - Vector3::from(b)).amax() < 1e-12, "{what}: {a:?} vs {b:?}");
}

/// A chain `ground -> arm -> hub` with rotated joint origins, an inertial origin with its own
/// rotation, and roadrec elements in link frames. By hand: `arm`'s frame is at (0, 0, 1)
/// turned 90 degrees about z (`Rz(90)`: its x, y, z are the vehicle's y, -x, z); `hub`'s is 0.5
/// along `arm`'s x, at (0, 0.5, 1), turned a further 90 degrees about its own x (`Rz(90)
/// Rx(90)`: its x, y, z are the vehicle's y, z, x).
fn chain(joint_rpy: &str) -> String {
    format!(
        r#"<robot name="chain" {NS}>
  <link name="ground"/>
  <link name="arm"><inertial><origin xyz="0.2 0 0" rpy="0 0 0"/><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.3"/></inertial></link>
  <link name="hub"><inertial><origin xyz="0 0 0.1" rpy="{FRAC_PI_2} 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="ground"/><child link="arm"/><origin xyz="0 0 1" rpy="0 0 {FRAC_PI_2}"/><axis xyz="1 0 0"/></joint>
  <joint name="wrist" type="revolute"><parent link="arm"/><child link="hub"/><origin xyz="0.5 0 0" rpy="{joint_rpy}"/><axis xyz="0 1 0"/></joint>
  <roadrec:spring name="s" body1="ground" point1="0 0 0" body2="hub" point2="0 0 0.2" stiffness_n_per_m="100" free_length_m="1"/>
  <roadrec:bushing name="b" body1="hub" body2="arm" xyz="0.1 0 0" frame="1 0 0 0 1 0 0 0 1" stiffness="1 1 1 1 1 1" damping="0 0 0 0 0 0"/>
  <roadrec:sensor name="body" link="hub" xyz="0 0.3 0"/>
  <roadrec:joint name="tie" type="distance" parent="arm" child="hub" point1="0 0.1 0" point2="0.1 0 0"/>
</robot>"#
    )
}

#[test]
fn frames_compose_and_every_element_is_read_in_its_link_frame() {
    let d = parse(&chain(&format!("{FRAC_PI_2} 0 0")), "chain.urdf").unwrap();
    let joint = |name: &str| d.joints.iter().find(|j| j.name == name).unwrap();
    // shoulder: at arm's origin, axis arm-x = vehicle y
    close(joint("shoulder").origin_m, [0.0, 0.0, 1.0], "shoulder origin");
    let JointKind::Revolute { axis } = joint("shoulder").kind else { panic!() };
    close(axis, [0.0, 1.0, 0.0], "shoulder axis");
    // wrist: at hub's origin, axis hub-y = vehicle z
    close(joint("wrist").origin_m, [0.0, 0.5, 1.0], "wrist origin");
    let JointKind::Revolute { axis } = joint("wrist").kind else { panic!() };
    close(axis, [0.0, 0.0, 1.0], "wrist axis");
    // arm's centre of mass 0.2 along arm-x; its inertia diag(0.1, 0.2, 0.3) about arm's x, y, z
    // = vehicle y, -x, z
    let arm = d.link("arm").unwrap();
    close(arm.com_m, [0.0, 0.2, 1.0], "arm com");
    assert!((arm.inertia_kg_m2 - Matrix3::from_diagonal(&Vector3::new(0.2, 0.1, 0.3))).amax() < 1e-15);
    // hub's centre of mass 0.1 along hub-z = vehicle x; its inertial frame is turned 90 degrees
    // about hub-x, so its principal axes x, y, z are hub's x, z, -y = vehicle y, x, -z
    let hub = d.link("hub").unwrap();
    close(hub.com_m, [0.1, 0.5, 1.0], "hub com");
    assert!((hub.inertia_kg_m2 - Matrix3::from_diagonal(&Vector3::new(0.02, 0.01, 0.025))).amax() < 1e-15, "{}", hub.inertia_kg_m2);
    // spring: point1 in the ground, point2 0.2 along hub-z = vehicle x
    close(d.springs[0].point1_m, [0.0, 0.0, 0.0], "spring point1");
    close(d.springs[0].point2_m, [0.2, 0.5, 1.0], "spring point2");
    // bushing at 0.1 along hub-x = vehicle y; its axes (hub's) are vehicle y, z, x
    close(d.bushings[0].location_m, [0.0, 0.6, 1.0], "bushing");
    assert!((d.bushings[0].frame - Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0)).amax() < 1e-15);
    // sensor 0.3 along hub-y = vehicle z
    close(d.sensors[0].point_m, [0.0, 0.5, 1.3], "sensor");
    // distance joint: point1 in arm (arm-y = -vehicle x), point2 in hub (hub-x = vehicle y)
    let JointKind::Distance { point1, point2 } = joint("tie").kind else { panic!() };
    close(point1, [-0.1, 0.0, 1.0], "tie point1");
    close(point2, [0.0, 0.6, 1.0], "tie point2");
}

#[test]
fn the_same_mechanism_in_the_vehicle_convention_gives_the_same_description() {
    let urdf = parse(&chain(&format!("{FRAC_PI_2} 0 0")), "chain.urdf").unwrap();
    // the hand-computed hardpoints above, in the vehicle convention (joint origins unrotated);
    // the hub's inertial frame in the vehicle frame is Rz(90) Rx(90) Rx(90) = Rz(90) Rx(180)
    let vehicle = format!(
        r#"<robot name="chain" {NS}>
  <roadrec:frames convention="vehicle"/>
  <link name="ground"/>
  <link name="arm"><inertial><origin xyz="0 0.2 1" rpy="0 0 {FRAC_PI_2}"/><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.3"/></inertial></link>
  <link name="hub"><inertial><origin xyz="0.1 0.5 1" rpy="{PI} 0 {FRAC_PI_2}"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="ground"/><child link="arm"/><origin xyz="0 0 1"/><axis xyz="0 1 0"/></joint>
  <joint name="wrist" type="revolute"><parent link="arm"/><child link="hub"/><origin xyz="0 0.5 1"/><axis xyz="0 0 1"/></joint>
  <roadrec:spring name="s" body1="ground" point1="0 0 0" body2="hub" point2="0.2 0.5 1" stiffness_n_per_m="100" free_length_m="1"/>
  <roadrec:bushing name="b" body1="hub" body2="arm" xyz="0 0.6 1" frame="0 1 0 0 0 1 1 0 0" stiffness="1 1 1 1 1 1" damping="0 0 0 0 0 0"/>
  <roadrec:sensor name="body" link="hub" xyz="0 0.5 1.3"/>
  <roadrec:joint name="tie" type="distance" parent="arm" child="hub" point1="-0.1 0 1" point2="0 0.6 1"/>
</robot>"#
    );
    let vehicle = parse(&vehicle, "chain.urdf").unwrap();
    assert_eq!((urdf.links.len(), urdf.joints.len()), (vehicle.links.len(), vehicle.joints.len()));
    for (a, b) in urdf.links.iter().zip(&vehicle.links) {
        assert!((a.com_m - b.com_m).amax() < 1e-12 && (a.inertia_kg_m2 - b.inertia_kg_m2).amax() < 1e-12, "{a:?} vs {b:?}");
    }
    let axis = |k: &JointKind| match k {
        JointKind::Revolute { axis } => *axis,
        _ => Vector3::zeros(),
    };
    for (a, b) in urdf.joints.iter().zip(&vehicle.joints) {
        assert!((a.origin_m - b.origin_m).amax() < 1e-12 && (axis(&a.kind) - axis(&b.kind)).amax() < 1e-12, "{a:?} vs {b:?}");
    }
    assert!((urdf.springs[0].point2_m - vehicle.springs[0].point2_m).amax() < 1e-12);
    assert!((urdf.bushings[0].frame - vehicle.bushings[0].frame).amax() < 1e-12);
    // and the vehicle convention refuses the rotated joint origin that URDF accepts
    let rotated = chain("0.1 0 0")
        .replace(&format!("<robot name=\"chain\" {NS}>"), &format!("<robot name=\"chain\" {NS}><roadrec:frames convention=\"vehicle\"/>"));
    let message = parse(&rotated, "chain.urdf").unwrap_err().to_string();
    assert!(message.contains("joint 'shoulder'") && message.contains("remove the declaration"), "{message}");
}

/// A slider on an incline: the base is pitched by `theta` (its z axis is `(sin theta, 0, cos
/// theta)`), the mass slides along the base's z on a spring of rate k and free length L0 from
/// the base origin. Closed form: the spring carries `m g cos theta`, so the static length is
/// `L0 - m g cos theta / k`, and the frequency is `sqrt(k / m)` whatever the incline.
#[test]
fn an_inclined_slider_settles_and_oscillates_as_the_closed_form_says() {
    let (theta, k, m, l0, g) = (0.5f64, 1000.0f64, 3.0, 0.25, 9.81);
    let text = format!(
        r#"<robot name="incline" {NS}>
  <link name="ground"/>
  <link name="base"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="mass"><inertial><mass value="{m}"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="mount" type="fixed"><parent link="ground"/><child link="base"/><origin xyz="1 0 0.5" rpy="0 {theta} 0"/></joint>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="mass"/><origin xyz="0 0 0.2"/><axis xyz="0 0 1"/></joint>
  <roadrec:spring name="s" body1="base" point1="0 0 0" body2="mass" point2="0 0 0" stiffness_n_per_m="{k}" free_length_m="{l0}"/>
</robot>"#
    );
    let mechanism = Mechanism::assemble(&parse(&text, "incline.urdf").unwrap()).unwrap();
    let solution = equilibrium(&mechanism, 0.0).unwrap();
    let length = l0 - m * g * theta.cos() / k;
    let want = Vector3::new(1.0, 0.0, 0.5) + length * Vector3::new(theta.sin(), 0.0, theta.cos());
    let found = solution.configuration.position_m[mechanism.group_of("mass").unwrap() - 1];
    // Newton's force tolerance and double round-off: 1e-9 m
    assert!((found - want).amax() < 1e-9, "{found:?} vs {want:?}");
    let lin = linearise(&mechanism, &Problem::default(), &solution).unwrap();
    let omega = (lin.stiffness[(0, 0)] / lin.mass[(0, 0)]).sqrt();
    // finite-difference stiffness (step 1e-6, central): 1e-8 relative
    assert!((omega / (k / m).sqrt() - 1.0).abs() < 1e-8, "{omega} rad/s");
}

/// A compound pendulum hung from a pivot whose joint frame is turned 90 degrees about z (so its
/// axis `1 0 0` is the vehicle's y), with its inertia given in a frame turned 90 degrees about
/// x. By hand the link's principal moments (0.1, 0.2, 0.3) lie along the vehicle's y, z, x, so
/// the moment about the pivot axis at the centre of mass is 0.1 kg m^2 and
/// `omega^2 = m g d / (I_c + m d^2)`. Misreading either rotation would give 0.2 or 0.3.
#[test]
fn a_compound_pendulum_in_rotated_frames_has_the_closed_form_frequency() {
    let (m, d, g, ic) = (2.0f64, 0.5, 9.81, 0.1);
    let text = format!(
        r#"<robot name="pendulum" {NS}>
  <link name="ground"/>
  <link name="rod"><inertial><origin xyz="0 0 -{d}" rpy="{FRAC_PI_2} 0 0"/><mass value="{m}"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.3"/></inertial></link>
  <joint name="pivot" type="revolute"><parent link="ground"/><child link="rod"/><origin xyz="0 0 2" rpy="0 0 {FRAC_PI_2}"/><axis xyz="1 0 0"/></joint>
</robot>"#
    );
    let mechanism = Mechanism::assemble(&parse(&text, "pendulum.urdf").unwrap()).unwrap();
    let solution = equilibrium(&mechanism, 0.0).unwrap();
    let lin = linearise(&mechanism, &Problem::default(), &solution).unwrap();
    assert_eq!(lin.mass.nrows(), 1);
    let omega = (lin.stiffness[(0, 0)] / lin.mass[(0, 0)]).sqrt();
    let want = (m * g * d / (ic + m * d * d)).sqrt();
    assert!((omega / want - 1.0).abs() < 1e-8, "{omega} vs {want} rad/s");
}

#[test]
fn a_link_no_joint_places_is_refused_in_standard_urdf() {
    let text = format!(
        r#"<robot name="u" {NS}>
  <link name="ground"/>
  <link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <roadrec:joint name="cross" type="spherical" parent="ground" child="a" xyz="0 0 0"/>
</robot>"#
    );
    let message = parse(&text, "u.urdf").unwrap_err().to_string();
    assert!(message.contains("line 3, link 'a'") && message.contains("convention=\"vehicle\""), "{message}");
    let bad = text.replace("<link name=\"ground\"/>", "<link name=\"ground\"/><roadrec:frames convention=\"hardpoints\"/>");
    assert!(parse(&bad, "u.urdf").unwrap_err().to_string().contains("use urdf"));
}
