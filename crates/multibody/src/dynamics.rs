//! Forward dynamics over a road with diffsol (the only module that names diffsol's types).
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
//! `Jdot v` by central differences of `J v` along the motion (step 1e-6 s), `alpha`
//! ([`SolverConfig::baumgarte_per_s`]) keeps the position and velocity drift of the constraints
//! bounded; the drift is reported. Quaternions are normalised when read. The road is linear
//! between its samples (the hold of `docs/conventions.md`); the integrator stops at every sample
//! time (`set_stop_time`), where the outputs are taken, so each kink of the road input is a step
//! boundary. The Jacobian-vector product diffsol needs is a forward difference of the right-hand
//! side.

use crate::forces::{Inputs, applied_into};
use crate::mechanism::{Configuration, Mechanism};
use diffsol::{NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverConfig, OdeSolverMethod, OdeSolverStopReason, VectorCommon};
use nalgebra::{DMatrix, DVector, Quaternion, UnitQuaternion, Vector3};

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Variable-order BDF.
    Bdf,
    /// ESDIRK3(4).
    Esdirk34,
    /// TR-BDF2.
    TrBdf2,
}

/// Integrator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverConfig {
    /// (default: BDF) method.
    pub method: Method,
    /// (default: 1e-6) relative tolerance of diffsol's weighted RMS error norm.
    pub rtol: f64,
    /// (default: 1e-6: 1 um, 1 urad, 1 um/s, 1 urad/s) absolute tolerance, every state.
    pub atol: f64,
    /// (default: 60 1/s) Baumgarte rate: constraint violations decay like `t e^{-alpha t}`.
    pub baumgarte_per_s: f64,
    /// (default: 10_000_000) step budget.
    pub max_steps: usize,
    /// (default: true) stop the integrator at every road sample (each kink of the linearly
    /// held road is then a step boundary); false: step freely and interpolate the outputs.
    pub stop_at_samples: bool,
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig { method: Method::Bdf, rtol: 1e-6, atol: 1e-6, baumgarte_per_s: 60.0, max_steps: 10_000_000, stop_at_samples: true }
    }
}

/// Why a simulation failed.
#[derive(Debug, thiserror::Error)]
pub enum DynamicsError {
    /// The integrator failed.
    #[error("integration failed at t = {time_s:.6} s: {reason}")]
    Integrator {
        /// Simulation time reached, s.
        time_s: f64,
        /// diffsol's message.
        reason: String,
    },
    /// The static start could not be found.
    #[error(transparent)]
    Statics(#[from] crate::statics::SolveError),
}

/// Integrator statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Statistics {
    /// Accepted steps.
    pub number_of_steps: usize,
    /// Rejected steps (error test).
    pub number_of_error_test_failures: usize,
    /// Newton iterations.
    pub number_of_nonlinear_solver_iterations: usize,
    /// Jacobian / LU setups.
    pub number_of_linear_solver_setups: usize,
    /// Right-hand-side evaluations (including those for Jacobians).
    pub number_of_rhs_evaluations: usize,
}

/// A simulation's outputs at the road's sample times.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Sensor names.
    pub sensor_names: Vec<String>,
    /// Vertical kinematic accelerations per sensor, m/s^2 (row-major samples x sensors).
    pub accelerations_mps2: Vec<f64>,
    /// Vertical position per sensor, m (row-major).
    pub heights_m: Vec<f64>,
    /// Total mechanical energy at each sample, J ([`crate::forces::energy`]).
    pub energy_j: Vec<f64>,
    /// Largest constraint violation seen, m or rad.
    pub max_constraint_residual: f64,
    /// Integrator statistics.
    pub statistics: Statistics,
}

struct Model<'a> {
    /// The last right-hand side evaluated for the Jacobian-vector product: diffsol asks for
    /// `J v` column by column at one `(y, t)`, so `f(y)` is computed once per Jacobian.
    cache: std::cell::RefCell<(Vec<f64>, f64, Vec<f64>)>,
    m: &'a Mechanism,
    road: &'a [f64],
    rate_hz: f64,
    alpha: f64,
    evaluations: std::cell::Cell<usize>,
}

