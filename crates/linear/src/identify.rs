//! Vehicle parameters from a recording: output-error identification.
//!
//! A linear system `x' = A(p) x + B(p) u`, `y = C(p) x + D(p) u` is driven by the recorded input
//! `u` (the road under each tire, or, with the road unknown, the wheel's own acceleration) and
//! its outputs are fitted to the recorded accelerations `r` in least squares:
//!
//! `min over theta  sum_k |y_k(theta) + b - r_k|^2`, `theta = (ln p_free, x_0, b)`,
//!
//! with the initial state `x_0` and a constant bias `b` per channel as nuisance parameters
//! (a recording does not start at rest; accelerometers have offsets), the physical parameters on
//! a log scale (positive by construction; their uncertainties come out relative). The outputs
//! are those of the exact discretisation that `simulate` runs (the input held linearly or
//! constant between samples), so an exact recording is fitted to rounding.
//!
//! **Derivatives are exact.** For one parameter `p` the sensitivity `s = dx/dp` obeys
//! `s' = A s + A_p x + B_p u`, so the augmented system `[[A, 0], [A_p, A]]`, `[B; B_p]`,
//! discretised exactly with the same hold, gives `ds_k` without truncation error; the output
//! sensitivity is `C_p x + C s + D_p u`. `A_p` and the others come from `M, C, K, F` (thesis
//! eq. 3.13): the assembly is affine in every mass, inertia, stiffness and damping, so the
//! central difference of the assembled matrices is their derivative to rounding, and
//! `d(M^-1)/dp = -M^-1 M_p M^-1` carries it through the state space analytically. Geometry
//! (`*_distance_m`) enters non-affinely and is held at its given value.
//!
//! The minimiser is MINPACK's Levenberg-Marquardt (`levenberg-marquardt` crate). At the optimum
//! the covariance is `s^2 (J^T J)^-1` with `s^2 = RSS / (m - n)`, from the SVD of the Jacobian
//! with columns scaled to unit length, so that a near-null direction is found whatever the
//! units. A free parameter is reported unidentifiable when it takes part in a null direction
//! (singular value below [`RANK_TOLERANCE`] of the largest: the accelerations depend only on a
//! combination, as all the masses and stiffnesses do on their ratio) or when its 1-sigma
//! uncertainty exceeds [`MAX_RELATIVE_UNCERTAINTY`] (the recording does not excite it). A
//! parameter the recorded input does not excite at all (its Jacobian column from rest below
//! [`NOT_EXCITED`] of the largest: roll on a road the same under both tracks) is held at its
//! start before the fit, which could otherwise move it to fit noise through the initial state.
//!
//! **With the road unknown** ([`Transmissibility`]) the body of a quarter car obeys
//! `m_s z_s'' = -k_s e - c_s e'` with `e = z_s - z_w`, so `e'' = -(k_s e + c_s e') / m_s - z_w''`:
//! the wheel's measured acceleration drives a stable second-order system whose output is the
//! body's acceleration. `k_s / m_s` and `c_s / m_s` follow without the road; the tire and the
//! unsprung mass act only through the road and stay unknown.

use crate::LinearError;
use crate::discretize::discretize;
use nalgebra::{DMatrix, DVector};
use roadrec_signal::Hold;

/// Relative singular value of the column-scaled Jacobian below which a direction counts as
/// null (exact degeneracies sit at rounding, 1e-13; the weakest real ones measured at 1e-4).
pub const RANK_TOLERANCE: f64 = 1e-8;

/// Least share of the recorded accelerations' variance (about each channel's mean) that the
/// fitted model must explain: below it the fit describes something else (the wrong road or its
/// alignment, the wrong units, noise that swamps the motion) and no parameter is reported.
pub const MIN_EXPLAINED_VARIANCE: f64 = 0.5;

/// Largest relative 1-sigma uncertainty of an identified parameter.
pub const MAX_RELATIVE_UNCERTAINTY: f64 = 0.3;

/// Norm of a parameter's Jacobian column from rest (the response the recorded input drives),
/// relative to the largest, at or below which the input does not excite it: an exact symmetry
/// leaves rounding, 1e-15 and below (roll on a road the same under both tracks); the weakest
/// real excitation is many orders above (relative singular values of 1e-4, [`RANK_TOLERANCE`]).
pub const NOT_EXCITED: f64 = 1e-9;

