//! The one diffsol driver: a first-order [`System`] (optionally with algebraic states, i.e. a
//! singular diagonal mass matrix) integrated over a uniform sample grid, with a record taken at
//! every sample time. The only module that names diffsol's types. [`Method::Radau`] is roadrec's
//! own collocation on the same grid (`integrate/collocation.rs`).
//!
//! The integrator stops at every sample (`set_stop_time`) by default, so each kink of a linearly
//! held input is a step boundary; otherwise it steps freely and the records are interpolated.
//! The Jacobian diffsol needs is built from forward-difference Jacobian-vector products; `f(y)`
//! is computed once per Jacobian (diffsol asks column by column at one `(t, y)`).
//!
//! Systems, plants ([`crate::plant::Plant::evaluate`]) and the multibody equations
//! (`Dynamics::derivative`) take `&mut self` and keep their workspaces in named fields; diffsol's
//! closures are `Fn`, so the one `RefCell` that lets them call the system is in this module's
//! adapter.
//! [`integrate`] chooses the method; `drive` steps any of diffsol's methods over the sample grid
//! and `shoot` (`integrate/shooting.rs`) solves a [`Shooting`] system's inputs sample by sample.

use crate::block_lu::BlockTriangularLu;
mod collocation;
mod shooting;
pub use collocation::{CUT_FACTOR_AGE, REFINEMENT, REFINEMENTS, SMOOTH_ESTIMATE_LIMIT, STEPS_PER_SAMPLE};
use diffsol::{NalgebraMat, OdeBuilder, OdeSolverConfig, OdeSolverMethod, OdeSolverStopReason, VectorCommon};
use roadrec_signal::Record;
use serde::Serialize;
pub use shooting::{RELAXED_FACTOR, Shooting, ShootingError};
use std::cell::RefCell;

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
    /// Radau IIA (order 5) at [`SolverConfig::radau_steps_per_sample`] equal steps per sample, a
    /// shooting system's inputs solved with the stages (`integrate/collocation.rs`); with
    /// [`SolverConfig::radau_error_control`] an interval that crosses a kink the system reports
    /// is solved again with short steps around it, and one whose local error estimate exceeds
    /// the tolerances at more steps. It steps the sample intervals themselves
    /// ([`SolverConfig::stop_at_samples`] does not apply).
    Radau,
}

impl Method {
    /// Parses `bdf`, `esdirk34`, `tr-bdf2`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "bdf" => Some(Method::Bdf),
            "esdirk34" => Some(Method::Esdirk34),
            "tr-bdf2" => Some(Method::TrBdf2),
            "radau" => Some(Method::Radau),
            _ => None,
        }
    }

    /// The name [`Method::parse`] takes.
    pub fn name(self) -> &'static str {
        match self {
            Method::Bdf => "bdf",
            Method::Esdirk34 => "esdirk34",
            Method::TrBdf2 => "tr-bdf2",
            Method::Radau => "radau",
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
    /// (default: [`STEPS_PER_SAMPLE`], 3) [`Method::Radau`]'s steps per sample interval (where
    /// the error estimate holds), 1 to [`MAX_STEPS_PER_SAMPLE`]. A model without stiff modes (a
    /// reduced corner, [`crate::reduced::REDUCED_STEPS_PER_SAMPLE`]) needs one.
    pub radau_steps_per_sample: usize,
    /// (default: true) [`Method::Radau`] solves an interval that crosses a kink the system
    /// reports ([`System::kink_signature`]) again with the steps around the kink split
    /// [`REFINEMENT`] ways, at most [`REFINEMENTS`] times, and an interval whose local error
    /// estimate exceeds the tolerances ([`SMOOTH_ESTIMATE_LIMIT`] times them where the system
    /// reports its kinks) again at [`REFINEMENT`] times the steps, as often; false: exactly
    /// `radau_steps_per_sample` steps in every interval, no refinement.
    pub radau_error_control: bool,
    /// (default: [`JACOBIAN_REFRESH_STEPS`], 1000) the diffsol methods' steps between fresh
    /// finite-difference Jacobians of the right-hand side (diffsol's
    /// `update_rhs_jacobian_after_steps`). A Newton failure still gets a fresh one at once, and
    /// the Newton matrix is refactorised as diffsol decides (step size, order, error-test
    /// failures). Radau refreshes on slow contraction instead.
    pub jacobian_refresh_steps: usize,
}

