//! Single shooting for systems whose inputs are solved sample by sample ([`Shooting`]): each
//! interval is integrated, its end inputs corrected by Broyden's secant, and the interval
//! integrated again from its start until the correction is within the tolerance. The sampled
//! offline recovery is the one such system ([`crate::cosim::recover`]).

use super::{Adapter, Failure, Grid, Reason, Recorder, System, solver_failed};
use diffsol::{OdeSolverMethod, OdeSolverStopReason, VectorCommon};

/// A system whose inputs ramp linearly over each sample interval, from the values accepted at
/// its start to unknown end values that make a residual vanish at its end (single shooting per
/// interval). [`integrate`](super::integrate) integrates the interval, corrects the end values by Broyden's method
/// (started from [`Shooting::derivative`]) and integrates the interval again from its start
/// until the correction is at most [`Shooting::tolerance`].
pub trait Shooting {
    /// Unknown inputs per sample.
    fn unknowns(&self) -> usize;
    /// The inputs at `t = 0`.
    fn start(&self) -> Vec<f64>;
    /// Sets the ramp of the interval that ends at sample `k`.
    fn set_ramp(&mut self, k: usize, start: &[f64], end: &[f64]);
    /// The residual at sample `k` for state `y` and end inputs `end`.
    fn residual(&mut self, k: usize, y: &[f64], end: &[f64], out: &mut [f64]);
    /// The residual at sample `k` for end inputs `end` from the outputs of the system's last
    /// [`System::rhs`] call, which the caller made at the interval's end state with those end
    /// inputs (a stiffly accurate collocation's last stage): `residual` without evaluating the
    /// plant again. `false` (the default) when the system keeps no such outputs; the caller
    /// then calls `residual`.
    fn residual_after_rhs(&mut self, _k: usize, _end: &[f64], _out: &mut [f64]) -> bool {
        false
    }
    /// The residual's derivative in the end inputs with the state held (`residual` is the
    /// residual at `end`).
    ///
    /// # Errors
    /// The inputs do not determine the residual (a singular derivative), with the reason.
    fn derivative(&mut self, k: usize, y: &[f64], end: &[f64], residual: &[f64]) -> Result<nalgebra::DMatrix<f64>, ShootingError>;
    /// Largest accepted correction of an end input (its units).
    fn tolerance(&self) -> f64;
}

/// Why the inputs of a shooting interval cannot be solved for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShootingError {
    /// The road inputs do not move the accelerations (`H dy/du` singular).
    #[error(
        "the road inputs do not act on the accelerations at t = {time_s:.6} s (a wheel off the ground?): the road there cannot be recovered"
    )]
    InputsDoNotAct {
        /// Time of the sample, s.
        time_s: f64,
    },
    /// The residual's derivative in the inputs is singular.
    #[error("the residual's derivative in the inputs is singular at sample {sample}")]
    SingularDerivative {
        /// The sample.
        sample: usize,
    },
}

/// Integrations of one interval before the shooting gives up on its tolerance.
const MAX_SHOOTING_ITERATIONS: usize = 12;

/// How far above the shooting tolerance a sample's best iterate may stall and still be accepted
/// (counted in [`Statistics::number_of_relaxed_samples`](super::Statistics::number_of_relaxed_samples)). The corrections stall where the
/// integration error of the interval, which the residual carries, outweighs the tolerance: the
/// double wishbone's offline recovery from a 1e-8 recording stalled at 3 to 12 times its 2e-9 m
/// tolerance and failed there, at one sample in thousands, while its neighbours converged.
pub const RELAXED_FACTOR: f64 = 100.0;

/// Broyden's secant for the end inputs of the interval being integrated; the derivative carries
/// over from interval to interval (it changes slowly along the run).
struct Secant {
    derivative: Option<nalgebra::DMatrix<f64>>,
    last_end: nalgebra::DVector<f64>,
    last_residual: nalgebra::DVector<f64>,
}

impl Secant {
    fn new(m: usize) -> Self {
        Secant { derivative: None, last_end: nalgebra::DVector::zeros(m), last_residual: nalgebra::DVector::zeros(m) }
    }

