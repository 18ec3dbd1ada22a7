//! Exact discretisation of `x' = A x + B u` over a sample interval `dt` for a held input.
//!
//! With `Phi = e^{A dt}`, `G1 = int_0^dt e^{A s} ds B` and
//! `G2 = (1/dt) int_0^dt e^{A s} (dt - s) ds B`:
//! - zero-order hold: `x_{k+1} = Phi x_k + G1 u_k`;
//! - first-order (linear) hold: `x_{k+1} = Phi x_k + (G1 - G2) u_k + G2 u_{k+1}`.
//!
//! All three come from one matrix exponential (Van Loan 1978):
//! `exp([[A dt, B dt, 0], [0, 0, I], [0, 0, 0]]) = [[Phi, G1, G2], [0, I, I], [0, 0, I]]`.
//! The recurrence is exact for inputs that really are held that way; the tests check it against
//! closed-form solutions.
//!
//! The exponential is computed as `E = exp(X) - I` ([`expm1`]): a Taylor series of `X / 2^s`
//! (norm at most 1/2), then `s` squarings in the form `E <- 2 E + E^2`. The plain
//! scaling-and-squaring of `exp` (nalgebra's Pade, Higham 2005) squares `I + E`, which rounds
//! the small part of the slow modes away at every squaring: the recovery system of eq. 4.9 has
//! a fast pole near `-3000 h_wheel` rad/s (`||A dt||` up to 1e9, 30 squarings) beside a drift
//! pair whose step is `1e-12` of the identity, and the plain form left errors of about
//! `2^30 eps = 2e-7` in `Phi`, which swamped the drift pair and made the ODE recovery's error
//! jump by a factor of 3 between gains 5 % apart (measured on ISO D-E, 156 s: `[7.14e8,
//! 2.96e7]` 0.0132 mm RMS, `[7e8, 2.96e7]` 0.0066 mm). Squaring `E` keeps its small entries
//! to their own relative precision.

use nalgebra::DMatrix;
use roadrec_signal::Hold;

/// `x_{k+1} = phi x_k + gamma_now u_k + gamma_next u_{k+1}`.
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete {
    /// State transition `e^{A dt}`.
    pub phi: DMatrix<f64>,
    /// Input matrix applied to the sample at the start of the interval.
    pub gamma_now: DMatrix<f64>,
    /// Input matrix applied to the sample at the end of the interval (zero for a zero-order hold).
    pub gamma_next: DMatrix<f64>,
    /// Sample interval, s.
    pub dt: f64,
    /// Hold convention.
    pub hold: Hold,
}

/// Exact discretisation of `(a, b)` over `dt` with `hold`.
pub fn discretize(a: &DMatrix<f64>, b: &DMatrix<f64>, dt: f64, hold: Hold) -> Discrete {
    let (n, m) = (a.nrows(), b.ncols());
    let size = n + 2 * m;
    let mut block = DMatrix::zeros(size, size);
    block.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    block.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    block.view_mut((n, n + m), (m, m)).fill_with_identity();
    let mut e = expm1(&block);
    for i in 0..size {
        e[(i, i)] += 1.0;
    }
    let phi = e.view((0, 0), (n, n)).into_owned();
    let g1 = e.view((0, n), (n, m)).into_owned();
    let g2 = e.view((0, n + m), (n, m)).into_owned();
    match hold {
        Hold::Zero => Discrete { phi, gamma_now: g1, gamma_next: DMatrix::zeros(n, m), dt, hold },
        Hold::Linear => Discrete { phi, gamma_now: &g1 - &g2, gamma_next: g2, dt, hold },
    }
}

