//! Fitting damped modes to a free response: the matrix pencil method (Hua & Sarkar 1990).
//!
//! A sampled sum of damped exponentials `y_k = sum_i c_i z_i^k` (`z_i = e^{s_i dt}`) gives a
//! Hankel matrix of rank equal to the number of exponentials. With `Y1`, `Y2` the Hankel matrix
//! without its last and first columns, the eigenvalues of `pinv(Y1) Y2`, restricted to the
//! leading singular subspace of rank `r`, are the `z_i`. A real damped mode contributes a
//! conjugate pair; a constant offset contributes `z = 1`.

use nalgebra::{Complex, DMatrix};

/// Fitted continuous poles `s_i = ln(z_i) / dt` (rad/s) of `signal`, model order `rank`.
///
/// Returns an empty list for signals shorter than `3 rank` samples.
pub fn fit_poles(signal: &[f64], dt: f64, rank: usize) -> Vec<Complex<f64>> {
    let n = signal.len();
    if rank == 0 || n < 3 * rank + 3 {
        return Vec::new();
    }
    let pencil = n / 3;
    let rows = n - pencil;
    let mut hankel = DMatrix::zeros(rows, pencil + 1);
    for i in 0..rows {
        for j in 0..=pencil {
            hankel[(i, j)] = signal[i + j];
        }
    }
    let Some(svd) = hankel.try_svd_unordered(false, true, f64::EPSILON, roadrec_linear::modal::MAX_ITERATIONS) else { return Vec::new() };
    let Some(v_t) = svd.v_t else { return Vec::new() };
    // leading right singular vectors, sorted here (nalgebra's own sorting panics on a NaN value)
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let r = rank.min(order.len());
    let mut v = DMatrix::zeros(pencil + 1, r);
    for (c, &i) in order.iter().take(r).enumerate() {
        v.set_column(c, &v_t.row(i).transpose());
    }
    let v1 = v.rows(0, pencil).into_owned();
    let v2 = v.rows(1, pencil).into_owned();
    let Some(v1_pinv) = v1.pseudo_inverse(1e-14).ok() else { return Vec::new() };
    let a = v1_pinv * v2;
    let Some(schur) = nalgebra::linalg::Schur::try_new(a, f64::EPSILON, 10_000) else { return Vec::new() };
    schur.complex_eigenvalues().iter().map(|z| Complex::new(z.norm().ln(), z.im.atan2(z.re)) / dt).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two damped modes and an offset, noise-free: poles come back to 1e-8 relative.
    #[test]
    fn recovers_two_damped_modes() {
        let dt = 1.0 / 512.0;
        let s1 = Complex::new(-0.8, 2.0 * std::f64::consts::PI * 0.85);
        let s2 = Complex::new(-8.0, 2.0 * std::f64::consts::PI * 8.5);
        let y: Vec<f64> = (0..1500)
            .map(|k| {
                let t = k as f64 * dt;
                0.3 + 0.01 * (s1 * t).exp().re + 0.002 * ((s2 * t).exp() * Complex::new(0.3, 0.8)).re
            })
            .collect();
        let poles = fit_poles(&y, dt, 5);
        for want in [s1, s2] {
            let best = poles.iter().map(|p| (p - want).norm() / want.norm()).fold(f64::INFINITY, f64::min);
            assert!(best < 1e-8, "{want}: {poles:?}");
        }
    }
}
