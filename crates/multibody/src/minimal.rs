//! The equations of motion in minimal coordinates: coordinate partitioning (Wehage and Haug
//! 1982) about static equilibrium, with Kane's (Maggi's) reduced equations.
//!
//! With `c0` the static equilibrium on a flat road, a configuration is `c0.perturbed(delta)`
//! (`delta`: 6 per moving group, world translation and rotation vector, `R = exp(theta) R0`).
//! The constraint Jacobian at `c0`, its columns chosen greedily by pivoted Gram-Schmidt, splits
//! `delta` into `r` dependent coordinates `w` (one per constraint row) and `d` independent ones
//! `z`. The state is `x = [z, z']`:
//! - positions: `w` solves `Phi(z, w) = 0` by Newton's method (`dPhi/dw = G_w`, `G = J T`,
//!   `T` the rotation vectors' left Jacobians), started from the last solution moved along
//!   `dw/dz = X = -G_w^-1 G_z`, to [`POSITION_TOLERANCE`];
//! - velocities: `delta' = [z'; X z']`, twists `V = T delta' = B z'`, so `J V = 0`;
//! - accelerations: with `A0 = B' z'` (the twist accelerations at `z'' = 0`: `T' delta'` plus the
//!   dependent part that keeps `G delta'' + G' delta' = 0`), Kane's equations
//!   `B^T M B z'' = B^T (f - omega x I omega - M A0)`, a `d x d` system.
//!
//! The state has `2 d` entries (14 for the MacPherson corner, 4 for the double wishbone) instead
//! of `13 n` (52), the constraints hold to the position tolerance at every state with no
//! stabilisation, and an evaluation solves `r x r` and `d x d` systems where the maximal form
//! assembles and factorises the `r x r` Schur complement: an integrator's Jacobian has `2 d`
//! columns and its stage solves shrink with the square of the state. Everything that depends on
//! positions alone is kept until `z` changes. No evaluation allocates.

use crate::dynamics::{Dynamics, DynamicsError, StateLayout};
use crate::forces::{Inputs, applied_into};
use crate::mechanism::{Configuration, Mechanism};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Newton's position solve stops when its correction is below this, m or rad: far below any
/// integrator tolerance, and above the round-off of the constraint values (1e-16 of metres,
/// times the condition of `G_w`).
pub const POSITION_TOLERANCE: f64 = 1e-12;

/// The chord iterations on an earlier factor go on while each correction is below this share of
/// the one before.
const CHORD_RATE: f64 = 0.1;

/// Newton iterations before a position solve is reported as failed (the derivative is then NaN,
/// which integrators reject).
const MAX_ITERATIONS: usize = 12;

/// The equations of motion of a mechanism in minimal coordinates; see the module documentation.
pub struct Minimal<'a> {
    /// The mechanism.
    pub mechanism: &'a Mechanism,
    dynamics: Dynamics<'a>,
    reference: Configuration,
    independent: Vec<usize>,
    dependent: Vec<usize>,
    sensors: Vec<usize>,
    p: Positions,
    v: Velocities,
}

/// What depends on positions alone, for the `z` in `key`.
struct Positions {
    key: Vec<f64>,
    solved: bool,
    delta: Vec<f64>,
    c: Configuration,
    /// Left Jacobian of each group's rotation vector.
    jl: Vec<Matrix3<f64>>,
    inertia: Vec<Matrix3<f64>>,
    /// `J` and `G = J T`, rows x 6 n, row-major.
    j: Vec<f64>,
    g: Vec<f64>,
    phi: Vec<f64>,
    /// The factor of `G_w`.
    lu: Lu,
    /// `X = dw/dz`, r x d row-major.
    x: Vec<f64>,
    /// `B = dV/dz'` and `M B`, 6 n x d row-major.
    b: Vec<f64>,
    mb: Vec<f64>,
    /// Cholesky factor of `B^T M B` (d x d, lower, row-major).
    mr: Vec<f64>,
    residual: f64,
    dw: Vec<f64>,
    /// Whether `lu` holds a factor of `G_w` (of an earlier solution).
    factored: bool,
}

/// Scratch of the velocity-dependent terms.
struct Velocities {
    ddelta: Vec<f64>,
    twist: Vec<f64>,
    tdot: Vec<f64>,
    bias: Vec<f64>,
    cw: Vec<f64>,
    a0: Vec<f64>,
    acc: Vec<f64>,
    forces: Vec<f64>,
    q: Vec<f64>,
}

