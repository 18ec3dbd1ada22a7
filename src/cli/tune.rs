//! `tune`: gains tuned on a road (Nelder-Mead or the genetic algorithm, thesis section 5.1) or
//! chosen from the model alone (`--method model`).

use super::analysis::complex_json;
use super::{CliResult, GainArgs, Output, Path, usage};
use clap::Args;
use roadrec_linear::model_gains::Pipeline;
use roadrec_linear::recovery::RecoverySystem;
use roadrec_linear::tune as tuning;
use roadrec_linear::tune::{Method, TuneConfig};
use serde_json::json;

#[derive(Debug, Args)]
pub struct TuneArgs {
    #[command(flatten)]
    gains: GainArgs,
    /// The road recovered during tuning (nelder-mead and genetic; the model method needs none).
    /// With time_s its grid is used, otherwise --speed-mps and --rate-hz.
    #[arg(long)]
    road: Option<Path>,
    /// Speed, m/s: of a distance-only road, and the speed the model method designs for
    /// (default 10).
    #[arg(long = "speed-mps", value_parser = crate::cli::positive_number, allow_hyphen_values = true)]
    speed_mps: Option<f64>,
    /// Sample rate, Hz: of a distance-only road, and of the recordings the model method designs
    /// for.
    #[arg(long = "rate-hz", value_parser = crate::cli::positive_number, allow_hyphen_values = true, default_value_t = 512.0)]
    rate_hz: f64,
    /// nelder-mead or genetic (on --road), or model (from the model alone: the gains that
    /// minimise the recovery error predicted for an ISO 8608 road and the sensor noise).
    #[arg(long, default_value = "nelder-mead")]
    method: String,
    /// GA seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Penalty terms: all (time, stability, flatness), or one of them alone (time is the
    /// thesis's first type, the recovered road against the input road).
    #[arg(long, default_value = "all")]
    penalty: String,
    /// Bounds of each gain LOW,HIGH, 1/s (default 1e3,1e9; 1e3,1e10 for the model method).
    #[arg(long = "bounds-h-per-s", value_delimiter = ',')]
    bounds_h_per_s: Option<Vec<f64>>,
    /// Sensors the gains are for: body, wheel or body,wheel (default: every sensor); the model
    /// method also takes sensors per corner. The gains of the sensors left out are 0.
    #[arg(long)]
    sensors: Option<String>,
    /// Model method: RMS white noise of each used sensor, m/s^2 (default 0, the twin world).
    #[arg(long = "sensor-noise-mps2", allow_negative_numbers = true)]
    sensor_noise_mps2: Option<f64>,
    /// Model method: ISO 8608 class of the road the gains are for (A..H or a boundary such as
    /// C-D; default C). Only its level against the noise matters.
    #[arg(long = "road-class")]
    road_class: Option<String>,
    /// Model method: length of the records the gains are for, s (default 156, the thesis's
    /// 1560 m at 10 m/s): the drift a record's start leaves grows with it.
    #[arg(long = "duration-s", allow_negative_numbers = true)]
    duration_s: Option<f64>,
    /// Model method: the error is the one left after this high pass on both roads, Hz (as
    /// `recover --highpass-hz` compares them; needed with --sensor-noise-mps2, whose double
    /// integral no gain removes).
    #[arg(long = "highpass-hz", allow_negative_numbers = true)]
    highpass_hz: Option<f64>,
    /// Model method: order of that high pass.
    #[arg(long = "highpass-order", default_value_t = 9)]
    highpass_order: usize,
    /// The recovery the gains are tuned or designed with: ode (default: the exact
    /// discretisation from linearly held accelerations; a multibody model's linearisation) or
    /// sampled (the per-sample recursion; for linear models, where `recover --formulation
    /// sampled` runs it exactly).
    #[arg(long)]
    formulation: Option<String>,
    /// Write the search's convergence (every evaluation, the best so far) to this CSV, and a
    /// plot beside it (.png).
    #[arg(long = "history-out")]
    history_out: Option<Path>,
    /// Model method: write how the drift pair's damping trades against the predicted error to
    /// this CSV (the designed gains scaled by 1e-4 to 1e4 along their own direction), and a
    /// plot beside it (.png).
    #[arg(long = "tradeoff-out")]
    tradeoff_out: Option<Path>,
}

