//! Kalman filter and Rauch-Tung-Striebel smoother with the road as augmented state.
//!
//! The recovery model `x' = A x + B w`, `y = C x + D w` (any linear model or a linearised
//! corner, any subset of its sensors) is augmented with
//! - each road input `w` as a band-limited random process **in distance**, `w = S / (S + alpha)^2
//!   xi` (`S` = d/dx, `alpha = 2 pi n_min`, two states per road: `w' = -alpha w - alpha s + xi`,
//!   `s' = -alpha s + xi`), `xi` white with two-sided intensity `q_x = 2 pi^2 G_d(n0) n0^2`. Its
//!   one-sided PSD `2 q_x k^2 / (k^2 + alpha^2)^2` (`k = 2 pi n`) is ISO 8608's
//!   `G_d(n0) (n / n0)^-2` (waviness 2) well above `n_min` and falls as `n^2` below it, where
//!   accelerations carry almost no information (a road offset or grade produces none). The
//!   corner `n_min = 0.0025` cycles/m keeps the prior within 10 % of ISO 8608's law over the
//!   whole ISO band from 0.011 cycles/m up (the ratio is `(1 + (n_min/n)^2)^-2`). A corner at
//!   ISO's 0.011 itself would give a quarter of ISO's power there, where an ISO road has most of
//!   it: measured on ISO D-E, 25 s, noise 0.01 m/s^2, body and wheel, the smoother then drifted
//!   68 mm while claiming a 2 mm sigma (2 % of the error inside 2 sigma); at 0.0025, 99.8 %
//!   inside. A flat or `n^-2` prior below the corner would make the road's level a random walk
//!   that the filter pins down only over thousands of seconds, and would let a slow road curve
//!   stand in for an accelerometer bias. Driven at speed `v(t)`, `alpha` becomes `alpha v` and
//!   the time intensity `v q_x` (the road's statistics live on distance, the filter in time);
//! - one accelerometer bias per sensor, a slow random walk `b' = eta` (`--bias` prior and walk).
//!
//! Measurements: `r_k = C x_k + D w_k + b_k + v_k`, `v_k ~ N(0, sigma^2 I)`. The continuous model
//! is discretised exactly over each sample interval (Van Loan 1978: one matrix exponential gives
//! `Phi` and the process covariance `Q`), per speed bucket (0.1 % of speed) for a drive at varying
//! speed. The filter uses the Joseph form; the smoother is the RTS recursion
//! `C_k = P_k Phi^T (P^-_{k+1})^-1`, `z^s_k = z_k + C_k (z^s_{k+1} - z^-_{k+1})`,
//! `P^s_k = P_k + C_k (P^s_{k+1} - P^-_{k+1}) C_k^T`.
//!
//! At constant speed the Riccati recursion converges (the augmented model is detectable: its
//! unobservable common mode decays with the road's `alpha v`); once the gain stops changing
//! (relative 1e-8 per sample) the gains are frozen and each further sample costs a few mat-vec products,
//! no allocation. Noise and road intensity not given are estimated by maximising the innovation
//! log-likelihood (a grid over decades, then Nelder-Mead in log space).

use crate::{LinearError, StateSpace, check_positive};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;
use std::rc::Rc;

mod likelihood;
mod passes;
mod store;
pub use likelihood::log_likelihood;
use likelihood::{LOG_GD, LOG_NOISE, Likelihood};

/// ISO 8608 reference spatial frequency, cycles/m.
pub const N0_CYCLES_PER_M: f64 = 0.1;
/// Lowest admissible estimated noise, m/s^2: below it the model, not the sensor, sets the misfit.
pub const NOISE_FLOOR_MPS2: f64 = 1e-6;

/// Relative change per sample of the gain (forward) and of the information matrix (backward)
/// below which they are frozen. The Riccati recursion converges at twice the slowest filter
/// pole, which for acceleration data sits near the plant's double zero at s = 0, slower still
/// with the road model's low corner at 0.0025 cycles/m: the quarter car's gains at 10 m/s still
/// change by 1e-7 per sample after 100 s and freeze within ten minutes (`benches/kalman.rs`
/// prints where).
const FREEZE: f64 = 1e-8;
/// Speed buckets of the discretisation cache: steps of 0.1 % in speed.
const SPEED_BUCKET: f64 = 1e-3;
/// States per road input in the augmented model.
const ROAD_STATES: usize = 3;

