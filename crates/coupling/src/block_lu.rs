//! A dense LU linear solver for diffsol that factorises a block lower-triangular iteration
//! matrix block by block.
//!
//! The co-simulation's state is `[x_test, x_recovery, u]`, and the test model does not see the
//! recovery model or the controller: the top-right block of the Newton matrix `M - c J` is
//! exactly zero (a Jacobian column of a recovery state leaves every test row untouched, bit for
//! bit). Factorising the two diagonal blocks (65 and 66 states for a MacPherson pair) costs a
//! quarter of one 131-state LU and a solve half of one; of the second block's rows only the
//! controller's sees the test model, so the forward substitution updates that one row from
//! the first block (a third of the solve's work saved again). The blocks are found from the matrix
//! itself at every factorisation: the finest partition into leading diagonal blocks, in the
//! given order, whose rows have no entry to the right of their block. A matrix without such
//! structure is one block.
//!
//! Pivots: a row that dominates the rest of its active row, `|a_ii| > sum_{j>i} |a_ij|`, is
//! its own pivot; any other takes partial pivoting. Eliminating a dominant row cannot grow the
//! 1-norm of any other active row (row `r` loses `|a_ri|` and gains at most
//! `|a_ri| / |a_ii| sum_{j>i} |a_ij| < |a_ri|`), and `|L| |U|` stays within `|A|` in its column,
//! so the choice is as stable as partial pivoting; what it keeps is sparsity. The multibody
//! Newton matrix's pose rows (`p' = v`, `q' = 1/2 [0, omega] q`: 1 on the diagonal, entries of
//! order `h` elsewhere) are such rows, while partial pivoting swapped in a dense twist row
//! (stiff bushings put `h k / m` of 10-100 in the pose columns) and filled the factor: with them
//! as pivots the pose columns cost a few column updates each, and the dense work is the twists'.
//! The elimination keeps, per column of `U`, the runs of rows it wrote, so the back
//! substitution skips a twist column's zero pose rows; a dominant row's entries come from its
//! dominance test, so it is scanned once.

use diffsol::{
    Context, LaError, LaLinearOp as LinearOp, Matrix, MatrixCommon, NalgebraContext, NalgebraMat, NalgebraVec, Vector, VectorCommon,
};
use diffsol_la::LinearSolver;

/// Whether row `i` of the active columns `i..e` dominates itself, `|a_ii| > sum_{j>i} |a_ij|`
/// (stopping as soon as it does not), with the columns of its non-zero entries right of the
/// diagonal into `entries` (complete where it dominates).
fn dominates(a: &[f64], n: usize, i: usize, e: usize, entries: &mut Vec<usize>) -> bool {
    entries.clear();
    let diagonal = a[i * n + i].abs();
    let mut rest = 0.0;
    for c in i + 1..e {
        let x = a[c * n + i];
        if x != 0.0 {
            entries.push(c);
            rest += x.abs();
            if rest >= diagonal {
                return false;
            }
        }
    }
    diagonal > 0.0
}

/// The index of the first non-zero entry of `column` (its length if none), eight entries at a
/// time: the recovery model's columns of a pair start with the test model's 65 zeros, and
/// one test per entry was a tenth of the factorisation.
fn first_non_zero(column: &[f64]) -> usize {
    let mut chunks = column.chunks_exact(8);
    let mut at = 0;
    for chunk in &mut chunks {
        // the bits without the sign: zero for 0.0 and -0.0 alone
        if chunk.iter().fold(0u64, |any, x| any | (x.to_bits() << 1)) != 0 {
            break;
        }
        at += 8;
    }
    at + column[at..].iter().position(|x| *x != 0.0).unwrap_or(column.len() - at)
}

