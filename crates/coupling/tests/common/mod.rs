//! Shared test helpers: a mechanism run through the coupling driver, with the multibody
//! quantities the tests compare (sensor heights, energy) recovered from the recorded states.

#![allow(dead_code)]

use roadrec_coupling::cosim::simulate;
use roadrec_coupling::integrate::{Run, SolverConfig, Statistics};
use roadrec_coupling::plant::{MechanismPlant, MinimalPlant};
use roadrec_multibody::Mechanism;
use roadrec_multibody::dynamics::Dynamics;

/// What a mechanism run gives per sample (body then wheel).
pub struct Sim {
    pub accelerations_mps2: Vec<[f64; 2]>,
    pub heights_m: Vec<[f64; 2]>,
    pub energy_j: Vec<f64>,
    pub max_constraint_residual: f64,
    pub statistics: Statistics,
}

pub fn run_mechanism(m: &Mechanism, road: &[f64], rate_hz: f64, config: &SolverConfig) -> Sim {
    let mut plant = MechanismPlant::new(m).unwrap();
    let run = simulate(&mut plant, road, rate_hz, config, &mut |_| {}).unwrap();
    collect(m, &run, |state, full| full.copy_from_slice(state))
}

/// [`run_mechanism`] in minimal coordinates ([`MinimalPlant`]): heights and energy from the
/// maximal states of the recorded minimal ones.
pub fn run_minimal(m: &Mechanism, road: &[f64], rate_hz: f64, config: &SolverConfig) -> Sim {
    let mut plant = MinimalPlant::new(m).unwrap();
    let run = simulate(&mut plant, road, rate_hz, config, &mut |_| {}).unwrap();
    collect(m, &run, |state, full| plant.minimal().full_state(state, full))
}

/// The run's accelerations, residuals and statistics, and the heights and energy of the maximal
/// states `full_state` gives for each recorded state.
fn collect(m: &Mechanism, run: &Run, mut full_state: impl FnMut(&[f64], &mut [f64])) -> Sim {
    let dynamics = Dynamics::with_sensors(m, &["body", "wheel"]).unwrap();
    let mut sim = Sim {
        accelerations_mps2: Vec::new(),
        heights_m: Vec::new(),
        energy_j: Vec::new(),
        max_constraint_residual: 0.0,
        statistics: run.statistics,
    };
    let at = |name: &str| run.require_index(name).unwrap();
    let (body, wheel, road, residual) = (at("body_acc_mps2"), at("wheel_acc_mps2"), at("road_m"), at("constraint_residual"));
    let mut full = vec![0.0; dynamics.states()];
    for row in run.rows() {
        full_state(&row[run.states_start()..], &mut full);
        let mut h = [0.0; 2];
        dynamics.sensor_heights(&full, &mut h);
        sim.accelerations_mps2.push([row[body], row[wheel]]);
        sim.heights_m.push(h);
        sim.energy_j.push(dynamics.energy(&full, row[road]));
        sim.max_constraint_residual = sim.max_constraint_residual.max(row[residual]);
    }
    sim
}

/// The energy a run's first sample put in (its road step) and the largest change after, J.
pub fn energy_drift(sim: &Sim) -> (f64, f64) {
    let after = &sim.energy_j[1..];
    let input = (after[0] - sim.energy_j[0]).abs();
    (input, after.iter().map(|e| (e - after[0]).abs()).fold(0.0, f64::max))
}
