//! Offline recovery ([`recover`]): a recovery plant driven by the controller from recorded
//! accelerations, as the controller ODE (`Offline`) or sampled, with the road held as the
//! recording did and solved sample by sample (`Sampled`, a [`Shooting`] system).

use super::{Formulation, check_gains, controller, hold_linear, road_names};
use crate::CouplingError;
use crate::integrate::{Run, Shooting, ShootingError, SolverConfig, System, integrate};
use crate::plant::Plant;
use roadrec_linear::recovery::Gains;

/// A recovery plant and its controller driven by recorded accelerations.
struct Offline<'p> {
    plant: &'p mut dyn Plant,
    gains: &'p Gains,
    measured: &'p [f64],
    rate_hz: f64,
    formulation: Formulation,
    start: Vec<f64>,
    /// The measured and the model's accelerations of an evaluation.
    measured_now: Vec<f64>,
    acc: Vec<f64>,
}

impl System for Offline<'_> {
    fn states(&self) -> usize {
        self.plant.states() + self.plant.inputs()
    }
    fn algebraic(&self) -> Vec<usize> {
        match self.formulation {
            Formulation::Ode | Formulation::Sampled => Vec::new(),
            Formulation::HighGainDae => (self.plant.states()..self.states()).collect(),
        }
    }
    fn initial(&self) -> Vec<f64> {
        self.start.clone()
    }
    fn absolute_tolerances(&self, config: &SolverConfig) -> Vec<f64> {
        let mut a = self.plant.absolute_tolerances(config);
        a.extend(std::iter::repeat_n(config.atol, self.plant.inputs()));
        a
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) {
        let n = self.plant.states();
        hold_linear(self.measured, self.plant.sensors(), self.rate_hz, t, &mut self.measured_now);
        let (x, u) = y.split_at(n);
        let (dx, du) = dy.split_at_mut(n);
        self.plant.evaluate(x, u, dx, &mut self.acc);
        controller(self.gains, u, &self.measured_now, &self.acc, du);
    }
    fn channels(&self) -> Vec<String> {
        recovery_columns(self.plant)
    }
    fn record(&mut self, _t: f64, y: &[f64], dy: &mut [f64], out: &mut [f64]) {
        let n = self.plant.states();
        let m = self.plant.inputs();
        let (x, u) = y.split_at(n);
        out[..m].copy_from_slice(u);
        let (acc, rest) = out[m..].split_at_mut(self.plant.sensors());
        rest[0] = self.plant.evaluate(x, u, &mut dy[..n], acc);
    }
}

/// The relative and absolute tolerance the sampled recovery is meant to be run at (the CLI's
/// default). Nothing cancels its integration error, which drifts: MacPherson corner, 60 s of a
/// D-E road recorded at 1e-8, max error 11.9 / 0.78 / 0.027 mm at rtol = atol = 1e-6 / 1e-7 /
/// 1e-8 (and 0.012-0.019 mm from recordings at 1e-9 and 1e-10).
pub const SAMPLED_INTEGRATION_TOLERANCE: f64 = 1e-8;

/// The sampled recovery's Radau steps per sample by default, with refinement on
/// ([`SolverConfig::radau_error_control`](crate::integrate::SolverConfig::radau_error_control)):
/// one step per interval, and in an interval that crosses a damper table's kink the step
/// halved down to the sixteenth that holds it (a half, a quarter, an eighth and two
/// sixteenths; README, issue 14).
pub const SAMPLED_STEPS_PER_SAMPLE: usize = 1;

/// A multibody corner's recording (`simulate`) by default: Radau collocation at steps of at
/// most `1 / RECORDING_STEP_RATE_HZ` ([`recording_steps_per_sample`]), refined around a damper
/// table's kinks and where the error estimate exceeds the tolerances, at
/// [`SAMPLED_INTEGRATION_TOLERANCE`]. MacPherson corner, against BDF at 1e-10:
/// - 156 s of D-E at 512 Hz: the body / wheel accelerations 6.4e-7 / 1.9e-7 of their RMS off
///   (3.2e-6 / 1.4e-6 at the worst sample) in 1.66M evaluations. The default until 2026-12-23,
///   two steps refined over the whole interval at an error estimate, was 2.0e-6 / 1.8e-6 off
///   (1.8e-5 / 1.4e-5) in 1.89M.
/// - 25 s of ISO C at 64 Hz: the body 8.8e-6 of its RMS off at one step per sample (15.6 ms),
///   7.8e-7 at eight (1.95 ms), where the old default was 3.5e-6; at 128 Hz 2.8e-6 at one step,
///   1.0e-6 at four (the old default 3.5e-6).
///
/// So the step is held to 1.95 ms (README, issue 14).
pub const RECORDING_STEP_RATE_HZ: f64 = 512.0;