/// Block-by-block partial-pivoting LU (see the module documentation).
#[derive(Default)]
pub struct BlockTriangularLu {
    /// The iteration matrix; diagonal blocks overwritten by their `L` (unit diagonal) and `U`.
    a: Option<NalgebraMat<f64>>,
    /// Block boundaries `0 = b_0 < b_1 < ... < b_k = n`.
    bounds: Vec<usize>,
    /// Row swaps `(i, p)` per block, in the order applied (indices into the whole matrix).
    swaps: Vec<(usize, usize)>,
    /// A zero pivot was met: solves fail.
    singular: bool,
    /// The first row with a non-zero entry in each column, then its minimum over the columns
    /// from there to the right (scratch of `factor`).
    first: Vec<usize>,
    /// The rows of each block with an entry left of it (the pair's controller row: the recovery
    /// model's own rows do not see the test model), block `w`'s at
    /// `coupled[coupled_start[w - 1]..coupled_start[w]]`; the forward substitution updates only
    /// these.
    coupled: Vec<usize>,
    coupled_start: Vec<usize>,
    /// The runs of non-zero entries of each column's `U` above the diagonal, `[from, to)` rows,
    /// found as the elimination meets them. The back substitution runs over these alone: a
    /// multibody pair's pose rows reach only their own group's columns, so a dense loop over
    /// a twist column's pose rows is mostly zeros.
    upper_runs: Vec<Vec<(usize, usize)>>,
    /// The columns of the pivot row's non-zero entries right of the diagonal, where the row is
    /// its own pivot (scratch of `factor`: found by the dominance test, used by the update).
    row_entries: Vec<usize>,
}

/// Zeros that a run of non-zero entries bridges: a loop over a few zeros costs less than a
/// new run.
const RUN_GAP: usize = 4;

