//! Validating a gain choice on the linearised MacPherson corner before trusting it: the recovery
//! system's poles (stable? how slow is the drift pair?), its road -> recovered road response
//! across the band the road occupies, then a nonlinear co-simulation that confirms what the
//! linear check predicts.
//!
//! `cargo run --release --example validate_gains`

use roadrec::coupling::Measurement;
use roadrec::coupling::cosim::{Formulation, cosim};
use roadrec::coupling::integrate::SolverConfig;
use roadrec::coupling::plant::{MechanismPlant, Plant};
use roadrec::linear::recovery::{Gains, RecoverySystem};
use roadrec::multibody::{Mechanism, models, parse};
use roadrec::road::iso8608::{IsoRoad, RoadClass};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let corner = Mechanism::assemble(&parse(models::MACPHERSON, "models/macpherson.urdf")?)?;
    let mut plant = MechanismPlant::new(&corner)?;
    let linear = plant.linearised()?;
    let gains = Gains::thesis_quarter_car();
    let system = RecoverySystem::new(&linear, &gains)?;
    let poles = system.poles();
    let stable = poles.iter().all(|p| p.re < 0.0);
    println!("{} poles, stable: {stable}; slowest {:.3e} rad/s, fastest {:.3e} rad/s", poles.len(), poles[0], poles[poles.len() - 1]);
    for f in [0.1, 1.0, 3.0, 10.0, 30.0] {
        let t = system.overall_response(&linear, f)[(0, 0)];
        if (t.norm() - 1.0).abs() > 1e-3 {
            return Err(format!("|T({f} Hz)| = {}: not flat in band", t.norm()).into());
        }
        println!("  |T({f} Hz)| = {:.6}, phase {:+.4} deg", t.norm(), t.arg().to_degrees());
    }
    // the prediction: |T| ~ 1 in band, so the nonlinear pair should recover to micrometres
    let (speed_mps, rate_hz) = (10.0, 512.0);
    let road = IsoRoad::for_class(RoadClass::parse("C")?, 2).generate(20.0, speed_mps / rate_hz)?.on_time_grid(speed_mps, rate_hz)?;
    let mut recovery = MechanismPlant::new(&corner)?;
    let run = cosim(
        &mut plant,
        &mut recovery,
        &gains,
        &road.elevation_m,
        rate_hz,
        Formulation::Ode,
        &Measurement::default(),
        &SolverConfig::default(),
        &mut |_| {},
    )?;
    let (truth, recovered) = (run.require("road_true_m")?, run.require("road_m")?);
    let error = truth.iter().zip(&recovered).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    println!("nonlinear co-simulation over 2 s of ISO C: max error {:.4} mm", 1e3 * error);
    // confirmed when the linear check said stable and flat and the nonlinear run agrees
    if !stable || error > 1e-5 {
        return Err(format!("prediction not confirmed: stable {stable}, nonlinear error {error} m").into());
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
