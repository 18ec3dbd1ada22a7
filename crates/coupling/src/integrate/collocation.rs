//! Collocation on the sample grid ([`crate::integrate::Method::Radau`]): the three-stage Radau
//! IIA method (order 5, L-stable, stiffly accurate; Hairer & Wanner, *Solving ODEs II*, IV.5) at
//! `p` equal steps per sample interval, with a [`Shooting`] system's end inputs solved in the same
//! Newton iteration as the stages of all of them. By default an interval is solved again at
//! shorter steps where it needs them ([`collocate`]): around a kink of the right-hand side that
//! the system reports ([`System::kink_signature`], located by [`locate`]), and where RADAU5's
//! local error estimate exceeds the tolerances (a kink's step cut at the finest level's cell
//! that holds the kink, [`CUT_FACTOR_AGE`], or halved down to it, [`REFINEMENTS`] times at most;
//! a step that fails its estimate halved, or where the system reports no kinks split into
//! [`ESTIMATE_SPLIT`]).
//!
//! Why steps on the sample grid: a road held linearly between samples has a kink at every
//! sample, so an adaptive multistep method restarts at low order there and re-integrates the
//! interval at every shooting iteration (the MacPherson corner's sampled recovery took about 30
//! BDF steps and 2.4 integrations per sample). Within one interval the input is a straight line
//! and each interval is solved once. What fixed steps give up is a damper table's kink inside a
//! step, which no polynomial follows: it cost the MacPherson corner's sampled recovery at one
//! fixed step per sample 8.4 um of error after the 0.1 Hz high pass on 40 s of D-E recorded at
//! 1e-10 (3 fixed steps 0.94 um, BDF 0.24 um). Refining every interval whose error estimate
//! exceeded the tolerances to 4 and 16 steps gave 0.46 um, but most of those intervals held no
//! kink (the bushing modes ringing after the road's kinks), and those that did were refined
//! whole. With the kink located, the quarter of the interval that holds it was split into
//! sixteenths and the other quarters kept: 0.091 um on that road (0.030 um RMS against BDF's
//! 0.088), for 37 % fewer evaluations. Now the step that holds it is halved down to its
//! sixteenth ([`REFINEMENT`]: a half, a quarter, an eighth and two sixteenths, 5 steps instead
//! of 7), for the same accuracy in 6-21 % fewer evaluations (README); where every step is held to
//! its estimate it is cut at the sixteenth's ends instead (3 steps), for 8 % fewer evaluations
//! on `simulate`'s ISO C (README). Where the long step's Newton
//! iteration does not converge (across a kink at high gains) the interval is refined too,
//! before a fresh Jacobian.
//!
//! The equations for `M y' = f(t, y, u(t))` over a sample interval of `p` steps of length `h`
//! (`q = 0..p`), with stage increments `W^q_i = Y^q_i - y^q` from each step's start
//! `y^q = y0 + sum_{r<q} W^r_3`, the input on its line `u(s) = u0 + s (ue - u0)` at the interval
//! fraction `s^q_j = (q + c_j) / p`, and the end inputs `ue` unknown:
//! ```text
//! F^q_i = M W^q_i - h sum_j a_ij f(t^q_j, y^q + W^q_j, u(s^q_j)) = 0,   i = 1..3
//! g     = residual(y^p, ue)                                        = 0   (Shooting)
//! ```
//! Simplified Newton with `J = df/dy`, `B = df/du` (at the interval's end), `Gy = dg/dy`,
//! `Gu = dg/due` frozen (refreshed when the iteration converges slowly). With the step block
//! `K = I (x) M - h A (x) J` (factorised once per refresh), `sum_j a_ij = c_i` and
//! `sum_j a_ij c_j = c_i^2 / 2` (collocation), the corrections follow step by step:
//! ```text
//! dW^q = a^q - X^q due
//! a^q  = K^-1 (F^q + h c (x) J sum_{r<q} a^r_3)
//! X^q  = K^-1 (E^q + h c (x) J sum_{r<q} X^r_3),    E^q_i = -(h / p) (q c_i + c_i^2 / 2) B
//! (Gu - Gy sum_q X^q_3) due = g - Gy sum_q a^q_3      (the inputs' Schur complement)
//! ```
//! The steps of a located kink ([`Step`]) have different lengths: each takes its own level's
//! `h` and `K`, and `q / p` in `E^q` is where it starts in the interval.
//! Each iteration is `p` solves with `K` and one with the `m x m` Schur complement. `K` is not
//! formed: as in RADAU5 (Hairer & Wanner IV.8, (8.15)-(8.19)) `A = T L T^-1` with `L` the real
//! eigenvalue `gamma0` and the 2 x 2 block of the complex pair `alpha +- i beta`, so
//! `K = (T (x) I) (I (x) M - h L (x) J) (T^-1 (x) I)`, whose middle factor is the real
//! `M - h gamma0 J` (the error estimate's matrix too) and the complex `M - h (alpha - i beta) J`
//! ([`StageSolver`]): two `n x n` factorisations instead of one `3n x 3n`, about 5 times cheaper
//! to factorise and about half the work per solve. Each is factorised by block elimination of
//! its sparse, diagonally dominant rows where it has them (a multibody system's poses,
//! [`blocks`]), which leaves the twists' Schur complement dense.

use super::{Adapter, Failure, Grid, Reason, Recorder, System};
use crate::integrate::ShootingError;
use nalgebra::{Complex, DMatrix, DVector, Dyn, LU, Matrix3};
use std::sync::LazyLock;

const SQRT6: f64 = 2.449_489_742_783_178;
/// Radau IIA nodes.
const C: [f64; 3] = [(4.0 - SQRT6) / 10.0, (4.0 + SQRT6) / 10.0, 1.0];
/// Radau IIA coefficients.
const A: [[f64; 3]; 3] = [
    [(88.0 - 7.0 * SQRT6) / 360.0, (296.0 - 169.0 * SQRT6) / 1800.0, (-2.0 + 3.0 * SQRT6) / 225.0],
    [(296.0 + 169.0 * SQRT6) / 1800.0, (88.0 + 7.0 * SQRT6) / 360.0, (-2.0 - 3.0 * SQRT6) / 225.0],
    [(16.0 - SQRT6) / 36.0, (16.0 + SQRT6) / 36.0, 1.0 / 9.0],
];

/// Radau steps per sample interval by default ([`crate::integrate::SolverConfig::radau_steps_per_sample`])
/// where a command sets none (`simulate` and `cosim` with `--method radau`; the sampled recovery
/// takes [`crate::cosim::SAMPLED_STEPS_PER_SAMPLE`], a reduced corner
/// [`crate::reduced::REDUCED_STEPS_PER_SAMPLE`]). At fixed steps the corners' stiff bushing modes
/// (176-365 Hz, damping ratio 0.4-0.6 on the MacPherson corner) are damped rather than followed
/// and the damper tables' kinks are not located: MacPherson corner, 156 s of D-E recorded at 1e-8
/// and recovered (sampled), max road error 0.39 / 0.16 / 0.11 mm at 1 / 2 / 3 fixed steps per
/// sample (after the 0.1 Hz high pass 9.6 / 3.5 / 1.3 um).
pub const STEPS_PER_SAMPLE: usize = 3;

/// `gamma0`, the real eigenvalue of [`A`] (`1 / u1` of RADAU5): the error estimate's matrix is
/// `M - h gamma0 J`.
const GAMMA0: f64 = 0.274_888_829_595_677_3;
/// The error estimate's weights of the stage increments (RADAU5's `DD1..DD3`): with them
/// `h f(t0, y0) + sum_i d_i W_i` vanishes for solutions that are cubic over the step, so the
/// estimate is the difference from an embedded third-order solution.
const DD: [f64; 3] = [-(13.0 + 7.0 * SQRT6) / 3.0, (-13.0 + 7.0 * SQRT6) / 3.0, -1.0 / 3.0];
/// Steps per interval multiply by this at each refinement: a kink's step is halved down to the
/// finest level, so a located kink costs `1 + REFINEMENTS` steps where quartering it twice cost
/// 7, and in a system that reports its kinks a step whose error estimate fails is halved
/// ([`ESTIMATE_SPLIT`]). Measured against 4 (with two
/// refinements, the same finest step; 2026-12-23, the final binary of each):
/// - the MacPherson corner's `simulate` over 25 s of ISO C: 133,163 against 149,663
///   evaluations and 17,619 against 20,432 steps, the body / wheel accelerations 1.17e-6 /
///   2.39e-7 of their RMS off BDF at 1e-10 for both;
/// - its sampled recovery of 156 s of D-E recorded at 1e-10: 1.134M against 1.219M
///   evaluations, max raw error 0.050 against 0.048 mm, after the 0.1 Hz high pass 0.115
///   against 0.117 um (0.030 against 0.031 um RMS).
///
/// Before kinks were located and each step estimated, halving drifted (1, 2, 4, 8: 0.55 mm on
/// that recovery, a halved step passing the estimate just below it); with them it does not.
pub const REFINEMENT: usize = 2;
/// Refinements of one interval at most (at one step per sample: 1, 2, 4, 8, 16 steps); the
/// last level is accepted without an estimate. Every step starts and ends on the last level's
/// grid, whose cells [`locate`] finds the kinks in.
pub const REFINEMENTS: usize = 4;

/// Where every step is held to its error estimate (`simulate`; not the sampled recovery, whose
/// estimate is relaxed, [`SMOOTH_ESTIMATE_LIMIT`]), a step that holds a located kink is cut at
/// the ends of the kink's cell: the step up to the kink, the cell, the step after it (3 steps
/// where halving down to the cell takes 5: a half, a quarter, an eighth and two sixteenths).
/// The stretches are then of any length in cells, and each new length is factorised (both
/// stage matrices, about 56 us on the MacPherson corner by the profile's share, some 17
/// evaluations), which pays only
/// if the Jacobians it is formed from serve long enough to use it again. So a stretch is one
/// step where its length is factorised already or the Jacobians have served this many
/// intervals; otherwise the step is halved as before, and each half cut where it may be.
/// Measured (2026-12-24; MacPherson corner, 156 s of D-E and 25 s of ISO C, against halving):
///
/// | age | ISO C evaluations, factorisations | D-E evaluations, factorisations |
/// |---|---|---|
/// | halving | 133,163, 45 | 1,318,675, 4,065 |
/// | 0 | 119,707, 133 | 1,271,278, 8,839 |
/// | 128 | 121,000, 121 | 1,307,110, 5,109 |
/// | 256 | 121,936, 80 | 1,314,662, 4,344 |
/// | 512 | 122,362, 56 | 1,317,867, 4,089 |
///
/// On D-E the Jacobians are refreshed every 18 intervals (884 times), and at age 0 `simulate`
/// took 6 % longer than halving (4.86 against 4.57 s); at 256 the same time (4.72 against
/// 4.74 s), on ISO C 6 % less at either. The accelerations are as close to BDF at 1e-10 as
/// halving's (1.18e-6 / 2.40e-7 of the RMS on ISO C, 6.34e-7 / 1.89e-7 on D-E).
pub const CUT_FACTOR_AGE: usize = 256;