/// The recovery `--formulation` names, by default the ODE recovery's exact discretisation for
/// every model. For a multibody model the gains are designed on its linearisation, and the
/// sampled recursion of a linear twin is exact at every H, so it carries no information about
/// the gains: tuned on it the search stops anywhere (the MacPherson and double-wishbone corners'
/// nonlinear sampled recoveries then failed to converge on ISO D-E), designed on it the gains
/// run to the bound (double wishbone 0.041 mm max on 250 m of D-E, against 0.0035 from the ODE
/// design and 0.0036 from the thesis's gains; README, seed 4).
fn pipeline(formulation: Option<&str>) -> CliResult<Pipeline> {
    match formulation {
        None | Some("ode") => Ok(Pipeline::LinearHold),
        Some("sampled") => Ok(Pipeline::Sampled),
        Some(other) => Err(usage(format!("--formulation {other}: choose ode or sampled (the recoveries that run on samples)"))),
    }
}

/// The bounds of `--bounds-h-per-s`, or `default`.
fn bounds(a: &TuneArgs, default: [f64; 2]) -> CliResult<[f64; 2]> {
    match a.bounds_h_per_s.as_deref() {
        None => Ok(default),
        Some([lo, hi]) if *lo > 0.0 && hi > lo && hi.is_finite() => Ok([*lo, *hi]),
        Some(_) => Err(usage("--bounds-h-per-s: give LOW,HIGH in 1/s with 0 < LOW < HIGH, e.g. 1e3,1e9")),
    }
}

/// The recovery model's state space (a mechanism's linearisation) and the plant's sensor names.
fn tune_state_space(chosen: &crate::model_choice::Chosen) -> CliResult<(roadrec_linear::StateSpace, Vec<String>)> {
    let plant = chosen.plant()?;
    let ss = match chosen {
        crate::model_choice::Chosen::Linear(model) => model.state_space(),
        _ => plant.linearised()?,
    };
    Ok((ss, plant.sensor_names()))
}

/// A "no stable gains" failure with where the stable range lies along each axis through the
/// start gains (the model's own stable region, found by [`tuning::stable_range`]).
fn no_stable_gains(
    chosen: &crate::model_choice::Chosen,
    g_per_s: f64,
    start: [f64; 2],
    used: &[usize],
    bounds: [f64; 2],
) -> super::CliError {
    let found = tune_state_space(chosen).ok().map(|(ss, _)| {
        let stable_at = |h: [f64; 2]| {
            chosen
                .gains(g_per_s, &h)
                .ok()
                .map(|g| super::estimate::subset_gains(&g, used))
                .and_then(|g| RecoverySystem::new(&ss, &g).ok())
                .is_some_and(|s| s.poles().iter().all(|p| p.re < 0.0))
        };
        ["body", "wheel"]
            .iter()
            .enumerate()
            .filter(|(axis, _)| start[*axis] > 0.0)
            .map(|(axis, name)| match tuning::stable_range(&stable_at, start, axis, tuning::RANGE_DECADES) {
                Some([lo, hi]) => format!("{name} gain stable from {lo:.3e} to {hi:.3e} 1/s"),
                None => format!("no stable {name} gain from 1 to 1e12 1/s"),
            })
            .collect::<Vec<_>>()
            .join(", ")
    });
    super::CliError {
        kind: super::Kind::Computation,
        message: format!(
            "no gains within --bounds-h-per-s [{:e}, {:e}] give a stable recovery system; along each axis through [{:e}, {:e}] the {}: widen the bounds to include that range",
            bounds[0],
            bounds[1],
            start[0],
            start[1],
            found.unwrap_or_else(|| "stable range could not be computed".into())
        ),
    }
}

