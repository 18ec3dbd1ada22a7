//! The linear recovery system of thesis eq. 4.9.
//!
//! A model `x' = A x + B u`, `y = C x + D u` runs with the recovered road `u` as its input;
//! the controller `u' = -G u + H (r - y)` (eqs. 4.5-4.7) drives it with the measured
//! accelerations `r`. Combined state `x' = [x; u]` (eq. 4.8):
//!
//! ```text
//! A' = [[A, B], [-H C, -G I - H D]],   B' = [[0], [H]],   C' = [0, I]   (eq. 4.9)
//! ```
//!
//! `G` (1/s) is a scalar times the identity (the thesis's convergence gain, one per road
//! input), `H` (1/s) maps sensor errors (m/s^2) to road rates (m/s): roads x sensors.
//!
//! Recovery from sampled accelerations discretises eq. 4.9 exactly for the chosen hold
//! ([`crate::discretize`]). The combined system is extremely stiff (with the thesis gains a
//! real pole sits at `-G - H D = -3.2e9 rad/s`), which exact discretisation takes in its stride:
//! the per-sample work is two small matrix-vector products, whatever the stiffness.

use crate::discretize::{Discrete, discretize};
pub use crate::stepper::{StateStepper, propagate, state_stepper};

mod sampled;
use crate::{Complex, LinearError, StateSpace, VehicleModel, check_positive};
use nalgebra::{DMatrix, DVector};
use roadrec_signal::{Hold, Record};
pub use sampled::{SampledLinearRecovery, SampledStepper};

/// Controller gains of eq. 4.6.
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// `G`, 1/s: convergence (leak) rate of every road input.
    pub g_per_s: f64,
    /// `H`, 1/s: roads x sensors.
    pub h_per_s: DMatrix<f64>,
}

/// The thesis's quarter-car gains (section 5.1 and 6.2.1): `G = 2`, `H = [8.998e6, 1.075e6]`.
pub const THESIS_G_PER_S: f64 = 2.0;
/// The thesis's quarter-car `H` (body, wheel), 1/s.
pub const THESIS_H_PER_S: [f64; 2] = [8.998e6, 1.075e6];

impl Gains {
    /// The thesis's quarter-car gains.
    pub fn thesis_quarter_car() -> Self {
        Gains { g_per_s: THESIS_G_PER_S, h_per_s: DMatrix::from_row_slice(1, 2, &THESIS_H_PER_S) }
    }

    /// Per-corner gains for any model: road `i` is driven by corner `i`'s body-point and wheel
    /// errors with `[h_body, h_wheel]`, as in the quarter car.
    pub fn per_corner(model: &VehicleModel, g_per_s: f64, h_body_wheel: [f64; 2]) -> Self {
        Self::per_corner_sized(model.roads(), model.outputs(), model.corners.len(), g_per_s, h_body_wheel)
    }

    /// [`Gains::per_corner`] for a model of `roads` inputs and `sensors` outputs ordered body
    /// points of the `corners`, then wheels.
    pub fn per_corner_sized(roads: usize, sensors: usize, corners: usize, g_per_s: f64, h_body_wheel: [f64; 2]) -> Self {
        let mut h = DMatrix::zeros(roads, sensors);
        for i in 0..corners {
            h[(i, i)] = h_body_wheel[0];
            h[(i, corners + i)] = h_body_wheel[1];
        }
        Gains { g_per_s, h_per_s: h }
    }

    /// Gains from a flat list: two values `[h_body, h_wheel]` per corner, or the full
    /// roads x sensors matrix row by row.
    ///
    /// # Errors
    /// A list of another length, non-finite values, `G` not positive.
    pub fn from_list(model: &VehicleModel, g_per_s: f64, h: &[f64]) -> Result<Self, LinearError> {
        check_positive("g_per_s", g_per_s)?;
        if let Some(bad) = h.iter().find(|v| !v.is_finite()) {
            return Err(LinearError::InvalidParameter { name: "h_per_s".into(), value: *bad, expected: "finite numbers" });
        }
        if h.len() == 2 {
            Ok(Gains::per_corner(model, g_per_s, [h[0], h[1]]))
        } else if h.len() == model.roads() * model.outputs() {
            Ok(Gains { g_per_s, h_per_s: DMatrix::from_row_slice(model.roads(), model.outputs(), h) })
        } else {
            Err(LinearError::GainCount { found: h.len(), roads: model.roads(), sensors: model.outputs() })
        }
    }
}

