use super::*;
use crate::models::QuarterCarParams;
use crate::recovery::simulate;

fn indices(model: &dyn Parametrised, names: &[&str]) -> Vec<usize> {
    names.iter().map(|n| model.keys().iter().position(|k| k == n).unwrap()).collect()
}

const FREE: [&str; 4] = ["unsprung_mass_kg", "spring_stiffness_n_per_m", "damping_ns_per_m", "tire_stiffness_n_per_m"];

fn iso_like_road(samples: usize, rate: f64) -> Vec<f64> {
    // a deterministic broadband road: sines from 0.5 to 30 Hz with a 1/f amplitude (a
    // w = 2 road's displacement at constant speed falls as 1/f)
    (0..samples)
        .map(|k| {
            let t = k as f64 / rate;
            (1..60).map(|i| 0.5 * i as f64).map(|f| 0.004 / f * (2.0 * std::f64::consts::PI * f * t + 1.3 * f).sin()).sum()
        })
        .collect()
}

/// The exact Jacobian against central differences of the residual (tolerance 1e-5
/// relative: the difference's own truncation error at a 1e-5 step).
#[test]
fn jacobian_matches_finite_differences() {
    let model = VehicleParameters::new(QuarterCarParams::default()).unwrap();
    let rate = 256.0;
    let road = iso_like_road(512, rate);
    let truth = QuarterCarParams { spring_stiffness_n_per_m: 23000.0, ..Default::default() };
    let sim = simulate(&truth.model().unwrap().state_space(), &road, 1, rate, Hold::Linear).unwrap();
    let record =
        Record { inputs: &road, measured: &sim.outputs, outputs: vec![0, 1], rate_hz: rate, hold: Hold::Linear, weights: Vec::new() };
    let start = model.values().unwrap();
    let free = indices(&model, &FREE);
    let fitter =
        Fitter { model: &model, start: start.clone(), free: free.clone(), record: &record, settings: Settings::default(), states: 4 };
    let mut theta: Vec<f64> = free.iter().map(|&j| start[j].ln()).collect();
    theta.extend([0.001, -0.002, 0.01, 0.003, 0.05, -0.02]);
    let e = fitter.evaluate(&theta).unwrap();
    for col in 0..theta.len() {
        let h = 1e-5;
        let (mut up, mut down) = (theta.clone(), theta.clone());
        up[col] += h;
        down[col] -= h;
        let (ru, rd) = (fitter.evaluate(&up).unwrap().residual, fitter.evaluate(&down).unwrap().residual);
        let fd: Vec<f64> = ru.iter().zip(&rd).map(|(a, b)| (a - b) / (2.0 * h)).collect();
        let scale = fd.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let worst = (0..fd.len()).map(|r| (fd[r] - e.jacobian[(r, col)]).abs()).fold(0.0, f64::max);
        assert!(worst <= 1e-5 * scale, "column {col}: worst {worst} of scale {scale}");
    }
}

/// An exact recording is fitted to rounding from a start 30-50 % off.
#[test]
fn exact_recording_gives_the_parameters() {
    let model = VehicleParameters::new(QuarterCarParams::default()).unwrap();
    let rate = 256.0;
    let road = iso_like_road(2560, rate);
    let truth = QuarterCarParams {
        unsprung_mass_kg: 38.0,
        spring_stiffness_n_per_m: 26000.0,
        damping_ns_per_m: 2100.0,
        tire_stiffness_n_per_m: 210000.0,
        ..Default::default()
    };
    let sim = simulate(&truth.model().unwrap().state_space(), &road, 1, rate, Hold::Linear).unwrap();
    let record =
        Record { inputs: &road, measured: &sim.outputs, outputs: vec![0, 1], rate_hz: rate, hold: Hold::Linear, weights: Vec::new() };
    let free = indices(&model, &FREE);
    let fit = identify(&model, &model.values().unwrap(), &free, &record, Settings::default()).unwrap();
    let want = [38.0, 26000.0, 2100.0, 210000.0];
    for (&j, want) in free.iter().zip(want) {
        assert!((fit.values[j] / want - 1.0).abs() < 1e-7, "{}: {} vs {want}", model.keys()[j], fit.values[j]);
    }
    assert!(fit.unidentifiable.iter().all(Option::is_none));
    assert!(fit.fit_rms_mps2 < 1e-9, "{}", fit.fit_rms_mps2);
}

/// All masses and stiffnesses free: they scale together, so nothing is identified.
#[test]
fn the_mass_scale_is_reported_unidentifiable() {
    let model = VehicleParameters::new(QuarterCarParams::default()).unwrap();
    let rate = 256.0;
    let road = iso_like_road(1024, rate);
    let sim = simulate(&QuarterCarParams::default().model().unwrap().state_space(), &road, 1, rate, Hold::Linear).unwrap();
    let record =
        Record { inputs: &road, measured: &sim.outputs, outputs: vec![0, 1], rate_hz: rate, hold: Hold::Linear, weights: Vec::new() };
    let mut start = model.values().unwrap();
    start[indices(&model, &["spring_stiffness_n_per_m"])[0]] = 20000.0;
    match identify(&model, &start, &[0, 1, 2, 3, 4], &record, Settings::default()) {
        Err(LinearError::Unidentifiable { reason, parameters }) => {
            assert!(reason.contains("only together"), "{reason}");
            assert_eq!(parameters.len(), 5, "{parameters:?}");
        }
        Err(other) => panic!("expected unidentifiable, got {other}"),
        Ok(fit) => panic!("expected unidentifiable, got {:?}", fit.values),
    }
}

