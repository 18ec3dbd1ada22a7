//! Multibody stages: assembly, one right-hand-side-sized evaluation (forces, constraint
//! Jacobian), one full derivative of the equations of motion, 25 s of ISO 8608 class C road with
//! the MacPherson corner at rtol 1e-6 (simulated seconds per wall second = 25 / reported time),
//! and the MacPherson/MacPherson co-simulation over 1560 m of ISO C-D road at 10 m/s (156 s,
//! 512 Hz output; simulated seconds per wall second = 156 / reported time) and over 1560 m of
//! ISO D at the cosim command's defaults (issue 14's 30x target), and the sampled
//! offline recovery of 10 s of it at rtol = atol = 1e-8 (10 / reported time). Solver statistics
//! of each run are printed once. (The class-G road needs 0.8 m of suspension travel, far beyond
//! the corner's range: not a benchmark of anything useful.)
//!
//! The reduced corner: its derivation and the offline recovery of those 10 s through it.
//!
//! The double-wishbone corner at issue 14's targets alike: `simulate`'s default over 25 s of ISO
//! C, the pair over 1560 m of ISO D at the cosim command's defaults, and the sampled recovery's
//! default over 10 s of C-D.
//!
//! `cargo bench --bench multibody`

use criterion::{Criterion, criterion_group, criterion_main};
use roadrec::coupling::Measurement;
use roadrec::coupling::cosim::{
    Formulation, RECORDING_STEPS_PER_SAMPLE, SAMPLED_INTEGRATION_TOLERANCE, SAMPLED_STEPS_PER_SAMPLE, cosim, recover, simulate,
};
use roadrec::coupling::integrate::{OFFLINE_VELOCITY_ATOL_SCALE_PER_S, Run, SolverConfig};
use roadrec::coupling::plant::{MechanismPlant, MinimalPlant, Plant};
use roadrec::coupling::reduced::{REDUCED_STEPS_PER_SAMPLE, ReducedCorner};
use roadrec::linear::recovery::Gains;
use roadrec::multibody::dynamics::Dynamics;
use roadrec::multibody::forces::{Inputs, applied_into};
use roadrec::multibody::{Mechanism, models, parse};
use roadrec::road::iso8608::{IsoRoad, RoadClass};
use std::hint::black_box;

