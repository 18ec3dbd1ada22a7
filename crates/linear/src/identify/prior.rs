//! Identification with the road unknown, through a road prior: the Whittle likelihood.
//!
//! Without the road, the output-error fit has nothing to drive the model with. What a prior on
//! the road adds is a probability for the recording. With the road ISO 8608's random process of
//! waviness 2, `G_d(n) = G_d(n0) (n / n0)^-2` (intensity unknown), driven at speed `v` its
//! one-sided PSD in time is `G(f) = G_d(n0) n0^2 v / f^2`, and the recorded accelerations are a
//! Gaussian process with the cross-spectral matrix
//! ```text
//! S(f) = G(f) h(f) h(f)^H + N I,   h(f) = C (j 2 pi f I - A)^-1 B + D,   N = 2 sigma^2 / f_s
//! ```
//! (`sigma` the sensors' white noise). Over the band where the prior holds, the measured Welch
//! matrices `P(f)` (segments of [`SEGMENT_S`], Hann, half overlapping: `K` segments) have the
//! Whittle log-likelihood `-K sum_f [ln det S + tr(S^-1 P)]` (rank one plus a diagonal:
//! `det S = N^(l-1) (N + G |h|^2)`, `S^-1 = (I - G h h^H / (N + G |h|^2)) / N`), maximised over
//! `theta = (ln p_free, ln sigma, ln G_d(n0))` by Nelder-Mead. The band is `[`[`BAND_LOW_HZ`]`,
//! 0.9 v n_max]` (below 80 % of Nyquist): a spectrum-only likelihood can leave out the
//! frequencies where no prior is true, which a state-space likelihood (the Kalman filter's) cannot;
//! with it, the generated ISO roads' cut at `n_max` = 2.83 cycles/m pulled the tire stiffness 8
//! times too high through the wheel's spectrum above 28 Hz.
//!
//! The uncertainty is the inverse of the negative log-likelihood's Hessian in `theta` (central
//! differences), with the information divided by [`HANN_BIN_CORRELATION`]: Hann's equivalent
//! noise bandwidth makes neighbouring bins share information. It is the Cramer-Rao bound for a
//! road that follows the prior's shape.
//!
//! What it identifies: the masses scale out (accelerations fix forces per unit mass), so one mass
//! must be held, as with the road known. The spring and damper set the body's response to the
//! wheel, which body and wheel sensors see without any prior; the prior adds the tire and the
//! unsprung mass, whose wheel hop shapes the wheel's spectrum against the road's assumed
//! `n^-2`. A road whose waviness is not 2 biases them: the fit reads the slope of the road's
//! spectrum as part of the vehicle's response. The speed must be constant (the road's spectrum
//! in time scales with it); a varying one is refused.

use super::{MAX_RELATIVE_UNCERTAINTY, Parametrised, Unidentifiable};
use crate::{Complex, LinearError, StateSpace, check_positive};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use nalgebra::{DMatrix, DVector};

/// Welch segment length, s: 0.25 Hz resolution, enough for the body's resonance (about 1 Hz,
/// damping 0.2-0.4) and a dozen segments in 30 s.
pub const SEGMENT_S: f64 = 4.0;
/// Lowest frequency fitted, Hz: below it a drive's speed changes and the accelerometers' drift
/// are not the prior's road.
pub const BAND_LOW_HZ: f64 = 0.5;
/// ISO 8608's upper band end, cycles/m: the prior's band ends at 0.9 of it, at the drive's speed.
pub const N_MAX_CYCLES_PER_M: f64 = 2.83;
/// ISO 8608's reference spatial frequency, cycles/m.
const N0: f64 = 0.1;
/// Hann's equivalent noise bandwidth, bins: the Whittle information is divided by it.
pub const HANN_BIN_CORRELATION: f64 = 1.5;
/// Lowest sensor noise searched, m/s^2 (the Whittle likelihood is unbounded as `N -> 0` on an
/// exact recording; the smoother's own floor, [`crate::kalman::NOISE_FLOOR_MPS2`]).
const NOISE_FLOOR_MPS2: f64 = crate::kalman::NOISE_FLOOR_MPS2;