pub fn tune(a: &TuneArgs) -> CliResult<Output> {
    let method = match a.method.as_str() {
        "nelder-mead" => Some(Method::NelderMead),
        "genetic" => Some(Method::Genetic),
        "model" => None,
        other => {
            return Err(usage(format!("--method {other}: choose nelder-mead, genetic or model")));
        }
    };
    let params = crate::model_choice::parse_params(a.gains.model.params.as_deref().unwrap_or(""))?;
    let chosen = crate::model_choice::Chosen::resolve(&a.gains.model.model, &params)?;
    let start = a.gains.h_per_s.clone().unwrap_or_else(|| roadrec_linear::recovery::THESIS_H_PER_S.to_vec());
    if start.len() != 2 {
        return Err(usage("tune: --h-per-s takes the two corner gains body,wheel as the start"));
    }
    let start = [start[0], start[1]];
    if let Some(path) = &a.history_out {
        super::check_output(path)?;
    }
    let Some(method) = method else {
        return tune_model(a, &chosen, start);
    };
    for (flag, given) in [
        ("--sensor-noise-mps2", a.sensor_noise_mps2.is_some()),
        ("--road-class", a.road_class.is_some()),
        ("--duration-s", a.duration_s.is_some()),
        ("--highpass-hz", a.highpass_hz.is_some()),
        ("--tradeoff-out", a.tradeoff_out.is_some()),
    ] {
        if given {
            return Err(usage(format!("{flag} is an option of --method model; nelder-mead and genetic tune on --road")));
        }
    }
    let Some(road_path) = &a.road else {
        return Err(usage(format!("tune --method {}: give --road ROAD to tune on (or --method model, which needs no road)", a.method)));
    };
    let road = super::road::timed_road(road_path, a.speed_mps, a.rate_hz)?;
    let weights = match a.penalty.as_str() {
        "all" => [1.0, 1.0, 1.0],
        "time" => [1.0, 0.0, 0.0],
        "stability" => [0.0, 1.0, 0.0],
        "flatness" => [0.0, 0.0, 1.0],
        other => return Err(usage(format!("--penalty {other}: choose all, time, stability or flatness"))),
    };
    let (ss, names) = tune_state_space(&chosen)?;
    let used = super::estimate::resolve_sensors(&names, a.sensors.as_deref())?;
    let axes = search_axes(&ss, &names, &used, a.sensors.as_deref())?;
    let config = TuneConfig {
        axes,
        pipeline: pipeline(a.formulation.as_deref())?,
        g_per_s: a.gains.g_per_s,
        start_h_per_s: start,
        seed: a.seed,
        rate_hz: road.rate_hz,
        weights,
        bounds_h_per_s: bounds(a, TuneConfig::default().bounds_h_per_s)?,
        ..Default::default()
    };
    let tuned = match &chosen {
        crate::model_choice::Chosen::Linear(model) => {
            let inputs = road.model_inputs(model, &road.profile);
            tuning::tune(model, &inputs, method, &config).map(|r| (r, model.name.to_string()))
        }
        _ => {
            // The recovery a multibody model runs is its own twin (the same corner as test and
            // recovery model), so the gains are tuned on the twin of its linearisation: the
            // linearised corner's accelerations on the road, recovered through the same
            // linearisation. Its own nonlinear accelerations recovered through the
            // linearisation would measure the linearisation's mismatch (5 % of the road on 50 m
            // of ISO C for the MacPherson corner), not the gains.
            let plant = chosen.plant()?;
            let heights = road.heights();
            let inputs: Vec<f64> = heights.iter().map(|h| h - heights[0]).collect();
            let run = roadrec_linear::recovery::simulate(&ss, &inputs, 1, road.rate_hz, roadrec_signal::Hold::Linear)?;
            let penalty = roadrec_linear::tune::Penalty::with_accelerations(ss, (1, 2, 1), &inputs, run.outputs, &config)?;
            roadrec_linear::tune::tune_penalty(&penalty, method, &config).map(|r| (r, plant.name()))
        }
    };
    let (result, name) = match tuned {
        Err(roadrec_linear::LinearError::NoStableGains { bounds_h_per_s }) => {
            let start = [if axes[0] { start[0] } else { 0.0 }, if axes[1] { start[1] } else { 0.0 }];
            return Err(no_stable_gains(&chosen, a.gains.g_per_s, start, &used, bounds_h_per_s));
        }
        other => other?,
    };
    if let Some(path) = &a.history_out {
        write_history(path, &result.history, &a.method)?;
    }
    let used_names: Vec<&str> = used.iter().map(|&j| names[j].as_str()).collect();
    Ok(Output {
        text: format!(
            "G {} 1/s, H [{:.6e}, {:.6e}] 1/s, penalty {:.6e} (time {:.3e}, stability {:.3e}, flatness {:.3e}) after {} evaluations\n",
            result.g_per_s,
            result.h_per_s[0],
            result.h_per_s[1],
            result.penalty,
            result.components[0],
            result.components[1],
            result.components[2],
            result.evaluations
        ),
        json: json!({ "model": name, "method": a.method, "sensors": used_names, "formulation": if config.pipeline == Pipeline::Sampled { "sampled" } else { "ode" }, "g_per_s": result.g_per_s, "h_per_s": result.h_per_s, "penalty": result.penalty,
            "penalty_time": result.components[0], "penalty_stability": result.components[1], "penalty_flatness": result.components[2], "evaluations": result.evaluations }),
    })
}

