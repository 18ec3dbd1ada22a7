//! `roadrec simulate` and `roadrec recover`.

use super::coupled::{IntegratorArgs, MeasurementArgs, recover_with_plant, settling_time_s, simulate_mechanism};
use super::estimate::{Estimator, KalmanOptions};
use super::road::{RoadArgs, timed_road};
use super::{CliResult, GainArgs, ModelArgs, Output, Path, check_output, usage};
use crate::files::{read_recording, write_columns};
use clap::Args;
use roadrec_coupling::cosim::Formulation;
use roadrec_linear::recovery::{LinearRecovery, SampledLinearRecovery};
use roadrec_signal::Hold;
use roadrec_signal::butterworth::{Pass, digital};
use roadrec_signal::peak_rms;
use roadrec_signal::zero_phase::filtfilt_default;
use serde_json::json;
use stream::Picked;

mod stream;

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
    /// Every sensor's acceleration over time as a plot, PNG (and SVG beside it), one panel per
    /// sensor, drawn from the written CSV.
    #[arg(long)]
    plot: Option<Path>,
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
    /// The recovered road as a plot, PNG (and SVG beside it): over the true road with its
    /// difference in mm where --truth is given (with the Kalman smoother's 2-sigma band), else
    /// every recovered road over time (or distance). The plot holds the whole record, so the
    /// recording is read whole rather than streamed.
    #[arg(long)]
    plot: Option<Path>,
    /// Speed of the truth road when it has no time column, m/s.
    #[arg(long = "speed-mps", value_parser = crate::cli::positive_number, allow_hyphen_values = true)]
    speed_mps: Option<f64>,
    /// High-pass cut-off applied to recovered (and true) roads, Hz.
    #[arg(long = "highpass-hz", allow_negative_numbers = true)]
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
    /// Sensors to recover from: body, wheel, body,wheel, or per corner (body_fl,wheel_fl); the
    /// file may lack the others (default: every sensor of the model).
    #[arg(long)]
    sensors: Option<String>,
    /// controller (the thesis's; default with every sensor) or kalman (filter + RTS smoother
    /// with the road as augmented state; default for a sensor subset).
    #[arg(long)]
    estimator: Option<String>,
    /// Accelerometer noise for the smoother, 1 sigma, m/s^2 (default: estimated from the data).
    #[arg(long = "sensor-noise-mps2", allow_hyphen_values = true)]
    sensor_noise_mps2: Option<f64>,
    /// ISO 8608 class of the road prior for the smoother (default: G_d(n0) estimated).
    #[arg(long = "road-class")]
    road_class: Option<String>,
    /// Give the smoother one accelerometer-bias state per sensor (a constant offset).
    #[arg(long = "estimate-bias")]
    estimate_bias: bool,
    /// Relinearisations of a nonlinear model (a reduced corner) along the trajectory the
    /// smoother recovers (an iterated extended smoother; 0: the linearisation about static
    /// equilibrium only). A multibody mechanism is smoothed about equilibrium.
    #[arg(long = "relinearise", default_value_t = DEFAULT_RELINEARISATIONS)]
    relinearise: usize,
}

/// Relinearisations of the smoother on a reduced corner at most, by default: on 25 s of ISO C
/// and D-E with 0.01 m/s^2 of noise the iteration converges (the road's change below a tenth of
/// its sigma) in 3 to 5.
const DEFAULT_RELINEARISATIONS: usize = 6;

/// Speed assumed for the smoother's road prior when a recording has no speed channel and no
/// --speed-mps is given, m/s (the thesis's and the study's speed).
const DEFAULT_SPEED_MPS: f64 = 10.0;

fn column(data: &[f64], width: usize, index: usize) -> Vec<f64> {
    data.iter().skip(index).step_by(width).copied().collect()
}

/// Pearson correlation of recovered and true heights (`None` for a constant series).
fn pearson(pairs: &[(f64, f64)]) -> Option<f64> {
    let n = pairs.len() as f64;
    let (mx, my) = pairs.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in pairs {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
    }
    let r = sxy / (sxx * syy).sqrt();
    r.is_finite().then_some(r)
}

