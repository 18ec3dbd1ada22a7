//! The equations of motion as a first-order system for an integrator (`roadrec-coupling` runs
//! them with diffsol): state layout, derivative, sensor accelerations, energy, constraint drift.
//!
//! Formulation: state `y = [p (3 per group), quaternion (4 per group), twist (6 per group)]`,
//! `p' = v`, `q' = 1/2 [0, omega] q` (world-frame angular velocity), and the accelerations from
//! the index-1 system with Baumgarte stabilisation (Baumgarte 1972):
//!
//! ```text
//! [ M  J^T ] [ a      ]   [ f - omega x (I omega)                         ]
//! [ J  0   ] [ lambda ] = [ -Jdot v - 2 alpha J v - alpha^2 Phi           ]
//! ```
//!
//! solved through the Schur complement of the block-diagonal mass matrix: `M^-1` per group is
//! `[I/m, R I^-1 R^T]` (no inversion at run time), `S = J M^-1 J^T` is factorised by an in-place
//! Cholesky (SVD fallback for redundant rows), `a = M^-1 (f - J^T lambda)`. A factor of `S` is
//! kept and serves later positions within `NEARBY_POSITION` of its own, where it solves
//! `S lambda = b` by iterative refinement against their `J W` (the products, not `S` formed):
//! an integrator's Newton iterations and difference Jacobians come back to such positions, and
//! forming and factorising `S` take about twice the instructions of the refinement. `Jdot v` is each
//! row's analytic second derivative along the motion ([`crate::constraints::Row::acceleration_bias`]).
//! `alpha` ([`Dynamics::baumgarte_per_s`])
//! keeps the position and velocity drift of the constraints bounded. Quaternions are normalised
//! when read. Every buffer lives in a workspace allocated once: an evaluation allocates nothing
//! (except for a constant-velocity joint, whose twist row is differentiated numerically).

use crate::forces::{Inputs, applied_into};
use crate::mechanism::{Configuration, Mechanism};
use crate::statics::SolveError;
use nalgebra::{DMatrix, DVector, Matrix3, Quaternion, UnitQuaternion, Vector3};

/// The flat state of `groups` moving groups, described once: positions of the centres of mass
/// (3 per group), then unit quaternions (w, x, y, z per group), then twists (linear velocity of
/// the centre of mass and world angular velocity, 6 per group).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateLayout {
    /// Moving groups.
    pub groups: usize,
}

impl StateLayout {
    /// State length, `13 groups`.
    pub fn len(self) -> usize {
        13 * self.groups
    }

    /// Whether there is no moving group.
    pub fn is_empty(self) -> bool {
        self.groups == 0
    }

    /// Group `i`'s position, m.
    pub fn position(self, i: usize) -> std::ops::Range<usize> {
        3 * i..3 * i + 3
    }

    /// Group `i`'s quaternion (w, x, y, z).
    pub fn quaternion(self, i: usize) -> std::ops::Range<usize> {
        3 * self.groups + 4 * i..3 * self.groups + 4 * i + 4
    }

    /// Every position and quaternion: the configuration.
    pub fn poses(self) -> std::ops::Range<usize> {
        0..7 * self.groups
    }

    /// Every twist (m/s, rad/s), in the layout of the applied wrenches.
    pub fn twists(self) -> std::ops::Range<usize> {
        7 * self.groups..13 * self.groups
    }
}

/// Baumgarte rate used unless set otherwise, 1/s: constraint violations decay like `t e^{-60 t}`.
pub const DEFAULT_BAUMGARTE_PER_S: f64 = 60.0;

