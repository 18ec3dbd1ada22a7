//! Shared test helpers: a mechanism run through the coupling driver, with the multibody
//! quantities the tests compare (sensor heights, energy) recovered from the recorded states.

#![allow(dead_code)]

use roadrec_coupling::cosim::simulate;
use roadrec_coupling::integrate::{SolverConfig, Statistics};
use roadrec_coupling::plant::MechanismPlant;
use roadrec_multibody::Mechanism;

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
    let mut sim = Sim {
        accelerations_mps2: Vec::new(),
        heights_m: Vec::new(),
        energy_j: Vec::new(),
        max_constraint_residual: 0.0,
        statistics: run.statistics,
    };
    let at = |name: &str| run.require_index(name).unwrap();
    let (body, wheel, road, residual) = (at("body_acc_mps2"), at("wheel_acc_mps2"), at("road_m"), at("constraint_residual"));
    for row in run.rows() {
        let state = &row[run.states_start()..];
        let mut h = [0.0; 2];
        plant.dynamics().sensor_heights(state, &mut h);
        sim.accelerations_mps2.push([row[body], row[wheel]]);
        sim.heights_m.push(h);
        sim.energy_j.push(plant.dynamics().energy(state, row[road]));
        sim.max_constraint_residual = sim.max_constraint_residual.max(row[residual]);
    }
    sim
}