pub fn simulate(a: &SimulateArgs, quiet: bool) -> CliResult<Output> {
    if let Some(plot) = &a.plot {
        check_output(plot)?;
    }
    let mut output = simulate_to_file(a, quiet)?;
    if let Some(plot) = &a.plot {
        plot_accelerations(&a.out, plot, &format!("simulate {}", a.model.model))?;
        output.text.push_str(&format!("  plot: {}\n", plot.display()));
    }
    Ok(output)
}

/// `simulate --plot`: the `_acc_mps2` columns of the written CSV over its `time_s`, parsed
/// alone (an hour's recording holds them in about 15 MB per sensor).
fn plot_accelerations(csv: &std::path::Path, plot: &std::path::Path, title: &str) -> CliResult<()> {
    let mut rows = roadrec_road::io::table::Rows::open(csv)?;
    let headers = rows.headers().to_vec();
    let time =
        headers.iter().position(|h| h == "time_s").ok_or_else(|| usage(format!("{}: no time_s column to plot against", csv.display())))?;
    let wanted: Vec<usize> = std::iter::once(time).chain((0..headers.len()).filter(|&i| headers[i].ends_with("_acc_mps2"))).collect();
    rows.select(&wanted);
    let mut columns = vec![Vec::new(); wanted.len()];
    while let Some((_, values)) = rows.next_row()? {
        for (c, v) in columns.iter_mut().zip(values) {
            c.push(*v);
        }
    }
    let time = columns.remove(0);
    let channels: Vec<(String, Vec<f64>)> = wanted[1..].iter().map(|&i| headers[i].clone()).zip(columns).collect();
    roadrec_study::plots::channels(plot, &format!("{title}: accelerations"), &time, "time (s)", &channels)?;
    Ok(())
}

fn simulate_to_file(a: &SimulateArgs, quiet: bool) -> CliResult<Output> {
    check_output(&a.out)?;
    if a.model.model.starts_with("reduced:") {
        let params = crate::model_choice::parse_params(a.model.params.as_deref().unwrap_or(""))?;
        let chosen = crate::model_choice::Chosen::resolve(&a.model.model, &params)?;
        let mut road = a.road.timed_heights()?;
        let defaults = super::coupled::RECORDING.for_models(&[&chosen]);
        return super::coupled::simulate_plant(chosen.plant()?.as_mut(), &mut road, &a.out, &a.integrator, defaults, quiet);
    }
    if !crate::model_choice::LINEAR_MODELS.contains(&a.model.model.as_str()) && !a.model.model.contains(':') {
        let m = super::multibody::mechanism(&a.model)?;
        let mut road = a.road.timed_heights()?;
        return simulate_mechanism(&m, &mut road, &a.out, &a.integrator, quiet);
    }
    let model = a.model.build()?;
    simulate_linear(&model, &mut super::road::model_inputs(&a.road, a.road_right.as_deref(), &model)?, &a.out)
}