/// Settings of the smoother.
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanConfig {
    /// Sensor noise, 1 sigma, m/s^2 (every sensor); `None`: estimated.
    pub sensor_noise_mps2: Option<f64>,
    /// Road intensity `G_d(n0)`, m^3; `None`: estimated.
    pub road_gd_n0_m3: Option<f64>,
    /// Low corner of the road model in distance, cycles/m (0.0025: within 10 % of ISO 8608's
    /// law from its lower band end, 0.011, up).
    pub n_min_cycles_per_m: f64,
    /// High corner of the road model, cycles/m: above it the road (as the tire envelopes it)
    /// falls off one order faster; ISO 8608's upper band end by default.
    pub n_max_cycles_per_m: f64,
    /// Prior 1-sigma of each accelerometer bias, m/s^2 (0: no bias states).
    pub bias_prior_mps2: f64,
    /// Random-walk intensity of each bias, m/s^2 per sqrt(s).
    pub bias_walk_mps2_per_sqrt_s: f64,
}

impl Default for KalmanConfig {
    fn default() -> Self {
        KalmanConfig {
            sensor_noise_mps2: None,
            road_gd_n0_m3: None,
            n_min_cycles_per_m: 0.0025,
            n_max_cycles_per_m: 2.83,
            bias_prior_mps2: 0.1,
            bias_walk_mps2_per_sqrt_s: 1e-5,
        }
    }
}

/// What the smoother returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Smoothed {
    /// Smoothed roads, row-major `samples x roads`, m.
    pub roads_m: Vec<f64>,
    /// Their 1-sigma, same layout, m.
    pub road_sigma_m: Vec<f64>,
    /// Smoothed bias of each sensor at the first sample, m/s^2 (empty without bias states).
    pub bias_mps2: Vec<f64>,
    /// Sensor noise used, m/s^2.
    pub sensor_noise_mps2: f64,
    /// Road intensity used, m^3.
    pub road_gd_n0_m3: f64,
    /// Innovation log-likelihood at the values used.
    pub log_likelihood: f64,
    /// Which of `sensor_noise_mps2`, `road_gd_n0_m3` were estimated.
    pub estimated: Vec<&'static str>,
    /// Filter passes spent estimating.
    pub likelihood_evaluations: usize,
    /// Samples after which the gains were frozen (`None`: never, e.g. varying speed).
    pub frozen_after: Option<usize>,
}

/// The augmented model for one choice of noise and road intensity.
struct Augmented {
    /// Continuous augmented `A` at unit speed without the road leak (added per speed).
    a: DMatrix<f64>,
    /// Measurement matrix `[C, D, I]`, l x N.
    h: DMatrix<f64>,
    /// Its transpose.
    h_t: DMatrix<f64>,
    /// Measurement noise variance.
    r: f64,
    n: usize,
    m: usize,
    l: usize,
    alpha_per_m: f64,
    beta_per_m: f64,
    road_intensity_m2_per_m: f64,
    bias_walk: f64,
    bias_prior: f64,
    dt: f64,
    /// A model that changes from sample to sample ([`smooth_about`]); `None`: `a` and `h`
    /// hold at every sample.
    varying: Option<Rc<Varying>>,
}

/// A plant linearised along a nominal trajectory, per sample: the discretisation of the
/// interval into it, its measurement matrix and the transition's known input. Computed once
/// and shared by every pass of a likelihood search: `Phi` does not depend on the noise or the
/// road intensity, and `Q` is linear in the intensity (the biases' random walk, which touches
/// no other state, adds `walk^2 dt` to their diagonal exactly).
/// Per sample `k`, column-major blocks one after another.
struct Varying {
    /// `Phi` over the interval into sample `k` (`k = 0`: not used), `N x N`.
    phi: Vec<f64>,
    /// Its transpose.
    phi_t: Vec<f64>,
    /// `Q` at unit road intensity (`road_intensity_m2_per_m = 1`) without the biases' walk.
    q: Vec<f64>,
    /// `[C_k, D_k, I]`, `l x N`.
    h: Vec<f64>,
    /// Its transpose.
    h_t: Vec<f64>,
    /// Known input of the transition into sample `k`, `N` (zero outside the plant's rows).
    input: Vec<f64>,
}

struct Discretised {
    phi: DMatrix<f64>,
    /// `Phi^T`, kept so that products with it need no transposed copy per sample.
    phi_t: DMatrix<f64>,
    q: DMatrix<f64>,
}

