//! Propagation of a discrete linear system `x_{k+1} = phi x_k + gamma_now u_k + gamma_next
//! u_{k+1}` (an exact discretisation, [`crate::discretize`]) one input row at a time: fixed-size
//! kernels for the models' sizes, a dynamic one otherwise, no allocation per sample.

use crate::discretize::Discrete;
use nalgebra::{DVector, SMatrix, SVector};

/// A discrete system `x_{k+1} = phi x_k + gamma_now u_k + gamma_next u_{k+1}` from `x_0 = 0`,
/// fed one input row at a time: [`StateStepper::step`] takes `u_k` and returns `x_k`.
pub trait StateStepper {
    /// Takes input row `k` and returns state `k`.
    fn step(&mut self, input: &[f64]) -> &[f64];
}

/// [`StateStepper`] with fixed-size kernels.
struct FixedStepper<const N: usize, const L: usize> {
    phi: SMatrix<f64, N, N>,
    g0: SMatrix<f64, N, L>,
    g1: SMatrix<f64, N, L>,
    x: SVector<f64, N>,
    now: SVector<f64, L>,
    started: bool,
}

impl<const N: usize, const L: usize> FixedStepper<N, L> {
    fn new(d: &Discrete) -> Self {
        FixedStepper {
            phi: SMatrix::from_column_slice(d.phi.as_slice()),
            g0: SMatrix::from_column_slice(d.gamma_now.as_slice()),
            g1: SMatrix::from_column_slice(d.gamma_next.as_slice()),
            x: SVector::zeros(),
            now: SVector::zeros(),
            started: false,
        }
    }
}

impl<const N: usize, const L: usize> StateStepper for FixedStepper<N, L> {
    fn step(&mut self, input: &[f64]) -> &[f64] {
        let next = SVector::<f64, L>::from_column_slice(input);
        if self.started {
            self.x = self.phi * self.x + self.g0 * self.now + self.g1 * next;
        }
        self.started = true;
        self.now = next;
        self.x.as_slice()
    }
}

/// [`StateStepper`] for any size, buffers allocated once.
struct DynamicStepper<'a> {
    d: &'a Discrete,
    x: DVector<f64>,
    next_x: DVector<f64>,
    now: DVector<f64>,
    started: bool,
}

impl StateStepper for DynamicStepper<'_> {
    fn step(&mut self, input: &[f64]) -> &[f64] {
        let next = nalgebra::DVectorView::from_slice(input, self.now.len());
        if self.started {
            self.next_x.gemv(1.0, &self.d.phi, &self.x, 0.0);
            self.next_x.gemv(1.0, &self.d.gamma_now, &self.now, 1.0);
            self.next_x.gemv(1.0, &self.d.gamma_next, &next, 1.0);
            std::mem::swap(&mut self.x, &mut self.next_x);
        }
        self.started = true;
        self.now.copy_from(&next);
        self.x.as_slice()
    }
}

fn dynamic_stepper(d: &Discrete, width: usize) -> DynamicStepper<'_> {
    let n = d.phi.nrows();
    DynamicStepper { d, x: DVector::zeros(n), next_x: DVector::zeros(n), now: DVector::zeros(width), started: false }
}

/// Calls `$f(stepper, $args..)` with the stepper for `$d` and `$width`: fixed-size kernels for
/// the models' sizes (quarter / half / full car: test models (4, 1), (8, 2), (14, 4); recovery
/// systems (5, 2), (10, 4), (18, 8)), the dynamic one otherwise.
macro_rules! with_stepper {
    ($d:expr, $width:expr, $f:ident($($arg:expr),*)) => {
        match ($d.phi.nrows(), $width) {
            (4, 1) => $f(FixedStepper::<4, 1>::new($d), $($arg),*),
            (8, 2) => $f(FixedStepper::<8, 2>::new($d), $($arg),*),
            (14, 4) => $f(FixedStepper::<14, 4>::new($d), $($arg),*),
            (5, 2) => $f(FixedStepper::<5, 2>::new($d), $($arg),*),
            (10, 4) => $f(FixedStepper::<10, 4>::new($d), $($arg),*),
            (18, 8) => $f(FixedStepper::<18, 8>::new($d), $($arg),*),
            _ => $f(dynamic_stepper($d, $width), $($arg),*),
        }
    };
}

fn boxed<'a, S: StateStepper + 'a>(s: S) -> Box<dyn StateStepper + 'a> {
    Box::new(s)
}

/// The stepper of `discrete` for inputs of `width`, the one [`propagate`] runs.
pub fn state_stepper(discrete: &Discrete, width: usize) -> Box<dyn StateStepper + '_> {
    with_stepper!(discrete, width, boxed())
}

fn drive<S: StateStepper>(mut stepper: S, inputs: &[f64], width: usize, observe: &mut dyn FnMut(usize, &[f64])) {
    for (k, row) in inputs.chunks_exact(width.max(1)).enumerate() {
        observe(k, stepper.step(row));
    }
}

/// Propagates `x_{k+1} = phi x_k + gamma_now u_k + gamma_next u_{k+1}` from `x_0 = 0` over
/// the input rows (row-major, `width` per row), calling `observe(k, x_k)` for each: the steppers
/// of [`state_stepper`], statically dispatched; no allocation inside the loop.
pub fn propagate(discrete: &Discrete, inputs: &[f64], width: usize, mut observe: impl FnMut(usize, &[f64])) {
    with_stepper!(discrete, width, drive(inputs, width, &mut observe))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discretize::discretize;
    use crate::models::HalfCarPitchParams;
    use roadrec_signal::Hold;

    /// The dynamic fallback and the fixed kernels agree (same arithmetic, other order).
    #[test]
    fn dynamic_and_fixed_kernels_agree() {
        let ss = HalfCarPitchParams::default().model().unwrap().state_space();
        let d = discretize(&ss.a, &ss.b, 1.0 / 512.0, Hold::Linear);
        let inputs: Vec<f64> = (0..400).map(|k| (k as f64 * 0.01).sin()).collect();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        propagate(&d, &inputs, 2, |_, x| a.extend_from_slice(x));
        drive(dynamic_stepper(&d, 2), &inputs, 2, &mut |_, x: &[f64]| b.extend_from_slice(x));
        // the boxed stepper a stream runs is propagate's, bit for bit
        let mut boxed = state_stepper(&d, 2);
        for (k, row) in inputs.chunks_exact(2).enumerate() {
            assert_eq!(boxed.step(row), &a[k * 8..(k + 1) * 8]);
        }
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-12 * (1.0 + y.abs()));
        }
    }
}