/// [`SolverConfig::jacobian_refresh_steps`]'s default. diffsol's own, 50 steps, spent 47 % of
/// `simulate`'s evaluations on MacPherson Jacobian columns (3,041 Jacobians of 66 columns in
/// 152k steps over 25 s of ISO C) and 70 % of the MacPherson pair's on ISO D. The corners'
/// Jacobians change little along a road: at 1000 steps the Newton iterations grow by 0.6 %
/// (267,211 -> 268,855) and the records move by 8e-6 of their RMS, the integration's own error
/// at 1e-8 (README, issue 14).
pub const JACOBIAN_REFRESH_STEPS: usize = 1000;

/// The most [`SolverConfig::radau_steps_per_sample`] takes.
pub const MAX_STEPS_PER_SAMPLE: usize = 64;

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            method: Method::Bdf,
            rtol: 1e-6,
            atol: 1e-6,
            velocity_atol_scale_per_s: DEFAULT_VELOCITY_ATOL_SCALE_PER_S,
            max_steps: 10_000_000,
            stop_at_samples: true,
            radau_steps_per_sample: STEPS_PER_SAMPLE,
            radau_error_control: true,
            jacobian_refresh_steps: JACOBIAN_REFRESH_STEPS,
        }
    }
}

impl SolverConfig {
    /// These settings integrated by the Radau collocation ([`Method::Radau`]) at
    /// `steps_per_sample` steps per sample interval, with or without its error estimate
    /// ([`SolverConfig::radau_error_control`]).
    pub fn collocation(self, steps_per_sample: usize, error_control: bool) -> Self {
        SolverConfig { method: Method::Radau, radau_steps_per_sample: steps_per_sample, radau_error_control: error_control, ..self }
    }