impl Augmented {
    fn new(plant: &StateSpace, rate_hz: f64, noise: f64, gd: f64, config: &KalmanConfig) -> Self {
        let (n, m, l) = (plant.states(), plant.inputs(), plant.outputs());
        let nb = if config.bias_prior_mps2 > 0.0 { l } else { 0 };
        let size = n + ROAD_STATES * m + nb;
        let mut a = DMatrix::zeros(size, size);
        a.view_mut((0, 0), (n, n)).copy_from(&plant.a);
        a.view_mut((0, n), (n, m)).copy_from(&plant.b);
        let mut h = DMatrix::zeros(l, size);
        h.view_mut((0, 0), (l, n)).copy_from(&plant.c);
        h.view_mut((0, n), (l, m)).copy_from(&plant.d);
        for i in 0..nb {
            h[(i, n + ROAD_STATES * m + i)] = 1.0;
        }
        Augmented {
            a,
            h_t: h.transpose(),
            h,
            r: noise * noise,
            n,
            m,
            l: nb,
            alpha_per_m: 2.0 * PI * config.n_min_cycles_per_m,
            beta_per_m: 2.0 * PI * config.n_max_cycles_per_m,
            road_intensity_m2_per_m: 2.0 * PI * PI * gd * N0_CYCLES_PER_M * N0_CYCLES_PER_M,
            bias_walk: config.bias_walk_mps2_per_sqrt_s,
            bias_prior: config.bias_prior_mps2,
            dt: 1.0 / rate_hz,
            varying: None,
        }
    }

    fn size(&self) -> usize {
        self.a.nrows()
    }

    /// `Phi` and `Q` over one interval at speed `v` (Van Loan 1978).
    fn discretise(&self, v: f64) -> Discretised {
        self.discretise_with(None, v)
    }

    /// As [`Augmented::discretise`], with the plant's `[A, B]` replaced by `plant_ab`.
    fn discretise_with(&self, plant_ab: Option<&DMatrix<f64>>, v: f64) -> Discretised {
        let size = self.size();
        let (n, m) = (self.n, self.m);
        let mut a = self.a.clone();
        if let Some(ab) = plant_ab {
            a.view_mut((0, 0), (n, n + m)).copy_from(ab);
        }
        let mut qc = DMatrix::zeros(size, size);
        let leak = self.alpha_per_m * v;
        let corner = self.beta_per_m * v;
        let q = self.road_intensity_m2_per_m * v;
        for i in 0..m {
            // s' = -a s + xi, u' = -a u - a s + xi (u = D / (D + a)^2 xi), w' = -b w + b u
            let (w, u, s) = (n + i, n + m + i, n + 2 * m + i);
            a[(w, w)] = -corner;
            a[(w, u)] = corner;
            a[(u, u)] = -leak;
            a[(u, s)] = -leak;
            a[(s, s)] = -leak;
            for (r, c) in [(u, u), (u, s), (s, u), (s, s)] {
                qc[(r, c)] = q;
            }
        }
        for i in 0..self.l {
            qc[(n + ROAD_STATES * m + i, n + ROAD_STATES * m + i)] = self.bias_walk * self.bias_walk;
        }
        let dt = self.dt;
        let mut big = DMatrix::zeros(2 * size, 2 * size);
        big.view_mut((0, 0), (size, size)).copy_from(&(-&a * dt));
        big.view_mut((0, size), (size, size)).copy_from(&(qc * dt));
        big.view_mut((size, size), (size, size)).copy_from(&(a.transpose() * dt));
        let e = big.exp();
        let phi = e.view((size, size), (size, size)).transpose();
        let q = &phi * e.view((0, size), (size, size));
        let q = (&q + q.transpose()) * 0.5;
        Discretised { phi_t: phi.transpose(), phi, q }
    }

    /// Prior covariance at the first sample: the vehicle at rest on the road (1e-5 m, 1e-5
    /// m/s), the road at 0 (the datum accelerations cannot carry), the road's hidden states (its
    /// slope and curvature) from the road model's stationary covariance conditioned on `w = 0`,
    /// the biases unknown. A road that starts on a slope is then no surprise to the filter; a
    /// prior of slope 0 would turn the true initial slope into a permanent grade error.
    fn prior(&self, v: f64) -> DMatrix<f64> {
        let size = self.size();
        let mut p = DMatrix::identity(size, size) * 1e-10;
        let (n, m) = (self.n, self.m);
        let road = self.stationary_road(v);
        for i in 0..m {
            let index = [n + i, n + m + i, n + 2 * m + i];
            for r in 1..3 {
                for c in 1..3 {
                    // conditioned on w = 0: P - P[:, w] P[w, w]^-1 P[w, :]
                    p[(index[r], index[c])] = road[(r, c)] - road[(r, 0)] * road[(0, c)] / road[(0, 0)];
                }
            }
        }
        for i in 0..self.l {
            p[(n + ROAD_STATES * m + i, n + ROAD_STATES * m + i)] = self.bias_prior * self.bias_prior;
        }
        p
    }