/// Why a mechanism has no minimal coordinates here.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MinimalError {
    /// As for the maximal form.
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    /// Redundant constraint rows at equilibrium.
    #[error(
        "model '{model}': its {rows} constraint rows are dependent at equilibrium (rank {rank}); minimal coordinates need independent rows: remove a redundant joint row or use the maximal form"
    )]
    RedundantRows {
        /// Model.
        model: String,
        /// Rows.
        rows: usize,
        /// Their rank.
        rank: usize,
    },
}

impl<'a> Minimal<'a> {
    /// The minimal-coordinate dynamics of `m`, reporting the named sensors.
    ///
    /// # Errors
    /// As [`Dynamics::with_sensors`]; a failed static solve; dependent constraint rows.
    pub fn with_sensors(m: &'a Mechanism, names: &[&str]) -> Result<Self, MinimalError> {
        let dynamics = Dynamics::with_sensors(m, names)?;
        let sensors = names.iter().map(|name| m.sensors.iter().position(|(s, _)| s == name).expect("checked by the dynamics")).collect();
        let reference = crate::statics::equilibrium(m, 0.0).map_err(DynamicsError::from)?.configuration;
        let n = m.moving();
        let dim = 6 * n;
        let rows = m.rows.len();
        let j0 = m.constraint_jacobian(&reference);
        let dependent = pivot_columns(&j0).ok_or_else(|| MinimalError::RedundantRows {
            model: m.name.clone(),
            rows,
            rank: j0.rank(1e-9 * j0.amax().max(1e-300)),
        })?;
        let independent: Vec<usize> = (0..dim).filter(|k| !dependent.contains(k)).collect();
        let d = independent.len();
        let p = Positions {
            key: vec![0.0; d],
            solved: false,
            delta: vec![0.0; dim],
            c: reference.clone(),
            jl: vec![Matrix3::identity(); n],
            inertia: vec![Matrix3::zeros(); n],
            j: vec![0.0; rows * dim],
            g: vec![0.0; rows * dim],
            phi: vec![0.0; rows],
            lu: Lu::new(rows),
            x: vec![0.0; rows * d],
            b: vec![0.0; dim * d],
            mb: vec![0.0; dim * d],
            mr: vec![0.0; d * d],
            residual: 0.0,
            dw: vec![0.0; rows],
            factored: false,
        };
        let v = Velocities {
            ddelta: vec![0.0; dim],
            twist: vec![0.0; dim],
            tdot: vec![0.0; dim],
            bias: vec![0.0; rows],
            cw: vec![0.0; rows],
            a0: vec![0.0; dim],
            acc: vec![0.0; dim],
            forces: Vec::with_capacity(dim),
            q: vec![0.0; d],
        };
        Ok(Minimal { mechanism: m, dynamics, reference, independent, dependent, sensors, p, v })
    }

    /// Degrees of freedom `d`.
    pub fn dof(&self) -> usize {
        self.independent.len()
    }

    /// State size, `2 d`.
    pub fn states(&self) -> usize {
        2 * self.dof()
    }