/// The result of [`identify_with_prior`].
#[derive(Debug, Clone)]
pub struct PriorFit {
    /// Every parameter's value (identified or held), in key order.
    pub values: Vec<f64>,
    /// The free parameters' key indices.
    pub free: Vec<usize>,
    /// The free parameters' 1-sigma uncertainties, in their units (infinite where the Hessian
    /// is not positive definite).
    pub uncertainty: Vec<f64>,
    /// Per free parameter: `None` when identified, else why not.
    pub unidentifiable: Vec<Option<Unidentifiable>>,
    /// The sensor noise at the optimum, m/s^2.
    pub sensor_noise_mps2: f64,
    /// The road intensity at the optimum, `G_d(n0)`, m^3.
    pub road_gd_n0_m3: f64,
    /// The road's waviness: 2 for ISO 8608's prior, fitted with [`Waviness::Fitted`].
    pub waviness: f64,
    /// The band fitted, Hz.
    pub band_hz: [f64; 2],
    /// Welch segments averaged.
    pub segments: usize,
    /// The Whittle log-likelihood at the optimum (up to a constant).
    pub log_likelihood: f64,
    /// Likelihood evaluations.
    pub evaluations: usize,
}

/// The road prior's waviness `w` (`G_d(n) = G_d(n0) (n / n0)^-w`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Waviness {
    /// ISO 8608's `w = 2`.
    Iso,
    /// Fitted with the parameters (real roads: about 1.5 to 3.5).
    Fitted,
}

/// The negative Whittle log-likelihood over `theta = (ln p_free, ln sigma, ln G_d[, w])`.
struct Problem<'a> {
    model: &'a dyn Parametrised,
    start: &'a [f64],
    free: &'a [usize],
    outputs: &'a [usize],
    /// The fitted bins: `2 pi f`, the road's PSD per unit `G_d(n0)`, the Welch matrix.
    bins: Vec<(f64, f64, DMatrix<Complex<f64>>)>,
    /// `2 / f_s`: the one-sided PSD of unit-variance white noise.
    noise_scale: f64,
    segments: f64,
    waviness: Waviness,
    /// The drive's speed, m/s.
    speed_mps: f64,
    evaluations: std::cell::Cell<usize>,
}

/// `C (j w I - A)^-1 B + D` of a one-input system, one entry per output.
fn response(ss: &StateSpace, w: f64) -> Option<DVector<Complex<f64>>> {
    let n = ss.states();
    let mut m = DMatrix::from_fn(n, n, |i, j| Complex::new(-ss.a[(i, j)], 0.0));
    for i in 0..n {
        m[(i, i)] += Complex::new(0.0, w);
    }
    let b = DVector::from_fn(n, |i, _| Complex::new(ss.b[(i, 0)], 0.0));
    let x = m.lu().solve(&b)?;
    Some(DVector::from_fn(ss.outputs(), |i, _| (0..n).map(|k| x[k] * ss.c[(i, k)]).sum::<Complex<f64>>() + Complex::new(ss.d[(i, 0)], 0.0)))
}

impl Problem<'_> {
    fn values(&self, theta: &[f64]) -> Vec<f64> {
        let mut values = self.start.to_vec();
        for (&j, t) in self.free.iter().zip(theta) {
            values[j] = t.exp();
        }
        values
    }

    fn negative(&self, theta: &[f64]) -> f64 {
        self.evaluations.set(self.evaluations.get() + 1);
        let n = self.free.len();
        let Ok((ss, _)) = self.model.system(&self.values(&theta[..n]), &[]) else { return f64::INFINITY };
        let ss = ss.select_outputs(self.outputs);
        let noise = theta[n].exp().max(NOISE_FLOOR_MPS2);
        let big_n = noise * noise * self.noise_scale;
        let gd = theta[n + 1].exp();
        // the waviness beyond ISO's 2, bounded to the range real roads span and then some
        let extra = match self.waviness {
            Waviness::Iso => 0.0,
            Waviness::Fitted => theta[n + 2] - 2.0,
        };
        if !(-1.5..=2.5).contains(&extra) {
            return f64::INFINITY;
        }
        let l = self.outputs.len() as f64;
        let mut total = 0.0;
        for (w, road, p) in &self.bins {
            let Some(h) = response(&ss, *w) else { return f64::INFINITY };
            // (n / n0)^-(w - 2) with n = f / v
            let g = gd * road * (w / (2.0 * std::f64::consts::PI * self.speed_mps * N0)).powf(-extra);
            let h2 = h.norm_squared();
            let denominator = big_n + g * h2;
            let hph = (h.adjoint() * p * &h)[(0, 0)].re;
            let trace: f64 = (0..p.nrows()).map(|i| p[(i, i)].re).sum();
            total += (l - 1.0) * big_n.ln() + denominator.ln() + (trace - g * hph / denominator) / big_n;
        }
        let value = self.segments * total;
        if value.is_finite() { value } else { f64::INFINITY }
    }
}

