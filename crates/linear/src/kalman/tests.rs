use super::*;
use crate::models::QuarterCarParams;
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rand_distr::Distribution::sample(&rand_distr::StandardNormal, rng)
}

/// Data drawn from the smoother's own model: the smoothed road errors must be consistent
/// with its sigma (about 95 % inside 2 sigma).
#[test]
fn consistent_on_its_own_model() {
    let plant = QuarterCarParams::default().model().unwrap().state_space();
    let config = KalmanConfig { sensor_noise_mps2: Some(1e-2), road_gd_n0_m3: Some(2e-3), ..Default::default() };
    let model = Augmented::new(&plant, 512.0, 1e-2, 2e-3, &config);
    let d = model.discretise(10.0);
    let size = model.size();
    let chol = d.q.clone().cholesky().map(|c| c.l()).unwrap_or_else(|| DMatrix::zeros(size, size));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let samples = 6000;
    let mut z = DVector::zeros(size);
    for i in 0..model.l {
        z[model.n + ROAD_STATES * model.m + i] = 0.1 * normal(&mut rng);
    }
    let (mut y, mut truth) = (Vec::new(), Vec::new());
    for k in 0..samples {
        if k > 0 {
            let xi = DVector::from_fn(size, |_, _| normal(&mut rng));
            z = &d.phi * &z + &chol * xi;
        }
        let out = &model.h * &z;
        y.extend(out.iter().map(|v| v + 1e-2 * normal(&mut rng)));
        truth.push(z[model.n]);
    }
    let s = smooth(&plant, &y, 2, 512.0, &vec![10.0; samples], &config).unwrap();
    let inside = (0..samples).filter(|&k| (s.roads_m[k] - truth[k]).abs() <= 2.0 * s.road_sigma_m[k]).count();
    let rms = ((0..samples).map(|k| (s.roads_m[k] - truth[k]).powi(2)).sum::<f64>() / samples as f64).sqrt();
    let sig = (s.road_sigma_m.iter().map(|v| v * v).sum::<f64>() / samples as f64).sqrt();
    // one realisation of a strongly correlated error: its time average scatters, so the
    // check is coarse (measured: 100 % inside, error RMS 1.7 mm against a mean sigma of 5.9 mm)
    assert!(inside as f64 / samples as f64 > 0.8, "{inside} of {samples} inside 2 sigma");
    assert!(rms < 2.0 * sig, "rms {rms} sigma {sig}");
}

/// The plant block of the augmented transition is the plant's own exact transition
/// (an independent computation, `discretize`), to rounding.
#[test]
fn plant_block_of_the_transition_is_exact() {
    let plant = QuarterCarParams::default().model().unwrap().state_space();
    let model = Augmented::new(&plant, 512.0, 1e-2, 2e-3, &KalmanConfig::default());
    let d = model.discretise(10.0);
    let reference = crate::discretize::discretize(&plant.a, &plant.b, 1.0 / 512.0, roadrec_signal::Hold::Zero);
    assert!((d.phi.view((0, 0), (4, 4)) - &reference.phi).amax() < 1e-13);
}

/// The fixed-size passes (the quarter car's 9 states with biases, 2 sensors) give what the
/// dynamic ones give: the same arithmetic in another order inside the products, so they agree
/// to rounding: the roads to 1e-9 of their RMS (measured 9e-12), the log-likelihood to 1e-9
/// relative, the variances to 1e-8 of the largest (measured 1.3e-9: the covariances span
/// 1e-10 to 1e-3 m^2, and the Riccati recursion magnifies a rounding of 1e-16 by about their
/// ratio).
#[test]
fn fixed_sizes_match_dynamic_sizes() {
    let plant = QuarterCarParams::default().model().unwrap().state_space();
    let config = KalmanConfig::default();
    let model = Augmented::new(&plant, 512.0, 1e-2, 2e-3, &config);
    assert_eq!(model.size(), 9);
    let samples = 3000;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let road: Vec<f64> = (0..samples)
        .scan(0.0, |w, _| {
            *w += 1e-4 * normal(&mut rng);
            Some(*w)
        })
        .collect();
    let clean = crate::recovery::simulate(&plant, &road, 1, 512.0, roadrec_signal::Hold::Linear).unwrap().outputs;
    let y: Vec<f64> = clean.iter().map(|v| v + 1e-2 * normal(&mut rng)).collect();
    let speed = vec![10.0; samples];
    let fixed = model.run(&y, 2, &speed, true);
    let dynamic = model.run_in(nalgebra::Dyn(9), nalgebra::Dyn(2), &y, &speed, true);
    let ((roads, sigma, bias), (roads_d, sigma_d, bias_d)) = (fixed.smoothed.unwrap(), dynamic.smoothed.unwrap());
    let rms = (roads_d.iter().map(|v| v * v).sum::<f64>() / samples as f64).sqrt();
    let worst = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(worst(&roads, &roads_d) <= 1e-9 * rms, "roads differ by {}", worst(&roads, &roads_d));
    // the variances, not the sigmas: the variance is a difference of nearly equal terms where
    // the data pin the road down, and its square root magnifies that difference's rounding
    let variance = |s: &[f64]| s.iter().map(|v| v * v).collect::<Vec<f64>>();
    let largest = sigma_d.iter().fold(0.0f64, |m, v| m.max(v * v));
    let variance_difference = worst(&variance(&sigma), &variance(&sigma_d));
    assert!(variance_difference <= 1e-8 * largest, "variances differ by {variance_difference:e} of {largest:e}");
    assert!(worst(&bias, &bias_d) <= 1e-9);
    assert!((fixed.log_likelihood - dynamic.log_likelihood).abs() <= 1e-9 * dynamic.log_likelihood.abs());
    eprintln!("road {:e} of RMS {rms:e}, variance {variance_difference:e} of {largest:e}", worst(&roads, &roads_d));
}

