//! The `Plant` seam: road input in, sensor accelerations out, as a first-order system.
//!
//! Linear models ([`LinearPlant`], thesis eq. 4.4) and multibody mechanisms ([`MechanismPlant`])
//! implement it; the co-simulation and the offline recovery see only this trait. Sensors are
//! vertical kinematic accelerations (gravity removed), body first, then wheel, per corner: the
//! order of the acceleration CSV and of the controller's `H` columns.

use crate::integrate::SolverConfig;
use crate::{CouplingError, PlantProblem};
use nalgebra::{DMatrix, DVector, Vector3};
use roadrec_linear::{StateSpace, VehicleModel};
use roadrec_multibody::Mechanism;
use roadrec_multibody::dynamics::Dynamics;
use roadrec_multibody::forces::{Inputs, applied_into};
use roadrec_multibody::statics::{FD_STEP, Problem, equilibrium, linearise};
use std::ops::Range;

/// A vehicle model driven by road heights, observed through accelerometers.
pub trait Plant {
    /// Model name.
    fn name(&self) -> String;
    /// State size.
    fn states(&self) -> usize;
    /// Road inputs (one per wheel).
    fn inputs(&self) -> usize;
    /// Sensor column names (`body_acc_mps2`, `wheel_acc_mps2`, ...).
    fn sensor_names(&self) -> Vec<String>;
    /// Number of sensors (called per evaluation by the recovery systems: implementations
    /// count without allocating the names).
    fn sensors(&self) -> usize;
    /// State names with units.
    fn state_names(&self) -> Vec<String>;
    /// The state at rest in static equilibrium on constant road heights `road_m`.
    ///
    /// # Errors
    /// The static solve fails.
    fn equilibrium(&self, road_m: &[f64]) -> Result<Vec<f64>, CouplingError>;
    /// `dx` and the sensor accelerations at state `x` with road heights `road_m`; returns the
    /// largest constraint violation (0 for plants without constraints).
    fn evaluate(&mut self, x: &[f64], road_m: &[f64], dx: &mut [f64], acc_mps2: &mut [f64]) -> f64;
    /// The states that are velocities (m/s, rad/s); the others are positions, rotations or
    /// quaternion components.
    fn velocity_states(&self) -> Range<usize>;
    /// Absolute tolerance of each state for an error-controlled integrator: `config.atol` for
    /// positions, [`SolverConfig::atol_velocity`] for [`Plant::velocity_states`].
    fn absolute_tolerances(&self, config: &SolverConfig) -> Vec<f64> {
        let velocities = self.velocity_states();
        (0..self.states()).map(|k| if velocities.contains(&k) { config.atol_velocity() } else { config.atol }).collect()
    }
    /// The linearisation about static equilibrium on a flat road (states, road inputs, sensors):
    /// for gain stability checks, poles and frequency responses.
    ///
    /// # Errors
    /// The linearisation fails.
    fn linearised(&self) -> Result<StateSpace, CouplingError>;
    /// The multibody equations behind the plant, when it is a mechanism: for outputs that read
    /// its states (sensor heights, element forces).
    fn multibody(&self) -> Option<&Dynamics<'_>> {
        None
    }
    /// Whether the plant reports the kinks of its force laws ([`Plant::kink_signature`]).
    fn locates_kinks(&self) -> bool {
        false
    }
    /// Which side of each kink of its force laws (a damper table's nodes, a tire's lift-off)
    /// state `x` is on with road heights `road_m` ([`Dynamics::kink_signature`]); 0 for plants
    /// that report none.
    fn kink_signature(&mut self, _x: &[f64], _road_m: &[f64]) -> u64 {
        0
    }
}

/// A linear model (thesis eq. 4.4): `x' = A x + B w`, `y = C x + D w`, `x` measured from static
/// equilibrium.
pub struct LinearPlant {
    name: String,
    ss: StateSpace,
    sensor_names: Vec<String>,
    state_names: Vec<String>,
}

impl LinearPlant {
    /// The plant of a linear vehicle model.
    pub fn new(model: &VehicleModel) -> Self {
        let mut state_names = model.coordinates.clone();
        state_names.extend(model.coordinates.iter().map(|c| match c.strip_suffix("_m") {
            Some(base) => format!("{base}_rate_mps"),
            None => format!("{}_rate_per_s", c.trim_end_matches("_rad")),
        }));
        LinearPlant { name: model.name.to_string(), ss: model.state_space(), sensor_names: model.sensor_names.clone(), state_names }
    }