/// In a system that does not report its kinks ([`System::locates_kinks`]), a step whose error
/// estimate exceeds its limit is split into steps this many times shorter (two refinements),
/// and those are estimated again: the failure may be a kink, whose error falls only with the
/// square of the step, and a halved step passes the estimate just below the limit. On
/// `y' = |sin w t|` with its kinks not reported (`tests/collocation.rs`), 2.9e-6 of error at
/// halves against 3.7e-7 at quarters, with fixed steps 8.5e-6. In a system that reports its
/// kinks a failing estimate is the smooth solution's, which halving the step cuts about
/// 16-fold (the embedded solution's local error is of order four), and the step is halved:
/// the MacPherson corner's `simulate` over 25 s of ISO C took 133,163 evaluations halving
/// against 136,361 quartering, for the same accelerations (1.17e-6 / 2.39e-7 of their RMS off
/// BDF at 1e-10).
pub const ESTIMATE_SPLIT: usize = 4;

/// In a shooting system that reports its kinks ([`System::locates_kinks`]; the sampled
/// recovery, whose end inputs are solved so that each sample's residual vanishes), a step
/// that crosses none is refined only where its error estimate exceeds this many times the
/// tolerances; elsewhere the limit is 1. The estimate is of the embedded third-order solution.
/// On the MacPherson corner's sampled recovery (40 s of D-E recorded at 1e-10) it exceeded the
/// tolerances on 35 % of the intervals, less than 10 times over in every case, where the
/// bushing modes ring after the road's kinks at the samples:
/// - refining those (a limit of 1) took 43 % more evaluations for no gain (after the 0.1 Hz high
///   pass 0.106 um max and 0.037 um RMS against 0.089 and 0.030); at 128 Hz (ISO C) 34 % more
///   for 0.130 against 0.156 um max;
/// - a limit of 10 gave the high-passed error of 3 and more raw drift (156 s: 0.171 against
///   0.047 mm).
///
/// `simulate` has no residual to pin its samples, and there the same limit cost accuracy: at
/// 128 Hz and two steps per sample 1.4e-5 of the body acceleration's RMS against 2.6e-6.
pub const SMOOTH_ESTIMATE_LIMIT: f64 = 3.0;

/// Newton iterations of one interval before its Jacobian is refreshed (or, fresh, it fails).
const MAX_NEWTON_ITERATIONS: usize = 8;
/// Newton iterations with a fresh Jacobian before the interval fails.
const FRESH_NEWTON_ITERATIONS: usize = 40;
/// Convergence: the weighted RMS of the stage corrections, extrapolated by the contraction
/// rate, at most this fraction of the tolerance weights (Hairer & Wanner's `kappa`).
const NEWTON_KAPPA: f64 = 0.1;
/// A contraction rate above this refreshes the Jacobian before the next interval.
const SLOW_RATE: f64 = 0.1;

/// Counts of a collocation run.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct Counts {
    pub(crate) steps: usize,
    pub(crate) newton_iterations: usize,
    pub(crate) newton_failures: usize,
    pub(crate) factorisations: usize,
    pub(crate) jacobians: usize,
    pub(crate) evaluations: usize,
    /// Intervals solved again at more steps (their error estimate above the tolerances).
    pub(crate) rejected_intervals: usize,
}

/// Radau IIA's coefficients diagonalised: `A T = T L`, `L = [gamma0 0 0; 0 alpha beta;
/// 0 -beta alpha]`, the columns of `T` the real eigenvector and the real and imaginary parts of
/// the eigenvector of `alpha + i beta`.
struct Diagonalised {
    t: [[f64; 3]; 3],
    t_inverse: [[f64; 3]; 3],
    alpha: f64,
    beta: f64,
}

static DIAGONALISED: LazyLock<Diagonalised> = LazyLock::new(diagonalise);

/// [`Diagonalised`] from [`A`]: `alpha` and `beta` from its trace and determinant, each
/// eigenvector the cross product of two rows of `A - lambda I` (a null vector of a rank-2
/// 3 x 3 matrix; bilinear, so it holds for the complex one too).
fn diagonalise() -> Diagonalised {
    fn cross<T: Copy + std::ops::Mul<Output = T> + std::ops::Sub<Output = T>>(a: [T; 3], b: [T; 3]) -> [T; 3] {
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    }
    let a = Matrix3::from_fn(|i, j| A[i][j]);
    let alpha = (a.trace() - GAMMA0) / 2.0;
    let beta = (a.determinant() / GAMMA0 - alpha * alpha).sqrt();
    let row = |lambda: Complex<f64>, i: usize| -> [Complex<f64>; 3] {
        std::array::from_fn(|j| Complex::new(A[i][j], 0.0) - if i == j { lambda } else { Complex::new(0.0, 0.0) })
    };
    let real = cross(row(Complex::new(GAMMA0, 0.0), 0), row(Complex::new(GAMMA0, 0.0), 1));
    let pair = cross(row(Complex::new(alpha, beta), 0), row(Complex::new(alpha, beta), 1));
    let t = Matrix3::from_fn(|i, j| match j {
        0 => real[i].re,
        1 => pair[i].re,
        _ => pair[i].im,
    });
    let t_inverse = t.try_inverse().expect("Radau IIA's eigenvectors are independent");
    Diagonalised {
        t: std::array::from_fn(|i| std::array::from_fn(|j| t[(i, j)])),
        t_inverse: std::array::from_fn(|i| std::array::from_fn(|j| t_inverse[(i, j)])),
        alpha,
        beta,
    }
}

/// An LU factorisation (partial pivoting) packed for solves that vectorise: the factors in one
/// column-major array (unit lower `L` below the diagonal, `U` on and above), complex ones with
/// their real and imaginary parts apart, the diagonal inverted and the row permutation as
/// indices. nalgebra's generic triangular solves took 20 % of the MacPherson corner's sampled
/// recovery; these, with the transformation around them, 17 % (perf), and the recovery 6 % less
/// time. The factorisation is done in place on the same split layout, where its column updates
/// vectorise too: nalgebra's generic LU over `Complex<f64>`, which this replaced, took about 4
/// instructions per flop (callgrind).
struct PackedLu {
    n: usize,
    /// Row `i` of the permuted system is row `rows[i]` of the original.
    rows: Vec<usize>,
    re: Vec<f64>,
    /// Empty for a real factorisation.
    im: Vec<f64>,
    /// `1 / U_ii` (real and imaginary parts).
    diagonal_re: Vec<f64>,
    diagonal_im: Vec<f64>,
}

impl PackedLu {
    /// Factorises the `n x n` matrix whose column-major entries are `re` (and `im`, empty for a
    /// real matrix) in place, by Gaussian elimination with partial pivoting (Golub & Van Loan,
    /// Algorithm 3.4.1); `None` if a pivot vanishes or is not finite.
    fn new(n: usize, mut re: Vec<f64>, mut im: Vec<f64>) -> Option<Self> {
        let complex = !im.is_empty();
        let mut rows: Vec<usize> = (0..n).collect();
        let magnitude = |re: &[f64], im: &[f64], at: usize| re[at] * re[at] + if complex { im[at] * im[at] } else { 0.0 };
        for k in 0..n {
            let pivot = (k..n).max_by(|&a, &b| magnitude(&re, &im, k * n + a).total_cmp(&magnitude(&re, &im, k * n + b)))?;
            let size = magnitude(&re, &im, k * n + pivot);
            if !(size > 0.0 && size.is_finite()) {
                return None;
            }
            if pivot != k {
                rows.swap(k, pivot);
                for j in 0..n {
                    re.swap(j * n + k, j * n + pivot);
                    if complex {
                        im.swap(j * n + k, j * n + pivot);
                    }
                }
            }
            // the multipliers l = a_ik / a_kk below the pivot
            let (pr, pi) = (re[k * n + k] / size, if complex { -im[k * n + k] / size } else { 0.0 });
            for i in k + 1..n {
                let (ar, ai) = (re[k * n + i], if complex { im[k * n + i] } else { 0.0 });
                re[k * n + i] = ar * pr - ai * pi;
                if complex {
                    im[k * n + i] = ar * pi + ai * pr;
                }
            }
            // the trailing columns less l u_kj
            let (head, tail) = re.split_at_mut((k + 1) * n);
            let l_re = &head[k * n + k + 1..(k + 1) * n];
            if complex {
                let (head_im, tail_im) = im.split_at_mut((k + 1) * n);
                let l_im = &head_im[k * n + k + 1..(k + 1) * n];
                for (column, column_im) in tail.chunks_exact_mut(n).zip(tail_im.chunks_exact_mut(n)) {
                    let (ur, ui) = (column[k], column_im[k]);
                    if ur == 0.0 && ui == 0.0 {
                        continue;
                    }
                    for (((yr, yi), lr), li) in column[k + 1..].iter_mut().zip(column_im[k + 1..].iter_mut()).zip(l_re).zip(l_im) {
                        *yr -= lr * ur - li * ui;
                        *yi -= lr * ui + li * ur;
                    }
                }
            } else {
                for column in tail.chunks_exact_mut(n) {
                    let u = column[k];
                    if u == 0.0 {
                        continue;
                    }
                    for (y, l) in column[k + 1..].iter_mut().zip(l_re) {
                        *y -= l * u;
                    }
                }
            }
        }
        let (mut diagonal_re, mut diagonal_im) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let (r, m) = (re[i * n + i], if complex { im[i * n + i] } else { 0.0 });
            let norm = r * r + m * m;
            diagonal_re[i] = r / norm;
            diagonal_im[i] = -m / norm;
        }
        Some(PackedLu { n, rows, re, im, diagonal_re, diagonal_im })
    }

    /// `x = A^-1 b` for a real factorisation.
    fn solve(&self, b: &[f64], x: &mut [f64]) {
        let (n, a) = (self.n, &self.re);
        for (xi, &r) in x.iter_mut().zip(&self.rows) {
            *xi = b[r];
        }
        for i in 0..n {
            let c = x[i];
            if c != 0.0 {
                for (xj, l) in x[i + 1..].iter_mut().zip(&a[i * n + i + 1..(i + 1) * n]) {
                    *xj -= c * l;
                }
            }
        }
        for i in (0..n).rev() {
            let c = x[i] * self.diagonal_re[i];
            x[i] = c;
            if c != 0.0 {
                for (xj, u) in x[..i].iter_mut().zip(&a[i * n..i * n + i]) {
                    *xj -= c * u;
                }
            }
        }
    }

    /// `X = A^-1 B` in place for the `width` columns of `B`, stored row-major (row `i` of `B`
    /// at `i * width..`; `im` empty for a real factorisation and right-hand side): the
    /// substitutions of [`PackedLu::solve`] and [`PackedLu::solve_complex`] on whole rows, in
    /// the same order for each column, so each column comes out as that solve's.
    fn solve_rows(&self, width: usize, re: &mut [f64], im: &mut [f64]) {
        let (n, complex) = (self.n, !im.is_empty());
        let permuted = |x: &mut [f64]| {
            let original = x.to_vec();
            for (i, &r) in self.rows.iter().enumerate() {
                x[i * width..(i + 1) * width].copy_from_slice(&original[r * width..(r + 1) * width]);
            }
        };
        permuted(re);
        if complex {
            permuted(im);
        }
        // row `target` less (lr + i li) times row `source`
        let update = |re: &mut [f64], im: &mut [f64], target: usize, source: usize, lr: f64, li: f64| {
            let (low, high) = (target.min(source), target.max(source));
            let (head, tail) = re.split_at_mut(high * width);
            let (t, s) = if target > source {
                (&mut tail[..width], &head[low * width..(low + 1) * width])
            } else {
                (&mut head[low * width..(low + 1) * width], &tail[..width])
            };
            if complex {
                let (head_im, tail_im) = im.split_at_mut(high * width);
                let (ti, si) = if target > source {
                    (&mut tail_im[..width], &head_im[low * width..(low + 1) * width])
                } else {
                    (&mut head_im[low * width..(low + 1) * width], &tail_im[..width])
                };
                for (((yr, yi), cr), ci) in t.iter_mut().zip(ti.iter_mut()).zip(s).zip(si) {
                    *yr -= cr * lr - ci * li;
                    *yi -= cr * li + ci * lr;
                }
            } else {
                for (y, c) in t.iter_mut().zip(s) {
                    *y -= c * lr;
                }
            }
        };
        for i in 0..n {
            for j in i + 1..n {
                let (lr, li) = (self.re[i * n + j], if complex { self.im[i * n + j] } else { 0.0 });
                update(re, im, j, i, lr, li);
            }
        }
        for i in (0..n).rev() {
            let (dr, di) = (self.diagonal_re[i], self.diagonal_im[i]);
            let row = i * width..(i + 1) * width;
            if complex {
                for (xr, xi) in re[row.clone()].iter_mut().zip(im[row].iter_mut()) {
                    let (a, b) = (*xr, *xi);
                    *xr = a * dr - b * di;
                    *xi = a * di + b * dr;
                }
            } else {
                re[row].iter_mut().for_each(|x| *x *= dr);
            }
            for j in 0..i {
                let (ur, ui) = (self.re[i * n + j], if complex { self.im[i * n + j] } else { 0.0 });
                update(re, im, j, i, ur, ui);
            }
        }
    }

    /// `x = A^-1 b` for a complex factorisation, real and imaginary parts apart.
    fn solve_complex(&self, b: (&[f64], &[f64]), x: (&mut [f64], &mut [f64])) {
        let (n, ar, ai) = (self.n, &self.re, &self.im);
        let (xr, xi) = x;
        for (i, &r) in self.rows.iter().enumerate() {
            xr[i] = b.0[r];
            xi[i] = b.1[r];
        }
        for i in 0..n {
            let (cr, ci) = (xr[i], xi[i]);
            let column = i * n + i + 1..(i + 1) * n;
            for (((yr, yi), lr), li) in xr[i + 1..].iter_mut().zip(xi[i + 1..].iter_mut()).zip(&ar[column.clone()]).zip(&ai[column]) {
                *yr -= cr * lr - ci * li;
                *yi -= cr * li + ci * lr;
            }
        }
        for i in (0..n).rev() {
            let (dr, di) = (self.diagonal_re[i], self.diagonal_im[i]);
            let (cr, ci) = (xr[i] * dr - xi[i] * di, xr[i] * di + xi[i] * dr);
            xr[i] = cr;
            xi[i] = ci;
            let column = i * n..i * n + i;
            for (((yr, yi), ur), ui) in xr[..i].iter_mut().zip(xi[..i].iter_mut()).zip(&ar[column.clone()]).zip(&ai[column]) {
                *yr -= cr * ur - ci * ui;
                *yi -= cr * ui + ci * ur;
            }
        }
    }
}

