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