mod parameters;
mod prior;
pub use parameters::{Derivative, ModelParams, Parametrised, Transmissibility, VehicleParameters};
pub use prior::{PriorFit, Waviness, identify_with_prior};

/// A recording to fit.
#[derive(Debug, Clone)]
pub struct Record<'a> {
    /// The system's inputs, row-major `samples x inputs`.
    pub inputs: &'a [f64],
    /// The measured outputs, row-major `samples x outputs.len()`.
    pub measured: &'a [f64],
    /// Which of the system's outputs are measured, in the column order of `measured`.
    pub outputs: Vec<usize>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// How the inputs are held between samples.
    pub hold: Hold,
    /// Each channel's weight in the residual (empty: all 1, the maximum-likelihood choice for
    /// equal white noise on every channel).
    pub weights: Vec<f64>,
}

/// Why a free parameter is not identified.
#[derive(Debug, Clone, PartialEq)]
pub enum Unidentifiable {
    /// The outputs depend on it only through a combination with the others.
    Combination {
        /// The parameters of the null direction.
        with: Vec<String>,
    },
    /// The accelerations do not depend on it at all.
    NotExcited,
    /// Its uncertainty is too large: the recording does not excite it.
    Uncertain {
        /// Relative 1-sigma uncertainty.
        relative: f64,
    },
}

impl std::fmt::Display for Unidentifiable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unidentifiable::Combination { with } => write!(
                f,
                "the accelerations depend on {} only together (scaling them together leaves the fit unchanged): fix one of them with --fix",
                with.join(", ")
            ),
            Unidentifiable::NotExcited => write!(
                f,
                "the accelerations do not depend on it: the recording does not excite it (a flat road, a vehicle at rest, or a motion the road does not drive, as roll on a road the same under both tracks): held at its start; drive over a road that excites it"
            ),
            Unidentifiable::Uncertain { relative } => write!(
                f,
                "its 1-sigma uncertainty is {:.0} % (above {:.0} %): the recording does not excite it; a longer or rougher drive does",
                100.0 * relative,
                100.0 * MAX_RELATIVE_UNCERTAINTY
            ),
        }
    }
}

/// The result of a fit.
#[derive(Debug, Clone)]
pub struct Identification {
    /// Every parameter's value (identified or held), in key order.
    pub values: Vec<f64>,
    /// The free parameters' key indices.
    pub free: Vec<usize>,
    /// The free parameters' 1-sigma uncertainties, in their units.
    pub uncertainty: Vec<f64>,
    /// Per free parameter: `None` when identified, else why not.
    pub unidentifiable: Vec<Option<Unidentifiable>>,
    /// RMS of the residual over all channels, m/s^2.
    pub fit_rms_mps2: f64,
    /// Share of the recorded variance (about each channel's mean) that the fit explains.
    pub explained_variance: f64,
    /// RMS of the residual per channel, m/s^2.
    pub channel_rms_mps2: Vec<f64>,
    /// The fitted bias per channel, m/s^2.
    pub bias_mps2: Vec<f64>,
    /// The fitted outputs (bias included), row-major like `measured`.
    pub fitted: Vec<f64>,
    /// Residual evaluations.
    pub evaluations: usize,
    /// The minimiser's reason for stopping.
    pub termination: String,
}

/// What is fitted besides the physical parameters.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// Fit a bias per channel.
    pub bias: bool,
    /// Most residual evaluations (as a multiple of `(parameters + 1)`).
    pub patience: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings { bias: true, patience: 100 }
    }
}

struct Fitter<'a> {
    model: &'a dyn Parametrised,
    start: Vec<f64>,
    free: Vec<usize>,
    record: &'a Record<'a>,
    settings: Settings,
    states: usize,
}

/// Residuals at one point of a fit.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The weighted residual, row-major `samples x channels`.
    pub residual: Vec<f64>,
    /// Its Jacobian with respect to `theta`.
    pub jacobian: DMatrix<f64>,
    /// The fitted outputs (bias included, unweighted).
    pub fitted: Vec<f64>,
}

