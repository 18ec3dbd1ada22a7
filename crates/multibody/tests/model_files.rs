//! The model files in `models/` against the vehicle data they encode, and the parser's errors.

use nalgebra::Vector3;
use roadrec_multibody::{JointKind, ParseError, models, parse};
use serde_json::Value;

fn vehicle(name: &str) -> Value {
    let path = format!("{}/../../tests/data/vehicles/{name}.json", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).expect("vehicle file")).expect("json")
}

fn v3(value: &Value) -> Vector3<f64> {
    let a: Vec<f64> = value.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect();
    Vector3::new(a[0], a[1], a[2])
}

/// Values are copied from the JSON with full precision: the tolerance is 1e-12 (exact up to
/// decimal round trip), axes are compared after normalisation (1e-8: the files print 9 digits).
fn check_encodes(text: &str, name: &str) {
    let d = parse(text, name).unwrap();
    let json = vehicle(name);
    let close = |a: Vector3<f64>, b: Vector3<f64>, tol: f64, what: &str| assert!((a - b).amax() <= tol, "{name} {what}: {a:?} vs {b:?}");
    // bodies
    for body in json["bodies"].as_array().unwrap() {
        let link = d.link(body["name"].as_str().unwrap()).unwrap_or_else(|| panic!("{name}: link {} missing", body["name"]));
        assert_eq!(link.mass_kg, body["mass"].as_f64().unwrap());
        close(link.com_m, v3(&body["com"]), 1e-12, "com");
        let principal = v3(&body["inertia_principal_at_com"]);
        close(link.inertia_kg_m2.diagonal(), principal, 1e-12, "inertia");
    }
    assert_eq!(d.links.len(), json["bodies"].as_array().unwrap().len() + 1, "{name}: links = bodies + ground");
    // joints: every JSON joint with its type, bodies, location and axes
    for joint in json["joints"].as_array().unwrap() {
        let j = d
            .joints
            .iter()
            .find(|j| j.name == joint["name"].as_str().unwrap())
            .unwrap_or_else(|| panic!("{name}: joint {} missing", joint["name"]));
        assert_eq!(j.parent, joint["body1"].as_str().unwrap(), "{name} {}", j.name);
        assert_eq!(j.child, joint["body2"].as_str().unwrap(), "{name} {}", j.name);
        let want = match joint["type"].as_str().unwrap() {
            "translational" => "prismatic",
            other => other,
        };
        assert_eq!(j.kind.name(), want, "{name} {}", j.name);
        if let Some(location) = joint.get("location") {
            close(j.origin_m, v3(location), 1e-12, &j.name);
        }
        match &j.kind {
            JointKind::Revolute { axis } | JointKind::Prismatic { axis } | JointKind::Cylindrical { axis } => {
                close(*axis, v3(&joint["axis"]).normalize(), 1e-8, &j.name)
            }
            JointKind::Universal { axis1, axis2 } => {
                close(*axis1, v3(&joint["axis1"]).normalize(), 1e-8, &j.name);
                close(*axis2, v3(&joint["axis2"]).normalize(), 1e-8, &j.name);
            }
            JointKind::Distance { point1, point2 } => {
                close(*point1, v3(&joint["point1"]), 1e-12, &j.name);
                close(*point2, v3(&joint["point2"]), 1e-12, &j.name);
            }
            _ => {}
        }
    }
    // spring, damper, bushings, tire, gravity
    let spring = &d.springs[0];
    assert_eq!(spring.stiffness_n_per_m, json["spring"]["stiffness"].as_f64().unwrap());
    assert_eq!(spring.free_length_m, json["spring"]["free_length"].as_f64().unwrap());
    close(spring.point1_m, v3(&json["spring"]["point1"]), 1e-12, "spring point1");
    close(spring.point2_m, v3(&json["spring"]["point2"]), 1e-12, "spring point2");
    let damper = &d.dampers[0];
    let table = json["damper"]["table_velocity_force"].as_array().unwrap();
    assert_eq!(damper.velocity_mps.len(), table.len());
    for (k, row) in table.iter().enumerate() {
        assert_eq!(damper.velocity_mps[k], row[0].as_f64().unwrap());
        assert_eq!(damper.force_n[k], row[1].as_f64().unwrap());
    }
    let bushings = json["bushings"].as_array().unwrap();
    assert_eq!(d.bushings.len(), bushings.len());
    for (b, want) in d.bushings.iter().zip(bushings) {
        assert_eq!(b.name, want["name"].as_str().unwrap());
        close(b.location_m, v3(&want["location"]), 1e-12, &b.name);
        for k in 0..6 {
            assert_eq!(b.stiffness[k], want["stiffness_diag"][k].as_f64().unwrap());
            assert_eq!(b.damping[k], want["damping_diag"][k].as_f64().unwrap());
        }
    }
    let tire = d.tire.as_ref().unwrap();
    assert_eq!(tire.stiffness_n_per_m, json["tire"]["vertical_stiffness"].as_f64().unwrap());
    assert_eq!(tire.unloaded_radius_m, json["tire"]["unloaded_radius"].as_f64().unwrap());
    close(tire.centre_m, v3(&json["tire"]["wheel_centre"]), 1e-12, "tire centre");
    close(tire.road_point_m, v3(&json["road_input"]["point"]), 1e-12, "road point");
    assert!(!tire.lift_off);
    close(d.gravity_mps2, v3(&json["gravity"]), 1e-12, "gravity");
}

