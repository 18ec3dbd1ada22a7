//! `roadrec identify`: vehicle parameters from a recording, with the road known (output-error
//! fit of the model's accelerations) or unknown (the quarter car's body driven by its wheel).

use super::Path;
use super::road::timed_road;
use super::{CliResult, Output, check_output, usage};
use crate::files::{read_recording, write_columns};
use clap::Args;
use roadrec_linear::identify::{Identification, Parametrised, Record, Settings, Transmissibility, VehicleParameters, identify};
use roadrec_linear::models::{FullCarParams, HalfCarPitchParams, HalfCarRollParams, QuarterCarParams};
use serde_json::{Value, json};

#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// quarter-car, half-car-pitch, half-car-roll or full-car.
    #[arg(long, default_value = "quarter-car")]
    model: String,
    /// Starting values (and the geometry, which is held), key=value,...; default the model's.
    #[arg(long)]
    params: Option<String>,
    /// Parameters to hold, key=value,... (one mass at least: accelerations fix forces per unit
    /// mass only).
    #[arg(long)]
    fix: Option<String>,
    /// Acceleration CSV: time_s, the sensor columns, and speed_mps or distance_m for a drive
    /// at varying speed over a road on distance.
    #[arg(long)]
    accel: Path,
    /// The road driven (a profiled test road): with it every parameter but the held ones is
    /// fitted; without it (quarter car, body and wheel sensors) the spring and damper.
    #[arg(long)]
    road: Option<Path>,
    /// Right-track road for half-car-roll and full-car (default: the same as --road).
    #[arg(long = "road-right")]
    road_right: Option<Path>,
    /// Speed over a road on distance when the recording has no speed_mps or distance_m, m/s.
    #[arg(long = "speed-mps", value_parser = crate::cli::positive_number, allow_hyphen_values = true)]
    speed_mps: Option<f64>,
    /// The sensors used (body, wheel, body_front, ...); default every sensor of the model.
    #[arg(long)]
    sensors: Option<String>,
    /// Measured and fitted accelerations as a CSV.
    #[arg(long)]
    out: Option<Path>,
    /// Measured against fitted accelerations, PNG (and SVG beside it).
    #[arg(long)]
    plot: Option<Path>,
    /// A multibody corner: skip the model-mismatch estimate (the full corner at the identified
    /// values driven over the road and fitted again through its reduced corner), which roughly
    /// triples the run time; the uncertainties are then statistical only.
    #[arg(long = "skip-mismatch")]
    skip_mismatch: bool,
    /// A multibody corner: report the identified values less the reduced corner's mismatch
    /// (one step of indirect inference; the real-car calibration's errors fall from 0.2-0.6 %
    /// to 0.003-0.013 %). The uncertainty keeps the mismatch in quadrature, a bound on what
    /// the correction leaves.
    #[arg(long = "correct-mismatch")]
    correct_mismatch: bool,
    /// Without --road: iso8608, the road taken as ISO 8608's random process of waviness 2 (the
    /// smoother's prior, intensity estimated); every free parameter is then fitted by maximum
    /// likelihood, the tire and unsprung mass too, from any sensors (quarter car; hold one mass).
    #[arg(long = "road-prior")]
    road_prior: Option<String>,
}

/// A model's parametrisation, its default values and its sensor names.
type Parametrisation = (Box<dyn Parametrised>, Vec<f64>, Vec<String>);

/// A linear model's parametrisation.
fn parametrised(name: &str) -> CliResult<Parametrisation> {
    fn boxed<T: roadrec_linear::identify::ModelParams + Default + 'static>() -> CliResult<Parametrisation> {
        let p = VehicleParameters::new(T::default())?;
        let names = T::default().assemble()?.sensor_names;
        let values = p.values()?;
        Ok((Box::new(p), values, names))
    }
    match name {
        "quarter-car" => boxed::<QuarterCarParams>(),
        "half-car-pitch" => boxed::<HalfCarPitchParams>(),
        "half-car-roll" => boxed::<HalfCarRollParams>(),
        "full-car" => boxed::<FullCarParams>(),
        other => Err(usage(format!(
            "identify --model {other}: identification takes a linear model (quarter-car, half-car-pitch, half-car-roll, full-car) or a multibody corner"
        ))),
    }
}

fn set(keys: &[String], values: &mut [f64], pairs: &[(String, f64)], flag: &str) -> CliResult<Vec<usize>> {
    let mut indices = Vec::new();
    for (key, v) in pairs {
        let i = keys
            .iter()
            .position(|k| k == key)
            .ok_or_else(|| usage(format!("{flag}: this model has no parameter '{key}': it has {}", keys.join(", "))))?;
        if !(v.is_finite() && *v >= 0.0) {
            return Err(usage(format!("{flag}: {key} = {v}: give a finite, non-negative value")));
        }
        values[i] = *v;
        indices.push(i);
    }
    Ok(indices)
}