    /// The state-space matrices.
    pub fn state_space(&self) -> &StateSpace {
        &self.ss
    }
}

impl Plant for LinearPlant {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn states(&self) -> usize {
        self.ss.states()
    }
    fn inputs(&self) -> usize {
        self.ss.inputs()
    }
    fn sensor_names(&self) -> Vec<String> {
        self.sensor_names.clone()
    }
    fn sensors(&self) -> usize {
        self.sensor_names.len()
    }
    /// A linear model has no kinks to report.
    fn locates_kinks(&self) -> bool {
        true
    }
    fn state_names(&self) -> Vec<String> {
        self.state_names.clone()
    }
    fn velocity_states(&self) -> Range<usize> {
        // x = [coordinates, rates] (eq. 4.4)
        self.ss.states() / 2..self.ss.states()
    }
    fn equilibrium(&self, road_m: &[f64]) -> Result<Vec<f64>, CouplingError> {
        // A x + B w = 0
        let w = DVector::from_column_slice(road_m);
        let rhs = -(&self.ss.b * w);
        let x = self.ss.a.clone().lu().solve(&rhs).ok_or_else(|| crate::plant_error(&self.name(), PlantProblem::NoEquilibrium))?;
        Ok(x.as_slice().to_vec())
    }
    fn evaluate(&mut self, x: &[f64], road_m: &[f64], dx: &mut [f64], acc_mps2: &mut [f64]) -> f64 {
        let (a, b, c, d) = (&self.ss.a, &self.ss.b, &self.ss.c, &self.ss.d);
        for i in 0..a.nrows() {
            let mut s = 0.0;
            for j in 0..a.ncols() {
                s += a[(i, j)] * x[j];
            }
            for j in 0..b.ncols() {
                s += b[(i, j)] * road_m[j];
            }
            dx[i] = s;
        }
        for i in 0..c.nrows() {
            let mut s = 0.0;
            for j in 0..c.ncols() {
                s += c[(i, j)] * x[j];
            }
            for j in 0..d.ncols() {
                s += d[(i, j)] * road_m[j];
            }
            acc_mps2[i] = s;
        }
        0.0
    }
    fn linearised(&self) -> Result<StateSpace, CouplingError> {
        Ok(self.ss.clone())
    }
}

/// A multibody mechanism with its `body` and `wheel` sensors.
pub struct MechanismPlant<'a> {
    dynamics: Dynamics<'a>,
}

impl<'a> MechanismPlant<'a> {
    /// The plant of a mechanism; it needs sensors named `body` and `wheel`.
    ///
    /// # Errors
    /// A missing sensor; a singular inertia.
    pub fn new(m: &'a Mechanism) -> Result<Self, CouplingError> {
        Ok(MechanismPlant { dynamics: Dynamics::with_sensors(m, &["body", "wheel"])? })
    }

    /// The equations of motion.
    pub fn dynamics(&self) -> &Dynamics<'a> {
        &self.dynamics
    }
}

impl Plant for MechanismPlant<'_> {
    fn name(&self) -> String {
        self.dynamics.mechanism.name.clone()
    }
    fn states(&self) -> usize {
        self.dynamics.states()
    }
    fn inputs(&self) -> usize {
        1
    }
    fn sensor_names(&self) -> Vec<String> {
        vec!["body_acc_mps2".into(), "wheel_acc_mps2".into()]
    }
    fn sensors(&self) -> usize {
        2
    }
    fn state_names(&self) -> Vec<String> {
        self.dynamics.state_names()
    }
    fn velocity_states(&self) -> Range<usize> {
        self.dynamics.velocity_states()
    }
    fn equilibrium(&self, road_m: &[f64]) -> Result<Vec<f64>, CouplingError> {
        Ok(self.dynamics.equilibrium_state(road_m[0])?)
    }
    fn evaluate(&mut self, x: &[f64], road_m: &[f64], dx: &mut [f64], acc_mps2: &mut [f64]) -> f64 {
        self.dynamics.derivative(x, road_m[0], dx, acc_mps2)
    }
    fn linearised(&self) -> Result<StateSpace, CouplingError> {
        mechanism_state_space(self.dynamics.mechanism)
    }
    fn multibody(&self) -> Option<&Dynamics<'_>> {
        Some(&self.dynamics)
    }
    fn locates_kinks(&self) -> bool {
        true
    }
    fn kink_signature(&mut self, x: &[f64], road_m: &[f64]) -> u64 {
        self.dynamics.kink_signature(x, road_m[0])
    }
}

