//! The thesis's section 6.2 with nonlinear corners: test and recovery models through the
//! controller in one integrator (`roadrec-coupling`), per case and road; and the integrator
//! accuracy study (work against precision for BDF, ESDIRK34 and TR-BDF2, with rapier's fixed
//! steps on the test model alone).

use crate::{StudyConfig, StudyError, plots};
use roadrec_coupling::Measurement;
use roadrec_coupling::cosim::{
    Formulation, RECORDING_STEPS_PER_SAMPLE, SAMPLED_INTEGRATION_TOLERANCE, SAMPLED_STEPS_PER_SAMPLE, cosim, recover, simulate,
};
use roadrec_coupling::integrate::{Method, OFFLINE_VELOCITY_ATOL_SCALE_PER_S, Run, SolverConfig, Statistics};
use roadrec_coupling::metrics::{Highpass, compare};
use roadrec_coupling::plant::{LinearPlant, MechanismPlant, Plant, equivalent_quarter_car};
use roadrec_linear::models::QuarterCarParams;
use roadrec_linear::recovery::Gains;
use roadrec_road::io::write_atomic;
use roadrec_road::{Profile, classify, iri};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A row of the section 6.2 table: which test and recovery models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Case {
    /// Linear quarter car (Table 4.1) as both, through the integrator.
    LinearPair,
    /// Double-wishbone test corner, its equivalent linear quarter car recovering (Fig. 5.7).
    DoubleWishboneEquivalentLinear,
    /// Double wishbone as both.
    DoubleWishbonePair,
    /// MacPherson as both.
    MacphersonPair,
    /// MacPherson as both, the controller in its high-gain limit (index-1 DAE, `u` algebraic).
    MacphersonPairDae,
    /// MacPherson accelerations recorded first, then recovered offline by the MacPherson model
    /// (section 6.2.2's "pre-calculated accelerations") in the sampled formulation: the road held
    /// linearly, each sample solved at its sample time.
    MacphersonOffline,
    /// The same recording recovered by the controller ODE from linearly interpolated
    /// accelerations (the thesis's form).
    MacphersonOfflineOde,
}

impl Case {
    /// Every case, in table order.
    pub const ALL: [Case; 7] = [
        Case::LinearPair,
        Case::DoubleWishboneEquivalentLinear,
        Case::DoubleWishbonePair,
        Case::MacphersonPair,
        Case::MacphersonPairDae,
        Case::MacphersonOffline,
        Case::MacphersonOfflineOde,
    ];

    /// Name used in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Case::LinearPair => "linear-pair",
            Case::DoubleWishboneEquivalentLinear => "double-wishbone-equivalent-linear",
            Case::DoubleWishbonePair => "double-wishbone-pair",
            Case::MacphersonPair => "macpherson-pair",
            Case::MacphersonPairDae => "macpherson-pair-dae",
            Case::MacphersonOffline => "macpherson-offline",
            Case::MacphersonOfflineOde => "macpherson-offline-ode",
        }
    }
}

/// One case on one road.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Case.
    pub case: Case,
    /// Road name.
    pub road: String,
    /// Samples.
    pub samples: usize,
    /// Unfiltered max error, mm.
    pub max_error_mm: f64,
    /// Unfiltered RMS error, mm.
    pub rms_error_mm: f64,
    /// Max error after the high pass on both roads, mm.
    pub max_error_filtered_mm: f64,
    /// RMS error after the high pass, mm.
    pub rms_error_filtered_mm: f64,
    /// IRI of the true road, m/km.
    pub iri_true_m_per_km: f64,
    /// IRI of the recovered road, m/km.
    pub iri_recovered_m_per_km: f64,
    /// Integrator statistics (the offline case: the recording's and the recovery's, summed).
    pub statistics: Statistics,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Why the case failed (metrics are NaN then).
    pub failure: Option<String>,
}