/// `simulate`'s Radau steps per sample at `rate_hz` by default: steps no longer than
/// `1 / RECORDING_STEP_RATE_HZ`, one at 512 Hz and above.
pub fn recording_steps_per_sample(rate_hz: f64) -> usize {
    ((RECORDING_STEP_RATE_HZ / rate_hz) * (1.0 - 1e-12)).ceil().max(1.0) as usize
}

/// [`recording_steps_per_sample`] at 512 Hz, the study's and the benches' rate.
pub const RECORDING_STEPS_PER_SAMPLE: usize = 1;

/// The sampled recovery's largest accepted correction of a road sample, as a fraction of the
/// integrator's error weight of a position of 1 m, `atol + rtol x 1 m` (the multibody states are
/// absolute coordinates of that order). The residual comes from an integration no more accurate
/// than that weight: a tighter target chases its noise (and does not converge), a looser one
/// leaves the road samples less consistent with the accelerations than the integration is.
pub const SAMPLED_TOLERANCE: f64 = 0.1;

/// [`Formulation::Sampled`]: a recovery plant driven by a road held linearly between samples
/// (the hold the test model drove), each sample solved for at its sample time.
struct Sampled<'p> {
    plant: &'p mut dyn Plant,
    gains: &'p Gains,
    measured: &'p [f64],
    tolerance_m: f64,
    start: Vec<f64>,
    /// The road at the first sample (0: the recovery starts on its datum; a resumed one on the
    /// road it reached).
    road_start_m: Vec<f64>,
    /// The current interval's start time, s, and its road at start and end, m.
    ramp_start_s: f64,
    ramp_from_m: Vec<f64>,
    ramp_to_m: Vec<f64>,
    /// The road, state derivative and accelerations of an evaluation.
    road: Vec<f64>,
    dx: Vec<f64>,
    acc: Vec<f64>,
    rate_hz: f64,
}

impl Sampled<'_> {
    fn road_at(&self, t: f64, out: &mut [f64]) {
        ramp(self.ramp_start_s, &self.ramp_from_m, &self.ramp_to_m, self.rate_hz, t, out);
    }
}

/// The road of an interval starting at `start_s`, linear from `from` to `to` over one sample.
fn ramp(start_s: f64, from: &[f64], to: &[f64], rate_hz: f64, t: f64, out: &mut [f64]) {
    let f = ((t - start_s) * rate_hz).clamp(0.0, 1.0);
    for i in 0..out.len() {
        out[i] = from[i] + f * (to[i] - from[i]);
    }
}

impl System for Sampled<'_> {
    fn locates_kinks(&self) -> bool {
        self.plant.locates_kinks()
    }
    fn kink_signature(&mut self, t: f64, y: &[f64]) -> u64 {
        ramp(self.ramp_start_s, &self.ramp_from_m, &self.ramp_to_m, self.rate_hz, t, &mut self.road);
        self.plant.kink_signature(y, &self.road)
    }
    fn states(&self) -> usize {
        self.plant.states()
    }
    fn initial(&self) -> Vec<f64> {
        self.start.clone()
    }
    fn absolute_tolerances(&self, config: &SolverConfig) -> Vec<f64> {
        self.plant.absolute_tolerances(config)
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) {
        ramp(self.ramp_start_s, &self.ramp_from_m, &self.ramp_to_m, self.rate_hz, t, &mut self.road);
        self.plant.evaluate(y, &self.road, dy, &mut self.acc);
    }
    fn channels(&self) -> Vec<String> {
        road_names(self.plant.inputs())
    }
    /// The roads alone: the model's accelerations and constraint residual at each sample cost
    /// an evaluation per sample (7 % of the MacPherson corner's evaluations), and nothing read
    /// them (the command line, the study and the Python package take the roads). A non-finite
    /// state records a non-finite road, which the integrator reports.
    fn record(&mut self, t: f64, y: &[f64], _dy: &mut [f64], out: &mut [f64]) {
        self.road_at(t, out);
        if !y.iter().all(|v| v.is_finite()) {
            out.fill(f64::NAN);
        }
    }
    fn shooting(&mut self) -> Option<&mut dyn Shooting> {
        Some(self)
    }
}

