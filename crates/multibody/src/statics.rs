//! Static equilibrium, prescribed-travel kinematics and linearisation about a configuration.
//!
//! Equilibrium solves `f(q) + J(q)^T lambda = 0`, `Phi(q) = target` by Newton's method on
//! `(delta, lambda)` with the tangent stiffness `-d(f + J^T lambda)/d delta` by central
//! differences (step [`FD_STEP`]) and the analytic `J`; redundant constraints are handled by a
//! least-squares (SVD) solve. Convergence: `|Phi - target| <= 1e-12` m and
//! `|f + J^T lambda| <= 1e-9 (1 + total weight)` N.
//!
//! Linearisation: with `N` an orthonormal basis of the null space of `J` at equilibrium, the
//! reduced `M = N^T M N`, `K = N^T K_t N`, `C = N^T C_t N` (`K_t` includes the stiffness of
//! the constraint forces of a preloaded linkage, `-d(J^T lambda)/dq`), and the state matrix
//! `[[0, I], [-M^-1 K, -M^-1 C]]` gives the modes.

use crate::constraints::Row;
use crate::forces::{Inputs, applied_into};
use crate::mechanism::{Attachment, Configuration, Mechanism};
use nalgebra::{DMatrix, DVector, Vector3};

/// Central-difference step for tangent stiffness and damping, m or rad (m/s, rad/s).
pub const FD_STEP: f64 = 1e-6;

/// Why a static solve failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SolveError {
    /// Newton did not converge.
    #[error(
        "static solve did not converge after {iterations} iterations: force residual {force_residual_n:.3e} N, constraint residual {constraint_residual:.3e}"
    )]
    NotConverged {
        /// Iterations made.
        iterations: usize,
        /// Final force residual, N.
        force_residual_n: f64,
        /// Final constraint residual.
        constraint_residual: f64,
    },
    /// The Newton matrix is singular and its least-squares solve failed too (the SVD did not
    /// converge within its iteration cap, or the matrix is not finite): the mechanism is
    /// probably not fully constrained (a joint or bushing missing).
    #[error(
        "static solve, Newton iteration {iteration}: the {size}x{size} Newton matrix is singular and its least-squares solve failed (a joint or bushing missing, so a body is free?)"
    )]
    SingularNewton {
        /// Newton iteration.
        iteration: usize,
        /// Rows of the Newton matrix.
        size: usize,
    },
    /// The equations are no longer finite: Newton left the range where the model is defined.
    #[error(
        "static solve, Newton iteration {iteration}: the equations are no longer finite (the configuration left the model's range: a body far from its design position, or a body held by nothing stiff?)"
    )]
    NotFinite {
        /// Newton iteration.
        iteration: usize,
    },
    /// The constraint Jacobian's SVD did not converge (non-finite entries?).
    #[error("linearisation: the SVD of the {rows}x{cols} constraint Jacobian did not converge")]
    JacobianSvd {
        /// Constraint rows.
        rows: usize,
        /// Coordinates.
        cols: usize,
    },
    /// The mass matrix reduced to the free motions is singular.
    #[error("linearisation: the {dof}x{dof} reduced mass matrix is singular (a massless body that moves?)")]
    SingularMass {
        /// Degrees of freedom.
        dof: usize,
    },
}
use roadrec_linear::modal::MAX_ITERATIONS as SVD_MAX_ITERATIONS;

/// A converged static solve.
#[derive(Debug, Clone)]
pub struct Solution {
    /// The configuration.
    pub configuration: Configuration,
    /// Constraint multipliers (one per row, extra rows last).
    pub multipliers: Vec<f64>,
    /// Newton iterations.
    pub iterations: usize,
    /// Final force residual, N.
    pub force_residual_n: f64,
}

/// A static problem: which groups are held at design, extra constraint rows with targets.
#[derive(Debug, Clone, Default)]
pub struct Problem {
    /// Inputs to the force evaluation.
    pub inputs: Inputs,
    /// Groups held fixed (their coordinates removed).
    pub held: Vec<usize>,
    /// Extra rows and the values they must take.
    pub extra: Vec<(Row, f64)>,
}

struct Layout {
    free: Vec<usize>,
}

impl Layout {
    fn new(m: &Mechanism, held: &[usize]) -> Self {
        Layout { free: (0..6 * m.moving()).filter(|c| !held.contains(&(c / 6 + 1))).collect() }
    }
}

fn residual(
    m: &Mechanism,
    p: &Problem,
    layout: &Layout,
    c: &Configuration,
    lambda: &[f64],
    zero_velocity: &[f64],
    scratch: &mut Vec<f64>,
) -> (DVector<f64>, DVector<f64>, DMatrix<f64>) {
    applied_into(m, c, zero_velocity, &p.inputs, scratch);
    let rows = m.rows.len() + p.extra.len();
    let mut j = DMatrix::zeros(rows, 6 * m.moving());
    let mut phi = DVector::zeros(rows);
    for (k, (row, _)) in m.rows.iter().enumerate() {
        row.gradient_into(c, &mut j, k);
        phi[k] = row.value(c);
    }
    for (k, (row, target)) in p.extra.iter().enumerate() {
        row.gradient_into(c, &mut j, m.rows.len() + k);
        phi[m.rows.len() + k] = row.value(c) - target;
    }
    let j_free = j.select_columns(layout.free.iter());
    let mut r = DVector::from_iterator(layout.free.len(), layout.free.iter().map(|&k| scratch[k]));
    r += j_free.transpose() * DVector::from_column_slice(lambda);
    (r, phi, j_free)
}