pub fn identify_command(a: &IdentifyArgs) -> CliResult<Output> {
    for path in [&a.out, &a.plot].into_iter().flatten() {
        check_output(path)?;
    }
    if !crate::model_choice::LINEAR_MODELS.contains(&a.model.as_str()) {
        return identify_multibody(a);
    }
    if a.skip_mismatch || a.correct_mismatch {
        return Err(usage(format!(
            "--skip-mismatch and --correct-mismatch are options of a multibody corner (fitted through its reduced corner); {} is fitted as itself",
            a.model
        )));
    }
    let (model, mut start, sensor_names) = parametrised(&a.model)?;
    let keys = model.keys().to_vec();
    let params = crate::model_choice::parse_params(a.params.as_deref().unwrap_or(""))?;
    set(&keys, &mut start, &params, "--params")?;
    let fixed_pairs = crate::model_choice::parse_params(a.fix.as_deref().unwrap_or(""))
        .map_err(|e| usage(e.to_string().replacen("--params", "--fix", 1)))?;
    let fixed = set(&keys, &mut start, &fixed_pairs, "--fix")?;
    let used = super::estimate::resolve_sensors(&sensor_names, a.sensors.as_deref())?;
    let used_names: Vec<String> = used.iter().map(|&i| sensor_names[i].clone()).collect();
    if let Some(prior) = &a.road_prior {
        if prior != "iso8608" && prior != "power-law" {
            return Err(usage(format!(
                "--road-prior {prior}: choose iso8608 (ISO 8608's random road, waviness 2) or power-law (its waviness fitted too)"
            )));
        }
        if a.road.is_some() {
            return Err(usage("--road-prior: with --road the road is known and no prior is needed; leave one of them out"));
        }
        if a.model != "quarter-car" {
            return Err(usage(format!(
                "identify --model {} --road-prior: the road-prior fit is built for the quarter car; give --road for a half or full car",
                a.model
            )));
        }
        if !fixed.iter().any(|&i| keys[i].ends_with("_mass_kg")) {
            return Err(usage(
                "--road-prior: accelerations fix forces per unit mass only, so one mass must be held: --fix sprung_mass_kg=VALUE (the corner load)",
            ));
        }
    } else if a.road.is_none() {
        if a.model != "quarter-car" {
            return Err(usage(format!(
                "identify --model {} without --road: the body of a half or full car is driven by every wheel at once, so only the quarter car is identified without the road; give the road driven (--road)",
                a.model
            )));
        }
        if !(used_names.iter().any(|n| n == "body_acc_mps2") && used_names.iter().any(|n| n == "wheel_acc_mps2")) {
            return Err(usage(
                "identify without --road needs the body and the wheel accelerometer (--sensors body,wheel): the body's response to its wheel gives the spring and damper; a body sensor alone gives nothing without the road",
            ));
        }
    }
    let recording = read_recording(&a.accel, &used_names)?;
    let samples = recording.time_s.len();
    let linear_model = crate::model_choice::resolve(&a.model, &params)?;

    if a.road_prior.is_some() {
        return identify_with_road_prior(a, model.as_ref(), &keys, &start, &fixed, &used, &recording);
    }
    let (fit, fit_keys, free, not_identifiable, measured) = match &a.road {
        Some(road_path) => {
            // a parameter at zero (the rear anti-roll bar by default) is held: the fit is on a
            // log scale; a positive --params start frees it
            let free: Vec<usize> = (0..keys.len()).filter(|&i| !fixed.contains(&i) && model.can_free(&keys[i]) && start[i] > 0.0).collect();
            if free.is_empty() {
                return Err(usage("--fix holds every parameter: leave at least one free to identify"));
            }
            let inputs = road_inputs(a, road_path, &recording, &linear_model)?;
            let record = Record {
                inputs: &inputs,
                measured: &recording.values,
                outputs: used.clone(),
                rate_hz: recording.rate_hz,
                hold: roadrec_signal::Hold::Linear,
                weights: Vec::new(),
            };
            let fit = identify(model.as_ref(), &start, &free, &record, Settings::default())?;
            (fit, keys.clone(), free, Vec::new(), recording.values.clone())
        }
        None => {
            let (fit, free, body_acc) = transmissibility_fit(&keys, &start, &fixed, &recording)?;
            let reduced = Transmissibility::default();
            let road_only = "it acts only through the road under the tire: give the road driven (--road) to identify it";
            let unknown: Vec<(String, String)> =
                ["unsprung_mass_kg", "tire_stiffness_n_per_m"].iter().map(|k| (k.to_string(), road_only.to_string())).collect();
            (fit, reduced.keys().to_vec(), free, unknown, body_acc)
        }
    };
    report(a, &recording, &fit, &fit_keys, &free, &keys, &start, &fixed, &not_identifiable, &measured, samples)
}

