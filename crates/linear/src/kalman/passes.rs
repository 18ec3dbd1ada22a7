//! The forward (filter) and backward (smoother) passes, generic over the augmented state's
//! dimension `D` and the sensors' `S`.
//!
//! The small models (the quarter car body-only or with both sensors, with or without bias
//! states: 7 to 9 states, 1 or 2 sensors) run at fixed sizes, whose products the compiler
//! unrolls on the stack. At dynamic sizes nalgebra sends every product above 5x5 through
//! matrixmultiply, whose packing per call cost more than the arithmetic of a 7x7 Riccati
//! step (0.19-0.27 M samples/s on the quarter car, `benches/kalman.rs`). Larger models (the
//! half and full cars, the linearised corners) keep dynamic sizes, where the packing pays.

use super::store::{OwnedSet, Store, cholesky_inverse, symmetrise};
use super::{Augmented, FREEZE, ROAD_STATES, SPEED_BUCKET};
use nalgebra::allocator::Allocator;
use nalgebra::{Const, DMatrix, DefaultAllocator, Dim, Dyn, OMatrix, OVector, U1};
use std::collections::HashMap;
use std::f64::consts::PI;

/// The allocations of the passes at state dimension `D` and sensor count `S`.
pub(super) trait Alloc<D: Dim, S: Dim>:
    Allocator<D, D> + Allocator<D, S> + Allocator<S, D> + Allocator<S, S> + Allocator<D> + Allocator<S>
{
}

impl<D: Dim, S: Dim> Alloc<D, S> for DefaultAllocator where
    DefaultAllocator: Allocator<D, D> + Allocator<D, S> + Allocator<S, D> + Allocator<S, S> + Allocator<D> + Allocator<S>
{
}

/// The model of one sample at the passes' sizes: the exact discretisation of the interval into
/// it at one speed, its measurement matrix and, along a trajectory, the known input.
struct Disc<D: Dim, S: Dim>
where
    DefaultAllocator: Alloc<D, S>,
{
    phi: OMatrix<f64, D, D>,
    /// `Phi^T`, kept so that products with it need no transposed copy per sample.
    phi_t: OMatrix<f64, D, D>,
    q: OMatrix<f64, D, D>,
    h: OMatrix<f64, S, D>,
    h_t: OMatrix<f64, D, S>,
    input: Option<OVector<f64, D>>,
}

/// The models of a pass: one per speed bucket for a fixed model (looked up only when the
/// speed changes); along a trajectory one buffer, refilled from the trajectory's arrays at
/// each sample of either pass.
struct Discs<D: Dim, S: Dim>
where
    DefaultAllocator: Alloc<D, S>,
{
    all: Vec<Disc<D, S>>,
    bucket_of: HashMap<i64, usize>,
    /// The interval's mean speed and its model, last looked up.
    last_speed: (f64, usize),
    /// Along a trajectory: the model of the sample last filled in.
    scratch: Option<Disc<D, S>>,
}

