//! Simulation, offline recovery and co-simulation as [`System`]s for the one integrator.
//!
//! * [`simulate`]: a plant over a road, from static equilibrium.
//! * [`recover`]: a recovery plant driven by the controller `u' = -G u + H (r - y)` from recorded
//!   accelerations `r` (the thesis's section 6.2.2 "pre-calculated accelerations").
//! * [`cosim`]: test plant (driven by the road), recovery plant (driven by `u`) and controller in
//!   one state vector (thesis Figs. 5.5-5.7): `z = [x_test, x_recovery, u]`.
//!
//! Inputs between samples follow the linear hold of `docs/conventions.md` (road heights in
//! [`simulate`] and [`cosim`], recorded accelerations in [`recover`]), the hold for which the
//! linear recovery is exact. [`Formulation::HighGainDae`] replaces the controller ODE by its
//! high-gain limit, the algebraic equation `0 = -G u + H (r - y)` (an index-1 DAE: the wheel
//! acceleration depends directly on `u` through the tire), with `u` an algebraic state.
//!
//! The recovery starts at rest in static equilibrium on `u = 0`: accelerations carry no datum, so
//! roads are compared relative to their first sample.

mod offline;
mod problem;
pub use offline::{
    RECORDING_STEP_RATE_HZ, RECORDING_STEPS_PER_SAMPLE, Resume, SAMPLED_INTEGRATION_TOLERANCE, SAMPLED_STEPS_PER_SAMPLE, SAMPLED_TOLERANCE,
    recording_steps_per_sample, recover, recover_sampled_from,
};
pub use problem::{Counts, JACOBIAN_STEP, OwnedPlant, Problem};

use crate::integrate::{Failure, Run, SolverConfig, System, integrate};
use crate::plant::Plant;
use crate::{CouplingError, Measurement};
use roadrec_linear::recovery::{Gains, RecoverySystem};

/// How the controller enters the integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Formulation {
    /// `u' = -G u + H (r - y)`: an ODE (thesis eq. 4.6).
    Ode,
    /// `0 = -G u + H (r - y)`: the high-gain limit, `u` algebraic (index-1 DAE).
    HighGainDae,
    /// Offline recovery only ([`recover`]): the road held linearly between samples, as the test
    /// model drove it, and each sample solved for so that `0 = -G u + H (r - y)` holds at the
    /// sample times, where `r` is the recorded sample itself (no interpolation of the
    /// accelerations).
    Sampled,
}

impl Formulation {
    /// Parses `ode`, `dae`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "ode" => Some(Formulation::Ode),
            "dae" | "high-gain-dae" => Some(Formulation::HighGainDae),
            "sampled" => Some(Formulation::Sampled),
            _ => None,
        }
    }
}

/// Linear interpolation of row-major samples (`width` per sample) at `t`, clamped at the ends.
fn hold_linear(values: &[f64], width: usize, rate_hz: f64, t: f64, out: &mut [f64]) {
    let samples = values.len() / width;
    let x = (t * rate_hz).max(0.0);
    let k = ((x + 1e-9).floor() as usize).min(samples.saturating_sub(1));
    if k + 1 >= samples {
        out.copy_from_slice(&values[k * width..(k + 1) * width]);
        return;
    }
    let f = (x - k as f64).clamp(0.0, 1.0);
    for i in 0..width {
        let (a, b) = (values[k * width + i], values[(k + 1) * width + i]);
        out[i] = a + f * (b - a);
    }
}

/// The last evaluation of a plant, reused when the same state and input come again (diffsol's
/// Jacobian columns perturb one state at a time, so the other plant's evaluation repeats).
struct Memo<'p> {
    plant: &'p mut dyn Plant,
    /// State and input of the remembered evaluation (empty: none yet).
    key: Vec<f64>,
    dx: Vec<f64>,
    acc: Vec<f64>,
    residual: f64,
}

impl<'p> Memo<'p> {
    fn new(plant: &'p mut dyn Plant) -> Self {
        let (n, s, m) = (plant.states(), plant.sensors(), plant.inputs());
        Memo { plant, key: Vec::with_capacity(n + m), dx: vec![0.0; n], acc: vec![0.0; s], residual: 0.0 }
    }