/// The gains a road search varies for `--sensors`: `[h_body, h_wheel]`, one of each kind for
/// every corner, so the subset must be every body sensor, every wheel sensor or both; the
/// kind left out is held at 0 (its sensors unused).
fn search_axes(ss: &roadrec_linear::StateSpace, names: &[String], used: &[usize], spec: Option<&str>) -> CliResult<[bool; 2]> {
    let is_body = |j: usize| names[j].starts_with("body");
    let axes = [used.iter().any(|&j| is_body(j)), used.iter().any(|&j| !is_body(j))];
    let whole_kinds = (0..names.len()).all(|j| used.contains(&j) == axes[usize::from(!is_body(j))]);
    if !whole_kinds {
        return Err(usage(format!(
            "--sensors {}: nelder-mead and genetic tune one body and one wheel gain shared by every corner; give body, wheel or body,wheel (a subset of corners: --method model)",
            spec.unwrap_or("")
        )));
    }
    check_resolves(ss, used, spec)?;
    Ok(axes)
}

/// Refuses a sensor subset that cannot tell every road input apart.
fn check_resolves(ss: &roadrec_linear::StateSpace, used: &[usize], spec: Option<&str>) -> CliResult<()> {
    if used.len() < ss.outputs() {
        let resolved = ss.select_outputs(used).resolved_inputs();
        if resolved < ss.inputs() {
            return Err(usage(format!(
                "--sensors {}: these sensors resolve only {resolved} of the model's {} road inputs; add wheel sensors",
                spec.unwrap_or(""),
                ss.inputs()
            )));
        }
    }
    Ok(())
}

