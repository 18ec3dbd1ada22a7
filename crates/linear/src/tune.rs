//! Gain tuning with the three penalties of thesis section 5.1 (eq. 5.1,
//! `Delta = sum (f_desired - f_simulated)^2`):
//! - time domain: the recovery of `road` from the accelerations the recovery model itself
//!   produces on it, as `sum (w - u)^2 / sum w^2` (0 is perfect);
//! - stability: `sum max(0, Re(p) + margin)^2 / margin^2` over the poles of eq. 4.9 without
//!   the drift pairs ([`drift_excluded`]; 0 when every other pole lies left of `-margin`), plus
//!   [`UNSTABLE_PENALTY`] when any pole is in the right half plane (such gains are never
//!   returned);
//! - frequency-response flatness: mean of `|T(j w) - 1|^2` over log-spaced frequencies of the
//!   band, `T` the overall road -> recovered road response.
//!
//! The total is [`weighted`]: the time and flatness terms in decades.
//!
//! `G` stays fixed (the thesis chose `G = 2`, a 0.5 s time constant, and tuned `H`); the two
//! corner gains `[h_body, h_wheel]` are searched in log space within bounds. Methods:
//! Nelder-Mead (argmin) from a start, or a real-coded genetic algorithm: tournament selection
//! (3), blend crossover BLX-0.5, Gaussian mutation, two elites, a seeded ChaCha8 stream.

use crate::models::VehicleModel;
use crate::recovery::{Gains, LinearRecovery, RecoverySystem, SampledLinearRecovery, simulate};
use crate::{Complex, LinearError, StateSpace, check_positive};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};
use roadrec_signal::Hold;
use serde::Serialize;

/// Penalty added for gains with a pole in the right half plane.
pub const UNSTABLE_PENALTY: f64 = 1e6;

/// Search method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Nelder-Mead simplex from the start gains.
    NelderMead,
    /// Genetic algorithm over the bounds.
    Genetic,
}

/// Tuning settings.
#[derive(Debug, Clone)]
pub struct TuneConfig {
    /// (default: 2 1/s) the fixed `G`.
    pub g_per_s: f64,
    /// (default: the thesis's) start `[h_body, h_wheel]`, 1/s (Nelder-Mead).
    pub start_h_per_s: [f64; 2],
    /// (default: 1e3 .. 1e9 1/s) bounds of each `h`.
    pub bounds_h_per_s: [f64; 2],
    /// (default: 1, 1, 1) weights of the time, stability and flatness penalties.
    pub weights: [f64; 3],
    /// (default: 0.5 1/s) stability margin: poles should lie left of `-margin`.
    pub margin_per_s: f64,
    /// (default: 0.1 .. 30 Hz, 30 points) flatness band.
    pub band_hz: [f64; 2],
    /// Points in the flatness band.
    pub band_points: usize,
    /// (default: 300) Nelder-Mead iterations.
    pub max_iterations: u64,
    /// (default: 24) GA population.
    pub population: usize,
    /// (default: 30) GA generations.
    pub generations: usize,
    /// (default: 1) GA seed.
    pub seed: u64,
    /// Sample rate of the road, Hz.
    pub rate_hz: f64,
    /// (default: the linear hold) the recovery the time term runs: the ODE recovery's exact
    /// discretisation, or the sampled recursion (what `recover` runs for multibody models).
    pub pipeline: crate::recovery::Pipeline,
    /// (default: both) which of `[h_body, h_wheel]` are searched; a gain left out is held at 0,
    /// which is the recovery with that kind of sensor unused (body-only: `[true, false]`).
    pub axes: [bool; 2],
}

impl Default for TuneConfig {
    fn default() -> Self {
        TuneConfig {
            g_per_s: 2.0,
            start_h_per_s: crate::recovery::THESIS_H_PER_S,
            bounds_h_per_s: [1e3, 1e9],
            weights: [1.0, 1.0, 1.0],
            margin_per_s: 0.5,
            band_hz: [0.1, 30.0],
            band_points: 30,
            max_iterations: 300,
            population: 24,
            generations: 30,
            seed: 1,
            rate_hz: 512.0,
            pipeline: crate::recovery::Pipeline::LinearHold,
            axes: [true, true],
        }
    }
}

impl TuneConfig {
    /// The gains searched, as indices into `[h_body, h_wheel]`.
    fn free(&self) -> Vec<usize> {
        (0..2).filter(|&i| self.axes[i]).collect()
    }

