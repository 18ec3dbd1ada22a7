//! Gains from the model alone (`roadrec tune --method model`): no road and no recording, only
//! the plant's state space, the speed, the road class, the sensors' noise, the record length and
//! the recovery as it will run on samples.
//!
//! The gains minimise the expected mean-square recovery error over a record of `duration_s`,
//! computed exactly for the sampled pipeline as roadrec runs it: each road the Kalman
//! smoother's prior for ISO 8608 with waviness w = 2 ([`crate::kalman`]: the `n^-2` law between
//! its low and high corners, of intensity `2 pi^2 G_d(n0) n0^2 v`, discretised exactly per
//! sample and started from its stationary statistics), heights taken relative to the first
//! sample (as a record starts), the plant driven by the road held linearly (exact
//! first-order-hold discretisation, as `simulate` drives it), white noise of RMS `noise_mps2`
//! on each used sensor, the recovery of [`Pipeline`] started at rest, and optionally a high pass
//! on both roads (`highpass`). All of it is one linear system `z_{k+1} = F z_k + (road and noise
//! innovations)` from a known start covariance `P_0`, so `P_{k+1} = F P_k F^T + Q` and the sum
//! over the record `S_N = sum_{k<N} P_k` come by binary doubling in `log2 N` products:
//!
//! ```text
//! P_{a+b} = P_a + F^a P_b F^aT      S_{a+b} = S_a + b P_a + F^a S_b F^aT      (from P_0 = 0)
//! S_N += sum_{k<N} F^k P_0 F^kT     (the start covariance, by the same recursion)
//! J = log10( mean_k E[(u_k - rho_k)^2] / mean_k E[rho_k^2] ) + stability,   rho = w - w_0
//! ```
//!
//! The covariance is carried in difference coordinates (the recovery's state minus what it
//! recovers in the twin world), so the error is a state and not the small difference of two
//! large variances.
//!
//! This one number holds what a gain choice trades: the in-band tracking of `T(z)`, the floor
//! the linear hold of the accelerations puts under the ODE recovery, the start of the record (a
//! road already moving under a recovery at rest: what the drift pair `-G/(2K) +- i sqrt(G/K)`
//! must follow, the larger `K` the better), the noise the gains pass on, and the accuracy of
//! the discretised recovery matrices themselves at large gains (the prediction uses the very
//! matrices the recovery runs). `stability` is the tuner's margin term on the non-drift poles
//! of eq. 4.9 ([`crate::tune::drift_excluded`]). Each road is an independent walk (the left and
//! right tracks of a real road are partly correlated; independence is the conservative case
//! for the modes that separate them).
//!
//! The search is the misfit tuner's: a half-decade grid of the used kinds' gains, then
//! Nelder-Mead on `log10 h` from its best point.

use crate::discretize::discretize;
pub use crate::recovery::Pipeline;
use crate::recovery::{Gains, LinearRecovery, RecoverySystem, SampledLinearRecovery};
use crate::tune::drift_excluded;
use crate::{LinearError, StateSpace, check_non_negative, check_positive};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use nalgebra::DMatrix;
use roadrec_signal::Hold;
use serde::Serialize;

/// ISO 8608's reference spatial frequency, cycles/m.
const N0_CYCLES_PER_M: f64 = 0.1;

/// Settings of the model-only design.
#[derive(Debug, Clone)]
pub struct ModelGainsConfig {
    /// (default: 2 1/s) the fixed `G`.
    pub g_per_s: f64,
    /// (default: 10 m/s) the speed the road is driven at.
    pub speed_mps: f64,
    /// (default: 256e-6 m^3, class C) `G_d(n0)`; only its ratio to the noise matters.
    pub gd_n0_m3: f64,
    /// (default: 0) white noise of each used sensor, RMS m/s^2.
    pub noise_mps2: f64,
    /// (default: 512 Hz) sample rate of the recordings the gains are for.
    pub rate_hz: f64,
    /// (default: 156 s, the thesis's 1560 m at 10 m/s) length of the records.
    pub duration_s: f64,
    /// (default: 0.5 1/s) stability margin of the non-drift poles.
    pub margin_per_s: f64,
    /// (default: 1e3 .. 1e10 1/s) bounds of each gain.
    pub bounds_h_per_s: [f64; 2],
    /// (default: the linear hold) the recovery the gains are for.
    pub pipeline: Pipeline,
    /// (default: none, the raw error) the high pass `(order, cutoff_hz)` both roads pass
    /// before they are compared, as `recover --highpass-hz` compares them (zero phase there;
    /// here the causal cascade of the filter with itself, which has the same magnitude `|H|^2`
    /// and so the same variance for a stationary error).
    pub highpass: Option<(usize, f64)>,
}

