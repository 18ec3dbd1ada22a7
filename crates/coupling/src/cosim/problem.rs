//! The problems roadrec integrates, handed to integrators outside it.
//!
//! A [`Problem`] is [`simulate`](super::simulate)'s plant over a road, or [`cosim`](super::cosim)'s
//! test plant, recovery plant and controller, as the first-order system `M y' = f(t, y)` the
//! diffsol driver integrates: the same right-hand side (road and noise held linearly between
//! samples), the same diagonal mass matrix (1, or 0 for the high-gain DAE's algebraic inputs),
//! the same consistent initial state, the same output map (the records of a run), and a
//! reference solution by roadrec's own integrator. scipy's Radau, BDF and LSODA (through the
//! Python package) or any other solver then run on exactly the problem roadrec solves, and their
//! errors are measured against the same reference.
//!
//! The Jacobian is by central differences (`2 n` evaluations of `f`), with the step
//! `h_j = 6.1e-6 max(|y_j|, 1)` (the cube root of machine epsilon: truncation and round-off
//! balanced, about 1e-10 relative for a smooth `f`); columns of states a row does not depend on
//! stay exactly zero, so the pair's block structure (the test plant does not see the recovery)
//! is exact. Every evaluation is counted, those inside Jacobians apart, so work is measured
//! deterministically as well as in wall time.

use super::{Coupled, Driven, Formulation, PairInputs, road_names, simulation_start};
use crate::integrate::{Run, SolverConfig, System, integrate};
use crate::plant::Plant;
use crate::{CouplingError, Measurement};
use roadrec_linear::recovery::Gains;

/// A plant as a problem owns it.
pub type OwnedPlant<'p> = Box<dyn Plant + Send + 'p>;

/// What a problem integrates.
enum Kind<'p> {
    /// A plant over a road, from static equilibrium ([`super::simulate`]).
    Simulation { plant: OwnedPlant<'p>, road: Vec<f64>, start: Vec<f64> },
    /// Test plant, recovery plant and controller ([`super::cosim`]).
    Cosimulation { test: OwnedPlant<'p>, recovery: OwnedPlant<'p>, gains: Gains, formulation: Formulation, inputs: PairInputs },
}

/// Evaluations made for the problem's caller.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// `f` evaluated at the caller's request ([`Problem::rhs`]).
    pub rhs_evaluations: usize,
    /// Jacobians built ([`Problem::jacobian`]).
    pub jacobian_evaluations: usize,
    /// `f` evaluated inside those Jacobians (`2 n` each).
    pub rhs_evaluations_in_jacobians: usize,
}

/// A problem `M y' = f(t, y)` on the sample grid `t_k = k / rate_hz`, `k < samples` (see the
/// module documentation).
pub struct Problem<'p> {
    kind: Kind<'p>,
    rate_hz: f64,
    samples: usize,
    /// Values per record ([`Problem::channels`]).
    width: usize,
    counts: Counts,
    /// Scratch of the Jacobian and output: `y +- h e_j` and `f` there.
    shifted: Vec<f64>,
    plus: Vec<f64>,
    minus: Vec<f64>,
}

impl<'p> Problem<'p> {
    /// `plant` over `road` (row-major, `plant.inputs()` per sample) at `rate_hz`, from static
    /// equilibrium on the first sample: [`super::simulate`]'s problem.
    ///
    /// # Errors
    /// A road that does not fit the plant; the static start fails.
    pub fn simulation(plant: OwnedPlant<'p>, road: Vec<f64>, rate_hz: f64) -> Result<Self, CouplingError> {
        check_rate(rate_hz)?;
        let start = simulation_start(plant.as_ref(), &road)?;
        let samples = road.len() / plant.inputs();
        Ok(Problem::new(Kind::Simulation { plant, road, start }, rate_hz, samples))
    }

