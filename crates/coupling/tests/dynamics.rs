//! Dynamics against independent references.

mod common;

use common::{energy_drift, run_mechanism as simulate, run_minimal};
use roadrec_coupling::integrate::{Method, SolverConfig};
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
/// of lightly damped response. Tolerance 2e-6, i.e. 200 rtol. Velocities are held to the same
/// absolute tolerance as positions here (scale 1 instead of the default 100 1/s, with which the
/// differences are 1.5e-6 and 2.3e-6): this checks the model, not the integrator's economy.
#[test]
fn quarter_car_urdf_matches_linear_quarter_car_response() {
    let rate = 512.0;
    let road = bump(1024, rate);
    let m = Mechanism::assemble(&parse(models::QUARTER_CAR, "q").unwrap()).unwrap();
    for method in [Method::Bdf, Method::Esdirk34] {
        let config = SolverConfig { method, rtol: 1e-8, atol: 1e-10, velocity_atol_scale_per_s: 1.0, ..Default::default() };
        let rec = simulate(&m, &road, rate, &config);
        let ss = roadrec_linear::models::QuarterCarParams::default().model().unwrap().state_space();
        let linear = roadrec_linear::recovery::simulate(&ss, &road, 1, rate, roadrec_signal::Hold::Linear).unwrap();
        for channel in 0..2 {
            let a: Vec<f64> = rec.accelerations_mps2.iter().map(|a| a[channel]).collect();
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

/// The check: linearised frequencies (which include the stiffness of the preloaded
/// constraint forces) agree with a free-decay fit of the nonlinear model's own response to
/// better than 0.5 %. Excitation: a 1 mm road step; fit (matrix pencil) of the body and wheel
/// heights from 0.05 s on, at rtol 1e-9. The frequency compared is |s| / 2 pi of the fitted pole
/// nearest each linearised body and wheel pole.
#[test]
fn linearised_modes_match_free_decay_fit() {
    use roadrec_multibody::decay::fit_poles;
    use roadrec_multibody::statics::{Problem, equilibrium, linearise};
    let rate = 512.0;
    for (text, name) in [(models::DOUBLE_WISHBONE, "double_wishbone"), (models::MACPHERSON, "macpherson")] {
        let m = Mechanism::assemble(&parse(text, name).unwrap()).unwrap();
        let s = equilibrium(&m, 0.0).unwrap();
        let lin = linearise(&m, &Problem::default(), &s).unwrap();
        let linear = roadrec_linear::modal::modes(&lin.state_matrix).unwrap();
        let road: Vec<f64> = (0..(4.0 * rate) as usize).map(|k| if k == 0 { 0.0 } else { 0.001 }).collect();
        let rec = simulate(&m, &road, rate, &SolverConfig { rtol: 1e-9, atol: 1e-12, ..Default::default() });
        let skip = (0.05 * rate) as usize;
        for (mode, channel, samples, rank) in [(0usize, 0usize, 2048usize, 3usize), (1, 1, 200, 5)] {
            let y: Vec<f64> = rec.heights_m.iter().map(|h| h[channel]).skip(skip).take(samples).collect();
            let poles = fit_poles(&y, 1.0 / rate, rank);
            let want = linear[mode].eigenvalue;
            let best = poles.iter().min_by(|a, b| (*a - want).norm().total_cmp(&(*b - want).norm())).copied().unwrap();
            let (f_fit, f_lin) = (best.norm() / (2.0 * std::f64::consts::PI), linear[mode].frequency_hz);
            eprintln!(
                "{name} mode {mode}: linearised {f_lin:.5} Hz zeta {:.4}, free decay {f_fit:.5} Hz zeta {:.4}",
                linear[mode].damping_ratio,
                -best.re / best.norm()
            );
            assert!((f_fit / f_lin - 1.0).abs() < 5e-3, "{name} mode {mode}: fit {f_fit} vs linearised {f_lin}");
        }
    }
}

/// Energy balance with damping off: after a 10 mm road step (the road does work only during
/// the first sample), the total mechanical energy stays constant. Measured drift over 2 s at
/// rtol 1e-9: 2e-8 (double wishbone), 1.7e-8 (MacPherson), 1.2e-7 (quarter car) of the energy
/// the step put in. Tolerance 1e-5: integrator error plus the little Baumgarte dissipates.
#[test]
fn energy_is_conserved_without_damping() {
    let rate = 512.0;
    for text in [models::DOUBLE_WISHBONE, models::MACPHERSON, models::QUARTER_CAR] {
        let m = Mechanism::assemble(&parse(text, "e").unwrap()).unwrap().without_damping();
        let road: Vec<f64> = (0..(2.0 * rate) as usize).map(|k| if k == 0 { 0.0 } else { 0.01 }).collect();
        let rec = simulate(&m, &road, rate, &SolverConfig { rtol: 1e-9, atol: 1e-12, ..Default::default() });
        let (input, drift) = energy_drift(&rec);
        eprintln!("{}: energy input {input:.4e} J, drift {drift:.3e} J ({:.2e} relative)", m.name, drift / input);
        assert!(drift < 1e-5 * input, "{}: drift {drift} J of {input} J", m.name);
    }
}

/// The minimal-coordinate form ([`roadrec_coupling::plant::MinimalPlant`]) against independent
/// references:
/// - the URDF quarter car against the exact linear quarter car, as in
///   `quarter_car_urdf_matches_linear_quarter_car_response` (tolerance 2e-6 relative RMS, 200
///   rtol; measured 1.2e-7);
/// - the MacPherson and double-wishbone corners over the bump against their maximal form (index-1
///   with Baumgarte terms: different equations, the same mechanics), both by BDF at rtol 1e-11:
///   they agree to 1e-8 relative RMS per channel (measured 2.8e-10 on the MacPherson body; the
///   tolerance is the accumulated local error of two tight runs with margin);
/// - at `simulate`'s settings (Radau, rtol = atol = 1e-8) the minimal form is within twice the
///   maximal form's error of that reference (its error norm averages over 14 states, not 52, so
///   the same tolerances hold it tighter);
/// - energy is held without damping as in `energy_is_conserved_without_damping` (1e-5 of the
///   input), the constraints to the position tolerance (1e-11) at every sample.
#[test]
fn minimal_coordinates_match_the_references() {
    let rate = 512.0;
    let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    let relative = |a: &[[f64; 2]], b: &[[f64; 2]], channel: usize| {
        let diff: Vec<f64> = a.iter().zip(b).map(|(x, y)| x[channel] - y[channel]).collect();
        rms(&diff) / rms(&b.iter().map(|y| y[channel]).collect::<Vec<_>>())
    };
    let road = bump(1024, rate);
    let config = SolverConfig { rtol: 1e-8, atol: 1e-10, velocity_atol_scale_per_s: 1.0, ..Default::default() };
    let q = Mechanism::assemble(&parse(models::QUARTER_CAR, "q").unwrap()).unwrap();
    let rec = run_minimal(&q, &road, rate, &config);
    let ss = roadrec_linear::models::QuarterCarParams::default().model().unwrap().state_space();
    let linear = roadrec_linear::recovery::simulate(&ss, &road, 1, rate, roadrec_signal::Hold::Linear).unwrap();
    let exact: Vec<[f64; 2]> = linear.outputs.chunks_exact(2).map(|o| [o[0], o[1]]).collect();
    for channel in 0..2 {
        let e = relative(&rec.accelerations_mps2, &exact, channel);
        eprintln!("quarter car, channel {channel}: {e:.2e} against the exact linear model");
        assert!(e < 2e-6, "quarter car channel {channel}: {e:e}");
    }
    let tight = SolverConfig { method: Method::Bdf, rtol: 1e-11, atol: 1e-12, velocity_atol_scale_per_s: 1.0, ..Default::default() };
    // simulate's defaults for a corner: rtol = atol = 1e-8, velocities at atol, Radau at one
    // error-controlled step per 512 Hz sample
    let default = SolverConfig { rtol: 1e-8, atol: 1e-8, velocity_atol_scale_per_s: 1.0, ..Default::default() }
        .collocation(roadrec_coupling::cosim::RECORDING_STEPS_PER_SAMPLE, true);
    for text in [models::MACPHERSON, models::DOUBLE_WISHBONE] {
        let m = Mechanism::assemble(&parse(text, "m").unwrap()).unwrap();
        let reference = simulate(&m, &road, rate, &tight);
        let tight_minimal = run_minimal(&m, &road, rate, &tight);
        let (minimal, maximal) = (run_minimal(&m, &road, rate, &default), simulate(&m, &road, rate, &default));
        for channel in 0..2 {
            let agreement = relative(&tight_minimal.accelerations_mps2, &reference.accelerations_mps2, channel);
            let (e_min, e_max) = (
                relative(&minimal.accelerations_mps2, &reference.accelerations_mps2, channel),
                relative(&maximal.accelerations_mps2, &reference.accelerations_mps2, channel),
            );
            eprintln!(
                "{}, channel {channel}: the two forms at rtol 1e-11 {agreement:.2e}; at the defaults minimal {e_min:.2e}, maximal {e_max:.2e}",
                m.name
            );
            assert!(agreement < 1e-8, "{} channel {channel}: {agreement:e}", m.name);
            assert!(e_min < 2.0 * e_max, "{} channel {channel}: {e_min:e} against {e_max:e}", m.name);
        }
        eprintln!("{}: minimal {:?}; maximal {:?}", m.name, minimal.statistics, maximal.statistics);
        assert!(minimal.max_constraint_residual < 1e-11, "{}: {}", m.name, minimal.max_constraint_residual);
        let m = m.without_damping();
        let step: Vec<f64> = (0..(2.0 * rate) as usize).map(|k| if k == 0 { 0.0 } else { 0.01 }).collect();
        let rec = run_minimal(&m, &step, rate, &SolverConfig { rtol: 1e-9, atol: 1e-12, ..Default::default() });
        let (input, drift) = energy_drift(&rec);
        eprintln!("{}: energy input {input:.4e} J, drift {drift:.3e} J ({:.2e} relative)", m.name, drift / input);
        assert!(drift < 1e-5 * input, "{}: drift {drift} J of {input} J", m.name);
    }
}