/// `exp(x) - I` for a square matrix, accurate in the small entries of slow modes: Taylor
/// series of `x / 2^s` with `||x / 2^s||_1 <= 1/2` to rounding, then `s` squarings
/// `E <- 2 E + E^2` (`(I + E)^2 = I + 2 E + E^2`).
pub fn expm1(x: &DMatrix<f64>) -> DMatrix<f64> {
    let norm = (0..x.ncols()).map(|j| x.column(j).iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max);
    if !norm.is_finite() {
        return DMatrix::from_element(x.nrows(), x.ncols(), f64::NAN);
    }
    let squarings = if norm > 0.5 { (norm / 0.5).log2().ceil() as i32 } else { 0 };
    let scaled = x * 0.5f64.powi(squarings);
    // Taylor: sum_{k>=1} X^k / k!; with ||X|| <= 1/2 the k-th term is below 2^-k / k!
    let mut term = scaled.clone();
    let mut e = scaled.clone();
    for k in 2..=30 {
        term = &term * &scaled / k as f64;
        e += &term;
        if 0.5f64.powi(k) / (1..=k).map(f64::from).product::<f64>() < 1e-18 {
            break;
        }
    }
    for _ in 0..squarings {
        e = &e * 2.0 + &e * &e;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scalar `x' = -a x + b u`: closed forms `Phi = e^{-a dt}`, `G1 = b (1 - Phi) / a`,
    /// `G2 = b (a dt - 1 + Phi) / (a^2 dt)`; checked from mild to extremely stiff (`a dt` up to
    /// 6e6, the recovery system's fast pole at 512 Hz). Tolerance 1e-12 relative.
    #[test]
    fn scalar_closed_form_from_mild_to_extremely_stiff() {
        let dt = 1.0 / 512.0;
        for a in [0.5, 20.0, 3.0e3, 3.2e9] {
            let b = 7.0;
            let d = discretize(&DMatrix::from_element(1, 1, -a), &DMatrix::from_element(1, 1, b), dt, Hold::Linear);
            let x = a * dt;
            let phi = (-x).exp();
            let g1 = -b * (-x).exp_m1() / a;
            // x - 1 + e^-x without cancellation: its series x^2/2 - x^3/6 + ... for small x
            let tail = if x < 0.1 {
                (2..20).map(|k| (-x).powi(k) / (1..=k).map(|i| i as f64).product::<f64>()).sum::<f64>()
            } else {
                x - 1.0 + phi
            };
            let g2 = b * tail / (a * a * dt);
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * y.abs().max(1e-300);
            assert!(close(d.phi[(0, 0)], phi) || (phi < 1e-300 && d.phi[(0, 0)].abs() < 1e-200), "a {a}: phi {} vs {phi}", d.phi[(0, 0)]);
            assert!(close(d.gamma_next[(0, 0)], g2), "a {a}: G2 {} vs {g2}", d.gamma_next[(0, 0)]);
            assert!(close(d.gamma_now[(0, 0)], g1 - g2), "a {a}: G1-G2 {} vs {}", d.gamma_now[(0, 0)], g1 - g2);
        }
    }

    /// `expm1` agrees with nalgebra's `exp` where both are accurate (a mild, non-normal matrix)
    /// and keeps a slow mode's step beside an extremely fast one when the slow mode is a
    /// coordinate (as the recovery system's road state is): the triangular `[[a, c], [0, b]]`
    /// with `a = -1e-9 dt`, `b = -3e9 dt` has `expm1` `[[e^a - 1, c (e^a - e^b) / (a - b)],
    /// [0, e^b - 1]]`; the slow entry to 1e-12 relative. (A similarity that mixes the two
    /// modes into every entry loses the slow step to the fast mode's rounding in any f64
    /// exponential.)
    #[test]
    fn expm1_matches_exp_and_keeps_slow_modes() {
        let x = DMatrix::from_row_slice(3, 3, &[-0.3, 1.2, 0.0, -0.7, -0.1, 2.0, 0.05, 0.0, -1.5]);
        let plain = x.clone().exp() - DMatrix::identity(3, 3);
        assert!((expm1(&x) - &plain).norm() < 1e-14 * plain.norm());
        let dt = 1.0 / 512.0;
        let (a, b, c) = (-1e-9 * dt, -3e9 * dt, 0.7);
        let e = expm1(&DMatrix::from_row_slice(2, 2, &[a, c, 0.0, b]));
        let slow = a.exp_m1();
        let coupling = c * (a.exp() - b.exp()) / (a - b);
        assert!((e[(0, 0)] - slow).abs() < 1e-12 * slow.abs(), "{} vs {slow}", e[(0, 0)]);
        assert!((e[(0, 1)] - coupling).abs() < 1e-12 * coupling.abs(), "{} vs {coupling}", e[(0, 1)]);
        assert!((e[(1, 1)] + 1.0).abs() < 1e-12 && e[(1, 0)] == 0.0);
        // nalgebra's exp loses the slow step: its e^a - 1 is off by far more
        let plain = DMatrix::from_row_slice(2, 2, &[a, c, 0.0, b]).exp();
        assert!((plain[(0, 0)] - 1.0 - slow).abs() > 1e-6 * slow.abs());
    }

    /// A harmonic oscillator driven by a ramp (exactly linear between samples): the discrete
    /// recurrence reproduces the closed-form solution `x = t - sin(t)` of `x'' + x = t`.
    #[test]
    fn linear_hold_is_exact_for_ramp_input() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let dt = 0.1;
        let d = discretize(&a, &b, dt, Hold::Linear);
        let mut x = nalgebra::DVector::zeros(2);
        for k in 0..200 {
            let (u0, u1) = (k as f64 * dt, (k + 1) as f64 * dt);
            x = &d.phi * &x + &d.gamma_now * u0 + &d.gamma_next * u1;
        }
        let t = 200.0 * dt;
        // 200 steps of a unit-norm map: rounding grows to ~1e-13
        assert!((x[0] - (t - t.sin())).abs() < 1e-12, "{} vs {}", x[0], t - t.sin());
        assert!((x[1] - (1.0 - t.cos())).abs() < 1e-12);
    }
}