mod blocks;

/// A stage matrix's factorisation: by block elimination of its sparse, diagonally dominant rows
/// where it has enough of them (a multibody system's poses, [`blocks`]), dense otherwise.
enum StageLu {
    Dense(PackedLu),
    Blocks(Box<blocks::BlockLu>),
}

impl StageLu {
    /// As [`PackedLu::new`].
    fn new(n: usize, re: Vec<f64>, im: Vec<f64>) -> Option<Self> {
        if let Some(lu) = blocks::BlockLu::new(n, &re, &im) {
            return Some(StageLu::Blocks(Box::new(lu)));
        }
        PackedLu::new(n, re, im).map(StageLu::Dense)
    }

    fn solve(&self, b: &[f64], x: &mut [f64]) {
        match self {
            StageLu::Dense(lu) => lu.solve(b, x),
            StageLu::Blocks(lu) => lu.solve(b, x),
        }
    }

    fn solve_complex(&self, b: (&[f64], &[f64]), x: (&mut [f64], &mut [f64])) {
        match self {
            StageLu::Dense(lu) => lu.solve_complex(b, x),
            StageLu::Blocks(lu) => lu.solve_complex(b, x),
        }
    }
}

/// `K^-1` through the factorisations of `M - h gamma0 J` and `M - h (alpha - i beta) J`
/// (the module documentation).
struct StageSolver {
    real: StageLu,
    complex: StageLu,
}

/// The transformed right-hand sides and solutions of a [`StageSolver`] (allocated once).
struct StageScratch {
    real: Vec<f64>,
    real_x: Vec<f64>,
    pair: [Vec<f64>; 2],
    pair_x: [Vec<f64>; 2],
}

impl StageScratch {
    fn new(n: usize) -> Self {
        StageScratch { real: vec![0.0; n], real_x: vec![0.0; n], pair: [vec![0.0; n], vec![0.0; n]], pair_x: [vec![0.0; n], vec![0.0; n]] }
    }
}

impl StageSolver {
    /// Factorises the two matrices for `h J` and the mass diagonal; `None` if one is singular.
    fn new(hj: &DMatrix<f64>, mass: &[f64]) -> Option<Self> {
        let Diagonalised { alpha, beta, .. } = *DIAGONALISED;
        let n = mass.len();
        // column-major, as `hj`'s own storage
        let hj = hj.as_slice();
        let scaled = |weight: f64, diagonal: bool| -> Vec<f64> {
            let mut a: Vec<f64> = hj.iter().map(|x| weight * x).collect();
            if diagonal {
                for (i, m) in mass.iter().enumerate() {
                    a[i * n + i] += m;
                }
            }
            a
        };
        let real = StageLu::new(n, scaled(-GAMMA0, true), Vec::new())?;
        let complex = StageLu::new(n, scaled(-alpha, true), scaled(beta, false))?;
        Some(StageSolver { real, complex })
    }

    /// `r <- (M - h gamma0 J)^-1 r` (the error estimate's solve).
    fn solve_real(&self, r: &mut [f64], s: &mut StageScratch) {
        s.real.copy_from_slice(r);
        self.real.solve(&s.real, r);
    }

    /// `r <- K^-1 r` for the three stacked stage blocks `r` (3 n).
    fn apply(&self, r: &mut [f64], s: &mut StageScratch) {
        let Diagonalised { t, t_inverse: ti, .. } = &*DIAGONALISED;
        let n = r.len() / 3;
        let [pr, pi] = &mut s.pair;
        for j in 0..n {
            let (r0, r1, r2) = (r[j], r[n + j], r[2 * n + j]);
            s.real[j] = ti[0][0] * r0 + ti[0][1] * r1 + ti[0][2] * r2;
            pr[j] = ti[1][0] * r0 + ti[1][1] * r1 + ti[1][2] * r2;
            pi[j] = ti[2][0] * r0 + ti[2][1] * r1 + ti[2][2] * r2;
        }
        self.real.solve(&s.real, &mut s.real_x);
        let [xr, xi] = &mut s.pair_x;
        self.complex.solve_complex((pr, pi), (xr, xi));
        for j in 0..n {
            let (x0, x1, x2) = (s.real_x[j], xr[j], xi[j]);
            for (i, ti) in t.iter().enumerate() {
                r[i * n + j] = ti[0] * x0 + ti[1] * x1 + ti[2] * x2;
            }
        }
    }
}

/// A step length's frozen linearisation: `K^-1` at that length and `h J`.
struct Factors {
    /// `K^-1` (its real factor is the error estimate's `M - h gamma0 J`, [`error_estimates`]).
    stages: StageSolver,
    /// `h J`.
    hj: DMatrix<f64>,
}

/// How a plan's end inputs act on its stages.
struct Sensitivities {
    /// `X^q` stacked (3 n steps x m).
    x: DMatrix<f64>,
    /// `Gy` (m x n).
    gy: DMatrix<f64>,
    /// The Schur complement's factorisation (m x m); `None` without inputs.
    s: Option<LU<f64, Dyn, Dyn>>,
}

/// An interval's finest grid, on which every step starts and ends: the states, the cells per
/// interval (the finest level's steps), a cell's length (s) and the mass diagonal.
struct Shape<'a> {
    n: usize,
    cells: usize,
    h: f64,
    mass: &'a [f64],
}

/// One step of an interval: its first cell and its length, in cells of the finest grid.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Step {
    start: usize,
    cells: usize,
}

impl Step {
    /// Where the step starts and how long it is, as fractions of the interval.
    fn span(self, shape: &Shape) -> (f64, f64) {
        let cells = shape.cells as f64;
        (self.start as f64 / cells, self.cells as f64 / cells)
    }

    /// The step's length, s.
    fn h(self, shape: &Shape) -> f64 {
        self.cells as f64 * shape.h
    }

    /// The time from the interval's start to the step's, s.
    fn begins(self, shape: &Shape) -> f64 {
        self.start as f64 * shape.h
    }

    /// Whether the step is one cell long: a step of the finest level, accepted without checks.
    fn finest(self) -> bool {
        self.cells == 1
    }
}

/// The buffers of the Newton iteration (allocated once).
struct Buffers {
    f: [Vec<f64>; 3],
    stage_y: Vec<f64>,
    /// The current step's start; the interval's end after [`residuals`].
    base: Vec<f64>,
    /// `sum_{r<q} a^r_3`, `h J` of it.
    sum_a: DVector<f64>,
    j_sum: DVector<f64>,
    scratch: StageScratch,
    /// `f` at each step's last stage (its end) in the last [`residuals`], n per step.
    step_end_f: Vec<f64>,
    /// The error estimate of a step.
    estimate: DVector<f64>,
}