    /// Stationary covariance of one road's states `[w, u, s]` at speed `v`: the solution of
    /// `A P + P A^T + Q = 0` (Kronecker form, 9 unknowns).
    fn stationary_road(&self, v: f64) -> DMatrix<f64> {
        let (a, b, q) = (self.alpha_per_m * v, self.beta_per_m * v, self.road_intensity_m2_per_m * v);
        let am = DMatrix::from_row_slice(3, 3, &[-b, b, 0.0, 0.0, -a, -a, 0.0, 0.0, -a]);
        let qm = DMatrix::from_row_slice(3, 3, &[0.0, 0.0, 0.0, 0.0, q, q, 0.0, q, q]);
        let i3 = DMatrix::<f64>::identity(3, 3);
        let lhs = am.kronecker(&i3) + i3.kronecker(&am);
        let rhs = DVector::from_iterator(9, qm.transpose().iter().map(|v| -v));
        let x = lhs.lu().solve(&rhs).unwrap_or_else(|| DVector::zeros(9));
        let p = DMatrix::from_row_slice(3, 3, x.as_slice());
        (&p + p.transpose()) * 0.5
    }
}

/// Checks the inputs shared by every entry point.
fn check(plant: &StateSpace, y: &[f64], sensors: usize, rate_hz: f64, speed: &[f64]) -> Result<usize, LinearError> {
    check_positive("rate_hz", rate_hz)?;
    if sensors != plant.outputs() || sensors == 0 || !y.len().is_multiple_of(sensors) {
        return Err(LinearError::Count {
            what: "acceleration channels",
            found: sensors,
            expected: format!("has {} sensors", plant.outputs()),
        });
    }
    let samples = y.len() / sensors;
    if samples < 2 {
        return Err(LinearError::Count { what: "samples", found: samples, expected: "smoother needs at least 2".into() });
    }
    if speed.len() != samples {
        return Err(LinearError::Count { what: "speeds", found: speed.len(), expected: format!("has {samples} samples") });
    }
    if let Some(bad) = speed.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        return Err(LinearError::InvalidParameter {
            name: "speed_mps".into(),
            value: *bad,
            expected: "positive and finite at every sample",
        });
    }
    if let Some(bad) = y.iter().find(|v| !v.is_finite()) {
        return Err(LinearError::InvalidParameter { name: "acceleration".into(), value: *bad, expected: "finite" });
    }
    Ok(samples)
}

/// Smooths the roads from accelerations (row-major `samples x sensors`, the plant's outputs in
/// order) recorded at `rate_hz` at speeds `speed_mps` (one per sample).
///
/// # Errors
/// Sizes that do not match; non-positive rate, speed or given noise/intensity; non-finite data;
/// an estimation that fails.
pub fn smooth(
    plant: &StateSpace,
    y: &[f64],
    sensors: usize,
    rate_hz: f64,
    speed_mps: &[f64],
    config: &KalmanConfig,
) -> Result<Smoothed, LinearError> {
    check(plant, y, sensors, rate_hz, speed_mps)?;
    if let Some(v) = config.sensor_noise_mps2 {
        check_positive("sensor_noise_mps2", v)?;
    }
    if let Some(v) = config.road_gd_n0_m3 {
        check_positive("road_gd_n0_m3", v)?;
    }
    check_positive("n_min_cycles_per_m", config.n_min_cycles_per_m)?;
    crate::check_non_negative("bias_prior_mps2", config.bias_prior_mps2)?;
    crate::check_non_negative("bias_walk_mps2_per_sqrt_s", config.bias_walk_mps2_per_sqrt_s)?;
    let problem = Likelihood { plant, y, sensors, rate_hz, speed: speed_mps, config, evaluations: std::cell::Cell::new(0), varying: None };
    let mut estimated = Vec::new();
    let mut axes: Vec<(f64, f64)> = Vec::new();
    if config.sensor_noise_mps2.is_none() {
        estimated.push("sensor_noise_mps2");
        axes.push(LOG_NOISE);
    }
    if config.road_gd_n0_m3.is_none() {
        estimated.push("road_gd_n0_m3");
        axes.push(LOG_GD);
    }
    let best = likelihood::estimate(&problem, &axes)?;
    let (noise, gd) = problem.values(&best);
    let model = Augmented::new(plant, rate_hz, noise, gd, config);
    let pass = model.run(y, sensors, speed_mps, true);
    let (Some((roads_m, road_sigma_m, bias_mps2)), true) = (pass.smoothed, pass.log_likelihood.is_finite()) else {
        return Err(LinearError::FilterBreakdown { noise_mps2: noise, gd_n0_m3: gd });
    };
    let (log_likelihood, frozen_after) = (pass.log_likelihood, pass.frozen_after);
    Ok(Smoothed {
        roads_m,
        road_sigma_m,
        bias_mps2,
        sensor_noise_mps2: noise,
        road_gd_n0_m3: gd,
        log_likelihood,
        estimated,
        likelihood_evaluations: problem.evaluations.get(),
        frozen_after,
    })
}