/// A least-squares problem in `theta = (ln p_free, nuisance...)` for [`fit`]: the linear
/// models' exact sensitivities here, a nonlinear plant's finite differences elsewhere.
pub trait Residuals {
    /// Residuals and Jacobian at `theta`.
    ///
    /// # Errors
    /// Values the model refuses.
    fn evaluate(&self, theta: &[f64]) -> Result<Evaluation, LinearError>;
}

impl Residuals for Fitter<'_> {
    fn evaluate(&self, theta: &[f64]) -> Result<Evaluation, LinearError> {
        Fitter::evaluate(self, theta)
    }
}

impl Fitter<'_> {
    fn values(&self, theta: &[f64]) -> Vec<f64> {
        let mut values = self.start.clone();
        for (i, &j) in self.free.iter().enumerate() {
            values[j] = theta[i].exp();
        }
        // (an overflowing value is refused by the model's parameter checks)
        values
    }

    fn columns(&self) -> usize {
        self.free.len() + self.states + if self.settings.bias { self.record.outputs.len() } else { 0 }
    }

    /// Residuals and their exact Jacobian at `theta`.
    fn evaluate(&self, theta: &[f64]) -> Result<Evaluation, LinearError> {
        let values = self.values(theta);
        let (ss, derivatives) = self.model.system(&values, &self.free)?;
        let rec = self.record;
        let (n, m) = (ss.states(), ss.inputs());
        let l = rec.outputs.len();
        let samples = rec.inputs.len() / m;
        let pick = |c: &DMatrix<f64>| DMatrix::from_fn(l, c.ncols(), |i, j| c[(rec.outputs[i], j)]);
        let (c, d) = (pick(&ss.c), pick(&ss.d));
        let dt = 1.0 / rec.rate_hz;
        let discrete = discretize(&ss.a, &ss.b, dt, rec.hold);
        struct Sensitivity {
            dphi: DMatrix<f64>,
            dg0: DMatrix<f64>,
            dg1: DMatrix<f64>,
            dc: DMatrix<f64>,
            dd: DMatrix<f64>,
            scale: f64,
            s: DVector<f64>,
        }
        let mut sens: Vec<Sensitivity> = derivatives
            .iter()
            .zip(&self.free)
            .map(|(der, &j)| {
                let mut a2 = DMatrix::zeros(2 * n, 2 * n);
                a2.view_mut((0, 0), (n, n)).copy_from(&ss.a);
                a2.view_mut((n, n), (n, n)).copy_from(&ss.a);
                a2.view_mut((n, 0), (n, n)).copy_from(&der.a);
                let mut b2 = DMatrix::zeros(2 * n, m);
                b2.view_mut((0, 0), (n, m)).copy_from(&ss.b);
                b2.view_mut((n, 0), (n, m)).copy_from(&der.b);
                let d2 = discretize(&a2, &b2, dt, rec.hold);
                Sensitivity {
                    dphi: d2.phi.view((n, 0), (n, n)).into_owned(),
                    dg0: d2.gamma_now.view((n, 0), (n, m)).into_owned(),
                    dg1: d2.gamma_next.view((n, 0), (n, m)).into_owned(),
                    dc: pick(&der.c),
                    dd: pick(&der.d),
                    scale: values[j],
                    s: DVector::zeros(n),
                }
            })
            .collect();
        let p = self.free.len();
        let x0 = &theta[p..p + n];
        let bias = if self.settings.bias { &theta[p + n..p + n + l] } else { &[][..] };
        let rows = samples * l;
        let weight: Vec<f64> = (0..l).map(|i| rec.weights.get(i).copied().unwrap_or(1.0)).collect();
        let mut jacobian = DMatrix::zeros(rows, self.columns());
        let mut residual = vec![0.0; rows];
        let mut fitted = vec![0.0; rows];
        let mut x = DVector::from_column_slice(x0);
        // d x_k / d x_0 = Phi^k
        let mut transition = DMatrix::<f64>::identity(n, n);
        let (mut next_x, mut next_s) = (DVector::zeros(n), DVector::zeros(n));
        let mut y = DVector::zeros(l);
        let mut dy = DVector::zeros(l);
        let mut c_transition = DMatrix::zeros(l, n);
        for k in 0..samples {
            let now = nalgebra::DVectorView::from_slice(&rec.inputs[k * m..(k + 1) * m], m);
            y.gemv(1.0, &c, &x, 0.0);
            y.gemv(1.0, &d, &now, 1.0);
            for i in 0..l {
                let row = k * l + i;
                let value = y[i] + bias.get(i).copied().unwrap_or(0.0);
                fitted[row] = value;
                residual[row] = weight[i] * (value - rec.measured[row]);
            }
            for (j, sv) in sens.iter().enumerate() {
                dy.gemv(1.0, &sv.dc, &x, 0.0);
                dy.gemv(1.0, &c, &sv.s, 1.0);
                dy.gemv(1.0, &sv.dd, &now, 1.0);
                for i in 0..l {
                    jacobian[(k * l + i, j)] = weight[i] * sv.scale * dy[i];
                }
            }
            c_transition.gemm(1.0, &c, &transition, 0.0);
            for i in 0..l {
                for s in 0..n {
                    jacobian[(k * l + i, p + s)] = weight[i] * c_transition[(i, s)];
                }
                if self.settings.bias {
                    jacobian[(k * l + i, p + n + i)] = weight[i];
                }
            }
            if k + 1 == samples {
                break;
            }
            let next = nalgebra::DVectorView::from_slice(&rec.inputs[(k + 1) * m..(k + 2) * m], m);
            for sv in &mut sens {
                next_s.gemv(1.0, &discrete.phi, &sv.s, 0.0);
                next_s.gemv(1.0, &sv.dphi, &x, 1.0);
                next_s.gemv(1.0, &sv.dg0, &now, 1.0);
                next_s.gemv(1.0, &sv.dg1, &next, 1.0);
                std::mem::swap(&mut sv.s, &mut next_s);
            }
            next_x.gemv(1.0, &discrete.phi, &x, 0.0);
            next_x.gemv(1.0, &discrete.gamma_now, &now, 1.0);
            next_x.gemv(1.0, &discrete.gamma_next, &next, 1.0);
            std::mem::swap(&mut x, &mut next_x);
            transition = &discrete.phi * &transition;
        }
        if residual.iter().any(|r| !r.is_finite()) {
            return Err(LinearError::NotFinite { what: "the model's accelerations", at: "at these parameters" });
        }
        Ok(Evaluation { residual, jacobian, fitted })
    }
}