/// A linear model over its road inputs, written sample by sample as it goes (memory does not
/// grow with the road): the record of [`roadrec_linear::recovery::simulate_vehicle`] (sensors,
/// roads, states), bit for bit, by the same exact discretisation, stepper and output sum.
fn simulate_linear(model: &roadrec_linear::VehicleModel, inputs: &mut super::road::ModelInputs, out: &Path) -> CliResult<Output> {
    let rate_hz = inputs.rate_hz();
    let ss = model.state_space();
    let discrete = roadrec_linear::discretize::discretize(&ss.a, &ss.b, 1.0 / rate_hz, Hold::Linear);
    let (n, l, m) = (ss.states(), ss.outputs(), model.roads());
    let mut stepper = roadrec_linear::stepper::state_stepper(&discrete, m);
    let mut headers = vec!["time_s".to_string()];
    headers.extend(model.sensor_names.iter().cloned());
    headers.extend(model.road_names.iter().cloned());
    headers.extend(model.state_names());
    let mut writer = roadrec_road::io::CsvWriter::create(out, &headers)?;
    let mut row = vec![0.0; 1 + l + m + n];
    let mut w = vec![0.0; m];
    let (mut peaks, mut squares) = (vec![0.0_f64; l], vec![0.0_f64; l]);
    let mut samples = 0;
    while let Some(t) = inputs.next(&mut w)? {
        let x = stepper.step(&w);
        row[0] = t;
        roadrec_linear::recovery::outputs_into(&ss, x, &w, &mut row[1..1 + l]);
        for (i, y) in row[1..1 + l].iter().enumerate() {
            peaks[i] = peaks[i].max(y.abs());
            squares[i] += y * y;
        }
        row[1 + l..1 + l + m].copy_from_slice(&w);
        row[1 + l + m..].copy_from_slice(x);
        writer.row(&row)?;
        samples += 1;
    }
    writer.finish()?;
    let mut sensors = serde_json::Map::new();
    let mut text = format!("wrote {samples} samples at {rate_hz} Hz to {}\n", out.display());
    for (i, name) in model.sensor_names.iter().enumerate() {
        let (peak, rms) = (peaks[i], (squares[i] / samples.max(1) as f64).sqrt());
        text.push_str(&format!("  {name}: peak {peak:.4} rms {rms:.4}\n"));
        let key = name.trim_end_matches("_mps2");
        sensors.insert(format!("{key}_peak_mps2"), json!(peak));
        sensors.insert(format!("{key}_rms_mps2"), json!(rms));
    }
    Ok(Output {
        text,
        json: json!({ "out": out, "model": model.name, "samples": samples, "rate_hz": rate_hz, "speed_mps": inputs.speed_mps(), "accelerations": sensors }),
    })
}

fn parse_hold(text: &str) -> CliResult<Hold> {
    match text {
        "linear" => Ok(Hold::Linear),
        "zero" => Ok(Hold::Zero),
        other => Err(usage(format!("--hold {other}: choose linear or zero"))),
    }
}

/// The recovered roads of a recording, by road input: their first-track flag, their offset
/// along the road and, from the smoother, their 1-sigma band.
struct Recovered<'a> {
    roads: &'a [Vec<f64>],
    track: &'a [usize],
    offsets_m: &'a [f64],
    sigma: Option<&'a [Vec<f64>]>,
}

