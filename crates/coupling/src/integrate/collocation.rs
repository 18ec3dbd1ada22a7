//! Fixed-step collocation ([`crate::integrate::Method::Radau`]): the three-stage Radau IIA method
//! (order 5, L-stable, stiffly accurate; Hairer & Wanner, *Solving ODEs II*, IV.5) at
//! fixed steps per sample interval ([`STEPS_PER_SAMPLE`] by default), with a [`Shooting`] system's end inputs
//! solved in the same Newton iteration as the stages of all of them.
//!
//! Why fixed steps on the sample grid: a road held linearly between samples has a kink at every
//! sample, so an adaptive multistep method restarts at low order there and re-integrates the
//! interval at every shooting iteration (the MacPherson corner's sampled recovery took about 30
//! BDF steps and 2.4 integrations per sample). Within one interval the input is a straight line
//! and each interval is solved once. What it gives up: there is no error estimate (`rtol` and
//! `atol` weigh the Newton corrections only), the corners' stiff bushing modes are damped rather
//! than followed, and nothing locates a damper table's kink inside a step. On the MacPherson
//! corner's sampled recovery it is 2.6-3.2 times faster than BDF at 1e-8 with 1.6 times its
//! drift; on the reduced corner's own recordings 2-36 times the drift, but not more error than
//! BDF's where the recording is another vehicle's (the full corner's), so `recover` takes it by
//! default for reduced corners only ([`STEPS_PER_SAMPLE`], the README).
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
//! Each iteration is `p` solves with `K` and one with the `m x m` Schur complement.

use super::{Adapter, Failure, Grid, Reason, Recorder, System};
use crate::integrate::ShootingError;
use nalgebra::{DMatrix, DVector};

const SQRT6: f64 = 2.449_489_742_783_178;
/// Radau IIA nodes.
const C: [f64; 3] = [(4.0 - SQRT6) / 10.0, (4.0 + SQRT6) / 10.0, 1.0];
/// Radau IIA coefficients.
const A: [[f64; 3]; 3] = [
    [(88.0 - 7.0 * SQRT6) / 360.0, (296.0 - 169.0 * SQRT6) / 1800.0, (-2.0 + 3.0 * SQRT6) / 225.0],
    [(296.0 + 169.0 * SQRT6) / 1800.0, (88.0 + 7.0 * SQRT6) / 360.0, (-2.0 - 3.0 * SQRT6) / 225.0],
    [(16.0 - SQRT6) / 36.0, (16.0 + SQRT6) / 36.0, 1.0 / 9.0],
];

/// Radau steps per sample interval by default ([`crate::integrate::SolverConfig::radau_steps_per_sample`]). The corners' stiff bushing modes (176-365 Hz, damping ratio
/// 0.4-0.6 on the MacPherson corner), which every kink of the road excites, are not resolved at
/// these steps (L-stability damps them) and set the accuracy: MacPherson corner, 156 s of D-E at
/// 512 Hz recorded at 1e-8 and recovered (sampled), max road error 0.39 / 0.16 / 0.11 mm at 1 /
/// 2 / 3 steps per sample in 12 / 24 / 28 s, against 0.064 mm in 73-86 s by error-controlled
/// BDF at 1e-8 (after the 0.1 Hz high-pass: 9.6 / 3.5 / 1.3 um against 0.15 um). Not the
/// default for that reason (and the damper tables' kinks, which no step locates).
pub const STEPS_PER_SAMPLE: usize = 3;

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
}

/// The frozen linearisation and its factorisations.
struct Linearisation {
    /// `K^-1`: formed once per refresh, it is applied by a matrix-vector product, several
    /// times cheaper than the triangular solves of its factorisation (`p` per iteration).
    k_inverse: DMatrix<f64>,
    /// `h J`.
    hj: DMatrix<f64>,
    /// `X^q` stacked (3 n p x m).
    x: DMatrix<f64>,
    /// `Gy` (m x n).
    gy: DMatrix<f64>,
    /// The Schur complement's factorisation (m x m); `None` without inputs.
    s: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
}

/// The shape of the steps: states, steps per interval, step length, mass diagonal.
struct Shape<'a> {
    n: usize,
    p: usize,
    h: f64,
    mass: &'a [f64],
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
    block: DVector<f64>,
}

