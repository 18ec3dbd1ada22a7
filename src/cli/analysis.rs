//! `modal`, `poles`, `bode`, `filter design`, `equivalent`, `fit-eigen`, `tune`, `study`.

use super::{CliResult, GainArgs, ModelArgs, Output, Path, usage};
use clap::{Args, Subcommand};
use roadrec_linear::equivalent::{Frequencies, fit_eigenvalues, from_frequencies};
use roadrec_linear::modal::{eigenvalues, modes};
use roadrec_linear::model_gains::Pipeline;
use roadrec_linear::recovery::RecoverySystem;
use roadrec_linear::tune::{Method, TuneConfig};
use roadrec_linear::{Complex, tune as tuning};
use roadrec_signal::butterworth::{Pass, analog, digital};
use serde_json::json;

#[derive(Debug, Args)]
pub struct PolesArgs {
    #[command(flatten)]
    gains: GainArgs,
    /// Sensors the controller uses: body, wheel, body,wheel or per corner (the columns of H
    /// for the others are zero; default: every sensor).
    #[arg(long)]
    sensors: Option<String>,
}

#[derive(Debug, Args)]
pub struct BodeArgs {
    #[command(flatten)]
    gains: GainArgs,
    /// Sensors the controller uses: body, wheel, body,wheel or per corner (the columns of H
    /// for the others are zero; default: every sensor).
    #[arg(long)]
    sensors: Option<String>,
    /// Frequencies, Hz, comma separated.
    #[arg(long = "frequencies-hz", value_delimiter = ',', default_value = "0.01,0.015,0.1,1,10,100")]
    frequencies_hz: Vec<f64>,
    /// Test model, when it differs from the recovery model --model (its linearisation; e.g.
    /// double-wishbone under --model equivalent:double-wishbone).
    #[arg(long = "test-model")]
    test_model: Option<String>,
}

#[derive(Debug, Subcommand)]
pub enum FilterCommand {
    /// Butterworth design: analog coefficients, and second-order sections with --rate-hz.
    Design(FilterArgs),
}

#[derive(Debug, Args)]
pub struct FilterArgs {
    /// Filter order.
    #[arg(long, default_value_t = 9)]
    order: usize,
    /// High-pass cut-off, Hz.
    #[arg(long = "highpass-hz", conflicts_with = "lowpass_hz")]
    highpass_hz: Option<f64>,
    /// Low-pass cut-off, Hz.
    #[arg(long = "lowpass-hz")]
    lowpass_hz: Option<f64>,
    /// Sample rate for the digital (bilinear, pre-warped) design, Hz.
    #[arg(long = "rate-hz")]
    rate_hz: Option<f64>,
}

#[derive(Debug, Args)]
pub struct FitEigenArgs {
    /// Body eigenvalue in Hz as RE,IM.
    #[arg(long = "body-hz", value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
    body_hz: Vec<f64>,
    /// Wheel eigenvalue in Hz as RE,IM.
    #[arg(long = "wheel-hz", value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
    wheel_hz: Vec<f64>,
    /// Tire stiffness (held fixed), N/m.
    #[arg(long = "tire-stiffness-n-per-m")]
    tire_stiffness_n_per_m: f64,
    /// Start KS,MU,CS,MS.
    #[arg(long, value_delimiter = ',', default_value = "15000,50,1000,500")]
    start: Vec<f64>,
}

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
    #[arg(long = "speed-mps")]
    speed_mps: Option<f64>,
    /// Sample rate, Hz: of a distance-only road, and of the recordings the model method designs
    /// for.
    #[arg(long = "rate-hz", default_value_t = 512.0)]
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
    /// Sensors the gains are for (model method): body, wheel, body,wheel or per corner
    /// (default: every sensor).
    #[arg(long)]
    sensors: Option<String>,
    /// Model method: RMS white noise of each used sensor, m/s^2 (default 0, the twin world).
    #[arg(long = "sensor-noise-mps2")]
    sensor_noise_mps2: Option<f64>,
    /// Model method: ISO 8608 class of the road the gains are for (A..H or a boundary such as
    /// C-D; default C). Only its level against the noise matters.
    #[arg(long = "road-class")]
    road_class: Option<String>,
    /// Model method: length of the records the gains are for, s (default 156, the thesis's
    /// 1560 m at 10 m/s): the drift a record's start leaves grows with it.
    #[arg(long = "duration-s")]
    duration_s: Option<f64>,
    /// Model method: the error is the one left after this high pass on both roads, Hz (as
    /// `recover --highpass-hz` compares them; needed with --sensor-noise-mps2, whose double
    /// integral no gain removes).
    #[arg(long = "highpass-hz")]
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

#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Study configuration (JSON); the built-in default without it.
    #[arg(long)]
    config: Option<Path>,
    /// Output directory.
    #[arg(long, default_value = "study-out")]
    out: Path,
}

