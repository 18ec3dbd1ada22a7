//! The Kalman smoother on exact and noisy quarter-car responses to ISO 8608 roads.

use roadrec_linear::kalman::{KalmanConfig, smooth};
use roadrec_linear::models::QuarterCarParams;
use roadrec_linear::recovery::{Gains, LinearRecovery, simulate};
use roadrec_road::iso8608::{IsoRoad, RoadClass};
use roadrec_signal::Hold;
use roadrec_signal::butterworth::{Pass, digital};
use roadrec_signal::zero_phase::filtfilt_default;

const SPEED_MPS: f64 = 10.0;
const RATE_HZ: f64 = 512.0;

fn noise(samples: usize, sigma: f64, seed: u64) -> Vec<f64> {
    use rand_chacha::ChaCha8Rng;
    use rand_core::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..samples).map(|_| sigma * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut rng)).collect()
}

fn figures(truth: &[f64], got: &[f64]) -> (f64, f64, f64, f64) {
    let sos = digital(9, 0.1, RATE_HZ, Pass::High).unwrap();
    let (tf, gf) = (filtfilt_default(&sos, truth).unwrap(), filtfilt_default(&sos, got).unwrap());
    let stats = |a: &[f64], b: &[f64]| {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        (d.iter().fold(0.0f64, |m, v| m.max(v.abs())), (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt())
    };
    let (max, rms) = stats(truth, got);
    let (fmax, frms) = stats(&tf, &gf);
    (max, rms, fmax, frms)
}

fn iso_de() -> (Vec<f64>, roadrec_linear::recovery::Simulation) {
    let profile = IsoRoad::for_class(RoadClass::parse("D-E").unwrap(), 4).generate(250.0, SPEED_MPS / RATE_HZ).unwrap();
    let road = profile.on_time_grid(SPEED_MPS, RATE_HZ).unwrap();
    let ss = QuarterCarParams::default().model().unwrap().state_space();
    let sim = simulate(&ss, &road.elevation_m, 1, RATE_HZ, Hold::Linear).unwrap();
    (road.elevation_m, sim)
}

/// Exact accelerations of ISO D-E (25 s): body+wheel and body-only smoothing with the road
/// prior at the true class. Bounds are about twice what was measured (body+wheel 0.40 mm raw,
/// 0.0013 mm filtered; body only 0.44 / 0.115 mm): body-only cannot see the wheel hop, and the
/// unfiltered error is the slow drift of the level that accelerations do not carry.
#[test]
fn exact_accelerations_come_back() {
    let (truth, sim) = iso_de();
    let ss = QuarterCarParams::default().model().unwrap().state_space();
    let speed = vec![SPEED_MPS; truth.len()];
    let config = KalmanConfig { road_gd_n0_m3: Some(2.048e-3), bias_prior_mps2: 0.0, ..Default::default() };
    let both = smooth(&ss, &sim.outputs, 2, RATE_HZ, &speed, &config).unwrap();
    let (max, _, fmax, _) = figures(&truth, &both.roads_m);
    assert!(max < 1e-3 && fmax < 3e-6, "body+wheel: max {max} filtered {fmax}");
    let body: Vec<f64> = sim.outputs.iter().step_by(2).copied().collect();
    let ssb =
        roadrec_linear::StateSpace { a: ss.a.clone(), b: ss.b.clone(), c: ss.c.rows(0, 1).into_owned(), d: ss.d.rows(0, 1).into_owned() };
    let alone = smooth(&ssb, &body, 1, RATE_HZ, &speed, &config).unwrap();
    let (max, _, fmax, _) = figures(&truth, &alone.roads_m);
    assert!(max < 1e-3 && fmax < 0.25e-3, "body only: max {max} filtered {fmax}");
}

/// White noise of 0.01 m/s^2 on both sensors: the innovation likelihood estimates it within
/// 5 % (measured 9.97e-3), and the filtered error stays at the controller's level (measured
/// 0.91 / 0.33 mm max / RMS against the controller's 0.58 / 0.27 mm).
#[test]
fn noise_is_estimated_from_the_innovations() {
    let (truth, sim) = iso_de();
    let ss = QuarterCarParams::default().model().unwrap().state_space();
    let e = noise(sim.outputs.len(), 0.01, 7);
    let noisy: Vec<f64> = sim.outputs.iter().zip(&e).map(|(a, b)| a + b).collect();
    let config = KalmanConfig { road_gd_n0_m3: Some(2.048e-3), bias_prior_mps2: 0.0, ..Default::default() };
    let s = smooth(&ss, &noisy, 2, RATE_HZ, &vec![SPEED_MPS; truth.len()], &config).unwrap();
    assert!((s.sensor_noise_mps2 / 0.01 - 1.0).abs() < 0.05, "noise {}", s.sensor_noise_mps2);
    let (_, _, fmax, frms) = figures(&truth, &s.roads_m);
    let rec = LinearRecovery::new(&ss, &Gains::thesis_quarter_car(), RATE_HZ, Hold::Linear).unwrap();
    let mut out = Vec::new();
    rec.recover_into(&noisy, 2, &mut out).unwrap();
    let (_, _, cmax, crms) = figures(&truth, &out);
    assert!(fmax < 2.0 * cmax && frms < 1.5 * crms, "kalman {fmax} / {frms}, controller {cmax} / {crms}");
}