/// `F` of every step (into `out`) and the shooting residual `g` at the iterate `w`, `end`.
#[allow(clippy::too_many_arguments)]
fn residuals<S: System + ?Sized>(
    system: &mut S,
    shape: &Shape,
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
    let Shape { n, p, h, mass } = *shape;
    set_ramp(system, k, start, end);
    b.base.copy_from_slice(y0);
    for q in 0..p {
        let at = 3 * n * q;
        for (i, fi) in b.f.iter_mut().enumerate() {
            for j in 0..n {
                b.stage_y[j] = b.base[j] + w[at + i * n + j];
            }
            system.rhs(t0 + (q as f64 + C[i]) * h, &b.stage_y, fi);
        }
        counts.evaluations += 3;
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
    if let Some(s) = system.shooting()
        && !s.residual_after_rhs(k, end, g)
    {
        s.residual(k, &b.base, end, g);
        counts.evaluations += 1;
    }
}

/// The Newton correction from the residuals in `c` (replaced by the stage corrections) and `g`
/// (the input corrections into `du`).
fn solve(l: &Linearisation, shape: &Shape, b: &mut Buffers, c: &mut DVector<f64>, g: &[f64], du: &mut DVector<f64>) {
    let Shape { n, p, .. } = *shape;
    b.sum_a.fill(0.0);
    for q in 0..p {
        let at = 3 * n * q;
        if q > 0 {
            b.j_sum.gemv(1.0, &l.hj, &b.sum_a, 0.0);
            for i in 0..3 {
                for j in 0..n {
                    c[at + i * n + j] += C[i] * b.j_sum[j];
                }
            }
        }
        b.block.gemv(1.0, &l.k_inverse, &c.rows(at, 3 * n), 0.0);
        c.rows_mut(at, 3 * n).copy_from(&b.block);
        b.sum_a += b.block.rows(2 * n, n);
    }
    if let Some(s) = &l.s {
        du.copy_from_slice(g);
        du.gemv(-1.0, &l.gy, &b.sum_a, 1.0);
        s.solve_mut(du);
        c.gemv(-1.0, &l.x, du, 1.0);
    }
}

/// Steps `system` over the grid, `radau_steps_per_sample` Radau IIA steps per sample, solving a
/// shooting system's end inputs with the stages; records every sample.
pub(crate) fn collocate<S: System + ?Sized>(adapter: &Adapter<S>, rec: &mut Recorder, grid: &Grid) -> Result<Counts, Failure> {
    let mut guard = adapter.work.borrow_mut();
    let system: &mut S = &mut *guard.system;
    let Grid { samples, rate_hz, config } = *grid;
    let n = system.states();
    let p = config.radau_steps_per_sample;
    let mass: Vec<f64> = {
        let algebraic = system.algebraic();
        (0..n).map(|k| if algebraic.contains(&k) { 0.0 } else { 1.0 }).collect()
    };
    let shape = Shape { n, p, h: 1.0 / (rate_hz * p as f64), mass: &mass };
    let atol = system.absolute_tolerances(config);
    let (m, mut start, tolerance) = system.shooting().map_or((0, Vec::new(), f64::INFINITY), |s| (s.unknowns(), s.start(), s.tolerance()));
    let mut counts = Counts::default();
    let mut y0 = system.initial();
    rec.state.copy_from_slice(&y0);
    rec.push_system(system, 0.0, 0)?;

    let extrapolation = extrapolation(p);
    let mut previous = start.clone();
    let mut end = start.clone();
    let mut w = DVector::<f64>::zeros(3 * n * p);
    let mut last_w: Option<DVector<f64>> = None;
    let mut correction = DVector::<f64>::zeros(3 * n * p);
    let mut g = vec![0.0; m];
    let mut du = DVector::<f64>::zeros(m);
    let mut buffers = Buffers {
        f: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
        stage_y: vec![0.0; n],
        base: vec![0.0; n],
        sum_a: DVector::zeros(n),
        j_sum: DVector::zeros(n),
        block: DVector::zeros(3 * n),
    };
    let mut scale = vec![0.0; n];
    let mut work = LinearisationWork::new(n, m);
    let mut lin: Option<Linearisation> = None;
    // the contraction estimate carried from interval to interval; 1 until one is measured
    let mut eta_last = 1.0_f64;

    for k in 1..samples {
        let t0 = (k - 1) as f64 / rate_hz;
        let t = k as f64 / rate_hz;
        if counts.steps + p > config.max_steps {
            return Err(rec.fail(t0, Reason::StepBudget { max_steps: config.max_steps }));
        }
        for (s, (a, y)) in scale.iter_mut().zip(atol.iter().zip(&y0)) {
            *s = a + config.rtol * y.abs();
        }
        let mut fresh = false;
        loop {
            // predictors: the inputs on the line through the last two samples, the stages on
            // the previous interval's last collocation polynomial
            for i in 0..m {
                end[i] = 2.0 * start[i] - previous[i];
            }
            predict(&mut w, last_w.as_ref(), &extrapolation, n, p);
            if lin.is_none() {
                lin = Some(
                    work.linearise(system, &shape, k, t0, &y0, &w, &start, &end, &mut counts)
                        .map_err(|source| rec.fail(t, Reason::Unsolvable { sample: k, source }))?,
                );
                fresh = true;
            }
            let Some(l) = lin.as_ref() else { unreachable!("linearised above") };
            let mut last_norm = f64::NAN;
            let mut rate = 0.0_f64;
            let mut converged = false;
            // a fresh Jacobian may still contract slowly: across a kink of a damper table the
            // slope at the interval's end is not the step's (rate 0.44 on the double wishbone
            // at high gains); it gets more iterations while it contracts
            let limit = if fresh { FRESH_NEWTON_ITERATIONS } else { MAX_NEWTON_ITERATIONS };
            for iteration in 0..limit {
                counts.newton_iterations += 1;
                residuals(system, &shape, &mut buffers, k, t0, &y0, &start, &end, &w, &mut correction, &mut g, &mut counts);
                solve(l, &shape, &mut buffers, &mut correction, &g, &mut du);
                let norm = weighted_rms(&correction, &scale, n);
                let input_step = du.amax();
                if !(norm.is_finite() && input_step.is_finite()) {
                    break;
                }
                w -= &correction;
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
                // the first iteration's contraction is the last interval's (Hairer & Wanner's
                // eta), later ones their own
                let eta = if iteration == 0 { eta_last.max(f64::EPSILON).powf(0.8) } else { rate / (1.0 - rate) };
                if eta * norm <= NEWTON_KAPPA && eta * input_step <= tolerance {
                    converged = true;
                    break;
                }
            }
            if converged {
                if rate > 0.0 {
                    eta_last = rate / (1.0 - rate);
                }
                if rate > SLOW_RATE {
                    // refreshed before the next interval
                    lin = None;
                }
                break;
            }
            counts.newton_failures += 1;
            if fresh {
                return Err(rec.fail(t, Reason::CollocationFailed { sample: k, iterations: FRESH_NEWTON_ITERATIONS }));
            }
            // a stale Jacobian: refresh it and start the interval again
            lin = None;
        }
        counts.steps += p;
        for q in 0..p {
            for j in 0..n {
                y0[j] += w[3 * n * q + 2 * n + j];
            }
        }
        match &mut last_w {
            Some(l) => l.copy_from(&w),
            None => last_w = Some(w.clone()),
        }
        set_ramp(system, k, &start, &end);
        rec.state.copy_from_slice(&y0);
        rec.interval_integrations += usize::from(m > 0);
        rec.push_system(system, t, k)?;
        previous.copy_from_slice(&start);
        start.copy_from_slice(&end);
    }
    Ok(counts)
}

/// `E[q][i][j]`: the weight of the previous interval's last-step stage `j` in the prediction of
/// step `q`'s stage `i`: that step's collocation polynomial (through 0 at its start and its three
/// stages, in units of the step) at `1 + q + c_i`, less its value at `1 + q` (step `q`'s start).
fn extrapolation(p: usize) -> Vec<[[f64; 3]; 3]> {
    let nodes = [0.0, C[0], C[1], C[2]];
    let lagrange = |j: usize, s: f64| {
        let mut l = 1.0;
        for (q, &x) in nodes.iter().enumerate() {
            if q != j + 1 {
                l *= (s - x) / (nodes[j + 1] - x);
            }
        }
        l
    };
    (0..p)
        .map(|q| {
            let mut e = [[0.0; 3]; 3];
            for (i, row) in e.iter_mut().enumerate() {
                for (j, x) in row.iter_mut().enumerate() {
                    *x = lagrange(j, 1.0 + q as f64 + C[i]) - lagrange(j, 1.0 + q as f64);
                }
            }
            e
        })
        .collect()
}

/// The stage increments predicted from the previous interval's (zero at the first).
fn predict(w: &mut DVector<f64>, last: Option<&DVector<f64>>, e: &[[[f64; 3]; 3]], n: usize, p: usize) {
    let Some(last) = last else {
        w.fill(0.0);
        return;
    };
    let at = 3 * n * (p - 1);
    for (q, eq) in e.iter().enumerate() {
        for i in 0..3 {
            for j in 0..n {
                w[3 * n * q + i * n + j] = eq[i][0] * last[at + j] + eq[i][1] * last[at + n + j] + eq[i][2] * last[at + 2 * n + j];
            }
        }
    }
}

/// The weighted RMS of the stage corrections.
fn weighted_rms(c: &DVector<f64>, scale: &[f64], n: usize) -> f64 {
    let mut sum = 0.0;
    for (i, x) in c.iter().enumerate() {
        let x = x / scale[i % n];
        sum += x * x;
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

    /// `J`, `B`, `Gy`, `Gu` by forward differences at the predicted end of the interval, and
    /// the factorisations of `K` and of the inputs' Schur complement.
    #[allow(clippy::too_many_arguments)]
    fn linearise<S: System + ?Sized>(
        &mut self,
        system: &mut S,
        shape: &Shape,
        k: usize,
        t0: f64,
        y0: &[f64],
        w: &DVector<f64>,
        start: &[f64],
        end: &[f64],
        counts: &mut Counts,
    ) -> Result<Linearisation, ShootingError> {
        let Shape { n, p, h, mass } = *shape;
        let m = end.len();
        let t = t0 + h * p as f64;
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
        for j in 0..n {
            let yj = self.y[j];
            let step = 1e-7 * (1.0 + yj.abs());
            self.y[j] = yj + step;
            system.rhs(t, &self.y, &mut self.shifted_f);
            self.y[j] = yj;
            for i in 0..n {
                self.jacobian[(i, j)] = (self.shifted_f[i] - self.base_f[i]) / step;
            }
        }
        let mut gy = DMatrix::zeros(m, n);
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
                s.residual(k, &self.y, end, &mut self.base_g);
                for j in 0..n {
                    let yj = self.y[j];
                    let step = 1e-7 * (1.0 + yj.abs());
                    self.y[j] = yj + step;
                    s.residual(k, &self.y, end, &mut self.shifted_g);
                    self.y[j] = yj;
                    for i in 0..m {
                        gy[(i, j)] = (self.shifted_g[i] - self.base_g[i]) / step;
                    }
                }
                gu = Some(s.derivative(k, &self.y, end, &self.base_g)?);
                counts.evaluations += 1 + n + m;
            }
        }
        let hj = &self.jacobian * h;
        // K = I (x) M - h A (x) J
        let mut big = DMatrix::zeros(3 * n, 3 * n);
        for bi in 0..3 {
            for bj in 0..3 {
                big.view_mut((bi * n, bj * n), (n, n)).copy_from(&(&hj * -A[bi][bj]));
            }
            for r in 0..n {
                big[(bi * n + r, bi * n + r)] += mass[r];
            }
        }
        counts.factorisations += 1;
        let singular = || ShootingError::SingularDerivative { sample: k };
        let k_inverse = big.lu().try_inverse().ok_or_else(singular)?;
        // X^q = K^-1 (E^q + h c (x) J sum_{r<q} X^r_3)
        let mut x = DMatrix::zeros(3 * n * p, m);
        let mut sum_x = DMatrix::<f64>::zeros(n, m);
        for q in 0..p {
            let j_sum = &hj * &sum_x;
            let mut block = DMatrix::zeros(3 * n, m);
            for i in 0..3 {
                let weight = -h / p as f64 * (q as f64 * C[i] + C[i] * C[i] / 2.0);
                block.rows_mut(i * n, n).copy_from(&(&self.b * weight + &j_sum * C[i]));
            }
            let block = &k_inverse * block;
            sum_x += block.rows(2 * n, n);
            x.rows_mut(3 * n * q, 3 * n).copy_from(&block);
        }
        let s = match gu {
            Some(gu) => {
                let s = (gu - &gy * &sum_x).lu();
                if !s.is_invertible() {
                    return Err(singular());
                }
                Some(s)
            }
            None => None,
        };
        Ok(Linearisation { k_inverse, hj, x, gy, s })
    }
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

    /// The predictor is the previous step's cubic continued: for increments from a cubic
    /// `w(s)` with `w(0) = 0` (one state, `p` steps of unit length), it returns the next
    /// interval's increments exactly, to rounding.
    #[test]
    fn the_predictor_continues_a_cubic_exactly() {
        let cubic = |s: f64| 0.3 * s - 1.2 * s * s + 0.7 * s * s * s;
        for p in 1..=3 {
            let e = extrapolation(p);
            // the previous interval's last step runs from s = -1 to 0 (its start at -1)
            let mut last = DVector::zeros(3 * p);
            let at = 3 * (p - 1);
            for i in 0..3 {
                last[at + i] = cubic(-1.0 + C[i]) - cubic(-1.0);
            }
            let mut w = DVector::zeros(3 * p);
            predict(&mut w, Some(&last), &e, 1, p);
            for q in 0..p {
                for i in 0..3 {
                    let want = cubic(q as f64 + C[i]) - cubic(q as f64);
                    assert!((w[3 * q + i] - want).abs() < 1e-12, "p {p} q {q} i {i}: {} against {want}", w[3 * q + i]);
                }
            }
        }
    }
}