#[test]
fn double_wishbone_file_encodes_the_vehicle_data() {
    check_encodes(models::DOUBLE_WISHBONE, "double_wishbone");
    // 4 moving groups (wheel fixed to upright) x 6 - (5 + 5 + 5 + 3 + 3 + 1) = 2: heave and wheel travel
    assert_eq!(parse(models::DOUBLE_WISHBONE, "dw").unwrap().degrees_of_freedom_estimate(), 2);
}

#[test]
fn macpherson_file_encodes_the_vehicle_data() {
    check_encodes(models::MACPHERSON, "macpherson");
    // 24 - (5 + 4 + 4 + 3 + 1) = 7: heave and the lower arm's six bushing-held DOF
    assert_eq!(parse(models::MACPHERSON, "mp").unwrap().degrees_of_freedom_estimate(), 7);
}

#[test]
fn quarter_car_file_has_table_4_1() {
    let d = parse(models::QUARTER_CAR, "quarter_car.urdf").unwrap();
    assert_eq!(d.link("body").unwrap().mass_kg, 500.0);
    assert_eq!(d.link("wheel").unwrap().mass_kg, 50.0);
    assert_eq!(d.springs[0].stiffness_n_per_m, 18000.0);
    assert_eq!(d.tire.as_ref().unwrap().stiffness_n_per_m, 150000.0);
    // the two-point damper table is the 1500 N s/m line
    assert_eq!(d.dampers[0].force_n[1] / d.dampers[0].velocity_mps[1], 1500.0);
    assert_eq!(d.degrees_of_freedom_estimate(), 2);
}

const HEAD: &str = r#"<robot name="t" xmlns:roadrec="https://github.com/roadrec/roadrec/model">
  <link name="ground"/><roadrec:frames convention="vehicle"/>
  <link name="a"><inertial><origin xyz="0 0 0"/><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
"#;

fn error_of(body: &str) -> ParseError {
    let text = format!("{HEAD}{body}\n</robot>\n");
    parse(&text, "t.urdf").expect_err("must be rejected")
}

fn assert_error(body: &str, line: usize, needle: &str) {
    let e = error_of(body);
    let message = e.to_string();
    assert!(message.contains(needle), "message lacks '{needle}': {message}");
    match e {
        ParseError::Element { line: l, .. } | ParseError::Xml { line: l, .. } => assert_eq!(l, line, "{message}"),
        other => panic!("expected an error with a line: {other}"),
    }
}

const JOINT: &str = r#"  <joint name="j" type="prismatic"><parent link="ground"/><child link="a"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="0" velocity="0"/></joint>"#;