fn expand(layout: &Layout, m: &Mechanism, delta_free: &[f64]) -> Vec<f64> {
    let mut delta = vec![0.0; 6 * m.moving()];
    for (k, &c) in layout.free.iter().enumerate() {
        delta[c] = delta_free[k];
    }
    delta
}

/// Solves a static problem from `start`.
///
/// # Errors
/// [`SolveError::NotConverged`] after 60 Newton iterations.
pub fn solve(m: &Mechanism, p: &Problem, start: &Configuration) -> Result<Solution, SolveError> {
    let layout = Layout::new(m, &p.held);
    let n = layout.free.len();
    let rows = m.rows.len() + p.extra.len();
    let zero = vec![0.0; 6 * m.moving()];
    let mut scratch = Vec::new();
    let weight: f64 = m.groups.iter().map(|g| g.mass_kg * m.gravity_mps2.norm()).sum();
    let force_tolerance = 1e-9 * (1.0 + weight);
    let mut c = start.clone();
    let mut lambda = vec![0.0; rows];
    let (mut force_residual, mut constraint_residual) = (f64::INFINITY, f64::INFINITY);
    for iteration in 0..60 {
        let (r, phi, j) = residual(m, p, &layout, &c, &lambda, &zero, &mut scratch);
        force_residual = r.amax();
        constraint_residual = phi.amax();
        if force_residual <= force_tolerance && constraint_residual <= 1e-12 {
            return Ok(Solution { configuration: c, multipliers: lambda, iterations: iteration, force_residual_n: force_residual });
        }
        // tangent of r by central differences, lambda fixed
        let mut k = DMatrix::zeros(n, n);
        for col in 0..n {
            let mut d = vec![0.0; n];
            d[col] = FD_STEP;
            let (rp, _, _) = residual(m, p, &layout, &c.perturbed(&expand(&layout, m, &d)), &lambda, &zero, &mut scratch);
            d[col] = -FD_STEP;
            let (rm, _, _) = residual(m, p, &layout, &c.perturbed(&expand(&layout, m, &d)), &lambda, &zero, &mut scratch);
            k.set_column(col, &((rp - rm) / (2.0 * FD_STEP)));
        }
        // rows that no free coordinate moves (a held group's own rows) would make the matrix
        // singular: they are left out of the step, their multipliers unchanged
        let active: Vec<usize> = (0..rows).filter(|&row| j.row(row).iter().any(|v| *v != 0.0)).collect();
        let j = j.select_rows(active.iter());
        let size = n + active.len();
        let mut a = DMatrix::zeros(size, size);
        a.view_mut((0, 0), (n, n)).copy_from(&k);
        a.view_mut((0, n), (n, active.len())).copy_from(&j.transpose());
        a.view_mut((n, 0), (active.len(), n)).copy_from(&j);
        let mut b = DVector::zeros(size);
        b.rows_mut(0, n).copy_from(&(-&r));
        for (i, &row) in active.iter().enumerate() {
            b[n + i] = -phi[row];
        }
        // nalgebra's SVD solve panics on a NaN singular value
        if !(a.iter().all(|v| v.is_finite()) && b.iter().all(|v| v.is_finite())) {
            return Err(SolveError::NotFinite { iteration });
        }
        let step = match a.clone().lu().solve(&b) {
            Some(s) if s.iter().all(|v| v.is_finite()) => s,
            _ => a
                .try_svd_unordered(true, true, f64::EPSILON, SVD_MAX_ITERATIONS)
                .and_then(|svd| svd.solve(&b, 1e-12).ok())
                .filter(|s| s.iter().all(|v| v.is_finite()))
                .ok_or(SolveError::SingularNewton { iteration, size })?,
        };
        c = c.perturbed(&expand(&layout, m, &step.as_slice()[..n]));
        for (&row, s) in active.iter().zip(&step.as_slice()[n..]) {
            lambda[row] += s;
        }
    }
    Err(SolveError::NotConverged { iterations: 60, force_residual_n: force_residual, constraint_residual })
}

/// Static equilibrium under gravity with the tire on a road at `road_m`, from design.
///
/// # Errors
/// As [`solve`].
pub fn equilibrium(m: &Mechanism, road_m: f64) -> Result<Solution, SolveError> {
    solve(m, &Problem { inputs: Inputs { road_m, ..Default::default() }, ..Default::default() }, &m.design())
}

/// A linearisation about a static solution.
#[derive(Debug, Clone)]
pub struct Linearisation {
    /// Null-space basis (6 moving x dof).
    pub basis: DMatrix<f64>,
    /// Reduced mass, stiffness, damping.
    pub mass: DMatrix<f64>,
    /// Reduced stiffness.
    pub stiffness: DMatrix<f64>,
    /// Reduced damping.
    pub damping: DMatrix<f64>,
    /// State matrix `[[0, I], [-M^-1 K, -M^-1 C]]`.
    pub state_matrix: DMatrix<f64>,
}

