//! What the forward pass keeps for the smoother, and the allocation-free linear algebra of the
//! covariance recursions.

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, Matrix, OMatrix, StorageMut};

/// A covariance set copied out of the arenas, at the passes' sizes.
pub(super) struct OwnedSet<D: Dim, S: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D, S> + Allocator<S, S>,
{
    /// Predicted covariance `P^-_k`.
    pub(super) predicted: OMatrix<f64, D, D>,
    /// `S_k^-1`, the inverse innovation covariance.
    pub(super) s_inv: OMatrix<f64, S, S>,
    /// The gain `K_k`.
    pub(super) gain: OMatrix<f64, D, S>,
    /// Index of the discretisation that predicted this sample (`usize::MAX` for the first).
    pub(super) disc: usize,
}

/// `S^-1` into `inverse` through the Cholesky factor of `s` (overwritten by it), without
/// allocating; returns `ln det S`, `None` when `S` is not positive definite.
pub(super) fn cholesky_inverse<R: Dim, A: StorageMut<f64, R, R>, B: StorageMut<f64, R, R>>(
    s: &mut Matrix<f64, R, R, A>,
    inverse: &mut Matrix<f64, R, R, B>,
) -> Option<f64> {
    let l = s.nrows();
    let mut log_det = 0.0;
    for j in 0..l {
        let mut d = s[(j, j)];
        for k in 0..j {
            d -= s[(j, k)] * s[(j, k)];
        }
        if !(d > 0.0) {
            return None;
        }
        let d = d.sqrt();
        s[(j, j)] = d;
        log_det += 2.0 * d.ln();
        for i in j + 1..l {
            let mut v = s[(i, j)];
            for k in 0..j {
                v -= s[(i, k)] * s[(j, k)];
            }
            s[(i, j)] = v / d;
        }
    }
    // columns of S^-1: solve L L^T x = e_c
    for c in 0..l {
        for i in 0..l {
            let mut v = if i == c { 1.0 } else { 0.0 };
            for k in 0..i {
                v -= s[(i, k)] * inverse[(k, c)];
            }
            inverse[(i, c)] = v / s[(i, i)];
        }
        for i in (0..l).rev() {
            let mut v = inverse[(i, c)];
            for k in i + 1..l {
                v -= s[(k, i)] * inverse[(k, c)];
            }
            inverse[(i, c)] = v / s[(i, i)];
        }
    }
    Some(log_det)
}

/// `M = (M + M^T) / 2` in place.
pub(super) fn symmetrise<R: Dim, A: StorageMut<f64, R, R>>(m: &mut Matrix<f64, R, R, A>) {
    for r in 0..m.nrows() {
        for c in r + 1..m.ncols() {
            let v = 0.5 * (m[(r, c)] + m[(c, r)]);
            m[(r, c)] = v;
            m[(c, r)] = v;
        }
    }
}

/// What the forward pass keeps for the smoother: per sample the predicted state, the
/// innovation and which covariance set applies.
/// The covariance sets live in flat arenas (column-major blocks, one per set): no allocation
/// per sample beyond the arenas' amortised growth.
#[derive(Default)]
pub(super) struct Store {
    pub(super) predicted: Vec<f64>,
    pub(super) innovation: Vec<f64>,
    pub(super) cov_of: Vec<u32>,
    pub(super) set_predicted: Vec<f64>,
    pub(super) set_s_inv: Vec<f64>,
    pub(super) set_gain: Vec<f64>,
    pub(super) set_disc: Vec<usize>,
}

impl Store {
    /// Room for `samples` samples and as many covariance sets (the most a pass can push: one
    /// per sample until the gains freeze), so that the arenas never move while they grow.
    pub(super) fn reserve(&mut self, samples: usize, size: usize, sensors: usize) {
        self.predicted.reserve(samples * size);
        self.innovation.reserve(samples * sensors);
        self.cov_of.reserve(samples);
        self.set_predicted.reserve(samples * size * size);
        self.set_s_inv.reserve(samples * sensors * sensors);
        self.set_gain.reserve(samples * size * sensors);
        self.set_disc.reserve(samples);
    }

    pub(super) fn push_set(&mut self, predicted: &[f64], s_inv: &[f64], gain: &[f64], disc: usize) {
        self.set_predicted.extend_from_slice(predicted);
        self.set_s_inv.extend_from_slice(s_inv);
        self.set_gain.extend_from_slice(gain);
        self.set_disc.push(disc);
    }

    pub(super) fn sets(&self) -> usize {
        self.set_disc.len()
    }

    /// Copies set `index` into `set`'s buffers.
    pub(super) fn load<D: Dim, S: Dim>(&self, index: usize, set: &mut OwnedSet<D, S>)
    where
        DefaultAllocator: Allocator<D, D> + Allocator<D, S> + Allocator<S, S>,
    {
        let (nn, nl, ll) = (set.predicted.len(), set.gain.len(), set.s_inv.len());
        set.predicted.copy_from_slice(&self.set_predicted[index * nn..(index + 1) * nn]);
        set.s_inv.copy_from_slice(&self.set_s_inv[index * ll..(index + 1) * ll]);
        set.gain.copy_from_slice(&self.set_gain[index * nl..(index + 1) * nl]);
        set.disc = self.set_disc[index];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use rand_chacha::ChaCha8Rng;
    use rand_core::SeedableRng;

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        rand_distr::Distribution::sample(&rand_distr::StandardNormal, rng)
    }

    /// The allocation-free Cholesky inverse agrees with nalgebra's on a random SPD matrix
    /// (to 1e-12 relative: both are backward stable on this well-conditioned matrix).
    #[test]
    fn cholesky_inverse_matches_nalgebra() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let a = DMatrix::from_fn(5, 5, |_, _| normal(&mut rng));
        let spd = &a * a.transpose() + DMatrix::<f64>::identity(5, 5);
        let mut s = spd.clone();
        let mut inverse = DMatrix::zeros(5, 5);
        let log_det = cholesky_inverse(&mut s, &mut inverse).unwrap();
        let reference = spd.clone().cholesky().unwrap();
        assert!((&inverse - reference.inverse()).amax() <= 1e-12 * inverse.amax());
        assert!((log_det - spd.determinant().ln()).abs() < 1e-12 * log_det.abs().max(1.0));
        let mut not_positive = -DMatrix::<f64>::identity(2, 2);
        assert!(cholesky_inverse(&mut not_positive, &mut DMatrix::zeros(2, 2)).is_none());
    }
}
