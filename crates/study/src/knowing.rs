//! The study's "knowing the vehicle" section: parameter identification from exact and noisy
//! recordings (and what it cannot do as noise, length and roughness change), and the recovery
//! of the multibody test corners by the thesis equivalent, the fitted linear equivalent, the
//! reduced corner and the identical multibody model.

use crate::{StudyError, plots};
use roadrec_coupling::Measurement;
use roadrec_coupling::cosim::{
    Formulation, RECORDING_STEPS_PER_SAMPLE, SAMPLED_INTEGRATION_TOLERANCE, SAMPLED_STEPS_PER_SAMPLE, recover, simulate,
};
use roadrec_coupling::integrate::{OFFLINE_VELOCITY_ATOL_SCALE_PER_S, SolverConfig};
use roadrec_coupling::plant::{MechanismPlant, Plant, equivalent_quarter_car, fitted_quarter_car};
use roadrec_coupling::reduced::{REDUCED_STEPS_PER_SAMPLE, ReducedCorner};
use roadrec_linear::identify::{Parametrised, Record, Settings, Transmissibility, VehicleParameters, identify};
use roadrec_linear::models::QuarterCarParams;
use roadrec_linear::recovery::{Gains, LinearRecovery};
use roadrec_road::iso8608::{IsoRoad, RoadClass};
use roadrec_signal::Hold;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The section's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KnowingSettings {
    /// (default: the thesis car with the wheel mass, spring, damper and tire changed by 10-35 %)
    /// the car to identify; its sprung mass is held (known).
    pub truth: QuarterCarParams,
    /// (default: 30 s) length of the identification drive.
    pub duration_s: f64,
    /// (default: D-E) its road class.
    pub class: String,
    /// (default: 0.01 m/s^2) its noise.
    pub noise_mps2: f64,
    /// (default: 0.01, 0.1, 0.5, 2) noise levels of the limits study, m/s^2.
    pub noise_levels_mps2: Vec<f64>,
    /// (default: 1, 3, 10, 30 s) recording lengths of the limits study (at 0.1 m/s^2).
    pub durations_s: Vec<f64>,
    /// (default: A, B, C, D-E) road classes of the limits study (at 0.1 m/s^2, 30 s).
    pub classes: Vec<String>,
    /// (default: C and D-E) classes of the corner recoveries.
    pub recovery_classes: Vec<String>,
    /// (default: 10 s) length of each corner recovery.
    pub recovery_duration_s: f64,
    /// (default: 7) road seed.
    pub seed: u64,
}

impl Default for KnowingSettings {
    fn default() -> Self {
        KnowingSettings {
            truth: QuarterCarParams {
                unsprung_mass_kg: 42.0,
                spring_stiffness_n_per_m: 24500.0,
                damping_ns_per_m: 1180.0,
                tire_stiffness_n_per_m: 195000.0,
                ..Default::default()
            },
            duration_s: 30.0,
            class: "D-E".into(),
            noise_mps2: 0.01,
            noise_levels_mps2: vec![0.01, 0.1, 0.5, 2.0],
            durations_s: vec![1.0, 3.0, 10.0, 30.0],
            classes: vec!["A".into(), "B".into(), "C".into(), "D-E".into()],
            recovery_classes: vec!["C".into(), "D-E".into()],
            recovery_duration_s: 10.0,
            seed: 7,
        }
    }
}

/// One identification: its drive and each free parameter's error.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdentificationRow {
    /// Road known or not.
    pub road_known: bool,
    /// Road class.
    pub class: String,
    /// Recording length, s.
    pub duration_s: f64,
    /// Noise, m/s^2.
    pub noise_mps2: f64,
    /// Per free parameter: key, error %, 1-sigma %, identified.
    pub parameters: Vec<(String, f64, f64, bool)>,
    /// Why the fit was refused, if it was.
    pub refused: Option<String>,
}

