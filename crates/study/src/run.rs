//! Running a study: roads -> simulation -> recovery -> metrics -> files.

use crate::{MEASURED_PROFILE, RoadSource, StudyConfig, StudyError, plots};
use roadrec_linear::models::QuarterCarParams;
use roadrec_linear::recovery::{Gains, LinearRecovery, RecoverySystem, SampledLinearRecovery, simulate};
use roadrec_road::io::{ImportOptions, import, write_atomic};
use roadrec_road::iso8608::{IsoRoad, RoadClass};
use roadrec_road::{Profile, classify, iri};
use roadrec_signal::Hold;
use roadrec_signal::butterworth::{Pass, digital};
use roadrec_signal::zero_phase::filtfilt_default;
use serde::Serialize;
use std::path::Path;

/// One road's results.
#[derive(Debug, Clone, Serialize)]
pub struct RoadResult {
    /// Road name.
    pub name: String,
    /// Length, m.
    pub length_m: f64,
    /// Samples.
    pub samples: usize,
    /// Max |recovered - true|, linear hold, mm.
    pub max_error_mm: f64,
    /// RMS error, linear hold, mm.
    pub rms_error_mm: f64,
    /// Max error after the zero-phase high pass on both, mm.
    pub max_error_filtered_mm: f64,
    /// RMS error after the high pass, mm.
    pub rms_error_filtered_mm: f64,
    /// Max error with a zero-order hold on the accelerations instead, mm.
    pub max_error_zero_hold_mm: f64,
    /// RMS error with a zero-order hold, mm.
    pub rms_error_zero_hold_mm: f64,
    /// Max error of the sampled recovery (the road held linearly, each sample solved at its
    /// sample time; the accelerations never interpolated), mm.
    pub max_error_sampled_mm: f64,
    /// Its max error after the high pass, mm.
    pub max_error_sampled_filtered_mm: f64,
    /// IRI of the true road, m/km.
    pub iri_true_m_per_km: f64,
    /// IRI of the recovered road, m/km.
    pub iri_recovered_m_per_km: f64,
    /// Largest per-segment IRI difference, m/km.
    pub iri_segment_max_difference_m_per_km: f64,
    /// G_d(n0) of the true road, m^3.
    pub gd_n0_true_m3: f64,
    /// G_d(n0) of the recovered road, m^3.
    pub gd_n0_recovered_m3: f64,
    /// ISO class of the true road.
    pub class_true: String,
    /// ISO class of the recovered road.
    pub class_recovered: String,
    /// Peak body acceleration, m/s^2.
    pub body_acc_peak_mps2: f64,
    /// Peak wheel acceleration, m/s^2.
    pub wheel_acc_peak_mps2: f64,
    /// Wall time of the recovery alone, s.
    pub recovery_time_s: f64,
}

/// A study's results, data first.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Settings used.
    pub config: StudyConfig,
    /// Poles of the recovery system, rad/s, as (re, im).
    pub poles: Vec<(f64, f64)>,
    /// |T(j 2 pi 0.015 Hz)| of the overall response (the thesis claims 1.0011).
    pub magnitude_at_0_015_hz: f64,
    /// Frequencies (Hz) and |T|, phase (deg) of the Bode plot.
    pub bode: Vec<(f64, f64, f64)>,
    /// Per-road results.
    pub roads: Vec<RoadResult>,
    /// Section 6.2 cases through the integrator, per road.
    pub cases: Vec<crate::nonlinear::CaseResult>,
    /// The integrator accuracy study.
    pub accuracy: Vec<crate::nonlinear::AccuracyPoint>,
    /// Its test-model-alone part, with rapier.
    pub simulation_accuracy: Vec<crate::nonlinear::SimulationPoint>,
    /// The measurement-realism study.
    pub noise: Vec<crate::nonlinear::NoisePoint>,
    /// The real drives section.
    pub drives: crate::drives::Drives,
    /// The "knowing the vehicle" section.
    pub knowing: crate::knowing::Knowing,
    /// Total wall time, s.
    pub wall_time_s: f64,
}

use roadrec_signal::peak_rms as max_rms;

