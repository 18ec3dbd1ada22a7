//! Recovery of exact linear quarter-car responses on ISO 8608 roads (issue target: 0.05 mm max).

use roadrec_linear::models::QuarterCarParams;
use roadrec_linear::recovery::{Gains, LinearRecovery, simulate};
use roadrec_road::iso8608::{IsoRoad, RoadClass};
use roadrec_signal::Hold;

const SPEED_MPS: f64 = 10.0;
const RATE_HZ: f64 = 512.0;

fn errors(class: &str, seed: u64, hold: Hold) -> (f64, f64) {
    let profile = IsoRoad::for_class(RoadClass::parse(class).unwrap(), seed).generate(250.0, SPEED_MPS / RATE_HZ).unwrap();
    let road = profile.on_time_grid(SPEED_MPS, RATE_HZ).unwrap();
    let ss = QuarterCarParams::default().model().unwrap().state_space();
    // the "measurement": the exact response to the piecewise-linear road
    let sim = simulate(&ss, &road.elevation_m, 1, RATE_HZ, Hold::Linear).unwrap();
    let recovery = LinearRecovery::new(&ss, &Gains::thesis_quarter_car(), RATE_HZ, hold).unwrap();
    let mut recovered = Vec::new();
    recovery.recover_into(&sim.outputs, 2, &mut recovered).unwrap();
    let diff: Vec<f64> = recovered.iter().zip(&road.elevation_m).map(|(u, w)| u - w).collect();
    let max = diff.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    let rms = (diff.iter().map(|d| d * d).sum::<f64>() / diff.len() as f64).sqrt();
    (max, rms)
}

/// With the linear hold on both sides the recovery of exact data is limited by how far the
/// true acceleration departs from linear between samples; the target is 0.05 mm max.
#[test]
fn linear_hold_recovers_iso_roads_within_0_05_mm() {
    for (class, seed) in [("A", 1), ("B-C", 2), ("C-D", 3), ("D-E", 4)] {
        let (max, rms) = errors(class, seed, Hold::Linear);
        eprintln!("{class}: linear hold max {:.4e} mm rms {:.4e} mm", max * 1e3, rms * 1e3);
        assert!(max < 0.05e-3, "{class}: max error {max} m");
    }
}

/// The zero-order hold on the same data is far worse: it lags the accelerations by half a
/// sample. This records the effect the conventions document describes (at least 10x).
#[test]
fn zero_hold_is_much_worse() {
    let (linear, _) = errors("C-D", 3, Hold::Linear);
    let (zero, zero_rms) = errors("C-D", 3, Hold::Zero);
    eprintln!("C-D: zero hold max {:.4e} mm rms {:.4e} mm", zero * 1e3, zero_rms * 1e3);
    assert!(zero > 10.0 * linear, "zero-hold {zero} vs linear {linear}");
}