/// The combined system of eq. 4.9.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverySystem {
    /// `A'`, (n + m) x (n + m).
    pub a: DMatrix<f64>,
    /// `B'`, (n + m) x l.
    pub b: DMatrix<f64>,
    /// Model states `n`.
    pub model_states: usize,
    /// Road inputs `m`.
    pub roads: usize,
    /// Sensors `l`.
    pub sensors: usize,
    /// The recovery model, kept to refine the slow poles.
    plant: StateSpace,
    /// The gains.
    gains: Gains,
}

/// Poles smaller than this fraction of the largest are refined (see [`RecoverySystem::poles`]).
const REFINE_BELOW: f64 = 1e-3;

impl RecoverySystem {
    /// Builds eq. 4.9 from the recovery model's state space and the gains.
    ///
    /// # Errors
    /// `H` of the wrong shape.
    pub fn new(model: &StateSpace, gains: &Gains) -> Result<Self, LinearError> {
        let (n, m, l) = (model.states(), model.inputs(), model.outputs());
        let h = &gains.h_per_s;
        if h.nrows() != m || h.ncols() != l {
            return Err(LinearError::GainShape { rows: h.nrows(), cols: h.ncols(), roads: m, sensors: l });
        }
        let mut a = DMatrix::zeros(n + m, n + m);
        a.view_mut((0, 0), (n, n)).copy_from(&model.a);
        a.view_mut((0, n), (n, m)).copy_from(&model.b);
        a.view_mut((n, 0), (m, n)).copy_from(&(-(h * &model.c)));
        let uu = -(h * &model.d) - DMatrix::identity(m, m) * gains.g_per_s;
        a.view_mut((n, n), (m, m)).copy_from(&uu);
        let mut b = DMatrix::zeros(n + m, l);
        b.view_mut((n, 0), (m, l)).copy_from(h);
        Ok(RecoverySystem { a, b, model_states: n, roads: m, sensors: l, plant: model.clone(), gains: gains.clone() })
    }

    /// `g(s) = det((s + G) I + H P(s))`, `P(s) = C (sI - A)^-1 B + D`: the recovery poles are its
    /// zeros (`det(sI - A') = det(sI - A) g(s)`). Evaluated on the plant alone, it keeps full
    /// relative accuracy where `A'` (norm ~3e9) cannot.
    fn characteristic(&self, s: Complex<f64>) -> Complex<f64> {
        let plant = &self.plant;
        let c = plant.c.map(|v| Complex::new(v, 0.0));
        let p = transfer_at(&plant.a, &plant.b, &c, Some(&plant.d), s);
        let h = self.gains.h_per_s.map(|v| Complex::new(v, 0.0));
        let mut m = h * p;
        for i in 0..self.roads {
            m[(i, i)] += s + self.gains.g_per_s;
        }
        m.determinant()
    }