impl Default for ModelGainsConfig {
    fn default() -> Self {
        ModelGainsConfig {
            g_per_s: 2.0,
            speed_mps: 10.0,
            gd_n0_m3: 256e-6,
            noise_mps2: 0.0,
            rate_hz: 512.0,
            duration_s: 156.0,
            margin_per_s: 0.5,
            bounds_h_per_s: [1e3, 1e10],
            pipeline: Pipeline::LinearHold,
            highpass: None,
        }
    }
}

/// The designed gains and their predicted figures.
#[derive(Debug, Clone, Serialize)]
pub struct ModelGains {
    /// `G`, 1/s.
    pub g_per_s: f64,
    /// `[h_body, h_wheel]`, 1/s (0 for a kind not used).
    pub h_per_s: [f64; 2],
    /// The objective `J` at the gains.
    pub penalty: f64,
    /// The predicted figures at the gains.
    pub prediction: Prediction,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Every evaluation `(h, J)` in order (the search's convergence).
    pub history: Vec<crate::tune::Evaluation>,
}

/// The predicted figures of one gain choice: root mean squares over the record and the roads.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Prediction {
    /// Recovery error from the road (tracking, hold, start, drift), m.
    pub road_error_m: f64,
    /// Recovery error from the sensor noise, m.
    pub noise_error_m: f64,
    /// The road's own RMS over the record (relative to its first sample), m.
    pub road_rms_m: f64,
    /// Stability margin term (0 when every non-drift pole lies left of `-margin`).
    pub stability: f64,
}

impl Prediction {
    /// The total RMS error, m.
    pub fn error_m(&self) -> f64 {
        self.road_error_m.hypot(self.noise_error_m)
    }
}

/// `(P_N, S_N)` of `P_{k+1} = F P_k F^T + Q` from `P_0 = 0`, `S_N = sum_{k<N} P_k`, by binary
/// doubling.
fn summed_covariance(f: &DMatrix<f64>, q: &DMatrix<f64>, samples: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    type Block = (usize, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);
    let n = f.nrows();
    // a block of `len` steps: (len, P_len, S_len, F^len);
    // combine(a, b): P = P_a + F^a P_b F^aT, S = S_a + b P_a + F^a S_b F^aT, F^(a+b) = F^a F^b
    let combine = |a: &Block, b: &Block| -> Block {
        let fa_t = a.3.transpose();
        let p = &a.1 + &a.3 * &b.1 * &fa_t;
        let s = &a.2 + &a.1 * b.0 as f64 + &a.3 * &b.2 * &fa_t;
        (a.0 + b.0, p, s, &a.3 * &b.3)
    };
    let mut block: Block = (1, q.clone(), DMatrix::zeros(n, n), f.clone());
    let mut acc: Option<Block> = None;
    let mut left = samples;
    while left > 0 {
        if left & 1 == 1 {
            acc = Some(match acc {
                None => block.clone(),
                Some(a) => combine(&a, &block),
            });
        }
        left >>= 1;
        if left > 0 {
            block = combine(&block, &block);
        }
    }
    acc.map(|a| (a.1, a.2)).unwrap_or_else(|| (DMatrix::zeros(n, n), DMatrix::zeros(n, n)))
}

/// States per road: the band-limited road `[w, u, s]` and its height at the first sample `w0`.
const ROAD_STATES: usize = 4;

