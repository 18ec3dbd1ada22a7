//! The sampled offline recovery ([`Formulation::Sampled`]) against an independent exact
//! reference: the linear quarter car driven by a linearly held road, simulated by the exact
//! (first-order-hold) discretisation of `roadrec_linear`, whose accelerations at the samples are
//! exact to rounding. The sampled formulation holds the road the same way and matches the
//! samples themselves, so it must return the road to the integrator's accuracy; the controller
//! ODE, which interpolates the accelerations between samples, cannot.

use roadrec_coupling::CouplingError;
use roadrec_coupling::Measurement;
use roadrec_coupling::cosim::{Formulation, cosim, recover};
use roadrec_coupling::integrate::SolverConfig;
use roadrec_coupling::plant::LinearPlant;
use roadrec_linear::models::QuarterCarParams;
use roadrec_linear::recovery::{Gains, simulate};
use roadrec_signal::Hold;

const RATE_HZ: f64 = 512.0;

/// 4 s of a rough deterministic road from rest: three sines (1.3, 7 and 23 Hz at 10 m/s) and a
/// 5 cm bump, 0 at the start.
fn road() -> Vec<f64> {
    (0..2049)
        .map(|k| {
            let t = k as f64 / RATE_HZ;
            let ramp = (t / 0.5).min(1.0);
            let sines = 0.01 * (2.0 * std::f64::consts::PI * 1.3 * t).sin()
                + 0.002 * (2.0 * std::f64::consts::PI * 7.0 * t).sin()
                + 0.0005 * (2.0 * std::f64::consts::PI * 23.0 * t).sin();
            let bump = if (2.0..2.1).contains(&t) { 0.05 * (std::f64::consts::PI * (t - 2.0) / 0.1).sin().powi(2) } else { 0.0 };
            ramp * sines + bump
        })
        .collect()
}

fn max_error(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn sampled_recovery_returns_a_linearly_held_road_to_integrator_accuracy() {
    let model = QuarterCarParams::default().model().unwrap();
    let road = road();
    let exact = simulate(&model.state_space(), &road, 1, RATE_HZ, Hold::Linear).unwrap();
    let mut plant = LinearPlant::new(&model);
    let gains = Gains::thesis_quarter_car();
    let config = SolverConfig { rtol: 1e-10, atol: 1e-10, velocity_atol_scale_per_s: 1.0, ..SolverConfig::default() };
    let run = recover(&mut plant, &gains, &exact.outputs, RATE_HZ, Formulation::Sampled, &config, &mut |_| {}).unwrap();
    let sampled = max_error(&run.channel("road_m").unwrap(), &road);
    let ode = recover(&mut plant, &gains, &exact.outputs, RATE_HZ, Formulation::Ode, &config, &mut |_| {}).unwrap();
    let ode = max_error(&ode.channel("road_m").unwrap(), &road);
    println!("max error: sampled {sampled:.3e} m, controller ODE {ode:.3e} m");
    // Every interval was integrated at least once, and re-integrated after its correction.
    let s = run.statistics;
    assert!(s.number_of_interval_integrations >= 2 * (road.len() - 1) - 10, "{s:?}");
    // Tolerance: the integration's own error at rtol = atol = 1e-10 over 4 s, a few 1e-9 m,
    // plus the G term's pull (G/H = 2e-7 1/s^2 acting on centimetres for 4 s: < 1e-9 m).
    assert!(sampled < 2e-8, "sampled recovery: max error {sampled:e} m");
    // The ODE's error is the interpolation of the accelerations between samples, far larger.
    assert!(ode > 10.0 * sampled, "controller ODE {ode:e} m against sampled {sampled:e} m");
}

#[test]
fn cosimulation_refuses_the_sampled_formulation() {
    let model = QuarterCarParams::default().model().unwrap();
    let (mut test, mut recovery) = (LinearPlant::new(&model), LinearPlant::new(&model));
    let road = road();
    let result = cosim(
        &mut test,
        &mut recovery,
        &Gains::thesis_quarter_car(),
        &road,
        RATE_HZ,
        Formulation::Sampled,
        &Measurement::default(),
        &SolverConfig::default(),
        &mut |_| {},
    );
    match result {
        Err(e @ CouplingError::SampledCosim) => assert!(e.to_string().contains("offline"), "{e}"),
        other => panic!("expected the sampled-cosim refusal, got {other:?}"),
    }
}

#[test]
fn radau_collocation_meets_the_exact_discretisation_recording_and_recovering() {
    use roadrec_coupling::cosim::simulate as simulate_plant;
    use roadrec_coupling::integrate::{Method, STEPS_PER_SAMPLE};
    let model = QuarterCarParams::default().model().unwrap();
    let road = road();
    let exact = simulate(&model.state_space(), &road, 1, RATE_HZ, Hold::Linear).unwrap();
    let mut plant = LinearPlant::new(&model);
    // the fixed steps (no error estimate: every interval at STEPS_PER_SAMPLE steps)
    let config = SolverConfig {
        method: Method::Radau,
        rtol: 1e-10,
        atol: 1e-10,
        velocity_atol_scale_per_s: 1.0,
        radau_error_control: false,
        ..SolverConfig::default()
    };
    // Known inputs: the fixed steps against the exact first-order-hold discretisation.
    // Tolerance: the quarter car's fastest mode (wheel hop, about 60 rad/s) at h = 1/1536 s has
    // h w = 0.04; order 5 gives a relative error of order (h w)^5 / 100 per period, 1e-9 of the

    let recorded = simulate_plant(&mut plant, &road, RATE_HZ, &config, &mut |_| {}).unwrap();
    for (k, name) in ["body_acc_mps2", "wheel_acc_mps2"].iter().enumerate() {
        let got = recorded.channel(name).unwrap();
        let want: Vec<f64> = exact.outputs.chunks(2).map(|row| row[k]).collect();
        let peak = want.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let error = max_error(&got, &want) / peak;
        println!("radau {name}: max error {error:.3e} of the peak");
        assert!(error < 1e-8, "{name}: {error:e} of the peak");
    }
    assert_eq!(recorded.statistics.number_of_steps, STEPS_PER_SAMPLE * (road.len() - 1));
    // The sampled recovery: each interval solved once, its road sample with its stages; the
    // tolerance is the BDF test's above (the G term's pull and the integration, a few 1e-9 m).
    let gains = Gains::thesis_quarter_car();
    let run = recover(&mut plant, &gains, &exact.outputs, RATE_HZ, Formulation::Sampled, &config, &mut |_| {}).unwrap();
    let error = max_error(&run.channel("road_m").unwrap(), &road);
    println!("radau sampled recovery: max error {error:.3e} m, {:?}", run.statistics);
    assert!(error < 2e-8, "radau sampled recovery: max error {error:e} m");
    assert_eq!(run.statistics.number_of_interval_integrations, road.len() - 1);
    assert_eq!(run.statistics.number_of_error_test_failures, 0);
    // Its step budget holds like diffsol's: a failure at the interval it would exceed.
    let short = SolverConfig { max_steps: 30, ..config };
    let error = recover(&mut plant, &gains, &exact.outputs, RATE_HZ, Formulation::Sampled, &short, &mut |_| {}).unwrap_err();
    let message = error.to_string();
    assert!(message.contains("step budget of 30 steps") && message.contains("t = 0.019531"), "{message}");
}