/// One corner recovery.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CornerRecovery {
    /// Test corner.
    pub corner: String,
    /// Road class.
    pub class: String,
    /// Recovery model.
    pub model: String,
    /// Max error, mm.
    pub max_error_mm: f64,
    /// RMS error, mm.
    pub rms_error_mm: f64,
    /// Wall time of the recovery (the model's derivation included), s.
    pub wall_s: f64,
}

/// The section's results.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Knowing {
    /// Identifications.
    pub identification: Vec<IdentificationRow>,
    /// Corner recoveries.
    pub recovery: Vec<CornerRecovery>,
}

fn coupling(e: impl Into<roadrec_coupling::CouplingError>) -> StudyError {
    StudyError::Coupling(e.into())
}

fn road(class: &str, seconds: f64, speed: f64, rate: f64, seed: u64) -> Result<Vec<f64>, StudyError> {
    let profile = IsoRoad::for_class(RoadClass::parse(class)?, seed).generate(seconds * speed + 2.0, speed / rate)?;
    let timed = profile.on_time_grid(speed, rate)?;
    let n = (seconds * rate) as usize + 1;
    Ok(timed.elevation_m[..n.min(timed.elevation_m.len())].to_vec())
}

/// Identifies the quarter car `truth` from `seconds` of `class` with `noise`.
fn identification(s: &KnowingSettings, class: &str, seconds: f64, noise: f64, rate: f64) -> Result<[IdentificationRow; 2], StudyError> {
    let heights = road(class, seconds, 10.0, rate, s.seed)?;
    let sim = roadrec_linear::recovery::simulate(&s.truth.model()?.state_space(), &heights, 1, rate, Hold::Linear)?;
    let measured = Measurement { noise_rms_mps2: vec![noise], bias_mps2: vec![], seed: s.seed }.apply(&sim.outputs, 2).map_err(coupling)?;
    let want = s.truth.values();
    let keys = roadrec_linear::models::QUARTER_CAR_KEYS;
    let row = |road_known: bool, result: Result<(Vec<String>, roadrec_linear::identify::Identification), roadrec_linear::LinearError>| {
        let mut r = IdentificationRow {
            road_known,
            class: class.into(),
            duration_s: seconds,
            noise_mps2: noise,
            parameters: vec![],
            refused: None,
        };
        match result {
            Ok((fit_keys, fit)) => {
                for (slot, &j) in fit.free.iter().enumerate() {
                    let key = &fit_keys[j];
                    let truth = want[keys.iter().position(|k| k == key).expect("a quarter-car key")];
                    let error = 100.0 * (fit.values[j] / truth - 1.0);
                    r.parameters.push((key.clone(), error, 100.0 * fit.uncertainty[slot] / truth, fit.unidentifiable[slot].is_none()));
                }
            }
            Err(e) => r.refused = Some(e.to_string()),
        }
        r
    };
    // road known: everything but the sprung mass, from the thesis car's values
    let model = VehicleParameters::new(QuarterCarParams { sprung_mass_kg: s.truth.sprung_mass_kg, ..Default::default() })?;
    let model_keys = model.keys().to_vec();
    let free: Vec<usize> = (0..model_keys.len()).filter(|&i| model_keys[i] != "sprung_mass_kg").collect();
    let record = Record { inputs: &heights, measured: &measured, outputs: vec![0, 1], rate_hz: rate, hold: Hold::Linear, weights: vec![] };
    let known = identify(&model, &model.values()?, &free, &record, Settings::default()).map(|f| (model_keys.clone(), f));
    // road unknown: the body driven by its wheel
    let wheel: Vec<f64> = measured.iter().skip(1).step_by(2).copied().collect();
    let body: Vec<f64> = measured.iter().step_by(2).copied().collect();
    let reduced = Transmissibility::default();
    let record = Record { inputs: &wheel, measured: &body, outputs: vec![0], rate_hz: rate, hold: Hold::Linear, weights: vec![] };
    let start = [s.truth.sprung_mass_kg, 18000.0, 1500.0];
    let unknown = identify(&reduced, &start, &[1, 2], &record, Settings::default()).map(|f| (reduced.keys().to_vec(), f));
    Ok([row(true, known), row(false, unknown)])
}