/// `tune --method model`: gains from the model alone ([`roadrec_linear::model_gains`]).
fn tune_model(a: &TuneArgs, chosen: &crate::model_choice::Chosen, start: [f64; 2]) -> CliResult<Output> {
    if a.road.is_some() {
        return Err(usage(
            "--road: the model method designs from the model alone; leave --road out, or tune on it with --method nelder-mead or genetic",
        ));
    }
    if a.penalty != "all" {
        return Err(usage("--penalty is an option of nelder-mead and genetic; the model method minimises the predicted recovery error"));
    }
    let (ss, names) = tune_state_space(chosen)?;
    let used = super::estimate::resolve_sensors(&names, a.sensors.as_deref())?;
    let roads = ss.inputs();
    check_resolves(&ss, &used, a.sensors.as_deref())?;
    if let Some(v) = a.sensor_noise_mps2 {
        if !(v.is_finite() && v >= 0.0) {
            return Err(usage(format!("--sensor-noise-mps2 {v}: give the RMS noise of each sensor as a non-negative number of m/s^2")));
        }
    }
    let gd = match &a.road_class {
        Some(class) => roadrec_road::iso8608::RoadClass::parse(class)?.gd_n0_m3(),
        None => roadrec_linear::model_gains::ModelGainsConfig::default().gd_n0_m3,
    };
    let defaults = roadrec_linear::model_gains::ModelGainsConfig::default();
    let duration_s = a.duration_s.unwrap_or(defaults.duration_s);
    if !(duration_s.is_finite() && duration_s * a.rate_hz >= 2.0 && duration_s <= 1e6) {
        return Err(usage(format!("--duration-s {duration_s}: give the record length in seconds, at least two samples and at most 1e6 s")));
    }
    let speed = a.speed_mps.unwrap_or(10.0);
    if !(speed.is_finite() && speed > 0.0) {
        return Err(usage(format!("--speed-mps {speed}: give a positive speed")));
    }
    if !(a.rate_hz.is_finite() && a.rate_hz > 0.0) {
        return Err(usage(format!("--rate-hz {}: give a positive sample rate", a.rate_hz)));
    }
    let pipeline = pipeline(a.formulation.as_deref())?;
    let noise = a.sensor_noise_mps2.unwrap_or(0.0);
    if noise > 0.0 && a.highpass_hz.is_none() {
        return Err(usage(
            "--sensor-noise-mps2: with noise, the raw error over a record is dominated by the noise's double integral, which no gain removes; give --highpass-hz (the thesis compares after 0.1 or 0.3 Hz, order 9) and compare recoveries with the same --highpass-hz",
        ));
    }
    if let Some(cutoff) = a.highpass_hz {
        roadrec_signal::butterworth::digital(a.highpass_order, cutoff, a.rate_hz, roadrec_signal::butterworth::Pass::High)
            .map_err(|e| usage(format!("--highpass-hz {cutoff} --highpass-order {}: {e}", a.highpass_order)))?;
    }
    let config = roadrec_linear::model_gains::ModelGainsConfig {
        highpass: a.highpass_hz.map(|f| (a.highpass_order, f)),
        pipeline,
        g_per_s: a.gains.g_per_s,
        speed_mps: speed,
        gd_n0_m3: gd,
        noise_mps2: noise,
        rate_hz: a.rate_hz,
        duration_s,
        bounds_h_per_s: bounds(a, defaults.bounds_h_per_s)?,
        ..defaults
    };
    let base = chosen.gains(a.gains.g_per_s, &roadrec_linear::recovery::THESIS_H_PER_S)?;
    let pattern = |h: [f64; 2]| chosen.gains(a.gains.g_per_s, &h).unwrap_or_else(|_| base.clone());
    let is_body = |j: usize| names[j].starts_with("body");
    let design = match roadrec_linear::model_gains::design(&ss, &used, &is_body, &pattern, &config) {
        Err(roadrec_linear::LinearError::NoStableGains { bounds_h_per_s }) => {
            // only the kinds the sensors use have an axis
            let kinds = [used.iter().any(|&j| is_body(j)), used.iter().any(|&j| !is_body(j))];
            let start = [if kinds[0] { start[0] } else { 0.0 }, if kinds[1] { start[1] } else { 0.0 }];
            return Err(no_stable_gains(chosen, a.gains.g_per_s, start, &used, bounds_h_per_s));
        }
        other => other?,
    };
    if let Some(path) = &a.history_out {
        write_history(path, &design.history, &a.method)?;
    }
    if let Some(path) = &a.tradeoff_out {
        super::check_output(path)?;
        write_tradeoff(path, &ss, &used, design.h_per_s, &pattern, &config)?;
    }
    let gains = super::estimate::subset_gains(&pattern(design.h_per_s), &used);
    let system = RecoverySystem::new(&ss, &gains)?;
    let poles = system.poles();
    let rest = tuning::drift_excluded(&poles, roads);
    let slowest = rest.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
    let settling_s = 4.0 / -slowest;
    let name = match chosen {
        crate::model_choice::Chosen::Linear(model) => model.name.to_string(),
        crate::model_choice::Chosen::Mechanism(m) => m.name.clone(),
        crate::model_choice::Chosen::Reduced(r) => r.name.clone(),
    };
    let used_names: Vec<&str> = used.iter().map(|&j| names[j].as_str()).collect();
    // the same prediction for the start gains (the thesis's unless --h-per-s), for comparison
    let reference = roadrec_linear::model_gains::predict(&ss, &super::estimate::subset_gains(&pattern(start), &used), &used, &config)?;
    let q = design.prediction;
    let mut text = format!(
        "G {} 1/s, H [{:.6e}, {:.6e}] 1/s from the model alone ({} road at {speed} m/s, {duration_s} s records at {} Hz, sensor noise {} m/s^2, {} recovery{})\n  predicted RMS error {:.4} mm ({:.4} mm from the road, {:.4} mm from the noise) on a road of {:.2} mm RMS\n  slowest non-drift pole {:.4e} 1/s (settles in {:.3} s); {} evaluations\n",
        design.g_per_s,
        design.h_per_s[0],
        design.h_per_s[1],
        a.road_class.as_deref().unwrap_or("C"),
        a.rate_hz,
        config.noise_mps2,
        if pipeline == Pipeline::Sampled { "sampled" } else { "ode" },
        a.highpass_hz.map(|f| format!(", errors after a {f} Hz order-{} high pass", a.highpass_order)).unwrap_or_default(),
        q.error_m() * 1e3,
        q.road_error_m * 1e3,
        q.noise_error_m * 1e3,
        q.road_rms_m * 1e3,
        slowest,
        settling_s,
        design.evaluations
    );
    match reference {
        Some(r) => text.push_str(&format!("  the start gains [{:e}, {:e}] predict {:.4} mm\n", start[0], start[1], r.error_m() * 1e3)),
        None => text.push_str(&format!("  the start gains [{:e}, {:e}] are unstable here\n", start[0], start[1])),
    }
    Ok(Output {
        text,
        json: json!({ "model": name, "method": "model", "g_per_s": design.g_per_s, "h_per_s": design.h_per_s, "penalty": design.penalty,
            "sensors": used_names, "formulation": if pipeline == Pipeline::Sampled { "sampled" } else { "ode" }, "speed_mps": speed,
            "rate_hz": a.rate_hz, "duration_s": duration_s, "road_gd_n0_m3": gd, "sensor_noise_mps2": config.noise_mps2,
            "predicted_error_m": q.error_m(), "predicted_road_error_m": q.road_error_m, "predicted_noise_error_m": q.noise_error_m,
            "road_rms_m": q.road_rms_m, "highpass_hz": a.highpass_hz, "highpass_order": a.highpass_order, "start_h_per_s": start, "start_predicted_error_m": reference.map(|r| r.error_m()),
            "slowest_pole_re_per_s": slowest, "settling_time_s": settling_s, "poles": complex_json(&poles), "evaluations": design.evaluations }),
    })
}