    /// Checks the tolerances.
    ///
    /// # Errors
    /// `rtol` outside (0, 1), `atol` or the velocity scale not positive and finite, no step
    /// budget or Jacobian refresh interval, Radau steps per sample outside 1 to
    /// [`MAX_STEPS_PER_SAMPLE`].
    pub fn check(&self) -> Result<(), crate::CouplingError> {
        let positive = |x: f64| x > 0.0 && x.is_finite();
        if !(1..=MAX_STEPS_PER_SAMPLE).contains(&self.radau_steps_per_sample) {
            return Err(crate::CouplingError::RadauSteps { steps: self.radau_steps_per_sample, max: MAX_STEPS_PER_SAMPLE });
        }
        if self.jacobian_refresh_steps == 0 {
            return Err(crate::CouplingError::JacobianRefresh);
        }
        if !(self.rtol > 0.0 && self.rtol < 1.0 && positive(self.atol) && positive(self.velocity_atol_scale_per_s) && self.max_steps > 0) {
            return Err(crate::CouplingError::Solver {
                rtol: self.rtol,
                atol: self.atol,
                velocity_atol_scale_per_s: self.velocity_atol_scale_per_s,
                max_steps: self.max_steps,
            });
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
    /// Integrations of a sample interval by [`Shooting`] (at least one per interval; each one
    /// more is a restart from the interval's start); absent for other systems.
    #[serde(skip_serializing_if = "is_zero")]
    pub number_of_interval_integrations: usize,
    /// Samples whose inputs stalled above the shooting tolerance (the integration's own error
    /// floor) and were accepted at their best iterate, within [`RELAXED_FACTOR`] of the
    /// tolerance; absent when none.
    #[serde(skip_serializing_if = "is_zero")]
    pub number_of_relaxed_samples: usize,
}

impl Statistics {
    /// Adds another run's counts (the pieces of a recovery run piece by piece).
    pub fn add(&mut self, o: &Statistics) {
        self.number_of_steps += o.number_of_steps;
        self.number_of_error_test_failures += o.number_of_error_test_failures;
        self.number_of_nonlinear_solver_iterations += o.number_of_nonlinear_solver_iterations;
        self.number_of_nonlinear_solver_fails += o.number_of_nonlinear_solver_fails;
        self.number_of_linear_solver_setups += o.number_of_linear_solver_setups;
        self.number_of_jacobian_evaluations += o.number_of_jacobian_evaluations;
        self.number_of_rhs_evaluations += o.number_of_rhs_evaluations;
        self.number_of_interval_integrations += o.number_of_interval_integrations;
        self.number_of_relaxed_samples += o.number_of_relaxed_samples;
    }
}

fn is_zero(n: &usize) -> bool {
    *n == 0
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
    /// Whether the system reports the kinks of its right-hand side in the state
    /// ([`System::kink_signature`]): the collocation then refines the intervals that cross one
    /// around the kink (and, for a shooting system, holds its error estimate elsewhere to
    /// [`SMOOTH_ESTIMATE_LIMIT`] times the tolerances).
    fn locates_kinks(&self) -> bool {
        false
    }
    /// Which side of each kink of the right-hand side the state `y` is on at time `t`, as one
    /// number (equal at two states: no kink between them); 0 for systems that report none.
    fn kink_signature(&mut self, _t: f64, _y: &[f64]) -> u64 {
        0
    }
    /// `f(t, y)`.
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]);
    /// Names of the values recorded per sample, unit-suffixed (`body_acc_mps2`, `road_m`): the
    /// record's layout, carried into the run's [`Record::channels`](roadrec_signal::Record::channels).
    fn channels(&self) -> Vec<String>;
    /// The record at time `t`, state `y`; `dy` is scratch of the state's size.
    fn record(&mut self, t: f64, y: &[f64], dy: &mut [f64], out: &mut [f64]);
    /// Inputs solved sample by sample ([`Shooting`]); `None` for systems whose inputs are known.
    fn shooting(&mut self) -> Option<&mut dyn Shooting> {
        None
    }
}

/// Why an integration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Reason {
    /// diffsol refused a step, a stop time or its set-up (its own message).
    #[error("{0}")]
    Solver(String),
    /// The state is no longer finite.
    #[error("the solution is no longer finite")]
    NotFinite,
    /// The shooting residual is no longer finite.
    #[error("the shooting residual is no longer finite")]
    ResidualNotFinite,
    /// The inputs of a sample cannot be solved for.
    #[error("the inputs at sample {sample} cannot be solved for: {source}")]
    Unsolvable {
        /// The sample.
        sample: usize,
        /// Why.
        source: ShootingError,
    },
    /// The step budget ran out (the collocation's count, or diffsol's step limit).
    #[error("the step budget of {max_steps} steps is spent; raise --max-steps")]
    StepBudget {
        /// The budget.
        max_steps: usize,
    },
    /// A collocation step's Newton iteration diverged with a fresh Jacobian.
    #[error(
        "the collocation steps of sample {sample} did not converge in {iterations} Newton iterations with a fresh Jacobian: the steps are too long for the model's dynamics there; use --method bdf"
    )]
    CollocationFailed {
        /// The sample.
        sample: usize,
        /// Iterations made with the fresh Jacobian.
        iterations: usize,
    },
    /// The shooting corrections did not reach the tolerance, nor stall near it.
    #[error(
        "the inputs at sample {sample} did not converge in {iterations} integrations of its interval (smallest correction {smallest:.3e}, tolerance {tolerance:.3e}, more than {RELAXED_FACTOR} times it): the integration is too coarse for the tolerance; tighten rtol/atol"
    )]
    NotConverged {
        /// The sample.
        sample: usize,
        /// Integrations made.
        iterations: usize,
        /// Smallest correction reached (units of the inputs).
        smallest: f64,
        /// The tolerance.
        tolerance: f64,
    },
}