/// Linearises the equations of motion about a static solution of `problem`.
///
/// # Errors
/// A singular reduced mass matrix.
pub fn linearise(m: &Mechanism, p: &Problem, s: &Solution) -> Result<Linearisation, SolveError> {
    let layout = Layout::new(m, &p.held);
    let n = layout.free.len();
    let zero = vec![0.0; 6 * m.moving()];
    let mut scratch = Vec::new();
    let (_, _, j) = residual(m, p, &layout, &s.configuration, &s.multipliers, &zero, &mut scratch);
    // stiffness and damping: -d f / d q and -d f / d v, exact from the elements' Jacobians (a
    // damper table's node at rest takes the mean of its two slopes, as a central difference
    // did); the constraint forces' part -d (J^T lambda) / d q by central differences of J
    let (positions, rates) = m.applied_jacobian(&s.configuration, &zero, &p.inputs);
    let free = |a: DMatrix<f64>| a.select_rows(layout.free.iter()).select_columns(layout.free.iter());
    let mut k = -free(positions);
    let cmat = -free(rates);
    let lambda = DVector::from_column_slice(&s.multipliers);
    for col in 0..n {
        let mut d = vec![0.0; n];
        d[col] = FD_STEP;
        let (_, _, jp) = residual(m, p, &layout, &s.configuration.perturbed(&expand(&layout, m, &d)), &s.multipliers, &zero, &mut scratch);
        d[col] = -FD_STEP;
        let (_, _, jm) = residual(m, p, &layout, &s.configuration.perturbed(&expand(&layout, m, &d)), &s.multipliers, &zero, &mut scratch);
        let curvature = (jp.transpose() * &lambda - jm.transpose() * &lambda) / (2.0 * FD_STEP);
        let mut column = k.column_mut(col);
        column -= curvature;
    }
    if !(j.iter().chain(k.iter()).chain(cmat.iter()).all(|v| v.is_finite())) {
        return Err(SolveError::JacobianSvd { rows: j.nrows(), cols: j.ncols() });
    }
    // null space of J: right singular vectors with singular values below 1e-9 of the largest
    let svd = j
        .clone()
        .try_svd_unordered(false, true, f64::EPSILON, SVD_MAX_ITERATIONS)
        .ok_or(SolveError::JacobianSvd { rows: j.nrows(), cols: j.ncols() })?;
    let v_t = svd.v_t.ok_or(SolveError::JacobianSvd { rows: j.nrows(), cols: j.ncols() })?;
    let largest = svd.singular_values.iter().copied().fold(0.0, f64::max).max(1e-300);
    let rank = svd.singular_values.iter().filter(|&&sv| sv > 1e-9 * largest).count();
    let mut basis = DMatrix::zeros(n, n - rank);
    let mut col = 0;
    // singular values are not sorted by nalgebra: take the rows of V^T whose value is small,
    // plus the rows beyond the number of singular values
    let count = svd.singular_values.len();
    for i in 0..v_t.nrows() {
        let small = i >= count || svd.singular_values[i] <= 1e-9 * largest;
        if small && col < basis.ncols() {
            basis.set_column(col, &v_t.row(i).transpose());
            col += 1;
        }
    }
    if col != basis.ncols() {
        // a full V is needed when J has fewer rows than columns
        let full = (j.transpose() * &j)
            .try_symmetric_eigen(f64::EPSILON, SVD_MAX_ITERATIONS)
            .ok_or(SolveError::JacobianSvd { rows: j.nrows(), cols: j.ncols() })?;
        let mut pairs: Vec<(f64, usize)> = full.eigenvalues.iter().copied().zip(0..n).collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (c, &(_, i)) in pairs.iter().take(n - rank).enumerate() {
            basis.set_column(c, &full.eigenvectors.column(i));
        }
    }
    let mass_full = m.mass_matrix(&s.configuration).select_rows(layout.free.iter()).select_columns(layout.free.iter());
    let mass = basis.transpose() * &mass_full * &basis;
    let stiffness = basis.transpose() * &k * &basis;
    let damping = basis.transpose() * &cmat * &basis;
    let dof = basis.ncols();
    let m_inv = mass.clone().try_inverse().ok_or(SolveError::SingularMass { dof })?;
    let mut a = DMatrix::zeros(2 * dof, 2 * dof);
    a.view_mut((0, dof), (dof, dof)).fill_with_identity();
    a.view_mut((dof, 0), (dof, dof)).copy_from(&(-(&m_inv * &stiffness)));
    a.view_mut((dof, dof), (dof, dof)).copy_from(&(-(&m_inv * &damping)));
    Ok(Linearisation { basis, mass, stiffness, damping, state_matrix: a })
}

/// A ground point, for rows that prescribe a coordinate of a body point.
pub fn ground_origin() -> Attachment {
    Attachment { group: 0, offset_m: Vector3::zeros() }
}