    /// Test plant, recovery plant and controller over `road`: [`super::cosim`]'s problem, with
    /// its checks (plants that fit, stable gains, a formulation for co-simulation).
    ///
    /// # Errors
    /// As [`super::cosim`] before it integrates.
    pub fn cosimulation(
        test: OwnedPlant<'p>,
        recovery: OwnedPlant<'p>,
        gains: Gains,
        road: &[f64],
        rate_hz: f64,
        formulation: Formulation,
        measurement: &Measurement,
    ) -> Result<Self, CouplingError> {
        check_rate(rate_hz)?;
        let inputs = PairInputs::new(test.as_ref(), recovery.as_ref(), &gains, road, formulation, measurement)?;
        let samples = inputs.samples;
        Ok(Problem::new(Kind::Cosimulation { test, recovery, gains, formulation, inputs }, rate_hz, samples))
    }

    fn new(kind: Kind<'p>, rate_hz: f64, samples: usize) -> Self {
        let mut problem = Problem {
            kind,
            rate_hz,
            samples,
            width: 0,
            counts: Counts::default(),
            shifted: Vec::new(),
            plus: Vec::new(),
            minus: Vec::new(),
        };
        problem.width = problem.channels().len();
        let n = problem.states();
        problem.shifted = vec![0.0; n];
        problem.plus = vec![0.0; n];
        problem.minus = vec![0.0; n];
        problem
    }

    /// Runs `f` on the problem as the integrator's [`System`].
    fn with_system<R>(&mut self, f: impl FnOnce(&mut dyn System) -> R) -> R {
        let rate_hz = self.rate_hz;
        match &mut self.kind {
            Kind::Simulation { plant, road, start } => f(&mut Driven::new(plant.as_mut(), road, rate_hz, start)),
            Kind::Cosimulation { test, recovery, gains, formulation, inputs } => {
                f(&mut Coupled::new(test.as_mut(), recovery.as_mut(), gains, inputs, rate_hz, *formulation))
            }
        }
    }

    /// State size `n`.
    pub fn states(&self) -> usize {
        match &self.kind {
            Kind::Simulation { plant, .. } => plant.states(),
            Kind::Cosimulation { test, recovery, .. } => test.states() + recovery.states() + recovery.inputs(),
        }
    }

    /// The states' names with units: the plant's, or `test_*`, `recovery_*` and the
    /// recovered roads (`road_m`, `road{i}_m`).
    pub fn state_names(&self) -> Vec<String> {
        match &self.kind {
            Kind::Simulation { plant, .. } => plant.state_names(),
            Kind::Cosimulation { test, recovery, .. } => {
                let m = recovery.inputs();
                let mut names: Vec<String> = test.state_names().iter().map(|s| format!("test_{s}")).collect();
                names.extend(recovery.state_names().iter().map(|s| format!("recovery_{s}")));
                names.extend(road_names(m));
                names
            }
        }
    }

    /// Samples of the grid.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Sample rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// The initial state: static equilibrium (and `u = 0`), consistent for the DAE too.
    pub fn initial(&mut self) -> Vec<f64> {
        self.with_system(|s| s.initial())
    }

    /// The diagonal of `M`: 1 for differential states, 0 for algebraic ones.
    pub fn mass_diagonal(&mut self) -> Vec<f64> {
        let n = self.states();
        let algebraic = self.with_system(|s| s.algebraic());
        (0..n).map(|k| if algebraic.contains(&k) { 0.0 } else { 1.0 }).collect()
    }

    /// The absolute tolerance per state roadrec's integrator uses at `config`.
    pub fn absolute_tolerances(&mut self, config: &SolverConfig) -> Vec<f64> {
        self.with_system(|s| s.absolute_tolerances(config))
    }

    /// The names of [`Problem::output`]'s values, unit-suffixed: a run's channels.
    pub fn channels(&mut self) -> Vec<String> {
        self.with_system(|s| s.channels())
    }

    /// How many values [`Problem::output`] writes.
    pub fn width(&self) -> usize {
        self.width
    }

    fn check_state(&self, what: &'static str, found: usize) -> Result<(), CouplingError> {
        let n = self.states();
        if found != n {
            return Err(CouplingError::ProblemSize { what, found, expected: n });
        }
        Ok(())
    }