impl CaseResult {
    /// A case that did not run or failed, with the reason (metrics NaN).
    pub fn not_run(case: Case, road: &str, samples: usize, reason: String) -> Self {
        let nan = f64::NAN;
        CaseResult {
            case,
            road: road.to_string(),
            samples,
            max_error_mm: nan,
            rms_error_mm: nan,
            max_error_filtered_mm: nan,
            rms_error_filtered_mm: nan,
            iri_true_m_per_km: nan,
            iri_recovered_m_per_km: nan,
            statistics: Statistics::default(),
            wall_time_s: 0.0,
            real_time_factor: nan,
            failure: Some(reason),
        }
    }
}

/// Largest suspension travel `|z_body - z_wheel|` per road, m, of the double wishbone's
/// equivalent linear quarter car driven exactly over it (about a millisecond per road).
///
/// # Errors
/// The equivalent cannot be built.
pub fn travel_estimates(roads: &[roadrec_road::TimedRoad], rate_hz: f64) -> Result<Vec<f64>, StudyError> {
    let m = crate::builtin_mechanism("double-wishbone")?;
    let (params, _) = equivalent_quarter_car(&m).map_err(coupling)?;
    let ss = params.model()?.state_space();
    roads
        .iter()
        .map(|r| {
            let sim = roadrec_linear::recovery::simulate(&ss, &r.elevation_m, 1, rate_hz, roadrec_signal::Hold::Linear)?;
            Ok(sim.states.chunks(sim.state_count).map(|x| (x[0] - x[1]).abs()).fold(0.0, f64::max))
        })
        .collect()
}

/// One point of the work-precision study.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyPoint {
    /// Method.
    pub method: Method,
    /// Relative tolerance (absolute: `rtol`, m or rad).
    pub rtol: f64,
    /// Max |u - u_reference|, mm.
    pub max_difference_mm: f64,
    /// Statistics.
    pub statistics: Statistics,
    /// Wall time, s.
    pub wall_time_s: f64,
}

fn coupling(e: impl Into<roadrec_coupling::CouplingError>) -> StudyError {
    StudyError::Coupling(e.into())
}

fn sum(a: Statistics, b: Statistics) -> Statistics {
    Statistics {
        number_of_steps: a.number_of_steps + b.number_of_steps,
        number_of_error_test_failures: a.number_of_error_test_failures + b.number_of_error_test_failures,
        number_of_nonlinear_solver_iterations: a.number_of_nonlinear_solver_iterations + b.number_of_nonlinear_solver_iterations,
        number_of_nonlinear_solver_fails: a.number_of_nonlinear_solver_fails + b.number_of_nonlinear_solver_fails,
        number_of_linear_solver_setups: a.number_of_linear_solver_setups + b.number_of_linear_solver_setups,
        number_of_jacobian_evaluations: a.number_of_jacobian_evaluations + b.number_of_jacobian_evaluations,
        number_of_rhs_evaluations: a.number_of_rhs_evaluations + b.number_of_rhs_evaluations,
        number_of_interval_integrations: a.number_of_interval_integrations + b.number_of_interval_integrations,
        number_of_relaxed_samples: a.number_of_relaxed_samples + b.number_of_relaxed_samples,
    }
}

/// Runs one case over `truth` (starting at 0) sampled at `rate_hz`: the recovered road and the
/// integrator statistics.
///
/// # Errors
/// Model, gain or integrator failures.
pub fn recover_case(
    case: Case,
    truth: &[f64],
    rate_hz: f64,
    gains: &Gains,
    solver: &SolverConfig,
) -> Result<(Vec<f64>, Statistics), StudyError> {
    recover_case_measured(case, truth, rate_hz, gains, solver, &Measurement::default())
}

/// [`recover_case`] with accelerometer imperfections on the measured accelerations.
///
/// # Errors
/// As [`recover_case`].
pub fn recover_case_measured(
    case: Case,
    truth: &[f64],
    rate_hz: f64,
    gains: &Gains,
    solver: &SolverConfig,
    measurement: &Measurement,
) -> Result<(Vec<f64>, Statistics), StudyError> {
    recover_case_recorded(case, truth, rate_hz, gains, solver, measurement, None)
}

