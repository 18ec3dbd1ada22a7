//! `roadrec simulate` and `roadrec recover`.

use super::road::{TimedInput, timed_road};
use super::{CliResult, GainArgs, ModelArgs, Output, Path, check_output, usage};
use clap::Args;
use roadrec::files::{read_recording, write_columns};
use roadrec_linear::VehicleModel;
use roadrec_linear::recovery::{LinearRecovery, simulate as simulate_model};
use roadrec_signal::Hold;
use roadrec_signal::butterworth::{Pass, digital};
use roadrec_signal::zero_phase::filtfilt_default;
use serde_json::json;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Road file; with time_s its grid is used, otherwise --speed-mps and --rate-hz.
    #[arg(long)]
    road: Path,
    /// Right-track road for half-car-roll and full-car (default: the same as --road).
    #[arg(long = "road-right")]
    road_right: Option<Path>,
    /// Speed, m/s (needed for distance-only roads).
    #[arg(long = "speed-mps")]
    speed_mps: Option<f64>,
    /// Sample rate for distance-only roads, Hz.
    #[arg(long = "rate-hz", default_value_t = 512.0)]
    rate_hz: f64,
    /// Output acceleration CSV.
    #[arg(long)]
    out: Path,
    /// Integrator for multibody models: bdf, esdirk34 or tr-bdf2.
    #[arg(long, default_value = "bdf")]
    method: String,
    /// Relative tolerance for multibody models.
    #[arg(long, default_value_t = 1e-6)]
    rtol: f64,
    /// Absolute tolerance for multibody models (m, rad, m/s, rad/s).
    #[arg(long, default_value_t = 1e-6)]
    atol: f64,
}

#[derive(Debug, Args)]
pub struct RecoverArgs {
    #[command(flatten)]
    gains: GainArgs,
    /// Acceleration CSV: time_s and the model's sensor columns.
    #[arg(long)]
    accel: Path,
    /// Output recovered road CSV.
    #[arg(long)]
    out: Path,
    /// True road, for error figures.
    #[arg(long)]
    truth: Option<Path>,
    /// Speed of the truth road when it has no time column, m/s.
    #[arg(long = "speed-mps")]
    speed_mps: Option<f64>,
    /// High-pass cut-off applied to recovered (and true) roads, Hz.
    #[arg(long = "highpass-hz")]
    highpass_hz: Option<f64>,
    /// High-pass order.
    #[arg(long = "highpass-order", default_value_t = 9)]
    highpass_order: usize,
    /// How the accelerations are held between samples: linear or zero.
    #[arg(long, default_value = "linear")]
    hold: String,
}

/// The road inputs of `model` on the time grid: input `i` sees the profile at
/// `distance(t) + offset_i` (rear wheels later), from the left or right track.
fn road_inputs(model: &VehicleModel, left: &TimedInput, right: &roadrec_road::Profile) -> Vec<f64> {
    let roads = model.roads();
    let d0 = left.profile.distance_m[0];
    let mut out = Vec::with_capacity(left.time_s.len() * roads);
    for &t in &left.time_s {
        for i in 0..roads {
            let profile = if model.road_track[i] == 0 { &left.profile } else { right };
            out.push(profile.elevation_at(d0 + left.speed_mps * t + model.road_offsets_m[i]));
        }
    }
    out
}

fn state_names(model: &VehicleModel) -> Vec<String> {
    let mut names = model.coordinates.clone();
    names.extend(model.coordinates.iter().map(|c| {
        if let Some(base) = c.strip_suffix("_m") {
            format!("{base}_rate_mps")
        } else if let Some(base) = c.strip_suffix("_rad") {
            format!("{base}_rate_rad_per_s")
        } else {
            format!("{c}_rate")
        }
    }));
    names
}

fn column(data: &[f64], width: usize, index: usize) -> Vec<f64> {
    data.iter().skip(index).step_by(width).copied().collect()
}

fn peak_rms(values: &[f64]) -> (f64, f64) {
    let peak = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let rms = (values.iter().map(|v| v * v).sum::<f64>() / values.len().max(1) as f64).sqrt();
    (peak, rms)
}