fn build_profile(source: &RoadSource, step_m: f64) -> Result<Profile, StudyError> {
    Ok(match source {
        RoadSource::Iso { class, length_m, seed } => IsoRoad::for_class(RoadClass::parse(class)?, *seed).generate(*length_m, step_m)?,
        RoadSource::MeasuredProfile => {
            let (mut d, mut z) = (Vec::new(), Vec::new());
            for line in MEASURED_PROFILE.lines() {
                let mut parts = line.split_whitespace().map(str::parse::<f64>);
                if let (Some(Ok(a)), Some(Ok(b))) = (parts.next(), parts.next()) {
                    d.push(a);
                    z.push(b);
                }
            }
            Profile::new(d, z)?.detrended().starting_at_zero()
        }
        RoadSource::File { path } => import(Path::new(path), &ImportOptions::default())?.detrended().starting_at_zero(),
    })
}

/// Runs the study, writing into `out`; `progress(done, total, what)` is called as work units
/// (roads of the linear section, cases, the accuracy study) finish, from worker threads.
///
/// # Errors
/// Bad roads or gains; output files that cannot be written.
pub fn run(config: &StudyConfig, out: &Path, progress: &(dyn Fn(usize, usize, &str) + Sync)) -> Result<Report, StudyError> {
    let start = std::time::Instant::now();
    config.check()?;
    let model = QuarterCarParams::default().model()?;
    let ss = model.state_space();
    let gains = Gains::per_corner(&model, config.g_per_s, config.h_per_s);
    let system = RecoverySystem::new(&ss, &gains)?;
    system.check_stable()?;
    let recovery = LinearRecovery::new(&ss, &gains, config.rate_hz, Hold::Linear)?;
    let recovery_zero = LinearRecovery::new(&ss, &gains, config.rate_hz, Hold::Zero)?;
    let recovery_sampled = SampledLinearRecovery::new(&ss, &gains, config.rate_hz)?;
    let highpass = digital(config.highpass_order, config.highpass_hz, config.rate_hz, Pass::High)?;
    let bode: Vec<(f64, f64, f64)> = (0..=120)
        .map(|i| {
            let f = 1e-4 * 10f64.powf(i as f64 / 20.0);
            let t = system.overall_response(&ss, f)[(0, 0)];
            (f, t.norm(), t.arg().to_degrees())
        })
        .collect();
    plots::bode(&out.join("bode.png"), &bode)?;
    let mut roads = Vec::new();
    let mut timed_roads = Vec::new();
    let total = config.roads.len()
        + config.roads.len() * config.cases.len()
        + usize::from(config.accuracy.is_some())
        + usize::from(config.noise.is_some())
        + usize::from(config.knowing.is_some());
    for (index, road_config) in config.roads.iter().enumerate() {
        progress(index, total, &road_config.name);
        let profile = build_profile(&road_config.source, config.speed_mps / config.rate_hz)?;
        let timed = profile.on_time_grid(config.speed_mps, config.rate_hz)?;
        timed_roads.push(timed.clone());
        let truth = &timed.elevation_m;
        let sim = simulate(&ss, truth, 1, config.rate_hz, Hold::Linear)?;
        let clock = std::time::Instant::now();
        let mut recovered = Vec::new();
        recovery.recover_into(&sim.outputs, 2, &mut recovered)?;
        let recovery_time_s = clock.elapsed().as_secs_f64();
        let mut recovered_zero = Vec::new();
        recovery_zero.recover_into(&sim.outputs, 2, &mut recovered_zero)?;
        let diff: Vec<f64> = recovered.iter().zip(truth).map(|(u, w)| u - w).collect();
        let diff_zero: Vec<f64> = recovered_zero.iter().zip(truth).map(|(u, w)| u - w).collect();
        let truth_filtered = filtfilt_default(&highpass, truth)?;
        let mut recovered_sampled = Vec::new();
        recovery_sampled.recover_into(&sim.outputs, 2, &mut recovered_sampled)?;
        let diff_sampled: Vec<f64> = recovered_sampled.iter().zip(truth).map(|(u, w)| u - w).collect();
        let sampled_filtered = filtfilt_default(&highpass, &recovered_sampled)?;
        let diff_sampled_filtered: Vec<f64> = sampled_filtered.iter().zip(&truth_filtered).map(|(u, w)| u - w).collect();
        let recovered_filtered = filtfilt_default(&highpass, &recovered)?;
        let diff_filtered: Vec<f64> = recovered_filtered.iter().zip(&truth_filtered).map(|(u, w)| u - w).collect();
        let (max, rms) = max_rms(&diff);
        let (max_f, rms_f) = max_rms(&diff_filtered);
        let (max_z, rms_z) = max_rms(&diff_zero);
        let true_profile = Profile::new(timed.distance_m.clone(), truth.clone())?;
        let recovered_profile = Profile::new(timed.distance_m.clone(), recovered.clone())?;
        let iri_true = iri::iri(&true_profile, Some(config.iri_segment_m))?;
        let iri_recovered = iri::iri(&recovered_profile, Some(config.iri_segment_m))?;
        let segment_difference =
            iri_true.segments.iter().zip(&iri_recovered.segments).map(|(a, b)| (a.iri_m_per_km - b.iri_m_per_km).abs()).fold(0.0, f64::max);
        let class_true = classify::classify(&true_profile)?;
        let class_recovered = classify::classify(&recovered_profile)?;
        let body: Vec<f64> = sim.outputs.iter().step_by(2).copied().collect();
        let wheel: Vec<f64> = sim.outputs.iter().skip(1).step_by(2).copied().collect();
        // files
        let stem = road_config.name.replace(['/', ' '], "_");
        let mut csv = String::from(
            "time_s,distance_m,road_true_m,road_m,difference_m,road_true_filtered_m,road_filtered_m,body_acc_mps2,wheel_acc_mps2\n",
        );
        for k in 0..truth.len() {
            csv.push_str(&format!(
                "{:.9},{:.9},{:.12e},{:.12e},{:.6e},{:.12e},{:.12e},{:.9e},{:.9e}\n",
                timed.time_s[k],
                timed.distance_m[k],
                truth[k],
                recovered[k],
                diff[k],
                truth_filtered[k],
                recovered_filtered[k],
                body[k],
                wheel[k]
            ));
        }
        write_atomic(&out.join(format!("{stem}.csv")), csv.as_bytes())?;
        plots::profile(&out.join(format!("{stem}_profile.png")), &road_config.name, &timed.distance_m, truth, &recovered)?;
        let psd_true = classify::profile_psd(&true_profile)?;
        let psd_recovered = classify::profile_psd(&recovered_profile)?;
        plots::psd(&out.join(format!("{stem}_psd.png")), &road_config.name, &psd_true, &psd_recovered)?;
        roads.push(RoadResult {
            name: road_config.name.clone(),
            length_m: true_profile.length_m(),
            samples: truth.len(),
            max_error_mm: max * 1e3,
            rms_error_mm: rms * 1e3,
            max_error_filtered_mm: max_f * 1e3,
            rms_error_filtered_mm: rms_f * 1e3,
            max_error_zero_hold_mm: max_z * 1e3,
            rms_error_zero_hold_mm: rms_z * 1e3,
            max_error_sampled_mm: max_rms(&diff_sampled).0 * 1e3,
            max_error_sampled_filtered_mm: max_rms(&diff_sampled_filtered).0 * 1e3,
            iri_true_m_per_km: iri_true.iri_m_per_km,
            iri_recovered_m_per_km: iri_recovered.iri_m_per_km,
            iri_segment_max_difference_m_per_km: segment_difference,
            gd_n0_true_m3: class_true.gd_n0_m3,
            gd_n0_recovered_m3: class_recovered.gd_n0_m3,
            class_true: class_true.class,
            class_recovered: class_recovered.class,
            body_acc_peak_mps2: max_rms(&body).0,
            wheel_acc_peak_mps2: max_rms(&wheel).0,
            recovery_time_s,
        });
    }
    let pooled = run_pool(config, out, &timed_roads, total, progress)?;
    let (cases, accuracy, simulation_accuracy, noise, knowing) =
        (pooled.cases, pooled.accuracy, pooled.simulation_accuracy, pooled.noise, pooled.knowing);
    let drives = match &config.drives {
        Some(d) => run_drives(d, config, out, progress)?,
        None => crate::drives::Drives::default(),
    };
    let magnitude_at_0_015_hz = system.overall_response(&ss, 0.015)[(0, 0)].norm();
    let report = Report {
        config: config.clone(),
        poles: system.poles().iter().map(|p| (p.re, p.im)).collect(),
        magnitude_at_0_015_hz,
        bode,
        roads,
        cases,
        accuracy,
        simulation_accuracy,
        noise,
        drives,
        knowing,
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    write_atomic(&out.join("summary.json"), serde_json::to_string_pretty(&report).unwrap_or_default().as_bytes())?;
    write_atomic(&out.join("report.md"), report.markdown().as_bytes())?;
    Ok(report)
}

/// The real drives section: its roads, every case, RIVA's case, and their figures.
fn run_drives(
    d: &crate::drives::DriveSettings,
    config: &StudyConfig,
    out: &Path,
    progress: &(dyn Fn(usize, usize, &str) + Sync),
) -> Result<crate::drives::Drives, StudyError> {
    let mut roads = Vec::new();
    for road in &d.roads {
        let timed = build_profile(&road.source, config.speed_mps / config.rate_hz)?.on_time_grid(config.speed_mps, config.rate_hz)?;
        roads.push((road.name.clone(), timed.distance_m, timed.elevation_m));
    }
    let total = d.roads.len() * d.levels.len() * 4;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let report = |what: &str| progress(done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1, total, what);
    let points = crate::drives::run_iso(d, &roads, config, &report)?;
    for (name, _, _) in &roads {
        let stem = name.replace(['/', ' '], "_");
        let mut series = Vec::new();
        for sensors in ["body+wheel", "body"] {
            for estimator in ["controller", "kalman"] {
                let line: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|p| &p.road == name && p.sensors == sensors && p.estimator == estimator && p.bias_mps2 == 0.0)
                    .map(|p| (p.noise_rms_mps2, p.rms_error_filtered_mm))
                    .collect();
                series.push((format!("{sensors} {estimator}"), line));
            }
        }
        plots::loglog(
            &out.join(format!("drives_{stem}.png")),
            &format!("{name}: filtered RMS error against accelerometer noise"),
            "noise (m/s^2)",
            "filtered RMS error (mm)",
            &series,
        )?;
    }
    let riva = if d.riva {
        let (points, [distance, truth, road, sigma]) = crate::drives::run_riva()?;
        plots::band(&out.join("riva_band.png"), "RIVA's case, body only: smoother and 2-sigma band", &distance, &truth, &road, &sigma)?;
        points
    } else {
        Vec::new()
    };
    Ok(crate::drives::Drives { points, riva })
}