/// One road of the smoother's prior ([`crate::kalman`]: `s' = -a s + xi`, `u' = -a u - a s + xi`,
/// `w' = -b w + b u`, `a = 2 pi n_min v`, `b = 2 pi n_max v`, `xi` of intensity
/// `2 pi^2 G_d(n0) n0^2 v`) discretised exactly over `dt` (Van Loan 1978): `(Phi, Q)` on
/// `[w, u, s]`, and the stationary covariance.
fn road_process(config: &ModelGainsConfig) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let prior = crate::kalman::KalmanConfig::default();
    let v = config.speed_mps;
    let (a, b) = (2.0 * std::f64::consts::PI * prior.n_min_cycles_per_m * v, 2.0 * std::f64::consts::PI * prior.n_max_cycles_per_m * v);
    let q = 2.0 * std::f64::consts::PI.powi(2) * config.gd_n0_m3 * N0_CYCLES_PER_M.powi(2) * v;
    let dyn_a = DMatrix::from_row_slice(3, 3, &[-b, b, 0.0, 0.0, -a, -a, 0.0, 0.0, -a]);
    let mut qc = DMatrix::zeros(3, 3);
    for (r, c) in [(1, 1), (1, 2), (2, 1), (2, 2)] {
        qc[(r, c)] = q;
    }
    let dt = 1.0 / config.rate_hz;
    let mut big = DMatrix::zeros(6, 6);
    big.view_mut((0, 0), (3, 3)).copy_from(&(-&dyn_a * dt));
    big.view_mut((0, 3), (3, 3)).copy_from(&(qc * dt));
    big.view_mut((3, 3), (3, 3)).copy_from(&(dyn_a.transpose() * dt));
    let e = big.exp();
    let phi = e.view((3, 3), (3, 3)).transpose();
    let q = &phi * e.view((0, 3), (3, 3));
    let q = (&q + q.transpose()) * 0.5;
    // stationary: the sum of Phi^j Q Phi^jT over many correlation times (1 / a)
    let steps = ((40.0 / (a * dt)).ceil() as usize).next_power_of_two();
    let stationary = summed_covariance(&phi, &q, steps).0;
    (phi, q, stationary)
}

mod pipe;
use pipe::Pipe;

struct Objective<'a> {
    plant: &'a StateSpace,
    used: &'a [usize],
    kinds: [bool; 2],
    pattern: &'a dyn Fn([f64; 2]) -> Gains,
    config: &'a ModelGainsConfig,
    samples: usize,
    evaluations: std::cell::Cell<usize>,
    history: std::cell::RefCell<Vec<crate::tune::Evaluation>>,
}

impl Objective<'_> {
    fn h(&self, p: &[f64]) -> [f64; 2] {
        let mut it = p.iter();
        let mut h = [0.0; 2];
        for (kind, value) in self.kinds.iter().zip(h.iter_mut()) {
            if *kind {
                *value = 10f64.powf(*it.next().unwrap_or(&6.0));
            }
        }
        h
    }

    fn gains(&self, h: [f64; 2]) -> Gains {
        let mut gains = (self.pattern)(h);
        for j in 0..gains.h_per_s.ncols() {
            if !self.used.contains(&j) {
                gains.h_per_s.column_mut(j).fill(0.0);
            }
        }
        gains
    }

    fn predict(&self, gains: &Gains) -> Option<Prediction> {
        let system = RecoverySystem::new(self.plant, gains).ok()?;
        let poles = system.poles();
        if poles.iter().any(|p| !(p.re < 0.0)) {
            return None;
        }
        let roads = self.plant.inputs();
        let margin = self.config.margin_per_s;
        let stability = drift_excluded(&poles, roads).iter().map(|p| ((p.re + margin).max(0.0) / margin).powi(2)).sum();
        let pipe = Pipe::new(self.plant, gains, self.config)?;
        let c = self.config;
        let road_error_m = pipe.mean_square(&pipe.error, &pipe.road_q, Some(&pipe.start), self.samples).sqrt();
        let road_rms_m = pipe.mean_square(&pipe.relative_road, &pipe.road_q, Some(&pipe.start), self.samples).sqrt();
        let noise_error_m = if c.noise_mps2 > 0.0 {
            let mut noise_in = pipe.noise_in.clone();
            for j in 0..noise_in.ncols() {
                if !self.used.contains(&j) {
                    noise_in.column_mut(j).fill(0.0);
                }
            }
            let q = &noise_in * noise_in.transpose() * c.noise_mps2.powi(2);
            pipe.mean_square(&pipe.error, &q, None, self.samples).sqrt()
        } else {
            0.0
        };
        let all_finite = [road_error_m, noise_error_m, road_rms_m].iter().all(|v| v.is_finite());
        all_finite.then_some(Prediction { road_error_m, noise_error_m, road_rms_m, stability })
    }

    fn value(&self, p: &[f64]) -> f64 {
        self.evaluations.set(self.evaluations.get() + 1);
        let [lo, hi] = self.config.bounds_h_per_s.map(f64::log10);
        let h = self.h(p);
        let value = if p.iter().any(|v| !(lo..=hi).contains(v)) {
            f64::INFINITY
        } else {
            match self.predict(&self.gains(h)) {
                Some(q) => total(&q),
                None => f64::INFINITY,
            }
        };
        self.history.borrow_mut().push(crate::tune::Evaluation { h_per_s: h, penalty: value.min(crate::tune::UNSTABLE_PENALTY) });
        value
    }
}

