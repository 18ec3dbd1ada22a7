//! Dynamics against independent references.

use roadrec_multibody::dynamics::{Method, SolverConfig, simulate};
use roadrec_multibody::{Mechanism, models, parse};

fn bump(samples: usize, rate_hz: f64) -> Vec<f64> {
    // thesis-style 1-cos bump, 50 mm over 0.5 m at 10 m/s, starting at 1 m
    (0..samples)
        .map(|k| {
            let s = 10.0 * k as f64 / rate_hz - 1.0;
            if (0.0..=0.5).contains(&s) { 0.025 * (1.0 - (2.0 * std::f64::consts::PI * s / 0.5).cos()) } else { 0.0 }
        })
        .collect()
}

/// models/quarter_car.urdf through the multibody engine against crates/linear's exact
/// (matrix-exponential) quarter car on the same linearly held road: body and wheel
/// accelerations agree per channel to the integrator tolerance. At rtol 1e-8 the relative RMS
/// difference measured 3e-7 (BDF) and 6e-7 (ESDIRK34): the local tolerance accumulates over 2 s
/// of lightly damped response. Tolerance 2e-6, i.e. 200 rtol.
#[test]
fn quarter_car_urdf_matches_linear_quarter_car_response() {
    let rate = 512.0;
    let road = bump(1024, rate);
    let m = Mechanism::assemble(&parse(models::QUARTER_CAR, "q").unwrap()).unwrap();
    for method in [Method::Bdf, Method::Esdirk34] {
        let config = SolverConfig { method, rtol: 1e-8, atol: 1e-10, ..Default::default() };
        let rec = simulate(&m, &road, rate, &config).unwrap();
        let ss = roadrec_linear::models::QuarterCarParams::default().model().unwrap().state_space();
        let linear = roadrec_linear::recovery::simulate(&ss, &road, 1, rate, roadrec_signal::Hold::Linear).unwrap();
        for channel in 0..2 {
            let a: Vec<f64> = rec.accelerations_mps2.iter().skip(channel).step_by(2).copied().collect();
            let b: Vec<f64> = linear.outputs.iter().skip(channel).step_by(2).copied().collect();
            let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
            let diff: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
            let relative = rms(&diff) / rms(&b);
            eprintln!(
                "{method:?} channel {channel}: rms diff {:.3e} of rms {:.3e} ({relative:.2e}); {:?}",
                rms(&diff),
                rms(&b),
                rec.statistics
            );
            assert!(relative < 2e-6, "{method:?} channel {channel}: relative RMS difference {relative:e}");
        }
        assert!(rec.max_constraint_residual < 1e-9, "drift {}", rec.max_constraint_residual);
    }
}