type CaseOutcome = Result<crate::nonlinear::CaseResult, StudyError>;

/// What the worker pool returns: the section 6.2 rows, the work-precision points and their
/// test-model-alone part, the noise study, the "knowing the vehicle" section.
struct Pooled {
    cases: Vec<crate::nonlinear::CaseResult>,
    accuracy: Vec<crate::nonlinear::AccuracyPoint>,
    simulation_accuracy: Vec<crate::nonlinear::SimulationPoint>,
    noise: Vec<crate::nonlinear::NoisePoint>,
    knowing: crate::knowing::Knowing,
}

/// A unit of work of the study's pool.
#[derive(Debug, Clone, Copy)]
enum Unit {
    /// The MacPherson corner's recording of a road for its offline cases.
    Record {
        road: usize,
        solver: roadrec_coupling::integrate::SolverConfig,
    },
    /// A case on a road; `shared`: it waits for a recording unit.
    Case {
        road: usize,
        case: crate::nonlinear::Case,
        shared: bool,
    },
    Accuracy,
    Noise,
    Knowing,
}

impl Unit {
    /// Estimated cost, s, to order the units (costliest first, so the workers finish
    /// together): seconds per simulated second of each kind measured on this machine (the 1560 m
    /// D-E cases, 2026-12-21), fixed figures for the sections.
    fn cost(self, timed: &[roadrec_road::TimedRoad], rate_hz: f64) -> f64 {
        use crate::nonlinear::Case;
        let seconds = |r: usize| timed[r].elevation_m.len() as f64 / rate_hz;
        match self {
            Unit::Record { road, .. } => 0.16 * seconds(road),
            Unit::Case { road, case, .. } => {
                let per_s = match case {
                    Case::LinearPair => 0.01,
                    Case::DoubleWishboneEquivalentLinear => 0.08,
                    Case::DoubleWishbonePair | Case::MacphersonPair | Case::MacphersonPairDae => 0.12,
                    Case::MacphersonOffline => 0.33,
                    Case::MacphersonOfflineOde => 0.15,
                };
                per_s * seconds(road)
            }
            Unit::Accuracy => 26.0,
            Unit::Knowing => 21.0,
            Unit::Noise => 1.0,
        }
    }
}