/// Errors of the recovered roads on the first track against the true road at `truth_path`
/// (each relative to its first sample: the datum accelerations cannot carry), high-passed too
/// when `filtering` gives the filter and the filtered roads; the figures go into `text` and the
/// returned JSON keys.
fn compare_with_truth(
    truth_path: &Path,
    speed_mps: Option<f64>,
    recording: &crate::files::Recording,
    r: &Recovered,
    filtering: Option<(&roadrec_signal::butterworth::Sos, &[Vec<f64>])>,
    text: &mut String,
) -> CliResult<(serde_json::Map<String, serde_json::Value>, Option<TruthTrace>)> {
    let t0 = recording.time_s[0];
    let mut json_errors = serde_json::Map::new();
    // where each sample was on the road: the drive's own distance, or the truth's speed
    let (profile, along): (roadrec_road::Profile, Vec<f64>) = match &recording.distance_m {
        Some(distance) => {
            let options = roadrec_road::io::ImportOptions { speed_mps, ..Default::default() };
            (roadrec_road::io::import(truth_path, &options)?, distance.clone())
        }
        None => {
            let truth = timed_road(truth_path, speed_mps, recording.rate_hz)?;
            let along = recording.time_s.iter().map(|t| truth.speed_mps * (t - t0)).collect();
            (truth.profile, along)
        }
    };
    // a drive's distance is on the truth's own axis (an odometer reading as recorded, or
    // from 0 when integrated from speed); a timed recording starts where the truth starts
    let d0 = if recording.distance_m.is_some() { 0.0 } else { profile.distance_m[0] };
    let (first, last) = (profile.distance_m[0], profile.distance_m[profile.len() - 1]);
    let (start_at, end_at) = (d0 + along[0], d0 + along[along.len() - 1]);
    if end_at > last * (1.0 + 1e-9) + 1e-9 || start_at < first - 1e-9 * (1.0 + first.abs()) {
        return Err(usage(format!(
            "{}: the road covers {first:.3} to {last:.3} m, the recording drives {start_at:.3} to {end_at:.3} m: give a road that covers the drive or cut the recording",
            truth_path.display()
        )));
    }
    let mut diffs = Vec::new();
    let mut diffs_filtered = Vec::new();
    let mut pairs: Vec<(f64, f64)> = Vec::new();
    let mut inside = 0usize;
    let mut trace = None;
    for i in (0..r.roads.len()).filter(|&i| r.track[i] == 0) {
        // heights relative to the first sample: the datum accelerations cannot carry
        let start = profile.elevation_at(d0 + along[0] + r.offsets_m[i]);
        let true_road: Vec<f64> = along.iter().map(|x| profile.elevation_at(d0 + x + r.offsets_m[i]) - start).collect();
        if trace.is_none() {
            trace = Some(TruthTrace {
                road: i,
                distance_m: along.iter().map(|x| d0 + x + r.offsets_m[i]).collect(),
                true_m: true_road.clone(),
            });
        }
        diffs.extend(r.roads[i].iter().zip(&true_road).map(|(u, w)| u - w));
        pairs.extend(r.roads[i].iter().copied().zip(true_road.iter().copied()));
        if let Some(sigma) = r.sigma {
            inside += r.roads[i].iter().zip(&true_road).zip(&sigma[i]).filter(|((u, w), s)| (*u - *w).abs() <= 2.0 * **s).count();
        }
        if let Some((sos, f)) = filtering {
            let true_filtered = filtfilt_default(sos, &true_road)?;
            diffs_filtered.extend(f[i].iter().zip(&true_filtered).map(|(u, w)| u - w));
        }
    }
    let (max, rms) = peak_rms(&diffs);
    json_errors.insert("max_error_m".into(), json!(max));
    json_errors.insert("rms_error_m".into(), json!(rms));
    let correlation = pearson(&pairs);
    json_errors.insert("correlation".into(), json!(correlation));
    text.push_str(&format!(
        "  error: max {:.4} mm, rms {:.4} mm, correlation {:.6}\n",
        max * 1e3,
        rms * 1e3,
        correlation.unwrap_or(f64::NAN)
    ));
    if r.sigma.is_some() {
        let share = inside as f64 / diffs.len().max(1) as f64;
        json_errors.insert("within_2sigma_fraction".into(), json!(share));
        text.push_str(&format!("  {:.1} % of the error inside the 2-sigma band\n", share * 100.0));
    }
    if !diffs_filtered.is_empty() {
        let (max, rms) = peak_rms(&diffs_filtered);
        json_errors.insert("max_error_filtered_m".into(), json!(max));
        json_errors.insert("rms_error_filtered_m".into(), json!(rms));
        text.push_str(&format!("  filtered error: max {:.4} mm, rms {:.4} mm\n", max * 1e3, rms * 1e3));
    }
    Ok((json_errors, trace))
}

/// The true road under the first recovered road of the first track, for the plot: which road,
/// and where and what it is at each sample.
struct TruthTrace {
    road: usize,
    distance_m: Vec<f64>,
    true_m: Vec<f64>,
}

/// `recover --plot`: the first track's first road over the truth (with the 2-sigma band of a
/// smoother), or without a truth every road against time or distance.
fn plot_recovered(
    path: &std::path::Path,
    title: &str,
    recording: &crate::files::Recording,
    roads: &[Vec<f64>],
    names: &[String],
    sigma: Option<&[Vec<f64>]>,
    truth: Option<&TruthTrace>,
) -> CliResult<()> {
    match (truth, sigma) {
        (Some(t), Some(sigma)) => roadrec_study::plots::band(path, title, &t.distance_m, &t.true_m, &roads[t.road], &sigma[t.road])?,
        (Some(t), None) => roadrec_study::plots::profile(path, title, &t.distance_m, &t.true_m, &roads[t.road])?,
        (None, _) => {
            let (x, x_label) = match &recording.distance_m {
                Some(d) => (d, "distance (m)"),
                None => (&recording.time_s, "time (s)"),
            };
            let series: Vec<(String, Vec<(f64, f64)>)> =
                names.iter().zip(roads).map(|(n, r)| (n.clone(), x.iter().copied().zip(r.iter().copied()).collect())).collect();
            roadrec_study::plots::lines(path, &format!("{title}: recovered road"), x_label, "elevation (m)", &series)?;
        }
    }
    Ok(())
}