struct Problem<'a> {
    fitter: &'a dyn Residuals,
    theta: nalgebra_lm::DVector<f64>,
    current: Option<Evaluation>,
    refused: Vec<f64>,
    evaluations: usize,
}

impl levenberg_marquardt::LeastSquaresProblem<f64, nalgebra_lm::Dyn, nalgebra_lm::Dyn> for Problem<'_> {
    type ResidualStorage = nalgebra_lm::VecStorage<f64, nalgebra_lm::Dyn, nalgebra_lm::U1>;
    type JacobianStorage = nalgebra_lm::VecStorage<f64, nalgebra_lm::Dyn, nalgebra_lm::Dyn>;
    type ParameterStorage = nalgebra_lm::VecStorage<f64, nalgebra_lm::Dyn, nalgebra_lm::U1>;

    fn set_params(&mut self, x: &nalgebra_lm::DVector<f64>) {
        self.theta.copy_from(x);
        self.evaluations += 1;
        // a trial point the model refuses (a parameter overflowing along a near-null
        // direction) gets a residual far above any accepted one, so the step is rejected and
        // the trust region shrinks
        self.current = Some(self.fitter.evaluate(x.as_slice()).unwrap_or_else(|_| Evaluation {
            residual: self.refused.clone(),
            jacobian: DMatrix::zeros(0, 0),
            fitted: Vec::new(),
        }));
    }

    fn params(&self) -> nalgebra_lm::DVector<f64> {
        self.theta.clone()
    }

    fn residuals(&self) -> Option<nalgebra_lm::DVector<f64>> {
        self.current.as_ref().map(|e| nalgebra_lm::DVector::from_column_slice(&e.residual))
    }

    fn jacobian(&self) -> Option<nalgebra_lm::DMatrix<f64>> {
        self.current
            .as_ref()
            .map(|e| nalgebra_lm::DMatrix::from_column_slice(e.jacobian.nrows(), e.jacobian.ncols(), e.jacobian.as_slice()))
    }
}