/// `F` of every step (into `out`) and the shooting residual `g` at the iterate `w`, `end`.
#[allow(clippy::too_many_arguments)]
fn residuals<S: System + ?Sized>(
    system: &mut S,
    shape: &Shape,
    steps: &[Step],
    b: &mut Buffers,
    k: usize,
    t0: f64,
    y0: &[f64],
    start: &[f64],
    end: &[f64],
    w: &DVector<f64>,
    out: &mut DVector<f64>,
    g: &mut [f64],
    counts: &mut Counts,
) {
    let (n, mass) = (shape.n, shape.mass);
    set_ramp(system, k, start, end);
    b.base.copy_from_slice(y0);
    for (q, step) in steps.iter().enumerate() {
        let (h, begins) = (step.h(shape), t0 + step.begins(shape));
        let at = 3 * n * q;
        for (i, fi) in b.f.iter_mut().enumerate() {
            for j in 0..n {
                b.stage_y[j] = b.base[j] + w[at + i * n + j];
            }
            system.rhs(begins + C[i] * h, &b.stage_y, fi);
        }
        counts.evaluations += 3;
        b.step_end_f[q * n..(q + 1) * n].copy_from_slice(&b.f[2]);
        for i in 0..3 {
            for j in 0..n {
                let sum = A[i][0] * b.f[0][j] + A[i][1] * b.f[1][j] + A[i][2] * b.f[2][j];
                out[at + i * n + j] = mass[j] * w[at + i * n + j] - h * sum;
            }
        }
        for j in 0..n {
            b.base[j] += w[at + 2 * n + j];
        }
    }
    // the last stage (`c_3 = 1`) was evaluated at the interval's end, `b.base`, on the end
    // inputs: its outputs are the residual's (a quarter of the evaluations at one step)
    residual_after_rhs(system, k, &b.base, end, g, counts);
}

/// A shooting system's residual at sample `k` (into `out`) just after an [`System::rhs`] at the
/// interval's end, state `y`, on the end inputs `end`: from that evaluation's outputs where the
/// system keeps them ([`crate::integrate::Shooting::residual_after_rhs`]), else evaluated.
/// Nothing for other systems.
fn residual_after_rhs<S: System + ?Sized>(system: &mut S, k: usize, y: &[f64], end: &[f64], out: &mut [f64], counts: &mut Counts) {
    if let Some(s) = system.shooting()
        && !s.residual_after_rhs(k, end, out)
    {
        s.residual(k, y, end, out);
        counts.evaluations += 1;
    }
}

/// The factors of the steps `cells` long (factorised before they are asked for).
fn factors(lins: &[Option<Factors>], cells: usize) -> &Factors {
    match &lins[cells] {
        Some(f) => f,
        None => unreachable!("steps of {cells} cells are factorised before they are solved"),
    }
}

/// The Newton correction from the residuals in `c` (replaced by the stage corrections) and `g`
/// (the input corrections into `du`), each step by its length's factors.
#[allow(clippy::too_many_arguments)]
fn solve(
    lins: &[Option<Factors>],
    steps: &[Step],
    sensitivities: &Sensitivities,
    b: &mut Buffers,
    c: &mut DVector<f64>,
    g: &[f64],
    du: &mut DVector<f64>,
) {
    let n = b.sum_a.len();
    b.sum_a.fill(0.0);
    for (q, step) in steps.iter().enumerate() {
        let f = factors(lins, step.cells);
        let at = 3 * n * q;
        if q > 0 {
            b.j_sum.gemv(1.0, &f.hj, &b.sum_a, 0.0);
            for i in 0..3 {
                for j in 0..n {
                    c[at + i * n + j] += C[i] * b.j_sum[j];
                }
            }
        }
        let block = &mut c.as_mut_slice()[at..at + 3 * n];
        f.stages.apply(block, &mut b.scratch);
        for (sum, x) in b.sum_a.iter_mut().zip(&block[2 * n..]) {
            *sum += x;
        }
    }
    if let Some(s) = &sensitivities.s {
        du.copy_from_slice(g);
        du.gemv(-1.0, &sensitivities.gy, &b.sum_a, 1.0);
        s.solve_mut(du);
        c.gemv(-1.0, &sensitivities.x, du, 1.0);
    }
}