    /// `dx` and accelerations into the slices; returns the constraint residual.
    fn evaluate(&mut self, x: &[f64], input: &[f64], dx: &mut [f64], acc: &mut [f64]) -> f64 {
        let same = self.key.len() == x.len() + input.len() && self.key[..x.len()] == *x && self.key[x.len()..] == *input;
        if !same {
            self.residual = self.plant.evaluate(x, input, &mut self.dx, &mut self.acc);
            self.key.clear();
            self.key.extend_from_slice(x);
            self.key.extend_from_slice(input);
        }
        dx.copy_from_slice(&self.dx);
        acc.copy_from_slice(&self.acc);
        self.residual
    }
}

/// Checks the gains against a plant's linearisation: `H` must be roads x sensors and every pole
/// of eq. 4.9 in the open left half plane.
///
/// # Errors
/// [`CouplingError::GainShape`], [`CouplingError::GainG`], or [`CouplingError::Unstable`] with the
/// offending poles.
pub fn check_gains(plant: &dyn Plant, gains: &Gains) -> Result<RecoverySystem, CouplingError> {
    if gains.h_per_s.nrows() != plant.inputs() || gains.h_per_s.ncols() != plant.sensors() {
        return Err(CouplingError::GainShape {
            rows: gains.h_per_s.nrows(),
            cols: gains.h_per_s.ncols(),
            model: plant.name().to_string(),
            inputs: plant.inputs(),
            sensors: plant.sensors(),
        });
    }
    if !(gains.g_per_s > 0.0 && gains.g_per_s.is_finite()) {
        return Err(CouplingError::GainG { g_per_s: gains.g_per_s });
    }
    let unstable = |source| CouplingError::Unstable { model: plant.name().to_string(), source };
    let system = RecoverySystem::new(&plant.linearised()?, gains).map_err(unstable)?;
    system.check_stable().map_err(unstable)?;
    Ok(system)
}

/// A plant over a road.
struct Driven<'p> {
    plant: &'p mut dyn Plant,
    road: &'p [f64],
    rate_hz: f64,
    start: &'p [f64],
    /// The road input and accelerations of an evaluation.
    input: Vec<f64>,
    acc: Vec<f64>,
}

impl<'p> Driven<'p> {
    fn new(plant: &'p mut dyn Plant, road: &'p [f64], rate_hz: f64, start: &'p [f64]) -> Self {
        let (m, s) = (plant.inputs(), plant.sensors());
        Driven { plant, road, rate_hz, start, input: vec![0.0; m], acc: vec![0.0; s] }
    }
}

impl System for Driven<'_> {
    fn locates_kinks(&self) -> bool {
        self.plant.locates_kinks()
    }
    fn kink_signature(&mut self, t: f64, y: &[f64]) -> u64 {
        hold_linear(self.road, self.plant.inputs(), self.rate_hz, t, &mut self.input);
        self.plant.kink_signature(y, &self.input)
    }
    fn states(&self) -> usize {
        self.plant.states()
    }
    fn initial(&self) -> Vec<f64> {
        self.start.to_vec()
    }
    fn absolute_tolerances(&self, config: &SolverConfig) -> Vec<f64> {
        self.plant.absolute_tolerances(config)
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) {
        hold_linear(self.road, self.plant.inputs(), self.rate_hz, t, &mut self.input);
        self.plant.evaluate(y, &self.input, dy, &mut self.acc);
    }
    fn channels(&self) -> Vec<String> {
        simulation_columns(self.plant)
    }
    fn record(&mut self, t: f64, y: &[f64], dy: &mut [f64], out: &mut [f64]) {
        let (s, m) = (self.plant.sensors(), self.plant.inputs());
        let (acc, rest) = out.split_at_mut(s);
        let (input, rest) = rest.split_at_mut(m);
        hold_linear(self.road, m, self.rate_hz, t, input);
        rest[0] = self.plant.evaluate(y, input, dy, acc);
        rest[1..].copy_from_slice(y);
    }
}