/// The quarter car's spring and damper from its body driven by its wheel (the road unknown):
/// the fit, its free keys (of [`Transmissibility`]) and the body's acceleration.
fn transmissibility_fit(
    keys: &[String],
    start: &[f64],
    fixed: &[usize],
    recording: &crate::files::Recording,
) -> CliResult<(Identification, Vec<usize>, Vec<f64>)> {
    let (wheel_acc, body_acc) = (recording.require("wheel_acc_mps2")?, recording.require("body_acc_mps2")?);
    let reduced = Transmissibility::default();
    let value = |key: &str| start[keys.iter().position(|k| k == key).expect("quarter-car key")];
    let reduced_start = [value("sprung_mass_kg"), value("spring_stiffness_n_per_m"), value("damping_ns_per_m")];
    let reduced_fixed: Vec<usize> =
        fixed.iter().filter_map(|&i| reduced.keys().iter().position(|k| *k == keys[i])).filter(|&i| i != 0).collect();
    let free: Vec<usize> = [1, 2].into_iter().filter(|i| !reduced_fixed.contains(i)).collect();
    if free.is_empty() {
        return Err(usage("--fix holds the spring and the damper: without --road they are all the recording can give"));
    }
    let record = Record {
        inputs: &wheel_acc,
        measured: &body_acc,
        outputs: vec![0],
        rate_hz: recording.rate_hz,
        hold: roadrec_signal::Hold::Linear,
        weights: Vec::new(),
    };
    let fit = identify(&reduced, &reduced_start, &free, &record, Settings::default())?;
    Ok((fit, free, body_acc))
}