/// Numbers that would make the solvers run without end are refused at parse, with the line:
/// `mass="inf"`, a `nan` or `1e308` coordinate, a `1e308` stiffness, an attachment kilometres
/// away (each once made `roadrec equilibrium` run for minutes).
#[test]
fn non_finite_and_absurd_numbers_are_refused_at_parse() {
    let link = |mass: &str, xyz: &str| {
        format!(
            "  <link name=\"m\"><inertial><origin xyz=\"{xyz}\"/><mass value=\"{mass}\"/><inertia ixx=\"1\" ixy=\"0\" ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"1\"/></inertial></link>\n{JOINT}"
        )
    };
    assert_error(&link("inf", "0 0 0"), 4, "not a finite number");
    assert_error(&link("1", "nan 0 0"), 4, "not a finite number");
    assert_error(&link("1", "1e308 0 0"), 4, "not a physical value");
    assert_error(&link("1", "2000 0 0"), 4, "beyond 1000 m");
    assert_error(&link("1e9", "0 0 0"), 4, "give SI units");
    assert_error(
        &format!(
            "{JOINT}\n  <roadrec:spring name=\"s\" body1=\"ground\" point1=\"0 0 1\" body2=\"a\" point2=\"0 0 0\" stiffness_n_per_m=\"1e308\" free_length_m=\"1\"/>"
        ),
        5,
        "not a physical value",
    );
    assert_error(
        &format!(
            "{JOINT}\n  <roadrec:spring name=\"s\" body1=\"ground\" point1=\"0 0 1e5\" body2=\"a\" point2=\"0 0 0\" stiffness_n_per_m=\"5\" free_length_m=\"1\"/>"
        ),
        5,
        "beyond 1000 m",
    );
}

/// Elements that would give NaN or ambiguous results are refused at parse: a spring whose two
/// points coincide (no direction), two sensors of one name.
#[test]
fn zero_length_elements_and_duplicate_names_are_refused_at_parse() {
    assert_error(
        &format!(
            "{JOINT}\n  <roadrec:spring name=\"s\" body1=\"ground\" point1=\"0 0 1\" body2=\"a\" point2=\"0 0 1\" stiffness_n_per_m=\"5\" free_length_m=\"1\"/>"
        ),
        5,
        "apart",
    );
    assert_error(
        &format!(
            "{JOINT}\n  <roadrec:sensor name=\"body\" link=\"a\" xyz=\"0 0 0\"/>\n  <roadrec:sensor name=\"body\" link=\"a\" xyz=\"0 0 1\"/>"
        ),
        6,
        "must be unique",
    );
}