/// Records on the sample grid and how the run went. The records are a [`Record`] (named
/// channels from the system that produced them), which a `Run` derefs to.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The records: sample times and the system's named channels.
    pub record: Record,
    /// Integrator statistics.
    pub statistics: Statistics,
    /// Wall-clock time, s.
    pub wall_time_s: f64,
    /// The system's state at the last recorded sample.
    pub final_state: Vec<f64>,
}

impl std::ops::Deref for Run {
    type Target = Record;
    fn deref(&self) -> &Record {
        &self.record
    }
}

impl Run {
    /// Where a simulation's plant states start in a record: they follow its
    /// `constraint_residual` (the layout of [`crate::cosim::simulate`]); the record's end for a run
    /// that has none.
    pub fn states_start(&self) -> usize {
        self.index("constraint_residual").map_or(self.width(), |k| k + 1)
    }
}

/// An integration that failed: where, why, and the records up to there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("integration failed at t = {time_s:.6} s: {reason}")]
pub struct Failure {
    /// Simulation time reached, s.
    pub time_s: f64,
    /// Why.
    pub reason: Reason,
    /// The records up to the failure (incomplete).
    pub partial: Box<Run>,
}

/// The integrator adapter: diffsol's right-hand side and Jacobian closures are `Fn`, so the
/// system and everything they change sit behind this one `RefCell`.
pub(crate) struct Adapter<'s, S: System + ?Sized> {
    work: RefCell<Work<'s, S>>,
}

/// What the closures change, with the system.
struct Work<'s, S: System + ?Sized> {
    system: &'s mut S,
    evaluations: usize,
    jacobians: usize,
    /// `(t, y)` of the Jacobian being built and `f(t, y)`, computed once per Jacobian.
    base_t: f64,
    base_y: Vec<f64>,
    base_f: Vec<f64>,
    /// `y + eps v` and `f` there.
    shifted_y: Vec<f64>,
    shifted_f: Vec<f64>,
    /// The last Jacobian diffsol built (column-major) and how many of its columns are in. A
    /// shooting restart ([`Shooting`]) makes diffsol rebuild its Jacobian at the restored state;
    /// `reuse` hands it this one instead, as diffsol's own modified Newton reuses a Jacobian
    /// between updates (a Newton failure still gets a fresh one).
    kept: Vec<f64>,
    kept_columns: usize,
    reuse: bool,
}

impl<'s, S: System + ?Sized> Adapter<'s, S> {
    fn new(system: &'s mut S) -> Self {
        let n = system.states();
        Adapter {
            work: RefCell::new(Work {
                system,
                evaluations: 0,
                jacobians: 0,
                base_t: f64::NAN,
                base_y: Vec::with_capacity(n),
                base_f: vec![0.0; n],
                shifted_y: vec![0.0; n],
                shifted_f: vec![0.0; n],
                kept: vec![0.0; n * n],
                kept_columns: 0,
                reuse: false,
            }),
        }
    }

    fn rhs(&self, y: &[f64], t: f64, dy: &mut [f64]) {
        let mut w = self.work.borrow_mut();
        w.evaluations += 1;
        w.system.rhs(t, y, dy);
    }