fn total(q: &Prediction) -> f64 {
    (q.error_m() / q.road_rms_m).powi(2).max(1e-300).log10() + q.stability
}

struct Cost<'a, 'b>(&'a Objective<'b>);

impl CostFunction for Cost<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.0.value(p).min(1e300))
    }
}

fn check(config: &ModelGainsConfig) -> Result<usize, LinearError> {
    check_positive("g_per_s", config.g_per_s)?;
    check_positive("speed_mps", config.speed_mps)?;
    check_positive("gd_n0_m3", config.gd_n0_m3)?;
    check_positive("rate_hz", config.rate_hz)?;
    check_positive("duration_s", config.duration_s)?;
    check_non_negative("noise_mps2", config.noise_mps2)?;
    check_positive("margin_per_s", config.margin_per_s)?;
    let [lo, hi] = config.bounds_h_per_s;
    check_positive("bounds_h_per_s", lo)?;
    if !(hi > lo && hi.is_finite()) {
        return Err(LinearError::InvalidParameter {
            name: "bounds_h_per_s upper".into(),
            value: hi,
            expected: "a finite bound above the lower one",
        });
    }
    let samples = (config.duration_s * config.rate_hz).round();
    if !(2.0..=1e10).contains(&samples) {
        return Err(LinearError::InvalidParameter {
            name: "duration_s * rate_hz".into(),
            value: samples,
            expected: "at least two samples in the record (and at most 1e10)",
        });
    }
    Ok(samples as usize)
}

fn objective_for<'a>(
    plant: &'a StateSpace,
    used: &'a [usize],
    is_body: &dyn Fn(usize) -> bool,
    pattern: &'a dyn Fn([f64; 2]) -> Gains,
    config: &'a ModelGainsConfig,
) -> Result<Objective<'a>, LinearError> {
    if used.is_empty() || used.iter().any(|&j| j >= plant.outputs()) {
        return Err(LinearError::Sensors { used: used.to_vec(), sensors: plant.outputs() });
    }
    let samples = check(config)?;
    let kinds = [used.iter().any(|&j| is_body(j)), used.iter().any(|&j| !is_body(j))];
    Ok(Objective {
        plant,
        used,
        kinds,
        pattern,
        config,
        samples,
        evaluations: std::cell::Cell::new(0),
        history: std::cell::RefCell::new(Vec::new()),
    })
}

/// The predicted figures of a given gain choice for the sensors `used` (`None` when unstable).
///
/// # Errors
/// Invalid settings; no used sensor.
pub fn predict(plant: &StateSpace, gains: &Gains, used: &[usize], config: &ModelGainsConfig) -> Result<Option<Prediction>, LinearError> {
    let pattern = |_h: [f64; 2]| gains.clone();
    let objective = objective_for(plant, used, &|_| true, &pattern, config)?;
    Ok(objective.predict(gains))
}