fn complex_json(values: &[Complex<f64>]) -> serde_json::Value {
    json!(values.iter().map(|v| json!({ "re": v.re, "im": v.im })).collect::<Vec<_>>())
}

pub fn modal(a: &ModelArgs) -> CliResult<Output> {
    let params = crate::model_choice::parse_params(a.params.as_deref().unwrap_or(""))?;
    let chosen = crate::model_choice::Chosen::resolve(&a.model, &params)?;
    let plant = chosen.plant()?;
    let ss = plant.linearised()?;
    let name = plant.name();
    let values = eigenvalues(&ss.a)?;
    let m = modes(&ss.a)?;
    let mut text = format!("{} modes of {name}:\n", m.len());
    for mode in &m {
        text.push_str(&format!("  {:>10.5} Hz  damping ratio {:.5}\n", mode.frequency_hz, mode.damping_ratio));
    }
    Ok(Output { text, json: json!({ "model": name, "modes": m, "eigenvalues": complex_json(&values) }) })
}

/// The model's linearised state space (exact for linear models, about static equilibrium for
/// mechanisms), its gains (H's columns zero for sensors not in `sensors`) and its name.
fn linearised(
    a: &GainArgs,
    sensors: Option<&str>,
) -> CliResult<(roadrec_linear::StateSpace, roadrec_linear::recovery::Gains, String, String)> {
    let params = crate::model_choice::parse_params(a.model.params.as_deref().unwrap_or(""))?;
    let chosen = crate::model_choice::Chosen::resolve(&a.model.model, &params)?;
    let h = a.h_per_s.clone().unwrap_or_else(|| roadrec_linear::recovery::THESIS_H_PER_S.to_vec());
    let gains = chosen.gains(a.g_per_s, &h)?;
    let plant = chosen.plant()?;
    let used = super::estimate::resolve_sensors(&plant.sensor_names(), sensors)?;
    let gains = super::estimate::subset_gains(&gains, &used);
    let road = match &chosen {
        crate::model_choice::Chosen::Linear(m) => m.road_names[0].clone(),
        _ => "road_m".to_string(),
    };
    Ok((plant.linearised()?, gains, plant.name(), road))
}

pub fn poles(a: &PolesArgs) -> CliResult<Output> {
    let (ss, gains, name, _) = linearised(&a.gains, a.sensors.as_deref())?;
    let system = RecoverySystem::new(&ss, &gains)?;
    let poles = system.poles();
    let stable = poles.iter().all(|p| p.re < 0.0);
    let mut text = format!("{} poles of the recovery system ({}):\n", poles.len(), if stable { "stable" } else { "UNSTABLE" });
    for p in &poles {
        text.push_str(&format!("  {:+.6e} {:+.6e}i rad/s\n", p.re, p.im));
    }
    Ok(Output { text, json: json!({ "model": name, "stable": stable, "poles": complex_json(&poles) }) })
}

pub fn bode(a: &BodeArgs) -> CliResult<Output> {
    let (ss, gains, name, road) = linearised(&a.gains, a.sensors.as_deref())?;
    let system = RecoverySystem::new(&ss, &gains)?;
    let test = match &a.test_model {
        None => ss.clone(),
        Some(t) => {
            let chosen = crate::model_choice::Chosen::resolve(t, &[])?;
            let test = chosen.plant()?.linearised()?;
            if test.inputs() != ss.inputs() || test.outputs() != ss.outputs() {
                return Err(usage(format!("--test-model {t}: its inputs and sensors do not match the recovery model's")));
            }
            test
        }
    };
    if let Some(bad) = a.frequencies_hz.iter().find(|f| !(f.is_finite() && **f > 0.0)) {
        return Err(usage(format!("--frequencies-hz: {bad} is not a positive frequency")));
    }
    let mut points = Vec::new();
    let mut text = String::from("frequency_hz magnitude magnitude_db phase_deg\n");
    for &f in &a.frequencies_hz {
        let t = system.overall_response(&test, f)[(0, 0)];
        let magnitude = t.norm();
        let (db, phase) = (20.0 * magnitude.log10(), t.arg().to_degrees());
        text.push_str(&format!("{f} {magnitude:.8} {db:.6} {phase:.6}\n"));
        points.push(json!({ "frequency_hz": f, "magnitude": magnitude, "magnitude_db": db, "phase_deg": phase }));
    }
    Ok(Output { text, json: json!({ "model": name, "road": road, "points": points }) })
}