impl BlockTriangularLu {
    /// The diagonal blocks of the last factorisation, as `[start, end)` ranges.
    pub fn blocks(&self) -> Vec<(usize, usize)> {
        self.bounds.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Finds the blocks of the column-major `n x n` matrix `a` and factorises their diagonal
    /// blocks in place.
    fn factor(&mut self, a: &mut [f64], n: usize) {
        // a block ends after row k when no column right of k has an entry in rows 0..=k: the
        // first non-zero row of every column, scanned from the top (a dense column stops at
        // once), and its minimum over the columns right of k
        let first = &mut self.first;
        first.clear();
        first.extend((0..n).map(|c| first_non_zero(&a[c * n..(c + 1) * n])));
        for c in (0..n.saturating_sub(1)).rev() {
            first[c] = first[c].min(first[c + 1]);
        }
        self.bounds.clear();
        self.bounds.push(0);
        for k in 0..n {
            if k + 1 == n || first[k + 1] > k {
                self.bounds.push(k + 1);
            }
        }
        self.coupled.clear();
        self.coupled_start.clear();
        self.coupled_start.push(0);
        for w in 1..self.bounds.len() {
            let (s, e) = (self.bounds[w - 1], self.bounds[w]);
            self.coupled.extend((s..e).filter(|&r| (0..s).any(|c| a[c * n + r] != 0.0)));
            self.coupled_start.push(self.coupled.len());
        }
        self.swaps.clear();
        self.singular = false;
        self.upper_runs.resize_with(n, Vec::new);
        self.upper_runs.iter_mut().for_each(Vec::clear);
        for w in 1..self.bounds.len() {
            let (s, e) = (self.bounds[w - 1], self.bounds[w]);
            for i in s..e {
                let dominant = dominates(a, n, i, e, &mut self.row_entries);
                let p = if dominant {
                    i
                } else {
                    let mut p = i;
                    for r in i + 1..e {
                        if a[i * n + r].abs() > a[i * n + p].abs() {
                            p = r;
                        }
                    }
                    p
                };
                let pivot = a[i * n + p];
                if pivot == 0.0 || !pivot.is_finite() {
                    self.singular = true;
                    return;
                }
                if p != i {
                    self.swaps.push((i, p));
                    for c in s..e {
                        a.swap(c * n + i, c * n + p);
                    }
                }
                let inverse = 1.0 / pivot;
                for x in &mut a[i * n + i + 1..i * n + e] {
                    *x *= inverse;
                }
                // the pivot row's entries: as the dominance test found them, or (a swapped-in
                // row) scanned
                if !dominant {
                    self.row_entries.clear();
                    self.row_entries.extend((i + 1..e).filter(|&c| a[c * n + i] != 0.0));
                }
                for &c in &self.row_entries {
                    let f = a[c * n + i];
                    let runs = &mut self.upper_runs[c];
                    match runs.last_mut() {
                        Some(run) if run.1 + RUN_GAP >= i => run.1 = i + 1,
                        _ => runs.push((i, i + 1)),
                    }
                    let (left, right) = a.split_at_mut(c * n);
                    let l = &left[i * n + i + 1..i * n + e];
                    for (x, m) in right[i + 1..e].iter_mut().zip(l) {
                        *x -= f * m;
                    }
                }
            }
        }
    }

    /// Solves `A x = b` in place: block forward substitution.
    fn solve_slice(&self, a: &[f64], n: usize, x: &mut [f64]) {
        let mut swaps = self.swaps.iter().peekable();
        for w in 1..self.bounds.len() {
            let (s, e) = (self.bounds[w - 1], self.bounds[w]);
            // x_b -= A[b, <s] x_<s  (original row order), over the rows that have such entries
            for &r in &self.coupled[self.coupled_start[w - 1]..self.coupled_start[w]] {
                let mut dot = 0.0;
                for c in 0..s {
                    dot += a[c * n + r] * x[c];
                }
                x[r] -= dot;
            }
            while let Some(&&(i, p)) = swaps.peek() {
                if i >= e {
                    break;
                }
                x.swap(i, p);
                swaps.next();
            }
            // L (unit diagonal), column-oriented
            for c in s..e {
                let xc = x[c];
                if xc != 0.0 {
                    for (r, m) in (c + 1..e).zip(&a[c * n + c + 1..c * n + e]) {
                        x[r] -= m * xc;
                    }
                }
            }
            // U, column-oriented, over each column's runs
            for c in (s..e).rev() {
                x[c] /= a[c * n + c];
                let xc = x[c];
                if xc != 0.0 {
                    for &(from, to) in &self.upper_runs[c] {
                        for (y, m) in x[from..to].iter_mut().zip(&a[c * n + from..c * n + to]) {
                            *y -= m * xc;
                        }
                    }
                }
            }
        }
    }

    /// Solves `A^T x = b` in place: block backward substitution.
    fn solve_transpose_slice(&self, a: &[f64], n: usize, x: &mut [f64]) {
        for w in (1..self.bounds.len()).rev() {
            let (s, e) = (self.bounds[w - 1], self.bounds[w]);
            // x_b -= A[>=e, b]^T x_>=e
            for c in s..e {
                let dot: f64 = a[c * n + e..c * n + n].iter().zip(&x[e..n]).map(|(m, y)| m * y).sum();
                x[c] -= dot;
            }
            // U^T z = y (forward)
            for c in s..e {
                let dot: f64 = a[c * n + s..c * n + c].iter().zip(&x[s..c]).map(|(m, y)| m * y).sum();
                x[c] = (x[c] - dot) / a[c * n + c];
            }
            // L^T w = z (backward, unit diagonal)
            for c in (s..e).rev() {
                let dot: f64 = a[c * n + c + 1..c * n + e].iter().zip(&x[c + 1..e]).map(|(m, y)| m * y).sum();
                x[c] -= dot;
            }
            for &(i, p) in self.swaps.iter().rev().filter(|(i, _)| (s..e).contains(i)) {
                x.swap(i, p);
            }
        }
    }

    fn checked(&self, b: &NalgebraVec<f64>) -> Result<(&NalgebraMat<f64>, usize), LaError> {
        let a = self.a.as_ref().ok_or_else(|| LaError::Other("block LU: not factorised".into()))?;
        let n = a.inner().nrows();
        if self.singular {
            return Err(LaError::Other("block LU: singular iteration matrix (zero pivot)".into()));
        }
        if b.len() != n || b.inner().ncols() != 1 {
            return Err(LaError::Other(format!("block LU: a right-hand side of {} for {n} states", b.len())));
        }
        Ok((a, n))
    }
}

impl LinearSolver<NalgebraMat<f64>> for BlockTriangularLu {
    fn set_linearisation<C: LinearOp<T = f64, V = NalgebraVec<f64>, M = NalgebraMat<f64>, C = NalgebraContext>>(&mut self, op: &C) {
        let mut a = self.a.take().expect("block LU: set_sparsity comes first");
        op.matrix_inplace(&mut a);
        let n = a.inner().nrows();
        self.factor(a.inner_mut().as_mut_slice(), n);
        self.a = Some(a);
    }