/// Runs units `0..after.len()` on `threads` workers, in index order, each once the unit it
/// depends on (`after[i]`, an earlier index) has finished; a worker takes the first ready unit.
fn pool(threads: usize, after: &[Option<usize>], work: &(dyn Fn(usize) + Sync)) {
    use std::sync::{Condvar, Mutex};
    struct State {
        started: Vec<bool>,
        finished: Vec<bool>,
    }
    let state = Mutex::new(State { started: vec![false; after.len()], finished: vec![false; after.len()] });
    let changed = Condvar::new();
    // marks a unit finished even when its work panics, so no worker waits for it for ever (the
    // scope then propagates the panic)
    struct Finish<'a>(&'a Mutex<State>, &'a Condvar, usize);
    impl Drop for Finish<'_> {
        fn drop(&mut self) {
            self.0.lock().unwrap_or_else(|e| e.into_inner()).finished[self.2] = true;
            self.1.notify_all();
        }
    }
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let next = {
                        let mut s = state.lock().unwrap_or_else(|e| e.into_inner());
                        loop {
                            if s.started.iter().all(|x| *x) {
                                break None;
                            }
                            let ready = (0..after.len()).find(|&i| !s.started[i] && after[i].is_none_or(|d| s.finished[d]));
                            if let Some(i) = ready {
                                s.started[i] = true;
                                break Some(i);
                            }
                            s = changed.wait(s).unwrap_or_else(|e| e.into_inner());
                        }
                    };
                    let Some(i) = next else { break };
                    let _finish = Finish(&state, &changed, i);
                    work(i);
                }
            });
        }
    });
}