pub fn filter(c: &FilterCommand) -> CliResult<Output> {
    let FilterCommand::Design(a) = c;
    let (pass, cutoff) = match (a.highpass_hz, a.lowpass_hz) {
        (Some(f), None) => (Pass::High, f),
        (None, Some(f)) => (Pass::Low, f),
        _ => return Err(usage("give --highpass-hz or --lowpass-hz")),
    };
    let design = analog(a.order, cutoff, pass)?;
    let mut json = json!({ "order": a.order, "cutoff_hz": cutoff, "type": if pass == Pass::High { "highpass" } else { "lowpass" }, "numerator": design.numerator, "denominator": design.denominator });
    let mut text = format!("H(s) = ({}) / ({})\n", poly(&design.numerator), poly(&design.denominator));
    if let Some(rate) = a.rate_hz {
        let sos = digital(a.order, cutoff, rate, pass)?;
        text.push_str(&format!("digital at {rate} Hz: {} second-order sections\n", sos.sections.len()));
        json["rate_hz"] = json!(rate);
        json["sections"] = json!(sos.sections.iter().map(|s| json!({ "b": s.b, "a": [1.0, s.a[0], s.a[1]] })).collect::<Vec<_>>());
    }
    Ok(Output { text, json })
}

fn poly(c: &[f64]) -> String {
    let n = c.len() - 1;
    c.iter().enumerate().filter(|(_, v)| **v != 0.0).map(|(i, v)| format!("{v:.6} s^{}", n - i)).collect::<Vec<_>>().join(" + ")
}

pub fn equivalent(a: &ModelArgs) -> CliResult<Output> {
    if a.model != "quarter-car" {
        return Err(usage(format!(
            "equivalent: model '{}' has no single corner; use --model quarter-car (the multibody corners come with the multibody engine)",
            a.model
        )));
    }
    let params = crate::model_choice::quarter_car_params(&crate::model_choice::parse_params(a.params.as_deref().unwrap_or(""))?)?;
    let model = params.model()?;
    let m = modes(&model.state_space().a)?;
    if m.len() != 2 || m.iter().any(|x| x.damping_ratio >= 1.0) {
        return Err(usage("equivalent: the model does not have an oscillatory body and wheel mode"));
    }
    let f =
        Frequencies { body_frequency_hz: m[0].frequency_hz, wheel_frequency_hz: m[1].frequency_hz, body_damping_ratio: m[0].damping_ratio };
    let eq = from_frequencies(&f, params.sprung_mass_kg, params.tire_stiffness_n_per_m)?;
    Ok(equivalent_output(model.name, &eq, &f))
}

/// The `equivalent` command's output for any model.
pub fn equivalent_output(name: &str, eq: &roadrec_linear::models::QuarterCarParams, f: &Frequencies) -> Output {
    Output {
        text: format!(
            "{name}: body {:.5} Hz (damping {:.4}), wheel {:.5} Hz -> ms {:.4} kg, mu {:.4} kg, ks {:.4} N/m, cs {:.4} N s/m, kt {:.1} N/m\n",
            f.body_frequency_hz,
            f.body_damping_ratio,
            f.wheel_frequency_hz,
            eq.sprung_mass_kg,
            eq.unsprung_mass_kg,
            eq.spring_stiffness_n_per_m,
            eq.damping_ns_per_m,
            eq.tire_stiffness_n_per_m
        ),
        json: json!({
            "model": name,
            "sprung_mass_kg": eq.sprung_mass_kg, "unsprung_mass_kg": eq.unsprung_mass_kg, "spring_stiffness_n_per_m": eq.spring_stiffness_n_per_m,
            "damping_ns_per_m": eq.damping_ns_per_m, "tire_stiffness_n_per_m": eq.tire_stiffness_n_per_m,
            "body_frequency_hz": f.body_frequency_hz, "wheel_frequency_hz": f.wheel_frequency_hz, "body_damping_ratio": f.body_damping_ratio,
        }),
    }
}

pub fn fit_eigen(a: &FitEigenArgs) -> CliResult<Output> {
    let pair = |v: &[f64], name: &str| -> CliResult<Complex<f64>> {
        if v.len() != 2 {
            return Err(usage(format!("{name}: give RE,IM (two numbers), found {}", v.len())));
        }
        Ok(Complex::new(v[0], v[1]))
    };
    let (body, wheel) = (pair(&a.body_hz, "--body-hz")?, pair(&a.wheel_hz, "--wheel-hz")?);
    if a.start.len() != 4 {
        return Err(usage(format!("--start: give KS,MU,CS,MS (four numbers), found {}", a.start.len())));
    }
    let fit = fit_eigenvalues(body, wheel, a.tire_stiffness_n_per_m, [a.start[0], a.start[1], a.start[2], a.start[3]])?;
    let p = fit.params;
    Ok(Output {
        text: format!(
            "ks {:.4} N/m, mu {:.4} kg, cs {:.4} N s/m, ms {:.4} kg (kt {} N/m fixed); penalty {:.3e} Hz^2 after {} iterations\n",
            p.spring_stiffness_n_per_m,
            p.unsprung_mass_kg,
            p.damping_ns_per_m,
            p.sprung_mass_kg,
            p.tire_stiffness_n_per_m,
            fit.penalty,
            fit.iterations
        ),
        json: json!({
            "spring_stiffness_n_per_m": p.spring_stiffness_n_per_m, "unsprung_mass_kg": p.unsprung_mass_kg, "damping_ns_per_m": p.damping_ns_per_m,
            "sprung_mass_kg": p.sprung_mass_kg, "tire_stiffness_n_per_m": p.tire_stiffness_n_per_m, "penalty": fit.penalty, "iterations": fit.iterations,
        }),
    })
}