#[test]
fn errors_name_file_line_and_element() {
    assert!(parse(&format!("{HEAD}{JOINT}\n</robot>"), "ok.urdf").is_ok());
    // the XML parser notices the unclosed <link> where </robot> appears, on the next line
    assert_error("  <link name=\"b\">", 5, "malformed XML");
    assert_error(&format!("{JOINT}\n  <roadrec:wishbone name=\"w\"/>"), 5, "unknown roadrec element");
    assert_error("  <joint name=\"j\" type=\"ball\"><parent link=\"ground\"/><child link=\"a\"/></joint>", 4, "unknown URDF joint type");
    assert_error(
        &format!("{JOINT}\n  <roadrec:joint name=\"k\" type=\"hinge\" parent=\"a\" child=\"ground\" xyz=\"0 0 0\"/>"),
        5,
        "unknown joint type",
    );
    assert_error(
        "  <joint name=\"j\" type=\"fixed\"><parent link=\"ground\"/><child link=\"nowhere\"/></joint>",
        4,
        "'nowhere', which does not exist",
    );
    assert_error("", 3, "not connected to the ground");
    // mass: a moving rigid group needs it, a link alone does not (a massless frame fixed to a
    // link with mass, as ROS files have, is valid; so is one fixed to the ground)
    let massless = "  <link name=\"m\"/>\n";
    let fixed = |parent: &str| {
        format!("  <joint name=\"f\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"m\"/><origin xyz=\"0 0 0.1\"/></joint>")
    };
    assert!(parse(&format!("{HEAD}{massless}{JOINT}\n{}\n</robot>", fixed("a")), "ok.urdf").is_ok());
    assert!(parse(&format!("{HEAD}{massless}{JOINT}\n{}\n</robot>", fixed("ground")), "ok.urdf").is_ok());
    let revolute = "  <joint name=\"r\" type=\"revolute\"><parent link=\"a\"/><child link=\"m\"/><axis xyz=\"1 0 0\"/></joint>";
    assert_error(&format!("{massless}{JOINT}\n{revolute}"), 4, "needs a positive mass");
    assert_error(
        &format!(
            "{massless}  <link name=\"n\"/>\n{JOINT}\n{revolute}\n  <joint name=\"g\" type=\"fixed\"><parent link=\"m\"/><child link=\"n\"/></joint>"
        ),
        4,
        "with the links fixed to it: m, n",
    );
    assert_error(
        &format!(
            "  <link name=\"m\"><inertial><mass value=\"-1\"/><inertia ixx=\"1\" ixy=\"0\" ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"1\"/></inertial></link>\n{JOINT}"
        ),
        4,
        "negative",
    );
    // mass without inertia: a point mass cannot turn about its joint
    assert_error(
        &format!(
            "  <link name=\"m\"><inertial><mass value=\"1\"/><inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"/></inertial></link>\n{JOINT}\n{revolute}"
        ),
        4,
        "needs all three positive",
    );
    assert_error(
        &format!(
            "  <link name=\"m\"><inertial><mass value=\"1\"/><inertia ixx=\"1\" ixy=\"0\" ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"5\"/></inertial></link>\n{JOINT}"
        ),
        4,
        "not physical",
    );
    assert_error(
        &format!(
            "{JOINT}\n  <roadrec:spring name=\"s\" body1=\"ground\" point1=\"0 0 1\" body2=\"a\" point2=\"0 0 0\" stiffness_n_per_m=\"-5\" free_length_m=\"1\"/>"
        ),
        5,
        "negative",
    );
    assert_error(
        &format!(
            "{JOINT}\n  <roadrec:damper name=\"d\" body1=\"ground\" point1=\"0 0 1\" body2=\"a\" point2=\"0 0 0\">\n    <roadrec:point velocity_mps=\"0\" force_n=\"0\"/>\n    <roadrec:point velocity_mps=\"0\" force_n=\"1\"/>\n  </roadrec:damper>"
        ),
        7,
        "strictly increasing",
    );
    assert_error(
        &format!(
            "{JOINT}\n  <roadrec:damper name=\"d\" body1=\"ground\" point1=\"0 0 1\" body2=\"a\" point2=\"0 0 0\">\n    <roadrec:point velocity_mps=\"0\" force_n=\"0\"/>\n    <roadrec:point velocity_mps=\"1\" force_n=\"-1\"/>\n  </roadrec:damper>"
        ),
        7,
        "negative damping",
    );
    assert_error(
        "  <joint name=\"j\" type=\"fixed\"><parent link=\"ground\"/><child link=\"a\"/><origin xyz=\"0 0 0\" rpy=\"0 0.1 0\"/></joint>",
        4,
        "rpy",
    );
    assert_error(
        &format!(
            "{JOINT}\n  <roadrec:spring name=\"s\" body1=\"ghost\" point1=\"0 0 1\" body2=\"a\" point2=\"0 0 0\" stiffness_n_per_m=\"5\" free_length_m=\"1\"/>"
        ),
        5,
        "'ghost'",
    );
    assert_error(&format!("{JOINT}\n  <roadrec:sensor name=\"s\" link=\"a\" xyz=\"0 0\"/>"), 5, "3 finite numbers");
}

mod mechanics {
    use roadrec_multibody::statics::{Problem, equilibrium, linearise};
    use roadrec_multibody::{Mechanism, models, parse};

    fn mechanism(text: &str) -> Mechanism {
        Mechanism::assemble(&parse(text, "model").unwrap()).unwrap()
    }