/// The MacPherson test corner's recording of a road for the offline cases: its clean
/// accelerations (body, wheel interleaved), the integration's statistics and wall time, and the
/// settings it was taken at.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Body and wheel accelerations per sample, m/s^2.
    pub accelerations_mps2: Vec<f64>,
    /// The recording integration's statistics.
    pub statistics: Statistics,
    /// Its wall time, s.
    pub wall_time_s: f64,
    /// The settings it was taken at.
    pub solver: SolverConfig,
}

/// An offline case's recording and recovery settings from the study's `solver` (`None` for
/// the cases that record nothing). Both offline cases record at 1e-8 with velocities held to
/// the position tolerance, by `simulate`'s default integration of a multibody corner, so at the
/// study's default 1e-6 they share one recording per road.
pub fn offline_solvers(case: Case, solver: &SolverConfig) -> Option<(SolverConfig, SolverConfig)> {
    // both hold velocities to the position tolerance (OFFLINE_VELOCITY_ATOL_SCALE_PER_S):
    // nothing cancels a recovery's integration error, which drifts. The recording's step budget
    // is the sampled case's in both (a cap, not a setting: drivable roads take 12-15 steps per
    // sample at 1e-8)
    let budget = solver.max_steps * SAMPLED_STEP_BUDGET_FACTOR;
    match case {
        Case::MacphersonOffline => {
            // recording and recovery at the sampled formulation's tolerance, the recording as
            // `simulate` takes it (Radau collocation at one step per sample, refined around the
            // damper's kinks); the step budget is the study's five times over
            let t = SAMPLED_INTEGRATION_TOLERANCE;
            let s = SolverConfig {
                rtol: t,
                atol: t,
                velocity_atol_scale_per_s: OFFLINE_VELOCITY_ATOL_SCALE_PER_S,
                max_steps: budget,
                ..*solver
            }
            .collocation(RECORDING_STEPS_PER_SAMPLE, true);
            // recovered as `recover` does by default: Radau collocation, one step per sample,
            // refined around the damper's kinks
            let recovery = s.collocation(SAMPLED_STEPS_PER_SAMPLE, true);
            Some((s, recovery))
        }
        Case::MacphersonOfflineOde => {
            // the recording plays the measurement: taken 100 times tighter than the recovery, so
            // the figures are the recovery's (at the recovery's own tolerance the recording's
            // error turns into drift: 0.70 mm instead of 0.47 mm on D-E)
            let s = SolverConfig { velocity_atol_scale_per_s: OFFLINE_VELOCITY_ATOL_SCALE_PER_S, ..*solver };
            let recording = SolverConfig { rtol: s.rtol * 1e-2, atol: s.atol * 1e-2, max_steps: budget, ..s }
                .collocation(RECORDING_STEPS_PER_SAMPLE, true);
            Some((recording, s))
        }
        _ => None,
    }
}

/// Records the MacPherson test corner over `truth` at `solver` (an offline case's recording).
///
/// # Errors
/// Model or integrator failures.
pub fn record_offline(truth: &[f64], rate_hz: f64, solver: &SolverConfig) -> Result<Recording, StudyError> {
    let clock = std::time::Instant::now();
    let m = crate::builtin_mechanism("macpherson")?;
    let mut test = MechanismPlant::new(&m).map_err(coupling)?;
    let recorded: Run = simulate(&mut test, truth, rate_hz, solver, &mut |_| {}).map_err(coupling)?;
    let accelerations_mps2 = recorded.interleaved(&test.sensor_names()).map_err(coupling)?;
    Ok(Recording { accelerations_mps2, statistics: recorded.statistics, wall_time_s: clock.elapsed().as_secs_f64(), solver: *solver })
}