impl<D: Dim, S: Dim> Discs<D, S>
where
    DefaultAllocator: Alloc<D, S>,
{
    fn new(model: &Augmented, d: D, s: S) -> Self {
        let scratch = model.varying.as_ref().map(|_| Disc {
            phi: zeros(d, d),
            phi_t: zeros(d, d),
            q: zeros(d, d),
            h: zeros(s, d),
            h_t: zeros(d, s),
            input: Some(zeros(d, U1)),
        });
        Discs { all: Vec::new(), bucket_of: HashMap::new(), last_speed: (f64::NAN, usize::MAX), scratch }
    }

    /// The model of sample `k` (at `k = 0` its transition is not used), as an index for
    /// [`Discs::get`].
    fn at(&mut self, model: &Augmented, d: D, s: S, k: usize, speed: &[f64]) -> usize {
        if self.scratch.is_some() {
            self.fill(model, k);
            return k;
        }
        let v = if k == 0 { speed[0] } else { 0.5 * (speed[k - 1] + speed[k]) };
        if v != self.last_speed.0 {
            let key = (v.ln() / SPEED_BUCKET).round() as i64;
            let all = &mut self.all;
            let index = *self.bucket_of.entry(key).or_insert_with(|| {
                let exact = model.discretise((key as f64 * SPEED_BUCKET).exp());
                all.push(Disc::new(&exact, &model.h, &model.h_t, d, s));
                all.len() - 1
            });
            self.last_speed = (v, index);
        }
        self.last_speed.1
    }

    fn get(&self, index: usize) -> &Disc<D, S> {
        self.scratch.as_ref().unwrap_or_else(|| &self.all[index])
    }

    /// For the backward pass: the model of `index`, refilled along a trajectory.
    fn fetch(&mut self, model: &Augmented, index: usize) -> &Disc<D, S> {
        self.fill(model, index);
        self.get(index)
    }

    /// Along a trajectory, the scratch model from sample `k`'s arrays: `Q` scaled from unit
    /// road intensity, the biases' walk on its diagonal.
    fn fill(&mut self, model: &Augmented, k: usize) {
        let (Some(varying), Some(disc)) = (&model.varying, &mut self.scratch) else { return };
        let (nn, nl) = (disc.phi.len(), disc.h.len());
        let size = disc.phi.nrows();
        disc.phi.copy_from_slice(&varying.phi[k * nn..(k + 1) * nn]);
        disc.phi_t.copy_from_slice(&varying.phi_t[k * nn..(k + 1) * nn]);
        disc.h.copy_from_slice(&varying.h[k * nl..(k + 1) * nl]);
        disc.h_t.copy_from_slice(&varying.h_t[k * nl..(k + 1) * nl]);
        for (q, unit) in disc.q.iter_mut().zip(&varying.q[k * nn..(k + 1) * nn]) {
            *q = unit * model.road_intensity_m2_per_m;
        }
        let bias = model.n + ROAD_STATES * model.m;
        for i in bias..bias + model.l {
            disc.q[(i, i)] += model.bias_walk * model.bias_walk * model.dt;
        }
        if let Some(input) = &mut disc.input {
            input.copy_from_slice(&varying.input[k * size..(k + 1) * size]);
        }
    }
}

impl<D: Dim, S: Dim> Disc<D, S>
where
    DefaultAllocator: Alloc<D, S>,
{
    fn new(exact: &super::Discretised, h: &DMatrix<f64>, h_t: &DMatrix<f64>, d: D, s: S) -> Self {
        Disc {
            phi: sized(&exact.phi, d, d),
            phi_t: sized(&exact.phi_t, d, d),
            q: sized(&exact.q, d, d),
            h: sized(h, s, d),
            h_t: sized(h_t, d, s),
            input: None,
        }
    }
}

/// What a pass returns.
pub(super) struct Pass {
    /// Innovation log-likelihood (`-inf` if the innovation covariance lost definiteness).
    pub(super) log_likelihood: f64,
    /// Sample after which the gains froze.
    pub(super) frozen_after: Option<usize>,
    /// With smoothing: the roads and their sigma (row-major `samples x roads`) and the biases
    /// at the first sample.
    pub(super) smoothed: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

fn sized<R: Dim, C: Dim>(m: &DMatrix<f64>, r: R, c: C) -> OMatrix<f64, R, C>
where
    DefaultAllocator: Allocator<R, C>,
{
    OMatrix::from_iterator_generic(r, c, m.iter().copied())
}

fn zeros<R: Dim, C: Dim>(r: R, c: C) -> OMatrix<f64, R, C>
where
    DefaultAllocator: Allocator<R, C>,
{
    OMatrix::zeros_generic(r, c)
}

/// Runs `$body` with `$d` and `$s` bound to the dimensions of the state and sensors: fixed
/// for the sizes listed, dynamic otherwise.
macro_rules! with_dims {
    ($size:expr, $sensors:expr, |$d:ident, $s:ident| $body:expr) => {
        match ($size, $sensors) {
            (7, 1) => {
                let ($d, $s) = (Const::<7>, Const::<1>);
                $body
            }
            (7, 2) => {
                let ($d, $s) = (Const::<7>, Const::<2>);
                $body
            }
            (8, 1) => {
                let ($d, $s) = (Const::<8>, Const::<1>);
                $body
            }
            (8, 2) => {
                let ($d, $s) = (Const::<8>, Const::<2>);
                $body
            }
            (9, 2) => {
                let ($d, $s) = (Const::<9>, Const::<2>);
                $body
            }
            (size, sensors) => {
                let ($d, $s) = (Dyn(size), Dyn(sensors));
                $body
            }
        }
    };
}

impl Augmented {
    /// The forward pass over `y` (row-major, `sensors` per sample) at speeds `speed` (one per
    /// sample), and with `smooth` the backward pass.
    pub(super) fn run(&self, y: &[f64], sensors: usize, speed: &[f64], smooth: bool) -> Pass {
        with_dims!(self.size(), sensors, |d, s| self.run_in(d, s, y, speed, smooth))
    }

