//! `roadrec simulate` and `roadrec recover`.

use super::coupled::{IntegratorArgs, MeasurementArgs, recover_with_plant, settling_time_s, simulate_mechanism};
use super::road::{RoadArgs, timed_road};
use super::{CliResult, GainArgs, ModelArgs, Output, Path, check_output, usage};
use clap::Args;
use roadrec::files::{read_recording, write_columns};
use roadrec_coupling::cosim::Formulation;
use roadrec_linear::VehicleModel;
use roadrec_linear::recovery::{LinearRecovery, SampledLinearRecovery, simulate as simulate_model};
use roadrec_signal::Hold;
use roadrec_signal::butterworth::{Pass, digital};
use roadrec_signal::zero_phase::filtfilt_default;
use serde_json::json;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    model: ModelArgs,
    #[command(flatten)]
    road: RoadArgs,
    /// Right-track road for half-car-roll and full-car (default: the same as --road).
    #[arg(long = "road-right")]
    road_right: Option<Path>,
    /// Output acceleration CSV.
    #[arg(long)]
    out: Path,
    /// Integrator for multibody models.
    #[command(flatten)]
    integrator: IntegratorArgs,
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
    /// How the accelerations are held between samples: linear or zero (linear models with
    /// --formulation ode; ode and dae through the integrator use the linear hold; sampled holds
    /// nothing: it matches the samples themselves).
    #[arg(long, default_value = "linear")]
    hold: String,
    /// sampled (default for multibody models): the road held linearly between samples, as the
    /// vehicle drove it, each sample solved so that the controller's high-gain limit
    /// 0 = -G u + H (r - y) holds at the sample itself; ode (default for linear models, whose ODE
    /// recovery is the exact discretisation): the controller ODE from linearly interpolated
    /// accelerations; dae: its high-gain limit from interpolated accelerations.
    #[arg(long)]
    formulation: Option<String>,
    /// Integrator for multibody recovery models.
    #[command(flatten)]
    integrator: IntegratorArgs,
    /// Accelerometer noise and bias added to the file's accelerations before recovery.
    #[command(flatten)]
    measurement: MeasurementArgs,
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