/// [`recover_case_measured`] with an offline case's recording taken already (used when its
/// settings are the case's, [`offline_solvers`]; recorded anew otherwise).
///
/// # Errors
/// As [`recover_case`].
pub fn recover_case_recorded(
    case: Case,
    truth: &[f64],
    rate_hz: f64,
    gains: &Gains,
    solver: &SolverConfig,
    measurement: &Measurement,
    recording: Option<&Recording>,
) -> Result<(Vec<f64>, Statistics), StudyError> {
    let quarter = QuarterCarParams::default().model()?;
    let formulation = if case == Case::MacphersonPairDae { Formulation::HighGainDae } else { Formulation::Ode };
    let pair = |test: &mut dyn Plant, recovery: &mut dyn Plant| -> Result<(Vec<f64>, Statistics), StudyError> {
        let run = cosim(test, recovery, gains, truth, rate_hz, formulation, measurement, solver, &mut |_| {}).map_err(coupling)?;
        Ok((run.require("road_m").map_err(coupling)?, run.statistics))
    };
    match case {
        Case::LinearPair => pair(&mut LinearPlant::new(&quarter), &mut LinearPlant::new(&quarter)),
        Case::DoubleWishboneEquivalentLinear => {
            let m = crate::builtin_mechanism("double-wishbone")?;
            let (params, _) = equivalent_quarter_car(&m).map_err(coupling)?;
            pair(&mut MechanismPlant::new(&m).map_err(coupling)?, &mut LinearPlant::new(&params.model()?))
        }
        Case::DoubleWishbonePair | Case::MacphersonPair | Case::MacphersonPairDae => {
            let m = crate::builtin_mechanism(if case == Case::DoubleWishbonePair { "double-wishbone" } else { "macpherson" })?;
            pair(&mut MechanismPlant::new(&m).map_err(coupling)?, &mut MechanismPlant::new(&m).map_err(coupling)?)
        }
        Case::MacphersonOffline | Case::MacphersonOfflineOde => {
            let Some((recording_solver, solver)) = offline_solvers(case, solver) else { unreachable!("an offline case") };
            let own;
            let recording = match recording {
                Some(r) if r.solver == recording_solver => r,
                _ => {
                    own = record_offline(truth, rate_hz, &recording_solver)?;
                    &own
                }
            };
            let accelerations = measurement.apply(&recording.accelerations_mps2, 2).map_err(coupling)?;
            let m = crate::builtin_mechanism("macpherson")?;
            let mut recovery = MechanismPlant::new(&m).map_err(coupling)?;
            let formulation = if case == Case::MacphersonOffline { Formulation::Sampled } else { Formulation::Ode };
            let run = recover(&mut recovery, gains, &accelerations, rate_hz, formulation, &solver, &mut |_| {}).map_err(coupling)?;
            Ok((run.require("road_m").map_err(coupling)?, sum(recording.statistics, run.statistics)))
        }
    }
}

/// The sampled offline case's step budget as a multiple of the study's: its tolerance is 100
/// times tighter and it integrates each interval about 2.5 times.
pub const SAMPLED_STEP_BUDGET_FACTOR: usize = 5;