/// The names of `inputs` road channels in every record and file: `road_m` for one, else
/// `road0_m`, `road1_m`, ...
pub fn road_names(inputs: usize) -> Vec<String> {
    (0..inputs).map(|i| if inputs == 1 { "road_m".to_string() } else { format!("road{i}_m") }).collect()
}

/// Layout of [`simulate`]'s records: sensors, road inputs, constraint residual, states.
fn simulation_columns(plant: &dyn Plant) -> Vec<String> {
    let mut names = plant.sensor_names();
    names.extend(road_names(plant.inputs()));
    names.push("constraint_residual".into());
    names.extend(plant.state_names());
    names
}

/// Drives `plant` from static equilibrium (on the first road sample) over `road` (row-major,
/// `plant.inputs()` per sample) sampled at `rate_hz`; records, by name, the plant's
/// sensors, the road (`road_m`, or `road{i}_m`), `constraint_residual` and the plant's states.
///
/// # Errors
/// The static start fails; the integrator fails (with the partial records).
pub fn simulate(
    plant: &mut dyn Plant,
    road: &[f64],
    rate_hz: f64,
    config: &SolverConfig,
    progress: &mut dyn FnMut(usize),
) -> Result<Run, CouplingError> {
    simulate_from(plant, road, rate_hz, config, progress, None)
}

/// [`simulate`] from the plant's state `from` (a previous run's [`Run::final_state`], the road
/// continuing from that run's last sample) instead of the static equilibrium: a long road in
/// pieces.
///
/// # Errors
/// As [`simulate`]; a start state of the wrong length.
pub fn simulate_from(
    plant: &mut dyn Plant,
    road: &[f64],
    rate_hz: f64,
    config: &SolverConfig,
    progress: &mut dyn FnMut(usize),
    from: Option<&[f64]>,
) -> Result<Run, CouplingError> {
    config.check()?;
    let start = match from {
        Some(state) => {
            if state.len() != plant.states() {
                return Err(CouplingError::StartState { found: state.len(), states: plant.states() });
            }
            check_road(plant, road)?;
            state.to_vec()
        }
        None => simulation_start(plant, road)?,
    };
    let samples = road.len() / plant.inputs();
    let mut system = Driven::new(plant, road, rate_hz, &start);
    Ok(integrate(&mut system, samples, rate_hz, config, progress)?)
}

/// Checks a road against `plant`'s inputs and returns the plant's static equilibrium on its
/// first sample, where [`simulate`] starts.
fn simulation_start(plant: &dyn Plant, road: &[f64]) -> Result<Vec<f64>, CouplingError> {
    check_road(plant, road)?;
    plant.equilibrium(&road[..plant.inputs()])
}

/// A road of whole samples of `plant`'s inputs, at least one.
fn check_road(plant: &dyn Plant, road: &[f64]) -> Result<(), CouplingError> {
    let m = plant.inputs();
    if road.len() < m || !road.len().is_multiple_of(m) {
        return Err(CouplingError::SeriesLength { series: "road", found: road.len(), per_sample: m, per: "inputs", min_samples: 1 });
    }
    Ok(())
}

/// `du = -G u + H (r - y)`.
fn controller(gains: &Gains, u: &[f64], r: &[f64], y: &[f64], du: &mut [f64]) {
    let h = &gains.h_per_s;
    for i in 0..u.len() {
        let mut s = -gains.g_per_s * u[i];
        for j in 0..r.len() {
            s += h[(i, j)] * (r[j] - y[j]);
        }
        du[i] = s;
    }
}

/// Test plant, recovery plant and controller in one state vector.
struct Coupled<'p> {
    test: Memo<'p>,
    recovery: Memo<'p>,
    gains: &'p Gains,
    inputs: &'p PairInputs,
    rate_hz: f64,
    formulation: Formulation,
    /// An evaluation's measured (test) accelerations, the recovery model's, the road and the
    /// held noise.
    measured_now: Vec<f64>,
    acc: Vec<f64>,
    road_now: Vec<f64>,
    noise_now: Vec<f64>,
}

