//! The iterated extended smoother ([`smooth_extended`]) on the reduced MacPherson corner: 15 s
//! of ISO C at 10 m/s, 512 Hz, simulated by the corner itself (BDF at 1e-8), with 0.01 m/s^2 of
//! white noise on each sensor. About static equilibrium the smoother misreads the corner's
//! nonlinearity (the wheel rate and motion ratio over travel, the asymmetric damper) as noise;
//! relinearised along the road it recovers, it must do several times better and keep the error
//! inside its own band.

use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use roadrec_coupling::CouplingError;
use roadrec_coupling::cosim::simulate;
use roadrec_coupling::integrate::SolverConfig;
use roadrec_coupling::plant::{MechanismPlant, Plant};
use roadrec_coupling::reduced::ReducedCorner;
use roadrec_coupling::smoother::smooth_extended;
use roadrec_linear::kalman::KalmanConfig;
use roadrec_multibody::{Mechanism, models, parse};
use roadrec_road::iso8608::{IsoRoad, RoadClass};
use roadrec_signal::butterworth::{Pass, digital};
use roadrec_signal::zero_phase::filtfilt_default;

const RATE_HZ: f64 = 512.0;
const SPEED_MPS: f64 = 10.0;

fn macpherson() -> Mechanism {
    Mechanism::assemble(&parse(models::MACPHERSON, "macpherson.urdf").unwrap()).unwrap()
}

/// The road and the corner's noisy body and wheel accelerations (row-major).
fn recording(corner: &mut ReducedCorner) -> (Vec<f64>, Vec<f64>) {
    let profile = IsoRoad::for_class(RoadClass::parse("C").unwrap(), 2).generate(150.0, SPEED_MPS / RATE_HZ).unwrap();
    let road = profile.on_time_grid(SPEED_MPS, RATE_HZ).unwrap().elevation_m;
    let config = SolverConfig { rtol: 1e-8, atol: 1e-8, ..SolverConfig::default() };
    let run = simulate(corner, &road, RATE_HZ, &config, &mut |_| {}).unwrap();
    let (body, wheel) = (run.channel("body_acc_mps2").unwrap(), run.channel("wheel_acc_mps2").unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut noise = || 0.01 * rand_distr::Distribution::<f64>::sample(&rand_distr::StandardNormal, &mut rng);
    let acc = body.iter().zip(&wheel).flat_map(|(b, w)| [b + noise(), w + noise()]).collect();
    (road, acc)
}

/// Filtered (0.1 Hz high pass, as the study reports) RMS error, and the share of the raw
/// error inside the 2-sigma band.
fn errors(road: &[f64], estimate: &[f64], sigma: &[f64]) -> (f64, f64) {
    let error: Vec<f64> = estimate.iter().zip(road).map(|(e, r)| e - r).collect();
    let filtered = filtfilt_default(&digital(4, 0.1, RATE_HZ, Pass::High).unwrap(), &error).unwrap();
    let rms = (filtered.iter().map(|v| v * v).sum::<f64>() / filtered.len() as f64).sqrt();
    let inside = error.iter().zip(sigma).filter(|(e, s)| e.abs() <= 2.0 * **s).count();
    (rms, inside as f64 / error.len() as f64)
}

#[test]
fn relinearised_along_the_road_it_beats_the_equilibrium_linearisation() {
    let mut corner = ReducedCorner::derive(&macpherson()).unwrap();
    let (road, acc) = recording(&mut corner);
    let config = KalmanConfig::default();
    let simulation = SolverConfig { rtol: 1e-8, atol: 1e-8, ..SolverConfig::default() };
    for used in [vec![0], vec![0, 1]] {
        let data: Vec<f64> = acc.chunks(2).flat_map(|row| used.iter().map(|&i| row[i]).collect::<Vec<_>>()).collect();
        let about_rest =
            smooth_extended(&mut corner, &used, &data, RATE_HZ, &vec![SPEED_MPS; road.len()], &config, &simulation, 0).unwrap();
        let along = smooth_extended(&mut corner, &used, &data, RATE_HZ, &vec![SPEED_MPS; road.len()], &config, &simulation, 6).unwrap();
        let (rest_rms, _) = errors(&road, &about_rest.smoothed.roads_m, &about_rest.smoothed.road_sigma_m);
        let (rms, inside) = errors(&road, &along.smoothed.roads_m, &along.smoothed.road_sigma_m);
        println!(
            "sensors {used:?}: filtered RMS {:.3} mm about rest, {:.3} mm along the road ({} steps, changes {:?}, noise {:.4}); {:.1} % inside 2 sigma",
            rest_rms * 1e3,
            rms * 1e3,
            along.changes_m.len(),
            along.changes_m,
            along.smoothed.sensor_noise_mps2,
            inside * 100.0
        );
        // measured: body 2.9 -> 0.28 mm, body and wheel 3.5 -> 0.12 mm; the bound leaves room
        // for another realisation's scatter, not for a smoother that learns nothing from the
        // relinearisation
        assert!(rms < 0.3 * rest_rms, "sensors {used:?}: {rms:e} m along the road against {rest_rms:e} m about rest");
        assert!(inside > 0.95, "sensors {used:?}: {inside} of the raw error inside 2 sigma");
        // the noise estimate comes back to the sensors' 0.01 m/s^2 once the nonlinearity is
        // modelled (about rest it absorbs the misfit); measured 0.0098 and 0.0099
        let noise = along.smoothed.sensor_noise_mps2;
        assert!((noise / 0.01 - 1.0).abs() < 0.1, "sensors {used:?}: noise estimated {noise}");
    }
}

#[test]
fn a_mechanism_is_not_relinearised() {
    let m = macpherson();
    let mut plant = MechanismPlant::new(&m).unwrap();
    let acc = vec![0.0; 2 * 100];
    let e = smooth_extended(&mut plant, &[0, 1], &acc, RATE_HZ, &[SPEED_MPS; 100], &KalmanConfig::default(), &SolverConfig::default(), 1);
    assert!(matches!(e, Err(CouplingError::RedundantState { .. })), "{:?}", e.err());
    let name = plant.name();
    assert!(e.unwrap_err().to_string().contains(&format!("reduced:{name}")));
}