fn configuration(m: &Mechanism, y: &[f64]) -> Configuration {
    let n = m.moving();
    Configuration {
        position_m: (0..n).map(|i| Vector3::new(y[3 * i], y[3 * i + 1], y[3 * i + 2])).collect(),
        rotation: (0..n)
            .map(|i| {
                UnitQuaternion::from_quaternion(Quaternion::new(
                    y[3 * n + 4 * i],
                    y[3 * n + 4 * i + 1],
                    y[3 * n + 4 * i + 2],
                    y[3 * n + 4 * i + 3],
                ))
            })
            .collect(),
    }
}

impl Model<'_> {
    fn road_at(&self, t: f64) -> f64 {
        roadrec_road_sample(self.road, self.rate_hz, t)
    }

    /// Accelerations (twist rates) at state `y`, time `t`.
    fn accelerations(&self, y: &[f64], t: f64) -> (Configuration, Vec<f64>, DVector<f64>, f64) {
        self.evaluations.set(self.evaluations.get() + 1);
        let m = self.m;
        let n = m.moving();
        let c = configuration(m, y);
        let v: Vec<f64> = y[7 * n..13 * n].to_vec();
        let mut f = Vec::new();
        applied_into(m, &c, &v, &Inputs { road_m: self.road_at(t), gravity: true, tire: true }, &mut f);
        let mass = m.mass_matrix(&c);
        for i in 0..n {
            let w = Vector3::new(v[6 * i + 3], v[6 * i + 4], v[6 * i + 5]);
            let inertia = mass.fixed_view::<3, 3>(6 * i + 3, 6 * i + 3).into_owned();
            let gyro = w.cross(&(inertia * w));
            for k in 0..3 {
                f[6 * i + 3 + k] -= gyro[k];
            }
        }
        let j = m.constraint_jacobian(&c);
        let rows = j.nrows();
        let vv = DVector::from_column_slice(&v);
        let jv = &j * &vv;
        let h = 1e-6;
        let scaled: Vec<f64> = v.iter().map(|x| x * h).collect();
        let minus: Vec<f64> = v.iter().map(|x| -x * h).collect();
        let jdot_v = (m.constraint_jacobian(&c.perturbed(&scaled)) * &vv - m.constraint_jacobian(&c.perturbed(&minus)) * &vv) / (2.0 * h);
        let phi = DVector::from_vec(m.constraint_values(&c));
        let residual = phi.amax();
        // Schur complement of the block-diagonal mass matrix: S = J M^-1 J^T (rows x rows),
        // lambda = S^-1 (J M^-1 f - c), a = M^-1 (f - J^T lambda); a 46x46 LU becomes 6x6 block
        // inverses and a 22x22 Cholesky for the MacPherson corner
        let alpha = self.alpha;
        let c_rhs = -jdot_v - &jv * (2.0 * alpha) - &phi * (alpha * alpha);
        let mut m_inv = DMatrix::zeros(6 * n, 6 * n);
        for i in 0..n {
            let block = mass.fixed_view::<6, 6>(6 * i, 6 * i).into_owned();
            let inverse = block.try_inverse().unwrap_or_else(nalgebra::Matrix6::zeros);
            m_inv.fixed_view_mut::<6, 6>(6 * i, 6 * i).copy_from(&inverse);
        }
        let f = DVector::from_vec(f);
        let m_inv_f = &m_inv * &f;
        let m_inv_jt = &m_inv * j.transpose();
        let s = &j * &m_inv_jt;
        let b = &j * &m_inv_f - c_rhs;
        let lambda = match s.clone().cholesky() {
            Some(ch) => ch.solve(&b),
            None => s.svd(true, true).solve(&b, 1e-12).unwrap_or_else(|_| DVector::from_element(rows, f64::NAN)),
        };
        let solution = m_inv_f - m_inv_jt * lambda;
        (c, v, solution, residual)
    }

    fn rhs(&self, y: &[f64], t: f64, dy: &mut [f64]) {
        let n = self.m.moving();
        let (c, v, acc, _) = self.accelerations(y, t);
        for i in 0..n {
            dy[3 * i..3 * i + 3].copy_from_slice(&v[6 * i..6 * i + 3]);
            let q = c.rotation[i].quaternion();
            let w = Quaternion::new(0.0, v[6 * i + 3], v[6 * i + 4], v[6 * i + 5]);
            let dq = (w * q) * 0.5;
            dy[3 * n + 4 * i] = dq.w;
            dy[3 * n + 4 * i + 1] = dq.i;
            dy[3 * n + 4 * i + 2] = dq.j;
            dy[3 * n + 4 * i + 3] = dq.k;
        }
        for k in 0..6 * n {
            dy[7 * n + k] = acc[k];
        }
    }
}