/// The drift pair's damping against the predicted error along the designed gains' direction:
/// CSV `scale, h_body_per_s, h_wheel_per_s, drift_damping_ratio, drift_period_s,
/// slowest_pole_re_per_s, predicted_error_m` and a log-log plot of error against damping.
fn write_tradeoff(
    path: &std::path::Path,
    ss: &roadrec_linear::StateSpace,
    used: &[usize],
    h: [f64; 2],
    pattern: &dyn Fn([f64; 2]) -> roadrec_linear::recovery::Gains,
    config: &roadrec_linear::model_gains::ModelGainsConfig,
) -> CliResult<()> {
    let mut rows: [Vec<f64>; 7] = Default::default();
    for i in 0..=32 {
        let scale = 10f64.powf(-4.0 + 0.25 * f64::from(i));
        let hs = [h[0] * scale, h[1] * scale];
        let gains = super::estimate::subset_gains(&pattern(hs), used);
        let Some(q) = roadrec_linear::model_gains::predict(ss, &gains, used, config)? else { continue };
        let system = RecoverySystem::new(ss, &gains)?;
        let poles = system.poles();
        // the least damped of the drift poles (the 2 roads smallest; a real pair has damping 1)
        let Some(pair) = poles.iter().take(2 * ss.inputs()).min_by(|x, y| (-x.re / x.norm()).total_cmp(&(-y.re / y.norm()))) else {
            continue;
        };
        let slowest = tuning::drift_excluded(&poles, ss.inputs()).iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
        for (row, value) in rows.iter_mut().zip([
            scale,
            hs[0],
            hs[1],
            -pair.re / pair.norm(),
            if pair.im != 0.0 { 2.0 * std::f64::consts::PI / pair.im.abs() } else { f64::INFINITY },
            slowest,
            q.error_m(),
        ]) {
            row.push(value);
        }
    }
    let headers: Vec<String> =
        ["scale", "h_body_per_s", "h_wheel_per_s", "drift_damping_ratio", "drift_period_s", "slowest_pole_re_per_s", "predicted_error_m"]
            .iter()
            .map(|s| s.to_string())
            .collect();
    let columns: Vec<&[f64]> = rows.iter().map(|r| r.as_slice()).collect();
    crate::files::write_columns(path, &headers, &columns)?;
    let points: Vec<(f64, f64)> = rows[3].iter().zip(&rows[6]).map(|(d, e)| (*d, e * 1e3)).collect();
    roadrec_study::plots::loglog(
        &path.with_extension("png"),
        "drift pair damping against predicted RMS error (designed gains scaled)",
        "drift pair damping ratio",
        "predicted RMS error (mm)",
        &[("model prediction".to_string(), points)],
    )?;
    Ok(())
}

