//! The one diffsol driver: a first-order [`System`] (optionally with algebraic states, i.e. a
//! singular diagonal mass matrix) integrated over a uniform sample grid, with a record taken at
//! every sample time. The only module that names diffsol's types.
//!
//! The integrator stops at every sample (`set_stop_time`) by default, so each kink of a linearly
//! held input is a step boundary; otherwise it steps freely and the records are interpolated.
//! The Jacobian diffsol needs is built from forward-difference Jacobian-vector products; `f(y)`
//! is computed once per Jacobian (diffsol asks column by column at one `(t, y)`).

use crate::block_lu::BlockTriangularLu;
use diffsol::{NalgebraMat, OdeBuilder, OdeSolverConfig, OdeSolverMethod, OdeSolverStopReason, VectorCommon};
use serde::Serialize;
use std::cell::{Cell, RefCell};

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Variable-order BDF.
    Bdf,
    /// ESDIRK3(4).
    Esdirk34,
    /// TR-BDF2.
    TrBdf2,
}

impl Method {
    /// Parses `bdf`, `esdirk34`, `tr-bdf2`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "bdf" => Some(Method::Bdf),
            "esdirk34" => Some(Method::Esdirk34),
            "tr-bdf2" => Some(Method::TrBdf2),
            _ => None,
        }
    }

    /// The name [`Method::parse`] takes.
    pub fn name(self) -> &'static str {
        match self {
            Method::Bdf => "bdf",
            Method::Esdirk34 => "esdirk34",
            Method::TrBdf2 => "tr-bdf2",
        }
    }
}

/// Default [`SolverConfig::velocity_atol_scale_per_s`], 1/s.
pub const DEFAULT_VELOCITY_ATOL_SCALE_PER_S: f64 = 100.0;

/// The velocity tolerance scale for offline recovery ([`crate::cosim::recover`]), 1/s. A
/// recovery model alone has no twin whose identical integration error cancels its own: the
/// error of its accelerations is integrated twice into drift. MacPherson corner, 25 s of D-E
/// recorded at rtol 1e-8, recovered at rtol = atol = 1e-6 with scale 100 / 10 / 1 / 0.1: max
/// error 7.6 / 2.3 / 0.66 / 0.36 mm (0.23 / 0.11 / 0.074 / 0.076 mm filtered at 0.1 Hz).
pub const OFFLINE_VELOCITY_ATOL_SCALE_PER_S: f64 = 1.0;

/// Integrator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverConfig {
    /// (default: BDF) method.
    pub method: Method,
    /// (default: 1e-6) relative tolerance of diffsol's weighted RMS error norm.
    pub rtol: f64,
    /// (default: 1e-6: 1 um, 1 urad) absolute tolerance of positions, rotations (quaternion
    /// components) and road inputs.
    pub atol: f64,
    /// (default: 100 1/s) absolute tolerance of velocities and angular velocities as a multiple
    /// of `atol`: `atol * velocity_atol_scale_per_s` (m/s, rad/s). An oscillation of amplitude
    /// `atol` at 100 rad/s (16 Hz, above both corners' wheel hop) has velocity amplitude
    /// `100 atol`: position and velocity errors then weigh alike over the ride band. A velocity
    /// tolerance equal to `atol` (scale 1) costs the MacPherson corner 3.6 times the steps for no
    /// gain in recovered-road accuracy (`docs/conventions.md`).
    pub velocity_atol_scale_per_s: f64,
    /// (default: 10_000_000) step budget.
    pub max_steps: usize,
    /// (default: true) stop the integrator at every sample (each kink of a linearly held input
    /// is then a step boundary); false: step freely and interpolate the records.
    pub stop_at_samples: bool,
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            method: Method::Bdf,
            rtol: 1e-6,
            atol: 1e-6,
            velocity_atol_scale_per_s: DEFAULT_VELOCITY_ATOL_SCALE_PER_S,
            max_steps: 10_000_000,
            stop_at_samples: true,
        }
    }
}

impl SolverConfig {
    /// Checks the tolerances.
    ///
    /// # Errors
    /// `rtol` outside (0, 1), `atol` or the velocity scale not positive and finite, no step
    /// budget.
    pub fn check(&self) -> Result<(), crate::CouplingError> {
        let positive = |x: f64| x > 0.0 && x.is_finite();
        if !(self.rtol > 0.0 && self.rtol < 1.0 && positive(self.atol) && positive(self.velocity_atol_scale_per_s) && self.max_steps > 0) {
            return Err(crate::CouplingError::Config(format!(
                "rtol {} atol {} velocity atol scale {} 1/s max_steps {}: rtol must lie in (0, 1), atol and the velocity scale be positive and the step budget at least 1",
                self.rtol, self.atol, self.velocity_atol_scale_per_s, self.max_steps
            )));
        }
        Ok(())
    }