    pub(super) fn run_in<D: Dim, S: Dim>(&self, d: D, s: S, y: &[f64], speed: &[f64], smooth: bool) -> Pass
    where
        DefaultAllocator: Alloc<D, S>,
    {
        let mut store = Store::default();
        let (log_likelihood, frozen_after, mut discs) = self.filter(d, s, y, speed, smooth.then_some(&mut store));
        let smoothed = (smooth && log_likelihood.is_finite()).then(|| self.smooth(d, s, &store, &mut discs, speed.len()));
        Pass { log_likelihood, frozen_after, smoothed }
    }

    /// Forward pass; returns the innovation log-likelihood, the sample after which the gains
    /// froze and the discretisations, and with `store` what the smoother needs.
    fn filter<D: Dim, S: Dim>(
        &self,
        d: D,
        s: S,
        y: &[f64],
        speed: &[f64],
        mut store: Option<&mut Store>,
    ) -> (f64, Option<usize>, Discs<D, S>)
    where
        DefaultAllocator: Alloc<D, S>,
    {
        let (size, sensors) = (d.value(), s.value());
        let samples = y.len() / sensors;
        let mut discs = Discs::new(self, d, s);
        if let Some(st) = store.as_deref_mut() {
            st.reserve(samples, size, sensors);
        }
        let mut z: OVector<f64, D> = zeros(d, U1);
        let mut zp = z.clone();
        let mut e: OVector<f64, S> = zeros(s, U1);
        let mut weighted = e.clone();
        let mut p: OMatrix<f64, D, D> = sized(&self.prior(speed[0]), d, d);
        let mut pp = p.clone();
        let mut nn: OMatrix<f64, D, D> = zeros(d, d);
        let mut gain: OMatrix<f64, D, S> = zeros(d, s);
        let mut previous_gain = gain.clone();
        let mut pht = gain.clone();
        let mut xht = gain.clone();
        let mut s_mat: OMatrix<f64, S, S> = zeros(s, s);
        let mut s_inv = s_mat.clone();
        let mut log_det_s = 0.0;
        let mut frozen = false;
        let mut frozen_after = None;
        let mut current_disc = usize::MAX;
        let mut log_likelihood = 0.0;
        let constant = sensors as f64 * (2.0 * PI).ln();
        for k in 0..samples {
            let disc_index = discs.at(self, d, s, k, speed);
            let changed = disc_index != current_disc;
            if changed {
                frozen = false;
                current_disc = disc_index;
            }
            let disc = discs.get(disc_index);
            if k > 0 {
                zp.gemv(1.0, &disc.phi, &z, 0.0);
                if let Some(input) = &disc.input {
                    zp += input;
                }
            } else {
                zp.copy_from(&z);
            }
            if !frozen {
                if k > 0 {
                    // P^- = Phi P Phi^T + Q, into preallocated buffers
                    nn.gemm(1.0, &disc.phi, &p, 0.0);
                    pp.copy_from(&disc.q);
                    pp.gemm(1.0, &nn, &disc.phi_t, 1.0);
                    symmetrise(&mut pp);
                }
                pht.gemm(1.0, &pp, &disc.h_t, 0.0);
                s_mat.gemm(1.0, &disc.h, &pht, 0.0);
                for i in 0..sensors {
                    s_mat[(i, i)] += self.r;
                }
                let Some(log_det) = cholesky_inverse(&mut s_mat, &mut s_inv) else {
                    return (f64::NEG_INFINITY, None, discs);
                };
                log_det_s = log_det;
                previous_gain.copy_from(&gain);
                gain.gemm(1.0, &pht, &s_inv, 0.0);
                // Joseph form, L P^- L^T + K R K^T with L = I - K H: symmetric and positive
                // whatever the rounding in the gain; the products with L as rank-l updates
                // (X = L P^- = P^- - K (P^- H^T)^T, X L^T = X - (X H^T) K^T), O(N^2 l)
                nn.copy_from(&pp);
                for j in 0..sensors {
                    nn.ger(-1.0, &gain.column(j), &pht.column(j), 1.0);
                }
                xht.gemm(1.0, &nn, &disc.h_t, 0.0);
                p.copy_from(&nn);
                for j in 0..sensors {
                    p.ger(-1.0, &xht.column(j), &gain.column(j), 1.0);
                    p.ger(self.r, &gain.column(j), &gain.column(j), 1.0);
                }
                symmetrise(&mut p);
                let change = gain.iter().zip(previous_gain.iter()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                if k > 1 && !changed && change <= FREEZE * gain.amax().max(1e-300) {
                    frozen = true;
                    frozen_after = Some(k);
                }
                if let Some(st) = store.as_deref_mut() {
                    st.push_set(pp.as_slice(), s_inv.as_slice(), gain.as_slice(), disc_index);
                }
            }
            e.copy_from_slice(&y[k * sensors..(k + 1) * sensors]);
            e.gemv(-1.0, &disc.h, &zp, 1.0);
            weighted.gemv(1.0, &s_inv, &e, 0.0);
            log_likelihood -= 0.5 * (weighted.dot(&e) + log_det_s + constant);
            z.copy_from(&zp);
            z.gemv(1.0, &gain, &e, 1.0);
            if let Some(st) = store.as_deref_mut() {
                st.predicted.extend_from_slice(zp.as_slice());
                st.innovation.extend_from_slice(e.as_slice());
                st.cov_of.push((st.sets() - 1) as u32);
            }
        }
        (log_likelihood, frozen_after, discs)
    }

    /// Backward pass, the modified Bryson-Frazier form of the RTS smoother (Bierman 1973), which
    /// needs no inverse of `P^-`: with `L_k = I - K_k H`,
    /// `lambda_k = -H^T S_k^-1 e_k + L_k^T lambda~_k`, `Lambda_k = H^T S_k^-1 H + L_k^T Lambda~_k L_k`,
    /// `lambda~_{k-1} = Phi^T lambda_k`, `Lambda~_{k-1} = Phi^T Lambda_k Phi`; smoothed
    /// `z^s_k = z^-_k - P^-_k lambda_k`, `P^s_k = P^-_k - P^-_k Lambda_k P^-_k`. Returns the roads,
    /// their sigma and the biases at the first sample.
    fn smooth<D: Dim, S: Dim>(&self, d: D, s: S, store: &Store, discs: &mut Discs<D, S>, samples: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>)
    where
        DefaultAllocator: Alloc<D, S>,
    {
        let sensors = s.value();
        let (n, m) = (self.n, self.m);
        let mut roads = vec![0.0; samples * m];
        let mut sigma = vec![0.0; samples * m];
        let mut lambda_next: OVector<f64, D> = zeros(d, U1); // lambda~_k
        let mut big_next: OMatrix<f64, D, D> = zeros(d, d); // Lambda~_k
        let mut big = big_next.clone(); // Lambda_k
        let mut next = big_next.clone();
        let mut nn = big_next.clone();
        let mut lk: OMatrix<f64, D, S> = zeros(d, s);
        let mut inner: OMatrix<f64, S, S> = zeros(s, s);
        let mut inner_h: OMatrix<f64, S, D> = zeros(s, d);
        let mut road_column = lambda_next.clone();
        let mut road_variance = vec![0.0; m];
        let mut lambda = lambda_next.clone();
        let mut innovation: OVector<f64, S> = zeros(s, U1);
        let mut weighted = innovation.clone();
        let mut zs = lambda_next.clone();
        let mut first_bias = Vec::new();
        // the covariance set on which the backward recursion has converged
        let mut frozen_on: Option<u32> = None;
        let mut loaded: Option<u32> = None;
        let mut set = OwnedSet { predicted: zeros(d, d), s_inv: zeros(s, s), gain: zeros(d, s), disc: usize::MAX };
        for k in (0..samples).rev() {
            let set_index = store.cov_of[k];
            if loaded != Some(set_index) {
                // the set in owned buffers: a frozen run reuses them sample after sample
                store.load(set_index as usize, &mut set);
                loaded = Some(set_index);
            }
            innovation.copy_from_slice(&store.innovation[k * sensors..(k + 1) * sensors]);
            let disc = discs.fetch(self, set.disc);
            // lambda_k = lambda~ - H^T (S^-1 e + K^T lambda~), which is L^T lambda~ - H^T S^-1 e
            weighted.gemv(1.0, &set.s_inv, &innovation, 0.0);
            weighted.gemv_tr(1.0, &set.gain, &lambda_next, 1.0);
            lambda.copy_from(&lambda_next);
            lambda.gemv_tr(-1.0, &disc.h, &weighted, 1.0);
            if frozen_on != Some(set_index) {
                frozen_on = None;
                // Lambda_k = H^T S^-1 H + L^T Lambda~ L
                //          = Lambda~ - M H - (M H)^T + H^T (S^-1 + K^T M) H, M = Lambda~ K: O(N^2 l)
                lk.gemm(1.0, &big_next, &set.gain, 0.0);
                inner.copy_from(&set.s_inv);
                inner.gemm_tr(1.0, &set.gain, &lk, 1.0);
                inner_h.gemm(1.0, &inner, &disc.h, 0.0);
                nn.gemm(1.0, &lk, &disc.h, 0.0);
                next.copy_from(&big_next);
                next.gemm(1.0, &disc.h_t, &inner_h, 1.0);
                let size = d.value();
                for r in 0..size {
                    for c in 0..size {
                        next[(r, c)] -= nn[(r, c)] + nn[(c, r)];
                    }
                }
                symmetrise(&mut next);
                let same_set = k + 1 < samples && store.cov_of[k + 1] == set_index;
                let change = next.iter().zip(big.iter()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                if same_set && change <= FREEZE * next.amax().max(1e-300) {
                    frozen_on = Some(set_index);
                }
                std::mem::swap(&mut big, &mut next);
                // the roads' variances only: P^s_ii = P^-_ii - P^-_i. Lambda P^-_.i
                for i in 0..m {
                    let column = set.predicted.column(n + i);
                    road_column.gemv(1.0, &big, &column, 0.0);
                    road_variance[i] = set.predicted[(n + i, n + i)] - column.dot(&road_column);
                }
            }
            zs.copy_from_slice(&store.predicted[k * d.value()..(k + 1) * d.value()]);
            zs.gemv(-1.0, &set.predicted, &lambda, 1.0);
            for i in 0..m {
                roads[k * m + i] = zs[n + i];
                sigma[k * m + i] = road_variance[i].max(0.0).sqrt();
            }
            if k == 0 {
                first_bias = (0..self.l).map(|i| zs[n + ROAD_STATES * m + i]).collect();
                break;
            }
            lambda_next.gemv(1.0, &disc.phi_t, &lambda, 0.0);
            if frozen_on.is_none() {
                nn.gemm(1.0, &big, &disc.phi, 0.0);
                big_next.gemm(1.0, &disc.phi_t, &nn, 0.0);
            }
        }
        (roads, sigma, first_bias)
    }
}
