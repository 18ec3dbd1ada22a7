//! Equivalent quarter-car parameters from natural frequencies (thesis eqs. 5.2-5.4) and the
//! eigenvalue fit of Appendix A.
//!
//! Eqs. 5.2-5.4 treat the body and wheel modes as decoupled:
//! `f_body = sqrt(ks kt / ((ks + kt) ms)) / 2 pi`, `f_wheel = sqrt((ks + kt) / mu) / 2 pi`,
//! `cs = 2 zeta sqrt(ks kt / (ks + kt) ms)`. Given the tire stiffness and the sprung mass they
//! invert in closed form: `keq = ms (2 pi f_body)^2`, `ks = keq kt / (kt - keq)`,
//! `mu = (ks + kt) / (2 pi f_wheel)^2`, `cs = 2 zeta sqrt(keq ms)`.
//!
//! Appendix A instead fits `(ks, mu, cs, ms)` so that the exact quarter-car eigenvalues (in
//! Hz, `lambda / 2 pi`) match two given ones, by Nelder-Mead. Four real unknowns, four real
//! equations (two complex eigenvalues): the fixed tire stiffness is what makes the answer
//! unique, because scaling every mass, stiffness and damping by one factor leaves all
//! eigenvalues unchanged.

use crate::models::QuarterCarParams;
use crate::{Complex, LinearError, check_positive};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use serde::Serialize;
use std::f64::consts::PI;

/// Body and wheel frequencies of eqs. 5.2-5.3 and the body damping ratio of eq. 5.4.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Frequencies {
    /// Body natural frequency, Hz (eq. 5.2).
    pub body_frequency_hz: f64,
    /// Wheel natural frequency, Hz (eq. 5.3).
    pub wheel_frequency_hz: f64,
    /// Body damping ratio (eq. 5.4 solved for zeta).
    pub body_damping_ratio: f64,
}

/// Eqs. 5.2-5.4 forwards.
pub fn frequencies(p: &QuarterCarParams) -> Frequencies {
    let keq = p.spring_stiffness_n_per_m * p.tire_stiffness_n_per_m / (p.spring_stiffness_n_per_m + p.tire_stiffness_n_per_m);
    Frequencies {
        body_frequency_hz: (keq / p.sprung_mass_kg).sqrt() / (2.0 * PI),
        wheel_frequency_hz: ((p.spring_stiffness_n_per_m + p.tire_stiffness_n_per_m) / p.unsprung_mass_kg).sqrt() / (2.0 * PI),
        body_damping_ratio: p.damping_ns_per_m / (2.0 * (keq * p.sprung_mass_kg).sqrt()),
    }
}

/// Eqs. 5.2-5.4 inverted for `ks`, `mu`, `cs` with `ms` and `kt` given.
///
/// # Errors
/// Non-positive inputs; a body frequency so high that `keq >= kt` (no positive `ks`).
pub fn from_frequencies(f: &Frequencies, sprung_mass_kg: f64, tire_stiffness_n_per_m: f64) -> Result<QuarterCarParams, LinearError> {
    check_positive("body_frequency_hz", f.body_frequency_hz)?;
    check_positive("wheel_frequency_hz", f.wheel_frequency_hz)?;
    crate::check_non_negative("body_damping_ratio", f.body_damping_ratio)?;
    check_positive("sprung_mass_kg", sprung_mass_kg)?;
    check_positive("tire_stiffness_n_per_m", tire_stiffness_n_per_m)?;
    let keq = sprung_mass_kg * (2.0 * PI * f.body_frequency_hz).powi(2);
    if keq >= tire_stiffness_n_per_m {
        return Err(LinearError::InvalidParameter {
            name: "body_frequency_hz".into(),
            value: f.body_frequency_hz,
            expected: "low enough that ms (2 pi f)^2 stays below the tire stiffness",
        });
    }
    let ks = keq * tire_stiffness_n_per_m / (tire_stiffness_n_per_m - keq);
    let mu = (ks + tire_stiffness_n_per_m) / (2.0 * PI * f.wheel_frequency_hz).powi(2);
    Ok(QuarterCarParams {
        sprung_mass_kg,
        unsprung_mass_kg: mu,
        spring_stiffness_n_per_m: ks,
        damping_ns_per_m: 2.0 * f.body_damping_ratio * (keq * sprung_mass_kg).sqrt(),
        tire_stiffness_n_per_m,
    })
}