fn multibody(c: &mut Criterion) {
    let description = parse(models::MACPHERSON, "macpherson.urdf").expect("model");
    c.bench_function("multibody/parse_and_assemble_macpherson", |b| {
        b.iter(|| Mechanism::assemble(&parse(black_box(models::MACPHERSON), "m").expect("parse")).expect("assemble"))
    });
    let m = Mechanism::assemble(&description).expect("assemble");
    let design = m.design();
    let velocity = vec![0.01; 6 * m.moving()];
    let mut out = Vec::new();
    c.bench_function("multibody/forces_and_constraint_jacobian_macpherson", |b| {
        b.iter(|| {
            applied_into(&m, black_box(&design), &velocity, &Inputs::default(), &mut out);
            black_box(m.constraint_jacobian(&design))
        })
    });
    let mut dynamics = Dynamics::new(&m).expect("dynamics");
    let y = dynamics.equilibrium_state(0.0).expect("equilibrium");
    let mut dy = vec![0.0; y.len()];
    let mut acc = vec![0.0; 2];
    // states 10 um apart in turn, more of them than `Dynamics` keeps factors of `S` for: every
    // evaluation recomputes the position terms and forms and factorises `S` (a new position, as
    // in a Newton iteration's first evaluation); then states within 1e-6 of one whose factor
    // is kept, whose multipliers are refined against it (as in the later iterations); the
    // velocity-only variant reuses the position terms (as in the velocity columns of a
    // finite-difference Jacobian)
    let moved: Vec<Vec<f64>> = (0..32)
        .map(|k| {
            let mut x = y.clone();
            x[2] += 1e-5 * k as f64;
            x
        })
        .collect();
    let mut turn = 0;
    c.bench_function("multibody/derivative_macpherson", |b| {
        b.iter(|| {
            turn = (turn + 1) % moved.len();
            dynamics.derivative(black_box(&moved[turn]), 0.001, &mut dy, &mut acc)
        })
    });
    let nearby: Vec<Vec<f64>> = (1..=32)
        .map(|k| {
            let mut x = y.clone();
            x[2] += 2e-8 * k as f64;
            x
        })
        .collect();
    dynamics.derivative(&y, 0.001, &mut dy, &mut acc);
    c.bench_function("multibody/derivative_macpherson_nearby_position", |b| {
        b.iter(|| {
            turn = (turn + 1) % nearby.len();
            dynamics.derivative(black_box(&nearby[turn]), 0.001, &mut dy, &mut acc)
        })
    });
    let mut flip = false;
    let n = m.moving();
    let mut y_faster = y.clone();
    y_faster[7 * n + 2] += 1e-3;
    c.bench_function("multibody/derivative_macpherson_velocity_change_only", |b| {
        b.iter(|| {
            flip = !flip;
            dynamics.derivative(black_box(if flip { &y } else { &y_faster }), 0.001, &mut dy, &mut acc)
        })
    });
    // the same in minimal coordinates (roadrec_multibody::minimal): a position change solves the
    // loops by Newton's method and forms Kane's equations
    let mut minimal = roadrec::multibody::minimal::Minimal::with_sensors(&m, &["body", "wheel"]).expect("minimal");
    let x = minimal.equilibrium_state(0.0).expect("equilibrium");
    let mut x_moved = x.clone();
    x_moved[0] += 1e-6;
    let mut dx = vec![0.0; x.len()];
    c.bench_function("multibody/derivative_macpherson_minimal", |b| {
        b.iter(|| {
            flip = !flip;
            minimal.derivative(black_box(if flip { &x } else { &x_moved }), 0.001, &mut dx, &mut acc)
        })
    });
    let rate = 512.0;
    let road =
        IsoRoad::for_class(RoadClass::Class(2), 8608).generate(250.0, 10.0 / rate).expect("road").on_time_grid(10.0, rate).expect("grid");
    let mut plant = MechanismPlant::new(&m).expect("plant");
    let once = simulate(&mut plant, &road.elevation_m, rate, &SolverConfig::default(), &mut |_| {}).expect("simulate");
    eprintln!("macpherson ISO C 25 s: {:?}, {:.3} s wall", once.statistics, once.wall_time_s);
    let mut group = c.benchmark_group("multibody_simulation");
    group.sample_size(10);
    group.bench_function("macpherson_iso_c_25s_rtol_1e-6", |b| {
        b.iter(|| simulate(&mut plant, black_box(&road.elevation_m), rate, &SolverConfig::default(), &mut |_| {}).expect("simulate"))
    });
    // the simulate command's tolerances (issue 14's target: 50x real time): rtol = atol = 1e-8,
    // velocities at atol (the recorded accelerations are the product; nothing cancels their
    // error), by BDF, the command's default until 2026-12-21
    let command_default = SolverConfig { rtol: 1e-8, atol: 1e-8, velocity_atol_scale_per_s: 1.0, ..SolverConfig::default() };
    let once = simulate(&mut plant, &road.elevation_m, rate, &command_default, &mut |_| {}).expect("simulate");
    eprintln!("macpherson ISO C 25 s at the command's tolerances by BDF: {:?}, {:.3} s wall", once.statistics, once.wall_time_s);
    group.bench_function("macpherson_iso_c_25s_command_default_rtol_1e-8", |b| {
        b.iter(|| simulate(&mut plant, black_box(&road.elevation_m), rate, &command_default, &mut |_| {}).expect("simulate"))
    });
    // and the command's default since: the Radau collocation (`MECHANISM_RECORDING` in
    // src/cli/coupled.rs; two steps per sample refined at an error estimate until 2026-12-23,
    // one step refined around the damper table's kinks since)
    let collocation = command_default.collocation(RECORDING_STEPS_PER_SAMPLE, true);
    let once = simulate(&mut plant, &road.elevation_m, rate, &collocation, &mut |_| {}).expect("simulate");
    eprintln!(
        "macpherson ISO C 25 s at the command's default (collocation): {:?}, {:.3} s wall ({:.1} x real time)",
        once.statistics,
        once.wall_time_s,
        25.0 / once.wall_time_s
    );
    group.bench_function("macpherson_iso_c_25s_simulate_default_collocation", |b| {
        b.iter(|| simulate(&mut plant, black_box(&road.elevation_m), rate, &collocation, &mut |_| {}).expect("simulate"))
    });
    // in minimal coordinates (not yet the command's: README, "Minimal coordinates, measured")
    let mut minimal_plant = MinimalPlant::new(&m).expect("plant");
    let once = simulate(&mut minimal_plant, &road.elevation_m, rate, &collocation, &mut |_| {}).expect("simulate");
    eprintln!("macpherson ISO C 25 s in minimal coordinates: {:?}, {:.3} s wall", once.statistics, once.wall_time_s);
    group.bench_function("macpherson_iso_c_25s_simulate_default_collocation_minimal", |b| {
        b.iter(|| simulate(&mut minimal_plant, black_box(&road.elevation_m), rate, &collocation, &mut |_| {}).expect("simulate"))
    });
    group.finish();
    let long_road = IsoRoad::for_class(RoadClass::parse("C-D").expect("class"), 8608)
        .generate(1560.0, 10.0 / rate)
        .expect("road")
        .on_time_grid(10.0, rate)
        .expect("grid");
    let mut recovery = MechanismPlant::new(&m).expect("plant");
    let gains = Gains::thesis_quarter_car();
    // the pair over C-D, and over 1560 m of ISO D (seed 1, as `road generate --class D
    // --length-m 1560 --seed 1`: issue 14's 30x target); both at the cosim command's defaults,
    // which are these
    let d_road = IsoRoad::for_class(RoadClass::parse("D").expect("class"), 1)
        .generate(1560.0, 10.0 / rate)
        .expect("road")
        .on_time_grid(10.0, rate)
        .expect("grid");
    let mut group = c.benchmark_group("cosimulation");
    group.sample_size(10);
    group.measurement_time(std::time::Duration::from_secs(60));
    for (name, road) in [("macpherson_pair_c-d_156s_rtol_1e-6", &long_road), ("macpherson_pair_iso_d_156s_command_default", &d_road)] {
        let mut run = || pair_at_defaults(&mut plant, &mut recovery, &gains, &road.elevation_m, rate);
        let once = run();
        eprintln!("{name}: {:?}, {:.3} s wall ({:.1} x real time)", once.statistics, once.wall_time_s, 156.0 / once.wall_time_s);
        group.bench_function(name, |b| b.iter(&mut run));
    }
    group.finish();
    // offline, sampled formulation: 10 s of the same road recorded and recovered at its default
    // tolerance (simulated seconds per wall second = 10 / reported time)
    let tight = sampled_tolerances();
    let short = &long_road.elevation_m[..5121];
    let recorded = simulate(&mut plant, short, rate, &tight, &mut |_| {}).expect("simulate");
    let accelerations = recorded.interleaved(&plant.sensor_names()).expect("sensors");
    // by error-controlled BDF, by the collocation at three fixed steps per sample, and by the
    // collocation at one step refining an interval (`recover`'s default for the full corners
    // since 2026-12-21, issue 14; around the damper table's kinks since 2026-12-23)
    let radau = tight.collocation(tight.radau_steps_per_sample, false);
    let default = tight.collocation(SAMPLED_STEPS_PER_SAMPLE, true);
    for (name, config) in [
        ("macpherson_sampled_c-d_10s_rtol_1e-8", tight),
        ("macpherson_sampled_radau_c-d_10s", radau),
        ("macpherson_sampled_command_default_c-d_10s", default),
    ] {
        let mut offline =
            || recover(&mut recovery, &gains, &accelerations, rate, Formulation::Sampled, &config, &mut |_| {}).expect("recover");
        let once = offline();
        let error = max_road_error(&once, short);
        eprintln!(
            "{name}: {:?}, {:.3} s wall ({:.1} x real time), max error {:.2e} m",
            once.statistics,
            once.wall_time_s,
            10.0 / once.wall_time_s,
            error
        );
        let mut group = c.benchmark_group("offline");
        group.sample_size(10);
        group.measurement_time(std::time::Duration::from_secs(40));
        group.bench_function(name, |b| b.iter(&mut offline));
        group.finish();
    }
    // the reduced corner (issue 11): its derivation from the file, and the offline recovery of
    // the same 10 s of the full corner's accelerations through it, by the ODE formulation at
    // rtol 1e-6 and by the sampled one at its default (10 / reported time)
    c.bench_function("reduced/derive_macpherson", |b| b.iter(|| ReducedCorner::derive(black_box(&m)).expect("derive")));
    let mut reduced = ReducedCorner::derive(&m).expect("derive");
    let loose = SolverConfig { velocity_atol_scale_per_s: OFFLINE_VELOCITY_ATOL_SCALE_PER_S, ..SolverConfig::default() };
    for (name, formulation, config) in [
        ("ode_rtol_1e-6", Formulation::Ode, loose),
        ("sampled_rtol_1e-8", Formulation::Sampled, tight),
        ("sampled_radau", Formulation::Sampled, SolverConfig { radau_steps_per_sample: REDUCED_STEPS_PER_SAMPLE, ..radau }),
    ] {
        let mut run = || recover(&mut reduced, &gains, &accelerations, rate, formulation, &config, &mut |_| {}).expect("recover");
        let once = run();
        let error = max_road_error(&once, short);
        eprintln!(
            "reduced macpherson {name} C-D 10 s: {:?}, {:.4} s wall ({:.0} x real time), max error {:.2e} m",
            once.statistics,
            once.wall_time_s,
            10.0 / once.wall_time_s,
            error
        );
        let mut group = c.benchmark_group("reduced");
        group.sample_size(10);
        group.bench_function(format!("recover_macpherson_c-d_10s_{name}"), |b| b.iter(&mut run));
        group.finish();
    }
}

