use super::*;
use crate::cosim::{cosim, simulate};
use crate::plant::LinearPlant;

fn quarter_car() -> roadrec_linear::models::VehicleModel {
    roadrec_linear::models::QuarterCarParams::default().model().unwrap()
}

/// 1 s of a 3 Hz sine plus a 40 Hz ripple at 512 Hz (kinks at every sample, as a real road).
fn road() -> Vec<f64> {
    (0..513)
        .map(|k| {
            let t = k as f64 / 512.0;
            0.01 * (2.0 * std::f64::consts::PI * 3.0 * t).sin() + 0.001 * (2.0 * std::f64::consts::PI * 40.0 * t).sin()
        })
        .collect()
}

#[test]
fn solving_the_problem_is_simulate_bit_for_bit() {
    let model = quarter_car();
    let config = SolverConfig { rtol: 1e-8, atol: 1e-8, ..SolverConfig::default() };
    let expected = simulate(&mut LinearPlant::new(&model), &road(), 512.0, &config, &mut |_| {}).unwrap();
    let mut problem = Problem::simulation(Box::new(LinearPlant::new(&model)), road(), 512.0).unwrap();
    let run = problem.solve(&config, &mut |_| {}).unwrap();
    assert_eq!(run.record, expected.record);
    assert_eq!(run.statistics, expected.statistics);
    assert_eq!(problem.channels(), expected.channels);
    assert_eq!(problem.mass_diagonal(), vec![1.0; 4]);
}

/// The problem's `f`, initial state and output map integrated by a classical Runge-Kutta
/// scheme (an integrator independent of diffsol, 16 steps per sample, each inside one sample
/// interval so the held road is smooth over it) give the records roadrec's BDF gives at
/// rtol = atol = 1e-12 (velocities at atol): the two are the same problem. RK4's error at
/// h = 1/8192 s on the 1-10 Hz modes is about (omega h)^4 / 120 ~ 3e-11; measured 3.8e-11 of
/// the largest body acceleration, bound 1e-9 (at rtol 1e-10 BDF's own error is 6.5e-7).
#[test]
fn an_outside_integrator_on_the_problem_meets_the_reference() {
    let model = quarter_car();
    let mut problem = Problem::simulation(Box::new(LinearPlant::new(&model)), road(), 512.0).unwrap();
    let reference = problem
        .solve(&SolverConfig { rtol: 1e-12, atol: 1e-12, velocity_atol_scale_per_s: 1.0, ..SolverConfig::default() }, &mut |_| {})
        .unwrap();
    let n = problem.states();
    let width = problem.channels().len();
    let mut y = problem.initial();
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut out = vec![0.0; width];
    let steps = 16;
    let h = 1.0 / 512.0 / steps as f64;
    let mut worst = 0.0_f64;
    let body = reference.column(0);
    let scale = body.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    for k in 0..problem.samples() {
        let t0 = k as f64 / 512.0;
        if k > 0 {
            for i in 0..steps {
                let t = (k - 1) as f64 / 512.0 + i as f64 * h;
                problem.rhs(t, &y, &mut k1).unwrap();
                tmp.iter_mut().enumerate().for_each(|(j, v)| *v = y[j] + 0.5 * h * k1[j]);
                problem.rhs(t + 0.5 * h, &tmp, &mut k2).unwrap();
                tmp.iter_mut().enumerate().for_each(|(j, v)| *v = y[j] + 0.5 * h * k2[j]);
                problem.rhs(t + 0.5 * h, &tmp, &mut k3).unwrap();
                tmp.iter_mut().enumerate().for_each(|(j, v)| *v = y[j] + h * k3[j]);
                problem.rhs(t + h, &tmp, &mut k4).unwrap();
                for j in 0..n {
                    y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
                }
            }
        }
        problem.output(t0, &y, &mut out).unwrap();
        // the body acceleration, the first channel
        worst = worst.max((out[0] - body[k]).abs());
    }
    assert!(worst < 1e-9 * scale, "worst body acceleration difference {worst:e} of {scale:e}");
    assert_eq!(problem.counts().rhs_evaluations, 4 * steps * (problem.samples() - 1));
}