    /// The maximal-coordinate dynamics of the same mechanism and sensors.
    pub fn dynamics(&self) -> &Dynamics<'a> {
        &self.dynamics
    }

    /// Names of the states: each independent coordinate by its group's first link and axis
    /// (`lca_x_m`, `lca_rx_rad`: world-frame translation and rotation vector from static
    /// equilibrium), then their rates.
    pub fn state_names(&self) -> Vec<String> {
        const AXES: [&str; 6] = ["x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad"];
        const RATES: [&str; 6] = ["x_rate_mps", "y_rate_mps", "z_rate_mps", "rx_rate_rad_per_s", "ry_rate_rad_per_s", "rz_rate_rad_per_s"];
        let link = |k: usize| &self.mechanism.groups[k / 6 + 1].links[0];
        let positions = self.independent.iter().map(|&k| format!("{}_{}", link(k), AXES[k % 6]));
        positions.chain(self.independent.iter().map(|&k| format!("{}_{}", link(k), RATES[k % 6]))).collect()
    }

    /// The velocity states.
    pub fn velocity_states(&self) -> std::ops::Range<usize> {
        self.dof()..self.states()
    }

    /// The state at static equilibrium with the road at `road_m` (at rest).
    ///
    /// # Errors
    /// The static solve fails.
    pub fn equilibrium_state(&self, road_m: f64) -> Result<Vec<f64>, DynamicsError> {
        let start = crate::statics::equilibrium(self.mechanism, road_m)?.configuration;
        let delta = self.delta_of(&start);
        let mut x = vec![0.0; self.states()];
        for (xi, &k) in x.iter_mut().zip(&self.independent) {
            *xi = delta[k];
        }
        Ok(x)
    }

    /// `delta` of configuration `c` (translations and rotation vectors from the reference).
    fn delta_of(&self, c: &Configuration) -> Vec<f64> {
        let mut delta = vec![0.0; 6 * c.position_m.len()];
        for i in 0..c.position_m.len() {
            let dp = c.position_m[i] - self.reference.position_m[i];
            let theta = (c.rotation[i] * self.reference.rotation[i].inverse()).scaled_axis();
            delta[6 * i..6 * i + 3].copy_from_slice(dp.as_slice());
            delta[6 * i + 3..6 * i + 6].copy_from_slice(theta.as_slice());
        }
        delta
    }

    /// The maximal-coordinate state ([`crate::dynamics::StateLayout`]) of minimal state `x`,
    /// for outputs that read it (sensor heights, element forces, energy); NaN when the position
    /// solve fails.
    pub fn full_state(&mut self, x: &[f64], out: &mut [f64]) {
        let layout = StateLayout { groups: self.mechanism.moving() };
        if !self.solve(x) {
            out.fill(f64::NAN);
            return;
        }
        let c = &self.p.c;
        for i in 0..layout.groups {
            let (p, q) = (c.position_m[i], c.rotation[i].quaternion());
            out[layout.position(i)].copy_from_slice(p.as_slice());
            out[layout.quaternion(i)].copy_from_slice(&[q.w, q.i, q.j, q.k]);
        }
        out[layout.twists()].copy_from_slice(&self.v.twist);
    }

    /// `dx` and the sensor accelerations at state `x` with the road at `road_m`; returns the
    /// largest constraint violation (m or rad), NaN when the position solve failed.
    pub fn derivative(&mut self, x: &[f64], road_m: f64, dx: &mut [f64], sensor_acc_mps2: &mut [f64]) -> f64 {
        if !self.solve(x) {
            dx.fill(f64::NAN);
            sensor_acc_mps2.fill(f64::NAN);
            return f64::NAN;
        }
        let d = self.dof();
        let Minimal { mechanism: m, p, v, sensors, .. } = self;
        let n = m.moving();
        let dim = 6 * n;
        // f - omega x I omega - M A0, then q = B^T (...)
        applied_into(m, &p.c, &v.twist, &Inputs { road_m, gravity: true, tire: true }, &mut v.forces);
        for i in 0..n {
            let t = &v.twist[6 * i..6 * i + 6];
            let omega = Vector3::new(t[3], t[4], t[5]);
            let a = &v.a0[6 * i..6 * i + 6];
            let torque = omega.cross(&(p.inertia[i] * omega)) + p.inertia[i] * Vector3::new(a[3], a[4], a[5]);
            let mass = m.groups[i + 1].mass_kg;
            for k in 0..3 {
                v.forces[6 * i + k] -= mass * a[k];
                v.forces[6 * i + 3 + k] -= torque[k];
            }
        }
        v.q.fill(0.0);
        for (row, f) in p.b.chunks_exact(d).zip(&v.forces) {
            for (q, b) in v.q.iter_mut().zip(row) {
                *q += b * f;
            }
        }
        cholesky_solve(&p.mr, d, &mut v.q);
        dx[..d].copy_from_slice(&x[d..2 * d]);
        dx[d..2 * d].copy_from_slice(&v.q);
        // A = B z'' + A0
        for k in 0..dim {
            let row = &p.b[k * d..k * d + d];
            v.acc[k] = v.a0[k] + row.iter().zip(&v.q).map(|(b, q)| b * q).sum::<f64>();
        }
        for (out, &s) in sensor_acc_mps2.iter_mut().zip(sensors.iter()) {
            let a = &m.sensors[s].1;
            *out = if a.group == 0 {
                0.0
            } else {
                let i = a.group - 1;
                let arm = p.c.rotation[i] * a.offset_m;
                let t = &v.twist[6 * i..6 * i + 6];
                let acc = &v.acc[6 * i..6 * i + 6];
                let omega = Vector3::new(t[3], t[4], t[5]);
                let alpha = Vector3::new(acc[3], acc[4], acc[5]);
                (Vector3::new(acc[0], acc[1], acc[2]) + alpha.cross(&arm) + omega.cross(&omega.cross(&arm))).z
            };
        }
        p.residual
    }

    /// Which side of each kink of the force laws state `x` is on ([`Dynamics::kink_signature`]).
    pub fn kink_signature(&mut self, x: &[f64], road_m: f64) -> u64 {
        if !self.solve(x) {
            return 0;
        }
        let (m, c, v) = (self.mechanism, &self.p.c, &self.v.twist);
        m.elements.iter().filter_map(|e| e.kink_side(m, c, v, road_m)).fold(0, |s, k| (s ^ k).wrapping_mul(0x0100_0000_01b3))
    }

    /// Positions (kept while `z` is unchanged), twists and `A0` of state `x`; false when the
    /// position solve failed.
    fn solve(&mut self, x: &[f64]) -> bool {
        let d = self.dof();
        if !self.solve_positions(&x[..d]) {
            return false;
        }
        let Minimal { mechanism: m, independent, dependent, p, v, .. } = self;
        let n = m.moving();
        let zdot = &x[d..2 * d];
        // delta' = [z'; X z'], V = T delta'
        for (&k, s) in independent.iter().zip(zdot) {
            v.ddelta[k] = *s;
        }
        for (r, &k) in dependent.iter().enumerate() {
            v.ddelta[k] = p.x[r * d..r * d + d].iter().zip(zdot).map(|(a, b)| a * b).sum();
        }
        for i in 0..n {
            let e = &v.ddelta[6 * i..6 * i + 6];
            let rate = Vector3::new(e[3], e[4], e[5]);
            let omega = p.jl[i] * rate;
            let th = &p.delta[6 * i + 3..6 * i + 6];
            let tdot = left_jacobian_rate(&Vector3::new(th[0], th[1], th[2]), &rate);
            v.twist[6 * i..6 * i + 3].copy_from_slice(&e[..3]);
            v.twist[6 * i + 3..6 * i + 6].copy_from_slice(omega.as_slice());
            v.tdot[6 * i..6 * i + 3].fill(0.0);
            v.tdot[6 * i + 3..6 * i + 6].copy_from_slice(tdot.as_slice());
        }
        // A0 = T' delta' + T [0; w''], G_w w'' = -(J' V + J T' delta')
        let dim = 6 * n;
        crate::constraints::acceleration_biases(m.rows.iter().map(|(row, _)| row), &p.c, &v.twist, &mut v.bias);
        for (k, cw) in v.cw.iter_mut().enumerate() {
            let row = &p.j[k * dim..k * dim + dim];
            *cw = -(v.bias[k] + row.iter().zip(&v.tdot).map(|(a, b)| a * b).sum::<f64>());
        }
        p.lu.solve(&mut v.cw);
        v.a0.copy_from_slice(&v.tdot);
        v.ddelta.fill(0.0);
        for (&k, w) in dependent.iter().zip(&v.cw) {
            v.ddelta[k] = *w;
        }
        for i in 0..n {
            let e = &v.ddelta[6 * i..6 * i + 6];
            let rot = p.jl[i] * Vector3::new(e[3], e[4], e[5]);
            for k in 0..3 {
                v.a0[6 * i + k] += e[k];
                v.a0[6 * i + 3 + k] += rot[k];
            }
        }
        true
    }

    /// Newton's method for the dependent coordinates at `z`, and the position terms there.
    fn solve_positions(&mut self, z: &[f64]) -> bool {
        let Minimal { mechanism: m, reference, independent, dependent, p, .. } = self;
        if p.solved && p.key.as_slice() == z {
            return true;
        }
        let (n, d, rows) = (m.moving(), independent.len(), dependent.len());
        let dim = 6 * n;
        if p.solved {
            // the last solution moved along dw/dz
            for (r, &k) in dependent.iter().enumerate() {
                p.delta[k] += p.x[r * d..r * d + d].iter().zip(z.iter().zip(&p.key)).map(|(x, (a, b))| x * (a - b)).sum::<f64>();
            }
        } else {
            p.delta.fill(0.0);
        }
        for (&k, zk) in independent.iter().zip(z) {
            p.delta[k] = *zk;
        }
        p.solved = false;
        let mut converged = false;
        // the last factor (of the last solution) serves the first iterations
        let mut factored = p.factored;
        let (mut previous, mut last) = (f64::INFINITY, f64::INFINITY);
        for iteration in 0..MAX_ITERATIONS {
            for i in 0..n {
                let e = &p.delta[6 * i..6 * i + 6];
                let theta = Vector3::new(e[3], e[4], e[5]);
                p.c.position_m[i] = reference.position_m[i] + Vector3::new(e[0], e[1], e[2]);
                p.c.rotation[i] = UnitQuaternion::from_scaled_axis(theta) * reference.rotation[i];
                p.jl[i] = left_jacobian(&theta);
            }
            p.j.fill(0.0);
            let (phi, j) = (&mut p.phi, &mut p.j);
            crate::constraints::values_and_gradients(
                m.rows.iter().map(|(row, _)| row),
                &p.c,
                |k, value| phi[k] = value,
                |k, group, translation, rotation| {
                    if group > 0 {
                        let row = &mut j[k * dim + 6 * (group - 1)..k * dim + 6 * group];
                        for a in 0..3 {
                            row[a] += translation[a];
                            row[3 + a] += rotation[a];
                        }
                    }
                },
            );
            // G = J T
            for k in 0..rows {
                for i in 0..n {
                    let src = &p.j[k * dim + 6 * i..k * dim + 6 * i + 6];
                    let rot = p.jl[i].transpose() * Vector3::new(src[3], src[4], src[5]);
                    let (t, dst) = ([src[0], src[1], src[2]], &mut p.g[k * dim + 6 * i..k * dim + 6 * i + 6]);
                    dst[..3].copy_from_slice(&t);
                    dst[3..].copy_from_slice(rot.as_slice());
                }
            }
            // the chord method on the last factor while it contracts by CHORD_RATE, a fresh
            // factor otherwise
            if !(factored && (iteration == 0 || last <= CHORD_RATE * previous)) && !p.lu.factor(&p.g, dim, dependent) {
                return false;
            }
            factored = true;
            for (dw, phi) in p.dw.iter_mut().zip(&p.phi) {
                *dw = -phi;
            }
            p.lu.solve(&mut p.dw);
            let size = p.dw.iter().fold(0.0_f64, |s, x| s.max(x.abs()));
            if !size.is_finite() {
                return false;
            }
            if size <= POSITION_TOLERANCE {
                converged = true;
                break;
            }
            (previous, last) = (last, size);
            for (&k, dw) in dependent.iter().zip(&p.dw) {
                p.delta[k] += dw;
            }
        }
        // X, A0 need the factor at the solution
        if !converged || !p.lu.factor(&p.g, dim, dependent) {
            return false;
        }
        p.residual = p.phi.iter().fold(0.0_f64, |s, x| s.max(x.abs()));
        // X = -G_w^-1 G_z, column by column
        for r in 0..rows {
            for (col, &k) in independent.iter().enumerate() {
                p.x[r * d + col] = -p.g[r * dim + k];
            }
        }
        p.lu.solve_columns(&mut p.x, d);
        // B = T [I; X] (rows of delta' per column of z'), M B, B^T M B
        p.b.fill(0.0);
        for (col, &k) in independent.iter().enumerate() {
            p.b[k * d + col] = 1.0;
        }
        for (r, &k) in dependent.iter().enumerate() {
            p.b[k * d..k * d + d].copy_from_slice(&p.x[r * d..r * d + d]);
        }
        for i in 0..n {
            let rot = p.c.rotation[i].to_rotation_matrix();
            let rot = rot.matrix();
            p.inertia[i] = rot * m.groups[i + 1].inertia_kg_m2 * rot.transpose();
            let mass = m.groups[i + 1].mass_kg;
            for col in 0..d {
                let at = |k: usize| p.b[(6 * i + k) * d + col];
                let rate = p.jl[i] * Vector3::new(at(3), at(4), at(5));
                for k in 0..3 {
                    p.b[(6 * i + 3 + k) * d + col] = rate[k];
                }
                let torque = p.inertia[i] * rate;
                for k in 0..3 {
                    p.mb[(6 * i + k) * d + col] = mass * p.b[(6 * i + k) * d + col];
                    p.mb[(6 * i + 3 + k) * d + col] = torque[k];
                }
            }
        }
        for a in 0..d {
            for b in 0..=a {
                let mut s = 0.0;
                for k in 0..dim {
                    s += p.b[k * d + a] * p.mb[k * d + b];
                }
                p.mr[a * d + b] = s;
            }
        }
        if !cholesky_factor(&mut p.mr, d) {
            return false;
        }
        p.key.copy_from_slice(z);
        p.solved = true;
        p.factored = true;
        true
    }
}