    /// The URDF quarter car against crates/linear's quarter car: its design position is the
    /// static equilibrium (free lengths chosen so), and its modes match the linear model's to
    /// 1e-9 relative (the central-difference tangent is exact for this linear model up to
    /// rounding of ~1e-11).
    #[test]
    fn quarter_car_urdf_reproduces_the_linear_quarter_car() {
        let m = mechanism(models::QUARTER_CAR);
        let s = equilibrium(&m, 0.0).unwrap();
        let design = m.design();
        for (a, b) in s.configuration.position_m.iter().zip(&design.position_m) {
            assert!((a - b).norm() < 1e-6, "equilibrium {a:?} vs design {b:?}");
        }
        let lin = linearise(&m, &Problem::default(), &s).unwrap();
        let mb = roadrec_linear::modal::modes(&lin.state_matrix).unwrap();
        let linear = roadrec_linear::models::QuarterCarParams::default().model().unwrap();
        let want = roadrec_linear::modal::modes(&linear.state_space().a).unwrap();
        assert_eq!(mb.len(), want.len(), "{mb:?}");
        for (a, b) in mb.iter().zip(&want) {
            assert!((a.frequency_hz / b.frequency_hz - 1.0).abs() < 1e-9, "{a:?} vs {b:?}");
            assert!((a.damping_ratio / b.damping_ratio - 1.0).abs() < 1e-9, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn vehicle_corners_assemble_and_find_equilibrium() {
        for (text, dof) in [(models::DOUBLE_WISHBONE, 2), (models::MACPHERSON, 7)] {
            let m = mechanism(text);
            let s = equilibrium(&m, 0.0).unwrap();
            let lin = linearise(&m, &Problem::default(), &s).unwrap();
            assert_eq!(lin.basis.ncols(), dof, "{}", m.name);
        }
    }
}

mod sweeps {
    use roadrec_multibody::kinematics::{static_report, sweep};
    use roadrec_multibody::{Mechanism, models, parse};

    /// The quarter car's "suspension" is a vertical slider: camber, toe and track stay 0, the
    /// spring shortens one for one (motion ratio 1), and the static report is Table 4.1's
    /// (tire force (500 + 50) 9.81 N). Tolerances: 1e-9 (exact geometry, Newton to 1e-12).
    #[test]
    fn quarter_car_sweep_and_statics_are_trivially_right() {
        let m = Mechanism::assemble(&parse(models::QUARTER_CAR, "q").unwrap()).unwrap();
        let s = sweep(&m, &[-0.05, 0.0, 0.05], 0.3).unwrap();
        assert!((s.motion_ratio_spring - 1.0).abs() < 1e-9, "{s:?}");
        for p in &s.points {
            assert!(p.camber_deg.abs() < 1e-9 && p.toe_deg.abs() < 1e-9 && p.track_change_m.abs() < 1e-9, "{p:?}");
            assert!((p.spring_length_m - (0.3 - p.wheel_travel_m)).abs() < 1e-9, "{p:?}");
        }
        let (r, _) = static_report(&m).unwrap();
        assert!((r.tire_force_n - 550.0 * 9.81).abs() < 1e-6, "{r:?}");
    }

    /// Law: a "change" channel is zero at zero travel by definition. The MacPherson corner's
    /// design hardpoints do not close its loops exactly on its bushings, and measured from the
    /// design it reported 0.31 mm of track change at zero travel; it is now measured from the
    /// corner solved at zero travel. Tolerance 1e-12 m (the same configuration both times).
    #[test]
    fn track_change_is_zero_at_zero_travel() {
        for text in [models::MACPHERSON, models::DOUBLE_WISHBONE] {
            let m = Mechanism::assemble(&parse(text, "corner").unwrap()).unwrap();
            let s = sweep(&m, &[-0.04, 0.0, 0.04], 0.3).unwrap();
            assert!(s.points[1].track_change_m.abs() < 1e-12, "{}: {:?}", m.name, s.points[1]);
            assert!(s.points[0].track_change_m.abs() > 1e-4, "{}: the sweep still moves the contact point", m.name);
        }
    }

    /// Both corners sweep +-80 mm and the spring compresses in bump (motion ratio in (0, 1]).
    /// At zero travel the double wishbone (no compliance) is exactly at design, zero camber
    /// and toe (1e-6 deg). The MacPherson arm sits on bushings and its spring is preloaded
    /// (free length 0.728 m at 0.340 m): with gravity and tire off the preload deflects the
    /// bushings, so zero travel is near, not at, design (within 0.2 deg).
    #[test]
    fn corners_sweep_80_mm() {
        for text in [models::DOUBLE_WISHBONE, models::MACPHERSON] {
            let m = Mechanism::assemble(&parse(text, "c").unwrap()).unwrap();
            let travels: Vec<f64> = (-16..=16).map(|k| k as f64 * 0.005).collect();
            let s = sweep(&m, &travels, 0.3).unwrap();
            let design = &s.points[16];
            let tolerance = if m.name == "double_wishbone" { 1e-6 } else { 0.2 };
            assert!(design.camber_deg.abs() < tolerance && design.toe_deg.abs() < tolerance, "{}: {design:?}", m.name);
            assert!(s.motion_ratio_spring > 0.0 && s.motion_ratio_spring <= 1.0, "{}: {}", m.name, s.motion_ratio_spring);
        }
    }
}

/// A joint that does not close at design position is refused, naming the joint, its line and
/// the residual. With every point given at design in the vehicle frame, a point joint always
/// closes; what can fail is an inconsistent definition, here a universal joint whose cross axes
/// are not perpendicular (residual: the cosine between them).
#[test]
fn a_loop_that_does_not_close_is_reported() {
    use roadrec_multibody::{AssemblyError, Mechanism};
    let text = r#"<robot name="u" xmlns:roadrec="https://github.com/roadrec/roadrec/model">
  <link name="ground"/><roadrec:frames convention="vehicle"/>
  <link name="a"><inertial><origin xyz="0 0 0"/><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <roadrec:joint name="cross" type="universal" parent="ground" child="a" xyz="0 0 0" axis1="1 0 0" axis2="1 0.2 0"/>
</robot>"#;
    let d = parse(text, "u.urdf").unwrap();
    match Mechanism::assemble(&d) {
        Err(AssemblyError::LoopDoesNotClose { joint, line, residual, .. }) => {
            assert_eq!(joint, "cross");
            assert_eq!(line, 4);
            assert!(residual > 0.9, "{residual}");
        }
        other => panic!("expected LoopDoesNotClose, got {other:?}"),
    }
}

/// Two shafts on bearings to ground, 30 degrees apart, coupled at the point where their axes
/// meet by the `joint` element (the coupling's point rows are then redundant: this checks
/// positions, not dynamics).
fn shafts(joint: &str) -> roadrec_multibody::Mechanism {
    let text = include_str!("shafts.urdf.in").replace("{joint}", joint);
    roadrec_multibody::Mechanism::assemble(&parse(&text, "shafts.urdf").unwrap()).unwrap()
}

/// The shafts with the input turned by `input_rad` and the output by `output_rad`, each about
/// its own bearing axis: the largest constraint violation.
fn violation(m: &roadrec_multibody::Mechanism, input_rad: f64, output_rad: f64) -> f64 {
    use nalgebra::{Unit, UnitQuaternion};
    let mut c = m.design();
    let axis_out = Vector3::new(0.0, 0.5, 0.8660254037844386);
    for (link, axis, pivot, angle) in [
        ("input", Vector3::z(), Vector3::zeros(), input_rad),
        ("output", axis_out, Vector3::new(0.0, 0.25, 0.9330127018922193), output_rad),
    ] {
        let g = m.group_of(link).unwrap() - 1;
        let r = UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), angle);
        c.position_m[g] = pivot + r * (c.position_m[g] - pivot);
        c.rotation[g] = r * c.rotation[g];
    }
    m.constraint_values(&c).iter().fold(0.0, |a, v| a.max(v.abs()))
}

/// A `constant-velocity` joint in a model file turns the output shaft by exactly the input's
/// angle at every angle (to rounding, 1e-12); a `universal` (Cardan) joint between the same
/// shafts does not: its output follows `tan(out) = cos(30 deg) tan(in)` (input measured from
/// the yoke perpendicular to the shafts' plane; from `U . W = 0` of the two yoke axes), off the
/// equal angle by up to 4.1 degrees.
#[test]
fn constant_velocity_joint_keeps_equal_angles_and_a_cardan_joint_does_not() {
    let cv = shafts(
        r#"<roadrec:joint name="cv" type="constant-velocity" parent="input" child="output" xyz="0 0 0.5" axis1="0 0 1" axis2="0 0.5 0.8660254037844386"/>"#,
    );
    let cardan = shafts(
        r#"<roadrec:joint name="cardan" type="universal" parent="input" child="output" xyz="0 0 0.5" axis1="1 0 0" axis2="0 0.8660254037844386 -0.5"/>"#,
    );
    let beta = 30f64.to_radians();
    for input in [0.3, 0.7, 1.0, 2.0, 2.6, 4.0, 5.5] {
        assert!(violation(&cv, input, input) < 1e-12, "cv at {input} rad: {}", violation(&cv, input, input));
        let cardan_out = (input.sin() * beta.cos()).atan2(input.cos());
        assert!(violation(&cardan, input, cardan_out) < 1e-12, "cardan at {input} rad: {}", violation(&cardan, input, cardan_out));
        assert!(violation(&cardan, input, input) > 1e-3, "cardan at {input} rad holds equal angles");
    }
}