pub fn simulate(a: &SimulateArgs) -> CliResult<Output> {
    check_output(&a.out)?;
    if !roadrec::model_choice::LINEAR_MODELS.contains(&a.model.model.as_str()) {
        return simulate_mechanism(a);
    }
    let model = a.model.build()?;
    let left = timed_road(&a.road, a.speed_mps, a.rate_hz)?;
    let right = match &a.road_right {
        Some(path) => timed_road(path, Some(left.speed_mps), left.rate_hz)?.profile,
        None => left.profile.clone(),
    };
    let roads = road_inputs(&model, &left, &right);
    let ss = model.state_space();
    let sim = simulate_model(&ss, &roads, model.roads(), left.rate_hz, Hold::Linear)?;
    let states = state_names(&model);
    let mut headers = vec!["time_s".to_string()];
    headers.extend(model.sensor_names.iter().cloned());
    headers.extend(model.road_names.iter().cloned());
    headers.extend(states.iter().cloned());
    let mut columns: Vec<Vec<f64>> = vec![left.time_s.clone()];
    columns.extend((0..sim.sensors).map(|i| column(&sim.outputs, sim.sensors, i)));
    columns.extend((0..model.roads()).map(|i| column(&roads, model.roads(), i)));
    columns.extend((0..sim.state_count).map(|i| column(&sim.states, sim.state_count, i)));
    let refs: Vec<&[f64]> = columns.iter().map(|c| c.as_slice()).collect();
    write_columns(&a.out, &headers, &refs)?;
    let mut sensors = serde_json::Map::new();
    let mut text = format!("wrote {} samples at {} Hz to {}\n", left.time_s.len(), left.rate_hz, a.out.display());
    for (i, name) in model.sensor_names.iter().enumerate() {
        let (peak, rms) = peak_rms(&columns[1 + i]);
        text.push_str(&format!("  {name}: peak {peak:.4} rms {rms:.4}\n"));
        let key = name.trim_end_matches("_mps2");
        sensors.insert(format!("{key}_peak_mps2"), json!(peak));
        sensors.insert(format!("{key}_rms_mps2"), json!(rms));
    }
    Ok(Output {
        text,
        json: json!({ "out": a.out, "model": model.name, "samples": left.time_s.len(), "rate_hz": left.rate_hz, "speed_mps": left.speed_mps, "accelerations": sensors }),
    })
}

fn parse_hold(text: &str) -> CliResult<Hold> {
    match text {
        "linear" => Ok(Hold::Linear),
        "zero" => Ok(Hold::Zero),
        other => Err(usage(format!("--hold {other}: choose linear or zero"))),
    }
}

pub fn recover(a: &RecoverArgs) -> CliResult<Output> {
    check_output(&a.out)?;
    let hold = parse_hold(&a.hold)?;
    let model = a.gains.model.build()?;
    let gains = a.gains.gains(&model)?;
    let recording = read_recording(&a.accel, &model.sensor_names)?;
    let samples = recording.time_s.len();
    let ss = model.state_space();
    let recovery = LinearRecovery::new(&ss, &gains, recording.rate_hz, hold)?;
    let mut recovered = Vec::new();
    recovery.recover_into(&recording.data, model.outputs(), &mut recovered)?;
    let roads = model.roads();
    let recovered_columns: Vec<Vec<f64>> = (0..roads).map(|i| column(&recovered, roads, i)).collect();
    if let Some(bad) = recovered.iter().position(|v| !v.is_finite()) {
        let k = bad / roads;
        return Err(super::CliError {
            kind: super::Kind::Computation,
            message: format!("recovery diverged at t = {:.6} s (sample {k}): the recovered road is not finite", recording.time_s[k]),
        });
    }
    let highpass = match a.highpass_hz {
        Some(fc) => Some(digital(a.highpass_order, fc, recording.rate_hz, Pass::High)?),
        None => None,
    };
    let filtered: Option<Vec<Vec<f64>>> = match &highpass {
        Some(sos) => Some(recovered_columns.iter().map(|c| filtfilt_default(sos, c)).collect::<Result<_, _>>()?),
        None => None,
    };
    // errors against the truth, for the roads on the first track
    let t0 = recording.time_s[0];
    let mut json_errors = serde_json::Map::new();
    let mut text = format!("recovered {samples} samples at {:.3} Hz to {}\n", recording.rate_hz, a.out.display());
    if let Some(truth_path) = &a.truth {
        let truth = timed_road(truth_path, a.speed_mps, recording.rate_hz)?;
        let d0 = truth.profile.distance_m[0];
        let mut diffs = Vec::new();
        let mut diffs_filtered = Vec::new();
        for i in (0..roads).filter(|&i| model.road_track[i] == 0) {
            let true_road: Vec<f64> = recording
                .time_s
                .iter()
                .map(|t| truth.profile.elevation_at(d0 + truth.speed_mps * (t - t0) + model.road_offsets_m[i]))
                .collect();
            diffs.extend(recovered_columns[i].iter().zip(&true_road).map(|(u, w)| u - w));
            if let (Some(sos), Some(f)) = (&highpass, &filtered) {
                let true_filtered = filtfilt_default(sos, &true_road)?;
                diffs_filtered.extend(f[i].iter().zip(&true_filtered).map(|(u, w)| u - w));
            }
        }
        let (max, rms) = peak_rms(&diffs);
        json_errors.insert("max_error_m".into(), json!(max));
        json_errors.insert("rms_error_m".into(), json!(rms));
        text.push_str(&format!("  error: max {:.4} mm, rms {:.4} mm\n", max * 1e3, rms * 1e3));
        if !diffs_filtered.is_empty() {
            let (max, rms) = peak_rms(&diffs_filtered);
            json_errors.insert("max_error_filtered_m".into(), json!(max));
            json_errors.insert("rms_error_filtered_m".into(), json!(rms));
            text.push_str(&format!("  filtered error: max {:.4} mm, rms {:.4} mm\n", max * 1e3, rms * 1e3));
        }
    }
    let mut headers = vec!["time_s".to_string()];
    let mut columns: Vec<&[f64]> = vec![&recording.time_s];
    for (i, name) in model.road_names.iter().enumerate() {
        headers.push(name.clone());
        columns.push(&recovered_columns[i]);
    }
    if let Some(f) = &filtered {
        for (i, name) in model.road_names.iter().enumerate() {
            headers.push(format!("{}_filtered_m", name.trim_end_matches("_m")));
            columns.push(&f[i]);
        }
    }
    write_columns(&a.out, &headers, &columns)?;
    let mut json = json!({ "out": a.out, "model": model.name, "samples": samples, "rate_hz": recording.rate_hz, "hold": hold.name(), "g_per_s": gains.g_per_s });
    if let Some(map) = json.as_object_mut() {
        map.extend(json_errors);
    }
    Ok(Output { text, json })
}