/// Picks, by Gram-Schmidt with column pivoting, one column of `j` per row: the dependent
/// coordinates. `None` when the rows are dependent.
fn pivot_columns(j: &nalgebra::DMatrix<f64>) -> Option<Vec<usize>> {
    let (rows, cols) = j.shape();
    let mut residual = j.clone();
    let scale = (0..cols).map(|c| residual.column(c).norm()).fold(0.0, f64::max);
    let mut chosen = Vec::with_capacity(rows);
    for _ in 0..rows {
        let (best, norm) =
            (0..cols).filter(|c| !chosen.contains(c)).map(|c| (c, residual.column(c).norm())).max_by(|a, b| a.1.total_cmp(&b.1))?;
        if !(norm > 1e-9 * scale) {
            return None;
        }
        let q = residual.column(best) / norm;
        for c in 0..cols {
            let along = q.dot(&residual.column(c));
            let mut col = residual.column_mut(c);
            col.axpy(-along, &q, 1.0);
        }
        chosen.push(best);
    }
    chosen.sort_unstable();
    Some(chosen)
}

/// An LU factorisation with partial pivoting of a small square matrix, in a buffer kept between
/// factorisations (row-major).
struct Lu {
    n: usize,
    a: Vec<f64>,
    perm: Vec<usize>,
    y: Vec<f64>,
}