    /// `[h_body, h_wheel]` from log-gains `y` of the searched axes (clamped to the bounds);
    /// the others 0.
    fn gains_of(&self, y: &[f64]) -> [f64; 2] {
        let [lo, hi] = self.bounds_h_per_s.map(f64::ln);
        let mut h = [0.0; 2];
        for (&i, &v) in self.free().iter().zip(y) {
            h[i] = v.clamp(lo, hi).exp();
        }
        h
    }
}

/// Tuning result.
#[derive(Debug, Clone, Serialize)]
pub struct TuneResult {
    /// `G`, 1/s.
    pub g_per_s: f64,
    /// `[h_body, h_wheel]`, 1/s.
    pub h_per_s: [f64; 2],
    /// Total penalty.
    pub penalty: f64,
    /// The three penalty terms, unweighted: time, stability, flatness.
    pub components: [f64; 3],
    /// Penalty evaluations.
    pub evaluations: usize,
    /// Every evaluation of the search, in order.
    pub history: Vec<Evaluation>,
}

/// The penalty of section 5.1 for one model and road.
pub struct Penalty<'a> {
    /// (roads, sensors, corners) of the recovery model.
    shape: (usize, usize, usize),
    state_space: StateSpace,
    road: Vec<f64>,
    accelerations: Vec<f64>,
    road_power: f64,
    config: &'a TuneConfig,
    frequencies: Vec<f64>,
    evaluations: std::cell::Cell<usize>,
    history: std::cell::RefCell<Vec<Evaluation>>,
}

/// One evaluation of the penalty, in the order the search made them.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Evaluation {
    /// `[h_body, h_wheel]`, 1/s.
    pub h_per_s: [f64; 2],
    /// Weighted total ([`UNSTABLE_PENALTY`] and more for unstable or out-of-bounds gains).
    pub penalty: f64,
}

impl<'a> Penalty<'a> {
    /// Prepares the penalty: simulates the model on `road` (row-major samples x roads).
    ///
    /// # Errors
    /// A road of the wrong width; a zero road.
    pub fn new(model: &VehicleModel, road: &[f64], config: &'a TuneConfig) -> Result<Self, LinearError> {
        let state_space = model.state_space();
        let sim = simulate(&state_space, road, model.roads(), config.rate_hz, Hold::Linear)?;
        Self::with_accelerations(state_space, (model.roads(), model.outputs(), model.corners.len()), road, sim.outputs, config)
    }

    /// The penalty for a recovery model given as a state space (e.g. the linearisation of a
    /// mechanism) of `shape = (roads, sensors, corners)`, with the accelerations a test model
    /// (possibly nonlinear) produced on `road` (both row-major at `config.rate_hz`).
    ///
    /// # Errors
    /// Sizes that do not fit; a zero road.
    pub fn with_accelerations(
        state_space: StateSpace,
        shape: (usize, usize, usize),
        road: &[f64],
        accelerations: Vec<f64>,
        config: &'a TuneConfig,
    ) -> Result<Self, LinearError> {
        check_positive("g_per_s", config.g_per_s)?;
        let (roads, sensors, _) = shape;
        if roads == 0 || sensors == 0 || !road.len().is_multiple_of(roads) || accelerations.len() != road.len() / roads * sensors {
            return Err(LinearError::Samples {
                inputs_found: road.len(),
                inputs: roads,
                measured_found: accelerations.len(),
                channels: sensors,
            });
        }
        let road_power: f64 = road.iter().map(|w| w * w).sum();
        if road_power == 0.0 {
            return Err(LinearError::InvalidParameter { name: "road".into(), value: 0.0, expected: "a road that is not flat" });
        }
        let [lo, hi] = config.band_hz;
        let points = config.band_points.max(2);
        let frequencies = (0..points).map(|i| lo * (hi / lo).powf(i as f64 / (points - 1) as f64)).collect();
        Ok(Penalty {
            shape,
            state_space,
            road: road.to_vec(),
            accelerations,
            road_power,
            config,
            frequencies,
            evaluations: std::cell::Cell::new(0),
            history: std::cell::RefCell::new(Vec::new()),
        })
    }