    /// Poles of eq. 4.9 (eigenvalues of `A'`), rad/s, ascending magnitude.
    ///
    /// The eigenvalues of `A'` are accurate to about `eps ||A'||` ~ 1e-6 rad/s in absolute
    /// terms (`||A'||` ~ 3000 h_wheel), which is not enough for the slow drift pairs near
    /// `+-i sqrt(G / mu)` whose real parts are `-1 / (2 mu)` (`mu` an eigenvalue of `H Z0`,
    /// below); at large `H` their Schur values are round-off (two real values of either sign,
    /// or exactly 0: `[1e8, 1e7]` was once refused as unstable for a pole at `0+0i`). They come
    /// instead from the low-frequency series of the plant ([`RecoverySystem::drift_pairs`]),
    /// and replace the `2 roads` smallest Schur values. Where that series does not apply (small
    /// `H`, whose pairs are not slow), poles below 1e-3 of the largest are taken as reciprocals
    /// of the eigenvalues of `A'^-1` or, when `A'` cannot be inverted, refined by Newton's
    /// method on the characteristic function of the plant (see `characteristic`).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        let mut poles = crate::modal::eigenvalues(&self.a).unwrap_or_default();
        poles.sort_by(|x, y| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
        if let Some(drift) = self.drift_pairs() {
            if poles.len() >= drift.len() {
                let mut all: Vec<Complex<f64>> = drift.into_iter().chain(poles.split_off(2 * self.roads)).collect();
                all.sort_by(|x, y| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
                return all;
            }
        }
        let largest = poles.iter().map(|p| p.norm()).fold(0.0, f64::max);
        // The slow poles as reciprocals of the largest eigenvalues of A'^-1, which carry full
        // relative accuracy where they are not clustered; Newton from a real start stays real.
        if let Some(inverse) = self.a.clone().try_inverse() {
            if let Ok(reciprocal) = crate::modal::eigenvalues(&inverse) {
                let slow: Vec<Complex<f64>> =
                    reciprocal.iter().filter(|m| m.norm() > 0.0).map(|m| m.inv()).filter(|p| p.norm() < REFINE_BELOW * largest).collect();
                let fast: Vec<Complex<f64>> = poles.iter().copied().filter(|p| p.norm() >= REFINE_BELOW * largest).collect();
                if slow.len() + fast.len() == poles.len() {
                    let mut poles: Vec<Complex<f64>> = fast.into_iter().chain(slow).collect();
                    poles.sort_by(|x, y| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
                    return poles;
                }
            }
        }
        for p in poles.iter_mut() {
            if p.norm() < REFINE_BELOW * largest && p.norm() > 0.0 {
                if let Some(refined) = self.refine(*p) {
                    *p = refined;
                }
            }
        }
        poles.sort_by(|x, y| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
        poles
    }

    /// The `2 roads` drift poles from the plant's low-frequency series, or `None` where it
    /// does not apply.
    ///
    /// Accelerations of a plant on springs vanish with the road's frequency squared: `P(s) =
    /// C (sI - A)^-1 B + D = sum_{k>=2} P_k s^k`, `P_k = -C A^-(k+1) B` (the Neumann series of
    /// `(sI - A)^-1`; `P_0 = D - C A^-1 B` and `P_1 = -C A^-2 B` vanish), `P_2 = Z0` the static
    /// displacement gains of the sensors. The poles of eq. 4.9 are the zeros of
    /// `g(s) = det((s + G) I + H P(s))`; near `s = 0`, `det(G I + s I + s^2 H Z0) = 0` gives per
    /// eigenvalue `mu` of `H Z0` the pair `s = (-1 +- sqrt(1 - 4 mu G)) / (2 mu)`, i.e.
    /// `-1 / (2 mu) +- i sqrt(G / mu)` for `mu G >> 1` (the quarter car's `mu = h_body +
    /// h_wheel`: both follow the road statically). Each is then refined by Newton's method on
    /// the series through `s^6`, whose terms carry no cancellation (the full `P(s)` at `|s|` ~
    /// 1e-5 is the difference of order-one terms and its rounding, times `H`, would move the
    /// real part by 10 %); the truncation leaves `O(|s|^5)`, far below the real parts.
    /// Applies when the pairs are slow: below 1e-3 of the plant's slowest mode.
    pub fn drift_pairs(&self) -> Option<Vec<Complex<f64>>> {
        let plant = &self.plant;
        let lu = plant.a.clone().lu();
        let mut x = lu.solve(&plant.b)?;
        let scale = plant.c.abs().max() * x.abs().max() + plant.d.abs().max();
        // no double zero at s = 0 (not accelerations of a spring-supported plant): no drift pairs
        if (&plant.d - &plant.c * &x).abs().max() > 1e-9 * scale {
            return None;
        }
        // H P_k for k = 1..=6 (H P_1 vanishes too, to rounding; kept in the series)
        let mut series = Vec::new();
        for _ in 1..=6 {
            x = lu.solve(&x)?;
            series.push(-(&self.gains.h_per_s * (&plant.c * &x)));
        }
        let slowest_mode = crate::modal::eigenvalues(&plant.a).ok()?.iter().map(|p| p.norm()).fold(f64::INFINITY, f64::min);
        let g = self.gains.g_per_s;
        let m = self.roads;
        let mu = crate::modal::eigenvalues(&series[1]).ok()?;
        let characteristic = |s: Complex<f64>| {
            let mut total = DMatrix::<Complex<f64>>::identity(m, m) * (s + g);
            let mut power = Complex::new(1.0, 0.0);
            for term in &series {
                power *= s;
                total += term.map(|v| Complex::new(v, 0.0)) * power;
            }
            total.determinant()
        };
        let mut drift = Vec::with_capacity(2 * m);
        for &mu in mu.iter() {
            if !(mu.norm() > 0.0) {
                return None;
            }
            let root = (Complex::new(1.0, 0.0) - mu * (4.0 * g)).sqrt();
            for sign in [1.0, -1.0] {
                let mut s = (Complex::new(-1.0, 0.0) + root * sign) / (mu * 2.0);
                if !(s.norm() < REFINE_BELOW * slowest_mode) {
                    return None;
                }
                let start = s;
                for _ in 0..40 {
                    let step = 1e-6 * s.norm();
                    let value = characteristic(s);
                    let slope = (characteristic(s + step) - characteristic(s - step)) / (2.0 * step);
                    if !(slope.norm() > 0.0) {
                        break;
                    }
                    let delta = value / slope;
                    s -= delta;
                    if delta.norm() <= 1e-15 * s.norm() {
                        break;
                    }
                }
                // a refinement that wandered keeps the quadratic root
                drift.push(if (s - start).norm() < 1e-3 * start.norm() && s.re.is_finite() { s } else { start });
            }
        }
        Some(drift)
    }

    fn refine(&self, start: Complex<f64>) -> Option<Complex<f64>> {
        let mut s = start;
        for _ in 0..60 {
            let g = self.characteristic(s);
            let step = 1e-7 * s.norm();
            let dg = (self.characteristic(s + step) - self.characteristic(s - step)) / (2.0 * step);
            if !(g.re.is_finite() && g.im.is_finite()) || dg.norm() == 0.0 {
                return None;
            }
            let delta = g / dg;
            s -= delta;
            if delta.norm() <= 1e-13 * s.norm() {
                break;
            }
        }
        // stay near the estimate; a real estimate stays real
        let close = (s - start).norm() <= 0.5 * start.norm();
        (close && s.re.is_finite() && s.im.is_finite()).then(|| if start.im == 0.0 { Complex::new(s.re, 0.0) } else { s })
    }

    /// Refuses gains with any pole at or right of the imaginary axis.
    ///
    /// # Errors
    /// [`LinearError::Unstable`] listing the offending poles.
    pub fn check_stable(&self) -> Result<(), LinearError> {
        let unstable: Vec<(f64, f64)> = self.poles().iter().filter(|p| p.re >= 0.0).map(|p| (p.re, p.im)).collect();
        if unstable.is_empty() { Ok(()) } else { Err(LinearError::Unstable { poles: unstable }) }
    }

    /// Transfer matrix (roads x sensors) from measured accelerations to recovered road at
    /// `frequency_hz`: `C' (j w I - A')^-1 B'`.
    pub fn response(&self, frequency_hz: f64) -> DMatrix<Complex<f64>> {
        let c: DMatrix<Complex<f64>> = {
            let mut c = DMatrix::zeros(self.roads, self.a.nrows());
            c.view_mut((0, self.model_states), (self.roads, self.roads)).fill_with_identity();
            c
        };
        transfer(&self.a, &self.b, &c, None, frequency_hz)
    }

    /// The overall road -> recovered road response (roads x roads) when `test` generates the
    /// accelerations: recovery response times the test model's `C (j w I - A)^-1 B + D`.
    pub fn overall_response(&self, test: &StateSpace, frequency_hz: f64) -> DMatrix<Complex<f64>> {
        let c = test.c.map(|v| Complex::new(v, 0.0));
        let plant = transfer(&test.a, &test.b, &c, Some(&test.d), frequency_hz);
        self.response(frequency_hz) * plant
    }
}

/// `C (j w I - A)^-1 B + D` by an LU solve.
pub(crate) fn transfer(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<Complex<f64>>,
    d: Option<&DMatrix<f64>>,
    frequency_hz: f64,
) -> DMatrix<Complex<f64>> {
    transfer_at(a, b, c, d, Complex::new(0.0, 2.0 * std::f64::consts::PI * frequency_hz))
}

/// `C (s I - A)^-1 B + D` at a complex `s`.
fn transfer_at(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<Complex<f64>>,
    d: Option<&DMatrix<f64>>,
    s: Complex<f64>,
) -> DMatrix<Complex<f64>> {
    let n = a.nrows();
    let mut system: DMatrix<Complex<f64>> = a.map(|v| Complex::new(-v, 0.0));
    for i in 0..n {
        system[(i, i)] += s;
    }
    let rhs = b.map(|v| Complex::new(v, 0.0));
    let x = system.lu().solve(&rhs).unwrap_or_else(|| DMatrix::from_element(n, b.ncols(), Complex::new(f64::NAN, f64::NAN)));
    let mut out = c * x;
    if let Some(d) = d {
        out += d.map(|v| Complex::new(v, 0.0));
    }
    out
}

/// Offline linear recovery: eq. 4.9 discretised for a sample interval and hold.
#[derive(Debug, Clone)]
pub struct LinearRecovery {
    /// The continuous system.
    pub system: RecoverySystem,
    /// Its exact discretisation.
    pub discrete: Discrete,
}

impl LinearRecovery {
    /// Checks stability and discretises.
    ///
    /// # Errors
    /// Unstable gains; a non-positive rate; `H` of the wrong shape.
    pub fn new(model: &StateSpace, gains: &Gains, rate_hz: f64, hold: Hold) -> Result<Self, LinearError> {
        check_positive("rate_hz", rate_hz)?;
        let system = RecoverySystem::new(model, gains)?;
        system.check_stable()?;
        let discrete = discretize(&system.a, &system.b, 1.0 / rate_hz, hold);
        Ok(LinearRecovery { system, discrete })
    }

    /// Recovers the roads from accelerations given row-major (`samples x sensors`), writing
    /// `samples x roads` row-major into `roads_out` (resized). Starts from rest: zero model
    /// state and zero road, i.e. static equilibrium on a road that starts at 0.
    ///
    /// # Errors
    /// A sensor count that does not match.
    pub fn recover_into(&self, accelerations: &[f64], sensors: usize, roads_out: &mut Vec<f64>) -> Result<(), LinearError> {
        if sensors != self.system.sensors || !accelerations.len().is_multiple_of(sensors) {
            return Err(LinearError::Count {
                what: "acceleration channels",
                found: sensors,
                expected: format!("has {} sensors", self.system.sensors),
            });
        }
        let (n, m) = (self.system.model_states, self.system.roads);
        roads_out.clear();
        roads_out.reserve(accelerations.len() / sensors * m);
        propagate(&self.discrete, accelerations, sensors, |_, x| roads_out.extend_from_slice(&x[n..n + m]));
        Ok(())
    }
}

/// A recovery fed one sample at a time, for recordings too long to hold: each sample's roads
/// from the accelerations up to it, equal to the batch recovery's (`recover_into`).
pub trait RecoveryStepper {
    /// Takes the next sample's accelerations (one per sensor) and returns its roads.
    fn step(&mut self, accelerations: &[f64]) -> &[f64];
}

/// [`LinearRecovery`] sample by sample ([`LinearRecovery::stepper`]).
pub struct LinearStepper<'a> {
    states: Box<dyn StateStepper + 'a>,
    roads: std::ops::Range<usize>,
}

impl LinearRecovery {
    /// The recovery sample by sample, from rest as [`LinearRecovery::recover_into`] (the same
    /// kernels: the same roads, bit for bit).
    pub fn stepper(&self) -> LinearStepper<'_> {
        let (n, m) = (self.system.model_states, self.system.roads);
        LinearStepper { states: state_stepper(&self.discrete, self.system.sensors), roads: n..n + m }
    }
}

impl RecoveryStepper for LinearStepper<'_> {
    fn step(&mut self, accelerations: &[f64]) -> &[f64] {
        let roads = self.roads.clone();
        &self.states.step(accelerations)[roads]
    }
}