/// `identify --road-prior iso8608`: every free parameter by maximum likelihood under the road
/// prior ([`roadrec_linear::identify::identify_with_prior`]); the fitted accelerations are the
/// identified model driven over the road the smoother recovers at the optimum, plus its bias.
#[allow(clippy::too_many_arguments)]
fn identify_with_road_prior(
    a: &IdentifyArgs,
    model: &dyn roadrec_linear::identify::Parametrised,
    keys: &[String],
    start: &[f64],
    fixed: &[usize],
    used: &[usize],
    recording: &crate::files::Recording,
) -> CliResult<Output> {
    use roadrec_linear::identify::identify_with_prior;
    let samples = recording.time_s.len();
    let speed_assumed = recording.speed_mps.is_none().then(|| a.speed_mps.unwrap_or(10.0));
    let speed = recording.speed_mps.clone().unwrap_or_else(|| vec![speed_assumed.unwrap_or(10.0); samples]);
    let mean_speed = speed.iter().sum::<f64>() / speed.len().max(1) as f64;
    if let Some(k) = speed.iter().position(|v| (v / mean_speed - 1.0).abs() > 0.02) {
        return Err(usage(format!(
            "{}, line {}: the speed is {:.3} m/s against a mean of {mean_speed:.3}: the road-prior fit needs a constant speed (within 2 %), since the road's spectrum in time moves with it; cut the recording to a steady stretch",
            a.accel.display(),
            k + 2,
            speed[k]
        )));
    }
    let free: Vec<usize> = (0..keys.len()).filter(|&i| !fixed.contains(&i) && model.can_free(&keys[i]) && start[i] > 0.0).collect();
    if free.is_empty() {
        return Err(usage("--fix holds every parameter: leave at least one free to identify"));
    }
    // With body and wheel sensors the spring and damper come from the body's response to the
    // wheel, which needs no prior and is exact in the time domain; the prior then gives the
    // tire and the unsprung mass from the wheel's spectrum alone. Fitted on both spectra at
    // once, the Hann window's leakage around the body's resonance breaks the two channels'
    // exact proportion, which the fit can only read as noise (0.98 m/s^2 for 0.01 given) and
    // as a 1.4 % bias in the spring and damper (30 s of ISO D-E).
    let mut start = start.to_vec();
    let mut first: Vec<(usize, f64, Option<roadrec_linear::identify::Unidentifiable>)> = Vec::new();
    let mut prior_outputs = used.to_vec();
    let mut prior_measured = recording.values.clone();
    if used.len() == 2 {
        let (fit, t_free, _) = transmissibility_fit(keys, &start, fixed, recording)?;
        let t_keys = Transmissibility::default().keys().to_vec();
        for (slot, &tj) in t_free.iter().enumerate() {
            let i = keys.iter().position(|k| *k == t_keys[tj]).expect("a quarter-car key");
            start[i] = fit.values[tj];
            first.push((i, fit.uncertainty[slot], fit.unidentifiable[slot].clone()));
        }
        let wheel = used.iter().position(|&j| j == 1).expect("body and wheel");
        prior_outputs = vec![used[wheel]];
        prior_measured = recording.values.iter().skip(wheel).step_by(2).copied().collect();
    }
    let start = start.as_slice();
    let prior_free: Vec<usize> = free.iter().copied().filter(|i| !first.iter().any(|(j, _, _)| j == i)).collect();
    let prior = if prior_free.is_empty() {
        return Err(usage(
            "--fix holds the tire and the unsprung mass: with body and wheel sensors the spring and damper need no road prior; leave --road-prior out",
        ));
    } else {
        let waviness = if a.road_prior.as_deref() == Some("power-law") {
            roadrec_linear::identify::Waviness::Fitted
        } else {
            roadrec_linear::identify::Waviness::Iso
        };
        identify_with_prior(model, start, &prior_free, &prior_measured, &prior_outputs, recording.rate_hz, mean_speed, waviness)?
    };
    let uncertainty: Vec<f64> = free
        .iter()
        .map(|i| match first.iter().find(|(j, _, _)| j == i) {
            Some((_, sigma, _)) => *sigma,
            None => prior.uncertainty[prior_free.iter().position(|j| j == i).expect("free")],
        })
        .collect();
    let unidentifiable: Vec<Option<roadrec_linear::identify::Unidentifiable>> = free
        .iter()
        .map(|i| match first.iter().find(|(j, _, _)| j == i) {
            Some((_, _, u)) => u.clone(),
            None => prior.unidentifiable[prior_free.iter().position(|j| j == i).expect("free")].clone(),
        })
        .collect();
    // the fitted accelerations: the identified model over the road the smoother recovers
    let (ss, _) = model.system(&prior.values, &[])?;
    let plant = ss.select_outputs(used);
    let kalman = roadrec_linear::kalman::KalmanConfig {
        sensor_noise_mps2: Some(prior.sensor_noise_mps2),
        road_gd_n0_m3: Some(prior.road_gd_n0_m3),
        ..Default::default()
    };
    let smoothed = roadrec_linear::kalman::smooth(&plant, &recording.values, used.len(), recording.rate_hz, &speed, &kalman)?;
    let run = roadrec_linear::recovery::simulate(&plant, &smoothed.roads_m, 1, recording.rate_hz, roadrec_signal::Hold::Linear)?;
    let width = used.len();
    let bias: Vec<f64> = (0..width).map(|i| smoothed.bias_mps2.get(i).copied().unwrap_or(0.0)).collect();
    let fitted: Vec<f64> = run.outputs.iter().enumerate().map(|(k, y)| y + bias[k % width]).collect();
    let residual: Vec<f64> = recording.values.iter().zip(&fitted).map(|(r, f)| r - f).collect();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    let column = |data: &[f64], i: usize| -> Vec<f64> { data.iter().skip(i).step_by(width).copied().collect() };
    let channel_rms_mps2: Vec<f64> = (0..width).map(|i| rms(&column(&residual, i))).collect();
    let variance: f64 = (0..width)
        .map(|i| {
            let c = column(&recording.values, i);
            let mean = c.iter().sum::<f64>() / c.len() as f64;
            c.iter().map(|x| (x - mean).powi(2)).sum::<f64>()
        })
        .sum();
    let fit = Identification {
        values: prior.values.clone(),
        free: free.clone(),
        uncertainty,
        unidentifiable,
        fit_rms_mps2: rms(&residual),
        explained_variance: 1.0 - residual.iter().map(|x| x * x).sum::<f64>() / variance.max(f64::MIN_POSITIVE),
        channel_rms_mps2,
        bias_mps2: bias,
        fitted,
        evaluations: prior.evaluations,
        termination: "Whittle likelihood maximised (Nelder-Mead, restarted once)".into(),
    };
    let mut out = report(a, recording, &fit, keys, &free, keys, start, fixed, &[], &recording.values, samples)?;
    if let Some(map) = out.json.as_object_mut() {
        map.insert("road_prior".into(), json!(a.road_prior));
        map.insert("road_waviness".into(), json!(prior.waviness));
        map.insert("sensor_noise_mps2".into(), json!(prior.sensor_noise_mps2));
        map.insert("road_gd_n0_m3".into(), json!(prior.road_gd_n0_m3));
        map.insert("log_likelihood".into(), json!(prior.log_likelihood));
        map.insert("band_hz".into(), json!(prior.band_hz));
        // what rests on the prior's shape (docs/identify.md: biased tens of percent on a measured
        // road that is no power law over the band)
        let prior_dependent: Vec<&String> = prior_free.iter().map(|&i| &keys[i]).collect();
        map.insert("prior_dependent".into(), json!(prior_dependent));
        map.insert("segments".into(), json!(prior.segments));
        map.insert("speed_assumed_mps".into(), json!(speed_assumed));
    }
    out.text = format!(
        "(road unknown: Whittle likelihood under a power-law road prior over {:.2}-{:.2} Hz; road G_d(n0) {:.3e} m^3, waviness {:.3}{}; noise {:.3e} m/s^2)\n{}",
        prior.band_hz[0],
        prior.band_hz[1],
        prior.road_gd_n0_m3,
        prior.waviness,
        if a.road_prior.as_deref() == Some("power-law") { " (fitted)" } else { " (ISO 8608)" },
        prior.sensor_noise_mps2,
        out.text
            + &format!(
                "  resting on the road prior's shape (its uncertainties hold only for a road that follows it): {}\n",
                prior_free.iter().map(|&i| keys[i].as_str()).collect::<Vec<_>>().join(", ")
            )
    );
    Ok(out)
}