/// Steps `system` over the grid, `radau_steps_per_sample` Radau IIA steps per sample, solving a
/// shooting system's end inputs with the stages. With [`SolverConfig::radau_error_control`]
/// (the default) an interval is solved again at shorter steps ([`locate`]) where a step crosses
/// a kink of the right-hand side ([`System::kink_signature`]; the steps around the kink,
/// located on the finest level's grid, cut at the kink's cell ([`CUT_FACTOR_AGE`]) or split
/// into [`REFINEMENT`] steps, at most [`REFINEMENTS`] times) and where a step's error estimate
/// ([`error_estimates`]) exceeds the tolerances ([`SMOOTH_ESTIMATE_LIMIT`] times them in a
/// shooting system that reports its kinks; the step halved, or split into [`ESTIMATE_SPLIT`]
/// where the system reports no kinks), the other steps kept; the split steps are checked again
/// in turn. The finest level is accepted without checks. Where every step is held to its
/// estimate and the predictor (the last interval's polynomial continued) already crosses a
/// kink, the interval starts from the plan located on the predictor, without the attempt at
/// the first level's steps that would have found the kink (MacPherson corner, 25 s of ISO C:
/// 1,139 of 12,800 intervals; the located solution is checked as any other and located again
/// where the kink is not where the predictor had it). An attempt whose Newton iteration does
/// not converge is solved again on the next uniform level (a located plan, on the finest).
///
/// [`SolverConfig::radau_error_control`]: crate::integrate::SolverConfig::radau_error_control
pub(crate) fn collocate<S: System + ?Sized>(adapter: &Adapter<S>, rec: &mut Recorder, grid: &Grid) -> Result<Counts, Failure> {
    let mut guard = adapter.work.borrow_mut();
    let system: &mut S = &mut *guard.system;
    let Grid { samples, rate_hz, config } = *grid;
    let n = system.states();
    let mass: Vec<f64> = {
        let algebraic = system.algebraic();
        (0..n).map(|k| if algebraic.contains(&k) { 0.0 } else { 1.0 }).collect()
    };
    // the steps per interval of each refinement level
    let ladder: Vec<usize> = {
        let levels = if config.radau_error_control { 1 + REFINEMENTS } else { 1 };
        (0..levels).map(|l| config.radau_steps_per_sample * REFINEMENT.pow(l as u32)).collect()
    };
    let top = ladder.len() - 1;
    // every step starts and ends on the finest level's grid
    let shape = Shape { n, cells: ladder[top], h: 1.0 / (rate_hz * ladder[top] as f64), mass: &mass };
    let uniform: Vec<Vec<Step>> = ladder
        .iter()
        .map(|&p| {
            let cells = ladder[top] / p;
            (0..p).map(|index| Step { start: index * cells, cells }).collect()
        })
        .collect();
    let locating = top > 0;
    // the attempts' buffers: the uniform levels', then the located steps'
    let located_slot = top + 1;
    let atol = system.absolute_tolerances(config);
    let (m, mut start, tolerance) = system.shooting().map_or((0, Vec::new(), f64::INFINITY), |s| (s.unknowns(), s.start(), s.tolerance()));
    let mut counts = Counts::default();
    let mut y0 = system.initial();
    rec.state.copy_from_slice(&y0);
    rec.push_system(system, 0.0, 0)?;

    let mut previous = start.clone();
    let mut end = start.clone();
    let mut coarse_end = start.clone();
    // stage increments and corrections of each attempt (the located steps' sized per plan)
    let mut ws: Vec<DVector<f64>> = ladder.iter().map(|&p| DVector::zeros(3 * n * p)).chain([DVector::zeros(0)]).collect();
    let mut corrections: Vec<DVector<f64>> = ws.clone();
    // the located steps' buffers not in use, by plan length (each length allocated once)
    let mut spare: Vec<(DVector<f64>, DVector<f64>)> = (0..=ladder[top]).map(|_| (DVector::zeros(0), DVector::zeros(0))).collect();
    let mut located: Vec<Step> = Vec::with_capacity(ladder[top]);
    let mut located_sensitivities: Option<Sensitivities> = None;
    let mut kinked_cells = Vec::with_capacity(ladder[top]);
    // each step's error estimate, and whether it failed
    let (mut step_estimates, mut failed_steps) = (Vec::with_capacity(ladder[top]), Vec::with_capacity(ladder[top]));
    // the last accepted interval's steps and stage increments (the next interval's
    // predictor), and a converged coarser solution of this interval (a finer attempt's)
    let (mut last_steps, mut last_w) = (Vec::<Step>::with_capacity(ladder[top]), Vec::<f64>::with_capacity(3 * n * ladder[top]));
    let (mut coarse_steps, mut coarse_w) = (last_steps.clone(), last_w.clone());
    let mut g = vec![0.0; m];
    let mut du = DVector::<f64>::zeros(m);
    let p_max = ladder[top];
    let mut buffers = Buffers {
        f: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
        stage_y: vec![0.0; n],
        base: vec![0.0; n],
        sum_a: DVector::zeros(n),
        j_sum: DVector::zeros(n),
        scratch: StageScratch::new(n),
        step_end_f: vec![0.0; n * p_max],
        estimate: DVector::zeros(n),
    };
    let mut scale = vec![0.0; n];
    // the error estimate's weights: RADAU5's tolerances, `rtol' = 0.1 rtol^(2/3)` with `atol`
    // scaled alike (the estimate is of the embedded third-order solution's error, the method's
    // own of order five: Hairer & Wanner's code takes user tolerances to these)
    let estimate_rtol = 0.1 * config.rtol.powf(2.0 / 3.0);
    let mut estimate_scale = vec![0.0; n];
    // held to the tolerances, except in a shooting system that reports its kinks (the sampled
    // recovery, whose residual pins each sample: SMOOTH_ESTIMATE_LIMIT)
    let relaxed = locating && m > 0 && system.locates_kinks();
    let estimate_limit = if relaxed { SMOOTH_ESTIMATE_LIMIT } else { 1.0 };
    // intervals since the Jacobians were evaluated (CUT_FACTOR_AGE)
    let mut jacobian_age = 0;
    // a failing step halved, or where a failure may be an unreported kink, split further
    let estimate_split = if system.locates_kinks() { REFINEMENT } else { ESTIMATE_SPLIT };
    let mut work = LinearisationWork::new(n, m);
    // the frozen Jacobians, their factorisations for each step length (in cells) and the
    // sensitivities of each uniform level's steps
    let mut jacobians: Option<Jacobians> = None;
    let mut lins: Vec<Option<Factors>> = (0..=ladder[top]).map(|_| None).collect();
    let mut uniform_sensitivities: Vec<Option<Sensitivities>> = ladder.iter().map(|_| None).collect();
    // each attempt's contraction estimate (the uniform levels' and the located steps')
    // carried from interval to interval; 1 until one is measured
    let mut eta_last = vec![1.0_f64; ladder.len() + 1];
    // `f` at the interval's start (the previous interval's last stage, or evaluated at t = 0)
    let mut start_f = vec![0.0; n];
    if config.radau_error_control {
        set_ramp(system, 1, &start, &start);
        system.rhs(0.0, &y0, &mut start_f);
        counts.evaluations += 1;
    }

    let unfailed = vec![false; ladder[0]];
    for k in 1..samples {
        jacobian_age += 1;
        let t0 = (k - 1) as f64 / rate_hz;
        let t = k as f64 / rate_hz;
        for (s, (a, y)) in scale.iter_mut().zip(atol.iter().zip(&y0)) {
            *s = a + config.rtol * y.abs();
        }
        for (s, (a, y)) in estimate_scale.iter_mut().zip(atol.iter().zip(&y0)) {
            *s = estimate_rtol * (a / config.rtol + y.abs());
        }
        // the attempt: a uniform level, or `located_slot`
        let mut slot = 0;
        let mut attempts = 0;
        // whether a coarser attempt converged (its solution then predicts this one's)
        let mut coarse_converged = false;
        // where the predictor already crosses a kink, the plan around it from the predictor,
        // without the attempt at the first level's steps that would find it; `predicted`:
        // `ws[0]` holds the predictor (the first attempt then starts from it as it is)
        let mut predicted = false;
        if locating && !relaxed && !last_steps.is_empty() {
            resample(&last_w, &last_steps, 1.0, &mut ws[0], &uniform[0], &shape, n);
            predicted = true;
            if crosses_kink(system, &shape, t0, &y0, &ws[0], &uniform[0], &mut buffers.base, &mut buffers.stage_y)
                && locate(
                    system,
                    &shape,
                    t0,
                    &y0,
                    ws[0].as_slice(),
                    &uniform[0],
                    true,
                    &unfailed,
                    estimate_split,
                    // (Jacobians dropped for a refresh are as young as the next ones)
                    &|cells| lins[cells].is_some() || (jacobians.is_some() && jacobian_age >= CUT_FACTOR_AGE),
                    &mut buffers.stage_y,
                    &mut kinked_cells,
                    &mut located,
                )
            {
                coarse_steps.clear();
                coarse_steps.extend_from_slice(&uniform[0]);
                coarse_w.clear();
                coarse_w.extend_from_slice(ws[0].as_slice());
                for i in 0..m {
                    coarse_end[i] = 2.0 * start[i] - previous[i];
                }
                size_located(&mut ws[located_slot], &mut corrections[located_slot], &mut spare, n, located.len());
                located_sensitivities = None;
                slot = located_slot;
                coarse_converged = true;
            }
        }
        loop {
            attempts += 1;
            let steps: &[Step] = if slot == located_slot { &located } else { &uniform[slot] };
            if counts.steps + steps.len() > config.max_steps {
                return Err(rec.fail(t0, Reason::StepBudget { max_steps: config.max_steps }));
            }
            let mut fresh = false;
            let mut newton_failed = false;
            loop {
                // predictors: the inputs on the line through the last two samples; the stages on
                // the previous interval's last collocation polynomial, or, refining, on this
                // interval's coarser solution
                if coarse_converged {
                    end.copy_from_slice(&coarse_end);
                    resample(&coarse_w, &coarse_steps, 0.0, &mut ws[slot], steps, &shape, n);
                } else {
                    for i in 0..m {
                        end[i] = 2.0 * start[i] - previous[i];
                    }
                    if last_steps.is_empty() {
                        ws[slot].fill(0.0);
                    } else if !(predicted && slot == 0) {
                        resample(&last_w, &last_steps, 1.0, &mut ws[slot], steps, &shape, n);
                    }
                    predicted = false;
                }
                let kept = if slot == located_slot { &mut located_sensitivities } else { &mut uniform_sensitivities[slot] };
                if (kept.is_none() || steps.iter().any(|s| lins[s.cells].is_none())) && jacobians.is_none() {
                    jacobian_age = 0;
                    jacobians = Some(
                        work.jacobians(system, k, t, &y0, &ws[slot], steps.len(), &start, &end, &mut counts)
                            .map_err(|source| rec.fail(t, Reason::Unsolvable { sample: k, source }))?,
                    );
                    fresh = true;
                }
                if let Some(j) = jacobians.as_ref() {
                    factor_lengths(j, &shape, steps, &mut lins, k, &mut counts)
                        .map_err(|source| rec.fail(t, Reason::Unsolvable { sample: k, source }))?;
                    if kept.is_none() {
                        *kept = Some(
                            sensitivities(j, &shape, steps, |cells| factors(&lins, cells), k)
                                .map_err(|source| rec.fail(t, Reason::Unsolvable { sample: k, source }))?,
                        );
                    }
                }
                let Some(sens) = kept.as_ref() else { unreachable!("the attempt's sensitivities are formed above") };
                let w = &mut ws[slot];
                let correction = &mut corrections[slot];
                let mut last_norm = f64::NAN;
                let mut rate = 0.0_f64;
                let mut converged = false;
                // a fresh Jacobian may still contract slowly: across a kink of a damper table the
                // slope at the interval's end is not the step's (rate 0.44 on the double wishbone
                // at high gains); it gets more iterations while it contracts
                let limit = if fresh { FRESH_NEWTON_ITERATIONS } else { MAX_NEWTON_ITERATIONS };
                for iteration in 0..limit {
                    counts.newton_iterations += 1;
                    residuals(system, &shape, steps, &mut buffers, k, t0, &y0, &start, &end, w, correction, &mut g, &mut counts);
                    solve(&lins, steps, sens, &mut buffers, correction, &g, &mut du);
                    let norm = weighted_rms(correction, &scale, n);
                    let input_step = du.amax();
                    if !(norm.is_finite() && input_step.is_finite()) {
                        break;
                    }
                    *w -= &*correction;
                    for i in 0..m {
                        end[i] -= du[i];
                    }
                    if iteration > 0 {
                        rate = norm / last_norm;
                        if !(rate < 1.0) {
                            break;
                        }
                    }
                    last_norm = norm;
                    // the first iteration's contraction is the last interval's at this attempt's
                    // level (Hairer & Wanner's eta; it depends on the step length: a rate carried
                    // from the short steps of a refined interval accepted a long step's first
                    // iterate 9 mm off on the MacPherson pair), later ones their own; a first
                    // iterate is accepted only within the tolerances
                    let eta = if iteration == 0 { eta_last[slot].max(f64::EPSILON).powf(0.8) } else { rate / (1.0 - rate) };
                    if eta * norm <= NEWTON_KAPPA && eta * input_step <= tolerance && (iteration > 0 || norm <= 1.0) {
                        converged = true;
                        break;
                    }
                }
                if converged {
                    if rate > 0.0 {
                        eta_last[slot] = rate / (1.0 - rate);
                    }
                    if rate > SLOW_RATE {
                        // refreshed before the next interval
                        jacobians = None;
                        lins.iter_mut().for_each(|l| *l = None);
                        uniform_sensitivities.iter_mut().for_each(|s| *s = None);
                        located_sensitivities = None;
                    }
                    break;
                }
                counts.newton_failures += 1;
                if slot != top {
                    // shorter steps, which contract faster, before a fresh Jacobian (across a
                    // damper table's kink no Jacobian contracts well at the long step)
                    newton_failed = true;
                    break;
                }
                if fresh {
                    return Err(rec.fail(t, Reason::CollocationFailed { sample: k, iterations: FRESH_NEWTON_ITERATIONS }));
                }
                // a stale Jacobian: refresh it and start the interval again
                jacobians = None;
                lins.iter_mut().for_each(|l| *l = None);
                uniform_sensitivities.iter_mut().for_each(|s| *s = None);
                located_sensitivities = None;
            }
            if newton_failed {
                counts.rejected_intervals += 1;
                coarse_converged = false;
                slot = if slot == located_slot { top } else { slot + 1 };
                continue;
            }
            if slot == top {
                break;
            }
            // the solution as the coarse one of a refined attempt
            let steps: &[Step] = if slot == located_slot { &located } else { &uniform[slot] };
            coarse_steps.clear();
            coarse_steps.extend_from_slice(steps);
            coarse_w.clear();
            coarse_w.extend_from_slice(ws[slot].as_slice());
            // which of its steps above the finest cross a kink, and their error estimates; the
            // factorisations may have been dropped for a refresh, and the estimate needs them
            let kinks =
                locating && crosses_kink(system, &shape, t0, &y0, &ws[slot], &coarse_steps, &mut buffers.base, &mut buffers.stage_y);
            if coarse_steps.iter().any(|s| !s.finest() && lins[s.cells].is_none()) {
                if jacobians.is_none() {
                    jacobian_age = 0;
                    jacobians = Some(
                        work.jacobians(system, k, t, &y0, &ws[slot], coarse_steps.len(), &start, &end, &mut counts)
                            .map_err(|source| rec.fail(t, Reason::Unsolvable { sample: k, source }))?,
                    );
                }
                let Some(j) = jacobians.as_ref() else { unreachable!("evaluated above") };
                factor_lengths(j, &shape, coarse_steps.iter().filter(|s| !s.finest()), &mut lins, k, &mut counts)
                    .map_err(|source| rec.fail(t, Reason::Unsolvable { sample: k, source }))?;
                located_sensitivities = None;
            }
            error_estimates(
                system,
                &lins,
                &shape,
                &coarse_steps,
                &mut buffers,
                t0,
                &y0,
                &start_f,
                &ws[slot],
                &estimate_scale,
                &mut counts,
                &mut step_estimates,
            );
            failed_steps.clear();
            failed_steps.extend(step_estimates.iter().map(|&e| e > estimate_limit));
            if !kinks && !failed_steps.iter().any(|&f| f) {
                break;
            }
            if locating {
                // around the kinks and where the estimate failed, the next levels' steps
                if !locate(
                    system,
                    &shape,
                    t0,
                    &y0,
                    &coarse_w,
                    &coarse_steps,
                    kinks,
                    &failed_steps,
                    estimate_split,
                    &|cells| !relaxed && (lins[cells].is_some() || jacobian_age >= CUT_FACTOR_AGE),
                    &mut buffers.stage_y,
                    &mut kinked_cells,
                    &mut located,
                ) {
                    // crossed and crossed back between two points of the finest grid
                    break;
                }
                size_located(&mut ws[located_slot], &mut corrections[located_slot], &mut spare, n, located.len());
                located_sensitivities = None;
                slot = located_slot;
            } else {
                // the next level's steps throughout
                slot += 1;
            }
            counts.rejected_intervals += 1;
            coarse_end.copy_from_slice(&end);
            coarse_converged = true;
        }
        let steps: &[Step] = if slot == located_slot { &located } else { &uniform[slot] };
        let p = steps.len();
        counts.steps += p;
        let w = &ws[slot];
        for q in 0..p {
            for j in 0..n {
                y0[j] += w[3 * n * q + 2 * n + j];
            }
        }
        start_f.copy_from_slice(&buffers.step_end_f[(p - 1) * n..p * n]);
        last_steps.clear();
        last_steps.extend_from_slice(steps);
        last_w.clear();
        last_w.extend_from_slice(w.as_slice());
        set_ramp(system, k, &start, &end);
        rec.state.copy_from_slice(&y0);
        rec.interval_integrations += usize::from(m > 0) * attempts;
        rec.push_system(system, t, k)?;
        previous.copy_from_slice(&start);
        start.copy_from_slice(&end);
    }
    Ok(counts)
}

/// The located slot's buffers (`w`, `correction`) sized for a plan of `length` steps, from the
/// buffers put aside by plan length (`spare`), where the old plan's go.
fn size_located(w: &mut DVector<f64>, correction: &mut DVector<f64>, spare: &mut [(DVector<f64>, DVector<f64>)], n: usize, length: usize) {
    let was = w.len().checked_div(3 * n).unwrap_or(0);
    std::mem::swap(w, &mut spare[was].0);
    std::mem::swap(correction, &mut spare[was].1);
    std::mem::swap(w, &mut spare[length].0);
    std::mem::swap(correction, &mut spare[length].1);
    if w.len() != 3 * n * length {
        *w = DVector::zeros(3 * n * length);
        *correction = DVector::zeros(3 * n * length);
    }
}