impl CostFunction for &Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, theta: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.negative(theta))
    }
}

/// The free parameters of `model` (with `start` for every key) that maximise the Whittle
/// likelihood of the accelerations `measured` (row-major, one column per `outputs` entry, at
/// `rate_hz`, driven at the constant `speed_mps`) under the ISO 8608 road prior, the sensor
/// noise and road intensity estimated alongside (see the module documentation).
///
/// # Errors
/// Nothing free; a free parameter at zero or geometry; a model with other than one road; a
/// recording shorter than two segments or a band that is empty at this speed and rate; the
/// optimiser fails.
pub fn identify_with_prior(
    model: &dyn Parametrised,
    start: &[f64],
    free: &[usize],
    measured: &[f64],
    outputs: &[usize],
    rate_hz: f64,
    speed_mps: f64,
    waviness: Waviness,
) -> Result<PriorFit, LinearError> {
    let keys = model.keys();
    if free.is_empty() {
        return Err(LinearError::AllFixed);
    }
    if let Some(&j) = free.iter().find(|&&j| !model.can_free(&keys[j])) {
        return Err(LinearError::Geometry { key: keys[j].clone() });
    }
    for &j in free {
        check_positive(&keys[j], start[j])?;
    }
    check_positive("rate_hz", rate_hz)?;
    check_positive("speed_mps", speed_mps)?;
    let (ss, _) = model.system(start, &[])?;
    if ss.inputs() != 1 {
        return Err(LinearError::Count { what: "road inputs", found: ss.inputs(), expected: "one (a quarter car)".into() });
    }
    let l = outputs.len();
    let samples = measured.len() / l.max(1);
    let segment = (SEGMENT_S * rate_hz).round() as usize;
    if samples < 2 * segment {
        return Err(LinearError::Count {
            what: "samples",
            found: samples,
            expected: format!("at least {} (two {SEGMENT_S} s segments) for the road-prior fit", 2 * segment),
        });
    }
    let columns: Vec<Vec<f64>> = (0..l).map(|i| measured.iter().skip(i).step_by(l).copied().collect()).collect();
    let refs: Vec<&[f64]> = columns.iter().map(Vec::as_slice).collect();
    // the channels' lengths and the segment were checked above: what is left is a bad sample
    let spectrum = roadrec_signal::welch::cross_welch(&refs, 1.0 / rate_hz, segment)
        .map_err(|_| LinearError::NotFinite { what: "the recorded accelerations", at: "in the road-prior fit's spectrum" })?;
    let band = [BAND_LOW_HZ, (0.9 * speed_mps * N_MAX_CYCLES_PER_M).min(0.4 * rate_hz)];
    let bins: Vec<(f64, f64, DMatrix<Complex<f64>>)> = spectrum
        .frequency
        .iter()
        .zip(&spectrum.density)
        .filter(|(f, _)| **f >= band[0] && **f <= band[1])
        .map(|(f, d)| (2.0 * std::f64::consts::PI * f, N0 * N0 * speed_mps / (f * f), DMatrix::from_row_slice(l, l, d)))
        .collect();
    if bins.len() < 4 * (free.len() + 2) {
        return Err(LinearError::Count {
            what: "frequency bins in the band",
            found: bins.len(),
            expected: format!(
                "at least {} between {:.2} and {:.2} Hz: a faster drive or a higher sample rate",
                4 * (free.len() + 2),
                band[0],
                band[1]
            ),
        });
    }
    let problem = Problem {
        model,
        start,
        free,
        outputs,
        bins,
        noise_scale: 2.0 / rate_hz,
        segments: spectrum.segments as f64 / HANN_BIN_CORRELATION,
        waviness,
        speed_mps,
        evaluations: std::cell::Cell::new(0),
    };
    // the start: the noise from the band's top (where the road's share is least), the
    // intensity from a grid over decades
    let mut theta: Vec<f64> = free.iter().map(|&j| start[j].ln()).collect();
    let top = problem.bins.last().map_or(1e-4, |(_, _, p)| (0..l).map(|i| p[(i, i)].re).fold(f64::INFINITY, f64::min));
    theta.push((top / problem.noise_scale).sqrt().max(NOISE_FLOOR_MPS2).ln() - 1.0);
    let mut best = (f64::INFINITY, -4.0);
    let tail: &[f64] = if waviness == Waviness::Fitted { &[2.0] } else { &[] };
    for decade in -9..=0 {
        let mut t = theta.clone();
        t.push(10f64.powi(decade).ln());
        t.extend(tail);
        let v = problem.negative(&t);
        if v < best.0 {
            best = (v, 10f64.powi(decade).ln());
        }
    }
    theta.push(best.1);
    theta.extend(tail);
    // Nelder-Mead twice: the second restarts the simplex where the first stopped (a collapsed
    // simplex resumes the descent along a valley)
    for step in [0.3, 0.05] {
        let mut simplex = vec![theta.clone()];
        for i in 0..theta.len() {
            let mut v = theta.clone();
            v[i] += step;
            simplex.push(v);
        }
        let failed = |e: argmin::core::Error| LinearError::Optimiser { what: "road-prior identification", message: e.to_string() };
        let solver = NelderMead::new(simplex).with_sd_tolerance(1e-10).map_err(failed)?;
        let result = Executor::new(&problem, solver).configure(|s| s.max_iters(3000)).run().map_err(failed)?;
        theta = result.state.best_param.clone().unwrap_or(theta);
    }
    let best = problem.negative(&theta);
    if !best.is_finite() {
        return Err(LinearError::NotFinite { what: "the road-prior likelihood", at: "at the identified parameters" });
    }
    // the Hessian of the negative log-likelihood in theta, central differences (1e-3 in each log)
    let n = theta.len();
    let h = 1e-3;
    let at = |d: &[(usize, f64)]| {
        let mut t = theta.clone();
        for &(i, v) in d {
            t[i] += v;
        }
        problem.negative(&t)
    };
    let mut hessian = DMatrix::zeros(n, n);
    for i in 0..n {
        hessian[(i, i)] = (at(&[(i, h)]) - 2.0 * best + at(&[(i, -h)])) / (h * h);
        for j in 0..i {
            let v = (at(&[(i, h), (j, h)]) - at(&[(i, h), (j, -h)]) - at(&[(i, -h), (j, h)]) + at(&[(i, -h), (j, -h)])) / (4.0 * h * h);
            hessian[(i, j)] = v;
            hessian[(j, i)] = v;
        }
    }
    let covariance = hessian.try_inverse();
    let values = problem.values(&theta[..free.len()]);
    let mut uncertainty = Vec::with_capacity(free.len());
    let mut unidentifiable = Vec::with_capacity(free.len());
    for (slot, &j) in free.iter().enumerate() {
        let variance = covariance.as_ref().map_or(f64::INFINITY, |c| c[(slot, slot)]);
        // a sigma in ln p is a relative sigma in p
        let relative = if variance > 0.0 && variance.is_finite() { variance.sqrt() } else { f64::INFINITY };
        uncertainty.push(relative * values[j]);
        unidentifiable.push((relative > MAX_RELATIVE_UNCERTAINTY).then_some(Unidentifiable::Uncertain { relative }));
    }
    Ok(PriorFit {
        values,
        free: free.to_vec(),
        uncertainty,
        unidentifiable,
        sensor_noise_mps2: theta[free.len()].exp().max(NOISE_FLOOR_MPS2),
        road_gd_n0_m3: theta[free.len() + 1].exp(),
        waviness: if waviness == Waviness::Fitted { theta[free.len() + 2] } else { 2.0 },
        band_hz: band,
        segments: spectrum.segments,
        log_likelihood: -best,
        evaluations: problem.evaluations.get(),
    })
}