    fn set_sparsity<C: LinearOp<T = f64, V = NalgebraVec<f64>, M = NalgebraMat<f64>, C = NalgebraContext>>(&mut self, op: &C) {
        assert_eq!(op.context().nbatch(), 1, "block LU: one system, not a batch");
        self.a = Some(NalgebraMat::new_from_sparsity(op.nrows(), op.ncols(), op.sparsity(), *op.context()));
    }

    fn solve_in_place(&self, b: &mut NalgebraVec<f64>) -> Result<(), LaError> {
        let (a, n) = self.checked(b)?;
        self.solve_slice(a.inner().as_slice(), n, b.inner_mut().as_mut_slice());
        Ok(())
    }

    fn solve_transpose_in_place(&self, b: &mut NalgebraVec<f64>) -> Result<(), LaError> {
        let (a, n) = self.checked(b)?;
        self.solve_transpose_slice(a.inner().as_slice(), n, b.inner_mut().as_mut_slice());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// A deterministic pseudo-random matrix with zero blocks above the diagonal blocks `sizes`
    /// and, when `zero_pivot_start`, a leading zero entry that forces a row swap.
    fn structured(sizes: &[usize], seed: u64) -> DMatrix<f64> {
        let n: usize = sizes.iter().sum();
        let mut state = seed;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut a = DMatrix::from_fn(n, n, |_, _| next());
        let mut start = 0;
        for &size in sizes {
            for r in start..start + size {
                for c in start + size..n {
                    a[(r, c)] = 0.0;
                }
            }
            start += size;
        }
        a[(0, 0)] = 0.0;
        a
    }

    fn solve(a: &DMatrix<f64>, b: &DVector<f64>, transpose: bool) -> (DVector<f64>, Vec<(usize, usize)>) {
        let mut lu = BlockTriangularLu::default();
        let n = a.nrows();
        let mut factored = a.clone();
        lu.factor(factored.as_mut_slice(), n);
        assert!(!lu.singular);
        let mut x = b.clone();
        if transpose {
            lu.solve_transpose_slice(factored.as_slice(), n, x.as_mut_slice());
        } else {
            lu.solve_slice(factored.as_slice(), n, x.as_mut_slice());
        }
        (x, lu.blocks())
    }

    /// Block and plain solves agree with nalgebra's LU to rounding (1e-10 relative: these
    /// random matrices have condition numbers of 1e2 to 1e4), and the blocks found are the ones
    /// built in.
    #[test]
    fn block_solves_match_a_dense_lu_and_find_the_blocks() {
        for (sizes, seed) in [(vec![7usize], 1u64), (vec![5, 6], 2), (vec![3, 1, 4, 2], 3), (vec![65, 66], 4)] {
            let a = structured(&sizes, seed);
            let n = a.nrows();
            let b = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin());
            let reference = a.clone().lu().solve(&b).unwrap();
            let reference_t = a.transpose().lu().solve(&b).unwrap();
            let (x, blocks) = solve(&a, &b, false);
            let (xt, _) = solve(&a, &b, true);
            let scale = reference.amax().max(reference_t.amax());
            assert!((&x - &reference).amax() <= 1e-10 * scale, "{sizes:?}: {}", (&x - &reference).amax());
            assert!((&xt - &reference_t).amax() <= 1e-10 * scale, "{sizes:?} transposed: {}", (&xt - &reference_t).amax());
            let mut expected = Vec::new();
            let mut start = 0;
            for s in &sizes {
                expected.push((start, start + s));
                start += s;
            }
            assert_eq!(blocks, expected);
        }
    }