/// The largest difference of a recovery's `road_m` from the true road, m.
fn max_road_error(run: &Run, truth: &[f64]) -> f64 {
    run.channel("road_m").expect("road").iter().zip(truth).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
}

/// The test and recovery plants over `road` by the controller ODE at the cosim command's
/// defaults (which are `SolverConfig::default()`'s).
fn pair_at_defaults(plant: &mut dyn Plant, recovery: &mut dyn Plant, gains: &Gains, road: &[f64], rate: f64) -> Run {
    cosim(plant, recovery, gains, road, rate, Formulation::Ode, &Measurement::default(), &SolverConfig::default(), &mut |_| {})
        .expect("cosim")
}

/// What the sampled recovery records and recovers at (`SAMPLED_INTEGRATION_TOLERANCE`, the
/// offline velocity scale).
fn sampled_tolerances() -> SolverConfig {
    SolverConfig {
        rtol: SAMPLED_INTEGRATION_TOLERANCE,
        atol: SAMPLED_INTEGRATION_TOLERANCE,
        velocity_atol_scale_per_s: OFFLINE_VELOCITY_ATOL_SCALE_PER_S,
        ..SolverConfig::default()
    }
}

/// The double-wishbone corner at the commands' defaults (issue 14's targets: 50x `simulate`,
/// 30x the pair and the sampled recovery), on the roads of the MacPherson runs above.
fn double_wishbone(c: &mut Criterion) {
    let m = Mechanism::assemble(&parse(models::DOUBLE_WISHBONE, "double_wishbone.urdf").expect("model")).expect("assemble");
    let rate = 512.0;
    let on_grid = |class: &str, seed: u64, length_m: f64| {
        IsoRoad::for_class(RoadClass::parse(class).expect("class"), seed)
            .generate(length_m, 10.0 / rate)
            .expect("road")
            .on_time_grid(10.0, rate)
            .expect("grid")
            .elevation_m
    };
    let (c_road, d_road, cd_road) = (on_grid("C", 8608, 250.0), on_grid("D", 1, 1560.0), on_grid("C-D", 8608, 1560.0));
    let mut plant = MechanismPlant::new(&m).expect("plant");
    let mut recovery = MechanismPlant::new(&m).expect("plant");
    let gains = Gains::thesis_quarter_car();
    let mut group = c.benchmark_group("double_wishbone");
    group.sample_size(10);
    let recording = SolverConfig { rtol: 1e-8, atol: 1e-8, velocity_atol_scale_per_s: 1.0, ..SolverConfig::default() }
        .collocation(RECORDING_STEPS_PER_SAMPLE, true);
    let once = simulate(&mut plant, &c_road, rate, &recording, &mut |_| {}).expect("simulate");
    eprintln!(
        "double wishbone ISO C 25 s, simulate's default: {:?}, {:.3} s wall ({:.1} x real time)",
        once.statistics,
        once.wall_time_s,
        25.0 / once.wall_time_s
    );
    group.bench_function("iso_c_25s_simulate_default", |b| {
        b.iter(|| simulate(&mut plant, black_box(&c_road), rate, &recording, &mut |_| {}).expect("simulate"))
    });
    let mut pair = || pair_at_defaults(&mut plant, &mut recovery, &gains, &d_road, rate);
    let once = pair();
    eprintln!(
        "double wishbone pair ISO D 156 s: {:?}, {:.3} s wall ({:.1} x real time)",
        once.statistics,
        once.wall_time_s,
        156.0 / once.wall_time_s
    );
    group.measurement_time(std::time::Duration::from_secs(40));
    group.bench_function("pair_iso_d_156s_command_default", |b| b.iter(&mut pair));
    let tight = sampled_tolerances();
    let short = &cd_road[..5121];
    let recorded = simulate(&mut plant, short, rate, &tight, &mut |_| {}).expect("simulate");
    let accelerations = recorded.interleaved(&plant.sensor_names()).expect("sensors");
    let default = tight.collocation(SAMPLED_STEPS_PER_SAMPLE, true);
    let mut offline =
        || recover(&mut recovery, &gains, &accelerations, rate, Formulation::Sampled, &default, &mut |_| {}).expect("recover");
    let once = offline();
    let error = max_road_error(&once, short);
    eprintln!(
        "double wishbone sampled C-D 10 s, recover's default: {:?}, {:.3} s wall ({:.1} x real time), max error {error:.2e} m",
        once.statistics,
        once.wall_time_s,
        10.0 / once.wall_time_s
    );
    group.bench_function("sampled_command_default_c-d_10s", |b| b.iter(&mut offline));
    group.finish();
}

criterion_group!(benches, multibody, double_wishbone);
criterion_main!(benches);
