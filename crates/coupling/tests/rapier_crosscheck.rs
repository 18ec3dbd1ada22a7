//! Cross-check of the mechanisms with rapier3d (f64), an independent rigid-body engine
//! (`roadrec_coupling::rapier`: the parsed model rebuilt in rapier, roadrec's force laws). Rapier's
//! fixed-step, soft-constraint solver has no error control: it runs at 1/8192 s.

mod common;

use roadrec_coupling::integrate::SolverConfig;
use roadrec_coupling::rapier::{build, run};
use roadrec_multibody::{Mechanism, models, parse};

/// Equilibrium and a 1-cos bump (50 mm, 0.5 m, 10 m/s, from 1 m) of both corners in rapier
/// against roadrec's BDF at rtol 1e-8. Equilibrium: rapier started at design (roadrec's static
/// equilibrium for these files) stays there within 0.5 mm (measured 7e-7 m double wishbone,
/// 7.5e-5 m MacPherson). Bump: wheel-centre and body height trajectories agree to 2 % RMS of
/// their excursion (measured 0.26 / 0.70 % and 0.34 / 0.87 %): rapier's soft impulse loop
/// closure (anchor error ~1e-4 m at default settings) and its first-order fixed-step
/// integration set that limit, not roadrec's tolerance.
#[test]
fn rapier_agrees_on_equilibrium_and_bump_response() {
    let rate = 512.0;
    let road: Vec<f64> = (0..512)
        .map(|k| {
            let s = 10.0 * k as f64 / rate - 1.0;
            if (0.0..=0.5).contains(&s) { 0.025 * (1.0 - (2.0 * std::f64::consts::PI * s / 0.5).cos()) } else { 0.0 }
        })
        .collect();
    let heights = |m: &Mechanism, configurations: Vec<roadrec_multibody::Configuration>| -> Vec<(f64, f64)> {
        let (body_group, wheel) = roadrec_multibody::kinematics::corner(m).unwrap();
        configurations.iter().map(|c| (m.point(c, &wheel).z, c.position_m[body_group - 1].z)).collect()
    };
    for text in [models::DOUBLE_WISHBONE, models::MACPHERSON] {
        let d = parse(text, "model").unwrap();
        let m = Mechanism::assemble(&d).unwrap();
        let mut world = build(&d, &m).unwrap();
        let flat = vec![0.0; 256];
        let settled = heights(&m, run(&m, &mut world, &flat, rate, 16));
        let design_wheel = settled[0].0;
        let drift = settled.iter().map(|(w, _)| (w - design_wheel).abs()).fold(0.0, f64::max);
        let mut world2 = build(&d, &m).unwrap();
        let rapier = heights(&m, run(&m, &mut world2, &road, rate, 16));
        let ours = common::run_mechanism(&m, &road, rate, &SolverConfig { rtol: 1e-8, atol: 1e-9, ..Default::default() });
        let (body_index, wheel_index) = (0, 1);
        let compare = |index: usize, pick: &dyn Fn(&(f64, f64)) -> f64| {
            let a: Vec<f64> = ours.heights_m.iter().map(|h| h[index]).collect();
            let b: Vec<f64> = rapier.iter().map(pick).collect();
            let excursion = a.iter().map(|x| (x - a[0]).abs()).fold(0.0, f64::max);
            let rms = (a.iter().zip(&b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
            (rms / excursion, excursion)
        };
        let (wheel_error, wheel_excursion) = compare(wheel_index, &|p| p.0);
        let (body_error, body_excursion) = compare(body_index, &|p| p.1);
        eprintln!(
            "{}: rapier equilibrium drift {drift:.2e} m; bump: wheel RMS diff {:.2} % of {wheel_excursion:.4} m, body {:.2} % of {body_excursion:.4} m",
            m.name,
            100.0 * wheel_error,
            100.0 * body_error
        );
        assert!(drift < 5e-4, "{}: rapier drifts {drift} m from equilibrium", m.name);
        assert!(wheel_error < 0.02 && body_error < 0.02, "{}: wheel {wheel_error}, body {body_error}", m.name);
    }
}