impl Lu {
    fn new(n: usize) -> Self {
        Lu { n, a: vec![0.0; n * n], perm: (0..n).collect(), y: vec![0.0; n] }
    }

    /// Factorises the columns `columns` of the row-major `rows x width` matrix `g`; false when
    /// they are singular.
    fn factor(&mut self, g: &[f64], width: usize, columns: &[usize]) -> bool {
        let n = self.n;
        for (r, row) in self.a.chunks_exact_mut(n).enumerate() {
            for (x, &c) in row.iter_mut().zip(columns) {
                *x = g[r * width + c];
            }
            self.perm[r] = r;
        }
        let a = &mut self.a;
        for k in 0..n {
            let mut pivot = k;
            for r in k + 1..n {
                if a[r * n + k].abs() > a[pivot * n + k].abs() {
                    pivot = r;
                }
            }
            let value = a[pivot * n + k];
            if !(value.abs() > 0.0 && value.is_finite()) {
                return false;
            }
            if pivot != k {
                let (top, bottom) = a.split_at_mut(pivot * n);
                top[k * n..k * n + n].swap_with_slice(&mut bottom[..n]);
                self.perm.swap(k, pivot);
            }
            let inverse = 1.0 / value;
            a[k * n + k] = inverse;
            let (top, bottom) = a.split_at_mut((k + 1) * n);
            let pivot_row = &top[k * n + k + 1..k * n + n];
            for row in bottom.chunks_exact_mut(n) {
                let f = row[k] * inverse;
                row[k] = f;
                if f != 0.0 {
                    for (x, y) in row[k + 1..].iter_mut().zip(pivot_row) {
                        *x -= f * y;
                    }
                }
            }
        }
        true
    }

