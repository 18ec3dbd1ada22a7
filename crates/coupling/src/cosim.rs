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

use crate::integrate::{Failure, Run, Shooting, ShootingError, SolverConfig, System, integrate};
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
    start: Vec<f64>,
    /// The road input and accelerations of an evaluation.
    input: Vec<f64>,
    acc: Vec<f64>,
}

impl System for Driven<'_> {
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

/// Layout of [`simulate`]'s records: sensors, road inputs, constraint residual, states.
fn simulation_columns(plant: &dyn Plant) -> Vec<String> {
    let mut names = plant.sensor_names();
    names.extend((0..plant.inputs()).map(|i| if plant.inputs() == 1 { "road_m".to_string() } else { format!("road{i}_m") }));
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
    config.check()?;
    let m = plant.inputs();
    if road.len() < m || !road.len().is_multiple_of(m) {
        return Err(CouplingError::SeriesLength { series: "road", found: road.len(), per_sample: m, per: "inputs", min_samples: 1 });
    }
    let start = plant.equilibrium(&road[..m])?;
    let acc = vec![0.0; plant.sensors()];
    let mut system = Driven { plant, road, rate_hz, start, input: vec![0.0; m], acc };
    Ok(integrate(&mut system, road.len() / m, rate_hz, config, progress)?)
}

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
        recovery_columns(self.plant)
    }
    fn record(&mut self, t: f64, y: &[f64], dy: &mut [f64], out: &mut [f64]) {
        let m = self.plant.inputs();
        let (road, rest) = out.split_at_mut(m);
        self.road_at(t, road);
        let (acc, rest) = rest.split_at_mut(self.plant.sensors());
        rest[0] = self.plant.evaluate(y, road, dy, acc);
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
        vec![0.0; self.plant.inputs()]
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

/// Layout of [`recover`]'s records: recovered roads, the recovery model's accelerations, its
/// constraint residual.
fn recovery_columns(plant: &dyn Plant) -> Vec<String> {
    let mut names: Vec<String> =
        (0..plant.inputs()).map(|i| if plant.inputs() == 1 { "road_m".to_string() } else { format!("road{i}_m") }).collect();
    names.extend(plant.sensor_names().iter().map(|s| format!("model_{s}")));
    names.push("constraint_residual".into());
    names
}

/// Recovers the road from recorded accelerations `measured_mps2` (row-major, the plant's
/// sensors per sample, at `rate_hz`) with a recovery plant and gains (checked for stability
/// first); records, by name, the recovered road (`road_m`), the recovery model's sensors
/// (`model_*`) and its `constraint_residual`.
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
    config.check()?;
    check_gains(plant, gains)?;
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
    let mut start = plant.equilibrium(&vec![0.0; plant.inputs()])?;
    if formulation == Formulation::Sampled {
        let (m, n) = (plant.inputs(), plant.states());
        let mut system = Sampled {
            plant,
            gains,
            measured: measured_mps2,
            tolerance_m: SAMPLED_TOLERANCE * (config.atol + config.rtol * 1.0),
            rate_hz,
            start,
            ramp_start_s: 0.0,
            ramp_from_m: vec![0.0; m],
            ramp_to_m: vec![0.0; m],
            road: vec![0.0; m],
            dx: vec![0.0; n],
            acc: vec![0.0; s],
        };
        return Ok(integrate(&mut system, measured_mps2.len() / s, rate_hz, config, progress)?);
    }
    start.extend(std::iter::repeat_n(0.0, plant.inputs()));
    let mut system =
        Offline { plant, gains, measured: measured_mps2, rate_hz, formulation, start, measured_now: vec![0.0; s], acc: vec![0.0; s] };
    Ok(integrate(&mut system, measured_mps2.len() / s, rate_hz, config, progress)?)
}

/// Test plant, recovery plant and controller in one state vector.
struct Coupled<'p> {
    test: Memo<'p>,
    recovery: Memo<'p>,
    gains: &'p Gains,
    road: &'p [f64],
    rate_hz: f64,
    formulation: Formulation,
    noise: Option<&'p [f64]>,
    bias: Vec<f64>,
    start: Vec<f64>,
    /// An evaluation's measured (test) accelerations, the recovery model's, the road and the
    /// held noise.
    measured_now: Vec<f64>,
    acc: Vec<f64>,
    road_now: Vec<f64>,
    noise_now: Vec<f64>,
}

impl Coupled<'_> {
    fn sizes(&self) -> (usize, usize, usize) {
        (self.test.plant.states(), self.recovery.plant.states(), self.recovery.plant.inputs())
    }

    /// Evaluates everything into `dy` and the evaluation fields; returns the two constraint
    /// residuals. The measured accelerations are the test plant's plus bias and held noise.
    fn evaluate(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> (f64, f64) {
        let (nt, nr, _) = self.sizes();
        hold_linear(self.road, self.test.plant.inputs(), self.rate_hz, t, &mut self.road_now);
        let (xt, rest) = y.split_at(nt);
        let (xr, u) = rest.split_at(nr);
        let (dxt, rest) = dy.split_at_mut(nt);
        let (dxr, du) = rest.split_at_mut(nr);
        let test_residual = self.test.evaluate(xt, &self.road_now, dxt, &mut self.measured_now);
        if let Some(samples) = self.noise {
            hold_linear(samples, self.measured_now.len(), self.rate_hz, t, &mut self.noise_now);
            for (a, b) in self.measured_now.iter_mut().zip(&self.noise_now) {
                *a += b;
            }
        }
        for (a, b) in self.measured_now.iter_mut().zip(&self.bias) {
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
        self.start.clone()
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
    let road = road.as_slice();
    let noise = measurement.noise_samples(samples, s)?;
    let bias = measurement.bias_for(s)?;
    let mut start = test.equilibrium(&road[..m])?;
    start.extend(recovery.equilibrium(&vec![0.0; m])?);
    start.extend(std::iter::repeat_n(0.0, m));
    let mut system = Coupled {
        test: Memo::new(test),
        recovery: Memo::new(recovery),
        gains,
        road,
        rate_hz,
        formulation,
        noise: noise.as_deref(),
        bias,
        start,
        measured_now: vec![0.0; s],
        acc: vec![0.0; s],
        road_now: vec![0.0; m],
        noise_now: vec![0.0; s],
    };
    Ok(integrate(&mut system, samples, rate_hz, config, progress)?)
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
}