/// Runs the section, writes its figures into `out`.
///
/// # Errors
/// Bad settings; a failed model derivation or recovery.
pub fn run(s: &KnowingSettings, out: &Path, rate_hz: f64, gains: [f64; 2], g_per_s: f64) -> Result<Knowing, StudyError> {
    let mut result = Knowing::default();
    let mut cases: Vec<(String, f64, f64)> = vec![(s.class.clone(), s.duration_s, s.noise_mps2), (s.class.clone(), s.duration_s, 0.0)];
    cases.extend(s.noise_levels_mps2.iter().map(|&n| (s.class.clone(), s.duration_s, n)));
    cases.extend(s.durations_s.iter().map(|&d| (s.class.clone(), d, 0.1)));
    cases.extend(s.classes.iter().map(|c| (c.clone(), s.duration_s, 0.1)));
    let mut seen = Vec::new();
    for case in cases {
        if seen.contains(&case) {
            continue;
        }
        seen.push(case.clone());
        result.identification.extend(identification(s, &case.0, case.1, case.2, rate_hz)?);
    }
    for corner in ["double-wishbone", "macpherson"] {
        let m = crate::builtin_mechanism(corner)?;
        let mut test = MechanismPlant::new(&m).map_err(coupling)?;
        let t = SAMPLED_INTEGRATION_TOLERANCE;
        let solver = SolverConfig {
            rtol: t,
            atol: t,
            velocity_atol_scale_per_s: OFFLINE_VELOCITY_ATOL_SCALE_PER_S,
            max_steps: 100 * (s.recovery_duration_s * rate_hz) as usize,
            ..SolverConfig::default()
        };
        curves(&m, &out.join(format!("reduced_{}_curves.png", corner.replace('-', "_"))))?;
        for class in &s.recovery_classes {
            let truth = road(class, s.recovery_duration_s, 10.0, rate_hz, s.seed + 1)?;
            let truth: Vec<f64> = truth.iter().map(|h| h - truth[0]).collect();
            // recorded as `simulate` does by default: Radau collocation at one step per sample
            let recording = solver.collocation(RECORDING_STEPS_PER_SAMPLE, true);
            let recorded = simulate(&mut test, &truth, rate_hz, &recording, &mut |_| {}).map_err(coupling)?;
            let acc = recorded.interleaved(&test.sensor_names()).map_err(coupling)?;
            let score = |model: &str, recovered: &[f64], wall_s: f64| {
                let d: Vec<f64> = recovered.iter().zip(&truth).map(|(u, w)| u - w).collect();
                let (max, rms) = roadrec_signal::peak_rms(&d);
                CornerRecovery {
                    corner: corner.into(),
                    class: class.clone(),
                    model: model.into(),
                    max_error_mm: 1e3 * max,
                    rms_error_mm: 1e3 * rms,
                    wall_s,
                }
            };
            let linear = |params: &QuarterCarParams| -> Result<Vec<f64>, StudyError> {
                let model = params.model()?;
                let g = Gains::per_corner(&model, g_per_s, gains);
                let mut out = Vec::new();
                LinearRecovery::new(&model.state_space(), &g, rate_hz, Hold::Linear)?.recover_into(&acc, 2, &mut out)?;
                Ok(out)
            };
            let clock = std::time::Instant::now();
            let (thesis, _) = equivalent_quarter_car(&m).map_err(coupling)?;
            let u = linear(&thesis)?;
            result.recovery.push(score("thesis equivalent (eqs. 5.2-5.4)", &u, clock.elapsed().as_secs_f64()));
            let clock = std::time::Instant::now();
            let (fitted, _) = fitted_quarter_car(&m).map_err(coupling)?;
            let u = linear(&fitted)?;
            result.recovery.push(score("fitted linear equivalent", &u, clock.elapsed().as_secs_f64()));
            // each model at `recover`'s default for it: the multibody corner by BDF, the reduced
            // corner by collocation at one step per sample without the error estimate, the
            // multibody corner with it (what a user of the command gets)
            let nonlinear = |plant: &mut dyn Plant, solver: &SolverConfig| -> Result<Vec<f64>, StudyError> {
                let g = Gains::per_corner_sized(1, 2, 1, g_per_s, gains);
                recover(plant, &g, &acc, rate_hz, Formulation::Sampled, solver, &mut |_| {})
                    .and_then(|run| Ok(run.require("road_m")?))
                    .map_err(coupling)
            };
            let clock = std::time::Instant::now();
            let mut reduced = ReducedCorner::derive(&m).map_err(coupling)?;
            let collocation = solver.collocation(REDUCED_STEPS_PER_SAMPLE, false);
            let u = nonlinear(&mut reduced, &collocation)?;
            result.recovery.push(score("reduced corner", &u, clock.elapsed().as_secs_f64()));
            let clock = std::time::Instant::now();
            let sampled = solver.collocation(SAMPLED_STEPS_PER_SAMPLE, true);
            let u = nonlinear(&mut MechanismPlant::new(&m).map_err(coupling)?, &sampled)?;
            result.recovery.push(score("identical multibody", &u, clock.elapsed().as_secs_f64()));
        }
    }
    Ok(result)
}