    /// Solves `A x = b` in place.
    fn solve(&mut self, b: &mut [f64]) {
        let n = self.n;
        let (a, y) = (&self.a, &mut self.y);
        for (yr, &p) in y.iter_mut().zip(&self.perm) {
            *yr = b[p];
        }
        for r in 1..n {
            let s: f64 = a[r * n..r * n + r].iter().zip(&y[..r]).map(|(l, y)| l * y).sum();
            y[r] -= s;
        }
        for r in (0..n).rev() {
            let s: f64 = a[r * n + r + 1..r * n + n].iter().zip(&y[r + 1..]).map(|(u, y)| u * y).sum();
            y[r] = (y[r] - s) * a[r * n + r];
        }
        b[..n].copy_from_slice(y);
    }

    /// Solves `A X = B` in place for the row-major `n x m` matrix `b`.
    fn solve_columns(&mut self, b: &mut [f64], m: usize) {
        let n = self.n;
        let a = &self.a;
        // the rows permuted (row k of the factor is the matrix's row perm[k]), then the
        // substitutions by whole rows
        let mut scratch = std::mem::take(&mut self.y);
        scratch.resize(n * m.max(1), 0.0);
        for (k, &p) in self.perm.iter().enumerate() {
            scratch[k * m..k * m + m].copy_from_slice(&b[p * m..p * m + m]);
        }
        b[..n * m].copy_from_slice(&scratch[..n * m]);
        scratch.truncate(n);
        self.y = scratch;
        for r in 1..n {
            let (done, rest) = b.split_at_mut(r * m);
            let target = &mut rest[..m];
            for c in 0..r {
                let l = a[r * n + c];
                if l != 0.0 {
                    for (t, s) in target.iter_mut().zip(&done[c * m..c * m + m]) {
                        *t -= l * s;
                    }
                }
            }
        }
        for r in (0..n).rev() {
            let (head, tail) = b.split_at_mut((r + 1) * m);
            let target = &mut head[r * m..r * m + m];
            for c in r + 1..n {
                let u = a[r * n + c];
                if u != 0.0 {
                    for (t, s) in target.iter_mut().zip(&tail[(c - r - 1) * m..(c - r) * m]) {
                        *t -= u * s;
                    }
                }
            }
            let inverse = a[r * n + r];
            for t in target.iter_mut() {
                *t *= inverse;
            }
        }
    }
}