/// The local error estimate of each step of an interval longer than a cell, as a weighted RMS
/// (at most 1 where the step meets the tolerances; 0 for the finest steps) into `out`, each
/// step by its length's factors: RADAU5's (Hairer & Wanner, *Solving
/// ODEs II*, IV.8, (8.19)-(8.20), code `ESTRAD`), the difference between the collocation
/// solution and an embedded third-order one filtered by `(M - h gamma0 J)^-1`,
/// ```text
/// err = (M - h gamma0 J)^-1 gamma0 (h f(t^q, y^q) + M sum_i d_i W^q_i)
/// ```
/// with `f` at each step's start taken from the previous step's last stage (stiffly accurate:
/// it is the step's start). Where the first estimate exceeds 1 it is taken again with `f` at
/// `y^q + err` (RADAU5's second estimate, which keeps stiff components from overestimating it).
#[allow(clippy::too_many_arguments)]
fn error_estimates<S: System + ?Sized>(
    system: &mut S,
    lins: &[Option<Factors>],
    shape: &Shape,
    steps: &[Step],
    b: &mut Buffers,
    t0: f64,
    y0: &[f64],
    start_f: &[f64],
    w: &DVector<f64>,
    scale: &[f64],
    counts: &mut Counts,
    out: &mut Vec<f64>,
) {
    let (n, mass) = (shape.n, shape.mass);
    out.clear();
    b.base.copy_from_slice(y0);
    for (q, step) in steps.iter().enumerate() {
        let at = 3 * n * q;
        if !step.finest() {
            let h = step.h(shape);
            let l = factors(lins, step.cells);
            let f0 = if q == 0 { start_f } else { &b.step_end_f[(q - 1) * n..q * n] };
            let filtered = |f0: &[f64], out: &mut DVector<f64>, scratch: &mut StageScratch| {
                for j in 0..n {
                    let embedded = DD[0] * w[at + j] + DD[1] * w[at + n + j] + DD[2] * w[at + 2 * n + j];
                    out[j] = GAMMA0 * (h * f0[j] + mass[j] * embedded);
                }
                l.stages.solve_real(out.as_mut_slice(), scratch);
            };
            filtered(f0, &mut b.estimate, &mut b.scratch);
            let mut err = weighted_rms(&b.estimate, scale, n);
            if err > 1.0 {
                for j in 0..n {
                    b.stage_y[j] = b.base[j] + b.estimate[j];
                }
                system.rhs(t0 + step.begins(shape), &b.stage_y, &mut b.f[0]);
                counts.evaluations += 1;
                let f = std::mem::take(&mut b.f[0]);
                filtered(&f, &mut b.estimate, &mut b.scratch);
                b.f[0] = f;
                err = weighted_rms(&b.estimate, scale, n);
            }
            out.push(err);
        } else {
            out.push(0.0);
        }
        for j in 0..n {
            b.base[j] += w[at + 2 * n + j];
        }
    }
}

/// The source step that holds interval time `t` (the first or last beyond the ends) and the
/// weights of its three stages at `t` on its collocation polynomial (through 0 at its start).
fn on_polynomial(steps: &[Step], shape: &Shape, t: f64) -> (usize, [f64; 3]) {
    let nodes = [0.0, C[0], C[1], C[2]];
    let q = steps.iter().rposition(|s| s.span(shape).0 <= t).unwrap_or(0);
    let (begin, length) = steps[q].span(shape);
    let s = (t - begin) / length;
    let mut weights = [0.0; 3];
    for (j, l) in weights.iter_mut().enumerate() {
        *l = 1.0;
        for (r, &x) in nodes.iter().enumerate() {
            if r != j + 1 {
                *l *= (s - x) / (nodes[j + 1] - x);
            }
        }
    }
    (q, weights)
}

/// The increment of state `j` on the source's polynomials from interval time `a` to `b`.
fn increment(src: &[f64], at_a: (usize, [f64; 3]), at_b: (usize, [f64; 3]), n: usize, j: usize) -> f64 {
    let poly = |(step, l): (usize, [f64; 3])| {
        let s = 3 * n * step;
        l[0] * src[s + j] + l[1] * src[s + n + j] + l[2] * src[s + 2 * n + j]
    };
    // the source steps' whole increments between the two points
    let between: f64 = (at_a.0..at_b.0).map(|r| src[3 * n * r + 2 * n + j]).sum();
    between + poly(at_b) - poly(at_a)
}

/// Stage increments `dst` of the steps `dst_steps` of an interval, from a source interval's
/// steps `src_steps` and their increments `src` (each step's collocation polynomial through 0
/// at its start and its three stages), the target interval starting at `offset` in units of
/// the source interval: 1 for the next interval (the source's last step continued), 0 for the
/// same interval at other steps.
fn resample(src: &[f64], src_steps: &[Step], offset: f64, dst: &mut DVector<f64>, dst_steps: &[Step], shape: &Shape, n: usize) {
    for (q, step) in dst_steps.iter().enumerate() {
        let (begin, length) = step.span(shape);
        let at_a = on_polynomial(src_steps, shape, offset + begin);
        for i in 0..3 {
            let at_b = on_polynomial(src_steps, shape, offset + begin + C[i] * length);
            for j in 0..n {
                dst[3 * n * q + i * n + j] = increment(src, at_a, at_b, n, j);
            }
        }
    }
}

/// Whether a kink of the right-hand side lies inside one of `steps` longer than a cell (the
/// interval from `t0`, `y0`): the system's [`System::kink_signature`] at one of the step's
/// stages differs from its start's.
#[allow(clippy::too_many_arguments)]
fn crosses_kink<S: System + ?Sized>(
    system: &mut S,
    shape: &Shape,
    t0: f64,
    y0: &[f64],
    w: &DVector<f64>,
    steps: &[Step],
    base: &mut [f64],
    y: &mut [f64],
) -> bool {
    let n = y0.len();
    base.copy_from_slice(y0);
    for (q, step) in steps.iter().enumerate() {
        let at = 3 * n * q;
        if !step.finest() {
            let (h, begins) = (step.h(shape), t0 + step.begins(shape));
            let start = system.kink_signature(begins, base);
            for i in 0..3 {
                for j in 0..n {
                    y[j] = base[j] + w[at + i * n + j];
                }
                if system.kink_signature(begins + C[i] * h, y) != start {
                    return true;
                }
            }
        }
        for j in 0..n {
            base[j] += w[at + 2 * n + j];
        }
    }
    false
}

/// The refined steps of an interval solved on `steps` (stage increments `w`), into `plan`:
/// - with `kinks`, the system's kink signature is taken at each point of the finest grid on the
///   solution's polynomials, and a step that holds a grid cell whose ends differ is split around
///   it: cut at the cell's ends where `one_step` allows each stretch between kinked cells as
///   one step (its length in cells), else halved and each half split so in turn (the cell
///   becomes a step of its own);
/// - a step whose error estimate failed (`failed`) and holds no kink is split into
///   `estimate_split` steps as equal as the grid allows (or into its cells);
/// - the others are kept.
///
/// Returns whether a step was split.
#[allow(clippy::too_many_arguments)]
fn locate<S: System + ?Sized>(
    system: &mut S,
    shape: &Shape,
    t0: f64,
    y0: &[f64],
    w: &[f64],
    steps: &[Step],
    kinks: bool,
    failed: &[bool],
    estimate_split: usize,
    one_step: &dyn Fn(usize) -> bool,
    y: &mut [f64],
    kinked: &mut Vec<bool>,
    plan: &mut Vec<Step>,
) -> bool {
    // a step into the plan, split around the kinked cells it holds
    fn around_kinks(step: Step, one_step: &dyn Fn(usize) -> bool, kinked: &[bool], plan: &mut Vec<Step>) {
        let (first, end) = (step.start, step.start + step.cells);
        if step.finest() || !kinked[first..end].iter().any(|&k| k) {
            plan.push(step);
            return;
        }
        // the stretches between the kinked cells, and whether each may be one step
        let mut from = first;
        let mut cut = true;
        for c in (first..=end).filter(|&c| c == end || kinked[c]) {
            cut &= from == c || one_step(c - from);
            from = c + 1;
        }
        if cut {
            let mut from = first;
            for c in (first..end).filter(|&c| kinked[c]) {
                if from < c {
                    plan.push(Step { start: from, cells: c - from });
                }
                plan.push(Step { start: c, cells: 1 });
                from = c + 1;
            }
            if from < end {
                plan.push(Step { start: from, cells: end - from });
            }
        } else {
            let half = step.cells / 2;
            around_kinks(Step { start: first, cells: half }, one_step, kinked, plan);
            around_kinks(Step { start: first + half, cells: step.cells - half }, one_step, kinked, plan);
        }
    }
    let (n, cells) = (y0.len(), shape.cells);
    kinked.clear();
    kinked.resize(cells, false);
    if kinks {
        let origin = on_polynomial(steps, shape, 0.0);
        let mut previous = system.kink_signature(t0, y0);
        for c in 1..=cells {
            let at = on_polynomial(steps, shape, c as f64 / cells as f64);
            for j in 0..n {
                y[j] = y0[j] + increment(w, origin, at, n, j);
            }
            let signature = system.kink_signature(t0 + c as f64 * shape.h, y);
            kinked[c - 1] = signature != previous;
            previous = signature;
        }
    }
    plan.clear();
    for (step, &failed) in steps.iter().zip(failed) {
        let holds_kink = kinked[step.start..step.start + step.cells].iter().any(|&k| k);
        if failed && !holds_kink {
            let parts = estimate_split.min(step.cells);
            plan.extend((0..parts).map(|i| {
                let (a, b) = (step.start + step.cells * i / parts, step.start + step.cells * (i + 1) / parts);
                Step { start: a, cells: b - a }
            }));
        } else {
            around_kinks(*step, one_step, kinked, plan);
        }
    }
    plan.len() != steps.len()
}

/// The weighted RMS of the stage corrections.
fn weighted_rms(c: &DVector<f64>, scale: &[f64], n: usize) -> f64 {
    debug_assert_eq!(c.len() % n, 0, "whole stages of n states");
    let mut sum = 0.0;
    for stage in c.as_slice().chunks_exact(n) {
        for (x, s) in stage.iter().zip(scale) {
            let x = x / s;
            sum += x * x;
        }
    }
    (sum / c.len() as f64).sqrt()
}

/// The buffers a linearisation fills (allocated once).
struct LinearisationWork {
    y: Vec<f64>,
    base_f: Vec<f64>,
    shifted_f: Vec<f64>,
    base_g: Vec<f64>,
    shifted_g: Vec<f64>,
    shifted_u: Vec<f64>,
    jacobian: DMatrix<f64>,
    b: DMatrix<f64>,
}