    /// The absolute tolerance of velocity states (m/s, rad/s).
    pub fn atol_velocity(&self) -> f64 {
        self.atol * self.velocity_atol_scale_per_s
    }
}

/// Integrator statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Statistics {
    /// Accepted steps.
    pub number_of_steps: usize,
    /// Rejected steps (error test).
    pub number_of_error_test_failures: usize,
    /// Newton iterations.
    pub number_of_nonlinear_solver_iterations: usize,
    /// Newton convergence failures.
    pub number_of_nonlinear_solver_fails: usize,
    /// Jacobian / LU setups.
    pub number_of_linear_solver_setups: usize,
    /// Jacobian evaluations (each a column-by-column finite difference at a new point).
    pub number_of_jacobian_evaluations: usize,
    /// Right-hand-side evaluations, those for Jacobians and records included.
    pub number_of_rhs_evaluations: usize,
}

/// A first-order system `M y' = f(t, y)` with `M` diagonal, 1 or 0.
pub trait System {
    /// State size.
    fn states(&self) -> usize;
    /// Indices of algebraic states (zero mass).
    fn algebraic(&self) -> Vec<usize> {
        Vec::new()
    }
    /// The initial state (algebraic states are made consistent by diffsol).
    fn initial(&self) -> Vec<f64>;
    /// Absolute tolerances per state.
    fn absolute_tolerances(&self, config: &SolverConfig) -> Vec<f64>;
    /// `f(t, y)`.
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]);
    /// Values recorded per sample.
    fn record_width(&self) -> usize;
    /// The record at time `t`, state `y`; `dy` is scratch of the state's size.
    fn record(&self, t: f64, y: &[f64], dy: &mut [f64], out: &mut [f64]);
}

/// Records on the sample grid and how the run went.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Sample times reached, s.
    pub time_s: Vec<f64>,
    /// Records, row-major (`time_s.len()` x `width`).
    pub values: Vec<f64>,
    /// Record width.
    pub width: usize,
    /// Integrator statistics.
    pub statistics: Statistics,
    /// Wall-clock time, s.
    pub wall_time_s: f64,
}

impl Run {
    /// Column `k` of the records.
    pub fn column(&self, k: usize) -> Vec<f64> {
        self.values.iter().skip(k).step_by(self.width).copied().collect()
    }
}

/// An integration that failed: where, why, and the records up to there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("integration failed at t = {time_s:.6} s: {reason}")]
pub struct Failure {
    /// Simulation time reached, s.
    pub time_s: f64,
    /// diffsol's message.
    pub reason: String,
    /// The records up to the failure (incomplete).
    pub partial: Box<Run>,
}