pub fn simulate(a: &SimulateArgs, quiet: bool) -> CliResult<Output> {
    check_output(&a.out)?;
    if !roadrec::model_choice::LINEAR_MODELS.contains(&a.model.model.as_str()) {
        let m = super::multibody::mechanism(&a.model)?;
        let road = a.road.timed()?;
        return simulate_mechanism(&m, &road, &a.out, &a.integrator, quiet);
    }
    let model = a.model.build()?;
    let left = a.road.timed()?;
    let right = match &a.road_right {
        Some(path) => timed_road(path, Some(left.speed_mps), left.rate_hz)?.profile,
        None => left.profile.clone(),
    };
    let roads = left.model_inputs(&model, &right);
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

pub fn recover(a: &RecoverArgs, quiet: bool) -> CliResult<Output> {
    check_output(&a.out)?;
    let hold = parse_hold(&a.hold)?;
    let params = roadrec::model_choice::parse_params(a.gains.model.params.as_deref().unwrap_or(""))?;
    let chosen = roadrec::model_choice::Chosen::resolve(&a.gains.model.model, &params)?;
    let h = a.gains.h_per_s.clone().unwrap_or_else(|| roadrec_linear::recovery::THESIS_H_PER_S.to_vec());
    let gains = chosen.gains(a.gains.g_per_s, &h)?;
    let plant = chosen.plant()?;
    let recording = read_recording(&a.accel, &plant.sensor_names())?;
    let samples = recording.time_s.len();
    let duration = recording.time_s[samples - 1] - recording.time_s[0];
    let settling = settling_time_s(plant.as_ref(), &gains)?;
    if duration < settling {
        return Err(usage(format!(
            "{}: {duration:.3} s of accelerations is shorter than the recovery's settling time {settling:.3} s (4 time constants of its slowest non-drift pole): record longer",
            a.accel.display()
        )));
    }
    let measured = a.measurement.measurement().apply(&recording.data, plant.sensors())?;
    let linear = matches!(chosen, roadrec::model_choice::Chosen::Linear(_));
    let formulation = match a.formulation.as_deref() {
        None if linear => Formulation::Ode,
        None => Formulation::Sampled,
        Some(text) => Formulation::parse(text).ok_or_else(|| usage(format!("--formulation {text}: choose sampled, ode or dae")))?,
    };
    let (roads, road_names, road_track, road_offsets, extra) = match &chosen {
        roadrec::model_choice::Chosen::Linear(model) if formulation == Formulation::HighGainDae => {
            let (roads, info) =
                recover_with_plant(&chosen, &gains, &measured, recording.rate_hz, formulation, &a.integrator, &a.out, quiet)?;
            (roads, model.road_names.clone(), model.road_track.clone(), model.road_offsets_m.clone(), info)
        }
        roadrec::model_choice::Chosen::Linear(model) => {
            let ss = model.state_space();
            let mut recovered = Vec::new();
            let info = if formulation == Formulation::Sampled {
                // exact: the plant's first-order-hold discretisation, one solve per sample
                SampledLinearRecovery::new(&ss, &gains, recording.rate_hz)?.recover_into(&measured, model.outputs(), &mut recovered)?;
                json!({ "formulation": formulation })
            } else {
                LinearRecovery::new(&ss, &gains, recording.rate_hz, hold)?.recover_into(&measured, model.outputs(), &mut recovered)?;
                json!({ "formulation": formulation, "hold": hold.name() })
            };
            let roads = model.roads();
            if let Some(bad) = recovered.iter().position(|v| !v.is_finite()) {
                let k = bad / roads;
                return Err(super::CliError {
                    kind: super::Kind::Computation,
                    message: format!(
                        "recovery diverged at t = {:.6} s (sample {k}): the recovered road is not finite",
                        recording.time_s[k]
                    ),
                });
            }
            let columns: Vec<Vec<f64>> = (0..roads).map(|i| column(&recovered, roads, i)).collect();
            (columns, model.road_names.clone(), model.road_track.clone(), model.road_offsets_m.clone(), info)
        }
        roadrec::model_choice::Chosen::Mechanism(_) => {
            let (roads, info) =
                recover_with_plant(&chosen, &gains, &measured, recording.rate_hz, formulation, &a.integrator, &a.out, quiet)?;
            (roads, vec!["road_m".to_string()], vec![0], vec![0.0], info)
        }
    };
    let recovered_columns = roads;
    let roads = recovered_columns.len();
    let model_name = plant.name();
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
        for i in (0..roads).filter(|&i| road_track[i] == 0) {
            // heights relative to the first sample: the datum accelerations cannot carry
            let start = truth.profile.elevation_at(d0 + road_offsets[i]);
            let true_road: Vec<f64> = recording
                .time_s
                .iter()
                .map(|t| truth.profile.elevation_at(d0 + truth.speed_mps * (t - t0) + road_offsets[i]) - start)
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
    for (i, name) in road_names.iter().enumerate() {
        headers.push(name.clone());
        columns.push(&recovered_columns[i]);
    }
    if let Some(f) = &filtered {
        for (i, name) in road_names.iter().enumerate() {
            headers.push(format!("{}_filtered_m", name.trim_end_matches("_m")));
            columns.push(&f[i]);
        }
    }
    write_columns(&a.out, &headers, &columns)?;
    let mut json = json!({ "out": a.out, "model": model_name, "samples": samples, "rate_hz": recording.rate_hz, "g_per_s": gains.g_per_s,
        "h_per_s": gains.h_per_s.as_slice(), "settling_time_s": settling });
    if let Some(map) = json.as_object_mut() {
        map.extend(json_errors);
        if let Some(extra) = extra.as_object() {
            map.extend(extra.clone());
        }
    }
    Ok(Output { text, json })
}