/// The road height at `t` with the linear hold, clamped at the ends.
fn roadrec_road_sample(road: &[f64], rate_hz: f64, t: f64) -> f64 {
    let x = t * rate_hz;
    if x <= 0.0 {
        return road.first().copied().unwrap_or(0.0);
    }
    let k = (x + 1e-9).floor() as usize;
    if k + 1 >= road.len() {
        return road.last().copied().unwrap_or(0.0);
    }
    let fraction = (x - k as f64).max(0.0);
    road[k] + fraction * (road[k + 1] - road[k])
}

/// Simulates `m` from static equilibrium (road at its first sample) over `road` sampled at
/// `rate_hz`, recording the sensors at every sample.
///
/// # Errors
/// The static start fails; the integrator fails (with the time reached).
pub fn simulate(m: &Mechanism, road: &[f64], rate_hz: f64, config: &SolverConfig) -> Result<Recording, DynamicsError> {
    let start = crate::statics::equilibrium(m, road.first().copied().unwrap_or(0.0))?;
    let n = m.moving();
    let states = 13 * n;
    let mut y0 = vec![0.0; states];
    for i in 0..n {
        let p = start.configuration.position_m[i];
        let q = start.configuration.rotation[i].quaternion();
        y0[3 * i..3 * i + 3].copy_from_slice(&[p.x, p.y, p.z]);
        y0[3 * n + 4 * i..3 * n + 4 * i + 4].copy_from_slice(&[q.w, q.i, q.j, q.k]);
    }
    let model = Model {
        cache: std::cell::RefCell::new((Vec::new(), f64::NAN, Vec::new())),
        m,
        road,
        rate_hz,
        alpha: config.baumgarte_per_s,
        evaluations: std::cell::Cell::new(0),
    };
    let y_init = y0.clone();
    let problem = OdeBuilder::<NalgebraMat<f64>>::new()
        .rtol(config.rtol)
        .atol(vec![config.atol; states])
        .rhs_implicit(
            |y, _p, t, dy| model.rhs(y, t, dy),
            |y, _p, t, v, jv| {
                // forward difference of the right-hand side along v
                let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                if norm == 0.0 {
                    jv.iter_mut().for_each(|x| *x = 0.0);
                    return;
                }
                let y_norm = y.iter().map(|x| x * x).sum::<f64>().sqrt();
                let eps = 1e-7 * (1.0 + y_norm) / norm;
                let shifted: Vec<f64> = y.iter().zip(v).map(|(a, b)| a + eps * b).collect();
                let mut cache = model.cache.borrow_mut();
                if cache.1 != t || cache.0.as_slice() != y {
                    let mut f0 = vec![0.0; y.len()];
                    model.rhs(y, t, &mut f0);
                    *cache = (y.to_vec(), t, f0);
                }
                let mut f1 = vec![0.0; y.len()];
                model.rhs(&shifted, t, &mut f1);
                for k in 0..y.len() {
                    jv[k] = (f1[k] - cache.2[k]) / eps;
                }
            },
        )
        .init(move |_p, _t, y| y.copy_from_slice(&y_init), states)
        .build()
        .map_err(|e| DynamicsError::Integrator { time_s: 0.0, reason: e.to_string() })?;
    let samples = road.len();
    let mut recording = Recording {
        time_s: Vec::with_capacity(samples),
        sensor_names: m.sensors.iter().map(|(s, _)| s.clone()).collect(),
        accelerations_mps2: Vec::with_capacity(samples * m.sensors.len()),
        heights_m: Vec::with_capacity(samples * m.sensors.len()),
        energy_j: Vec::with_capacity(samples),
        max_constraint_residual: 0.0,
        statistics: Statistics::default(),
    };
    let record = |t: f64, y: &[f64], recording: &mut Recording| {
        let (c, v, acc, residual) = model.accelerations(y, t);
        recording.max_constraint_residual = recording.max_constraint_residual.max(residual);
        recording.time_s.push(t);
        recording.energy_j.push(crate::forces::energy(m, &c, &v, model.road_at(t)));
        for (_, a) in &m.sensors {
            let point = m.point(&c, a);
            let (vertical_acc, height) = if a.group == 0 {
                (0.0, point.z)
            } else {
                let i = a.group - 1;
                let arm = c.rotation[i] * a.offset_m;
                let w = Vector3::new(v[6 * i + 3], v[6 * i + 4], v[6 * i + 5]);
                let alpha = Vector3::new(acc[6 * i + 3], acc[6 * i + 4], acc[6 * i + 5]);
                let lin = Vector3::new(acc[6 * i], acc[6 * i + 1], acc[6 * i + 2]);
                ((lin + alpha.cross(&arm) + w.cross(&w.cross(&arm))).z, point.z)
            };
            recording.accelerations_mps2.push(vertical_acc);
            recording.heights_m.push(height);
        }
    };
    macro_rules! run {
        ($solver:expr) => {{
            let mut solver = $solver.map_err(|e| DynamicsError::Integrator { time_s: 0.0, reason: e.to_string() })?;
            *solver.config_mut().as_base_mut().maximum_number_timesteps = config.max_steps;
            record(0.0, &solver.state().y.inner().as_slice().to_vec(), &mut recording);
            let t_end = (samples - 1) as f64 / rate_hz;
            if !config.stop_at_samples && samples > 1 {
                solver.set_stop_time(t_end).map_err(|e| DynamicsError::Integrator { time_s: solver.state().t, reason: e.to_string() })?;
            }
            let mut k = 1;
            while k < samples {
                let t_stop = k as f64 / rate_hz;
                if config.stop_at_samples {
                    solver
                        .set_stop_time(t_stop)
                        .map_err(|e| DynamicsError::Integrator { time_s: solver.state().t, reason: e.to_string() })?;
                }
                let reached = loop {
                    if !config.stop_at_samples && solver.state().t >= t_stop {
                        break false;
                    }
                    match solver.step() {
                        Ok(OdeSolverStopReason::TstopReached) => break true,
                        Ok(_) => {}
                        Err(e) => return Err(DynamicsError::Integrator { time_s: solver.state().t, reason: e.to_string() }),
                    }
                };
                // record every sample the last step passed
                while k < samples && (k as f64 / rate_hz) <= solver.state().t + 1e-12 {
                    let t = k as f64 / rate_hz;
                    let y = if reached && (t - solver.state().t).abs() <= 1e-12 {
                        solver.state().y.inner().as_slice().to_vec()
                    } else {
                        solver
                            .interpolate(t)
                            .map_err(|e| DynamicsError::Integrator { time_s: t, reason: e.to_string() })?
                            .inner()
                            .as_slice()
                            .to_vec()
                    };
                    record(t, &y, &mut recording);
                    k += 1;
                }
            }
            let s = solver.get_statistics();
            recording.statistics = Statistics {
                number_of_steps: s.number_of_steps,
                number_of_error_test_failures: s.number_of_error_test_failures,
                number_of_nonlinear_solver_iterations: s.number_of_nonlinear_solver_iterations,
                number_of_linear_solver_setups: s.number_of_linear_solver_setups,
                number_of_rhs_evaluations: model.evaluations.get(),
            };
        }};
    }
    match config.method {
        Method::Bdf => run!(problem.bdf::<NalgebraLU<f64>>()),
        Method::Esdirk34 => run!(problem.esdirk34::<NalgebraLU<f64>>()),
        Method::TrBdf2 => run!(problem.tr_bdf2::<NalgebraLU<f64>>()),
    }
    Ok(recording)
}