impl<'p> Coupled<'p> {
    fn new(
        test: &'p mut dyn Plant,
        recovery: &'p mut dyn Plant,
        gains: &'p Gains,
        inputs: &'p PairInputs,
        rate_hz: f64,
        formulation: Formulation,
    ) -> Self {
        let (m, s) = (test.inputs(), test.sensors());
        Coupled {
            test: Memo::new(test),
            recovery: Memo::new(recovery),
            gains,
            inputs,
            rate_hz,
            formulation,
            measured_now: vec![0.0; s],
            acc: vec![0.0; s],
            road_now: vec![0.0; m],
            noise_now: vec![0.0; s],
        }
    }

    fn sizes(&self) -> (usize, usize, usize) {
        (self.test.plant.states(), self.recovery.plant.states(), self.recovery.plant.inputs())
    }

    /// Evaluates everything into `dy` and the evaluation fields; returns the two constraint
    /// residuals. The measured accelerations are the test plant's plus bias and held noise.
    fn evaluate(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> (f64, f64) {
        let (nt, nr, _) = self.sizes();
        hold_linear(&self.inputs.road, self.test.plant.inputs(), self.rate_hz, t, &mut self.road_now);
        let (xt, rest) = y.split_at(nt);
        let (xr, u) = rest.split_at(nr);
        let (dxt, rest) = dy.split_at_mut(nt);
        let (dxr, du) = rest.split_at_mut(nr);
        let test_residual = self.test.evaluate(xt, &self.road_now, dxt, &mut self.measured_now);
        if let Some(samples) = &self.inputs.noise {
            hold_linear(samples, self.measured_now.len(), self.rate_hz, t, &mut self.noise_now);
            for (a, b) in self.measured_now.iter_mut().zip(&self.noise_now) {
                *a += b;
            }
        }
        for (a, b) in self.measured_now.iter_mut().zip(&self.inputs.bias) {
            *a += b;
        }
        let recovery_residual = self.recovery.evaluate(xr, u, dxr, &mut self.acc);
        controller(self.gains, u, &self.measured_now, &self.acc, du);
        (test_residual, recovery_residual)
    }
}

impl System for Coupled<'_> {
    fn states(&self) -> usize {
        let (nt, nr, m) = self.sizes();
        nt + nr + m
    }
    fn algebraic(&self) -> Vec<usize> {
        let (nt, nr, m) = self.sizes();
        match self.formulation {
            // cosim refuses the sampled formulation before it gets here
            Formulation::Ode | Formulation::Sampled => Vec::new(),
            Formulation::HighGainDae => (nt + nr..nt + nr + m).collect(),
        }
    }
    fn initial(&self) -> Vec<f64> {
        self.inputs.start.clone()
    }
    fn absolute_tolerances(&self, config: &SolverConfig) -> Vec<f64> {
        let mut a = self.test.plant.absolute_tolerances(config);
        a.extend(self.recovery.plant.absolute_tolerances(config));
        a.extend(std::iter::repeat_n(config.atol, self.recovery.plant.inputs()));
        a
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) {
        self.evaluate(t, y, dy);
    }
    fn locates_kinks(&self) -> bool {
        self.test.plant.locates_kinks() && self.recovery.plant.locates_kinks()
    }
    fn kink_signature(&mut self, t: f64, y: &[f64]) -> u64 {
        let (nt, nr, _) = self.sizes();
        hold_linear(&self.inputs.road, self.test.plant.inputs(), self.rate_hz, t, &mut self.road_now);
        let test = self.test.plant.kink_signature(&y[..nt], &self.road_now);
        let recovery = self.recovery.plant.kink_signature(&y[nt..nt + nr], &y[nt + nr..]);
        test.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ recovery
    }
    fn channels(&self) -> Vec<String> {
        cosim_columns(self.recovery.plant)
    }
    fn record(&mut self, t: f64, y: &[f64], dy: &mut [f64], out: &mut [f64]) {
        let m = self.recovery.plant.inputs();
        let s = self.recovery.plant.sensors();
        let (test_residual, recovery_residual) = self.evaluate(t, y, dy);
        let (road, rest) = out.split_at_mut(m);
        let (u, rest) = rest.split_at_mut(m);
        let (r, rest) = rest.split_at_mut(s);
        let (acc, rest) = rest.split_at_mut(s);
        road.copy_from_slice(&self.road_now);
        r.copy_from_slice(&self.measured_now);
        acc.copy_from_slice(&self.acc);
        let (nt, nr, _) = self.sizes();
        u.copy_from_slice(&y[nt + nr..]);
        rest[0] = test_residual;
        rest[1] = recovery_residual;
    }
}