/// The recovery the gains are designed for, as it runs on samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pipeline {
    /// Eq. 4.9 exactly discretised with the accelerations held linearly ([`LinearRecovery`];
    /// `recover --formulation ode`, the default for linear models).
    LinearHold,
    /// The per-sample high-gain recursion ([`SampledLinearRecovery`]; `--formulation
    /// sampled`, the default for multibody models).
    Sampled,
}

/// Output of [`simulate`]: row-major `samples x sensors` accelerations and `samples x states`.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// Sensor accelerations, m/s^2, row-major.
    pub outputs: Vec<f64>,
    /// States `[q, q']`, row-major.
    pub states: Vec<f64>,
    /// Sensors per row.
    pub sensors: usize,
    /// States per row.
    pub state_count: usize,
}

/// Drives a model with road inputs (row-major `samples x roads`) sampled at `rate_hz` and held
/// with `hold`, from static equilibrium (zero state); exact at the samples for inputs that
/// really follow the hold.
///
/// # Errors
/// A road count that does not match; a non-positive rate.
pub fn simulate(model: &StateSpace, roads: &[f64], road_count: usize, rate_hz: f64, hold: Hold) -> Result<Simulation, LinearError> {
    check_positive("rate_hz", rate_hz)?;
    if road_count != model.inputs() || !roads.len().is_multiple_of(road_count) {
        return Err(LinearError::Count { what: "road inputs", found: road_count, expected: format!("has {}", model.inputs()) });
    }
    let discrete = discretize(&model.a, &model.b, 1.0 / rate_hz, hold);
    let samples = roads.len() / road_count;
    let (n, l) = (model.states(), model.outputs());
    let mut outputs = vec![0.0; samples * l];
    let mut states = vec![0.0; samples * n];
    propagate(&discrete, roads, road_count, |k, x| {
        states[k * n..(k + 1) * n].copy_from_slice(x);
        outputs_into(model, x, &roads[k * road_count..(k + 1) * road_count], &mut outputs[k * l..(k + 1) * l]);
    });
    Ok(Simulation { outputs, states, sensors: l, state_count: n })
}