/// Fits the `free` parameters of `model` (key indices; the others held at `start`) to `record`.
///
/// # Errors
/// No free parameter, a key that cannot be freed, sizes that do not fit, a failed fit, or no
/// parameter identifiable ([`LinearError::Unidentifiable`]).
pub fn identify(
    model: &dyn Parametrised,
    start: &[f64],
    free: &[usize],
    record: &Record<'_>,
    settings: Settings,
) -> Result<Identification, LinearError> {
    let keys = model.keys();
    if free.is_empty() {
        return Err(LinearError::AllFixed);
    }
    if let Some(&j) = free.iter().find(|&&j| !model.can_free(&keys[j])) {
        return Err(LinearError::Geometry { key: keys[j].clone() });
    }
    for &j in free {
        crate::check_positive(&keys[j], start[j])?;
    }
    let (ss, _) = model.system(start, &[])?;
    let (m, l) = (ss.inputs(), record.outputs.len());
    if record.outputs.iter().any(|&i| i >= ss.outputs())
        || !record.inputs.len().is_multiple_of(m)
        || record.measured.len() != record.inputs.len() / m * l
    {
        return Err(LinearError::Samples {
            inputs_found: record.inputs.len(),
            inputs: m,
            measured_found: record.measured.len(),
            channels: l,
        });
    }
    crate::check_positive("rate_hz", record.rate_hz)?;
    let fitter = Fitter { model, start: start.to_vec(), free: free.to_vec(), record, settings, states: ss.states() };
    let nuisance = fitter.columns() - free.len();
    fit(&fitter, keys, start, free, nuisance, record.measured, l, &record.weights, settings)
}