/// Overwrites the lower triangle of the symmetric `d x d` matrix `a` (row-major) by its
/// Cholesky factor; false when it is not positive definite.
fn cholesky_factor(a: &mut [f64], d: usize) -> bool {
    for j in 0..d {
        let mut s = a[j * d + j];
        for k in 0..j {
            s -= a[j * d + k] * a[j * d + k];
        }
        if !(s > 0.0) {
            return false;
        }
        let l = s.sqrt();
        a[j * d + j] = l;
        for i in j + 1..d {
            let mut s = a[i * d + j];
            for k in 0..j {
                s -= a[i * d + k] * a[j * d + k];
            }
            a[i * d + j] = s / l;
        }
    }
    true
}

/// Solves `L L^T x = b` in place with the factor of [`cholesky_factor`].
fn cholesky_solve(l: &[f64], d: usize, b: &mut [f64]) {
    for i in 0..d {
        let s: f64 = (0..i).map(|k| l[i * d + k] * b[k]).sum();
        b[i] = (b[i] - s) / l[i * d + i];
    }
    for i in (0..d).rev() {
        let s: f64 = (i + 1..d).map(|k| l[k * d + i] * b[k]).sum();
        b[i] = (b[i] - s) / l[i * d + i];
    }
}

/// The left Jacobian of SO(3) at rotation vector `theta`: `omega = J_l(theta) theta'` for
/// `R = exp(theta) R0`.
fn left_jacobian(theta: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = coefficients(theta.norm_squared());
    let k = theta.cross_matrix();
    Matrix3::identity() + k * a + k * k * b
}

/// Below this `phi^2` the coefficients come from their Taylor series (four terms: below 1e-15
/// relative error), whose closed forms cancel there.
const SERIES_BELOW: f64 = 1e-2;

/// `a = (1 - cos phi) / phi^2`, `b = (phi - sin phi) / phi^3` at `phi^2`.
fn coefficients(phi2: f64) -> (f64, f64) {
    if phi2 < SERIES_BELOW {
        let p = phi2;
        (
            0.5 - p / 24.0 * (1.0 - p / 30.0 * (1.0 - p / 56.0 * (1.0 - p / 90.0))),
            1.0 / 6.0 - p / 120.0 * (1.0 - p / 42.0 * (1.0 - p / 72.0 * (1.0 - p / 110.0))),
        )
    } else {
        let phi = phi2.sqrt();
        ((1.0 - phi.cos()) / phi2, (phi - phi.sin()) / (phi2 * phi))
    }
}