/// Designs `[h_body, h_wheel]` for the sensors `used` (indices into the plant's outputs, their
/// kind from `is_body`) from the model alone; `pattern` spreads the two gains over the corners
/// ([`Gains::per_corner`]).
///
/// # Errors
/// Invalid settings; no used sensor; no stable gains within the bounds
/// ([`LinearError::NoStableGains`]); an optimiser failure.
pub fn design(
    plant: &StateSpace,
    used: &[usize],
    is_body: &dyn Fn(usize) -> bool,
    pattern: &dyn Fn([f64; 2]) -> Gains,
    config: &ModelGainsConfig,
) -> Result<ModelGains, LinearError> {
    let objective = objective_for(plant, used, is_body, pattern, config)?;
    let dims = objective.kinds.iter().filter(|k| **k).count();
    let [lo, hi] = config.bounds_h_per_s.map(f64::log10);
    let steps = ((hi - lo) * 2.0).floor() as usize;
    let axis: Vec<f64> = (0..=steps).map(|i| lo + 0.5 * i as f64).collect();
    let mut grid: Vec<Vec<f64>> = vec![Vec::new()];
    for _ in 0..dims {
        grid = grid.into_iter().flat_map(|g| axis.iter().map(move |d| [g.clone(), vec![*d]].concat())).collect();
    }
    let (mut best, mut best_value) = (Vec::new(), f64::INFINITY);
    for point in grid {
        let value = objective.value(&point);
        if value < best_value {
            (best, best_value) = (point, value);
        }
    }
    if !best_value.is_finite() {
        return Err(LinearError::NoStableGains { bounds_h_per_s: config.bounds_h_per_s });
    }
    let mut simplex = vec![best.clone()];
    for i in 0..dims {
        let mut v = best.clone();
        v[i] -= 0.25;
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-6)
        .map_err(|e| LinearError::Optimiser { what: "gains from the model", message: e.to_string() })?;
    let result = Executor::new(Cost(&objective), solver)
        .configure(|s| s.max_iters(200))
        .run()
        .map_err(|e| LinearError::Optimiser { what: "gains from the model", message: e.to_string() })?;
    if let Some(p) = result.state.best_param {
        if objective.value(&p) <= best_value {
            best = p;
        }
    }
    let h = objective.h(&best);
    let q = objective.predict(&objective.gains(h)).ok_or(LinearError::DesignedUnstable)?;
    Ok(ModelGains {
        g_per_s: config.g_per_s,
        h_per_s: h,
        penalty: total(&q),
        prediction: q,
        evaluations: objective.evaluations.get(),
        history: objective.history.borrow().clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::QuarterCarParams;

    /// The doubling sum equals the plain recursion (to rounding) for a length that is not a
    /// power of two.
    #[test]
    fn doubling_sum_matches_the_recursion() {
        let f = DMatrix::from_row_slice(2, 2, &[0.9, 0.2, -0.1, 0.95]);
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.3, 0.3, 0.5]);
        let mut p = DMatrix::zeros(2, 2);
        let mut s = DMatrix::zeros(2, 2);
        for _ in 0..37 {
            s += &p;
            p = &f * &p * f.transpose() + &q;
        }
        let (fast_p, fast_s) = summed_covariance(&f, &q, 37);
        assert!((fast_s - s).norm() < 1e-12 * p.norm() * 37.0);
        assert!((fast_p - &p).norm() < 1e-12 * p.norm());
    }

    /// A random walk observed without a vehicle: with `F = 1` the walk's own mean square
    /// over `k < N` is `q (N - 1) / 2`, the normalisation the objective uses.
    #[test]
    fn a_random_walk_has_mean_square_q_n_minus_one_over_two() {
        let f = DMatrix::from_element(1, 1, 1.0);
        let q = DMatrix::from_element(1, 1, 2.5);
        let (_, s) = summed_covariance(&f, &q, 1000);
        assert!((s[(0, 0)] / 1000.0 - 2.5 * 999.0 / 2.0).abs() < 1e-9);
    }

    fn normal(rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
        rand_distr::Distribution::sample(&rand_distr::StandardNormal, rng)
    }

    /// Causal second-order sections (transposed direct form II) from rest.
    fn causal(sos: &roadrec_signal::butterworth::Sos, x: &[f64]) -> Vec<f64> {
        let mut y = x.to_vec();
        for s in &sos.sections {
            let (mut s1, mut s2) = (0.0, 0.0);
            for v in y.iter_mut() {
                let input = *v;
                let out = s.b[0] * input + s1;
                s1 = s.b[1] * input - s.a[0] * out + s2;
                s2 = s.b[2] * input - s.a[1] * out;
                *v = out;
            }
        }
        y
    }

    /// The prediction against Monte Carlo, independently of the covariance algebra: roads drawn
    /// from the same prior (the stationary start, then the exact discrete process), driven
    /// through `simulate` and recovered by [`LinearRecovery`] as `recover` does; sensor noise
    /// recovered on its own (the pipeline is linear); the mean square error over the record and
    /// the seeds, raw and after a causal high pass applied twice (order 4, 0.5 Hz). Quarter car,
    /// thesis gains, 20 s records at 512 Hz, 64 seeds. Tolerances from the estimate's own
    /// spread: the raw errors are a slow drift (about one degree of freedom per seed: 1 sigma
    /// of 18 % on the mean square, 9 % on the RMS; 30 % allowed); the high-passed errors have
    /// tens of degrees of freedom per seed (3 % allowed). Measured: raw road 5.22e-6 against
    /// 5.11e-6 m, raw noise 1.13e-2 against 1.03e-2, filtered road 2.951e-6 against 2.946e-6,
    /// filtered noise 3.3995e-5 against 3.3979e-5.
    #[test]
    fn prediction_matches_monte_carlo() {
        use rand_core::SeedableRng;
        let model = QuarterCarParams::default().model().unwrap();
        let ss = model.state_space();
        let gains = Gains::thesis_quarter_car();
        let raw = ModelGainsConfig { duration_s: 20.0, noise_mps2: 0.01, ..Default::default() };
        let filtered = ModelGainsConfig { highpass: Some((4, 0.5)), ..raw.clone() };
        let q_raw = predict(&ss, &gains, &[0, 1], &raw).unwrap().unwrap();
        let q_filtered = predict(&ss, &gains, &[0, 1], &filtered).unwrap().unwrap();
        let sos = roadrec_signal::butterworth::digital(4, 0.5, 512.0, roadrec_signal::butterworth::Pass::High).unwrap();
        let samples = 20 * 512;
        let (phi, qw, stationary) = road_process(&raw);
        let chol_q = qw.clone().cholesky().unwrap().l();
        let chol_p = stationary.clone().cholesky().unwrap().l();
        let recovery = LinearRecovery::new(&ss, &gains, 512.0, Hold::Linear).unwrap();
        let mut sums = [0.0; 4];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let seeds = 64;
        for _ in 0..seeds {
            let draw = |rng: &mut rand_chacha::ChaCha8Rng| nalgebra::DVector::from_iterator(3, (0..3).map(|_| normal(rng)));
            let mut z = &chol_p * draw(&mut rng);
            let w0 = z[0];
            let mut road = Vec::with_capacity(samples);
            for _ in 0..samples {
                road.push(z[0] - w0);
                z = &phi * z + &chol_q * draw(&mut rng);
            }
            let run = crate::recovery::simulate(&ss, &road, 1, 512.0, Hold::Linear).unwrap();
            let mut recovered = Vec::new();
            recovery.recover_into(&run.outputs, 2, &mut recovered).unwrap();
            let noise: Vec<f64> = (0..2 * samples).map(|_| 0.01 * normal(&mut rng)).collect();
            let mut from_noise = Vec::new();
            recovery.recover_into(&noise, 2, &mut from_noise).unwrap();
            let road_error: Vec<f64> = recovered.iter().zip(&road).map(|(u, w)| u - w).collect();
            let twice = |x: &[f64]| causal(&sos, &causal(&sos, x));
            for (k, series) in [road_error.clone(), from_noise.clone(), twice(&road_error), twice(&from_noise)].iter().enumerate() {
                sums[k] += series.iter().map(|e| e * e).sum::<f64>();
            }
        }
        let rms = sums.map(|s| (s / (seeds * samples) as f64).sqrt());
        let predicted = [q_raw.road_error_m, q_raw.noise_error_m, q_filtered.road_error_m, q_filtered.noise_error_m];
        for (k, (measured, predicted)) in rms.iter().zip(predicted).enumerate() {
            let tolerance = if k < 2 { 0.30 } else { 0.03 };
            assert!((measured / predicted - 1.0).abs() < tolerance, "{k}: Monte Carlo {measured} m, predicted {predicted} m");
        }
    }

    #[test]
    fn noise_raises_the_predicted_error_and_lowers_the_designed_gains() {
        let model = QuarterCarParams::default().model().unwrap();
        let ss = model.state_space();
        let pattern = |h: [f64; 2]| Gains::per_corner(&model, 2.0, h);
        let quiet = design(&ss, &[0, 1], &|j| j == 0, &pattern, &ModelGainsConfig::default()).unwrap();
        let noisy = ModelGainsConfig { noise_mps2: 0.05, highpass: Some((9, 0.1)), ..Default::default() };
        let noisy = design(&ss, &[0, 1], &|j| j == 0, &pattern, &noisy).unwrap();
        assert!(noisy.prediction.noise_error_m > 0.0 && quiet.prediction.noise_error_m == 0.0);
        assert!(noisy.penalty > quiet.penalty);
        assert!(noisy.h_per_s[0] < quiet.h_per_s[0], "{:?} vs {:?}", noisy.h_per_s, quiet.h_per_s);
    }
}