    /// A multibody-like Newton matrix `I - c J` (pose rows: 1 on the diagonal, `-c` to their
    /// twist and small pose couplings; twist rows dense with pose-column entries up to 300): the
    /// solves match nalgebra's LU to 1e-10 of the solution, and no pose row is swapped.
    #[test]
    fn dominant_pose_rows_are_their_own_pivots() {
        let (poses, twists) = (35, 30);
        let n = poses + twists;
        let random = structured(&[n], 9);
        let c = 1.6e-4;
        let a = DMatrix::from_fn(n, n, |r, k| {
            let diagonal = if r == k { 1.0 } else { 0.0 };
            if r < poses {
                // p' = v (its twist), q' = 1/2 [0, omega] q: within its group of 7 and to its twist
                let twist = poses + (r % twists);
                let group = r / 7 == k / 7 && k < poses;
                diagonal
                    - if k == twist {
                        c
                    } else if group {
                        c * random[(r, k)]
                    } else {
                        0.0
                    }
            } else {
                diagonal - c * 2e6 * random[(r, k)]
            }
        });
        let b = DVector::from_fn(n, |i, _| (i as f64 * 0.37).cos());
        let reference = a.clone().lu().solve(&b).unwrap();
        let (x, _) = solve(&a, &b, false);
        assert!((&x - &reference).amax() <= 1e-10 * reference.amax(), "{}", (&x - &reference).amax());
        let reference_t = a.transpose().lu().solve(&b).unwrap();
        let (xt, _) = solve(&a, &b, true);
        assert!((&xt - &reference_t).amax() <= 1e-10 * reference_t.amax(), "{}", (&xt - &reference_t).amax());
        let mut lu = BlockTriangularLu::default();
        let mut f = a.clone();
        lu.factor(f.as_mut_slice(), n);
        assert!(lu.swaps.iter().all(|&(i, _)| i >= poses), "pose rows swapped: {:?}", lu.swaps);
        // the back substitution skips the twist columns' zero pose rows: the runs cover every
        // non-zero entry of U (the solve above matches) and under a third of the pose rows
        let covered: usize = (poses..n).flat_map(|c| lu.upper_runs[c].iter().map(|&(from, to)| to.min(poses).saturating_sub(from))).sum();
        assert!(3 * covered < poses * twists, "{covered} of {} pose entries covered", poses * twists);
    }

    /// The pair's shape: of the second block's rows only the last (the controller's) sees the
    /// first block. The forward substitution updates that row alone and still matches
    /// nalgebra's LU to 1e-10 of the solution.
    #[test]
    fn only_the_coupled_rows_see_the_blocks_before_them() {
        let mut a = structured(&[5, 6], 5);
        for r in 5..10 {
            for c in 0..5 {
                a[(r, c)] = 0.0;
            }
        }
        let b = DVector::from_fn(11, |i, _| (i as f64 * 0.61).sin());
        let reference = a.clone().lu().solve(&b).unwrap();
        let (x, blocks) = solve(&a, &b, false);
        assert_eq!(blocks, vec![(0, 5), (5, 11)]);
        assert!((&x - &reference).amax() <= 1e-10 * reference.amax(), "{}", (&x - &reference).amax());
        let mut lu = BlockTriangularLu::default();
        let mut f = a.clone();
        lu.factor(f.as_mut_slice(), 11);
        assert_eq!((lu.coupled.as_slice(), lu.coupled_start.as_slice()), (&[10usize][..], &[0usize, 0, 1][..]));
    }

    /// A zero pivot makes the solve an error, not a NaN.
    #[test]
    fn singular_matrix_is_reported() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 2.0, 0.0]);
        let mut lu = BlockTriangularLu::default();
        let mut f = a.clone();
        lu.factor(f.as_mut_slice(), 2);
        assert!(lu.singular);
    }
}