/// The index of the study's road `name`, which the setting `key` names.
fn road_named(config: &StudyConfig, name: &str, key: &'static str) -> Result<usize, StudyError> {
    config.roads.iter().position(|x| x.name == name).ok_or_else(|| StudyError::UnknownRoad { key, road: name.to_string() })
}

/// The recording an offline case needs (its road and settings); `None` for other units.
fn needs_recording(
    config: &StudyConfig,
    timed: &[roadrec_road::TimedRoad],
    unit: &Unit,
) -> Option<(usize, roadrec_coupling::integrate::SolverConfig)> {
    match *unit {
        Unit::Case { road, case, .. } => {
            crate::nonlinear::offline_solvers(case, &config.solver(timed[road].elevation_m.len())).map(|(s, _)| (road, s))
        }
        _ => None,
    }
}

type Planned = (Vec<crate::nonlinear::CaseResult>, Vec<Unit>, Vec<Unit>);

/// The cases of every road (those a road's travel rules out, as not run), and the recording
/// units they share: a recording two cases need is a unit of its own, which they wait for; one
/// that one case needs stays that case's work.
fn plan_cases(config: &StudyConfig, timed: &[roadrec_road::TimedRoad], travel: &[f64]) -> Planned {
    use crate::nonlinear::Case;
    let mut skipped = Vec::new();
    let mut rest: Vec<Unit> = Vec::new();
    for r in 0..timed.len() {
        for &case in &config.cases {
            if case != Case::LinearPair && travel[r] > config.max_travel_m {
                skipped.push(crate::nonlinear::CaseResult::not_run(
                    case,
                    &config.roads[r].name,
                    timed[r].elevation_m.len(),
                    format!(
                        "not run: the road needs {:.3} m of suspension travel (equivalent linear estimate), beyond max_travel_m {} m; the corners have no bump stops",
                        travel[r], config.max_travel_m
                    ),
                ));
                continue;
            }
            rest.push(Unit::Case { road: r, case, shared: false });
        }
    }
    let needs = |u: &Unit| needs_recording(config, timed, u);
    // a recording that two cases need is a unit of its own; one that one case needs is its work
    let mut records: Vec<Unit> = Vec::new();
    for u in &rest {
        if let Some((road, solver)) = needs(u) {
            let same = |v: &Unit| matches!(v, Unit::Record { road: r, solver: s } if *r == road && *s == solver);
            if rest.iter().filter(|v| needs(v) == Some((road, solver))).count() > 1 && !records.iter().any(same) {
                records.push(Unit::Record { road, solver });
            }
        }
    }
    for i in 0..rest.len() {
        let on_record = needs(&rest[i]).is_some_and(|(road, solver)| {
            records.iter().any(|v| matches!(v, Unit::Record { road: r, solver: s } if *r == road && *s == solver))
        });
        if let Unit::Case { shared, .. } = &mut rest[i] {
            *shared = on_record;
        }
    }
    (skipped, records, rest)
}

