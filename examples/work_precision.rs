//! Integrator work against precision: the MacPherson corner over 1 s of ISO C with BDF,
//! ESDIRK34 and TR-BDF2 at tolerances 1e-4 to 1e-7, against a BDF reference at 1e-10; prints
//! the largest body-acceleration difference, the steps and the wall time of each.
//!
//! `cargo run --release --example work_precision`

use roadrec::coupling::cosim::simulate;
use roadrec::coupling::integrate::{Method, SolverConfig};
use roadrec::coupling::plant::MechanismPlant;
use roadrec::multibody::{Mechanism, models, parse};
use roadrec::road::iso8608::{IsoRoad, RoadClass};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (speed_mps, rate_hz) = (10.0, 512.0);
    let road = IsoRoad::for_class(RoadClass::parse("C")?, 3).generate(10.0, speed_mps / rate_hz)?.on_time_grid(speed_mps, rate_hz)?;
    let corner = Mechanism::assemble(&parse(models::MACPHERSON, "models/macpherson.urdf")?)?;
    let mut plant = MechanismPlant::new(&corner)?;
    // velocities held to the position tolerance (scale 1 1/s, as `roadrec simulate` does): the
    // accelerations are the product, and velocity errors feed them through the damper
    let at = |method, rtol: f64| SolverConfig { method, rtol, atol: rtol, velocity_atol_scale_per_s: 1.0, ..SolverConfig::default() };
    let reference = simulate(&mut plant, &road.elevation_m, rate_hz, &at(Method::Bdf, 1e-10), &mut |_| {})?;
    let body_reference = reference.require("body_acc_mps2")?;
    println!("method    rtol   max body-acc diff (m/s^2)  steps  wall s");
    for method in [Method::Bdf, Method::Esdirk34, Method::TrBdf2] {
        let mut first_and_last = Vec::new();
        for rtol in [1e-4, 1e-5, 1e-6, 1e-7] {
            let run = simulate(&mut plant, &road.elevation_m, rate_hz, &at(method, rtol), &mut |_| {})?;
            let diff = run.require("body_acc_mps2")?.iter().zip(&body_reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let name = format!("{method:?}");
            println!("{name:<9} {rtol:.0e}  {diff:.3e}  {:>6}  {:.3}", run.statistics.number_of_steps, run.wall_time_s);
            first_and_last.push(diff);
        }
        // each method converges: a thousandfold tighter tolerance, at least tenfold closer
        if first_and_last[3] * 10.0 > first_and_last[0] {
            return Err(format!("{method:?} does not converge: {first_and_last:?}").into());
        }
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