/// Runs a case on a road and writes its CSV and plots into `out`; an offline case uses
/// `recording` when it was taken at its settings ([`record_offline`], [`offline_solvers`]), and
/// its wall time then includes the recording's.
///
/// # Errors
/// As [`recover_case`]; output files.
pub fn run_case(
    case: Case,
    road: &str,
    distance_m: &[f64],
    truth: &[f64],
    config: &StudyConfig,
    out: &Path,
    recording: Option<&Recording>,
) -> Result<CaseResult, StudyError> {
    let gains = Gains::per_corner_sized(1, 2, 1, config.g_per_s, config.h_per_s);
    let clock = std::time::Instant::now();
    let solver = config.solver(truth.len());
    // a shared recording's time counts in each case that uses it, as if it had recorded alone
    let shared_s = recording.filter(|r| offline_solvers(case, &solver).is_some_and(|(s, _)| s == r.solver)).map_or(0.0, |r| r.wall_time_s);
    let outcome = recover_case_recorded(case, truth, config.rate_hz, &gains, &solver, &Measurement::default(), recording);
    let (recovered, statistics) = match outcome {
        Ok(r) => r,
        Err(e) => {
            // reported in the table, not fatal for the study
            let mut r = CaseResult::not_run(case, road, truth.len(), e.to_string());
            r.wall_time_s = clock.elapsed().as_secs_f64() + shared_s;
            return Ok(r);
        }
    };
    let wall_time_s = clock.elapsed().as_secs_f64() + shared_s;
    let c = compare(truth, &recovered, config.rate_hz, Some(Highpass { order: config.highpass_order, cutoff_hz: config.highpass_hz }))?;
    let filtered = c.filtered.unwrap_or_default();
    let (tf, rf) = (c.truth_filtered.unwrap_or_default(), c.recovered_filtered.unwrap_or_default());
    let true_profile = Profile::new(distance_m.to_vec(), truth.to_vec())?;
    let recovered_profile = Profile::new(distance_m.to_vec(), recovered.clone())?;
    let stem = format!("{}_{}", case.name(), road.replace(['/', ' '], "_"));
    let mut csv = String::from("time_s,distance_m,road_true_m,road_m,road_true_filtered_m,road_filtered_m\n");
    for k in 0..truth.len() {
        csv.push_str(&format!(
            "{:.9},{:.9},{:.12e},{:.12e},{:.12e},{:.12e}\n",
            k as f64 / config.rate_hz,
            distance_m[k],
            truth[k],
            recovered[k],
            tf[k],
            rf[k]
        ));
    }
    write_atomic(&out.join(format!("{stem}.csv")), csv.as_bytes())?;
    let title = format!("{} on {road}", case.name());
    plots::profile(&out.join(format!("{stem}_profile.png")), &title, distance_m, truth, &recovered)?;
    plots::psd(
        &out.join(format!("{stem}_psd.png")),
        &title,
        &classify::profile_psd(&true_profile)?,
        &classify::profile_psd(&recovered_profile)?,
    )?;
    let duration = truth.len().saturating_sub(1) as f64 / config.rate_hz;
    Ok(CaseResult {
        case,
        road: road.to_string(),
        samples: truth.len(),
        max_error_mm: c.raw.max_error_m * 1e3,
        rms_error_mm: c.raw.rms_error_m * 1e3,
        max_error_filtered_mm: filtered.max_error_m * 1e3,
        rms_error_filtered_mm: filtered.rms_error_m * 1e3,
        iri_true_m_per_km: iri::iri(&true_profile, None)?.iri_m_per_km,
        iri_recovered_m_per_km: iri::iri(&recovered_profile, None)?.iri_m_per_km,
        statistics,
        wall_time_s,
        real_time_factor: duration / wall_time_s.max(1e-12),
        failure: None,
    })
}

/// The work-precision study: `case` on `truth` with each method at each tolerance, against a
/// BDF reference at rtol 1e-10 (atol 1e-12).
///
/// # Errors
/// As [`recover_case`].
pub fn accuracy(case: Case, truth: &[f64], config: &StudyConfig, rtols: &[f64]) -> Result<Vec<AccuracyPoint>, StudyError> {
    let gains = Gains::per_corner_sized(1, 2, 1, config.g_per_s, config.h_per_s);
    let reference_config = SolverConfig { rtol: 1e-10, atol: 1e-12, ..Default::default() };
    let (reference, _) = recover_case(case, truth, config.rate_hz, &gains, &reference_config)?;
    let mut points = Vec::new();
    for method in [Method::Bdf, Method::Esdirk34, Method::TrBdf2] {
        for &rtol in rtols {
            let solver = SolverConfig { method, rtol, atol: rtol, ..Default::default() };
            let clock = std::time::Instant::now();
            let (u, statistics) = recover_case(case, truth, config.rate_hz, &gains, &solver)?;
            let wall_time_s = clock.elapsed().as_secs_f64();
            let max_difference_mm = u.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) * 1e3;
            points.push(AccuracyPoint { method, rtol, max_difference_mm, statistics, wall_time_s });
        }
    }
    Ok(points)
}

/// One point of the test-model-alone accuracy study, where rapier's fixed-step integration
/// applies too (it has no controller, so it cannot run a co-simulation).
#[derive(Debug, Clone, Serialize)]
pub struct SimulationPoint {
    /// `bdf`, `esdirk34`, `tr-bdf2` or `rapier`.
    pub engine: String,
    /// Relative tolerance (roadrec's integrators).
    pub rtol: Option<f64>,
    /// Fixed step (rapier), s.
    pub step_s: Option<f64>,
    /// Max |body sensor height - reference| over the samples, mm (NaN: the run blew up).
    pub max_body_difference_mm: f64,
    /// Max |wheel-centre height - reference|, mm.
    pub max_wheel_difference_mm: f64,
    /// Integration steps.
    pub steps: usize,
    /// Wall time, s.
    pub wall_time_s: f64,
}