impl LinearisationWork {
    fn new(n: usize, m: usize) -> Self {
        LinearisationWork {
            y: vec![0.0; n],
            base_f: vec![0.0; n],
            shifted_f: vec![0.0; n],
            base_g: vec![0.0; m],
            shifted_g: vec![0.0; m],
            shifted_u: vec![0.0; m],
            jacobian: DMatrix::zeros(n, n),
            b: DMatrix::zeros(n, m),
        }
    }

    /// `J`, `B`, `Gy`, `Gu` by forward differences at the predicted end of the interval
    /// (`y0` and the `p` steps' increments `w`).
    #[allow(clippy::too_many_arguments)]
    fn jacobians<S: System + ?Sized>(
        &mut self,
        system: &mut S,
        k: usize,
        t: f64,
        y0: &[f64],
        w: &DVector<f64>,
        p: usize,
        start: &[f64],
        end: &[f64],
        counts: &mut Counts,
    ) -> Result<Jacobians, ShootingError> {
        let n = y0.len();
        let m = end.len();
        counts.jacobians += 1;
        self.y.copy_from_slice(y0);
        for q in 0..p {
            for j in 0..n {
                self.y[j] += w[3 * n * q + 2 * n + j];
            }
        }
        set_ramp(system, k, start, end);
        system.rhs(t, &self.y, &mut self.base_f);
        counts.evaluations += 1 + n;
        // a shooting system's residual from the same evaluations (`Gy` by the same columns)
        let shooting = m > 0 && system.shooting().is_some();
        let mut gy = DMatrix::zeros(m, n);
        if shooting {
            residual_after_rhs(system, k, &self.y, end, &mut self.base_g, counts);
        }
        for j in 0..n {
            let yj = self.y[j];
            let step = 1e-7 * (1.0 + yj.abs());
            self.y[j] = yj + step;
            system.rhs(t, &self.y, &mut self.shifted_f);
            if shooting {
                residual_after_rhs(system, k, &self.y, end, &mut self.shifted_g, counts);
                for i in 0..m {
                    gy[(i, j)] = (self.shifted_g[i] - self.base_g[i]) / step;
                }
            }
            self.y[j] = yj;
            for i in 0..n {
                self.jacobian[(i, j)] = (self.shifted_f[i] - self.base_f[i]) / step;
            }
        }
        let mut gu = None;
        if m > 0 {
            self.shifted_u.copy_from_slice(end);
            for j in 0..m {
                let step = 1e-7 * (1.0 + end[j].abs());
                self.shifted_u[j] = end[j] + step;
                set_ramp(system, k, start, &self.shifted_u);
                self.shifted_u[j] = end[j];
                system.rhs(t, &self.y, &mut self.shifted_f);
                for i in 0..n {
                    self.b[(i, j)] = (self.shifted_f[i] - self.base_f[i]) / step;
                }
            }
            counts.evaluations += m;
            set_ramp(system, k, start, end);
            if let Some(s) = system.shooting() {
                gu = Some(s.derivative(k, &self.y, end, &self.base_g)?);
                counts.evaluations += m;
            }
        }
        Ok(Jacobians { j: self.jacobian.clone(), b: self.b.clone(), gy, gu })
    }
}

/// The Jacobians of an interval's linearisation ([`LinearisationWork::jacobians`]), which every
/// refinement level's factorisation ([`factor`]) shares.
struct Jacobians {
    /// `J = df/dy`.
    j: DMatrix<f64>,
    /// `B = df/du` (n x m).
    b: DMatrix<f64>,
    /// `Gy` (m x n).
    gy: DMatrix<f64>,
    /// `Gu` (m x m); `None` without inputs.
    gu: Option<DMatrix<f64>>,
}

/// Factorises the stage matrices for the Jacobians `jac` at the step lengths (in cells) that
/// `lins` (by length) does not hold yet.
fn factor_lengths<'s>(
    jac: &Jacobians,
    shape: &Shape,
    steps: impl IntoIterator<Item = &'s Step>,
    lins: &mut [Option<Factors>],
    k: usize,
    counts: &mut Counts,
) -> Result<(), ShootingError> {
    for step in steps {
        if lins[step.cells].is_none() {
            let hj = &jac.j * step.h(shape);
            counts.factorisations += 1;
            let stages = StageSolver::new(&hj, shape.mass).ok_or(ShootingError::SingularDerivative { sample: k })?;
            lins[step.cells] = Some(Factors { stages, hj });
        }
    }
    Ok(())
}

/// How the end inputs act on the stages of `steps`, each factorised by its length's factors
/// (`factors_of`, by cells):
/// `X^q = K_q^-1 (E^q + h_q c (x) J sum_{r<q} X^r_3)`, `E^q_i = -h_q (s_q c_i + l_q c_i^2 / 2) B`
/// for a step of length `h_q` starting at the interval fraction `s_q`, `l_q` the fraction it
/// spans, and the Schur complement `Gu - Gy sum_q X^q_3` factorised.
fn sensitivities<'f>(
    jac: &Jacobians,
    shape: &Shape,
    steps: &[Step],
    factors_of: impl Fn(usize) -> &'f Factors,
    k: usize,
) -> Result<Sensitivities, ShootingError> {
    let n = shape.n;
    let m = jac.b.ncols();
    let mut scratch = StageScratch::new(n);
    let mut x = DMatrix::zeros(3 * n * steps.len(), m);
    let mut sum_x = DMatrix::<f64>::zeros(n, m);
    for (q, step) in steps.iter().enumerate() {
        let (h, (begin, length)) = (step.h(shape), step.span(shape));
        let f = factors_of(step.cells);
        let j_sum = &f.hj * &sum_x;
        let mut block = DMatrix::<f64>::zeros(3 * n, m);
        for i in 0..3 {
            let weight = -h * (begin * C[i] + length * C[i] * C[i] / 2.0);
            block.rows_mut(i * n, n).copy_from(&(&jac.b * weight + &j_sum * C[i]));
        }
        for column in block.as_mut_slice().chunks_exact_mut(3 * n) {
            f.stages.apply(column, &mut scratch);
        }
        sum_x += block.rows(2 * n, n);
        x.rows_mut(3 * n * q, 3 * n).copy_from(&block);
    }
    let s = match &jac.gu {
        Some(gu) => {
            let s = (gu - &jac.gy * &sum_x).lu();
            if !s.is_invertible() {
                return Err(ShootingError::SingularDerivative { sample: k });
            }
            Some(s)
        }
        None => None,
    };
    Ok(Sensitivities { x, gy: jac.gy.clone(), s })
}