pub fn recover(a: &RecoverArgs, quiet: bool) -> CliResult<Output> {
    for path in [Some(&a.out), a.plot.as_ref()].into_iter().flatten() {
        check_output(path)?;
    }
    let hold = parse_hold(&a.hold)?;
    let params = crate::model_choice::parse_params(a.gains.model.params.as_deref().unwrap_or(""))?;
    let chosen = crate::model_choice::Chosen::resolve(&a.gains.model.model, &params)?;
    let mut plant = chosen.plant()?;
    let all_sensors = plant.sensor_names();
    let used = super::estimate::resolve_sensors(&all_sensors, a.sensors.as_deref())?;
    let subset = used.len() < all_sensors.len();
    let estimator = Estimator::choose(a.estimator.as_deref(), subset)?;
    let used_names: Vec<String> = used.iter().map(|&i| all_sensors[i].clone()).collect();
    if subset {
        let ss = plant.linearised()?;
        let (resolved, roads) = (ss.select_outputs(&used).resolved_inputs(), ss.inputs());
        if resolved < roads {
            let short: Vec<&str> = used_names.iter().map(|n| n.trim_end_matches("_acc_mps2")).collect();
            return Err(usage(format!(
                "--sensors {}: these sensors resolve {resolved} of the model's {roads} road inputs (their response to the roads has rank {resolved}), so the roads cannot be told apart (a rigid body's corner sensors carry at most its heave, pitch and roll): add wheel sensors, each of which sees its own road, up to one independent sensor per road",
                short.join(",")
            )));
        }
    }
    let linear = matches!(chosen, crate::model_choice::Chosen::Linear(_));
    let formulation = match a.formulation.as_deref() {
        None if linear => Formulation::Ode,
        None => Formulation::Sampled,
        Some(text) => Formulation::parse(text).ok_or_else(|| usage(format!("--formulation {text}: choose sampled, ode or dae")))?,
    };
    // the integrator settings are checked on every path, those that take none included (a
    // linear model's exact recovery, the smoother): a bad --method is an error, not ignored
    a.integrator.config(if formulation == Formulation::Sampled {
        super::coupled::sampled_defaults(&chosen)
    } else {
        super::coupled::OFFLINE.for_models(&[&chosen])
    })?;
    if let crate::model_choice::Chosen::Linear(model) = &chosen {
        if estimator == Estimator::Controller
            && formulation != Formulation::HighGainDae
            && a.truth.is_none()
            && a.plot.is_none()
            && a.highpass_hz.is_none()
            && a.measurement.is_clean()
            && (a.gains.h_per_s.is_some() || !subset)
        {
            let picked = Picked { model, chosen: &chosen, used: &used, used_names: &used_names, sensors: all_sensors.len() };
            return stream::recover_streamed(a, &picked, formulation, hold, plant.as_ref());
        }
    } else if estimator == Estimator::Controller
        && formulation == Formulation::Sampled
        && a.truth.is_none()
        && a.plot.is_none()
        && a.highpass_hz.is_none()
        && a.measurement.is_clean()
        && (a.gains.h_per_s.is_some() || !subset)
    {
        return stream::recover_plant_streamed(a, &chosen, &used, &used_names, all_sensors.len(), quiet);
    }
    let recording = read_recording(&a.accel, &used_names)?;
    let samples = recording.time_s.len();
    let duration = recording.time_s[samples - 1] - recording.time_s[0];
    let measured = a.measurement.measurement().apply(&recording.values, used.len())?;
    let (road_names, road_track, road_offsets) = match &chosen {
        crate::model_choice::Chosen::Linear(model) => (model.road_names.clone(), model.road_track.clone(), model.road_offsets_m.clone()),
        _ => (vec!["road_m".to_string()], vec![0], vec![0.0]),
    };
    let mut sigma_columns: Option<Vec<Vec<f64>>> = None;
    let (roads, extra, settling) = if estimator == Estimator::Kalman {
        let options = KalmanOptions { sensor_noise_mps2: a.sensor_noise_mps2, road_class: a.road_class.clone(), bias: a.estimate_bias };
        let config = options.config()?;
        let speed_assumed = recording.speed_mps.is_none().then(|| a.speed_mps.unwrap_or(DEFAULT_SPEED_MPS));
        let speed = recording.speed_mps.clone().unwrap_or_else(|| vec![speed_assumed.unwrap_or(DEFAULT_SPEED_MPS); samples]);
        let (s, linearisation) = match &chosen {
            crate::model_choice::Chosen::Linear(model) => {
                (super::estimate::kalman(&model.state_space(), &used, &measured, recording.rate_hz, &speed, &config)?, json!("exact"))
            }
            _ if a.relinearise == 0 => {
                let s = super::estimate::kalman(&plant.linearised()?, &used, &measured, recording.rate_hz, &speed, &config)?;
                (s, json!("static equilibrium"))
            }
            _ => {
                // a mechanism's state is redundant (its bodies' poses tied by the loop
                // constraints): it is relinearised through its reduced corner
                let derived = match &chosen {
                    crate::model_choice::Chosen::Mechanism(m) => Some(roadrec_coupling::reduced::ReducedCorner::derive(m)?),
                    _ => None,
                };
                let mut reduced = derived.clone();
                let along: &mut dyn roadrec_coupling::plant::Plant = match reduced.as_mut() {
                    Some(r) => r,
                    None => plant.as_mut(),
                };
                let defaults = if derived.is_some() { super::coupled::SAMPLED_REDUCED } else { super::coupled::sampled_defaults(&chosen) };
                let simulation = a.integrator.config(defaults)?;
                let e = roadrec_coupling::smoother::smooth_extended(
                    along,
                    &used,
                    &measured,
                    recording.rate_hz,
                    &speed,
                    &config,
                    &simulation,
                    a.relinearise,
                )?;
                let info = json!({ "along": "the recovered trajectory", "relinearisations": e.changes_m.len(),
                    "road_changes_m": e.changes_m, "converged": e.converged,
                    "model": derived.map(|_| format!("reduced:{}", a.gains.model.model)) });
                (e.smoothed, info)
            }
        };
        let m = s.roads_m.len() / samples;
        sigma_columns = Some((0..m).map(|i| column(&s.road_sigma_m, m, i)).collect());
        let info = json!({ "estimator": "kalman", "sensor_noise_mps2": s.sensor_noise_mps2, "road_gd_n0_m3": s.road_gd_n0_m3,
            "estimated": s.estimated, "bias_mps2": s.bias_mps2, "log_likelihood": s.log_likelihood,
            "likelihood_evaluations": s.likelihood_evaluations, "speed_assumed_mps": speed_assumed,
            "linearised": !linear, "linearisation": linearisation });
        ((0..m).map(|i| column(&s.roads_m, m, i)).collect::<Vec<_>>(), info, None)
    } else {
        let measured = super::estimate::widen(&measured, &used, all_sensors.len());
        let mut tuning = None;
        let h = match &a.gains.h_per_s {
            Some(h) => h.clone(),
            None if subset => {
                // no thesis gains for a subset: tuned on this recording's acceleration misfit
                let ss = match &chosen {
                    crate::model_choice::Chosen::Linear(model) => model.state_space(),
                    _ => plant.linearised()?,
                };
                let base = chosen.gains(a.gains.g_per_s, &roadrec_linear::recovery::THESIS_H_PER_S)?;
                let pattern = |h: [f64; 2]| chosen.gains(a.gains.g_per_s, &h).unwrap_or_else(|_| base.clone());
                let is_body = |j: usize| all_sensors[j].starts_with("body");
                let t = roadrec_linear::misfit::tune_on_misfit(&ss, &measured, &used, &is_body, recording.rate_hz, &pattern)
                    .map_err(|e| super::CliError { kind: super::Kind::Computation, message: format!("tuning gains for --sensors: {e}") })?;
                let h = t.h_body_wheel_per_s.to_vec();
                tuning = Some(json!({ "h_body_wheel_per_s": h, "misfit_rms_mps2": t.misfit_rms_mps2, "evaluations": t.evaluations,
                    "on": if linear { "the model" } else { "the model linearised about static equilibrium" } }));
                h
            }
            None => roadrec_linear::recovery::THESIS_H_PER_S.to_vec(),
        };
        let gains = super::estimate::subset_gains(&chosen.gains(a.gains.g_per_s, &h)?, &used);
        let settling = settling_time_s(plant.as_ref(), &gains)?;
        if duration < settling {
            return Err(usage(format!(
                "{}: {duration:.3} s of accelerations is shorter than the recovery's settling time {settling:.3} s (4 time constants of its slowest non-drift pole): record longer",
                a.accel.display()
            )));
        }
        let (roads, mut info) = match &chosen {
            crate::model_choice::Chosen::Linear(model) if formulation != Formulation::HighGainDae => {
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
                ((0..roads).map(|i| column(&recovered, roads, i)).collect(), info)
            }
            _ => recover_with_plant(&chosen, &gains, &measured, recording.rate_hz, formulation, &a.integrator, &a.out, quiet)?,
        };
        if let Some(map) = info.as_object_mut() {
            map.insert("estimator".into(), json!("controller"));
            map.insert("g_per_s".into(), json!(gains.g_per_s));
            map.insert("h_per_s".into(), json!(gains.h_per_s.as_slice()));
            map.insert("gains_tuned".into(), json!(tuning));
        }
        (roads, info, Some(settling))
    };
    let recovered_columns = roads;
    let model_name = plant.name();
    let highpass = match a.highpass_hz {
        Some(fc) => Some(digital(a.highpass_order, fc, recording.rate_hz, Pass::High)?),
        None => None,
    };
    let filtered: Option<Vec<Vec<f64>>> = match &highpass {
        Some(sos) => Some(recovered_columns.iter().map(|c| filtfilt_default(sos, c)).collect::<Result<_, _>>()?),
        None => None,
    };
    let mut text = format!("recovered {samples} samples at {:.3} Hz to {}\n", recording.rate_hz, a.out.display());
    let (json_errors, truth_trace) = match &a.truth {
        Some(truth_path) => {
            let recovered =
                Recovered { roads: &recovered_columns, track: &road_track, offsets_m: &road_offsets, sigma: sigma_columns.as_deref() };
            let filtering = highpass.as_ref().zip(filtered.as_deref());
            compare_with_truth(truth_path, a.speed_mps, &recording, &recovered, filtering, &mut text)?
        }
        None => (serde_json::Map::new(), None),
    };
    let mut headers = vec!["time_s".to_string()];
    let mut columns: Vec<&[f64]> = vec![&recording.time_s];
    if let Some(distance) = &recording.distance_m {
        headers.push("distance_m".into());
        columns.push(distance);
    }
    for (i, name) in road_names.iter().enumerate() {
        headers.push(name.clone());
        columns.push(&recovered_columns[i]);
    }
    if let Some(sigma) = &sigma_columns {
        for (i, name) in road_names.iter().enumerate() {
            headers.push(format!("{}_sigma_m", name.trim_end_matches("_m")));
            columns.push(&sigma[i]);
        }
    }
    if let Some(f) = &filtered {
        for (i, name) in road_names.iter().enumerate() {
            headers.push(format!("{}_filtered_m", name.trim_end_matches("_m")));
            columns.push(&f[i]);
        }
    }
    write_columns(&a.out, &headers, &columns)?;
    if let Some(plot) = &a.plot {
        let title = format!("recover {}", a.gains.model.model);
        plot_recovered(plot, &title, &recording, &recovered_columns, &road_names, sigma_columns.as_deref(), truth_trace.as_ref())?;
        text.push_str(&format!("  plot: {}\n", plot.display()));
    }
    let mut json = json!({ "out": a.out, "model": model_name, "samples": samples, "rate_hz": recording.rate_hz,
        "sensors": used_names, "settling_time_s": settling });
    if let Some(map) = json.as_object_mut() {
        map.extend(json_errors);
        if let Some(extra) = extra.as_object() {
            map.extend(extra.clone());
        }
    }
    Ok(Output { text, json })
}