/// The accuracy of the test model alone on `truth`: the corner of `case` (MacPherson for the
/// MacPherson cases, double wishbone for its cases, none for the linear pair) with each method
/// at each tolerance and with rapier at `rapier_substeps` fixed steps per sample, against BDF at
/// rtol 1e-10 (atol 1e-12): sensor heights. roadrec starts at static equilibrium, rapier at the
/// design position (the same within 7.5e-5 m for these files, see the rapier cross-check).
///
/// # Errors
/// Model building; a failed roadrec integration.
pub fn simulation_accuracy(
    case: Case,
    truth: &[f64],
    config: &StudyConfig,
    rtols: &[f64],
    rapier_substeps: &[usize],
) -> Result<Vec<SimulationPoint>, StudyError> {
    let name = match case {
        Case::LinearPair => return Ok(Vec::new()),
        Case::DoubleWishbonePair | Case::DoubleWishboneEquivalentLinear => "double-wishbone",
        Case::MacphersonPair | Case::MacphersonPairDae | Case::MacphersonOffline | Case::MacphersonOfflineOde => "macpherson",
    };
    let (d, m) = crate::builtin_model(name)?;
    let mut plant = MechanismPlant::new(&m).map_err(coupling)?;
    let heights = |plant: &MechanismPlant, run: &Run| -> Vec<[f64; 2]> {
        // the records: sensors, road, the constraint residual, then the states
        let states_from = run.states_start();
        run.rows()
            .map(|row| {
                let mut h = [0.0; 2];
                plant.dynamics().sensor_heights(&row[states_from..], &mut h);
                h
            })
            .collect()
    };
    let reference_config = SolverConfig { rtol: 1e-10, atol: 1e-12, ..Default::default() };
    let reference_run = simulate(&mut plant, truth, config.rate_hz, &reference_config, &mut |_| {}).map_err(coupling)?;
    let reference = heights(&plant, &reference_run);
    let difference = |h: &[[f64; 2]], k: usize| {
        let mut worst = 0.0f64;
        for (a, b) in h.iter().zip(&reference) {
            let d = (a[k] - b[k]).abs();
            if !d.is_finite() {
                return f64::NAN;
            }
            worst = worst.max(d);
        }
        worst * 1e3
    };
    let mut points = Vec::new();
    for method in [Method::Bdf, Method::Esdirk34, Method::TrBdf2] {
        for &rtol in rtols {
            let solver = SolverConfig { method, rtol, atol: rtol, ..Default::default() };
            let run = simulate(&mut plant, truth, config.rate_hz, &solver, &mut |_| {}).map_err(coupling)?;
            let h = heights(&plant, &run);
            points.push(SimulationPoint {
                engine: method.name().into(),
                rtol: Some(rtol),
                step_s: None,
                max_body_difference_mm: difference(&h, 0),
                max_wheel_difference_mm: difference(&h, 1),
                steps: run.statistics.number_of_steps,
                wall_time_s: run.wall_time_s,
            });
        }
    }
    let sensor = |name: &str| {
        m.sensors.iter().find(|(s, _)| s == name).map(|(_, a)| *a).ok_or_else(|| roadrec_multibody::kinematics::QueryError::Missing {
            model: m.name.clone(),
            element: "body or wheel sensor",
            fix: "",
        })
    };
    let (body, wheel) = (sensor("body")?, sensor("wheel")?);
    for &substeps in rapier_substeps {
        let mut world = roadrec_coupling::rapier::build(&d, &m).map_err(coupling)?;
        let clock = std::time::Instant::now();
        let configurations = roadrec_coupling::rapier::run(&m, &mut world, truth, config.rate_hz, substeps);
        let wall_time_s = clock.elapsed().as_secs_f64();
        let h: Vec<[f64; 2]> = configurations.iter().map(|c| [m.point(c, &body).z, m.point(c, &wheel).z]).collect();
        points.push(SimulationPoint {
            engine: "rapier".into(),
            rtol: None,
            step_s: Some(1.0 / (config.rate_hz * substeps as f64)),
            max_body_difference_mm: difference(&h, 0),
            max_wheel_difference_mm: difference(&h, 1),
            steps: truth.len() * substeps,
            wall_time_s,
        });
    }
    Ok(points)
}