/// The heights under each tire at each sample.
fn road_inputs(
    a: &IdentifyArgs,
    road_path: &Path,
    recording: &crate::files::Recording,
    model: &roadrec_linear::VehicleModel,
) -> CliResult<Vec<f64>> {
    let t0 = recording.time_s[0];
    let open = |path: &Path| -> CliResult<roadrec_road::Profile> {
        match &recording.distance_m {
            Some(_) => {
                Ok(roadrec_road::io::import(path, &roadrec_road::io::ImportOptions { speed_mps: a.speed_mps, ..Default::default() })?)
            }
            None => Ok(timed_road(path, a.speed_mps, recording.rate_hz)?.profile),
        }
    };
    let left = open(road_path)?;
    let right = match &a.road_right {
        Some(path) => open(path)?,
        None => left.clone(),
    };
    // where each sample is on the road's own axis: a drive's distance as recorded, or the
    // road's start driven at its speed
    let along: Vec<f64> = match &recording.distance_m {
        Some(d) => d.clone(),
        None => {
            let speed = timed_road(road_path, a.speed_mps, recording.rate_hz)?.speed_mps;
            recording.time_s.iter().map(|t| left.distance_m[0] + speed * (t - t0)).collect()
        }
    };
    let right_path = a.road_right.as_ref().unwrap_or(road_path);
    for i in 0..model.roads() {
        let (profile, name) = if model.road_track[i] == 0 { (&left, road_path) } else { (&right, right_path) };
        let (first, last) = (profile.distance_m[0], profile.distance_m[profile.len() - 1]);
        // a rear wheel starts behind the road's first sample, on its first height, as simulate
        // drives it; the front wheels must start on the road
        let (lo, hi) = (along[0], along[along.len() - 1] + model.road_offsets_m[i]);
        if lo < first - 1e-9 * (1.0 + first.abs()) || hi > last * (1.0 + 1e-9) + 1e-9 {
            return Err(usage(format!(
                "{}: the road covers {first:.3} to {last:.3} m, the recording drives {lo:.3} to {hi:.3} m under {}: give a road that covers the drive or cut the recording",
                name.display(),
                model.road_names[i]
            )));
        }
    }
    let mut inputs = Vec::with_capacity(along.len() * model.roads());
    for x in &along {
        for i in 0..model.roads() {
            let profile = if model.road_track[i] == 0 { &left } else { &right };
            inputs.push(profile.elevation_at(x + model.road_offsets_m[i]));
        }
    }
    Ok(inputs)
}

#[allow(clippy::too_many_arguments)]
/// The reduced corner's mismatch with the full corner at the identified values, per free
/// parameter: the full corner (`--model` with `--params` and the identified values) is driven
/// over the same road on the recording's time grid, its noise-free accelerations at the used
/// sensors are fitted again through the reduced corner from the identified values, and the
/// refit less the identified value is what the reduced corner makes of a full corner whose
/// parameters it knows. The fit's Jacobian uncertainty sees the mismatch only as residual
/// size; as a systematic error it is larger than that (the real-car calibration: 17 to 59
/// statistical sigmas), so it enters the reported uncertainty in quadrature.
fn mismatch(
    a: &IdentifyArgs,
    params: &[(String, f64)],
    keys: &[String],
    fit: &Identification,
    fitted: &roadrec_coupling::reduced::ReducedFit,
) -> CliResult<Vec<f64>> {
    let computation = |e: roadrec_coupling::CouplingError| super::CliError {
        kind: super::Kind::Computation,
        message: format!("the model-mismatch estimate (--skip-mismatch leaves it out): {e}"),
    };
    let mut at: Vec<(String, f64)> = params.iter().filter(|(k, _)| !keys.contains(k)).cloned().collect();
    at.extend(keys.iter().cloned().zip(fit.values.iter().copied()));
    let m = match crate::model_choice::Chosen::resolve(&a.model, &at)? {
        crate::model_choice::Chosen::Mechanism(m) => m,
        _ => unreachable!("a multibody model file resolves to a mechanism"),
    };
    let mut plant = roadrec_coupling::plant::MechanismPlant::new(&m).map_err(computation)?;
    let samples = fitted.road_m.len();
    let config = roadrec_coupling::integrate::SolverConfig {
        max_steps: 1000 * samples.max(10_000),
        ..roadrec_coupling::integrate::SolverConfig { rtol: 1e-8, atol: 1e-8, velocity_atol_scale_per_s: 1.0, ..Default::default() }
    };
    let run = roadrec_coupling::cosim::simulate(&mut plant, fitted.road_m, fitted.rate_hz, &config, &mut |_| {}).map_err(computation)?;
    let names = ["body_acc_mps2", "wheel_acc_mps2"];
    let channels: Vec<Vec<f64>> =
        fitted.outputs.iter().map(|&i| run.require(names[i]).map_err(|e| computation(e.into()))).collect::<Result<_, _>>()?;
    let synthetic: Vec<f64> = (0..samples).flat_map(|k| channels.iter().map(move |c| c[k])).collect();
    let refit = roadrec_coupling::reduced::ReducedFit {
        base: fitted.base,
        keys: fitted.keys.clone(),
        start: fit.values.clone(),
        free: fitted.free.clone(),
        road_m: fitted.road_m,
        measured: &synthetic,
        outputs: fitted.outputs.clone(),
        rate_hz: fitted.rate_hz,
        config: fitted.config,
    };
    let width = refit.outputs.len();
    let again = roadrec_linear::identify::fit(
        &refit,
        keys,
        &fit.values,
        &refit.free,
        width,
        &synthetic,
        width,
        &[],
        Settings { bias: true, patience: 30 },
    )?;
    Ok(fit.free.iter().map(|&j| again.values[j] - fit.values[j]).collect())
}