    /// `f(t, y)` into `dy`.
    ///
    /// # Errors
    /// `y` or `dy` not of the state size; `t` not finite.
    pub fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), CouplingError> {
        self.check_state("y", y.len())?;
        self.check_state("dy", dy.len())?;
        check_time(t)?;
        self.counts.rhs_evaluations += 1;
        self.with_system(|s| s.rhs(t, y, dy));
        Ok(())
    }

    /// `df/dy` at `(t, y)` by central differences into `jacobian` (column-major, `n x n`).
    ///
    /// # Errors
    /// `y` not of the state size, `jacobian` not `n x n`; `t` not finite.
    pub fn jacobian(&mut self, t: f64, y: &[f64], jacobian: &mut [f64]) -> Result<(), CouplingError> {
        self.check_state("y", y.len())?;
        let n = y.len();
        if jacobian.len() != n * n {
            return Err(CouplingError::ProblemSize { what: "jacobian", found: jacobian.len(), expected: n * n });
        }
        check_time(t)?;
        self.counts.jacobian_evaluations += 1;
        self.counts.rhs_evaluations_in_jacobians += 2 * n;
        let (mut shifted, mut plus, mut minus) =
            (std::mem::take(&mut self.shifted), std::mem::take(&mut self.plus), std::mem::take(&mut self.minus));
        shifted.copy_from_slice(y);
        self.with_system(|s| {
            for j in 0..n {
                let h = JACOBIAN_STEP * y[j].abs().max(1.0);
                shifted[j] = y[j] + h;
                s.rhs(t, &shifted, &mut plus);
                shifted[j] = y[j] - h;
                s.rhs(t, &shifted, &mut minus);
                shifted[j] = y[j];
                for (out, (p, m)) in jacobian[j * n..(j + 1) * n].iter_mut().zip(plus.iter().zip(&minus)) {
                    *out = (p - m) / (2.0 * h);
                }
            }
        });
        (self.shifted, self.plus, self.minus) = (shifted, plus, minus);
        Ok(())
    }

    /// The record at `(t, y)`: the values [`Problem::channels`] names, as a run records them.
    ///
    /// # Errors
    /// `y` not of the state size, `out` not of the channels' count; `t` not finite.
    pub fn output(&mut self, t: f64, y: &[f64], out: &mut [f64]) -> Result<(), CouplingError> {
        self.check_state("y", y.len())?;
        check_time(t)?;
        if out.len() != self.width {
            return Err(CouplingError::ProblemSize { what: "output", found: out.len(), expected: self.width });
        }
        let mut scratch = std::mem::take(&mut self.plus);
        self.with_system(|s| s.record(t, y, &mut scratch, out));
        self.plus = scratch;
        Ok(())
    }

    /// The evaluations made so far for the caller.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Forgets the counts.
    pub fn reset_counts(&mut self) {
        self.counts = Counts::default();
    }

    /// The solution by roadrec's integrator at `config`, recorded on the sample grid: what
    /// [`super::simulate`] or [`super::cosim`] returns for the same inputs (a reference for
    /// other solvers at a tight tolerance).
    ///
    /// # Errors
    /// Settings out of range; the integration fails (with the partial records).
    pub fn solve(&mut self, config: &SolverConfig, progress: &mut dyn FnMut(usize)) -> Result<Run, CouplingError> {
        config.check()?;
        let (samples, rate_hz) = (self.samples, self.rate_hz);
        Ok(self.with_system(|s| integrate(s, samples, rate_hz, config, progress))?)
    }
}

/// The central-difference step relative to `max(|y_j|, 1)`: the cube root of machine epsilon.
pub const JACOBIAN_STEP: f64 = 6.055454452393343e-6;

fn check_rate(rate_hz: f64) -> Result<(), CouplingError> {
    if !(rate_hz > 0.0 && rate_hz.is_finite()) {
        return Err(CouplingError::Setting { setting: "rate_hz", value: rate_hz, problem: "is not a positive sample rate" });
    }
    Ok(())
}

fn check_time(t: f64) -> Result<(), CouplingError> {
    if !t.is_finite() {
        return Err(CouplingError::Setting { setting: "t", value: t, problem: "is not a finite time" });
    }
    Ok(())
}

#[cfg(test)]
mod tests;