/// Integrates `system` from `t = 0` over `samples` samples at `rate_hz`, recording at each;
/// `progress(k)` is called after each recorded sample `k`.
///
/// # Errors
/// [`Failure`] with the partial records when diffsol fails (step budget, step size underflow,
/// Newton failure).
pub fn integrate<S: System>(
    system: &S,
    samples: usize,
    rate_hz: f64,
    config: &SolverConfig,
    progress: &mut dyn FnMut(usize),
) -> Result<Run, Failure> {
    let clock = std::time::Instant::now();
    let states = system.states();
    let algebraic = system.algebraic();
    let evaluations = Cell::new(0usize);
    let jacobians = Cell::new(0usize);
    let cache: RefCell<(Vec<f64>, f64, Vec<f64>)> = RefCell::new((Vec::new(), f64::NAN, Vec::new()));
    let shifted = RefCell::new((vec![0.0; states], vec![0.0; states]));
    let rhs = |y: &[f64], t: f64, dy: &mut [f64]| {
        evaluations.set(evaluations.get() + 1);
        system.rhs(t, y, dy);
    };
    let jv = |y: &[f64], t: f64, v: &[f64], jv: &mut [f64]| {
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            jv.iter_mut().for_each(|x| *x = 0.0);
            return;
        }
        let y_norm = y.iter().map(|x| x * x).sum::<f64>().sqrt();
        let eps = 1e-7 * (1.0 + y_norm) / norm;
        let mut cache = cache.borrow_mut();
        if cache.1 != t || cache.0.as_slice() != y {
            jacobians.set(jacobians.get() + 1);
            cache.0.clear();
            cache.0.extend_from_slice(y);
            cache.1 = t;
            cache.2.resize(y.len(), 0.0);
            rhs(y, t, &mut cache.2);
        }
        let mut s = shifted.borrow_mut();
        let (ys, f1) = &mut *s;
        for k in 0..y.len() {
            ys[k] = y[k] + eps * v[k];
        }
        rhs(ys, t, f1);
        for k in 0..y.len() {
            jv[k] = (f1[k] - cache.2[k]) / eps;
        }
    };
    let y0 = system.initial();
    let width = system.record_width();
    let mut run = Run {
        time_s: Vec::with_capacity(samples),
        values: Vec::with_capacity(samples * width),
        width,
        statistics: Statistics::default(),
        wall_time_s: 0.0,
    };
    let mut row = vec![0.0; width];
    // buffers of the record loop, allocated once
    let mut state = vec![0.0; states];
    let mut scratch = vec![0.0; states];
    let fail = |time_s: f64, reason: String, run: &Run| Failure { time_s, reason, partial: Box::new(run.clone()) };
    let builder = OdeBuilder::<NalgebraMat<f64>>::new()
        .rtol(config.rtol)
        .atol(system.absolute_tolerances(config))
        .rhs_implicit(|y, _p, t, dy| rhs(y, t, dy), |y, _p, t, v, out| jv(y, t, v, out))
        .init(move |_p, _t, y| y.copy_from_slice(&y0), states);
    let mass_diagonal: Vec<f64> = (0..states).map(|k| if algebraic.contains(&k) { 0.0 } else { 1.0 }).collect();
    macro_rules! run {
        ($solver:expr) => {{
            let mut solver = $solver.map_err(|e| fail(0.0, e.to_string(), &run))?;
            *solver.config_mut().as_base_mut().maximum_number_timesteps = config.max_steps;
            let mut interpolated = solver.state().y.clone();
            state.copy_from_slice(solver.state().y.inner().as_slice());
            system.record(0.0, &state, &mut scratch, &mut row);
            run.time_s.push(0.0);
            run.values.extend_from_slice(&row);
            progress(0);
            let t_end = (samples.max(1) - 1) as f64 / rate_hz;
            if !config.stop_at_samples && samples > 1 {
                solver.set_stop_time(t_end).map_err(|e| fail(solver.state().t, e.to_string(), &run))?;
            }
            let mut k = 1;
            while k < samples {
                let t_stop = k as f64 / rate_hz;
                if config.stop_at_samples {
                    solver.set_stop_time(t_stop).map_err(|e| fail(solver.state().t, e.to_string(), &run))?;
                }
                let reached = loop {
                    if !config.stop_at_samples && solver.state().t >= t_stop {
                        break false;
                    }
                    match solver.step() {
                        Ok(OdeSolverStopReason::TstopReached) => break true,
                        Ok(_) => {}
                        Err(e) => return Err(fail(solver.state().t, e.to_string(), &run)),
                    }
                };
                // record every sample the last step passed
                while k < samples && (k as f64 / rate_hz) <= solver.state().t + 1e-12 {
                    let t = k as f64 / rate_hz;
                    if reached && (t - solver.state().t).abs() <= 1e-12 {
                        state.copy_from_slice(solver.state().y.inner().as_slice());
                    } else {
                        solver.interpolate_inplace(t, &mut interpolated).map_err(|e| fail(t, e.to_string(), &run))?;
                        state.copy_from_slice(interpolated.inner().as_slice());
                    }
                    system.record(t, &state, &mut scratch, &mut row);
                    if row.iter().any(|v| !v.is_finite()) {
                        return Err(fail(t, "the solution is no longer finite".into(), &run));
                    }
                    run.time_s.push(t);
                    run.values.extend_from_slice(&row);
                    progress(k);
                    k += 1;
                }
            }
            let s = solver.get_statistics();
            run.statistics = Statistics {
                number_of_steps: s.number_of_steps,
                number_of_error_test_failures: s.number_of_error_test_failures,
                number_of_nonlinear_solver_iterations: s.number_of_nonlinear_solver_iterations,
                number_of_nonlinear_solver_fails: s.number_of_nonlinear_solver_fails,
                number_of_linear_solver_setups: s.number_of_linear_solver_setups,
                number_of_jacobian_evaluations: jacobians.get(),
                number_of_rhs_evaluations: evaluations.get(),
            };
        }};
    }
    if algebraic.is_empty() {
        let problem = builder.build().map_err(|e| fail(0.0, e.to_string(), &run))?;
        match config.method {
            Method::Bdf => run!(problem.bdf::<BlockTriangularLu>()),
            Method::Esdirk34 => run!(problem.esdirk34::<BlockTriangularLu>()),
            Method::TrBdf2 => run!(problem.tr_bdf2::<BlockTriangularLu>()),
        }
    } else {
        let problem = builder
            .mass(move |v, _p, _t, beta, y| {
                for k in 0..v.len() {
                    y[k] = mass_diagonal[k] * v[k] + beta * y[k];
                }
            })
            .build()
            .map_err(|e| fail(0.0, e.to_string(), &run))?;
        match config.method {
            Method::Bdf => run!(problem.bdf::<BlockTriangularLu>()),
            Method::Esdirk34 => run!(problem.esdirk34::<BlockTriangularLu>()),
            Method::TrBdf2 => run!(problem.tr_bdf2::<BlockTriangularLu>()),
        }
    }
    run.wall_time_s = clock.elapsed().as_secs_f64();
    Ok(run)
}