/// The minimisation, uncertainties and verdicts of [`identify`] for any [`Residuals`]:
/// `theta = (ln p_free, nuisance...)` with the channel biases last when `settings.bias`;
/// `measured` row-major with `channels` columns, weighted by `weights` (empty: 1).
///
/// # Errors
/// As [`identify`].
#[allow(clippy::too_many_arguments)]
pub fn fit(
    residuals: &dyn Residuals,
    keys: &[String],
    start: &[f64],
    free: &[usize],
    nuisance: usize,
    measured: &[f64],
    channels: usize,
    weights: &[f64],
    settings: Settings,
) -> Result<Identification, LinearError> {
    let l = channels;
    let unknowns = free.len() + nuisance;
    if measured.len() <= 2 * unknowns {
        return Err(LinearError::Unidentifiable {
            parameters: free.iter().map(|&j| keys[j].clone()).collect(),
            reason: format!("{} samples cannot fix {unknowns} unknowns: record longer", measured.len() / l.max(1)),
        });
    }
    let mut theta0: Vec<f64> = free.iter().map(|&j| start[j].ln()).collect();
    theta0.resize(unknowns, 0.0);
    let first = residuals.evaluate(&theta0)?;
    // a parameter the input does not excite (its column from rest is rounding) would still move
    // the fit through the fitted initial state, a transient fitted to noise (a full car's roll
    // inertia came out 4.6 times too large with a 13 % "uncertainty"): it is held at its start
    let norms: Vec<f64> = (0..free.len()).map(|j| first.jacobian.column(j).norm()).collect();
    let largest = norms.iter().fold(0.0_f64, |a, &b| a.max(b));
    let unexcited: Vec<usize> = (0..free.len()).filter(|&j| norms[j] <= NOT_EXCITED * largest).collect();
    if !unexcited.is_empty() && unexcited.len() < free.len() {
        let held = Held { inner: residuals, positions: unexcited.clone(), values: unexcited.iter().map(|&j| theta0[j]).collect() };
        let kept: Vec<usize> = (0..free.len()).filter(|j| !unexcited.contains(j)).map(|j| free[j]).collect();
        let mut result = fit(&held, keys, start, &kept, nuisance, measured, channels, weights, settings)?;
        for &j in &unexcited {
            result.uncertainty.insert(j, f64::INFINITY);
            result.unidentifiable.insert(j, Some(Unidentifiable::NotExcited));
        }
        result.free = free.to_vec();
        return Ok(result);
    }
    // a structural degeneracy (the mass scale) holds at any point: refuse it before the
    // minimiser wanders along it
    let (_, verdict) = assess(&first.jacobian, 0.0, free, start, keys);
    if let Some(Some(reason @ Unidentifiable::Combination { with })) =
        verdict.iter().find(|v| matches!(v, Some(Unidentifiable::Combination { .. })))
    {
        return Err(LinearError::Unidentifiable { parameters: with.clone(), reason: reason.to_string() });
    }
    let refused = first.residual.iter().map(|r| 1e3 * r.abs() + 1e3).collect();
    let problem =
        Problem { fitter: residuals, theta: nalgebra_lm::DVector::from_vec(theta0), current: Some(first), refused, evaluations: 1 };
    let (problem, report) =
        levenberg_marquardt::LevenbergMarquardt::new().with_patience(settings.patience).with_stepbound(10.0).minimize(problem);
    if report.termination.was_usage_issue()
        || matches!(
            report.termination,
            levenberg_marquardt::TerminationReason::User(_) | levenberg_marquardt::TerminationReason::Numerical(_)
        )
    {
        return Err(LinearError::Stopped { termination: format!("{:?}", report.termination) });
    }
    let theta: Vec<f64> = problem.theta.iter().copied().collect();
    let evaluation = residuals.evaluate(&theta)?;
    let mut values = start.to_vec();
    for (i, &j) in free.iter().enumerate() {
        values[j] = theta[i].exp();
    }
    let rows = evaluation.residual.len();
    let weight = |i: usize| weights.get(i).copied().unwrap_or(1.0);
    // the weighted residual is what the fit minimised; the per-channel RMS is in m/s^2
    let rss: f64 = evaluation.residual.iter().map(|r| r * r).sum();
    let channel_rms_mps2 = (0..l)
        .map(|i| (evaluation.residual.iter().skip(i).step_by(l).map(|r| (r / weight(i)).powi(2)).sum::<f64>() / (rows / l) as f64).sqrt())
        .collect();
    let mut total = 0.0;
    for i in 0..l {
        let column: Vec<f64> = measured.iter().skip(i).step_by(l).copied().collect();
        let mean = column.iter().sum::<f64>() / column.len() as f64;
        total += weight(i).powi(2) * column.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    }
    let explained_variance = if total > 0.0 { 1.0 - rss / total } else { 0.0 };
    if explained_variance < MIN_EXPLAINED_VARIANCE {
        return Err(LinearError::Unidentifiable {
            parameters: free.iter().map(|&j| keys[j].clone()).collect(),
            reason: format!(
                "the fitted model explains {:.1} % of the recorded accelerations' variance (at least {:.0} % needed): check that the road is the one driven and aligned with the recording (speed, start), that the sensor columns are in m/s^2, and that noise does not swamp the motion",
                100.0 * explained_variance,
                100.0 * MIN_EXPLAINED_VARIANCE
            ),
        });
    }
    let (uncertainty, unidentifiable) = assess(&evaluation.jacobian, rss / (rows - unknowns) as f64, free, &values, keys);
    if unidentifiable.iter().all(Option::is_some) {
        let reason = unidentifiable.iter().flatten().next().map(|r| r.to_string()).unwrap_or_default();
        return Err(LinearError::Unidentifiable { parameters: free.iter().map(|&j| keys[j].clone()).collect(), reason });
    }
    let p = free.len();
    let bias_mps2 = if settings.bias { theta[p + nuisance - l..].to_vec() } else { vec![0.0; l] };
    Ok(Identification {
        values,
        free: free.to_vec(),
        uncertainty,
        unidentifiable,
        fit_rms_mps2: (evaluation.fitted.iter().zip(measured).map(|(f, m)| (f - m).powi(2)).sum::<f64>() / rows as f64).sqrt(),
        explained_variance,
        channel_rms_mps2,
        bias_mps2,
        fitted: evaluation.fitted,
        evaluations: problem.evaluations,
        termination: format!("{:?}", report.termination),
    })
}