struct Work {
    c: Configuration,
    forces: Vec<f64>,
    /// `J` by blocks: row `k`'s gradient in the twist of its groups' `b`-th, `j[BLOCKS k + b]`.
    j: Vec<[f64; 6]>,
    /// `W = M^-1 J^T` by the same blocks (column `k` of `W` in row `k`'s groups).
    w: Vec<[f64; 6]>,
    rhs: DVector<f64>,
    /// `Jdot v` per row.
    bias: Vec<f64>,
    acc: Vec<f64>,
    /// Rotated inverse inertias, world frame, per moving group.
    inertia_inv: Vec<Matrix3<f64>>,
    inertia: Vec<Matrix3<f64>>,
    /// `-alpha^2 Phi` per row.
    position_rhs: DVector<f64>,
    /// Largest `|Phi|`.
    residual: f64,
    /// `s` holds the Cholesky factor of `S` (false: redundant rows, least squares).
    factored: bool,
    /// Positions and quaternions the position terms belong to, and whether they are current.
    position_key: Vec<f64>,
    position_valid: bool,
    /// Cholesky factors of `S` at recent positions, and which one the position terms use.
    factors: Vec<Factor>,
    factor: usize,
    /// Whether that factor is of `S` at a nearby position, not this one (the solve then
    /// refines its solution against this position's `S`).
    nearby: bool,
    /// The next factor to replace.
    next_factor: usize,
    /// The multipliers' right-hand side `b`, the constraints' target accelerations `c` (`J a =
    /// c`) and a residual, per row, and `a0`, while the multipliers are refined.
    lambda_rhs: DVector<f64>,
    target: Vec<f64>,
    residual_rows: DVector<f64>,
    initial_acc: Vec<f64>,
}

/// A Cholesky factor of `S` ([`cholesky_factor_in_place`]) and the positions and quaternions
/// it was formed at.
struct Factor {
    key: Vec<f64>,
    l: DMatrix<f64>,
}

/// Factors of `S` kept for reuse: the stages of a collocation interval come back to nearby
/// positions at every Newton iteration (three per step; a located kink's five steps have 15).
const KEPT_FACTORS: usize = 16;
/// A kept factor serves positions and quaternions within this distance (largest entry, m or
/// unit quaternion) of its own. `S` then differs from its own by a few parts in 1e4 at most
/// (the contraction of the refinement, measured 5e-7 to 1.2e-4 on the corners at 1e-7 to
/// 9e-7), which two refinements take below [`REFINED_ERROR`].
const NEARBY_POSITION: f64 = 1e-6;
/// The refined multipliers are accepted where their estimated error is at most this fraction
/// of their largest entry: an error `e` of the constraint forces moves the accelerations by
/// `e` times the largest constraint acceleration (1e3-1e4 m/s^2 on the corners, cancelling the
/// applied forces' accelerations), so 1e-14 keeps it near 1e-10 m/s^2, far below what the
/// integrators resolve at their tightest settings (1e-10 over a 1/512 s step is 5e-8 m/s^2).
const REFINED_ERROR: f64 = 1e-14;

/// The equations of motion of a mechanism with a workspace; see the module documentation.
pub struct Dynamics<'a> {
    /// The mechanism.
    pub mechanism: &'a Mechanism,
    /// Baumgarte rate, 1/s.
    pub baumgarte_per_s: f64,
    structure: Structure,
    work: Work,
    /// The configuration of [`Dynamics::kink_signature`]'s state (apart from `work`'s, whose
    /// position terms it must not touch).
    probe: Configuration,
}

/// Blocks of `J` kept per row: [`crate::constraints::Row::value_and_gradient`] hands a row's
/// gradient over in at most three blocks (a Line row's two ends and its direction's group).
const BLOCKS: usize = 3;

/// What the mechanism fixes once: body-frame inverse inertias, the reported sensors and the
/// sparsity of `J` and `S`.
struct Structure {
    inverse_inertia_body: Vec<Matrix3<f64>>,
    /// `1 / m` per moving group (kg^-1).
    inverse_mass: Vec<f64>,
    /// Sensors reported as accelerations, indices into `mechanism.sensors`.
    sensors: Vec<usize>,
    /// Per constraint row, the moving groups (0-based) of its gradient's blocks, in block order
    /// (the groups [`crate::constraints::Row::value_and_gradient`] hands over, deduplicated).
    row_groups: Vec<Vec<usize>>,
    /// Every block of `J` and `W` as (row, block index, first twist entry of its group).
    blocks: Vec<(usize, usize, usize)>,
    /// `S`'s entries: per pair of rows `(k, l)`, `k <= l`, that share a group, the column-major
    /// indices of `S[k, l]` and `S[l, k]` and the range of its terms in `terms`.
    pairs: Vec<(usize, usize, std::ops::Range<usize>)>,
    /// Per shared group of a pair, the indices of the group's blocks in `J`'s row `k` and `W`'s
    /// column `l`.
    terms: Vec<[usize; 2]>,
}