/// Layout of [`cosim`]'s records: true roads, recovered roads, measured (test) accelerations,
/// recovery-model accelerations, test and recovery constraint residuals.
fn cosim_columns(recovery: &dyn Plant) -> Vec<String> {
    let m = recovery.inputs();
    let road = |prefix: &str, i: usize| if m == 1 { format!("road{prefix}_m") } else { format!("road{i}{prefix}_m") };
    let mut names: Vec<String> = (0..m).map(|i| road("_true", i)).collect();
    names.extend((0..m).map(|i| road("", i)));
    names.extend(recovery.sensor_names().iter().map(|s| format!("test_{s}")));
    names.extend(recovery.sensor_names().iter().map(|s| format!("recovery_{s}")));
    names.push("test_constraint_residual".into());
    names.push("recovery_constraint_residual".into());
    names
}

/// Co-simulates a test plant driven by `road` (row-major, `test.inputs()` per sample; heights
/// are taken relative to the first sample, which is what the records hold as true roads) and a
/// recovery plant driven by the controller, in one integrator. Records, by name, `road_true_m`,
/// `road_m`, the `test_*` and `recovery_*` sensors and both constraint residuals.
/// `measurement` adds accelerometer bias and noise to the test plant's accelerations.
///
/// # Errors
/// Plants that do not fit (inputs, sensors), unstable gains, a failed static start, integrator
/// failure (with the partial records).
pub fn cosim(
    test: &mut dyn Plant,
    recovery: &mut dyn Plant,
    gains: &Gains,
    road: &[f64],
    rate_hz: f64,
    formulation: Formulation,
    measurement: &Measurement,
    config: &SolverConfig,
    progress: &mut dyn FnMut(usize),
) -> Result<Run, CouplingError> {
    config.check()?;
    let inputs = PairInputs::new(test, recovery, gains, road, formulation, measurement)?;
    let mut system = Coupled::new(test, recovery, gains, &inputs, rate_hz, formulation);
    Ok(integrate(&mut system, inputs.samples, rate_hz, config, progress)?)
}

/// A co-simulation's road, measurement and start, checked against its plants and gains.
struct PairInputs {
    /// Road heights relative to the first sample (row-major, one per input).
    road: Vec<f64>,
    samples: usize,
    /// Accelerometer noise per sample (row-major, one per sensor), when any.
    noise: Option<Vec<f64>>,
    bias: Vec<f64>,
    /// `[x_test, x_recovery, u]` at rest: the test plant in equilibrium on the first road
    /// sample, the recovery plant on `u = 0`.
    start: Vec<f64>,
}