/// The quarter car's body and wheel eigenvalues in Hz (`lambda / 2 pi`, upper half plane),
/// ordered body then wheel; `None` if either mode is overdamped.
pub fn body_and_wheel_eigenvalues_hz(p: &QuarterCarParams) -> Option<(Complex<f64>, Complex<f64>)> {
    let ss = p.model().ok()?.state_space();
    let values = crate::modal::eigenvalues(&ss.a).ok()?;
    let mut upper: Vec<Complex<f64>> = values.into_iter().filter(|v| v.im > 0.0).map(|v| v / (2.0 * PI)).collect();
    upper.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    (upper.len() == 2).then(|| (upper[0], upper[1]))
}

/// Result of the Appendix A fit.
#[derive(Debug, Clone, Serialize)]
pub struct EigenFit {
    /// Fitted parameters (the tire stiffness as given).
    pub params: QuarterCarParams,
    /// Final penalty `|e1 - l1|^2 + |e2 - l2|^2`, Hz^2.
    pub penalty: f64,
    /// Nelder-Mead iterations.
    pub iterations: u64,
}

#[derive(Clone)]
struct EigenProblem {
    body_hz: Complex<f64>,
    wheel_hz: Complex<f64>,
    tire_stiffness_n_per_m: f64,
    start: [f64; 4],
}

impl EigenProblem {
    fn params(&self, y: &[f64]) -> QuarterCarParams {
        // log parametrisation keeps every parameter positive
        QuarterCarParams {
            spring_stiffness_n_per_m: self.start[0] * y[0].exp(),
            unsprung_mass_kg: self.start[1] * y[1].exp(),
            damping_ns_per_m: self.start[2] * y[2].exp(),
            sprung_mass_kg: self.start[3] * y[3].exp(),
            tire_stiffness_n_per_m: self.tire_stiffness_n_per_m,
        }
    }
}

/// Penalty for a parameter set whose modes are not both oscillatory, Hz^2.
const OVERDAMPED_PENALTY: f64 = 1e6;

impl CostFunction for EigenProblem {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, y: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(match body_and_wheel_eigenvalues_hz(&self.params(y)) {
            Some((b, w)) => (self.body_hz - b).norm_sqr() + (self.wheel_hz - w).norm_sqr(),
            None => OVERDAMPED_PENALTY,
        })
    }
}