/// The section 6.2 cases, the accuracy study, the noise study and the "knowing the vehicle"
/// section on worker threads (each unit builds its own models). The two MacPherson offline
/// cases of a road share one recording when they record at the same settings (the default).
fn run_pool(
    config: &StudyConfig,
    out: &Path,
    timed: &[roadrec_road::TimedRoad],
    total: usize,
    progress: &(dyn Fn(usize, usize, &str) + Sync),
) -> Result<Pooled, StudyError> {
    use crate::nonlinear::{Recording, record_offline};
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let travel = crate::nonlinear::travel_estimates(timed, config.rate_hz)?;
    let (skipped, mut records, mut rest) = plan_cases(config, timed, &travel);
    let needs = |u: &Unit| needs_recording(config, timed, u);
    let accuracy_job = match &config.accuracy {
        Some(a) => {
            let r = road_named(config, &a.road, "accuracy.road")?;
            if !(a.duration_s > 0.0) || a.rtols.iter().any(|t| !(*t > 0.0 && *t < 1.0)) {
                return Err(StudyError::Setting {
                    key: "accuracy",
                    value: format!("duration_s {} rtols {:?}", a.duration_s, a.rtols),
                    expected: "duration_s must be positive and every rtol in (0, 1)",
                });
            }
            rest.push(Unit::Accuracy);
            Some((r, a.clone()))
        }
        None => None,
    };
    let noise_job = match &config.noise {
        Some(n) => {
            let r = road_named(config, &n.road, "noise.road")?;
            rest.push(Unit::Noise);
            Some((r, n.clone()))
        }
        None => None,
    };
    if config.knowing.is_some() {
        rest.push(Unit::Knowing);
    }
    // the recordings first (the cases wait for theirs), then costliest first
    let rate = config.rate_hz;
    records.sort_by(|a, b| b.cost(timed, rate).total_cmp(&a.cost(timed, rate)));
    rest.sort_by(|a, b| b.cost(timed, rate).total_cmp(&a.cost(timed, rate)));
    let recording_units = records.len();
    let units: Vec<Unit> = records.into_iter().chain(rest).collect();
    // the recording unit a case waits for
    let after: Vec<Option<usize>> = units
        .iter()
        .map(|u| match (u, needs(u)) {
            (Unit::Case { shared: true, .. }, Some((road, solver))) => {
                units[..recording_units].iter().position(|v| matches!(v, Unit::Record { road: r, solver: s } if *r == road && *s == solver))
            }
            _ => None,
        })
        .collect();
    let threads = if config.threads == 0 { std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1) } else { config.threads };
    let done = AtomicUsize::new(config.roads.len());
    // each recording, or why it failed
    type Shared = Option<Result<std::sync::Arc<Recording>, String>>;
    let recordings: Mutex<Vec<Shared>> = Mutex::new(vec![None; recording_units]);
    let results: Mutex<Vec<Option<CaseOutcome>>> = Mutex::new((0..units.len()).map(|_| None).collect());
    type AccuracyOutcome = Result<(Vec<crate::nonlinear::AccuracyPoint>, Vec<crate::nonlinear::SimulationPoint>), StudyError>;
    let accuracy: Mutex<Option<AccuracyOutcome>> = Mutex::new(None);
    let noise: Mutex<Option<Result<Vec<crate::nonlinear::NoisePoint>, StudyError>>> = Mutex::new(None);
    let knowing: Mutex<Option<Result<crate::knowing::Knowing, StudyError>>> = Mutex::new(None);
    let report = |what: &str| progress(done.fetch_add(1, Ordering::SeqCst) + 1, total, what);
    pool(threads, &after, &|k| match units[k] {
        Unit::Record { road, solver } => {
            let outcome =
                record_offline(&timed[road].elevation_m, config.rate_hz, &solver).map(std::sync::Arc::new).map_err(|e| e.to_string());
            recordings.lock().unwrap_or_else(|e| e.into_inner())[k] = Some(outcome);
        }
        Unit::Case { road: r, case, .. } => {
            let road = &timed[r];
            let shared = after[k].and_then(|i| recordings.lock().unwrap_or_else(|e| e.into_inner())[i].clone());
            let outcome = match shared {
                // a failed recording fails its cases as their own would have
                Some(Err(reason)) => Ok(crate::nonlinear::CaseResult::not_run(case, &config.roads[r].name, road.elevation_m.len(), reason)),
                Some(Ok(rec)) => {
                    crate::nonlinear::run_case(case, &config.roads[r].name, &road.distance_m, &road.elevation_m, config, out, Some(&rec))
                }
                None => crate::nonlinear::run_case(case, &config.roads[r].name, &road.distance_m, &road.elevation_m, config, out, None),
            };
            results.lock().unwrap_or_else(|e| e.into_inner())[k] = Some(outcome);
            report(&format!("{} on {}", case.name(), config.roads[r].name));
        }
        Unit::Accuracy => {
            if let Some((r, a)) = &accuracy_job {
                let n = ((a.duration_s * config.rate_hz) as usize + 1).min(timed[*r].elevation_m.len());
                let truth = &timed[*r].elevation_m[..n];
                let points = crate::nonlinear::accuracy(a.case, truth, config, &a.rtols)
                    .and_then(|p| Ok((p, crate::nonlinear::simulation_accuracy(a.case, truth, config, &a.rtols, &a.rapier_substeps)?)));
                *accuracy.lock().unwrap_or_else(|e| e.into_inner()) = Some(points);
                report("accuracy study");
            }
        }
        Unit::Noise => {
            if let Some((r, n)) = &noise_job {
                let levels: Vec<(f64, f64)> = n.levels.iter().map(|l| (l[0], l[1])).collect();
                *noise.lock().unwrap_or_else(|e| e.into_inner()) =
                    Some(crate::nonlinear::noise_study(n.case, &timed[*r].elevation_m, config, &levels, n.seed));
                report("noise study");
            }
        }
        Unit::Knowing => {
            if let Some(s) = &config.knowing {
                *knowing.lock().unwrap_or_else(|e| e.into_inner()) =
                    Some(crate::knowing::run(s, out, config.rate_hz, config.h_per_s, config.g_per_s));
                report("knowing the vehicle");
            }
        }
    });
    let mut cases = skipped;
    for outcome in results.into_inner().unwrap_or_else(|e| e.into_inner()).into_iter().flatten() {
        cases.push(outcome?);
    }
    // table order: case, then road as configured
    let road_index = |name: &str| config.roads.iter().position(|r| r.name == name).unwrap_or(0);
    let case_index = |c: crate::nonlinear::Case| config.cases.iter().position(|x| *x == c).unwrap_or(0);
    cases.sort_by_key(|c| (case_index(c.case), road_index(&c.road)));
    let (points, simulation_points) = match accuracy.into_inner().unwrap_or_else(|e| e.into_inner()) {
        Some(p) => p?,
        None => (Vec::new(), Vec::new()),
    };
    if let Some((_, a)) = &accuracy_job {
        let series: Vec<(String, Vec<(f64, f64)>)> = [
            roadrec_coupling::integrate::Method::Bdf,
            roadrec_coupling::integrate::Method::Esdirk34,
            roadrec_coupling::integrate::Method::TrBdf2,
        ]
        .iter()
        .map(|m| (m.name().to_string(), points.iter().filter(|p| p.method == *m).map(|p| (p.wall_time_s, p.max_difference_mm)).collect()))
        .collect();
        plots::work_precision(
            &out.join("work_precision.png"),
            &format!("{} on {} s of {}: error vs work", a.case.name(), a.duration_s, a.road),
            "max |u - u_reference| (mm)",
            &series,
        )?;
        let engines = ["bdf", "esdirk34", "tr-bdf2", "rapier"];
        let series: Vec<(String, Vec<(f64, f64)>)> = engines
            .iter()
            .map(|e| {
                let points =
                    simulation_points.iter().filter(|p| p.engine == *e).map(|p| (p.wall_time_s, p.max_wheel_difference_mm)).collect();
                (e.to_string(), points)
            })
            .filter(|(_, p): &(String, Vec<(f64, f64)>)| !p.is_empty())
            .collect();
        plots::work_precision(
            &out.join("work_precision_test_model.png"),
            &format!("test model alone on {} s of {}: error vs work", a.duration_s, a.road),
            "max |wheel height - reference| (mm)",
            &series,
        )?;
    }
    let noise = noise.into_inner().unwrap_or_else(|e| e.into_inner()).transpose()?.unwrap_or_default();
    let knowing = knowing.into_inner().unwrap_or_else(|e| e.into_inner()).transpose()?.unwrap_or_default();
    Ok(Pooled { cases, accuracy: points, simulation_accuracy: simulation_points, noise, knowing })
}