/// The reduced corner's wheel force and damper motion ratio over travel against the full
/// corner solved directly at travels between the table's nodes (an independent check of the
/// interpolation and the derivation).
fn curves(m: &roadrec_multibody::Mechanism, path: &Path) -> Result<(), StudyError> {
    let reduced = ReducedCorner::derive(m).map_err(coupling)?;
    let travels: Vec<f64> = (0..=24).map(|i| -0.096 + 0.008 * i as f64 + 0.001).collect();
    let h = 1e-4;
    let mut full_ratio = Vec::new();
    for &d in &travels {
        let s = roadrec_multibody::kinematics::sweep(m, &[d - h, d + h], 0.0)?;
        full_ratio.push((d, (s.points[1].damper_length_m - s.points[0].damper_length_m) / (2.0 * h)));
    }
    let reduced_curve = reduced.curves(&travels);
    let series = vec![
        ("reduced: damper motion ratio dL/dd".to_string(), reduced_curve.iter().map(|c| (1e3 * c[0], c[3])).collect()),
        (
            "full corner: damper motion ratio (sweep, central differences)".to_string(),
            full_ratio.iter().map(|(d, r)| (1e3 * d, *r)).collect(),
        ),
    ];
    plots::lines(path, &format!("{}: reduced corner against the full corner", reduced.name), "wheel travel (mm)", "motion ratio", &series)?;
    let force = vec![(
        "reduced: suspension force on the wheel W(d) (kN)".to_string(),
        reduced_curve.iter().map(|c| (1e3 * c[0], 1e-3 * c[1])).collect::<Vec<_>>(),
    )];
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("curves");
    plots::lines(
        &path.with_file_name(format!("{stem}_force.png")),
        &format!("{}: static suspension force over travel", reduced.name),
        "wheel travel (mm)",
        "force (kN)",
        &force,
    )?;
    // the full corner's wheel rate, independently: held at travels d -+ h by a dead load on its
    // body, the change of its tire force k_t (R0 - z_wc) over the change of the travel reached
    let (_, wheel) = roadrec_multibody::kinematics::corner(m)?;
    let tire =
        m.tire().ok_or_else(|| roadrec_multibody::kinematics::QueryError::Missing { model: m.name.clone(), element: "tire", fix: "" })?;
    let tire_force = |d: f64| -> Result<(f64, f64), StudyError> {
        let (s, reached) = roadrec_multibody::kinematics::loaded_equilibrium(m, d)?;
        Ok((reached, tire.stiffness_n_per_m * (tire.unloaded_radius_m - m.point(&s.configuration, &wheel).z)))
    };
    let mut full_rate = Vec::new();
    for &d in &travels {
        let ((d0, f0), (d1, f1)) = (tire_force(d - h)?, tire_force(d + h)?);
        full_rate.push((1e3 * 0.5 * (d0 + d1), 1e-3 * (f1 - f0) / (d1 - d0)));
    }
    let rate = vec![
        ("reduced: wheel rate W'(d)".to_string(), reduced_curve.iter().map(|c| (1e3 * c[0], 1e-3 * c[2])).collect::<Vec<_>>()),
        ("full corner: tire force change over travel (loaded equilibria)".to_string(), full_rate),
    ];
    plots::lines(
        &path.with_file_name(format!("{stem}_wheel_rate.png")),
        &format!("{}: wheel rate over travel, reduced against full", reduced.name),
        "wheel travel (mm)",
        "wheel rate (kN/m)",
        &rate,
    )
}

