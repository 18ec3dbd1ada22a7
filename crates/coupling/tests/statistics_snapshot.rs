//! Solver statistics of a short canonical co-simulation, snapshotted with insta: an extra
//! Jacobian, factorisation, step or right-hand-side evaluation (a change in the driver, the
//! memoised plant evaluations or the controller) changes a count and fails this test
//! deterministically. The canonical run: the thesis's quarter car as test and recovery model,
//! thesis gains, a 1-cos bump (20 mm, 0.5 m at 10 m/s) over 0.5 s at 512 Hz, BDF at rtol 1e-6,
//! stopping at every sample, ODE and high-gain DAE formulations. Review a deliberate change with
//! `cargo insta review` (or `INSTA_UPDATE=always`) and say why in the commit.

use roadrec_coupling::Measurement;
use roadrec_coupling::cosim::{Formulation, cosim};
use roadrec_coupling::integrate::SolverConfig;
use roadrec_coupling::plant::LinearPlant;
use roadrec_linear::models::QuarterCarParams;
use roadrec_linear::recovery::Gains;

fn canonical(formulation: Formulation) -> roadrec_coupling::integrate::Statistics {
    let model = QuarterCarParams::default().model().unwrap();
    let (mut test, mut recovery) = (LinearPlant::new(&model), LinearPlant::new(&model));
    let rate = 512.0;
    let road: Vec<f64> = (0..257)
        .map(|k| {
            let s = 10.0 * k as f64 / rate - 1.0;
            if (0.0..=0.5).contains(&s) { 0.01 * (1.0 - (2.0 * std::f64::consts::PI * s / 0.5).cos()) } else { 0.0 }
        })
        .collect();
    let run = cosim(
        &mut test,
        &mut recovery,
        &Gains::thesis_quarter_car(),
        &road,
        rate,
        formulation,
        &Measurement::default(),
        &SolverConfig::default(),
        &mut |_| {},
    )
    .unwrap();
    // the run must also be right, not only cheap: identical linear models recover the road
    let error =
        run.channel("road_true_m").unwrap().iter().zip(run.channel("road_m").unwrap()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(error < 1e-5, "{formulation:?}: max error {error} m");
    run.statistics
}

#[test]
fn canonical_cosimulation_statistics() {
    insta::assert_json_snapshot!("quarter_car_pair_ode", canonical(Formulation::Ode));
    insta::assert_json_snapshot!("quarter_car_pair_dae", canonical(Formulation::HighGainDae));
}
