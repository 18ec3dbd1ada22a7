//! A MacPherson test corner and an identical MacPherson recovery corner co-simulated through
//! the controller ODE in one stiff BDF integration (diffsol), over 3 s of ISO C; prints the
//! recovered road's error and the solver statistics.
//!
//! `cargo run --release --example macpherson_cosim`

use roadrec::coupling::Measurement;
use roadrec::coupling::cosim::{Formulation, cosim};
use roadrec::coupling::integrate::SolverConfig;
use roadrec::coupling::plant::MechanismPlant;
use roadrec::linear::recovery::Gains;
use roadrec::multibody::{Mechanism, models, parse};
use roadrec::road::iso8608::{IsoRoad, RoadClass};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (speed_mps, rate_hz) = (10.0, 512.0);
    let road = IsoRoad::for_class(RoadClass::parse("C")?, 1).generate(30.0, speed_mps / rate_hz)?.on_time_grid(speed_mps, rate_hz)?;
    let corner = Mechanism::assemble(&parse(models::MACPHERSON, "models/macpherson.urdf")?)?;
    let (mut test, mut recovery) = (MechanismPlant::new(&corner)?, MechanismPlant::new(&corner)?);
    let run = cosim(
        &mut test,
        &mut recovery,
        &Gains::thesis_quarter_car(),
        &road.elevation_m,
        rate_hz,
        Formulation::Ode,
        &Measurement::default(),
        &SolverConfig::default(),
        &mut |_| {},
    )?;
    // the records are named channels: the true road and the recovered one
    let (truth, recovered) = (run.require("road_true_m")?, run.require("road_m")?);
    let error = truth.iter().zip(&recovered).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    println!("max error {:.4} mm over {} samples", 1e3 * error, truth.len());
    println!("{:#?}", run.statistics);
    println!("wall time {:.3} s ({:.1} x real time)", run.wall_time_s, (truth.len() - 1) as f64 / rate_hz / run.wall_time_s);
    if error > 1e-5 {
        return Err(format!("max error {error} m: expected below 0.01 mm for identical corners").into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn runs() {
        super::main().unwrap();
    }
}
