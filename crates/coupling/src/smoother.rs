//! The Kalman smoother on a nonlinear plant: an iterated extended smoother, linearised along
//! the trajectory it recovers.
//!
//! 1. The smoother on the plant's linearisation about static equilibrium
//!    ([`roadrec_linear::kalman::smooth`]), with the noise and road intensity estimated there
//!    by the innovation likelihood when not given.
//! 2. The nonlinear plant driven over that road ([`crate::cosim::simulate`], the road linear
//!    between samples): the nominal states `x_k` and accelerations `y_k`.
//! 3. At every sample the plant's Jacobians at `(x_k, w_k)` (central differences of its
//!    equations), and the smoother about that trajectory
//!    ([`roadrec_linear::kalman::smooth_about`]), a Gauss-Newton step on the same estimate:
//!    the road's prior stays on the whole road.
//! 4. Steps 2 and 3 again until no sample's road moves by more than [`CONVERGED_M`] or a
//!    tenth of its sigma ([`CONVERGED_SIGMA`]), or `iterations` are spent. The noise and
//!    intensity are estimated again at each step (about rest the smoother reads the plant's
//!    nonlinearity as noise) until they move by less than the search resolves.
//!
//! The plant's state must be minimal (every state free, as the linear models' and the reduced
//! corners' are). A multibody mechanism's state is redundant (body poses tied by the loop
//! constraints), and linearising its equations would carry the constraint directions into the
//! filter as states that neither move nor are observed; such a plant is refused here, and the
//! command line relinearises a mechanism through its reduced corner
//! ([`crate::reduced::ReducedCorner`]).

use crate::CouplingError;
use crate::cosim::simulate;
use crate::integrate::SolverConfig;
use crate::plant::Plant;
use nalgebra::DMatrix;
use roadrec_linear::StateSpace;
use roadrec_linear::kalman::{KalmanConfig, Smoothed, Trajectory, smooth, smooth_about};

/// The iteration stops once no sample's road changes by more than [`CONVERGED_M`] or
/// [`CONVERGED_SIGMA`] of its own 1-sigma, whichever is larger: a further step would not show.
/// (A damper table's kink can leave the steps trading places at a sample or two, about 0.1 mm
/// apart on 25 s of ISO C body-only, where the band is millimetres wide.)
pub const CONVERGED_M: f64 = 1e-6;
/// See [`CONVERGED_M`].
pub const CONVERGED_SIGMA: f64 = 0.1;

/// Change of the noise and intensity estimates (decades) below which later steps hold them: the
/// likelihood search's own resolution ([`smooth_about`] converges to 0.01 decades).
const HELD_DECADES: f64 = 0.01;

/// Relative step of the central differences (`h = STEP max(|x|, 1)`): the cube root of the
/// rounding, where truncation and rounding errors of a central difference balance.
const STEP: f64 = 6.06e-6;

/// What the iterated smoother returns: the last step's estimate and the road's change at
/// each relinearised step (largest over the samples, m).
#[derive(Debug)]
pub struct Extended {
    /// The estimate of the last step.
    pub smoothed: Smoothed,
    /// Largest road change at each relinearised step, m.
    pub changes_m: Vec<f64>,
    /// Whether the last step's change fell below [`CONVERGED_M`] or [`CONVERGED_SIGMA`] of the
    /// sigma at every sample (true without relinearisation).
    pub converged: bool,
}