/// With the road unknown, the wheel's acceleration gives the spring and damper.
#[test]
fn transmissibility_gives_spring_and_damping_without_the_road() {
    let rate = 512.0;
    let road = iso_like_road(5120, rate);
    let truth = QuarterCarParams { spring_stiffness_n_per_m: 24000.0, damping_ns_per_m: 1200.0, ..Default::default() };
    let sim = simulate(&truth.model().unwrap().state_space(), &road, 1, rate, Hold::Linear).unwrap();
    let wheel: Vec<f64> = sim.outputs.iter().skip(1).step_by(2).copied().collect();
    let body: Vec<f64> = sim.outputs.iter().step_by(2).copied().collect();
    let record = Record { inputs: &wheel, measured: &body, outputs: vec![0], rate_hz: rate, hold: Hold::Linear, weights: Vec::new() };
    let fit = identify(&Transmissibility::default(), &[500.0, 18000.0, 1500.0], &[1, 2], &record, Settings::default()).unwrap();
    // the wheel's acceleration is held linearly between samples, which it is not: at 256 Hz
    // this left 0.13 % in the damping, at 512 Hz a quarter of that
    assert!((fit.values[1] / 24000.0 - 1.0).abs() < 1e-3, "{:?}", fit.values);
    assert!((fit.values[2] / 1200.0 - 1.0).abs() < 1e-3, "{:?}", fit.values);
}

/// A waviness-2 random road (sines on a `1/L` grid from 0.011 to 2.83 cycles/m, amplitudes
/// `sqrt(2 G_d(n) dn)`, phases from a seeded stream), its heights at `speed` and `rate`.
fn random_road(length_m: f64, speed: f64, rate: f64, gd_n0: f64, seed: u64) -> Vec<f64> {
    use rand_core::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let dn = 1.0 / length_m;
    let lines: Vec<(f64, f64, f64)> = (0..((2.83 - 0.011) / dn) as usize)
        .map(|i| {
            let n = 0.011 + (i as f64 + 0.5) * dn;
            let phase = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 * std::f64::consts::PI;
            (2.0 * std::f64::consts::PI * n, (2.0 * gd_n0 * (n / 0.1).powi(-2) * dn).sqrt(), phase)
        })
        .collect();
    let samples = (length_m / speed * rate) as usize;
    (0..samples)
        .map(|k| {
            let x = k as f64 / rate * speed;
            lines.iter().map(|(k, a, p)| a * (k * x + p).sin()).sum()
        })
        .collect()
}

/// With the road unknown, the road prior identifies the tire and the unsprung mass from the
/// wheel's spectrum (the spring and damper held, as the transmissibility gives them): on 30 s
/// of a waviness-2 road at the D-E boundary with 0.01 m/s^2 of noise, both within 3 of their
/// own sigmas (measured through the CLI on ISO D-E: +1.9 % and +1.4 % against sigmas of 6.6 %
/// and 5.9 %), the intensity within 20 % (one road's scatter). The fitted waviness comes back
/// within 0.15 of 2.
#[test]
fn the_road_prior_identifies_the_tire_from_the_wheel_spectrum() {
    let rate = 512.0;
    let road = random_road(300.0, 10.0, rate, 2.048e-3, 7);
    let truth = QuarterCarParams { unsprung_mass_kg: 42.0, tire_stiffness_n_per_m: 195_000.0, ..Default::default() };
    let sim = simulate(&truth.model().unwrap().state_space(), &road, 1, rate, Hold::Linear).unwrap();
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut gauss = move || {
        let mut u = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (a, b) = (u().max(1e-300), u());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    };
    let wheel: Vec<f64> = sim.outputs.chunks(2).map(|y| y[1] + 0.01 * gauss()).collect();
    let model = VehicleParameters::new(QuarterCarParams::default()).unwrap();
    let mut start = truth_values(&model, &truth);
    for (j, key) in model.keys().iter().enumerate() {
        if key == "unsprung_mass_kg" || key == "tire_stiffness_n_per_m" {
            start[j] *= 1.3;
        }
    }
    let free = indices(&model, &["unsprung_mass_kg", "tire_stiffness_n_per_m"]);
    for waviness in [Waviness::Iso, Waviness::Fitted] {
        let fit = identify_with_prior(&model, &start, &free, &wheel, &[1], rate, 10.0, waviness).unwrap();
        for (slot, &j) in free.iter().enumerate() {
            let want = truth_values(&model, &truth)[j];
            let (got, sigma) = (fit.values[j], fit.uncertainty[slot]);
            assert!(fit.unidentifiable[slot].is_none(), "{waviness:?} {}", model.keys()[j]);
            assert!((got - want).abs() <= 3.0 * sigma, "{waviness:?} {}: {got} vs {want}, sigma {sigma}", model.keys()[j]);
            assert!(sigma / want < 0.15, "{waviness:?} {}: sigma {sigma}", model.keys()[j]);
        }
        assert!((fit.road_gd_n0_m3 / 2.048e-3 - 1.0).abs() < 0.2, "{waviness:?}: G_d {}", fit.road_gd_n0_m3);
        assert!((fit.waviness - 2.0).abs() < 0.15, "{waviness:?}: waviness {}", fit.waviness);
    }
    // too short for two segments
    assert!(identify_with_prior(&model, &start, &free, &wheel[..2000], &[1], rate, 10.0, Waviness::Iso).is_err());
}

/// Every key's value of `params` in `model`'s key order.
fn truth_values(model: &dyn Parametrised, params: &QuarterCarParams) -> Vec<f64> {
    let json = serde_json::to_value(params).unwrap();
    model.keys().iter().map(|k| json[k.as_str()].as_f64().unwrap()).collect()
}