/// About any nominal trajectory a linear plant's linearisation is the plant itself, so one
/// step of the trajectory smoother must give the plain smoother's estimate whatever the nominal
/// road: the known input (the nominal road through a first-order hold) and the measurement
/// offset cancel it exactly. Agreement to 1e-10 of the road's RMS (rounding through a
/// discretisation per sample instead of one, and the nominal road's 0.5 m/s^2 of acceleration
/// subtracted and added back; measured 8e-13), the variances to 1e-9 of the largest (measured
/// 2e-10: the unit-intensity `Q` scaled, and the Riccati recursion magnifies its rounding).
#[test]
fn about_a_trajectory_a_linear_plant_gives_the_plain_smoother() {
    let plant = QuarterCarParams::default().model().unwrap().state_space();
    let rate = 512.0;
    let samples = 2000;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let road: Vec<f64> = (0..samples)
        .scan(0.0, |w, _| {
            *w += 1e-4 * normal(&mut rng);
            Some(*w)
        })
        .collect();
    let clean = crate::recovery::simulate(&plant, &road, 1, rate, roadrec_signal::Hold::Linear).unwrap().outputs;
    let y: Vec<f64> = clean.iter().map(|v| v + 1e-2 * normal(&mut rng)).collect();
    // a speed on the plain smoother's bucket grid (it discretises at the bucket's speed, within
    // 0.05 % of the speed given; the trajectory smoother at the speed given)
    let speed = vec![(2303.0 * SPEED_BUCKET).exp(); samples];
    let config = KalmanConfig { sensor_noise_mps2: Some(1e-2), road_gd_n0_m3: Some(2e-3), bias_prior_mps2: 0.01, ..Default::default() };
    let plain = smooth(&plant, &y, 2, rate, &speed, &config).unwrap();
    // a nominal road far from the truth: half of it plus a 5 Hz wave of 2 mm
    let nominal: Vec<f64> = road.iter().enumerate().map(|(k, w)| 0.5 * w + 2e-3 * (2.0 * PI * 5.0 * k as f64 / rate).sin()).collect();
    let acc = crate::recovery::simulate(&plant, &nominal, 1, rate, roadrec_signal::Hold::Linear).unwrap().outputs;
    let models = vec![plant.clone(); samples];
    let trajectory = Trajectory { models: &models, road_m: &nominal, acc_mps2: &acc, guess: (1e-2, 2e-3) };
    let about = smooth_about(&trajectory, &y, 2, rate, &speed, &config).unwrap();
    let rms = (plain.roads_m.iter().map(|v| v * v).sum::<f64>() / samples as f64).sqrt();
    let worst = plain.roads_m.iter().zip(&about.roads_m).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let largest = plain.road_sigma_m.iter().fold(0.0f64, |m, v| m.max(v * v));
    let sigma = plain.road_sigma_m.iter().zip(&about.road_sigma_m).fold(0.0f64, |m, (a, b)| m.max((a * a - b * b).abs()));
    eprintln!(
        "road {worst:e} of RMS {rms:e}; variance {sigma:e} of {largest:e}; log-likelihood {} / {}",
        plain.log_likelihood, about.log_likelihood
    );
    assert!(worst <= 1e-10 * rms, "roads differ by {worst:e} of RMS {rms:e}");
    assert!(sigma <= 1e-9 * largest);
    assert!((plain.log_likelihood - about.log_likelihood).abs() <= 1e-10 * plain.log_likelihood.abs());
}