/// Sets a shooting system's ramp (nothing for other systems).
fn set_ramp<S: System + ?Sized>(system: &mut S, k: usize, start: &[f64], end: &[f64]) {
    if let Some(s) = system.shooting() {
        s.set_ramp(k, start, end);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stage equations of Radau IIA hold their order conditions: `sum_j a_ij c_j^(q-1) =
    /// c_i^q / q` for q = 1..3 (collocation), to rounding.
    #[test]
    fn the_coefficients_are_a_collocation_method() {
        for i in 0..3 {
            for q in 1..=3 {
                let sum: f64 = (0..3).map(|j| A[i][j] * C[j].powi(q - 1)).sum();
                let want = C[i].powi(q) / f64::from(q);
                assert!((sum - want).abs() < 1e-15, "i {i} q {q}: {sum} against {want}");
            }
        }
    }

    /// The diagonalisation holds: `A T = T L` and `T T^-1 = I` to rounding, and `K^-1` applied
    /// through it inverts `K = I (x) M - h A (x) J` formed explicitly, for a random `J` and a
    /// mass diagonal with an algebraic row.
    /// [`PackedLu::new`] pivots (a zero leading entry), solves real and complex systems exactly
    /// to rounding, and refuses singular and non-finite matrices.
    #[test]
    fn the_packed_lu_pivots_and_refuses_singular_matrices() {
        // column-major [[0, 2, 1], [1, 1, 0], [3, 0, 1]]
        let a = vec![0.0, 1.0, 3.0, 2.0, 1.0, 0.0, 1.0, 0.0, 1.0];
        let lu = PackedLu::new(3, a.clone(), Vec::new()).expect("invertible");
        let want = [1.0, -2.0, 0.5];
        let b: Vec<f64> = (0..3).map(|i| (0..3).map(|j| a[j * 3 + i] * want[j]).sum()).collect();
        let mut x = vec![0.0; 3];
        lu.solve(&b, &mut x);
        assert!(x.iter().zip(&want).all(|(x, w)| (x - w).abs() < 1e-14), "{x:?}");
        // complex: (a + i a^T) x = b, x = want (1 - i)
        let im: Vec<f64> = (0..9).map(|k| a[(k % 3) * 3 + k / 3]).collect();
        let lu = PackedLu::new(3, a.clone(), im.clone()).expect("invertible");
        let (xr, xi): (Vec<f64>, Vec<f64>) = (want.to_vec(), want.iter().map(|w| -w).collect());
        let br: Vec<f64> = (0..3).map(|i| (0..3).map(|j| a[j * 3 + i] * xr[j] - im[j * 3 + i] * xi[j]).sum()).collect();
        let bi: Vec<f64> = (0..3).map(|i| (0..3).map(|j| a[j * 3 + i] * xi[j] + im[j * 3 + i] * xr[j]).sum()).collect();
        let (mut yr, mut yi) = (vec![0.0; 3], vec![0.0; 3]);
        lu.solve_complex((&br, &bi), (&mut yr, &mut yi));
        for j in 0..3 {
            assert!((yr[j] - xr[j]).abs() < 1e-13 && (yi[j] - xi[j]).abs() < 1e-13, "{yr:?} {yi:?}");
        }
        // two equal rows; a zero column (complex); a NaN
        assert!(PackedLu::new(3, vec![1.0, 1.0, 0.0, 2.0, 2.0, 1.0, 3.0, 3.0, 5.0], Vec::new()).is_none());
        assert!(PackedLu::new(2, vec![1.0, 2.0, 0.0, 0.0], vec![0.5, 1.0, 0.0, 0.0]).is_none());
        assert!(PackedLu::new(2, vec![1.0, f64::NAN, 0.0, 1.0], Vec::new()).is_none());
    }

    #[test]
    fn the_transformed_stage_solve_inverts_the_stage_matrix() {
        let d = &*DIAGONALISED;
        let l = [[GAMMA0, 0.0, 0.0], [0.0, d.alpha, d.beta], [0.0, -d.beta, d.alpha]];
        for i in 0..3 {
            for j in 0..3 {
                let at: f64 = (0..3).map(|k| A[i][k] * d.t[k][j]).sum();
                let tl: f64 = (0..3).map(|k| d.t[i][k] * l[k][j]).sum();
                assert!((at - tl).abs() < 1e-14, "A T - T L at ({i}, {j}): {:e}", at - tl);
                let identity: f64 = (0..3).map(|k| d.t[i][k] * d.t_inverse[k][j]).sum();
                assert!((identity - f64::from(u8::from(i == j))).abs() < 1e-13, "T T^-1 at ({i}, {j}): {identity}");
            }
        }
        let n = 5;
        // a fixed pseudo-random J (a linear congruential sequence), scaled like h J of a stiff mode
        let mut seed = 12345_u64;
        let hj = DMatrix::from_fn(n, n, |_, _| {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 3.0
        });
        let mass = [1.0, 1.0, 0.0, 1.0, 1.0];
        let mut k = DMatrix::zeros(3 * n, 3 * n);
        for bi in 0..3 {
            for bj in 0..3 {
                k.view_mut((bi * n, bj * n), (n, n)).copy_from(&(&hj * -A[bi][bj]));
            }
            for r in 0..n {
                k[(bi * n + r, bi * n + r)] += mass[r];
            }
        }
        let solver = StageSolver::new(&hj, &mass).expect("invertible");
        let rhs = DVector::from_fn(3 * n, |i, _| (i as f64 * 0.7).sin());
        let mut x = rhs.clone();
        solver.apply(x.as_mut_slice(), &mut StageScratch::new(n));
        let residual = (&k * &x - &rhs).amax();
        assert!(residual < 1e-12, "K x - r: {residual:e}");
    }

    /// The predictor is the source steps' cubic continued or refined: for increments from a
    /// cubic `w(s)` with `w(0) = 0` (one state, the source interval of `ps` steps), it returns
    /// the next interval's increments at `p` steps (offset 1) and the same interval's at `p`
    /// steps (offset 0) exactly, to rounding.
    #[test]
    fn the_predictor_continues_and_refines_a_cubic_exactly() {
        let cubic = |s: f64| 0.3 * s - 1.2 * s * s + 0.7 * s * s * s;
        for ps in 1..=4 {
            // the source interval runs from s = -1 to 0 (offset 1) or 0 to 1 (offset 0)
            for (offset, origin) in [(1.0, -1.0), (0.0, 0.0)] {
                let mut source = DVector::zeros(3 * ps);
                for q in 0..ps {
                    let step_start = origin + q as f64 / ps as f64;
                    for i in 0..3 {
                        source[3 * q + i] = cubic(step_start + C[i] / ps as f64) - cubic(step_start);
                    }
                }
                for p in [1, 2, 4, 16] {
                    let mut w = DVector::zeros(3 * p);
                    let mass = [1.0];
                    // a grid both step counts divide
                    let shape = Shape { n: 1, cells: 48, h: 1.0 / 48.0, mass: &mass };
                    let steps = |p: usize| (0..p).map(|index| Step { start: index * 48 / p, cells: 48 / p }).collect::<Vec<_>>();
                    resample(source.as_slice(), &steps(ps), offset, &mut w, &steps(p), &shape, 1);
                    let start = origin + offset;
                    for q in 0..p {
                        for i in 0..3 {
                            let (a, b) = (start + q as f64 / p as f64, start + (q as f64 + C[i]) / p as f64);
                            let want = cubic(b) - cubic(a);
                            assert!(
                                (w[3 * q + i] - want).abs() < 1e-12,
                                "ps {ps} offset {offset} p {p} q {q} i {i}: {} against {want}",
                                w[3 * q + i]
                            );
                        }
                    }
                }
            }
        }
    }

    /// Steps of `(start, cells)`.
    fn steps(spans: &[(usize, usize)]) -> Vec<Step> {
        spans.iter().map(|&(start, cells)| Step { start, cells }).collect()
    }

    /// The predictor follows a cubic exactly across steps of mixed lengths too: from a source
    /// interval of quarters with a kink's quarter split into sixteenths, or cut at a sixteenth
    /// (the plans [`locate`] builds), to uniform steps, and back.
    #[test]
    fn the_predictor_resamples_mixed_steps_exactly() {
        let cubic = |s: f64| 0.3 * s - 1.2 * s * s + 0.7 * s * s * s;
        let mass = [1.0];
        let shape = Shape { n: 1, cells: 16, h: 1.0 / 16.0, mass: &mass };
        let mixed = steps(&[(0, 4), (4, 1), (5, 1), (6, 1), (7, 1), (8, 4), (12, 4)]);
        let cut = steps(&[(0, 4), (4, 1), (5, 11)]);
        let uniform = steps(&[(0, 4), (4, 4), (8, 4), (12, 4)]);
        let increments = |steps: &[Step]| {
            let mut w = DVector::zeros(3 * steps.len());
            for (q, step) in steps.iter().enumerate() {
                let (begin, length) = step.span(&shape);
                for i in 0..3 {
                    w[3 * q + i] = cubic(begin + C[i] * length) - cubic(begin);
                }
            }
            w
        };
        for (from, to) in [(&mixed, &uniform), (&uniform, &mixed), (&mixed, &mixed), (&cut, &mixed), (&uniform, &cut)] {
            let mut w = DVector::zeros(3 * to.len());
            resample(increments(from).as_slice(), from, 0.0, &mut w, to, &shape, 1);
            let want = increments(to);
            assert!((&w - &want).amax() < 1e-14, "{from:?} -> {to:?}: {w} against {want}");
        }
    }

    /// A system whose right-hand side has one kink where its state passes 0.3 (`y' = 1`).
    struct Ramp;

    impl System for Ramp {
        fn states(&self) -> usize {
            1
        }
        fn initial(&self) -> Vec<f64> {
            vec![0.0]
        }
        fn absolute_tolerances(&self, config: &crate::integrate::SolverConfig) -> Vec<f64> {
            vec![config.atol]
        }
        fn locates_kinks(&self) -> bool {
            true
        }
        fn kink_signature(&mut self, _t: f64, y: &[f64]) -> u64 {
            u64::from(y[0] > 0.3)
        }
        fn rhs(&mut self, _t: f64, _y: &[f64], dy: &mut [f64]) {
            dy[0] = 1.0;
        }
        fn channels(&self) -> Vec<String> {
            vec!["y".into()]
        }
        fn record(&mut self, _t: f64, y: &[f64], _dy: &mut [f64], out: &mut [f64]) {
            out[0] = y[0];
        }
    }

    /// [`locate`] splits the step that holds the kink, and only that one: `y = t` over one step
    /// passes 0.3 in the fifth sixteenth, `[0.25, 0.3125)`, the second of the four quarters.
    /// Where each length may be one step the step is cut at the sixteenth's ends; where none
    /// may, halved down to it; where some may, halved until its stretches may. A step whose
    /// estimate failed is split into 4 (as [`ESTIMATE_SPLIT`]) or halved, as equal as the grid
    /// allows.
    #[test]
    fn a_kink_is_located_on_the_finest_grid() {
        let mass = [1.0];
        let shape = Shape { n: 1, cells: 16, h: 1.0 / 16.0, mass: &mass };
        let any: &dyn Fn(usize) -> bool = &|_| true;
        let none: &dyn Fn(usize) -> bool = &|_| false;
        let not_11: &dyn Fn(usize) -> bool = &|cells| cells != 11;
        let one = steps(&[(0, 16)]);
        let w = C.to_vec();
        let (mut y, mut kinked, mut plan) = (vec![0.0], Vec::new(), Vec::new());
        let mut locate_in =
            |y0: f64, w: &[f64], from: &[Step], kinks: bool, failed: &[bool], split: usize, one_step: &dyn Fn(usize) -> bool| {
                let split_any =
                    locate(&mut Ramp, &shape, 0.0, &[y0], w, from, kinks, failed, split, one_step, &mut y, &mut kinked, &mut plan);
                (split_any, plan.clone(), kinked.iter().position(|&k| k))
            };
        assert_eq!(locate_in(0.0, &w, &one, true, &[false], 2, any), (true, steps(&[(0, 4), (4, 1), (5, 11)]), Some(4)));
        let halved = steps(&[(0, 4), (4, 1), (5, 1), (6, 2), (8, 8)]);
        assert_eq!(locate_in(0.0, &w, &one, true, &[false], 2, none), (true, halved, Some(4)));
        // the stretch after the kink may not be 11 long: halved, and its first half cut
        let mixed = steps(&[(0, 4), (4, 1), (5, 3), (8, 8)]);
        assert_eq!(locate_in(0.0, &w, &one, true, &[false], 2, not_11).1, mixed);
        // from the quarters, only the second one splits
        let quarters = steps(&[(0, 4), (4, 4), (8, 4), (12, 4)]);
        let wq: Vec<f64> = (0..12).map(|i| C[i % 3] / 4.0).collect();
        let kept = [false; 4];
        let cut = steps(&[(0, 4), (4, 1), (5, 3), (8, 4), (12, 4)]);
        assert_eq!(locate_in(0.0, &wq, &quarters, true, &kept, 2, any).1, cut);
        let halved = steps(&[(0, 4), (4, 1), (5, 1), (6, 2), (8, 4), (12, 4)]);
        assert_eq!(locate_in(0.0, &wq, &quarters, true, &kept, 2, none).1, halved);
        // no kink: nothing split, unless an estimate failed
        assert_eq!(locate_in(0.5, &wq, &quarters, true, &kept, 2, any), (false, quarters.clone(), None));
        let failed = [false, false, true, false];
        let want = steps(&[(0, 4), (4, 4), (8, 1), (9, 1), (10, 1), (11, 1), (12, 4)]);
        assert_eq!(locate_in(0.5, &wq, &quarters, false, &failed, 4, any), (true, want, None));
        assert_eq!(locate_in(0.5, &w, &one, false, &[true], 4, any).1, quarters);
        assert_eq!(locate_in(0.5, &w, &one, false, &[true], 2, any).1, steps(&[(0, 8), (8, 8)]));
        // a failed stretch of odd length: as equal halves as the grid allows
        let odd = steps(&[(0, 5), (5, 11)]);
        let w_odd: Vec<f64> = (0..6).map(|i| C[i % 3] * if i < 3 { 5.0 } else { 11.0 } / 16.0).collect();
        assert_eq!(locate_in(0.5, &w_odd, &odd, false, &[false, true], 2, any).1, steps(&[(0, 5), (5, 5), (10, 6)]));
    }

    /// The error estimate's constants: `gamma0` is the real eigenvalue of `A`, and the weights
    /// annihilate solutions cubic over the step (`h f(0) + sum_i d_i W_i = 0` for `y = t`, `t^2`,
    /// `t^3`), so the estimate measures the difference from the embedded third-order solution.
    #[test]
    fn the_error_estimate_vanishes_on_cubics() {
        let a = nalgebra::Matrix3::from_fn(|i, j| A[i][j]);
        let det = (a - nalgebra::Matrix3::identity() * GAMMA0).determinant();
        assert!(det.abs() < 1e-15, "det(A - gamma0 I) = {det:e}");
        // y = t^q over a unit step: W_i = c_i^q, h f(0) = q 0^(q-1)
        for q in 1..=3 {
            let f0 = if q == 1 { 1.0 } else { 0.0 };
            let sum: f64 = f0 + (0..3).map(|i| DD[i] * C[i].powi(q)).sum::<f64>();
            assert!(sum.abs() < 1e-13, "q {q}: {sum:e}");
        }
        // and a quartic is not annihilated (the estimate sees fourth-order terms)
        let quartic: f64 = (0..3).map(|i| DD[i] * C[i].powi(4)).sum();
        assert!(quartic.abs() > 1e-3, "{quartic}");
    }
}
