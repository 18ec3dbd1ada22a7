//! `modal`, `poles`, `bode`, `filter design`, `equivalent`, `fit-eigen`, `study`.

use super::{CliResult, GainArgs, ModelArgs, Output, Path, check_output, usage};
use clap::{Args, Subcommand};
use roadrec_linear::Complex;
use roadrec_linear::equivalent::{Frequencies, fit_eigenvalues, from_frequencies};
use roadrec_linear::modal::{eigenvalues, modes};
use roadrec_linear::recovery::RecoverySystem;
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
    /// The Bode diagram as a plot, PNG (and SVG and the curve as JSON beside it): 20 points per
    /// decade from the lowest to the highest of --frequencies-hz (a decade either side of one).
    #[arg(long)]
    plot: Option<Path>,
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
    #[arg(long = "highpass-hz", conflicts_with = "lowpass_hz", allow_negative_numbers = true)]
    highpass_hz: Option<f64>,
    /// Low-pass cut-off, Hz.
    #[arg(long = "lowpass-hz", allow_negative_numbers = true)]
    lowpass_hz: Option<f64>,
    /// Sample rate for the digital (bilinear, pre-warped) design, Hz.
    #[arg(long = "rate-hz", value_parser = crate::cli::positive_number, allow_hyphen_values = true)]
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
    #[arg(long = "tire-stiffness-n-per-m", allow_negative_numbers = true)]
    tire_stiffness_n_per_m: f64,
    /// Start KS,MU,CS,MS.
    #[arg(long, value_delimiter = ',', default_value = "15000,50,1000,500")]
    start: Vec<f64>,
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

pub(super) fn complex_json(values: &[Complex<f64>]) -> serde_json::Value {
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
    if let Some(plot) = &a.plot {
        check_output(plot)?;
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
    if let Some(plot) = &a.plot {
        let (lo, hi) = a.frequencies_hz.iter().fold((f64::INFINITY, 0.0_f64), |(l, h), f| (l.min(*f), h.max(*f)));
        let (lo, hi) = if hi > lo { (lo, hi) } else { (lo / 10.0, hi * 10.0) };
        let count = (20.0 * (hi / lo).log10()).ceil().max(1.0) as usize;
        let curve: Vec<(f64, f64, f64)> = (0..=count)
            .map(|k| {
                let f = lo * (hi / lo).powf(k as f64 / count as f64);
                let t = system.overall_response(&test, f)[(0, 0)];
                (f, t.norm(), t.arg().to_degrees())
            })
            .collect();
        roadrec_study::plots::bode(plot, &curve)?;
        text.push_str(&format!("plot: {}\n", plot.display()));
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

pub fn study(a: &StudyArgs, json_output: bool) -> CliResult<Output> {
    let config = match &a.config {
        Some(path) => roadrec_study::StudyConfig::read(path)?,
        None => roadrec_study::StudyConfig::default(),
    };
    if a.out.is_file() {
        return Err(usage(format!("--out {}: is a file: give a directory", a.out.display())));
    }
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