impl PairInputs {
    fn new(
        test: &dyn Plant,
        recovery: &dyn Plant,
        gains: &Gains,
        road: &[f64],
        formulation: Formulation,
        measurement: &Measurement,
    ) -> Result<Self, CouplingError> {
        if test.inputs() != recovery.inputs() || test.sensors() != recovery.sensors() {
            return Err(CouplingError::Mismatch {
                test: test.name().to_string(),
                test_inputs: test.inputs(),
                test_sensors: test.sensors(),
                recovery: recovery.name().to_string(),
                recovery_inputs: recovery.inputs(),
                recovery_sensors: recovery.sensors(),
            });
        }
        if formulation == Formulation::Sampled {
            return Err(CouplingError::SampledCosim);
        }
        check_gains(recovery, gains)?;
        let m = test.inputs();
        let s = test.sensors();
        if road.len() < 2 * m || !road.len().is_multiple_of(m) {
            return Err(CouplingError::SeriesLength { series: "road", found: road.len(), per_sample: m, per: "inputs", min_samples: 2 });
        }
        let samples = road.len() / m;
        // heights relative to the first sample: the datum accelerations cannot carry
        let road: Vec<f64> = road.iter().enumerate().map(|(k, h)| h - road[k % m]).collect();
        let noise = measurement.noise_samples(samples, s)?;
        let bias = measurement.bias_for(s)?;
        let mut start = test.equilibrium(&road[..m])?;
        start.extend(recovery.equilibrium(&vec![0.0; m])?);
        start.extend(std::iter::repeat_n(0.0, m));
        Ok(PairInputs { road, samples, noise, bias, start })
    }
}

impl From<Failure> for CouplingError {
    fn from(f: Failure) -> Self {
        CouplingError::Integration(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_hold_interpolates_and_clamps() {
        let v = [0.0, 10.0, 1.0, 20.0, 2.0, 40.0];
        let mut out = [0.0; 2];
        hold_linear(&v, 2, 2.0, 0.25, &mut out);
        assert_eq!(out, [0.5, 15.0]);
        hold_linear(&v, 2, 2.0, 5.0, &mut out);
        assert_eq!(out, [2.0, 40.0]);
        hold_linear(&v, 2, 2.0, -1.0, &mut out);
        assert_eq!(out, [0.0, 10.0]);
    }

    /// A run resumed from another's final state continues it: the linear quarter car over a
    /// 2 Hz sine road in two halves (the second starting on the first's last sample), at rtol
    /// 1e-10, is as close to the exact response (the exact discretisation) over the second half
    /// as one run is (measured: 2.14e-6 and 2.15e-6 of the peak body acceleration; bound 1.5
    /// times the one run's); a start state of the wrong size is refused.
    #[test]
    fn a_resumed_simulation_continues_the_run() {
        let model = roadrec_linear::models::QuarterCarParams::default().model().expect("model");
        let mut plant = crate::plant::LinearPlant::new(&model);
        let rate = 512.0;
        let road: Vec<f64> = (0..1025).map(|k| 0.01 * (2.0 * std::f64::consts::PI * 2.0 * k as f64 / rate).sin()).collect();
        let config = SolverConfig { rtol: 1e-10, atol: 1e-10, ..SolverConfig::default() };
        let whole = simulate(&mut plant, &road, rate, &config, &mut |_| {}).expect("whole");
        let first = simulate(&mut plant, &road[..513], rate, &config, &mut |_| {}).expect("first half");
        let second = simulate_from(&mut plant, &road[512..], rate, &config, &mut |_| {}, Some(&first.final_state)).expect("second half");
        // the exact response of the linearly held road (the exact discretisation)
        let exact = roadrec_linear::recovery::simulate(&model.state_space(), &road, 1, rate, roadrec_signal::Hold::Linear).expect("exact");
        let name = "body_acc_mps2";
        let (whole, first, second) = (whole.require(name).unwrap(), first.require(name).unwrap(), second.require(name).unwrap());
        let exact: Vec<f64> = exact.outputs.iter().step_by(2).copied().collect();
        let peak = exact.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let joined: Vec<f64> = first.iter().chain(&second[1..]).copied().collect();
        assert_eq!(joined.len(), whole.len());
        // over the second half, where the resumed run restarted
        let off = |a: &[f64]| a[512..].iter().zip(&exact[512..]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / peak;
        let (resumed, single) = (off(&joined), off(&whole));
        println!("against the exact response, relative to its peak: resumed {resumed:e}, one run {single:e}");
        assert!(resumed < 1.5 * single, "resumed run off by {resumed:e} against {single:e} for one run");
        let wrong = simulate_from(&mut plant, &road, rate, &config, &mut |_| {}, Some(&[0.0]));
        assert!(matches!(wrong, Err(CouplingError::StartState { found: 1, .. })), "{wrong:?}");
    }
}