/// The recovery `--formulation` names, by default the ODE recovery's exact discretisation for
/// every model. For a multibody model the gains are designed on its linearisation, and the
/// sampled recursion of a linear twin is exact at every H, so it carries no information about
/// the gains: tuned on it the search stops anywhere (the MacPherson and double-wishbone corners'
/// nonlinear sampled recoveries then failed to converge on ISO D-E), designed on it the gains
/// run to the bound (double wishbone 0.041 mm max on 250 m of D-E, against 0.0035 from the ODE
/// design and 0.0025 from the thesis's gains).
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
        ("--sensors", a.sensors.is_some()),
        ("--sensor-noise-mps2", a.sensor_noise_mps2.is_some()),
        ("--road-class", a.road_class.is_some()),
        ("--duration-s", a.duration_s.is_some()),
        ("--highpass-hz", a.highpass_hz.is_some()),
        ("--tradeoff-out", a.tradeoff_out.is_some()),
    ] {
        if given {
            return Err(usage(format!("{flag} is an option of --method model; nelder-mead and genetic tune on --road with every sensor")));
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
    let config = TuneConfig {
        pipeline: pipeline(a.formulation.as_deref())?,
        g_per_s: a.gains.g_per_s,
        start_h_per_s: start,
        seed: a.seed,
        rate_hz: road.rate_hz,
        weights,
        bounds_h_per_s: bounds(a, TuneConfig::default().bounds_h_per_s)?,
        ..Default::default()
    };
    let all: Vec<usize> = (0..tune_state_space(&chosen)?.1.len()).collect();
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
            let ss = plant.linearised()?;
            let run = roadrec_linear::recovery::simulate(&ss, &inputs, 1, road.rate_hz, roadrec_signal::Hold::Linear)?;
            let penalty = roadrec_linear::tune::Penalty::with_accelerations(ss, (1, 2, 1), &inputs, run.outputs, &config)?;
            roadrec_linear::tune::tune_penalty(&penalty, method, &config).map(|r| (r, plant.name()))
        }
    };
    let (result, name) = match tuned {
        Err(roadrec_linear::LinearError::NoStableGains { bounds_h_per_s }) => {
            return Err(no_stable_gains(&chosen, a.gains.g_per_s, start, &all, bounds_h_per_s));
        }
        other => other?,
    };
    if let Some(path) = &a.history_out {
        write_history(path, &result.history, &a.method)?;
    }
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
        json: json!({ "model": name, "method": a.method, "formulation": if config.pipeline == Pipeline::Sampled { "sampled" } else { "ode" }, "g_per_s": result.g_per_s, "h_per_s": result.h_per_s, "penalty": result.penalty,
            "penalty_time": result.components[0], "penalty_stability": result.components[1], "penalty_flatness": result.components[2], "evaluations": result.evaluations }),
    })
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
    if used.len() < names.len() {
        let resolved = ss.select_outputs(&used).resolved_inputs();
        if resolved < roads {
            return Err(usage(format!(
                "--sensors {}: these sensors resolve only {resolved} of the model's {roads} road inputs; add wheel sensors",
                a.sensors.as_deref().unwrap_or("")
            )));
        }
    }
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

pub fn study(a: &StudyArgs, json_output: bool) -> CliResult<Output> {
    let config = match &a.config {
        Some(path) => roadrec_study::StudyConfig::read(path)?,
        None => roadrec_study::StudyConfig::default(),
    };
    std::fs::create_dir_all(&a.out).map_err(|e| usage(format!("{}: cannot create the output directory: {e}", a.out.display())))?;
    let show = !json_output && std::io::IsTerminal::is_terminal(&std::io::stderr()) && std::env::var_os("CI").is_none();
    let bar = if show { indicatif::ProgressBar::new(1) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed}]")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let report = roadrec_study::run(&config, &a.out, &|done, total, name| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(name.to_string());
    })?;
    bar.finish_and_clear();
    Ok(Output {
        text: format!("{}\n{}\nwrote {}\n", report.markdown_table(), report.markdown_cases(), a.out.join("report.md").display()),
        json: serde_json::to_value(&report).unwrap_or_default(),
    })
}
