//! Eigenvalues and modes: natural frequency `|lambda| / 2 pi` (Hz) and damping ratio
//! `-Re(lambda) / |lambda|`.
//!
//! Eigenvalues come from nalgebra's real Schur decomposition after a diagonal similarity
//! balancing (Parlett & Reinsch 1969, powers of two, so exact): the recovery system's
//! eigenvalues span eleven decades (-3.2e9 to -1e-3 rad/s) and its matrix rows differ by as
//! much, which unbalanced QR resolves poorly for the small eigenvalues.

use crate::{Complex, LinearError};
use nalgebra::DMatrix;
use serde::Serialize;

/// One vibration mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Mode {
    /// Undamped natural frequency `|lambda| / 2 pi`, Hz.
    pub frequency_hz: f64,
    /// Damping ratio `-Re(lambda) / |lambda|` (1 for a real eigenvalue).
    pub damping_ratio: f64,
    /// The eigenvalue (upper half plane member of a pair), rad/s.
    #[serde(skip)]
    pub eigenvalue: Complex<f64>,
}

/// Balances `a` in place by diagonal similarity with powers of two; returns nothing (the
/// eigenvalues are unchanged).
fn balance(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    let radix = 2.0f64;
    let mut converged = false;
    let mut sweeps = 0;
    while !converged && sweeps < 100 {
        converged = true;
        sweeps += 1;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += a[(j, i)].abs();
                    r += a[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let total = c + r;
            let mut f = 1.0;
            let (mut cc, mut rr) = (c, r);
            while cc < rr / radix {
                cc *= radix;
                rr /= radix;
                f *= radix;
            }
            while cc >= rr * radix {
                cc /= radix;
                rr *= radix;
                f /= radix;
            }
            if (cc + rr) < 0.95 * total {
                converged = false;
                for j in 0..n {
                    a[(i, j)] /= f;
                    a[(j, i)] *= f;
                }
            }
        }
    }
}

/// Iteration cap of every Schur, SVD and symmetric eigen-decomposition in roadrec: nalgebra's
/// default (none) loops for ever on some singular or non-finite matrices, while a converged
/// decomposition of the sizes here needs well under a hundred sweeps.
pub const MAX_ITERATIONS: usize = 10_000;

/// Eigenvalues of a real square matrix, sorted by ascending magnitude, then imaginary part.
///
/// # Errors
/// A non-square or non-finite matrix, or a Schur iteration that does not converge.
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, LinearError> {
    if !a.is_square() {
        return Err(LinearError::NotSquare { rows: a.nrows(), cols: a.ncols() });
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(LinearError::InvalidParameter { name: "matrix".into(), value: f64::NAN, expected: "finite entries" });
    }
    let mut balanced = a.clone();
    balance(&mut balanced);
    let schur = nalgebra::linalg::Schur::try_new(balanced, f64::EPSILON, MAX_ITERATIONS)
        .ok_or(LinearError::Singular("the Schur iteration did not converge"))?;
    let mut values: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    values.sort_by(|x, y| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
    Ok(values)
}

/// Modes of a state matrix: one per complex pair (its upper member) and one per real
/// eigenvalue, sorted by ascending frequency.
///
/// # Errors
/// As [`eigenvalues`].
pub fn modes(a: &DMatrix<f64>) -> Result<Vec<Mode>, LinearError> {
    let values = eigenvalues(a)?;
    let scale = values.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1.0);
    let mut modes: Vec<Mode> = values
        .iter()
        .filter(|v| v.im > 1e-12 * scale || v.im.abs() <= 1e-12 * scale)
        .map(|&v| {
            let magnitude = v.norm();
            let real = v.im.abs() <= 1e-12 * scale;
            Mode {
                frequency_hz: magnitude / (2.0 * std::f64::consts::PI),
                damping_ratio: if real || magnitude == 0.0 { 1.0 } else { -v.re / magnitude },
                eigenvalue: if real { Complex::new(v.re, 0.0) } else { v },
            }
        })
        .collect();
    modes.sort_by(|x, y| x.frequency_hz.total_cmp(&y.frequency_hz));
    Ok(modes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::QuarterCarParams;

    /// The quarter car's characteristic polynomial in closed form,
    /// `ms mu s^4 + cs (ms + mu) s^3 + (ks (ms + mu) + kt ms) s^2 + cs kt s + ks kt`, evaluated at
    /// each computed eigenvalue: residual relative to the polynomial's term sizes, 1e-12.
    #[test]
    fn quarter_car_eigenvalues_solve_the_characteristic_polynomial() {
        let p = QuarterCarParams::default();
        let ss = p.model().unwrap().state_space();
        let (ms, mu, ks, cs, kt) =
            (p.sprung_mass_kg, p.unsprung_mass_kg, p.spring_stiffness_n_per_m, p.damping_ns_per_m, p.tire_stiffness_n_per_m);
        let coefficients = [ms * mu, cs * (ms + mu), ks * (ms + mu) + kt * ms, cs * kt, ks * kt];
        for s in eigenvalues(&ss.a).unwrap() {
            let mut value = Complex::new(0.0, 0.0);
            let mut size = 0.0;
            for (i, &c) in coefficients.iter().enumerate() {
                let term = Complex::new(c, 0.0) * s.powu((4 - i) as u32);
                size += term.norm();
                value += term;
            }
            assert!(value.norm() <= 1e-12 * size, "eigenvalue {s}: residual {} of {size}", value.norm());
        }
        let m = modes(&ss.a).unwrap();
        assert_eq!(m.len(), 2);
        // body mode ~ 0.9 Hz, wheel hop ~ 9 Hz for Table 4.1
        assert!((0.8..1.1).contains(&m[0].frequency_hz) && (8.0..10.0).contains(&m[1].frequency_hz), "{m:?}");
    }
}