/// The linearisation of a mechanism about static equilibrium in the independent coordinates
/// `q` of the constraint null space `N` (twists `= N q`, [`linearise`]): `x = [q, q']`,
/// `M q'' + C q' + K q = F w` with `F = N^T df/dw` (central difference in the road height),
/// outputs the body and wheel vertical accelerations `g^T N q''` (`g`: gradient of the sensor
/// point's height; second-order velocity terms vanish at rest).
///
/// # Errors
/// A failed static solve or a singular reduced mass matrix.
pub fn mechanism_state_space(m: &Mechanism) -> Result<StateSpace, CouplingError> {
    state_space_about(m, &equilibrium(m, 0.0)?)
}

/// As [`mechanism_state_space`], about the equilibrium displaced by `travel_m` of wheel travel
/// under a dead load ([`roadrec_multibody::kinematics::loaded_equilibrium`]); also returns the
/// travel reached, m.
///
/// # Errors
/// A failed static solve or a singular reduced mass matrix.
pub fn mechanism_state_space_at(m: &Mechanism, travel_m: f64) -> Result<(StateSpace, f64), CouplingError> {
    let (solution, reached) = roadrec_multibody::kinematics::loaded_equilibrium(m, travel_m).map_err(|e| crate::plant_error(&m.name, e))?;
    Ok((state_space_about(m, &solution)?, reached))
}

fn state_space_about(m: &Mechanism, start: &roadrec_multibody::statics::Solution) -> Result<StateSpace, CouplingError> {
    let problem = Problem::default();
    let lin = linearise(m, &problem, start)?;
    let n = m.moving();
    let dof = lin.basis.ncols();
    let zero = vec![0.0; 6 * n];
    let mut plus = Vec::new();
    let mut minus = Vec::new();
    applied_into(m, &start.configuration, &zero, &Inputs { road_m: FD_STEP, ..Default::default() }, &mut plus);
    applied_into(m, &start.configuration, &zero, &Inputs { road_m: -FD_STEP, ..Default::default() }, &mut minus);
    let df = DVector::from_iterator(6 * n, plus.iter().zip(&minus).map(|(p, q)| (p - q) / (2.0 * FD_STEP)));
    let f = lin.basis.transpose() * df;
    let m_inv = lin.mass.clone().try_inverse().ok_or_else(|| crate::plant_error(&m.name, PlantProblem::SingularMass))?;
    let mut a = DMatrix::zeros(2 * dof, 2 * dof);
    a.view_mut((0, dof), (dof, dof)).fill_with_identity();
    let mk = -(&m_inv * &lin.stiffness);
    let mc = -(&m_inv * &lin.damping);
    a.view_mut((dof, 0), (dof, dof)).copy_from(&mk);
    a.view_mut((dof, dof), (dof, dof)).copy_from(&mc);
    let mf = &m_inv * &f;
    let mut b = DMatrix::zeros(2 * dof, 1);
    b.view_mut((dof, 0), (dof, 1)).copy_from(&mf);
    let mut c = DMatrix::zeros(2, 2 * dof);
    let mut d = DMatrix::zeros(2, 1);
    for (row, name) in ["body", "wheel"].iter().enumerate() {
        let (_, at) = m.sensors.iter().find(|(s, _)| s == name).ok_or_else(|| crate::plant_error(&m.name, PlantProblem::NoSensor(name)))?;
        let mut g = DVector::zeros(6 * n);
        if at.group > 0 {
            let i = at.group - 1;
            let arm = start.configuration.rotation[i] * at.offset_m;
            g[6 * i + 2] = 1.0;
            let r = arm.cross(&Vector3::z());
            for k in 0..3 {
                g[6 * i + 3 + k] = r[k];
            }
        }
        let gn = lin.basis.transpose() * g;
        for j in 0..dof {
            c[(row, j)] = (gn.transpose() * mk.column(j))[0];
            c[(row, dof + j)] = (gn.transpose() * mc.column(j))[0];
        }
        d[(row, 0)] = gn.dot(&mf);
    }
    Ok(StateSpace { a, b, c, d })
}