    /// The correction to subtract from `end`, given its residual; `first`: the interval's first
    /// integration (no secant through an earlier one yet).
    fn correction(
        &mut self,
        shooting: &mut dyn Shooting,
        k: usize,
        y: &[f64],
        end: &[f64],
        residual: &[f64],
        first: bool,
    ) -> Result<nalgebra::DVector<f64>, ShootingError> {
        let end_v = nalgebra::DVector::from_column_slice(end);
        let residual_v = nalgebra::DVector::from_column_slice(residual);
        if let (Some(d), false) = (&mut self.derivative, first) {
            let step = &end_v - &self.last_end;
            let norm2 = step.norm_squared();
            if norm2 > 0.0 {
                let change = &residual_v - &self.last_residual;
                *d += (change - &*d * &step) * step.transpose() / norm2;
            }
        }
        self.last_end = end_v;
        self.last_residual = residual_v.clone();
        let solve = |d: &nalgebra::DMatrix<f64>| d.clone().lu().solve(&residual_v).filter(|c| c.iter().all(|x| x.is_finite()));
        if let Some(c) = self.derivative.as_ref().and_then(solve) {
            return Ok(c);
        }
        // no secant yet, or a singular one: the direct derivative
        let d = shooting.derivative(k, y, end, residual)?;
        let c = solve(&d).ok_or(ShootingError::SingularDerivative { sample: k })?;
        self.derivative = Some(d);
        Ok(c)
    }

    /// Forgets the secant (the next correction starts from the direct derivative).
    fn reset(&mut self) {
        self.derivative = None;
    }
}

/// Sample by sample: integrate each interval, correct its end inputs, integrate it again from
/// the interval's start until the correction is within the tolerance ([`Shooting`]).
pub(crate) fn shoot<'a, Eqn, M, S>(solver: &mut M, adapter: &Adapter<S>, rec: &mut Recorder, grid: &Grid) -> Result<(), Failure>
where
    Eqn: diffsol::OdeEquations<T = f64, V = diffsol::NalgebraVec<f64>> + 'a,
    M: OdeSolverMethod<'a, Eqn>,
    S: System + ?Sized,
{
    let Some((unknowns, mut previous, tolerance)) = adapter.shooting(|s| (s.unknowns(), s.start(), s.tolerance())) else {
        return Ok(());
    };
    let mut secant = Secant::new(unknowns);
    let mut start = previous.clone();
    let mut end = start.clone();
    let mut residual = vec![0.0; unknowns];
    for k in 1..grid.samples {
        let t_stop = k as f64 / grid.rate_hz;
        let checkpoint = solver.state_clone();
        // predicted by the line through the last two samples
        for i in 0..end.len() {
            end[i] = 2.0 * start[i] - previous[i];
        }
        let mut iteration = 0;
        // the iterate with the smallest correction so far, and whether this pass re-integrates
        // it for good
        let mut best: Option<(f64, Vec<f64>)> = None;
        let mut relaxed = false;
        loop {
            if iteration > 0 {
                adapter.set_reuse(true);
                solver.set_state(checkpoint.clone());
                adapter.set_reuse(false);
            }
            adapter.shooting(|s| s.set_ramp(k, &start, &end));
            rec.interval_integrations += 1;
            solver.set_stop_time(t_stop).map_err(|e| rec.fail(solver.state().t, solver_failed(e)))?;
            loop {
                match solver.step() {
                    Ok(OdeSolverStopReason::TstopReached) => break,
                    Ok(_) => {}
                    Err(e) => return Err(rec.fail(solver.state().t, solver_failed(e))),
                }
            }
            rec.state.copy_from_slice(solver.state().y.inner().as_slice());
            adapter.shooting(|s| s.residual(k, &rec.state, &end, &mut residual));
            if residual.iter().any(|r| !r.is_finite()) {
                return Err(rec.fail(t_stop, Reason::ResidualNotFinite));
            }
            if relaxed {
                rec.relaxed_samples += 1;
                break;
            }
            let correction = adapter
                .shooting(|s| secant.correction(s, k, &rec.state, &end, &residual, iteration == 0))
                .unwrap_or(Err(ShootingError::SingularDerivative { sample: k }))
                .map_err(|source| rec.fail(t_stop, Reason::Unsolvable { sample: k, source }))?;
            let size = correction.amax();
            if size <= tolerance {
                break;
            }
            if best.as_ref().is_none_or(|(b, _)| size < *b) {
                best = Some((size, end.clone()));
            }
            iteration += 1;
            if iteration >= MAX_SHOOTING_ITERATIONS {
                match &best {
                    Some((b, e)) if *b <= RELAXED_FACTOR * tolerance => {
                        end.copy_from_slice(e);
                        relaxed = true;
                        continue;
                    }
                    _ => {
                        let smallest = best.as_ref().map_or(size, |(b, _)| *b);
                        return Err(
                            rec.fail(t_stop, Reason::NotConverged { sample: k, iterations: MAX_SHOOTING_ITERATIONS, smallest, tolerance })
                        );
                    }
                }
            }
            if iteration == MAX_SHOOTING_ITERATIONS / 2 {
                // slow convergence: the secant has gone stale
                secant.reset();
            }
            for (e, c) in end.iter_mut().zip(correction.iter()) {
                *e -= c;
            }
        }
        rec.push(adapter, t_stop, k)?;
        previous.copy_from_slice(&start);
        start.copy_from_slice(&end);
    }
    Ok(())
}