/// The outputs `y = C x + D w` of `model` at state `x` and inputs `w` into `y`, as [`simulate`]
/// sums them (a stream stepping the same discretisation gives its numbers bit for bit).
pub fn outputs_into(model: &StateSpace, x: &[f64], w: &[f64], y: &mut [f64]) {
    for (i, y) in y.iter_mut().enumerate() {
        let mut sum = 0.0;
        for (j, x) in x.iter().enumerate() {
            sum += model.c[(i, j)] * x;
        }
        for (j, w) in w.iter().enumerate() {
            sum += model.d[(i, j)] * w;
        }
        *y = sum;
    }
}

/// [`simulate`] of a vehicle model as a record of named channels: its sensors
/// (`body_acc_mps2`, ...), its road inputs (`road_m`, `road_front_m`, ...) and its states
/// ([`VehicleModel::state_names`]), one sample per entry of `time_s`.
///
/// # Errors
/// `roads` is not `time_s.len()` samples of the model's road inputs; those of [`simulate`].
pub fn simulate_vehicle(model: &VehicleModel, time_s: &[f64], roads: &[f64], rate_hz: f64, hold: Hold) -> Result<Record, LinearError> {
    let m = model.roads();
    if roads.len() != time_s.len() * m {
        return Err(LinearError::Count {
            what: "road values",
            found: roads.len(),
            expected: format!("are {} samples x {m} roads", time_s.len()),
        });
    }
    let sim = simulate(&model.state_space(), roads, m, rate_hz, hold)?;
    let mut channels = model.sensor_names.clone();
    channels.extend(model.road_names.iter().cloned());
    channels.extend(model.state_names());
    let mut record = Record::with_capacity(channels, time_s.len());
    let mut row = Vec::with_capacity(record.width());
    let (l, n) = (sim.sensors, sim.state_count);
    for (k, &t) in time_s.iter().enumerate() {
        row.clear();
        row.extend_from_slice(&sim.outputs[k * l..(k + 1) * l]);
        row.extend_from_slice(&roads[k * m..(k + 1) * m]);
        row.extend_from_slice(&sim.states[k * n..(k + 1) * n]);
        record.push(t, &row);
    }
    Ok(record)
}

#[cfg(test)]
mod tests;