/// The equivalent linear quarter car of a mechanism (thesis Table 6.1 logic, eqs. 5.2-5.4): the
/// sprung mass of the body group and the tire stiffness kept, spring, damper and unsprung mass
/// chosen so the quarter car has the mechanism's linearised body and wheel frequencies and body
/// damping ratio (its two lowest oscillatory modes).
///
/// # Errors
/// No tire, no body corner, fewer than two oscillatory modes, a failed static solve.
pub fn equivalent_quarter_car(
    m: &Mechanism,
) -> Result<(roadrec_linear::models::QuarterCarParams, roadrec_linear::equivalent::Frequencies), CouplingError> {
    use roadrec_linear::equivalent::{Frequencies, from_frequencies};
    let start = equilibrium(m, 0.0)?;
    let lin = linearise(m, &Problem::default(), &start)?;
    let modes = roadrec_linear::modal::modes(&lin.state_matrix).map_err(|e| crate::plant_error(&m.name, e))?;
    let oscillatory: Vec<_> = modes.iter().filter(|x| x.damping_ratio < 1.0).collect();
    if oscillatory.len() < 2 {
        return Err(crate::plant_error(&m.name, PlantProblem::FewModes));
    }
    let (body, wheel) = (oscillatory[0], oscillatory[1]);
    let (body_group, _) = roadrec_multibody::kinematics::corner(m).map_err(|e| crate::plant_error(&m.name, e))?;
    let sprung = m.groups[body_group].mass_kg;
    let tire = m.tire().ok_or_else(|| crate::plant_error(&m.name, PlantProblem::NoElement("tire")))?.stiffness_n_per_m;
    let f = Frequencies {
        body_frequency_hz: body.frequency_hz,
        wheel_frequency_hz: wheel.frequency_hz,
        body_damping_ratio: body.damping_ratio,
    };
    let params = from_frequencies(&f, sprung, tire).map_err(|e| crate::plant_error(&m.name, e))?;
    Ok((params, f))
}

/// How well a fitted equivalent reproduces its mechanism's linearisation.
#[derive(Debug, Clone, PartialEq)]
pub struct EquivalentFit {
    /// Share of the linearised corner's body and wheel acceleration variance (each channel
    /// weighted by its inverse RMS) that the quarter car reproduces.
    pub explained_variance: f64,
    /// RMS of the body and wheel residuals relative to each channel's RMS.
    pub relative_rms: [f64; 2],
}

/// The excitation of the fitted equivalent: a road whose height falls as `1/f` (an ISO 8608
/// `w = 2` road at constant speed) from [`FIT_BAND_HZ`]`[0]` to `[1]` in 0.1 Hz steps with
/// fixed phases, sampled at [`FIT_RATE_HZ`] for [`FIT_DURATION_S`].
pub const FIT_BAND_HZ: [f64; 2] = [0.2, 40.0];
/// Sample rate of the fit, Hz.
pub const FIT_RATE_HZ: f64 = 512.0;
/// Length of the fit's record, s.
pub const FIT_DURATION_S: f64 = 20.0;

/// A linear quarter car fitted to the road-to-sensor response of a mechanism's linearisation
/// (body and wheel), so that sensor participation is matched as well as frequencies: the
/// quarter car's accelerations are fitted in least squares
/// ([`roadrec_linear::identify`], Levenberg-Marquardt with exact derivatives) to those of
/// [`mechanism_state_space`] driven by a `w = 2` multisine road ([`FIT_BAND_HZ`]), each channel
/// weighted by its inverse RMS so the body counts as much as the wheel. The sprung mass of the
/// body group is held (accelerations fix ratios only); the start is the thesis equivalent
/// ([`equivalent_quarter_car`]).
///
/// # Errors
/// As [`equivalent_quarter_car`]; a failed fit.
pub fn fitted_quarter_car(m: &Mechanism) -> Result<(roadrec_linear::models::QuarterCarParams, EquivalentFit), CouplingError> {
    use roadrec_linear::identify::{Record, Settings, VehicleParameters, identify};
    let (start, _) = equivalent_quarter_car(m)?;
    let ss = mechanism_state_space(m)?;
    let samples = (FIT_DURATION_S * FIT_RATE_HZ) as usize;
    let tones: Vec<f64> = (0..).map(|i| FIT_BAND_HZ[0] + 0.1 * i as f64).take_while(|f| *f <= FIT_BAND_HZ[1]).collect();
    // Schroeder phases keep the multisine's crest factor low
    let road: Vec<f64> = (0..samples)
        .map(|k| {
            let t = k as f64 / FIT_RATE_HZ;
            tones
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    let phase = std::f64::consts::PI * (i * (i + 1)) as f64 / tones.len() as f64;
                    1e-4 / f * (2.0 * std::f64::consts::PI * f * t + phase).sin()
                })
                .sum()
        })
        .collect();
    let fail = |e: roadrec_linear::LinearError| crate::plant_error(&m.name, e);
    let sim = roadrec_linear::recovery::simulate(&ss, &road, 1, FIT_RATE_HZ, roadrec_signal::Hold::Linear).map_err(fail)?;
    let rms = |i: usize| (sim.outputs.iter().skip(i).step_by(2).map(|v| v * v).sum::<f64>() / samples as f64).sqrt();
    let (body_rms, wheel_rms) = (rms(0), rms(1));
    let model = VehicleParameters::new(start).map_err(fail)?;
    let keys = roadrec_linear::identify::Parametrised::keys(&model).to_vec();
    let free: Vec<usize> = (0..keys.len()).filter(|&i| keys[i] != "sprung_mass_kg").collect();
    let record = Record {
        inputs: &road,
        measured: &sim.outputs,
        outputs: vec![0, 1],
        rate_hz: FIT_RATE_HZ,
        hold: roadrec_signal::Hold::Linear,
        weights: vec![1.0 / body_rms, 1.0 / wheel_rms],
    };
    let fit =
        identify(&model, &model.values().map_err(fail)?, &free, &record, Settings { bias: false, ..Settings::default() }).map_err(fail)?;
    let value = |key: &str| fit.values[keys.iter().position(|k| k == key).expect("a quarter-car key")];
    let params = roadrec_linear::models::QuarterCarParams {
        sprung_mass_kg: value("sprung_mass_kg"),
        unsprung_mass_kg: value("unsprung_mass_kg"),
        spring_stiffness_n_per_m: value("spring_stiffness_n_per_m"),
        damping_ns_per_m: value("damping_ns_per_m"),
        tire_stiffness_n_per_m: value("tire_stiffness_n_per_m"),
    };
    let relative_rms = [fit.channel_rms_mps2[0] / body_rms, fit.channel_rms_mps2[1] / wheel_rms];
    Ok((params, EquivalentFit { explained_variance: fit.explained_variance, relative_rms }))
}