/// The convergence CSV (`evaluation, h_body_per_s, h_wheel_per_s, penalty, best_penalty`) and
/// its plot (best penalty against evaluation), both written atomically.
fn write_history(path: &std::path::Path, history: &[roadrec_linear::tune::Evaluation], method: &str) -> CliResult<()> {
    let mut best = f64::INFINITY;
    let mut rows = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (i, e) in history.iter().enumerate() {
        best = best.min(e.penalty);
        rows.0.push(i as f64 + 1.0);
        rows.1.push(e.h_per_s[0]);
        rows.2.push(e.h_per_s[1]);
        rows.3.push(e.penalty);
        rows.4.push(best);
    }
    let headers: Vec<String> =
        ["evaluation", "h_body_per_s", "h_wheel_per_s", "penalty", "best_penalty"].iter().map(|s| s.to_string()).collect();
    crate::files::write_columns(path, &headers, &[&rows.0, &rows.1, &rows.2, &rows.3, &rows.4])?;
    let points: Vec<(f64, f64)> =
        rows.0.iter().zip(&rows.4).filter(|(_, b)| **b < roadrec_linear::tune::UNSTABLE_PENALTY).map(|(i, b)| (*i, *b)).collect();
    roadrec_study::plots::convergence(&path.with_extension("png"), &format!("tune ({method}): best penalty so far"), &points)?;
    Ok(())
}