impl Shooting for Sampled<'_> {
    fn unknowns(&self) -> usize {
        self.plant.inputs()
    }
    fn start(&self) -> Vec<f64> {
        self.road_start_m.clone()
    }
    fn set_ramp(&mut self, k: usize, start: &[f64], end: &[f64]) {
        self.ramp_start_s = (k - 1) as f64 / self.rate_hz;
        self.ramp_from_m.copy_from_slice(start);
        self.ramp_to_m.copy_from_slice(end);
    }
    /// `-G u + H (r_k - y)` at sample `k`.
    fn residual(&mut self, k: usize, y: &[f64], end: &[f64], out: &mut [f64]) {
        let s = self.plant.sensors();
        self.plant.evaluate(y, end, &mut self.dx, &mut self.acc);
        controller(self.gains, end, &self.measured[k * s..(k + 1) * s], &self.acc, out);
    }
    /// `rhs` keeps the accelerations it evaluated in `acc`.
    fn residual_after_rhs(&mut self, k: usize, end: &[f64], out: &mut [f64]) -> bool {
        let s = self.plant.sensors();
        controller(self.gains, end, &self.measured[k * s..(k + 1) * s], &self.acc, out);
        true
    }
    /// `-G - H dy/du` by forward differences; refused when the roads do not act on the
    /// accelerations (`H dy/du` singular: a wheel off the ground).
    fn derivative(&mut self, k: usize, y: &[f64], end: &[f64], residual: &[f64]) -> Result<nalgebra::DMatrix<f64>, ShootingError> {
        let m = end.len();
        let mut d = nalgebra::DMatrix::zeros(m, m);
        let mut shifted = end.to_vec();
        let mut r = vec![0.0; m];
        for j in 0..m {
            let step = 1e-7 * (1.0 + end[j].abs());
            shifted[j] = end[j] + step;
            self.residual(k, y, &shifted, &mut r);
            shifted[j] = end[j];
            for i in 0..m {
                d[(i, j)] = (r[i] - residual[i]) / step;
            }
        }
        let plant_part = &d + nalgebra::DMatrix::identity(m, m) * self.gains.g_per_s;
        let scale = plant_part.amax();
        let singular = !(scale > 0.0)
            || plant_part
                .clone()
                .try_svd_unordered(false, false, f64::EPSILON, roadrec_linear::modal::MAX_ITERATIONS)
                .is_none_or(|svd| svd.singular_values.min() <= 1e-9 * scale);
        if singular {
            return Err(ShootingError::InputsDoNotAct { time_s: k as f64 / self.rate_hz });
        }
        Ok(d)
    }
    fn tolerance(&self) -> f64 {
        self.tolerance_m
    }
}

/// Layout of [`recover`]'s records in the ODE formulation: recovered roads, the recovery
/// model's accelerations, its constraint residual.
fn recovery_columns(plant: &dyn Plant) -> Vec<String> {
    let mut names = road_names(plant.inputs());
    names.extend(plant.sensor_names().iter().map(|s| format!("model_{s}")));
    names.push("constraint_residual".into());
    names
}

/// Recovers the road from recorded accelerations `measured_mps2` (row-major, the plant's
/// sensors per sample, at `rate_hz`) with a recovery plant and gains (checked for stability
/// first); records, by name, the recovered road (`road_m`, or `road0_m`, ...) and, in the ODE
/// formulation, the recovery model's sensors (`model_*`) and its `constraint_residual`.
///
/// # Errors
/// Unstable gains, a failed static start, integrator failure (with the partial records).
pub fn recover(
    plant: &mut dyn Plant,
    gains: &Gains,
    measured_mps2: &[f64],
    rate_hz: f64,
    formulation: Formulation,
    config: &SolverConfig,
    progress: &mut dyn FnMut(usize),
) -> Result<Run, CouplingError> {
    check_inputs(plant, gains, measured_mps2, config)?;
    let s = plant.sensors();
    let mut start = plant.equilibrium(&vec![0.0; plant.inputs()])?;
    if formulation == Formulation::Sampled {
        let road = vec![0.0; plant.inputs()];
        return sampled(plant, gains, measured_mps2, rate_hz, config, progress, start, road);
    }
    start.extend(std::iter::repeat_n(0.0, plant.inputs()));
    let mut system =
        Offline { plant, gains, measured: measured_mps2, rate_hz, formulation, start, measured_now: vec![0.0; s], acc: vec![0.0; s] };
    Ok(integrate(&mut system, measured_mps2.len() / s, rate_hz, config, progress)?)
}

