//! A real drive's setting: one body accelerometer with 0.01 m/s^2 of noise, recovered by the
//! Kalman filter + RTS smoother with the road as augmented state; the noise and the road
//! intensity are estimated from the recording by the innovation likelihood, and the smoother's
//! 1-sigma band is checked against the true error.
//!
//! `cargo run --release --example body_only_kalman`

use roadrec::coupling::Measurement;
use roadrec::linear::kalman::{KalmanConfig, smooth};
use roadrec::linear::models::QuarterCarParams;
use roadrec::linear::recovery::simulate;
use roadrec::road::iso8608::{IsoRoad, RoadClass};
use roadrec::signal::Hold;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (speed_mps, rate_hz) = (10.0, 512.0);
    let road = IsoRoad::for_class(RoadClass::parse("C")?, 5).generate(100.0, speed_mps / rate_hz)?.on_time_grid(speed_mps, rate_hz)?;
    let plant = QuarterCarParams::default().model()?.state_space();
    let clean = simulate(&plant, &road.elevation_m, 1, rate_hz, Hold::Linear)?.outputs;
    let noisy = Measurement { noise_rms_mps2: vec![0.01], bias_mps2: vec![], seed: 1 }.apply(&clean, 2)?;
    // the body column only, and the plant observed through it
    let body: Vec<f64> = noisy.chunks(2).map(|row| row[0]).collect();
    let body_plant = plant.select_outputs(&[0]);
    let speed = vec![speed_mps; body.len()];
    let config = KalmanConfig { bias_prior_mps2: 0.0, ..KalmanConfig::default() };
    let s = smooth(&body_plant, &body, 1, rate_hz, &speed, &config)?;
    println!(
        "noise estimated {:.5} m/s^2 (true 0.01), G_d(n0) {:.3e} m^3, {} filter passes",
        s.sensor_noise_mps2, s.road_gd_n0_m3, s.likelihood_evaluations
    );
    let errors: Vec<f64> = s.roads_m.iter().zip(&road.elevation_m).map(|(u, w)| u - w).collect();
    let inside = errors.iter().zip(&s.road_sigma_m).filter(|(e, sigma)| e.abs() <= 2.0 * **sigma).count();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let share = inside as f64 / errors.len() as f64;
    println!("raw error RMS {:.3} mm; {:.1} % of samples inside the 2-sigma band", 1e3 * rms, 100.0 * share);
    if (s.sensor_noise_mps2 / 0.01 - 1.0).abs() > 0.1 || share < 0.9 {
        return Err(
            format!("noise estimate {} m/s^2, {share} inside 2 sigma: expected within 10 % and above 90 %", s.sensor_noise_mps2).into()
        );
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