/// One point of the measurement-realism study.
#[derive(Debug, Clone, Serialize)]
pub struct NoisePoint {
    /// Case.
    pub case: Case,
    /// Noise standard deviation on both sensors, m/s^2.
    pub noise_rms_mps2: f64,
    /// Bias on both sensors, m/s^2.
    pub bias_mps2: f64,
    /// Unfiltered max error, mm.
    pub max_error_mm: f64,
    /// Unfiltered RMS error, mm.
    pub rms_error_mm: f64,
    /// Max error after the high pass, mm.
    pub max_error_filtered_mm: f64,
    /// RMS error after the high pass, mm.
    pub rms_error_filtered_mm: f64,
}

/// The effect of accelerometer noise and bias: `case` on `truth` for each (noise, bias) pair,
/// noise seeded with `seed`.
///
/// # Errors
/// As [`recover_case`].
pub fn noise_study(
    case: Case,
    truth: &[f64],
    config: &StudyConfig,
    levels: &[(f64, f64)],
    seed: u64,
) -> Result<Vec<NoisePoint>, StudyError> {
    let gains = Gains::per_corner_sized(1, 2, 1, config.g_per_s, config.h_per_s);
    let highpass = Some(Highpass { order: config.highpass_order, cutoff_hz: config.highpass_hz });
    levels
        .iter()
        .map(|&(noise, bias)| {
            let measurement = Measurement { noise_rms_mps2: vec![noise], bias_mps2: vec![bias], seed };
            let (u, _) = recover_case_measured(case, truth, config.rate_hz, &gains, &config.solver(truth.len()), &measurement)?;
            let c = compare(truth, &u, config.rate_hz, highpass)?;
            let f = c.filtered.unwrap_or_default();
            Ok(NoisePoint {
                case,
                noise_rms_mps2: noise,
                bias_mps2: bias,
                max_error_mm: c.raw.max_error_m * 1e3,
                rms_error_mm: c.raw.rms_error_m * 1e3,
                max_error_filtered_mm: f.max_error_m * 1e3,
                rms_error_filtered_mm: f.rms_error_m * 1e3,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The test-model-alone study on half a second of a bump: every engine lands near the
    /// reference (within 5 mm: rapier's fixed first-order step at 1/4096 s is the loosest,
    /// measured about 1 mm on 4 s of D-E at 1/8192 s), and tightening roadrec's tolerance
    /// from 1e-4 to 1e-8 reduces its wheel error.
    #[test]
    fn test_model_accuracy_includes_rapier_and_converges() {
        let rate = 512.0;
        let truth: Vec<f64> = (0..257)
            .map(|k| {
                let s = 10.0 * k as f64 / rate - 0.5;
                if (0.0..=0.5).contains(&s) { 0.025 * (1.0 - (2.0 * std::f64::consts::PI * s / 0.5).cos()) } else { 0.0 }
            })
            .collect();
        let config = StudyConfig::default();
        let points = simulation_accuracy(Case::MacphersonPair, &truth, &config, &[1e-4, 1e-8], &[8]).unwrap();
        assert_eq!(points.len(), 7);
        let rapier = points.iter().find(|p| p.engine == "rapier").unwrap();
        assert_eq!(rapier.step_s, Some(1.0 / 4096.0));
        for p in &points {
            assert!(p.max_wheel_difference_mm < 5.0 && p.max_body_difference_mm < 5.0, "{p:?}");
        }
        for engine in ["bdf", "esdirk34", "tr-bdf2"] {
            let e: Vec<f64> = points.iter().filter(|p| p.engine == engine).map(|p| p.max_wheel_difference_mm).collect();
            assert!(e[1] < e[0], "{engine}: {e:?}");
        }
        assert!(simulation_accuracy(Case::LinearPair, &truth, &config, &[1e-4], &[8]).unwrap().is_empty());
    }
}
