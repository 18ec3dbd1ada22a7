use super::*;
use crate::models::{FullCarParams, HalfCarPitchParams, QuarterCarParams};

#[test]
fn thesis_gains_have_the_fast_pole_near_minus_3_2e9() {
    let model = QuarterCarParams::default().model().unwrap();
    let system = RecoverySystem::new(&model.state_space(), &Gains::thesis_quarter_car()).unwrap();
    let poles = system.poles();
    let fastest = poles.iter().map(|p| p.re).fold(0.0, f64::min);
    // -G - H D = -2 - 1.075e6 * 150000 / 50 = -3.225e9 to first order; the coupling to the
    // slow states shifts it by parts in 1e6
    assert!((fastest / -3.225e9 - 1.0).abs() < 1e-3, "fastest pole {fastest}");
    system.check_stable().unwrap();
    assert_eq!(poles.len(), 5);
}

/// The slow drift pair: `K s^2 + s + G ~ 0` with `K = h_body + h_wheel` at low frequency
/// (accelerations ~ s^2 times the road), so `s ~ -1/(2K) +- i sqrt(G/K)`; the refined poles
/// match to 1e-3 relative (the approximation neglects O(s^3) terms, ~1e-4 relative here).
#[test]
fn slow_drift_pair_matches_its_asymptotic_form() {
    let model = QuarterCarParams::default().model().unwrap();
    let system = RecoverySystem::new(&model.state_space(), &Gains::thesis_quarter_car()).unwrap();
    let k = THESIS_H_PER_S[0] + THESIS_H_PER_S[1];
    let want = Complex::new(-1.0 / (2.0 * k), (THESIS_G_PER_S / k).sqrt());
    let slow = system.poles()[1];
    assert!((slow.im - want.im).abs() < 1e-3 * want.im, "{slow} vs {want}");
    assert!((slow.re / want.re - 1.0).abs() < 1e-2, "{slow} vs {want}");
    // the decoupled half car (dynamic index 1) has the same pair twice, and is stable
    let half = HalfCarPitchParams::default().model().unwrap();
    let system = RecoverySystem::new(&half.state_space(), &Gains::per_corner(&half, 2.0, THESIS_H_PER_S)).unwrap();
    system.check_stable().unwrap();
}

/// The drift pair stays accurate at large gains, where the Schur values are round-off:
/// against 50-digit reference eigenvalues of `A'` (mpmath), `[1e8, 1e7]` has
/// `-4.545454541e-9 +- 1.348399724e-4 i` (stable; it was once refused for a pole at `0+0i`)
/// and the thesis gains `-4.963764467e-8 +- 4.455901448e-4 i`. Tolerances: 1e-8 relative on
/// the real part, 1e-6 on the imaginary part (what the reciprocal eigenvalues reach).
#[test]
fn drift_pair_is_accurate_at_large_gains() {
    let ss = QuarterCarParams::default().model().unwrap().state_space();
    for (h, re, im) in [([1e8, 1e7], -4.545454541e-9, 1.348399724e-4), ([8.998e6, 1.075e6], -4.963764467e-8, 4.455901448e-4)] {
        let system = RecoverySystem::new(&ss, &Gains { g_per_s: 2.0, h_per_s: DMatrix::from_row_slice(1, 2, &h) }).unwrap();
        system.check_stable().unwrap();
        let slow = system.poles()[1];
        assert!((slow.re / re - 1.0).abs() < 1e-8, "{h:?}: {slow}");
        assert!((slow.im / im - 1.0).abs() < 1e-6, "{h:?}: {slow}");
    }
}

/// Law: the recovery system's DC gain from a road the test model generated is zero (the
/// accelerations of a constant road are zero) and its response at mid frequencies is
/// close to one.
#[test]
fn overall_response_is_near_one_in_band() {
    let model = QuarterCarParams::default().model().unwrap();
    let ss = model.state_space();
    let system = RecoverySystem::new(&ss, &Gains::thesis_quarter_car()).unwrap();
    for f in [0.5, 1.0, 5.0, 10.0, 30.0] {
        let t = system.overall_response(&ss, f)[(0, 0)];
        assert!((t - Complex::new(1.0, 0.0)).norm() < 1e-3, "f {f}: {t}");
    }
    assert!(system.overall_response(&ss, 1e-6)[(0, 0)].norm() < 1e-3);
}

#[test]
fn unstable_gains_are_refused_with_poles() {
    let model = QuarterCarParams::default().model().unwrap();
    let gains = Gains { g_per_s: 2.0, h_per_s: DMatrix::from_row_slice(1, 2, &[-8.998e6, -1.075e6]) };
    let err = LinearRecovery::new(&model.state_space(), &gains, 512.0, Hold::Linear).unwrap_err();
    assert!(matches!(err, LinearError::Unstable { .. }), "{err}");
    assert!(err.to_string().contains("poles"));
}

/// Law: a zero road is recovered as zero, and recovery is linear in the road.
#[test]
fn recovery_is_linear_and_zero_for_zero() {
    let model = QuarterCarParams::default().model().unwrap();
    let ss = model.state_space();
    let rec = LinearRecovery::new(&ss, &Gains::thesis_quarter_car(), 512.0, Hold::Linear).unwrap();
    let road: Vec<f64> = (0..2048).map(|k| 0.01 * (k as f64 * 0.05).sin() * (k as f64 * 0.003).sin()).collect();
    let sim = simulate(&ss, &road, 1, 512.0, Hold::Linear).unwrap();
    let mut out = Vec::new();
    rec.recover_into(&vec![0.0; 4096], 2, &mut out).unwrap();
    assert!(out.iter().all(|&v| v == 0.0));
    rec.recover_into(&sim.outputs, 2, &mut out).unwrap();
    let scaled: Vec<f64> = sim.outputs.iter().map(|v| 3.0 * v).collect();
    let mut out3 = Vec::new();
    rec.recover_into(&scaled, 2, &mut out3).unwrap();
    for (a, b) in out.iter().zip(&out3) {
        assert!((3.0 * a - b).abs() <= 1e-12 * (1.0 + b.abs()));
    }
}

#[test]
fn per_corner_gains_have_the_full_car_shape() {
    let full = FullCarParams::default().model().unwrap();
    assert_eq!(Gains::per_corner(&full, 2.0, THESIS_H_PER_S).h_per_s.shape(), (4, 8));
}