/// Why a mechanism cannot be run as dynamics.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DynamicsError {
    /// The static start could not be found.
    #[error(transparent)]
    Statics(#[from] SolveError),
    /// A group with a singular inertia.
    #[error("group of link '{0}' has a singular inertia tensor: it cannot move freely")]
    SingularInertia(String),
    /// A sensor that the model does not have.
    #[error("model '{model}' has no sensor '{sensor}': add <roadrec:sensor name=\"{sensor}\" .../> (it has: {known})")]
    MissingSensor {
        /// Model.
        model: String,
        /// Sensor asked for.
        sensor: String,
        /// Sensors present.
        known: String,
    },
}

impl<'a> Dynamics<'a> {
    /// The dynamics of `m`, reporting every sensor in file order.
    ///
    /// # Errors
    /// A moving group with a singular inertia.
    pub fn new(m: &'a Mechanism) -> Result<Self, DynamicsError> {
        Self::with_sensors(m, &m.sensors.iter().map(|(s, _)| s.as_str()).collect::<Vec<_>>())
    }

    /// The dynamics of `m`, reporting the named sensors in the order given.
    ///
    /// # Errors
    /// A sensor the model does not have; a singular inertia.
    pub fn with_sensors(m: &'a Mechanism, names: &[&str]) -> Result<Self, DynamicsError> {
        let sensors = names
            .iter()
            .map(|name| {
                m.sensors.iter().position(|(s, _)| s == name).ok_or_else(|| DynamicsError::MissingSensor {
                    model: m.name.clone(),
                    sensor: name.to_string(),
                    known: m.sensors.iter().map(|(s, _)| s.as_str()).collect::<Vec<_>>().join(", "),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let n = m.moving();
        let rows = m.rows.len();
        let mut inverse_inertia_body = Vec::with_capacity(n);
        for g in &m.groups[1..] {
            let inverse = g.inertia_kg_m2.try_inverse().ok_or_else(|| DynamicsError::SingularInertia(g.links[0].clone()))?;
            inverse_inertia_body.push(inverse);
        }
        let design = m.design();
        let work = Work {
            c: design,
            forces: vec![0.0; 6 * n],
            j: vec![[0.0; 6]; BLOCKS * rows],
            w: vec![[0.0; 6]; BLOCKS * rows],
            rhs: DVector::zeros(rows),
            bias: vec![0.0; rows],
            acc: vec![0.0; 6 * n],
            inertia_inv: vec![Matrix3::zeros(); n],
            inertia: vec![Matrix3::zeros(); n],
            position_rhs: DVector::zeros(rows),
            residual: 0.0,
            factored: false,
            position_key: Vec::with_capacity(StateLayout { groups: n }.poses().len()),
            position_valid: false,
            factors: (0..KEPT_FACTORS)
                .map(|_| Factor { key: Vec::with_capacity(StateLayout { groups: n }.poses().len()), l: DMatrix::zeros(rows, rows) })
                .collect(),
            factor: 0,
            nearby: false,
            next_factor: 0,
            lambda_rhs: DVector::zeros(rows),
            target: vec![0.0; rows],
            residual_rows: DVector::zeros(rows),
            initial_acc: vec![0.0; 6 * n],
        };
        // the blocks are the groups the gradient is handed over in, recorded from it (they
        // depend on the row, not the configuration)
        let row_groups: Vec<Vec<usize>> = m
            .rows
            .iter()
            .map(|(row, _)| {
                let mut g = Vec::with_capacity(BLOCKS);
                row.value_and_gradient(&work.c, |group, _, _| {
                    if group > 0 && !g.contains(&(group - 1)) {
                        g.push(group - 1);
                    }
                });
                g
            })
            .collect();
        let (mut pairs, mut terms) = (Vec::new(), Vec::new());
        for k in 0..rows {
            for l in k..rows {
                let first = terms.len();
                for (bk, g) in row_groups[k].iter().enumerate() {
                    if let Some(bl) = row_groups[l].iter().position(|h| h == g) {
                        terms.push([BLOCKS * k + bk, BLOCKS * l + bl]);
                    }
                }
                if terms.len() > first {
                    pairs.push((k + rows * l, l + rows * k, first..terms.len()));
                }
            }
        }
        Ok(Dynamics {
            mechanism: m,
            baumgarte_per_s: DEFAULT_BAUMGARTE_PER_S,
            structure: Structure {
                inverse_inertia_body,
                inverse_mass: m.groups[1..].iter().map(|g| 1.0 / g.mass_kg).collect(),
                sensors,
                blocks: row_groups
                    .iter()
                    .enumerate()
                    .flat_map(|(k, groups)| groups.iter().enumerate().map(move |(b, &i)| (k, BLOCKS * k + b, 6 * i)))
                    .collect(),
                row_groups,
                pairs,
                terms,
            },
            probe: work.c.clone(),
            work,
        })
    }

    /// State size: 13 per moving group.
    pub fn states(&self) -> usize {
        self.layout().len()
    }

    /// The layout of the state.
    pub fn layout(&self) -> StateLayout {
        StateLayout { groups: self.mechanism.moving() }
    }

    /// Names of the reported sensors.
    pub fn sensor_names(&self) -> Vec<String> {
        self.structure.sensors.iter().map(|&k| self.mechanism.sensors[k].0.clone()).collect()
    }

    /// Names of the states, unit-suffixed (`body_com_x_m`, `body_qw`, `body_vx_mps`, ...):
    /// groups are named by their first link; positions and velocities are the group's centre
    /// of mass (`_com_` keeps the positions apart from the sensor heights `body_z_m`).
    pub fn state_names(&self) -> Vec<String> {
        let groups = &self.mechanism.groups[1..];
        let mut names = Vec::with_capacity(self.states());
        for g in groups {
            names.extend(["com_x_m", "com_y_m", "com_z_m"].iter().map(|s| format!("{}_{s}", g.links[0])));
        }
        for g in groups {
            names.extend(["qw", "qx", "qy", "qz"].iter().map(|s| format!("{}_{s}", g.links[0])));
        }
        for g in groups {
            names.extend(
                ["vx_mps", "vy_mps", "vz_mps", "wx_rad_per_s", "wy_rad_per_s", "wz_rad_per_s"]
                    .iter()
                    .map(|s| format!("{}_{s}", g.links[0])),
            );
        }
        names
    }

    /// The state at static equilibrium with the road at `road_m` (at rest).
    ///
    /// # Errors
    /// The static solve fails.
    pub fn equilibrium_state(&self, road_m: f64) -> Result<Vec<f64>, DynamicsError> {
        let start = crate::statics::equilibrium(self.mechanism, road_m)?;
        let layout = self.layout();
        let mut y = vec![0.0; layout.len()];
        for i in 0..layout.groups {
            let p = start.configuration.position_m[i];
            let q = start.configuration.rotation[i].quaternion();
            y[layout.position(i)].copy_from_slice(&[p.x, p.y, p.z]);
            y[layout.quaternion(i)].copy_from_slice(&[q.w, q.i, q.j, q.k]);
        }
        Ok(y)
    }

    /// Evaluates the derivative `dy` of state `y` with the road at `road_m`, the vertical
    /// kinematic accelerations of the reported sensors (`sensor_acc_mps2`, m/s^2, gravity
    /// removed) and returns the largest constraint violation (m or rad).
    pub fn derivative(&mut self, y: &[f64], road_m: f64, dy: &mut [f64], sensor_acc_mps2: &mut [f64]) -> f64 {
        let layout = self.layout();
        let Dynamics { mechanism: m, baumgarte_per_s, structure, work: w, .. } = self;
        let (m, alpha) = (*m, *baumgarte_per_s);
        let n = m.moving();
        let rows = m.rows.len();
        let v = &y[layout.twists()];
        if !(w.position_valid && w.position_key.as_slice() == &y[layout.poses()]) {
            position_terms(m, alpha, structure, y, w);
        }
        applied_into(m, &w.c, v, &Inputs { road_m, gravity: true, tire: true }, &mut w.forces);
        for i in 0..n {
            let omega = Vector3::new(v[6 * i + 3], v[6 * i + 4], v[6 * i + 5]);
            let gyro = omega.cross(&(w.inertia[i] * omega));
            for k in 0..3 {
                w.forces[6 * i + 3 + k] -= gyro[k];
            }
        }
        // a0 = M^-1 f
        for i in 0..n {
            let mass_inv = structure.inverse_mass[i];
            let torque = Vector3::new(w.forces[6 * i + 3], w.forces[6 * i + 4], w.forces[6 * i + 5]);
            let alpha = w.inertia_inv[i] * torque;
            for a in 0..3 {
                w.acc[6 * i + a] = w.forces[6 * i + a] * mass_inv;
                w.acc[6 * i + 3 + a] = alpha[a];
            }
        }
        if rows > 0 {
            // rhs = -alpha^2 Phi - Jdot v - 2 alpha J v;  b = J a0 - rhs  ->  lambda = S^-1 b
            crate::constraints::acceleration_biases(m.rows.iter().map(|(row, _)| row), &w.c, v, w.bias.as_mut_slice());
            for (k, groups) in structure.row_groups.iter().enumerate() {
                let blocks = &w.j[BLOCKS * k..BLOCKS * k + groups.len()];
                let (jv, ja) = (block_dot(blocks, groups, v), block_dot(blocks, groups, &w.acc));
                w.target[k] = w.position_rhs[k] - w.bias[k] - 2.0 * alpha * jv;
                w.rhs[k] = ja - w.target[k];
            }
            // the kept factor of a nearby S, refined against this one's; failing that, formed
            // and factorised here
            let refined = w.factored && w.nearby && refine(structure, w);
            if w.factored && w.nearby && !refined {
                factor_here(structure, &y[layout.poses()], w);
            }
            if !refined {
                if w.factored {
                    cholesky_solve_factored(&w.factors[w.factor].l, &mut w.rhs);
                } else {
                    // redundant constraint rows: least squares (rare; allocates)
                    // (nalgebra's SVD solve panics on a NaN singular value: a non-finite state gives a
                    // non-finite derivative, which the integrator reports)
                    let mut s = DMatrix::zeros(rows, rows);
                    assemble_schur(structure, &w.j, &w.w, &mut s);
                    let finite = s.iter().chain(w.rhs.iter()).all(|v| v.is_finite());
                    w.rhs = Some(s)
                        .filter(|_| finite)
                        .and_then(|s| s.try_svd_unordered(true, true, f64::EPSILON, roadrec_linear::modal::MAX_ITERATIONS))
                        .and_then(|svd| svd.solve(&w.rhs, 1e-12).ok())
                        .unwrap_or_else(|| DVector::from_element(rows, f64::NAN));
                }
                // a = a0 - W lambda
                subtract_w(structure, &w.w, w.rhs.as_slice(), &mut w.acc);
            }
        }
        let residual = w.residual;
        for i in 0..n {
            dy[layout.position(i)].copy_from_slice(&v[6 * i..6 * i + 3]);
            let q = w.c.rotation[i].quaternion();
            let omega = Quaternion::new(0.0, v[6 * i + 3], v[6 * i + 4], v[6 * i + 5]);
            let dq = (omega * q) * 0.5;
            dy[layout.quaternion(i)].copy_from_slice(&[dq.w, dq.i, dq.j, dq.k]);
        }
        dy[layout.twists()].copy_from_slice(&w.acc);
        for (out, &s) in sensor_acc_mps2.iter_mut().zip(&structure.sensors) {
            let a = &m.sensors[s].1;
            *out = if a.group == 0 {
                0.0
            } else {
                let i = a.group - 1;
                let arm = w.c.rotation[i] * a.offset_m;
                let omega = Vector3::new(v[6 * i + 3], v[6 * i + 4], v[6 * i + 5]);
                let alpha = Vector3::new(w.acc[6 * i + 3], w.acc[6 * i + 4], w.acc[6 * i + 5]);
                let lin = Vector3::new(w.acc[6 * i], w.acc[6 * i + 1], w.acc[6 * i + 2]);
                (lin + alpha.cross(&arm) + omega.cross(&omega.cross(&arm))).z
            };
        }
        residual
    }

    /// Vertical positions of the reported sensors at state `y`, m (each from its group's pose
    /// alone: nothing allocated).
    pub fn sensor_heights(&self, y: &[f64], out: &mut [f64]) {
        let layout = self.layout();
        for (o, &s) in out.iter_mut().zip(&self.structure.sensors) {
            let a = &self.mechanism.sensors[s].1;
            *o = if a.group == 0 {
                a.offset_m.z
            } else {
                let i = a.group - 1;
                let (p, q) = (&y[layout.position(i)], &y[layout.quaternion(i)]);
                let rotation = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
                p[2] + (rotation * a.offset_m).z
            };
        }
    }

    /// The configuration (positions, normalised rotations) of state `y`.
    pub fn configuration(&self, y: &[f64]) -> Configuration {
        let mut c = self.mechanism.design();
        self.read_configuration(y, &mut c);
        c
    }

    /// Overwrites `c` (a configuration of this mechanism, from [`Dynamics::configuration`]) with
    /// that of state `y`.
    pub fn read_configuration(&self, y: &[f64], c: &mut Configuration) {
        read(self.layout(), y, c);
    }

    /// Total mechanical energy at state `y` with the road at `road_m`, J
    /// ([`crate::forces::energy`]).
    pub fn energy(&self, y: &[f64], road_m: f64) -> f64 {
        crate::forces::energy(self.mechanism, &self.configuration(y), &y[self.layout().twists()], road_m)
    }

    /// Element forces at state `y` with the road at `road_m` into `out`
    /// ([`crate::forces::element_forces`]; their names [`Dynamics::element_force_names`]), `c`
    /// overwritten with the state's configuration (a buffer kept from row to row: nothing is
    /// allocated then).
    pub fn element_forces(&self, y: &[f64], road_m: f64, c: &mut Configuration, out: &mut Vec<f64>) {
        self.read_configuration(y, c);
        crate::forces::element_forces(self.mechanism, c, &y[self.layout().twists()], road_m, out);
    }

    /// The names of [`Dynamics::element_forces`]' values.
    pub fn element_force_names(&self) -> Vec<String> {
        crate::forces::element_force_names(self.mechanism)
    }

    /// Which side of each kink of the force laws (a damper table's nodes, a tire's lift-off,
    /// [`crate::forces::Element::kink_side`]) the state `y` is on with the road at `road_m`, as
    /// one number: equal numbers at two states mean no element crossed a kink between them (on
    /// a path that crosses each at most once).
    pub fn kink_signature(&mut self, y: &[f64], road_m: f64) -> u64 {
        let layout = self.layout();
        read(layout, y, &mut self.probe);
        let (m, c, v) = (self.mechanism, &self.probe, &y[layout.twists()]);
        // FNV-1a's prime: distinct sides give distinct numbers but for collisions of 2^-64
        m.elements.iter().filter_map(|e| e.kink_side(m, c, v, road_m)).fold(0, |s, k| (s ^ k).wrapping_mul(0x0100_0000_01b3))
    }

    /// The states that are twists (m/s, rad/s): for absolute tolerances.
    pub fn velocity_states(&self) -> std::ops::Range<usize> {
        self.layout().twists()
    }
}

/// Everything that depends on positions and rotations alone: the configuration, world
/// inertias, `J`, `-alpha^2 Phi`, `W = M^-1 J^T` and the Cholesky factor of `S = J W`.
/// Kept until the positions change: the velocity columns of a finite-difference Jacobian
/// reuse it.
fn position_terms(m: &Mechanism, baumgarte_per_s: f64, structure: &Structure, y: &[f64], w: &mut Work) {
    let n = m.moving();
    read(StateLayout { groups: n }, y, &mut w.c);
    for i in 0..n {
        let r = w.c.rotation[i].to_rotation_matrix();
        let r = r.matrix();
        w.inertia[i] = r * m.groups[i + 1].inertia_kg_m2 * r.transpose();
        w.inertia_inv[i] = r * structure.inverse_inertia_body[i] * r.transpose();
    }
    w.residual = 0.0;
    w.factored = true;
    if !m.rows.is_empty() {
        w.j.fill([0.0; 6]);
        let (j, residual, position_rhs) = (&mut w.j, &mut w.residual, &mut w.position_rhs);
        crate::constraints::values_and_gradients(
            m.rows.iter().map(|(row, _)| row),
            &w.c,
            |k, value| {
                *residual = residual.max(value.abs());
                position_rhs[k] = -baumgarte_per_s * baumgarte_per_s * value;
            },
            |k, group, translation, rotation| {
                // the row's groups were recorded from these very calls: every moving group is in them
                if let Some(b) = structure.row_groups[k].iter().position(|&g| g + 1 == group) {
                    let block = &mut j[BLOCKS * k + b];
                    for a in 0..3 {
                        block[a] += translation[a];
                        block[3 + a] += rotation[a];
                    }
                }
            },
        );
        // W = M^-1 J^T, block by block
        for (k, groups) in structure.row_groups.iter().enumerate() {
            for (b, &i) in groups.iter().enumerate() {
                let gradient = &w.j[BLOCKS * k + b];
                let mass_inv = structure.inverse_mass[i];
                let rr = w.inertia_inv[i] * Vector3::new(gradient[3], gradient[4], gradient[5]);
                w.w[BLOCKS * k + b] = [gradient[0] * mass_inv, gradient[1] * mass_inv, gradient[2] * mass_inv, rr[0], rr[1], rr[2]];
            }
        }
        let poses = &y[StateLayout { groups: n }.poses()];
        // (a factor that failed keeps no key)
        let near = w
            .factors
            .iter()
            .position(|f| f.key.len() == poses.len() && f.key.iter().zip(poses).all(|(a, b)| (a - b).abs() <= NEARBY_POSITION));
        match near {
            Some(k) => {
                w.factor = k;
                // at its own position the factor is exact
                w.nearby = w.factors[k].key.as_slice() != poses;
            }
            None => factor_here(structure, poses, w),
        }
    }
    w.position_key.clear();
    w.position_key.extend_from_slice(&y[StateLayout { groups: n }.poses()]);
    w.position_valid = true;
}

/// Forms and factorises `S` at the positions `poses` (their `J` and `W` in `w`) into a kept
/// factor, replacing the oldest; `w.factored` false where `S` is not positive definite.
fn factor_here(structure: &Structure, poses: &[f64], w: &mut Work) {
    let k = w.next_factor;
    w.next_factor = (k + 1) % KEPT_FACTORS;
    let f = &mut w.factors[k];
    assemble_schur(structure, &w.j, &w.w, &mut f.l);
    w.factored = cholesky_factor_in_place(&mut f.l);
    f.key.clear();
    if w.factored {
        f.key.extend_from_slice(poses);
    }
    w.factor = k;
    w.nearby = false;
}

/// Solves for the multipliers with the kept factor of a nearby position's `S`, and the
/// accelerations `w.acc` (`a0` on entry) with them, refining twice against this position's
/// constraints: `lambda += S_near^-1 (J a - c)`, `a -= W` of that (iterative refinement,
/// without forming `S`). The second correction over the first is the contraction, so the
/// error after the second is about its square over the first; accepted where that is within
/// [`REFINED_ERROR`] of the multipliers. Otherwise `w.rhs` and `w.acc` are restored and false
/// returned.
fn refine(structure: &Structure, w: &mut Work) -> bool {
    let factor = w.factor;
    w.lambda_rhs.copy_from(&w.rhs);
    w.initial_acc.copy_from_slice(&w.acc);
    cholesky_solve_factored(&w.factors[factor].l, &mut w.rhs);
    subtract_w(structure, &w.w, w.rhs.as_slice(), &mut w.acc);
    let mut sizes = [0.0; 2];
    for size in &mut sizes {
        constraint_residual(structure, &w.j, &w.acc, &w.target, w.residual_rows.as_mut_slice());
        cholesky_solve_factored(&w.factors[factor].l, &mut w.residual_rows);
        w.rhs += &w.residual_rows;
        subtract_w(structure, &w.w, w.residual_rows.as_slice(), &mut w.acc);
        *size = w.residual_rows.amax();
    }
    let [first, second] = sizes;
    let refined = second == 0.0 || second * second <= REFINED_ERROR * first * w.rhs.amax();
    if !refined {
        w.rhs.copy_from(&w.lambda_rhs);
        w.acc.copy_from_slice(&w.initial_acc);
    }
    refined
}

/// `acc -= W lambda` (the blocks of `W`, per row).
fn subtract_w(structure: &Structure, w: &[[f64; 6]], lambda: &[f64], acc: &mut [f64]) {
    for &(k, block, at) in &structure.blocks {
        let (x, l) = (&w[block], lambda[k]);
        let a: &mut [f64; 6] = (&mut acc[at..at + 6]).try_into().expect("a group's six twist entries");
        for t in 0..6 {
            a[t] -= x[t] * l;
        }
    }
}

/// `out = J a - target`, per row (the blocks of `J`).
fn constraint_residual(structure: &Structure, j: &[[f64; 6]], acc: &[f64], target: &[f64], out: &mut [f64]) {
    out.iter_mut().zip(target).for_each(|(o, t)| *o = -t);
    for &(k, block, at) in &structure.blocks {
        let (x, a) = (&j[block], &acc[at..at + 6]);
        out[k] += (x[0] * a[0] + x[1] * a[1]) + (x[2] * a[2] + x[3] * a[3]) + (x[4] * a[4] + x[5] * a[5]);
    }
}

/// `S = J W` from the blocks (rows share at most the groups of their blocks), both triangles.
fn assemble_schur(structure: &Structure, j: &[[f64; 6]], w: &[[f64; 6]], s: &mut DMatrix<f64>) {
    let s = s.as_mut_slice();
    s.fill(0.0);
    // each entry summed in a register over its groups (in the order `+=` on the zeroed entry
    // summed them, so the same value), then stored once: accumulating in `s` made each term
    // wait on the last one's store
    for (kl, lk, range) in &structure.pairs {
        let mut x = 0.0;
        for &[jk, wl] in &structure.terms[range.clone()] {
            x += j[jk].iter().zip(&w[wl]).map(|(a, b)| a * b).sum::<f64>();
        }
        s[*kl] = x;
        s[*lk] = x;
    }
}

/// A row's gradient blocks (of `groups`) times the stacked twists `x` (6 per moving group).
fn block_dot(blocks: &[[f64; 6]], groups: &[usize], x: &[f64]) -> f64 {
    blocks.iter().zip(groups).map(|(b, &i)| b.iter().zip(&x[6 * i..6 * i + 6]).map(|(a, b)| a * b).sum::<f64>()).sum()
}

fn read(layout: StateLayout, y: &[f64], c: &mut Configuration) {
    for i in 0..layout.groups {
        let p = &y[layout.position(i)];
        c.position_m[i] = Vector3::new(p[0], p[1], p[2]);
        let q = &y[layout.quaternion(i)];
        c.rotation[i] = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
    }
}

/// Overwrites a symmetric positive definite `S` by its Cholesky factor `L` (`S = L L^T`); false
/// when `S` is not positive definite (a pivot within `1e-14` of its largest diagonal entry).
/// `L`'s rows are kept in the storage's columns (its upper triangle): `S` is symmetric, so its
/// column-major storage is also its row-major one, and each dot product runs over contiguous
/// entries. `L`'s columns are copied into the lower triangle, where the forward substitution
/// reads them. The diagonal keeps `1 / L[i, i]`: the solves multiply instead of dividing, which
/// each substitution would wait on in turn.
fn cholesky_factor_in_place(s: &mut DMatrix<f64>) -> bool {
    let n = s.nrows();
    let scale = (0..n).map(|i| s[(i, i)].abs()).fold(0.0, f64::max);
    // a[i n + k] = L[i, k] for k <= i
    let a = s.as_mut_slice();
    for j in 0..n {
        let row_j = &a[j * n..j * n + j];
        let d = a[j * n + j] - dot(row_j, row_j);
        if d <= 1e-14 * scale || !d.is_finite() {
            return false;
        }
        let inverse = 1.0 / d.sqrt();
        a[j * n + j] = inverse;
        for i in j + 1..n {
            let x = a[i * n + j] - dot(&a[i * n..i * n + j], &a[j * n..j * n + j]);
            a[i * n + j] = x * inverse;
            // column j of L below the diagonal too, for the forward substitution (nothing reads
            // S's lower triangle)
            a[j * n + i] = a[i * n + j];
        }
    }
    true
}

/// `x . y` over their common length in four running sums: the factorisation's dot products are
/// short (at most the rows), and one running sum waits on each addition in turn.
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let mut sums = [0.0; 4];
    let (xc, yc) = (x.chunks_exact(4), y.chunks_exact(4));
    let tail: f64 = xc.remainder().iter().zip(yc.remainder()).map(|(a, b)| a * b).sum();
    for (a, b) in xc.zip(yc) {
        for k in 0..4 {
            sums[k] += a[k] * b[k];
        }
    }
    (sums[0] + sums[1]) + (sums[2] + sums[3]) + tail
}

/// Solves `L L^T x = b` in place with the factor of [`cholesky_factor_in_place`].
fn cholesky_solve_factored(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = l.nrows();
    let a = l.as_slice();
    let b = b.as_mut_slice();
    // L y = b by columns: each unknown waits on one multiply and subtract of the last, where
    // by rows it waited on a dot product over all before it (the substitution was 13 % of
    // `simulate`)
    for j in 0..n {
        let (x, rest) = b[j..].split_first_mut().expect("j < n");
        *x *= a[j * n + j];
        for (y, l) in rest.iter_mut().zip(&a[j * n + j + 1..(j + 1) * n]) {
            *y -= l * *x;
        }
    }
    for i in (0..n).rev() {
        let x = b[i] * a[i * n + i];
        b[i] = x;
        for (y, l) in b[..i].iter_mut().zip(&a[i * n..i * n + i]) {
            *y -= l * x;
        }
    }
}

#[cfg(test)]
mod tests;