/// Where a sampled recovery stands after its last sample: the recovery plant's state and the
/// road it solved for there. [`recover_sampled_from`] continues from it with the next samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Resume {
    /// The recovery plant's state.
    pub state: Vec<f64>,
    /// The recovered road inputs, m.
    pub road_m: Vec<f64>,
}

/// [`recover`] in the sampled formulation, from `from` (the end of the previous samples) or
/// from rest on the datum: a long recording recovered piece by piece, each piece's first
/// sample the previous piece's last (whose record repeats it). Returns the records and where
/// they end. A piece starts the integrator afresh (order 1, a small first step), and the
/// recovery's drift pair carries the difference, so the pieces agree with one recovery of the
/// whole to micrometres over a minute of road (`tests/cosim.rs`), not to the bit.
///
/// # Errors
/// Those of [`recover`].
pub fn recover_sampled_from(
    plant: &mut dyn Plant,
    gains: &Gains,
    measured_mps2: &[f64],
    rate_hz: f64,
    config: &SolverConfig,
    progress: &mut dyn FnMut(usize),
    from: Option<&Resume>,
) -> Result<(Run, Resume), CouplingError> {
    if from.is_none() {
        check_inputs(plant, gains, measured_mps2, config)?;
    } else {
        // the gains were checked on the first piece (the check linearises the plant and finds
        // its poles)
        config.check()?;
        check_length(plant, measured_mps2)?;
    }
    let (start, road) = match from {
        Some(r) if r.state.len() != plant.states() || r.road_m.len() != plant.inputs() => {
            return Err(CouplingError::StartState { found: r.state.len(), states: plant.states() });
        }
        Some(r) => (r.state.clone(), r.road_m.clone()),
        None => (plant.equilibrium(&vec![0.0; plant.inputs()])?, vec![0.0; plant.inputs()]),
    };
    let m = plant.inputs();
    let run = sampled(plant, gains, measured_mps2, rate_hz, config, progress, start, road)?;
    // this module's own layout: the records are the roads ([`road_names`])
    let last = run.rows().last().map(|row| row[..m].to_vec()).unwrap_or_default();
    let resume = Resume { state: run.final_state.clone(), road_m: last };
    Ok((run, resume))
}

/// The sampled recovery from `start` with the road at `road_m` on the first sample.
#[allow(clippy::too_many_arguments)]
fn sampled(
    plant: &mut dyn Plant,
    gains: &Gains,
    measured_mps2: &[f64],
    rate_hz: f64,
    config: &SolverConfig,
    progress: &mut dyn FnMut(usize),
    start: Vec<f64>,
    road_m: Vec<f64>,
) -> Result<Run, CouplingError> {
    let (s, n) = (plant.sensors(), plant.states());
    let mut system = Sampled {
        plant,
        gains,
        measured: measured_mps2,
        tolerance_m: SAMPLED_TOLERANCE * (config.atol + config.rtol * 1.0),
        rate_hz,
        start,
        ramp_start_s: 0.0,
        ramp_from_m: road_m.clone(),
        ramp_to_m: road_m.clone(),
        road: road_m.clone(),
        road_start_m: road_m,
        dx: vec![0.0; n],
        acc: vec![0.0; s],
    };
    Ok(integrate(&mut system, measured_mps2.len() / s, rate_hz, config, progress)?)
}

/// The settings, the gains (stable with this plant) and the recording's length.
fn check_inputs(plant: &dyn Plant, gains: &Gains, measured_mps2: &[f64], config: &SolverConfig) -> Result<(), CouplingError> {
    config.check()?;
    check_gains(plant, gains)?;
    check_length(plant, measured_mps2)
}

/// At least two samples of the plant's sensors.
fn check_length(plant: &dyn Plant, measured_mps2: &[f64]) -> Result<(), CouplingError> {
    let s = plant.sensors();
    if measured_mps2.len() < 2 * s || !measured_mps2.len().is_multiple_of(s) {
        return Err(CouplingError::SeriesLength {
            series: "acceleration",
            found: measured_mps2.len(),
            per_sample: s,
            per: "sensors",
            min_samples: 2,
        });
    }
    Ok(())
}