impl Knowing {
    /// The section in Markdown.
    pub fn markdown(&self) -> String {
        let mut s = String::from(
            "## Knowing the vehicle\n\n### Identification (`roadrec identify`)\n\nA quarter car with the thesis's sprung mass (held, known) and wheel mass, spring, damper and tire changed by 10-35 % drives an ISO road at 10 m/s, 512 Hz; white noise on both sensors. Road known: output-error fit of every other parameter from the thesis car's values. Road unknown: the body driven by its wheel's acceleration gives spring and damper. Errors in %, the reported 1-sigma in brackets; `-` not identified.\n\n| road | class | s | noise m/s^2 | unsprung mass | spring | damping | tire |\n|---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.identification {
            let cell = |key: &str| match r.parameters.iter().find(|p| p.0 == key) {
                Some((_, e, sigma, true)) => format!("{e:+.3} ({sigma:.3})"),
                Some((_, e, _, false)) => format!("{e:+.1} (not identified)"),
                None if r.refused.is_some() => "refused".into(),
                None => "-".into(),
            };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
                if r.road_known { "known" } else { "unknown" },
                r.class,
                r.duration_s,
                r.noise_mps2,
                cell("unsprung_mass_kg"),
                cell("spring_stiffness_n_per_m"),
                cell("damping_ns_per_m"),
                cell("tire_stiffness_n_per_m")
            ));
        }
        s.push_str("\n### Recovering the multibody corners\n\nThe full corner's accelerations (sampled at 512 Hz, recorded at 1e-8 as `simulate` does, by Radau collocation at one step per sample refined around the damper's kinks) recovered by four models with the thesis gains; linear models through the exact discretisation, the nonlinear ones by the sampled formulation at `recover`'s defaults (the multibody corner by Radau IIA collocation at 1e-8, one step per sample refined around the damper's kinks, the reduced corner by the collocation at one fixed step per sample); errors against the road relative to its first sample; wall time includes deriving the model.\n\n| corner | class | recovery model | max mm | RMS mm | wall s |\n|---|---|---|---|---|---|\n");
        for r in &self.recovery {
            s.push_str(&format!(
                "| {} | {} | {} | {:.4} | {:.4} | {:.2} |\n",
                r.corner, r.class, r.model, r.max_error_mm, r.rms_error_mm, r.wall_s
            ));
        }
        s.push_str("\n![double wishbone](reduced_double_wishbone_curves.png) ![MacPherson](reduced_macpherson_curves.png)\n\n");
        s.push_str("Wheel rate over travel, the reduced corner's `W'(d)` against the full corner's tire-force change between loaded equilibria (they differ by 0.1-0.3 %, `reduced_wheel_rate_is_the_full_corners_over_the_travel`):\n\n![double wishbone](reduced_double_wishbone_curves_wheel_rate.png) ![MacPherson](reduced_macpherson_curves_wheel_rate.png)\n\n");
        s
    }
}