/// For a linear plant `f = A x + B w(t)`, so the central-difference Jacobian is `A` up to
/// round-off (about 1e-16 |f| / h ~ 1e-11 of the largest entry).
#[test]
fn the_jacobian_of_a_linear_plant_is_its_state_matrix() {
    let model = quarter_car();
    let plant = LinearPlant::new(&model);
    let a = plant.linearised().unwrap().a;
    let mut problem = Problem::simulation(Box::new(plant), road(), 512.0).unwrap();
    let y: Vec<f64> = problem.initial().iter().enumerate().map(|(k, v)| v + 0.01 * (k as f64 + 1.0)).collect();
    let n = y.len();
    let mut jacobian = vec![0.0; n * n];
    problem.jacobian(0.1, &y, &mut jacobian).unwrap();
    let largest = a.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    for c in 0..n {
        for r in 0..n {
            assert!((jacobian[c * n + r] - a[(r, c)]).abs() < 1e-9 * largest, "({r}, {c}): {} vs {}", jacobian[c * n + r], a[(r, c)]);
        }
    }
    assert_eq!(problem.counts(), Counts { rhs_evaluations: 0, jacobian_evaluations: 1, rhs_evaluations_in_jacobians: 2 * n });
}

#[test]
fn the_pair_is_cosim_with_its_block_structure_and_its_algebraic_inputs() {
    let model = quarter_car();
    let gains = Gains::thesis_quarter_car();
    let config = SolverConfig::default();
    let expected = cosim(
        &mut LinearPlant::new(&model),
        &mut LinearPlant::new(&model),
        &gains,
        &road(),
        512.0,
        Formulation::Ode,
        &Measurement::default(),
        &config,
        &mut |_| {},
    )
    .unwrap();
    let pair = |formulation| {
        Problem::cosimulation(
            Box::new(LinearPlant::new(&model)),
            Box::new(LinearPlant::new(&model)),
            gains.clone(),
            &road(),
            512.0,
            formulation,
            &Measurement::default(),
        )
        .unwrap()
    };
    let mut problem = pair(Formulation::Ode);
    assert_eq!(problem.solve(&config, &mut |_| {}).unwrap().record, expected.record);
    assert_eq!(problem.states(), 9);
    assert_eq!(problem.state_names().last().map(String::as_str), Some("road_m"));
    assert_eq!(problem.mass_diagonal(), vec![1.0; 9]);
    let y = problem.initial();
    let mut jacobian = vec![0.0; 81];
    problem.jacobian(0.3, &y, &mut jacobian).unwrap();
    // test rows (0..4) do not see recovery states or u (4..9): exactly zero
    for c in 4..9 {
        for r in 0..4 {
            assert_eq!(jacobian[c * 9 + r], 0.0);
        }
    }
    // du/du = -G - H D: the recovery accelerations see u directly through the tire
    let d = LinearPlant::new(&model).linearised().unwrap().d;
    let expected_du = -gains.g_per_s - (0..2).map(|j| gains.h_per_s[(0, j)] * d[(j, 0)]).sum::<f64>();
    assert!((jacobian[8 * 9 + 8] - expected_du).abs() < 1e-9 * expected_du.abs(), "{} vs {expected_du}", jacobian[8 * 9 + 8]);
    let mut dae = pair(Formulation::HighGainDae);
    let mut mass = vec![1.0; 9];
    mass[8] = 0.0;
    assert_eq!(dae.mass_diagonal(), mass);
}

#[test]
fn arrays_of_the_wrong_size_are_refused_with_the_size_needed() {
    let mut problem = Problem::simulation(Box::new(LinearPlant::new(&quarter_car())), road(), 512.0).unwrap();
    let mut dy = vec![0.0; 4];
    let e = problem.rhs(0.0, &[0.0; 3], &mut dy).unwrap_err();
    assert_eq!(e.to_string(), "y: 3 values, the problem needs 4");
    let e = problem.jacobian(0.0, &[0.0; 4], &mut [0.0; 4]).unwrap_err();
    assert_eq!(e.to_string(), "jacobian: 4 values, the problem needs 16");
    assert!(problem.rhs(f64::NAN, &[0.0; 4], &mut dy).is_err());
    assert!(Problem::simulation(Box::new(LinearPlant::new(&quarter_car())), road(), 0.0).is_err());
    assert_eq!(problem.counts().rhs_evaluations, 0);
}