/// `(d/dt J_l(theta)) theta'`: with `t = theta x theta'`, `a' t + b' theta x t + b theta' x t`
/// (`a' = da/dt`, `b' = db/dt`).
fn left_jacobian_rate(theta: &Vector3<f64>, rate: &Vector3<f64>) -> Vector3<f64> {
    let phi2 = theta.norm_squared();
    let along = theta.dot(rate);
    // (da/dphi) / phi and (db/dphi) / phi
    let (da, db) = if phi2 < SERIES_BELOW {
        let p = phi2;
        (
            -1.0 / 12.0 + p / 180.0 - p * p / 6720.0 + p * p * p / 453_600.0,
            -1.0 / 60.0 + p / 1260.0 - p * p / 60_480.0 + p * p * p / 4_989_600.0,
        )
    } else {
        let phi = phi2.sqrt();
        let (s, c) = phi.sin_cos();
        ((phi * s - 2.0 * (1.0 - c)) / (phi2 * phi2), ((1.0 - c) * phi - 3.0 * (phi - s)) / (phi2 * phi2 * phi))
    };
    let (_, b) = coefficients(phi2);
    let t = theta.cross(rate);
    t * (da * along) + theta.cross(&t) * (db * along) + rate.cross(&t) * b
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corner(name: &str) -> Mechanism {
        let text = match name {
            "macpherson" => crate::models::MACPHERSON,
            _ => crate::models::DOUBLE_WISHBONE,
        };
        Mechanism::assemble(&crate::parse(text, name).unwrap()).unwrap()
    }

    /// `omega = J_l(theta) theta'` and its rate, against central differences of the rotation
    /// (step 1e-6: truncation 1e-12, round-off 1e-10) at small and large rotations.
    #[test]
    fn the_left_jacobian_and_its_rate_match_differences() {
        let h = 1e-6;
        for theta in [Vector3::new(0.02, -0.05, 0.01), Vector3::new(0.7, -0.4, 1.1), Vector3::new(1e-5, 0.0, 2e-5)] {
            let rate = Vector3::new(0.3, 0.8, -0.5);
            let rotation = |t: f64| UnitQuaternion::from_scaled_axis(theta + rate * t);
            let omega = (rotation(h) * rotation(-h).inverse()).scaled_axis() / (2.0 * h);
            let analytic = left_jacobian(&theta) * rate;
            assert!((omega - analytic).norm() < 1e-8, "{omega} {analytic}");
            let derivative = (left_jacobian(&(theta + rate * h)) - left_jacobian(&(theta - rate * h))) / (2.0 * h) * rate;
            let analytic = left_jacobian_rate(&theta, &rate);
            assert!((derivative - analytic).norm() < 1e-8, "{derivative} {analytic}");
        }
    }

    /// At states away from equilibrium the minimal form's accelerations are the maximal form's
    /// at the same consistent state (whose Baumgarte terms then vanish): the sensors to 1e-8
    /// relative (the maximal form's Schur solve and the minimal form's Kane equations round off
    /// differently), and the constraints hold to the position tolerance.
    #[test]
    fn minimal_and_maximal_forms_agree() {
        for name in ["macpherson", "double_wishbone"] {
            let m = corner(name);
            let mut minimal = Minimal::with_sensors(&m, &["body", "wheel"]).unwrap();
            let mut dynamics = Dynamics::with_sensors(&m, &["body", "wheel"]).unwrap();
            let d = minimal.dof();
            let start = minimal.equilibrium_state(0.0).unwrap();
            for trial in 0..3 {
                let mut x = start.clone();
                for (k, v) in x.iter_mut().enumerate() {
                    let size = if k >= d { 0.3 } else { 3e-3 };
                    *v += size * ((k as f64 * 1.7 + trial as f64).sin());
                }
                let mut dx = vec![0.0; 2 * d];
                let mut acc = [0.0; 2];
                let residual = minimal.derivative(&x, 0.01, &mut dx, &mut acc);
                assert!(residual < 1e-11, "{name}: residual {residual}");
                let mut full = vec![0.0; dynamics.states()];
                minimal.full_state(&x, &mut full);
                let mut dy = vec![0.0; full.len()];
                let mut reference = [0.0; 2];
                dynamics.derivative(&full, 0.01, &mut dy, &mut reference);
                for k in 0..2 {
                    assert!((acc[k] - reference[k]).abs() < 1e-8 * (1.0 + reference[k].abs()), "{name}: {acc:?} {reference:?}");
                }
                // the twists satisfy J V = 0
                let c = dynamics.configuration(&full);
                let jv = m.constraint_jacobian(&c) * nalgebra::DVector::from_column_slice(&full[dynamics.layout().twists()]);
                assert!(jv.amax() < 1e-10, "{name}: J V {}", jv.amax());
                // the independent coordinates' second derivatives are the maximal form's
                for (col, &k) in minimal.independent.iter().enumerate() {
                    if k % 6 < 3 {
                        let a = dy[dynamics.layout().twists()][k];
                        assert!((dx[d + col] - a).abs() < 1e-8 * (1.0 + a.abs()), "{name}: coordinate {k}: {} {a}", dx[d + col]);
                    }
                }
            }
        }
    }

    #[test]
    fn the_corners_have_their_degrees_of_freedom() {
        let m = corner("macpherson");
        let minimal = Minimal::with_sensors(&m, &["body", "wheel"]).unwrap();
        assert_eq!(minimal.dof(), 7);
        assert_eq!(minimal.state_names().len(), 14);
        let m = corner("double_wishbone");
        assert_eq!(Minimal::with_sensors(&m, &["body", "wheel"]).unwrap().dof(), 2);
    }
}