/// Smooths the roads from the accelerations `y` of sensors `used` (row-major, `used.len()`
/// per sample) recorded at `rate_hz` at speeds `speed_mps`, relinearising `plant` along the
/// recovered trajectory up to `iterations` times (0: the equilibrium linearisation only).
///
/// # Errors
/// A plant with a redundant state (a mechanism); the smoother's errors; a failed simulation
/// of the nominal trajectory.
#[allow(clippy::too_many_arguments)]
pub fn smooth_extended(
    plant: &mut dyn Plant,
    used: &[usize],
    y: &[f64],
    rate_hz: f64,
    speed_mps: &[f64],
    config: &KalmanConfig,
    simulation: &SolverConfig,
    iterations: usize,
) -> Result<Extended, CouplingError> {
    let name = plant.name();
    let failed = |e: roadrec_linear::LinearError| CouplingError::Smoother { model: name.clone(), source: e };
    if plant.multibody().is_some() && iterations > 0 {
        return Err(CouplingError::RedundantState { model: name.clone() });
    }
    let equilibrium = plant.linearised()?.select_outputs(used);
    let mut smoothed = smooth(&equilibrium, y, used.len(), rate_hz, speed_mps, config).map_err(failed)?;
    let mut evaluations = smoothed.likelihood_evaluations;
    let mut changes_m = Vec::new();
    let mut converged = false;
    let mut step_config = config.clone();
    let estimated = smoothed.estimated.clone();
    for _ in 0..iterations {
        let nominal = std::mem::take(&mut smoothed.roads_m);
        let (models, acc) = linearise_along(plant, used, &nominal, rate_hz, simulation)?;
        let guess = (smoothed.sensor_noise_mps2, smoothed.road_gd_n0_m3);
        let trajectory = Trajectory { models: &models, road_m: &nominal, acc_mps2: &acc, guess };
        smoothed = smooth_about(&trajectory, y, used.len(), rate_hz, speed_mps, &step_config).map_err(failed)?;
        evaluations += smoothed.likelihood_evaluations;
        // estimates that moved less than the search resolves are held from here on: searching
        // again would only move them within that resolution, and the road's level with them
        let moved = |a: f64, b: f64| (a / b).log10().abs() > HELD_DECADES;
        if !moved(smoothed.sensor_noise_mps2, guess.0) && !moved(smoothed.road_gd_n0_m3, guess.1) {
            step_config.sensor_noise_mps2 = Some(smoothed.sensor_noise_mps2);
            step_config.road_gd_n0_m3 = Some(smoothed.road_gd_n0_m3);
        }
        let change = nominal.iter().zip(&smoothed.roads_m).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        changes_m.push(change);
        let invisible = nominal
            .iter()
            .zip(&smoothed.roads_m)
            .zip(&smoothed.road_sigma_m)
            .all(|((a, b), sigma)| (a - b).abs() <= CONVERGED_M.max(CONVERGED_SIGMA * sigma));
        if invisible {
            converged = true;
            break;
        }
    }
    smoothed.likelihood_evaluations = evaluations;
    smoothed.estimated = estimated;
    Ok(Extended { smoothed, changes_m, converged: converged || iterations == 0 })
}

/// The plant driven over `road` from static equilibrium, and at every sample its linearisation
/// about the state reached and the road there (sensors `used`) with its accelerations.
fn linearise_along(
    plant: &mut dyn Plant,
    used: &[usize],
    road: &[f64],
    rate_hz: f64,
    config: &SolverConfig,
) -> Result<(Vec<StateSpace>, Vec<f64>), CouplingError> {
    let run = simulate(plant, road, rate_hz, config, &mut |_| {})?;
    let (n, m, sensors) = (plant.states(), plant.inputs(), plant.sensors());
    let start = run.states_start();
    let mut models = Vec::with_capacity(run.len());
    let mut acc = Vec::with_capacity(run.len() * used.len());
    let mut jacobian = Jacobian::new(n, m, sensors);
    for (k, row) in run.rows().enumerate() {
        let x = &row[start..start + n];
        let w = &road[k * m..(k + 1) * m];
        acc.extend(used.iter().map(|&i| row[i]));
        models.push(jacobian.at(plant, x, w, used));
    }
    Ok((models, acc))
}

/// Central-difference Jacobians of a plant's equations, with their buffers.
struct Jacobian {
    x: Vec<f64>,
    w: Vec<f64>,
    dx_up: Vec<f64>,
    dx_down: Vec<f64>,
    acc_up: Vec<f64>,
    acc_down: Vec<f64>,
}

impl Jacobian {
    fn new(n: usize, m: usize, sensors: usize) -> Self {
        Jacobian {
            x: vec![0.0; n],
            w: vec![0.0; m],
            dx_up: vec![0.0; n],
            dx_down: vec![0.0; n],
            acc_up: vec![0.0; sensors],
            acc_down: vec![0.0; sensors],
        }
    }

    /// `A, B, C, D` of `plant` at state `x` and road `w`, the sensors `used`.
    fn at(&mut self, plant: &mut dyn Plant, x: &[f64], w: &[f64], used: &[usize]) -> StateSpace {
        let (n, m) = (x.len(), w.len());
        let mut ab = DMatrix::zeros(n, n + m);
        let mut cd = DMatrix::zeros(used.len(), n + m);
        for j in 0..n + m {
            self.x.copy_from_slice(x);
            self.w.copy_from_slice(w);
            let value = if j < n { x[j] } else { w[j - n] };
            let h = STEP * value.abs().max(1.0);
            let slot = if j < n { &mut self.x[j] } else { &mut self.w[j - n] };
            *slot = value + h;
            plant.evaluate(&self.x, &self.w, &mut self.dx_up, &mut self.acc_up);
            let slot = if j < n { &mut self.x[j] } else { &mut self.w[j - n] };
            *slot = value - h;
            plant.evaluate(&self.x, &self.w, &mut self.dx_down, &mut self.acc_down);
            for i in 0..n {
                ab[(i, j)] = (self.dx_up[i] - self.dx_down[i]) / (2.0 * h);
            }
            for (row, &i) in used.iter().enumerate() {
                cd[(row, j)] = (self.acc_up[i] - self.acc_down[i]) / (2.0 * h);
            }
        }
        StateSpace {
            a: ab.columns(0, n).into_owned(),
            b: ab.columns(n, m).into_owned(),
            c: cd.columns(0, n).into_owned(),
            d: cd.columns(n, m).into_owned(),
        }
    }
}