fn report(
    a: &IdentifyArgs,
    recording: &crate::files::Recording,
    fit: &Identification,
    fit_keys: &[String],
    free: &[usize],
    model_keys: &[String],
    start: &[f64],
    fixed: &[usize],
    not_identifiable: &[(String, String)],
    measured: &[f64],
    samples: usize,
) -> CliResult<Output> {
    let mut parameters = serde_json::Map::new();
    let mut uncertainty = serde_json::Map::new();
    let mut identifiable = Vec::new();
    let mut unidentifiable: Vec<Value> = not_identifiable.iter().map(|(k, r)| json!({ "parameter": k, "reason": r })).collect();
    let mut held = serde_json::Map::new();
    let mut text = String::new();
    for (i, key) in model_keys.iter().enumerate() {
        let in_fit = fit_keys.iter().position(|k| k == key);
        match in_fit.and_then(|j| free.iter().position(|&f| f == j).map(|slot| (j, slot))) {
            Some((j, slot)) => {
                let (value, sigma) = (fit.values[j], fit.uncertainty[slot]);
                parameters.insert(key.clone(), json!(value));
                uncertainty.insert(key.clone(), json!(sigma));
                match &fit.unidentifiable[slot] {
                    None => {
                        identifiable.push(key.clone());
                        text.push_str(&format!("  {key} = {value:.6e} +- {sigma:.2e} ({:.3} %)\n", 100.0 * sigma / value));
                    }
                    Some(reason) => {
                        unidentifiable.push(json!({ "parameter": key, "reason": reason.to_string() }));
                        text.push_str(&format!("  {key} = {value:.6e}: not identified: {reason}\n"));
                    }
                }
            }
            None if not_identifiable.iter().any(|(k, _)| k == key) => {}
            None => {
                parameters.insert(key.clone(), json!(start[i]));
                held.insert(key.clone(), json!(start[i]));
                let why = if fixed.contains(&i) {
                    "--fix"
                } else if key == "spring_free_length_m" {
                    "the ride-height rule: the free length that keeps the file's equilibrium travel"
                } else if key == "bushing_stiffness_scale" {
                    "its share of the wheel rate trades against the spring rate; set it with --params"
                } else if start[i] == 0.0 {
                    "zero: give a positive start in --params to fit it"
                } else {
                    "geometry"
                };
                text.push_str(&format!("  {key} = {:.6e} (held: {why})\n", start[i]));
            }
        }
    }
    for (key, reason) in not_identifiable {
        text.push_str(&format!("  {key}: not identified: {reason}\n"));
    }
    let width = fit.channel_rms_mps2.len();
    // the transmissibility fit (road unknown, no prior) fits the body alone
    let channels: Vec<String> =
        if a.road.is_some() || a.road_prior.is_some() { recording.channels.clone() } else { vec!["body_acc_mps2".to_string()] };
    let mut channel_rms = serde_json::Map::new();
    let mut bias = serde_json::Map::new();
    for (i, name) in channels.iter().enumerate() {
        channel_rms.insert(name.clone(), json!(fit.channel_rms_mps2[i]));
        bias.insert(name.clone(), json!(fit.bias_mps2[i]));
    }
    let header = format!(
        "identified {} of {} parameters from {samples} samples at {:.3} Hz ({}); fit RMS {:.4e} m/s^2 after {} evaluations\n",
        identifiable.len(),
        free.len() + not_identifiable.len(),
        recording.rate_hz,
        if a.road.is_some() {
            "road known"
        } else if a.road_prior.is_some() {
            "road unknown, power-law road prior"
        } else {
            "road unknown: the body driven by its wheel"
        },
        fit.fit_rms_mps2,
        fit.evaluations
    );
    let time: Vec<f64> = recording.time_s.clone();
    let column = |data: &[f64], i: usize| -> Vec<f64> { data.iter().skip(i).step_by(width).copied().collect() };
    if let Some(out) = &a.out {
        let mut headers = vec!["time_s".to_string()];
        let mut columns: Vec<Vec<f64>> = vec![time.clone()];
        for (i, name) in channels.iter().enumerate() {
            let short = name.trim_end_matches("_mps2");
            headers.push(format!("{short}_measured_mps2"));
            headers.push(format!("{short}_fitted_mps2"));
            columns.push(column(measured, i));
            columns.push(column(&fit.fitted, i));
        }
        let refs: Vec<&[f64]> = columns.iter().map(Vec::as_slice).collect();
        write_columns(out, &headers, &refs)?;
    }
    if let Some(plot) = &a.plot {
        let series: Vec<(String, Vec<f64>, Vec<f64>)> =
            channels.iter().enumerate().map(|(i, n)| (n.clone(), column(measured, i), column(&fit.fitted, i))).collect();
        roadrec_study::plots::fit(plot, &format!("identify {}", a.model), &time, &series)?;
    }
    Ok(Output {
        text: header + &text,
        json: json!({
            "model": a.model,
            "road_known": a.road.is_some(),
            "samples": samples,
            "parameters": parameters,
            "uncertainty": uncertainty,
            "identifiable": identifiable,
            "unidentifiable": unidentifiable,
            "held": held,
            "fit_rms_mps2": fit.fit_rms_mps2,
            "explained_variance": fit.explained_variance,
            "channel_rms_mps2": channel_rms,
            "bias_mps2": bias,
            "evaluations": fit.evaluations,
            "termination": fit.termination,
        }),
    })
}