    /// The three unweighted terms for gains `h`, or `None` when the gains are unstable.
    pub fn components(&self, h: [f64; 2]) -> Option<[f64; 3]> {
        self.evaluations.set(self.evaluations.get() + 1);
        let (roads, sensors, corners) = self.shape;
        let gains = Gains::per_corner_sized(roads, sensors, corners, self.config.g_per_s, h);
        let system = RecoverySystem::new(&self.state_space, &gains).ok()?;
        let poles = system.poles();
        if poles.iter().any(|p| p.re >= 0.0) {
            return None;
        }
        let margin = self.config.margin_per_s;
        let stability: f64 = drift_excluded(&poles, roads).iter().map(|p| ((p.re + margin).max(0.0) / margin).powi(2)).sum();
        let mut recovered = Vec::new();
        match self.config.pipeline {
            crate::recovery::Pipeline::LinearHold => LinearRecovery::new(&self.state_space, &gains, self.config.rate_hz, Hold::Linear)
                .ok()?
                .recover_into(&self.accelerations, sensors, &mut recovered)
                .ok()?,
            crate::recovery::Pipeline::Sampled => SampledLinearRecovery::new(&self.state_space, &gains, self.config.rate_hz)
                .ok()?
                .recover_into(&self.accelerations, sensors, &mut recovered)
                .ok()?,
        }
        let time = recovered.iter().zip(&self.road).map(|(u, w)| (u - w).powi(2)).sum::<f64>() / self.road_power;
        let one = Complex::new(1.0, 0.0);
        let flatness = self
            .frequencies
            .iter()
            .map(|&f| {
                let t = system.overall_response(&self.state_space, f);
                (0..roads).map(|i| (t[(i, i)] - one).norm_sqr()).sum::<f64>() / roads as f64
            })
            .sum::<f64>()
            / self.frequencies.len() as f64;
        Some([time, stability, flatness])
    }

    /// Weighted total for log-gains `y = ln h` of the searched axes ([`TuneConfig::axes`]), with
    /// bounds enforced by a quadratic wall.
    pub fn total(&self, y: &[f64]) -> f64 {
        let [lo, hi] = self.config.bounds_h_per_s.map(f64::ln);
        let wall: f64 = y.iter().map(|&v| ((lo - v).max(0.0) + (v - hi).max(0.0)).powi(2)).sum();
        let h = self.config.gains_of(y);
        let penalty = match self.components(h) {
            Some(c) => weighted(c, self.config.weights) + UNSTABLE_PENALTY * wall,
            None => UNSTABLE_PENALTY * (1.0 + wall),
        };
        self.history.borrow_mut().push(Evaluation { h_per_s: h, penalty });
        penalty
    }

    /// Every evaluation of [`Penalty::total`] so far, in order (the search's convergence).
    pub fn history(&self) -> Vec<Evaluation> {
        self.history.borrow().clone()
    }
}

/// The tuned total: `w_t log10(time) + w_s stability + w_f log10(flatness)`. The time and
/// flatness terms enter as decades (floored at 1e-16), so that a tenfold better recovery counts
/// the same whatever its size; as plain sums the time term of good gains (1e-6) was invisible
/// beside a stability term of order 1 and the tuner returned its lower bound.
pub fn weighted(c: [f64; 3], w: [f64; 3]) -> f64 {
    w[0] * c[0].max(1e-16).log10() + w[1] * c[1] + w[2] * c[2].max(1e-16).log10()
}

/// The poles without the drift pairs: the `2 roads` poles nearest the origin, which the
/// measured accelerations' double zero at `s = 0` puts at `-G/(2K) +- i sqrt(G/K)` (`K` the
/// recovery's high-frequency gain, of order `H`). No useful gain moves them left of any margin:
/// they set the slow drift of the level, which the time term measures and the high pass
/// removes, so the margin applies to the others only.
pub fn drift_excluded(poles: &[Complex<f64>], roads: usize) -> Vec<Complex<f64>> {
    let mut sorted = poles.to_vec();
    sorted.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    sorted.split_off((2 * roads).min(sorted.len()))
}

/// Decades of H searched for the stable range: beyond 1e12 1/s the recovery system's condition
/// (its fast pole near -H kt/mu) leaves the drift pair's real part below what f64 resolves.
pub const RANGE_DECADES: (f64, f64) = (0.0, 12.0);