/// A problem with some of its unknowns held at given values: `theta` without them in, their
/// Jacobian columns out.
struct Held<'a> {
    inner: &'a dyn Residuals,
    /// Positions in the full `theta`, ascending, and the values held there.
    positions: Vec<usize>,
    values: Vec<f64>,
}

impl Residuals for Held<'_> {
    fn evaluate(&self, theta: &[f64]) -> Result<Evaluation, LinearError> {
        let mut full = theta.to_vec();
        for (&k, &v) in self.positions.iter().zip(&self.values) {
            full.insert(k, v);
        }
        let mut evaluation = self.inner.evaluate(&full)?;
        evaluation.jacobian = evaluation.jacobian.remove_columns_at(&self.positions);
        Ok(evaluation)
    }
}

/// Uncertainties of the free parameters and why any is not identified (see the module
/// documentation).
fn assess(
    jacobian: &DMatrix<f64>,
    variance: f64,
    free: &[usize],
    values: &[f64],
    keys: &[String],
) -> (Vec<f64>, Vec<Option<Unidentifiable>>) {
    let p = free.len();
    let norms: Vec<f64> = jacobian.column_iter().map(|c| c.norm()).collect();
    let scaled =
        DMatrix::from_fn(jacobian.nrows(), jacobian.ncols(), |i, j| if norms[j] > 0.0 { jacobian[(i, j)] / norms[j] } else { 0.0 });
    let Some((svd, v_t)) = scaled
        .try_svd_unordered(false, true, f64::EPSILON, crate::modal::MAX_ITERATIONS)
        .and_then(|svd| svd.v_t.clone().map(|v_t| (svd, v_t)))
    else {
        // a Jacobian whose SVD does not converge (non-finite entries): nothing is identified
        return (vec![f64::INFINITY; p], (0..p).map(|_| Some(Unidentifiable::Uncertain { relative: f64::INFINITY })).collect());
    };
    let largest = svd.singular_values.max();
    let mut covariance = DMatrix::<f64>::zeros(jacobian.ncols(), jacobian.ncols());
    let mut null: Vec<Vec<usize>> = Vec::new();
    for (i, &sigma) in svd.singular_values.iter().enumerate() {
        let row = v_t.row(i);
        if sigma > RANK_TOLERANCE * largest {
            covariance += row.transpose() * row / (sigma * sigma);
        } else {
            // the direction in the unscaled log-parameters: relative changes that leave the
            // fit unchanged (all ones for the mass scale)
            let relative: Vec<f64> = (0..p).map(|j| if norms[j] > 0.0 { row[j] / norms[j] } else { 0.0 }).collect();
            let largest_change = relative.iter().fold(0.0, |a: f64, v| a.max(v.abs()));
            let members: Vec<usize> =
                (0..p).filter(|&j| norms[j] > 0.0 && largest_change > 0.0 && relative[j].abs() > 0.1 * largest_change).collect();
            if !members.is_empty() {
                null.push(members);
            }
        }
    }
    let mut uncertainty = Vec::with_capacity(p);
    let mut verdict = Vec::with_capacity(p);
    for j in 0..p {
        // the column was scaled by its norm: var(theta_j) = s^2 cov_jj / norm_j^2, and
        // theta = ln p, so sigma_p = p sigma_theta
        let relative = if norms[j] > 0.0 { (variance * covariance[(j, j)]).sqrt() / norms[j] } else { f64::INFINITY };
        uncertainty.push(values[free[j]] * relative);
        verdict.push(if norms[j] == 0.0 {
            Some(Unidentifiable::NotExcited)
        } else if let Some(members) = null.iter().find(|m| m.contains(&j)) {
            Some(Unidentifiable::Combination { with: members.iter().map(|&i| keys[free[i]].clone()).collect() })
        } else if relative > MAX_RELATIVE_UNCERTAINTY {
            Some(Unidentifiable::Uncertain { relative })
        } else {
            None
        });
    }
    (uncertainty, verdict)
}

#[cfg(test)]
mod tests;
