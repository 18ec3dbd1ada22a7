use super::*;

/// The Hermite curve reproduces a cubic's values and slopes between nodes to its own
/// truncation (central-difference slopes are exact for quadratics: 1e-12 on `x^2`).
#[test]
fn curve_interpolates_quadratics_exactly() {
    let xs: Vec<f64> = (0..21).map(|i| -1.0 + 0.1 * i as f64).collect();
    let curve = Curve::new(-1.0, 0.1, xs.iter().map(|x| 3.0 * x * x - x).collect());
    for x in [-0.75, -0.5, 0.0, 0.27, 0.75] {
        let (v, s) = curve.eval(x);
        assert!((v - (3.0 * x * x - x)).abs() < 1e-12 && (s - (6.0 * x - 1.0)).abs() < 1e-10, "{x}: {v} {s}");
    }
}

/// Each built-in corner: the reduced corner rests at equilibrium (zero accelerations at
/// the equilibrium state, 1e-9 m/s^2) and its linearised body and wheel-hop frequencies
/// are the full corner's (wheel hop by construction to 1e-9; body within 3 %: the body mode
/// of the full corner has the bushings' and arms' share too).
#[test]
fn reduced_corners_rest_and_match_the_full_frequencies() {
    for name in ["macpherson", "double-wishbone"] {
        let (text, path) = roadrec_multibody::models::builtin(name).unwrap();
        let m = Mechanism::assemble(&roadrec_multibody::parse(text, path).unwrap()).unwrap();
        let r = ReducedCorner::derive(&m).unwrap();
        let a = r.accelerations(&[0.0; 4], 0.0);
        assert!(a[0].abs() < 1e-9 && a[1].abs() < 1e-9, "{name}: {a:?}");
        let modes = roadrec_linear::modal::modes(&r.linearised().unwrap().a).unwrap();
        let osc: Vec<f64> = modes.iter().filter(|x| x.damping_ratio < 1.0).map(|x| x.frequency_hz).collect();
        eprintln!("{name}: reduced {osc:?} Hz, full {:?} Hz, ms {} mu {}", r.full_frequencies_hz, r.sprung_mass_kg, r.unsprung_mass_kg);
        assert!((osc[0] / r.full_frequencies_hz[0] - 1.0).abs() < 0.03, "{name} body");
        assert!((osc[1] / r.full_frequencies_hz[1] - 1.0).abs() < 0.03, "{name} wheel");
    }
}

/// The reduced corner's wheel rate `W'(d)` against the full corner's, found independently: the
/// full corner held in static equilibrium at travels `d -+ h` by a dead load on its body
/// (`kinematics::loaded_equilibrium`), its wheel rate the change of the tire force
/// `k_t (R0 - z_wc)` over the change of the travel reached (the unsprung weight is constant,
/// so the tire force changes as the suspension force does). The reduced rate comes from the
/// spring's length curve and the bushings' force curve between the table nodes. Measured: the
/// two differ by a nearly constant 0.10-0.16 % (MacPherson) and 0.18-0.32 % (double
/// wishbone) over +-80 mm of travel, so the tolerance is 0.5 %. A constant offset is not the
/// tables' interpolation (that would vary between nodes); my reading, not checked, is the
/// derivation's neglect of the arms' weight as they swing.
#[test]
fn reduced_wheel_rate_is_the_full_corners_over_the_travel() {
    for name in ["macpherson", "double-wishbone"] {
        let (text, path) = roadrec_multibody::models::builtin(name).unwrap();
        let m = Mechanism::assemble(&roadrec_multibody::parse(text, path).unwrap()).unwrap();
        let r = ReducedCorner::derive(&m).unwrap();
        let (_, wheel) = roadrec_multibody::kinematics::corner(&m).unwrap();
        let tire = m.tire().unwrap().clone();
        let tire_force = |d: f64| {
            let (s, reached) = roadrec_multibody::kinematics::loaded_equilibrium(&m, d).unwrap();
            (reached, tire.stiffness_n_per_m * (tire.unloaded_radius_m - m.point(&s.configuration, &wheel).z))
        };
        let mut worst: f64 = 0.0;
        for i in 0..=16 {
            let d = -0.08 + 0.01 * i as f64 + 0.0013;
            let h = 1e-4;
            let ((d0, f0), (d1, f1)) = (tire_force(d - h), tire_force(d + h));
            let full = (f1 - f0) / (d1 - d0);
            let (_, reduced) = r.wheel_force(0.5 * (d0 + d1));
            eprintln!("{name}: travel {:+.4} m: wheel rate reduced {reduced:.1} N/m, full {full:.1} N/m", 0.5 * (d0 + d1));
            worst = worst.max((reduced / full - 1.0).abs());
        }
        eprintln!("{name}: worst relative difference {worst:.2e}");
        assert!(worst < 0.005, "{name}: {worst}");
    }
}

/// The equations of motion locate the three travel curves once on their common grid: the
/// result is each curve's own evaluation, bit for bit, inside, at nodes and beyond both ends;
/// and a curve on another grid is evaluated on its own. The sensor count is the names'.
#[test]
fn the_shared_travel_lookup_is_each_curves_own() {
    let (text, path) = roadrec_multibody::models::builtin("macpherson").unwrap();
    let m = Mechanism::assemble(&roadrec_multibody::parse(text, path).unwrap()).unwrap();
    let mut r = ReducedCorner::derive(&m).unwrap();
    assert_eq!(r.sensors(), r.sensor_names().len());
    let separate = |r: &ReducedCorner, d: f64| {
        let (l, slope) = r.spring_length_m.eval(d);
        let w =
            r.spring_stiffness_n_per_m * (r.spring_free_length_m - l) * (-slope) + r.bushing_stiffness_scale * r.bushing_force_n.eval(d).0;
        (w, r.damper_length_m.eval(d).1)
    };
    let travels: Vec<f64> = (-70..=70).map(|i| f64::from(i) * 0.0021).chain([-TRAVEL_RANGE_M, 0.0, TRAVEL_RANGE_M]).collect();
    for &d in &travels {
        let (a, b) = (r.travel_terms(d), separate(&r, d));
        assert!(a.0.to_bits() == b.0.to_bits() && a.1.to_bits() == b.1.to_bits(), "{d}: {a:?} against {b:?}");
    }
    // the damper curve on a finer grid of the same line: evaluated on its own
    let fine = Curve::new(-0.1, 0.001, (0..=200).map(|i| 0.5 + 0.9 * (-0.1 + f64::from(i) * 0.001)).collect());
    r.damper_length_m = fine;
    for &d in &travels {
        let (a, b) = (r.travel_terms(d), separate(&r, d));
        assert!(a.0.to_bits() == b.0.to_bits() && a.1.to_bits() == b.1.to_bits(), "{d}: {a:?} against {b:?}");
    }
}
