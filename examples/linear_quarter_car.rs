//! A linear quarter-car recovery (thesis section 6.2.1): an ISO 8608 D-E road, the quarter car
//! of thesis Table 4.1 driven over it (exact, road held linearly between samples), and the road
//! recovered from its body and wheel accelerations with the thesis gains (eq. 4.9, exactly
//! discretised); errors raw and after the 0.1 Hz zero-phase high pass.
//!
//! `cargo run --release --example linear_quarter_car`

use roadrec::linear::models::QuarterCarParams;
use roadrec::linear::recovery::{Gains, LinearRecovery, simulate};
use roadrec::road::iso8608::{IsoRoad, RoadClass};
use roadrec::signal::Hold;
use roadrec::signal::butterworth::{Pass, digital};
use roadrec::signal::zero_phase::filtfilt_default;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (speed_mps, rate_hz) = (10.0, 512.0);
    // 100 m of ISO D-E, seed 4, on the time grid of a 10 m/s drive
    let road = IsoRoad::for_class(RoadClass::parse("D-E")?, 4).generate(100.0, speed_mps / rate_hz)?.on_time_grid(speed_mps, rate_hz)?;
    let plant = QuarterCarParams::default().model()?.state_space();
    // the "measured" accelerations, row-major [body, wheel] per sample
    let measured = simulate(&plant, &road.elevation_m, 1, rate_hz, Hold::Linear)?.outputs;
    let recovery = LinearRecovery::new(&plant, &Gains::thesis_quarter_car(), rate_hz, Hold::Linear)?;
    let mut recovered = Vec::new();
    recovery.recover_into(&measured, 2, &mut recovered)?;
    let max_abs = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    println!("poles of the recovery system (rad/s): {:?}", recovery.system.poles());
    println!("max error: {:.4} mm", 1e3 * max_abs(&recovered, &road.elevation_m));
    let highpass = digital(9, 0.1, rate_hz, Pass::High)?;
    let (u, w) = (filtfilt_default(&highpass, &recovered)?, filtfilt_default(&highpass, &road.elevation_m)?);
    let filtered = max_abs(&u, &w);
    println!("max error after the 0.1 Hz high pass: {:.4} mm", 1e3 * filtered);
    // the claim this example makes (thesis section 6.2.1: micrometres on exact data)
    if filtered > 1e-4 {
        return Err(format!("filtered error {filtered} m: expected below 0.1 mm").into());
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