/// The Appendix A fit: `(ks, mu, cs, ms)` from two eigenvalues in Hz with `kt` fixed, started
/// at `start = [ks, mu, cs, ms]` (the thesis starts at `[15000, 50, 1000, 500]`).
///
/// # Errors
/// Non-positive start values or tire stiffness; an optimiser failure.
pub fn fit_eigenvalues(
    body_hz: Complex<f64>,
    wheel_hz: Complex<f64>,
    tire_stiffness_n_per_m: f64,
    start: [f64; 4],
) -> Result<EigenFit, LinearError> {
    check_positive("tire_stiffness_n_per_m", tire_stiffness_n_per_m)?;
    for (name, v) in ["spring_stiffness_n_per_m", "unsprung_mass_kg", "damping_ns_per_m", "sprung_mass_kg"].iter().zip(start) {
        check_positive(name, v)?;
    }
    if !(body_hz.re.is_finite() && body_hz.im.is_finite() && wheel_hz.re.is_finite() && wheel_hz.im.is_finite()) {
        return Err(LinearError::InvalidParameter {
            name: "eigenvalue".into(),
            value: f64::NAN,
            expected: "finite real and imaginary parts",
        });
    }
    let problem = EigenProblem { body_hz, wheel_hz, tire_stiffness_n_per_m, start };
    // initial simplex: the start and a 10 % step in each log-parameter
    let mut simplex = vec![vec![0.0; 4]];
    for i in 0..4 {
        let mut v = vec![0.0; 4];
        v[i] = 0.1;
        simplex.push(v);
    }
    let optimise = |simplex: Vec<Vec<f64>>| -> Result<(Vec<f64>, f64, u64), LinearError> {
        let solver = NelderMead::new(simplex)
            .with_sd_tolerance(1e-16)
            .map_err(|e| LinearError::Optimiser { what: "equivalent parameters", message: e.to_string() })?;
        let result = Executor::new(problem.clone(), solver)
            .configure(|s| s.max_iters(4000))
            .run()
            .map_err(|e| LinearError::Optimiser { what: "equivalent parameters", message: e.to_string() })?;
        let state = result.state();
        let best = state.best_param.clone().ok_or(LinearError::NoOptimum { what: "equivalent parameters" })?;
        Ok((best, state.best_cost, state.iter))
    };
    // Nelder-Mead stalls on narrow valleys: restart from the best point twice (a standard remedy).
    let (mut best, mut cost, mut iterations) = optimise(simplex)?;
    for _ in 0..2 {
        let mut restart = vec![best.clone()];
        for i in 0..4 {
            let mut v = best.clone();
            v[i] += 0.02;
            restart.push(v);
        }
        let (b, c, it) = optimise(restart)?;
        iterations += it;
        if c <= cost {
            best = b;
            cost = c;
        }
    }
    Ok(EigenFit { params: problem.params(&best), penalty: cost, iterations })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eqs. 5.2-5.4 forwards then backwards is the identity (up to rounding).
    #[test]
    fn closed_form_round_trip() {
        let p = QuarterCarParams::default();
        let back = from_frequencies(&frequencies(&p), p.sprung_mass_kg, p.tire_stiffness_n_per_m).unwrap();
        for (a, b) in p.values().iter().zip(back.values()) {
            assert!((a - b).abs() <= 1e-10 * a, "{a} vs {b}");
        }
    }

    /// Thesis Table 6.1: from 0.853 Hz and 8.209 Hz with ms = 450 kg and kt = 150000 N/m the
    /// printed ks = 14130 N/m and mu = 61.8 kg follow to the table's rounding (the frequencies
    /// are printed to 3-4 digits, so 0.2 % for ks and mu).
    #[test]
    fn reproduces_table_6_1_stiffness_and_mass() {
        let f = Frequencies { body_frequency_hz: 0.853, wheel_frequency_hz: 8.209, body_damping_ratio: 0.185 };
        let p = from_frequencies(&f, 450.0, 150000.0).unwrap();
        assert!((p.spring_stiffness_n_per_m / 14130.0 - 1.0).abs() < 2e-3, "{p:?}");
        assert!((p.unsprung_mass_kg / 61.8 - 1.0).abs() < 2e-3, "{p:?}");
    }

    /// The fit recovers a known quarter car from its own eigenvalues (kt fixed): the
    /// reference is the parameter set itself, tolerance 1e-5 relative (the penalty is
    /// quadratic, so a cost of 1e-20 Hz^2 leaves parameters good to ~1e-8; Nelder-Mead's
    /// simplex tolerance stops earlier).
    #[test]
    fn fit_recovers_a_known_quarter_car() {
        let truth = QuarterCarParams {
            sprung_mass_kg: 420.0,
            unsprung_mass_kg: 55.0,
            spring_stiffness_n_per_m: 16000.0,
            damping_ns_per_m: 1200.0,
            tire_stiffness_n_per_m: 180000.0,
        };
        let (b, w) = body_and_wheel_eigenvalues_hz(&truth).unwrap();
        let fit = fit_eigenvalues(b, w, 180000.0, [15000.0, 50.0, 1000.0, 500.0]).unwrap();
        for (name, (a, t)) in ["ms", "mu", "ks", "cs"].iter().zip(fit.params.values().iter().zip(truth.values())) {
            assert!((a / t - 1.0).abs() < 1e-5, "{name}: fitted {a} vs {t} (penalty {})", fit.penalty);
        }
    }
}