mod report;

#[cfg(test)]
mod tests {
    use super::{Unit, plan_cases, pool};
    use crate::StudyConfig;
    use crate::nonlinear::Case;
    use std::sync::Mutex;

    /// Both offline cases of a road wait for one recording unit of it; a road with one offline
    /// case records within that case; a road ruled out by its travel gets no unit; the other
    /// cases wait for nothing.
    #[test]
    fn offline_cases_share_one_recording_per_road() {
        let road = |n: usize| roadrec_road::TimedRoad {
            time_s: vec![0.0; n],
            distance_m: vec![0.0; n],
            elevation_m: vec![0.0; n],
            rate_hz: 512.0,
            speed_mps: 10.0,
        };
        let timed = [road(100), road(200), road(300)];
        let travel = [0.01, 0.01, 1.0];
        let mut config =
            StudyConfig { cases: vec![Case::MacphersonPair, Case::MacphersonOffline, Case::MacphersonOfflineOde], ..Default::default() };
        config.roads.truncate(3);
        let (skipped, records, cases) = plan_cases(&config, &timed, &travel);
        assert_eq!(skipped.len(), 3, "the third road's cases are not run");
        assert!(matches!(records.as_slice(), [Unit::Record { road: 0, .. }, Unit::Record { road: 1, .. }]), "{records:?}");
        let shared: Vec<(usize, Case, bool)> = cases
            .iter()
            .filter_map(|u| if let Unit::Case { road, case, shared } = *u { Some((road, case, shared)) } else { None })
            .collect();
        for (road, case, is_shared) in &shared {
            assert_eq!(*is_shared, *case != Case::MacphersonPair, "road {road}, {case:?}");
        }
        // with the sampled case alone, its recording is its own
        config.cases = vec![Case::MacphersonOffline];
        let (_, records, cases) = plan_cases(&config, &timed, &travel);
        assert!(records.is_empty());
        assert!(cases.iter().all(|u| matches!(u, Unit::Case { shared: false, .. })));
    }

    /// Every unit runs once, and none before the unit it waits for has finished: on one, two and
    /// four workers, with a chain, a fan-out and free units (the free ones fill the wait).
    #[test]
    fn the_pool_runs_every_unit_once_after_its_dependency() {
        let after = [None, Some(0), Some(0), None, Some(1), None, Some(4)];
        for threads in [1, 2, 4] {
            let log: Mutex<Vec<(usize, bool)>> = Mutex::new(Vec::new());
            pool(threads, &after, &|i| {
                log.lock().unwrap().push((i, true));
                std::thread::sleep(std::time::Duration::from_millis(2));
                log.lock().unwrap().push((i, false));
            });
            let log = log.into_inner().unwrap();
            for (i, dep) in after.iter().enumerate() {
                let start = log.iter().position(|&e| e == (i, true)).expect("started");
                assert_eq!(log.iter().filter(|e| e.0 == i && e.1).count(), 1, "{threads} workers: unit {i} runs once");
                if let Some(d) = dep {
                    let finished = log.iter().position(|&e| e == (*d, false)).expect("finished");
                    assert!(finished < start, "{threads} workers: unit {i} started before {d} finished: {log:?}");
                }
            }
        }
    }
}