#[cfg(test)]
mod tests;

/// A nonlinear plant linearised along a nominal trajectory `(x_k, w_k)`: per sample `k`,
/// `dx' = A_k dx + B_k (w - w_k)`, `y = y_k + C_k dx + D_k (w - w_k)` for the state's
/// deviation `dx` from the nominal.
pub struct Trajectory<'a> {
    /// `A_k, B_k, C_k, D_k` at each sample's nominal state and road (the sensors used only).
    pub models: &'a [StateSpace],
    /// The nominal roads `w_k`, row-major `samples x roads`, m.
    pub road_m: &'a [f64],
    /// The nominal sensor accelerations `y_k`, row-major `samples x sensors`, m/s^2.
    pub acc_mps2: &'a [f64],
    /// Noise (m/s^2) and road intensity (m^3) that a likelihood search starts from (the
    /// previous step's estimate) for those the configuration does not give.
    pub guess: (f64, f64),
}

/// Smooths the roads from accelerations `y` about a nominal trajectory: one step of an
/// iterated extended smoother. The road keeps its prior on the whole road `w`, not on the
/// deviation `w - w_k`, so the step is a Gauss-Newton step of the same estimate that
/// [`smooth`] makes for a linear plant. Over the interval into sample `k` the plant runs on
/// the mean of the linearisations at `k - 1` and `k`, discretised exactly with the road state
/// (Van Loan); the nominal road enters as a known input `-B w(t)`, linear between samples
/// (first-order hold); the measurement is `y_k - y~_k + D_k w_k = [C_k, D_k, I] z_k + v_k`.
/// The noise and road intensity not given are estimated by the innovation likelihood, by
/// Nelder-Mead from `trajectory.guess` (no decade grid: the guess is the previous step's
/// estimate); each search pass reuses the discretisations.
///
/// # Errors
/// As [`smooth`]; models, nominal roads or accelerations that do not match the samples.
pub fn smooth_about(
    trajectory: &Trajectory<'_>,
    y: &[f64],
    sensors: usize,
    rate_hz: f64,
    speed_mps: &[f64],
    config: &KalmanConfig,
) -> Result<Smoothed, LinearError> {
    let Some(first) = trajectory.models.first() else {
        return Err(LinearError::Count { what: "linearisations", found: 0, expected: "needs one per sample".into() });
    };
    let samples = check(first, y, sensors, rate_hz, speed_mps)?;
    let (n, m) = (first.states(), first.inputs());
    if trajectory.models.len() != samples || trajectory.road_m.len() != samples * m || trajectory.acc_mps2.len() != y.len() {
        return Err(LinearError::Count {
            what: "linearisations",
            found: trajectory.models.len(),
            expected: format!("needs one per sample ({samples}), with as many nominal roads and accelerations"),
        });
    }
    if let Some(bad) = trajectory.models.iter().find(|s| s.states() != n || s.inputs() != m || s.outputs() != sensors) {
        return Err(LinearError::Count { what: "states", found: bad.states(), expected: format!("has {n} at every sample") });
    }
    let (guess_noise, guess_gd) = trajectory.guess;
    check_positive("sensor_noise_mps2", config.sensor_noise_mps2.unwrap_or(guess_noise))?;
    check_positive("road_gd_n0_m3", config.road_gd_n0_m3.unwrap_or(guess_gd))?;
    // the discretisations at unit road intensity, without the biases' walk
    let mut unit = Augmented::new(first, rate_hz, 1.0, 1.0, config);
    unit.road_intensity_m2_per_m = 1.0;
    unit.bias_walk = 0.0;
    let (size, dt) = (unit.size(), 1.0 / rate_hz);
    let template = unit.h.clone();
    let (nn, nl) = (size * size, size * sensors);
    let mut varying = Varying {
        phi: Vec::with_capacity(samples * nn),
        phi_t: Vec::with_capacity(samples * nn),
        q: Vec::with_capacity(samples * nn),
        h: Vec::with_capacity(samples * nl),
        h_t: Vec::with_capacity(samples * nl),
        input: Vec::with_capacity(samples * size),
    };
    let mut measured = y.to_vec();
    let road = |k: usize| DVector::from_column_slice(&trajectory.road_m[k * m..(k + 1) * m]);
    let mut ab = DMatrix::zeros(n, n + m);
    for (k, ss) in trajectory.models.iter().enumerate() {
        let mut h = template.clone();
        h.view_mut((0, 0), (sensors, n)).copy_from(&ss.c);
        h.view_mut((0, n), (sensors, m)).copy_from(&ss.d);
        varying.h.extend_from_slice(h.as_slice());
        varying.h_t.extend_from_slice(h.transpose().as_slice());
        let offset = &ss.d * road(k);
        for i in 0..sensors {
            measured[k * sensors + i] += offset[i] - trajectory.acc_mps2[k * sensors + i];
        }
        let mut input = DVector::zeros(size);
        if k > 0 {
            let before = &trajectory.models[k - 1];
            let a = (&before.a + &ss.a) * 0.5;
            let b = (&before.b + &ss.b) * 0.5;
            let held = crate::discretize::discretize(&a, &b, dt, roadrec_signal::Hold::Linear);
            let g = -(&held.gamma_now * road(k - 1) + &held.gamma_next * road(k));
            input.rows_mut(0, n).copy_from(&g);
            ab.view_mut((0, 0), (n, n)).copy_from(&a);
            ab.view_mut((0, n), (n, m)).copy_from(&b);
        }
        let exact =
            if k > 0 { unit.discretise_with(Some(&ab), 0.5 * (speed_mps[k - 1] + speed_mps[k])) } else { unit.discretise(speed_mps[0]) };
        varying.phi.extend_from_slice(exact.phi.as_slice());
        varying.phi_t.extend_from_slice(exact.phi_t.as_slice());
        varying.q.extend_from_slice(exact.q.as_slice());
        varying.input.extend_from_slice(input.as_slice());
    }
    let varying = Rc::new(varying);
    let problem = Likelihood {
        plant: first,
        y: &measured,
        sensors,
        rate_hz,
        speed: speed_mps,
        config,
        evaluations: std::cell::Cell::new(0),
        varying: Some(varying.clone()),
    };
    let mut estimated = Vec::new();
    let (mut axes, mut start) = (Vec::new(), Vec::new());
    if config.sensor_noise_mps2.is_none() {
        estimated.push("sensor_noise_mps2");
        axes.push(LOG_NOISE);
        start.push(guess_noise.log10());
    }
    if config.road_gd_n0_m3.is_none() {
        estimated.push("road_gd_n0_m3");
        axes.push(LOG_GD);
        start.push(guess_gd.log10());
    }
    let best = likelihood::refine(&problem, &start)?;
    let (noise, gd) = problem.values(&best);
    let mut model = Augmented::new(first, rate_hz, noise, gd, config);
    model.varying = Some(varying);
    let pass = model.run(&measured, sensors, speed_mps, true);
    let (Some((roads_m, road_sigma_m, bias_mps2)), true) = (pass.smoothed, pass.log_likelihood.is_finite()) else {
        return Err(LinearError::FilterBreakdown { noise_mps2: noise, gd_n0_m3: gd });
    };
    Ok(Smoothed {
        roads_m,
        road_sigma_m,
        bias_mps2,
        sensor_noise_mps2: noise,
        road_gd_n0_m3: gd,
        log_likelihood: pass.log_likelihood,
        estimated,
        likelihood_evaluations: problem.evaluations.get(),
        frozen_after: None,
    })
}