/// The stable interval of `h[axis]` through `h` (the other gain fixed), 1/s: a half-decade
/// scan of `log10 h` over `decades`, then bisection of each edge to 0.01 decade. `None` when no
/// point of the scan is stable; an end at the search bound means "at least this far".
pub fn stable_range(stable_at: &dyn Fn([f64; 2]) -> bool, h: [f64; 2], axis: usize, decades: (f64, f64)) -> Option<[f64; 2]> {
    let at = |e: f64| {
        let mut g = h;
        g[axis] = 10f64.powf(e);
        stable_at(g)
    };
    let grid: Vec<f64> = (0..=((decades.1 - decades.0) * 2.0) as usize).map(|i| decades.0 + 0.5 * i as f64).collect();
    let flags: Vec<bool> = grid.iter().map(|e| at(*e)).collect();
    // the stable run containing the given gain, else the first one
    let own = h[axis].log10();
    let start = grid.iter().zip(&flags).filter(|(_, f)| **f).map(|(e, _)| *e).min_by(|a, b| (a - own).abs().total_cmp(&(b - own).abs()))?;
    let i = grid.iter().position(|e| *e == start)?;
    let (mut lo_i, mut hi_i) = (i, i);
    while lo_i > 0 && flags[lo_i - 1] {
        lo_i -= 1;
    }
    while hi_i + 1 < grid.len() && flags[hi_i + 1] {
        hi_i += 1;
    }
    let edge = |inside: f64, outside: f64| {
        let (mut a, mut b) = (inside, outside);
        while (a - b).abs() > 0.01 {
            let mid = 0.5 * (a + b);
            if at(mid) { a = mid } else { b = mid }
        }
        a
    };
    let lo = if lo_i == 0 { grid[0] } else { edge(grid[lo_i], grid[lo_i - 1]) };
    let hi = if hi_i + 1 == grid.len() { grid[hi_i] } else { edge(grid[hi_i], grid[hi_i + 1]) };
    Some([10f64.powf(lo), 10f64.powf(hi)])
}

/// The penalty by reference, as argmin's problem (so its evaluation count stays readable).
struct Problem<'p, 'a>(&'p Penalty<'a>);

impl CostFunction for Problem<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, y: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.0.total(y))
    }
}

fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    rand_distr::Distribution::sample(&rand_distr::StandardNormal, rng)
}

/// Tunes `[h_body, h_wheel]` for `model` on `road` (row-major samples x roads).
///
/// # Errors
/// Invalid settings; no stable gains found.
pub fn tune(model: &VehicleModel, road: &[f64], method: Method, config: &TuneConfig) -> Result<TuneResult, LinearError> {
    tune_penalty(&Penalty::new(model, road, config)?, method, config)
}

/// Minimises a prepared penalty (see [`Penalty::with_accelerations`]).
///
/// # Errors
/// No stable gains found; optimiser failure.
pub fn tune_penalty(penalty: &Penalty, method: Method, config: &TuneConfig) -> Result<TuneResult, LinearError> {
    if config.free().is_empty() {
        return Err(LinearError::InvalidParameter { name: "axes".into(), value: 0.0, expected: "at least one gain to search" });
    }
    for i in config.free() {
        check_positive(if i == 0 { "start h_body_per_s" } else { "start h_wheel_per_s" }, config.start_h_per_s[i])?;
    }
    let best: Vec<f64> = match method {
        Method::NelderMead => {
            let free = config.free();
            let y0: Vec<f64> = free.iter().map(|&i| config.start_h_per_s[i].ln()).collect();
            let mut simplex = vec![y0.clone()];
            for i in 0..y0.len() {
                let mut vertex = y0.clone();
                vertex[i] += 0.5;
                simplex.push(vertex);
            }
            let solver = NelderMead::new(simplex)
                .with_sd_tolerance(1e-10)
                .map_err(|e| LinearError::Optimiser { what: "gain tuning", message: e.to_string() })?;
            let result = Executor::new(Problem(penalty), solver)
                .configure(|s| s.max_iters(config.max_iterations))
                .run()
                .map_err(|e| LinearError::Optimiser { what: "gain tuning", message: e.to_string() })?;
            result.state().best_param.clone().ok_or(LinearError::NoOptimum { what: "gain tuning" })?
        }
        Method::Genetic => genetic(penalty, config),
    };
    let h = config.gains_of(&best);
    let components = penalty.components(h).ok_or(LinearError::NoStableGains { bounds_h_per_s: config.bounds_h_per_s })?;
    let total = weighted(components, config.weights);
    Ok(TuneResult {
        g_per_s: config.g_per_s,
        h_per_s: h,
        penalty: total,
        components,
        evaluations: penalty.evaluations.get(),
        history: penalty.history(),
    })
}

