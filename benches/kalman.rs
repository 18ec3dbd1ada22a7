//! Kalman filter + RTS smoother throughput (issue 10): 51,200 samples (100 s at 512 Hz, 10 m/s)
//! of quarter-car body and wheel accelerations on ISO D-E with 0.01 m/s^2 of noise, the noise
//! and road intensity given (the estimation costs one filter pass per likelihood evaluation on
//! top), smoothed with the quarter car and with the MacPherson corner linearised about its
//! static equilibrium (the same accelerations: throughput does not depend on the fit).
//! The quarter car also over ten minutes (307,200 samples; the recording repeated), where the
//! gains, frozen once they stop changing, carry most samples. And the smoother relinearised
//! along its trajectory on the reduced MacPherson corner (10 s of its own recording, body only,
//! noise and intensity estimated: the whole `recover --estimator kalman` computation). Reports
//! samples per second (criterion's throughput).
//!
//! `cargo bench --bench kalman`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use roadrec::coupling::cosim;
use roadrec::coupling::integrate::SolverConfig;
use roadrec::coupling::plant::{MechanismPlant, Plant};
use roadrec::coupling::reduced::{REDUCED_STEPS_PER_SAMPLE, ReducedCorner};
use roadrec::coupling::smoother::smooth_extended;
use roadrec::linear::kalman::{KalmanConfig, smooth};
use roadrec::linear::models::QuarterCarParams;
use roadrec::linear::recovery::simulate;
use roadrec::multibody::{Mechanism, models, parse};
use roadrec::road::iso8608::{IsoRoad, RoadClass};
use roadrec::signal::Hold;
use std::hint::black_box;

const SAMPLES: usize = 51_200;
const RATE_HZ: f64 = 512.0;
const SPEED_MPS: f64 = 10.0;

fn kalman(c: &mut Criterion) {
    let length = (SAMPLES - 1) as f64 * SPEED_MPS / RATE_HZ;
    let profile = IsoRoad::for_class(RoadClass::parse("D-E").expect("class"), 4).generate(length, SPEED_MPS / RATE_HZ).expect("road");
    let road = profile.on_time_grid(SPEED_MPS, RATE_HZ).expect("time grid");
    let ss = QuarterCarParams::default().model().expect("model").state_space();
    let mut y = simulate(&ss, &road.elevation_m, 1, RATE_HZ, Hold::Linear).expect("simulate").outputs;
    add_noise(&mut y);
    let speed = vec![SPEED_MPS; SAMPLES];
    let config = KalmanConfig {
        sensor_noise_mps2: Some(0.01),
        road_gd_n0_m3: Some(RoadClass::parse("D-E").expect("class").gd_n0_m3()),
        bias_prior_mps2: 0.0,
        ..Default::default()
    };
    let mechanism = Mechanism::assemble(&parse(models::MACPHERSON, "macpherson.urdf").expect("model")).expect("assemble");
    let corner = MechanismPlant::new(&mechanism).expect("plant").linearised().expect("linearised");
    for plant in [&ss, &corner] {
        let frozen = smooth(plant, &y, 2, RATE_HZ, &speed, &config).expect("smooth").frozen_after;
        eprintln!("{} states: gains frozen after sample {frozen:?} of {SAMPLES}", plant.states());
    }
    let mut group = c.benchmark_group("kalman_smoother");
    group.throughput(Throughput::Elements(SAMPLES as u64));
    group.sample_size(10);
    for (name, plant) in [("quarter_car_51200_samples", &ss), ("linearised_macpherson_51200_samples", &corner)] {
        group.bench_function(name, |b| {
            b.iter(|| black_box(smooth(plant, black_box(&y), 2, RATE_HZ, &speed, &config).expect("smooth").roads_m[SAMPLES - 1]))
        });
    }
    // ten minutes of the same road repeated: the frozen gains carry most samples
    let long: Vec<f64> = y.iter().copied().cycle().take(6 * y.len()).collect();
    let long_speed = vec![SPEED_MPS; 6 * SAMPLES];
    let frozen = smooth(&ss, &long, 2, RATE_HZ, &long_speed, &config).expect("smooth").frozen_after;
    eprintln!("quarter car over ten minutes: gains frozen after sample {frozen:?} of {}", 6 * SAMPLES);
    group.throughput(Throughput::Elements(6 * SAMPLES as u64));
    group.bench_function("quarter_car_307200_samples", |b| {
        b.iter(|| black_box(smooth(&ss, black_box(&long), 2, RATE_HZ, &long_speed, &config).expect("smooth").roads_m[0]))
    });
    group.finish();
    // the reduced corner relinearised along its trajectory: 10 s of its own recording
    let mut reduced = ReducedCorner::derive(&mechanism).expect("derive");
    let short = &road.elevation_m[..5121];
    let simulation = SolverConfig { rtol: 1e-8, atol: 1e-8, ..SolverConfig::default() };
    let run = cosim::simulate(&mut reduced, short, RATE_HZ, &simulation, &mut |_| {}).expect("simulate");
    let mut body = run.channel("body_acc_mps2").expect("body");
    add_noise(&mut body);
    let speed = vec![SPEED_MPS; short.len()];
    let estimated = KalmanConfig { bias_prior_mps2: 0.0, ..Default::default() };
    let collocation = simulation.collocation(REDUCED_STEPS_PER_SAMPLE, false);
    let mut group = c.benchmark_group("kalman_smoother_relinearised");
    group.throughput(Throughput::Elements(short.len() as u64));
    group.sample_size(10);
    group.bench_function("reduced_macpherson_body_5121_samples", |b| {
        b.iter(|| {
            let e = smooth_extended(&mut reduced, &[0], black_box(&body), RATE_HZ, &speed, &estimated, &collocation, 6).expect("smooth");
            black_box(e.smoothed.roads_m[short.len() - 1])
        })
    });
    group.finish();
}

/// Deterministic pseudo-noise, 0.01 m/s^2 RMS (uniform, sqrt(3) scale).
fn add_noise(y: &mut [f64]) {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for v in y {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        *v += 0.01 * 3f64.sqrt() * (2.0 * ((state >> 11) as f64 / (1u64 << 53) as f64) - 1.0);
    }
}

criterion_group!(benches, kalman);
criterion_main!(benches);