    /// `J v` by a forward difference; `f(t, y)` once per Jacobian (diffsol asks column by column
    /// at one `(t, y)`, with the unit vectors in order).
    fn jv(&self, y: &[f64], t: f64, v: &[f64], jv: &mut [f64]) {
        let mut guard = self.work.borrow_mut();
        let w = &mut *guard;
        let n = y.len();
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            jv.iter_mut().for_each(|x| *x = 0.0);
            return;
        }
        let unit = if norm == 1.0 { v.iter().position(|&x| x == 1.0) } else { None };
        if let (true, Some(j)) = (w.reuse, unit)
            && w.kept_columns == n
        {
            jv.copy_from_slice(&w.kept[j * n..(j + 1) * n]);
            return;
        }
        let y_norm = y.iter().map(|x| x * x).sum::<f64>().sqrt();
        let eps = 1e-7 * (1.0 + y_norm) / norm;
        if w.base_t != t || w.base_y.as_slice() != y {
            w.jacobians += 1;
            w.base_y.clear();
            w.base_y.extend_from_slice(y);
            w.base_t = t;
            w.evaluations += 1;
            w.system.rhs(t, y, &mut w.base_f);
        }
        for k in 0..n {
            w.shifted_y[k] = y[k] + eps * v[k];
        }
        w.evaluations += 1;
        w.system.rhs(t, &w.shifted_y, &mut w.shifted_f);
        for k in 0..n {
            jv[k] = (w.shifted_f[k] - w.base_f[k]) / eps;
        }
        if let Some(j) = unit {
            w.kept_columns = if j == w.kept_columns % n { j + 1 } else { 0 };
            w.kept[j * n..(j + 1) * n].copy_from_slice(jv);
        }
    }

    /// Runs `f` on the system's shooting part (`None` for a system without one).
    pub(crate) fn shooting<R>(&self, f: impl FnOnce(&mut dyn Shooting) -> R) -> Option<R> {
        self.work.borrow_mut().system.shooting().map(f)
    }

    pub(crate) fn set_reuse(&self, reuse: bool) {
        self.work.borrow_mut().reuse = reuse;
    }
}

/// The records as they are taken, and the buffers of the record loop (allocated once).
pub(crate) struct Recorder<'p> {
    run: Run,
    row: Vec<f64>,
    pub(crate) state: Vec<f64>,
    scratch: Vec<f64>,
    progress: &'p mut dyn FnMut(usize),
    pub(crate) interval_integrations: usize,
    pub(crate) relaxed_samples: usize,
}

impl Recorder<'_> {
    pub(crate) fn fail(&self, time_s: f64, reason: Reason) -> Failure {
        Failure { time_s, reason, partial: Box::new(self.run.clone()) }
    }

    /// The record of sample `k` at time `t` from `self.state`.
    pub(crate) fn push<S: System + ?Sized>(&mut self, adapter: &Adapter<S>, t: f64, k: usize) -> Result<(), Failure> {
        let mut work = adapter.work.borrow_mut();
        self.push_system(&mut *work.system, t, k)
    }

    /// [`Recorder::push`] for a caller that holds the system.
    pub(crate) fn push_system<S: System + ?Sized>(&mut self, system: &mut S, t: f64, k: usize) -> Result<(), Failure> {
        system.record(t, &self.state, &mut self.scratch, &mut self.row);
        if k > 0 && self.row.iter().any(|v| !v.is_finite()) {
            return Err(self.fail(t, Reason::NotFinite));
        }
        self.run.record.push(t, &self.row);
        (self.progress)(k);
        Ok(())
    }
}

/// diffsol's error as a reason; its step limit is the run's step budget ([`Reason::StepBudget`],
/// as the collocation reports it), which says what to raise.
pub(crate) fn solver_failed(e: diffsol::error::DiffsolError) -> Reason {
    use diffsol::error::{DiffsolError, OdeSolverError};
    match e {
        DiffsolError::OdeSolverError(OdeSolverError::TooManyTimesteps { num_steps, .. }) => Reason::StepBudget { max_steps: num_steps },
        e => Reason::Solver(e.to_string()),
    }
}