fn genetic(penalty: &Penalty, config: &TuneConfig) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let [lo, hi] = config.bounds_h_per_s.map(f64::ln);
    let size = config.population.max(4);
    let dims = config.free().len();
    let mut population: Vec<(Vec<f64>, f64)> = (0..size)
        .map(|_| {
            let y: Vec<f64> = (0..dims).map(|_| lo + (hi - lo) * uniform(&mut rng)).collect();
            let cost = penalty.total(&y);
            (y, cost)
        })
        .collect();
    for _ in 0..config.generations {
        population.sort_by(|a, b| a.1.total_cmp(&b.1));
        let mut next: Vec<(Vec<f64>, f64)> = population[..2].to_vec();
        while next.len() < size {
            let mut pick = || {
                let mut best = (rng.next_u64() as usize) % size;
                for _ in 0..2 {
                    let other = (rng.next_u64() as usize) % size;
                    if population[other].1 < population[best].1 {
                        best = other;
                    }
                }
                best
            };
            let (a, b) = (pick(), pick());
            let child: Vec<f64> = (0..dims)
                .map(|i| {
                    let (x, y) = (population[a].0[i], population[b].0[i]);
                    let (min, max) = (x.min(y), x.max(y));
                    let spread = 0.5 * (max - min);
                    let mut v = min - spread + (max - min + 2.0 * spread) * uniform(&mut rng);
                    if uniform(&mut rng) < 0.2 {
                        v += 0.1 * (hi - lo) * gaussian(&mut rng);
                    }
                    v.clamp(lo, hi)
                })
                .collect();
            let cost = penalty.total(&child);
            next.push((child, cost));
        }
        population = next;
    }
    population.sort_by(|a, b| a.1.total_cmp(&b.1));
    population.swap_remove(0).0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::QuarterCarParams;

    fn road() -> Vec<f64> {
        (0..4096).map(|k| 0.01 * (k as f64 * 0.02).sin() + 0.003 * (k as f64 * 0.21).sin()).collect()
    }

    /// Nelder-Mead never returns worse than its start, and the result is stable.
    #[test]
    fn nelder_mead_improves_on_the_start() {
        let model = QuarterCarParams::default().model().unwrap();
        let config = TuneConfig { max_iterations: 60, ..Default::default() };
        let w = road();
        let penalty = Penalty::new(&model, &w, &config).unwrap();
        let start = penalty.total(&config.start_h_per_s.map(f64::ln));
        let result = tune(&model, &w, Method::NelderMead, &config).unwrap();
        assert!(result.penalty <= start * (1.0 + 1e-12), "{} vs start {start}", result.penalty);
        let system = RecoverySystem::new(&model.state_space(), &Gains::per_corner(&model, 2.0, result.h_per_s)).unwrap();
        system.check_stable().unwrap();
    }

    /// With the wheel gain left out, the search is one-dimensional: the wheel gain stays 0, the
    /// result is no worse than the body gain it started from, and stable.
    #[test]
    fn a_body_only_search_holds_the_wheel_gain_at_zero() {
        let model = QuarterCarParams::default().model().unwrap();
        let w = road();
        for method in [Method::NelderMead, Method::Genetic] {
            let config = TuneConfig { max_iterations: 60, population: 8, generations: 4, axes: [true, false], ..Default::default() };
            let penalty = Penalty::new(&model, &w, &config).unwrap();
            let start = penalty.total(&[config.start_h_per_s[0].ln()]);
            let result = tune(&model, &w, method, &config).unwrap();
            assert_eq!(result.h_per_s[1], 0.0);
            assert!(result.history.iter().all(|e| e.h_per_s[1] == 0.0));
            if method == Method::NelderMead {
                assert!(result.penalty <= start + 1e-12 * start.abs(), "{} vs start {start}", result.penalty);
            }
            let system = RecoverySystem::new(&model.state_space(), &Gains::per_corner(&model, 2.0, result.h_per_s)).unwrap();
            system.check_stable().unwrap();
        }
        let none = TuneConfig { axes: [false, false], ..Default::default() };
        assert!(tune(&model, &w, Method::NelderMead, &none).is_err());
    }

    /// The GA is deterministic for a seed and finds stable gains.
    #[test]
    fn genetic_is_deterministic_and_stable() {
        let model = QuarterCarParams::default().model().unwrap();
        let config = TuneConfig { population: 8, generations: 4, ..Default::default() };
        let w = road();
        let a = tune(&model, &w, Method::Genetic, &config).unwrap();
        let b = tune(&model, &w, Method::Genetic, &config).unwrap();
        assert_eq!(a.h_per_s, b.h_per_s);
        assert!(a.penalty < UNSTABLE_PENALTY);
    }
}