/// A multibody corner's `--params` keys fitted through its reduced corner (the full corner
/// is too slow to simulate once per residual evaluation): the reduced corner is derived once
/// from the file, parametrised by the same keys, and simulated per evaluation with
/// forward-difference derivatives. The free length is held by the ride-height rule.
fn identify_multibody(a: &IdentifyArgs) -> CliResult<Output> {
    use roadrec_coupling::reduced::{ReducedCorner, ReducedFit};
    let Some(road_path) = &a.road else {
        return Err(usage(format!(
            "identify --model {} without --road: a multibody corner is identified from a drive over a known road; without it only the linear quarter car's spring and damper are (--model quarter-car)",
            a.model
        )));
    };
    let params = crate::model_choice::parse_params(a.params.as_deref().unwrap_or(""))?;
    let full = matches!(crate::model_choice::Chosen::resolve(&a.model, &params)?, crate::model_choice::Chosen::Mechanism(_));
    if a.correct_mismatch && (a.skip_mismatch || !full) {
        return Err(usage(if full {
            "--correct-mismatch needs the mismatch estimate: leave out --skip-mismatch"
        } else {
            "--correct-mismatch: a reduced corner fitted to its own kind of recording has no mismatch to correct; give the multibody model (--model macpherson or a file)"
        }));
    }
    let base = match crate::model_choice::Chosen::resolve(&a.model, &params)? {
        crate::model_choice::Chosen::Mechanism(m) => {
            ReducedCorner::derive(&m).map_err(|e| super::CliError { kind: super::Kind::Computation, message: e.to_string() })?
        }
        crate::model_choice::Chosen::Reduced(r) => r,
        crate::model_choice::Chosen::Linear(_) => {
            return Err(usage(format!(
                "identify --model {}: an equivalent quarter car is derived, not identified: identify --model quarter-car (its parameters), or the corner itself (--model {})",
                a.model,
                a.model.split_once(':').map(|(_, base)| base).unwrap_or("macpherson")
            )));
        }
    };
    let values = base.values();
    let keys: Vec<String> = values.iter().map(|(k, _)| k.clone()).collect();
    let mut start: Vec<f64> = values.iter().map(|(_, v)| *v).collect();
    let fixed_pairs = crate::model_choice::parse_params(a.fix.as_deref().unwrap_or(""))
        .map_err(|e| usage(e.to_string().replacen("--params", "--fix", 1)))?;
    let fixed = set(&keys, &mut start, &fixed_pairs, "--fix")?;
    // held: the free length (the ride-height rule sets it), and the bushings' scale, whose small
    // share of the wheel rate trades against the spring rate (freed on 30 s of ISO C from the
    // full MacPherson corner it moved 43 % and took the spring 2.4 % off)
    let free: Vec<usize> = (0..keys.len())
        .filter(|&i| !fixed.contains(&i) && keys[i] != "spring_free_length_m" && keys[i] != "bushing_stiffness_scale")
        .collect();
    if free.is_empty() {
        return Err(usage("--fix holds every parameter: leave at least one free to identify"));
    }
    let sensor_names = vec!["body_acc_mps2".to_string(), "wheel_acc_mps2".to_string()];
    let used = super::estimate::resolve_sensors(&sensor_names, a.sensors.as_deref())?;
    let used_names: Vec<String> = used.iter().map(|&i| sensor_names[i].clone()).collect();
    let recording = read_recording(&a.accel, &used_names)?;
    let single = QuarterCarParams::default().model()?;
    let road = road_inputs(a, road_path, &recording, &single)?;
    let config = roadrec_coupling::integrate::SolverConfig { rtol: 1e-8, atol: 1e-8, ..Default::default() };
    let residuals = ReducedFit {
        base: &base,
        keys: keys.clone(),
        start: start.clone(),
        free: free.clone(),
        road_m: &road,
        measured: &recording.values,
        outputs: used.clone(),
        rate_hz: recording.rate_hz,
        config,
    };
    let fit = roadrec_linear::identify::fit(
        &residuals,
        &keys,
        &start,
        &free,
        used.len(),
        &recording.values,
        used.len(),
        &[],
        Settings { bias: true, patience: 30 },
    )?;
    // the free length the ride-height rule gives at the identified values
    let theta: Vec<f64> = free.iter().map(|&j| fit.values[j].ln()).collect();
    let corner = residuals.corner(&theta).map_err(|e| super::CliError { kind: super::Kind::Computation, message: e.to_string() })?;
    let mut fit = fit;
    let l0 = keys.iter().position(|k| k == "spring_free_length_m").expect("a key");
    if !fixed.contains(&l0) {
        fit.values[l0] = corner.spring_free_length_m;
        start[l0] = corner.spring_free_length_m;
    }
    let samples = recording.time_s.len();
    // the reduced corner's own error at the identified values, when the recording is a full
    // corner's (see `mismatch`)
    let mismatch = if full && !a.skip_mismatch { Some(mismatch(a, &params, &keys, &fit, &residuals)?) } else { None };
    let statistical = fit.uncertainty.clone();
    let uncorrected = fit.values.clone();
    if let Some(m) = &mismatch {
        for (sigma, bias) in fit.uncertainty.iter_mut().zip(m) {
            *sigma = sigma.hypot(*bias);
        }
        if a.correct_mismatch {
            for (&j, bias) in free.iter().zip(m) {
                fit.values[j] -= bias;
            }
            if !fixed.contains(&l0) {
                let theta: Vec<f64> = free.iter().map(|&j| fit.values[j].ln()).collect();
                let corner =
                    residuals.corner(&theta).map_err(|e| super::CliError { kind: super::Kind::Computation, message: e.to_string() })?;
                fit.values[l0] = corner.spring_free_length_m;
                start[l0] = corner.spring_free_length_m;
            }
        }
    }
    let mut out = report(a, &recording, &fit, &keys, &free, &keys, &start, &fixed, &[], &recording.values, samples)?;
    if let Some(map) = out.json.as_object_mut() {
        map.insert("fitted_through".into(), json!(base.name));
        let per_key =
            |v: &[f64]| -> serde_json::Map<String, Value> { free.iter().zip(v).map(|(&j, x)| (keys[j].clone(), json!(x))).collect() };
        map.insert("uncertainty_statistical".into(), json!(per_key(&statistical)));
        map.insert("model_mismatch".into(), mismatch.as_deref().map_or(Value::Null, |m| json!(per_key(m))));
        map.insert("mismatch_corrected".into(), json!(a.correct_mismatch));
        if a.correct_mismatch {
            map.insert("parameters_uncorrected".into(), json!(per_key(&free.iter().map(|&j| uncorrected[j]).collect::<Vec<_>>())));
        }
    }
    if let Some(m) = &mismatch {
        out.text.push_str(if a.correct_mismatch {
            "  corrected by the reduced corner's mismatch, which the uncertainties keep (refit of the full corner driven over the road at the fitted values):\n"
        } else {
            "  the uncertainties include the reduced corner's mismatch at these values (refit of the full corner driven over the road at them; --correct-mismatch subtracts it):\n"
        });
        for ((&j, bias), sigma) in free.iter().zip(m).zip(&statistical) {
            let value = fit.values[j];
            out.text.push_str(&format!(
                "    {}: mismatch {:+.3e} ({:+.3} %), statistical {:.2e} ({:.3} %)\n",
                keys[j],
                bias,
                100.0 * bias / value,
                sigma,
                100.0 * sigma / value
            ));
        }
    }
    out.text = format!("(fitted through {}, the reduced corner of the file)\n{}", base.name, out.text);
    Ok(out)
}