/// Integrates `system` from `t = 0` over `samples` samples at `rate_hz`, recording at each;
/// `progress(k)` is called after each recorded sample `k`.
///
/// # Errors
/// [`Failure`] with the partial records when diffsol fails (step budget, step size underflow,
/// Newton failure).
pub fn integrate<S: System + ?Sized>(
    system: &mut S,
    samples: usize,
    rate_hz: f64,
    config: &SolverConfig,
    progress: &mut dyn FnMut(usize),
) -> Result<Run, Failure> {
    let clock = std::time::Instant::now();
    let states = system.states();
    let algebraic = system.algebraic();
    let y0 = system.initial();
    let tolerances = system.absolute_tolerances(config);
    let channels = system.channels();
    let width = channels.len();
    let mut recorder = Recorder {
        run: Run {
            record: Record::with_capacity(channels, samples),
            statistics: Statistics::default(),
            wall_time_s: 0.0,
            final_state: Vec::new(),
        },
        row: vec![0.0; width],
        state: vec![0.0; states],
        scratch: vec![0.0; states],
        progress,
        interval_integrations: 0,
        relaxed_samples: 0,
    };
    let adapter = Adapter::new(system);
    if config.method == Method::Radau {
        let grid = Grid { samples, rate_hz, config };
        let counts = collocation::collocate(&adapter, &mut recorder, &grid)?;
        let mut run = recorder.run;
        run.statistics = Statistics {
            number_of_steps: counts.steps,
            number_of_error_test_failures: counts.rejected_intervals,
            number_of_nonlinear_solver_iterations: counts.newton_iterations,
            number_of_nonlinear_solver_fails: counts.newton_failures,
            number_of_linear_solver_setups: counts.factorisations,
            number_of_jacobian_evaluations: counts.jacobians,
            number_of_rhs_evaluations: counts.evaluations,
            number_of_interval_integrations: recorder.interval_integrations,
            number_of_relaxed_samples: 0,
        };
        run.wall_time_s = clock.elapsed().as_secs_f64();
        run.final_state = recorder.state;
        return Ok(run);
    }
    let builder = OdeBuilder::<NalgebraMat<f64>>::new()
        .rtol(config.rtol)
        .atol(tolerances)
        .rhs_implicit(|y, _p, t, dy| adapter.rhs(y, t, dy), |y, _p, t, v, out| adapter.jv(y, t, v, out))
        .init(move |_p, _t, y| y.copy_from_slice(&y0), states);
    let grid = Grid { samples, rate_hz, config };
    let built = |r: &Recorder, e| r.fail(0.0, solver_failed(e));
    let refresh = |o: &mut diffsol::OdeSolverOptions<f64>| o.update_rhs_jacobian_after_steps = config.jacobian_refresh_steps;
    let solver_statistics = if algebraic.is_empty() {
        let mut problem = builder.build().map_err(|e| built(&recorder, e))?;
        refresh(&mut problem.ode_options);
        by_method(&problem, &adapter, &mut recorder, &grid)?
    } else {
        let mass_diagonal: Vec<f64> = (0..states).map(|k| if algebraic.contains(&k) { 0.0 } else { 1.0 }).collect();
        let mut problem = builder
            .mass(move |v, _p, _t, beta, y| {
                for k in 0..v.len() {
                    y[k] = mass_diagonal[k] * v[k] + beta * y[k];
                }
            })
            .build()
            .map_err(|e| built(&recorder, e))?;
        refresh(&mut problem.ode_options);
        by_method(&problem, &adapter, &mut recorder, &grid)?
    };
    let work = adapter.work.into_inner();
    let mut run = recorder.run;
    run.statistics = Statistics {
        number_of_steps: solver_statistics.number_of_steps,
        number_of_error_test_failures: solver_statistics.number_of_error_test_failures,
        number_of_nonlinear_solver_iterations: solver_statistics.number_of_nonlinear_solver_iterations,
        number_of_nonlinear_solver_fails: solver_statistics.number_of_nonlinear_solver_fails,
        number_of_linear_solver_setups: solver_statistics.number_of_linear_solver_setups,
        number_of_jacobian_evaluations: work.jacobians,
        number_of_rhs_evaluations: work.evaluations,
        number_of_interval_integrations: recorder.interval_integrations,
        number_of_relaxed_samples: recorder.relaxed_samples,
    };
    run.wall_time_s = clock.elapsed().as_secs_f64();
    run.final_state = recorder.state;
    Ok(run)
}