fn simulate_mechanism(a: &SimulateArgs) -> CliResult<Output> {
    use roadrec_multibody::dynamics::{Method, SolverConfig, simulate as simulate_mb};
    let method = match a.method.as_str() {
        "bdf" => Method::Bdf,
        "esdirk34" => Method::Esdirk34,
        "tr-bdf2" => Method::TrBdf2,
        other => return Err(usage(format!("--method {other}: choose bdf, esdirk34 or tr-bdf2"))),
    };
    if !(a.rtol > 0.0 && a.rtol < 1.0 && a.atol > 0.0 && a.atol.is_finite()) {
        return Err(usage(format!("--rtol {} --atol {}: rtol must lie in (0, 1), atol be positive", a.rtol, a.atol)));
    }
    let m = super::multibody::mechanism(&a.model)?;
    let road = timed_road(&a.road, a.speed_mps, a.rate_hz)?;
    let d0 = road.profile.distance_m[0];
    let elevation: Vec<f64> = road.time_s.iter().map(|t| road.profile.elevation_at(d0 + road.speed_mps * t)).collect();
    let config = SolverConfig { method, rtol: a.rtol, atol: a.atol, ..Default::default() };
    let clock = std::time::Instant::now();
    let rec = simulate_mb(&m, &elevation, road.rate_hz, &config)
        .map_err(|e| super::CliError { kind: super::Kind::Computation, message: e.to_string() })?;
    let wall = clock.elapsed().as_secs_f64();
    let sensors = rec.sensor_names.len();
    let mut headers = vec!["time_s".to_string()];
    let mut columns: Vec<Vec<f64>> = vec![rec.time_s.clone()];
    for (i, name) in rec.sensor_names.iter().enumerate() {
        headers.push(format!("{name}_acc_mps2"));
        columns.push(column(&rec.accelerations_mps2, sensors, i));
    }
    headers.push("road_m".into());
    columns.push(elevation.clone());
    for (i, name) in rec.sensor_names.iter().enumerate() {
        headers.push(format!("{name}_z_m"));
        columns.push(column(&rec.heights_m, sensors, i));
    }
    let refs: Vec<&[f64]> = columns.iter().map(|c| c.as_slice()).collect();
    write_columns(&a.out, &headers, &refs)?;
    let mut json_sensors = serde_json::Map::new();
    let mut text = format!(
        "wrote {} samples of {} to {} in {wall:.2} s ({:.1} x real time)\n",
        rec.time_s.len(),
        m.name,
        a.out.display(),
        rec.time_s[rec.time_s.len() - 1] / wall
    );
    for (i, name) in rec.sensor_names.iter().enumerate() {
        let (peak, rms) = peak_rms(&columns[1 + i]);
        text.push_str(&format!("  {name}_acc_mps2: peak {peak:.4} rms {rms:.4}\n"));
        json_sensors.insert(format!("{name}_acc_peak_mps2"), json!(peak));
        json_sensors.insert(format!("{name}_acc_rms_mps2"), json!(rms));
    }
    let s = rec.statistics;
    Ok(Output {
        text,
        json: json!({ "out": a.out, "model": m.name, "samples": rec.time_s.len(), "rate_hz": road.rate_hz, "accelerations": json_sensors,
            "max_constraint_residual": rec.max_constraint_residual, "wall_time_s": wall, "method": a.method, "rtol": a.rtol, "atol": a.atol,
            "statistics": { "number_of_steps": s.number_of_steps, "number_of_error_test_failures": s.number_of_error_test_failures,
                "number_of_nonlinear_solver_iterations": s.number_of_nonlinear_solver_iterations, "number_of_linear_solver_setups": s.number_of_linear_solver_setups,
                "number_of_rhs_evaluations": s.number_of_rhs_evaluations } }),
    })
}