/// A multibody mechanism in minimal coordinates ([`roadrec_multibody::minimal`]): the same
/// mechanics as [`MechanismPlant`] with `2 d` states and the constraints held exactly. Not yet
/// what the commands run: as built it costs more per evaluation than the maximal form saves
/// in the integrator (README, "Minimal coordinates, measured").
pub struct MinimalPlant<'a> {
    minimal: roadrec_multibody::minimal::Minimal<'a>,
}

impl<'a> MinimalPlant<'a> {
    /// The plant of a mechanism in minimal coordinates; it needs sensors named `body` and `wheel`.
    ///
    /// # Errors
    /// A missing sensor; a singular inertia; redundant constraint rows.
    pub fn new(m: &'a Mechanism) -> Result<Self, CouplingError> {
        let minimal =
            roadrec_multibody::minimal::Minimal::with_sensors(m, &["body", "wheel"]).map_err(|e| crate::plant_error(&m.name, e))?;
        Ok(MinimalPlant { minimal })
    }

    /// The equations of motion in minimal coordinates (for the maximal state of a minimal
    /// one, [`roadrec_multibody::minimal::Minimal::full_state`]).
    pub fn minimal(&mut self) -> &mut roadrec_multibody::minimal::Minimal<'a> {
        &mut self.minimal
    }
}

impl Plant for MinimalPlant<'_> {
    fn name(&self) -> String {
        self.minimal.dynamics().mechanism.name.clone()
    }
    fn states(&self) -> usize {
        self.minimal.states()
    }
    fn inputs(&self) -> usize {
        1
    }
    fn sensor_names(&self) -> Vec<String> {
        vec!["body_acc_mps2".into(), "wheel_acc_mps2".into()]
    }
    fn sensors(&self) -> usize {
        2
    }
    fn state_names(&self) -> Vec<String> {
        self.minimal.state_names()
    }
    fn velocity_states(&self) -> Range<usize> {
        self.minimal.velocity_states()
    }
    fn equilibrium(&self, road_m: &[f64]) -> Result<Vec<f64>, CouplingError> {
        Ok(self.minimal.equilibrium_state(road_m[0])?)
    }
    fn evaluate(&mut self, x: &[f64], road_m: &[f64], dx: &mut [f64], acc_mps2: &mut [f64]) -> f64 {
        self.minimal.derivative(x, road_m[0], dx, acc_mps2)
    }
    fn linearised(&self) -> Result<StateSpace, CouplingError> {
        mechanism_state_space(self.minimal.dynamics().mechanism)
    }
    fn locates_kinks(&self) -> bool {
        true
    }
    fn kink_signature(&mut self, x: &[f64], road_m: &[f64]) -> u64 {
        self.minimal.kink_signature(x, road_m[0])
    }
}