/// Builds the configured method's solver for `problem` (with or without a mass matrix) and
/// [`drive`]s it.
fn by_method<Eqn, S>(
    problem: &diffsol::OdeSolverProblem<Eqn>,
    adapter: &Adapter<S>,
    rec: &mut Recorder,
    grid: &Grid,
) -> Result<diffsol::ode_solver::OdeSolverStatistics, Failure>
where
    Eqn: diffsol::OdeEquationsImplicit<T = f64, V = diffsol::NalgebraVec<f64>, M = NalgebraMat<f64>, C = diffsol::NalgebraContext>,
    S: System + ?Sized,
{
    match grid.config.method {
        Method::Bdf => {
            let solver = problem.bdf::<BlockTriangularLu>().map_err(|e| rec.fail(0.0, solver_failed(e)))?;
            drive(solver, adapter, rec, grid)
        }
        Method::Esdirk34 => {
            let solver = problem.esdirk34::<BlockTriangularLu>().map_err(|e| rec.fail(0.0, solver_failed(e)))?;
            drive(solver, adapter, rec, grid)
        }
        Method::TrBdf2 => {
            let solver = problem.tr_bdf2::<BlockTriangularLu>().map_err(|e| rec.fail(0.0, solver_failed(e)))?;
            drive(solver, adapter, rec, grid)
        }
        // integrate() steps Radau itself, before building diffsol's problem
        Method::Radau => Err(rec.fail(0.0, Reason::Solver("radau is not one of diffsol's methods".into()))),
    }
}

/// The sample grid and the settings the drivers need.
pub(crate) struct Grid<'c> {
    pub(crate) samples: usize,
    pub(crate) rate_hz: f64,
    pub(crate) config: &'c SolverConfig,
}

/// Steps `solver` over the grid, recording every sample (stopping at each, or interpolating
/// when stepping freely); a shooting system goes through [`shoot`]. Returns diffsol's
/// statistics.
fn drive<'a, Eqn, M, S>(
    mut solver: M,
    adapter: &Adapter<S>,
    rec: &mut Recorder,
    grid: &Grid,
) -> Result<diffsol::ode_solver::OdeSolverStatistics, Failure>
where
    Eqn: diffsol::OdeEquations<T = f64, V = diffsol::NalgebraVec<f64>> + 'a,
    M: OdeSolverMethod<'a, Eqn>,
    S: System + ?Sized,
{
    let Grid { samples, rate_hz, config } = *grid;
    *solver.config_mut().as_base_mut().maximum_number_timesteps = config.max_steps;
    let mut interpolated = solver.state().y.clone();
    rec.state.copy_from_slice(solver.state().y.inner().as_slice());
    rec.push(adapter, 0.0, 0)?;
    if adapter.shooting(|_| ()).is_some() {
        shooting::shoot(&mut solver, adapter, rec, grid)?;
        return Ok(solver.get_statistics().clone());
    }
    let t_end = (samples.max(1) - 1) as f64 / rate_hz;
    if !config.stop_at_samples && samples > 1 {
        solver.set_stop_time(t_end).map_err(|e| rec.fail(solver.state().t, solver_failed(e)))?;
    }
    let mut k = 1;
    while k < samples {
        let t_stop = k as f64 / rate_hz;
        if config.stop_at_samples {
            solver.set_stop_time(t_stop).map_err(|e| rec.fail(solver.state().t, solver_failed(e)))?;
        }
        let reached = loop {
            if !config.stop_at_samples && solver.state().t >= t_stop {
                break false;
            }
            match solver.step() {
                Ok(OdeSolverStopReason::TstopReached) => break true,
                Ok(_) => {}
                Err(e) => return Err(rec.fail(solver.state().t, solver_failed(e))),
            }
        };
        // record every sample the last step passed
        while k < samples && (k as f64 / rate_hz) <= solver.state().t + 1e-12 {
            let t = k as f64 / rate_hz;
            if reached && (t - solver.state().t).abs() <= 1e-12 {
                rec.state.copy_from_slice(solver.state().y.inner().as_slice());
            } else {
                solver.interpolate_inplace(t, &mut interpolated).map_err(|e| rec.fail(t, solver_failed(e)))?;
                rec.state.copy_from_slice(interpolated.inner().as_slice());
            }
            rec.push(adapter, t, k)?;
            k += 1;
        }
    }
    Ok(solver.get_statistics().clone())
}
