//! `equilibrium`, `kinematics`, and the multibody side of `modal` and `equivalent`.

use super::{CliError, CliResult, Kind, ModelArgs, Output, usage};
use clap::Args;
use roadrec_linear::modal::{eigenvalues, modes};
use roadrec_multibody::Mechanism;
use roadrec_multibody::kinematics::{QueryError, static_report, sweep};
use roadrec_multibody::statics::{Problem, linearise};
use serde_json::json;

#[derive(Debug, Args)]
pub struct KinematicsArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Wheel travel range MIN:MAX:STEP, m (+ bump).
    #[arg(long = "travel-m", default_value = "-0.08:0.08:0.005", allow_hyphen_values = true)]
    travel_m: String,
    /// Contact radius for the track change, m.
    #[arg(long = "contact-radius-m", default_value_t = 0.3, value_parser = crate::cli::positive_number, allow_hyphen_values = true)]
    contact_radius_m: f64,
    /// Camber and toe over the wheel travel as a plot, PNG (and SVG and the curves as JSON
    /// beside it).
    #[arg(long)]
    plot: Option<super::Path>,
}

fn failed(e: QueryError) -> CliError {
    match e {
        QueryError::Missing { .. } => usage(e.to_string()),
        QueryError::NoLoadedEquilibrium { .. } => CliError { kind: Kind::Computation, message: e.to_string() },
        // a range the mechanism does not reach is the request's
        QueryError::Unreachable { .. } => usage(e.to_string()),
        QueryError::Solve(s) => CliError { kind: Kind::Computation, message: s.to_string() },
    }
}

/// The mechanism for `--model` with the multibody `--params` applied.
pub fn mechanism(a: &ModelArgs) -> CliResult<Mechanism> {
    let params = crate::model_choice::parse_params(a.params.as_deref().unwrap_or(""))?;
    match crate::model_choice::mechanism(&a.model) {
        Some(result) => Ok(roadrec_multibody::params::apply(&result?, &params).map_err(crate::model_choice::ModelChoiceError::from)?),
        None if crate::model_choice::LINEAR_MODELS.contains(&a.model.as_str()) => {
            Err(usage(format!("model '{}' has no geometry: use quarter-car, double-wishbone, macpherson or a model file", a.model)))
        }
        None => Err(crate::model_choice::ModelChoiceError::Unknown(a.model.clone()).into()),
    }
}

pub fn equilibrium(a: &ModelArgs) -> CliResult<Output> {
    let m = mechanism(a)?;
    let (r, _) = static_report(&m).map_err(failed)?;
    Ok(Output {
        text: format!(
            "{}: body CoM z {:.6} m, wheel centre z {:.6} m, spring {:.6} m, damper {:.6} m, tire deflection {:.6} m ({:.2} N)\n",
            m.name, r.body_com_z_m, r.wheel_centre_z_m, r.spring_length_m, r.damper_length_m, r.tire_deflection_m, r.tire_force_n
        ),
        json: json!({ "model": m.name, "body_com_z_m": r.body_com_z_m, "wheel_centre_z_m": r.wheel_centre_z_m, "spring_length_m": r.spring_length_m,
            "damper_length_m": r.damper_length_m, "tire_deflection_m": r.tire_deflection_m, "tire_force_n": r.tire_force_n, "newton_iterations": r.iterations }),
    })
}

pub fn parse_range(text: &str) -> CliResult<Vec<f64>> {
    let parts: Vec<&str> = text.split(':').collect();
    let bad = || usage(format!("--travel-m {text}: expected MIN:MAX:STEP in metres with MIN <= MAX and STEP > 0, e.g. -0.08:0.08:0.005"));
    if parts.len() != 3 {
        return Err(bad());
    }
    let v: Vec<f64> = parts.iter().map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
    let (lo, hi, step) = (v[0], v[1], v[2]);
    if !(lo.is_finite() && hi.is_finite() && step > 0.0 && lo <= hi) || (hi - lo) / step > 10_000.0 {
        return Err(bad());
    }
    let count = ((hi - lo) / step + 1e-9).floor() as usize;
    // on a picometre grid, so that -0.08 + 8 * 0.01 is 0 and not 1.4e-17 (nothing a wheel
    // travel resolves)
    Ok((0..=count).map(|k| ((lo + k as f64 * step) * 1e12).round() / 1e12).collect())
}

pub fn kinematics(a: &KinematicsArgs) -> CliResult<Output> {
    let travels = parse_range(&a.travel_m)?;
    if let Some(plot) = &a.plot {
        super::check_output(plot)?;
    }
    let m = mechanism(&a.model)?;
    let s = sweep(&m, &travels, a.contact_radius_m).map_err(failed)?;
    let mut text = format!(
        "{}: motion ratio spring {:.5}, damper {:.5}\ntravel_m camber_deg toe_deg track_change_m spring_length_m damper_length_m\n",
        m.name, s.motion_ratio_spring, s.motion_ratio_damper
    );
    let points: Vec<_> = s
        .points
        .iter()
        .map(|p| {
            text.push_str(&format!("{:+.4} {:+.5} {:+.5} {:+.6} {:.6} {:.6}\n", p.wheel_travel_m, p.camber_deg, p.toe_deg, p.track_change_m, p.spring_length_m, p.damper_length_m));
            json!({ "wheel_travel_m": p.wheel_travel_m, "camber_deg": p.camber_deg, "toe_deg": p.toe_deg, "track_change_m": p.track_change_m, "spring_length_m": p.spring_length_m, "damper_length_m": p.damper_length_m })
        })
        .collect();
    if let Some(plot) = &a.plot {
        let curve = |value: fn(&roadrec_multibody::kinematics::KinematicsPoint) -> f64| -> Vec<(f64, f64)> {
            s.points.iter().map(|p| (p.wheel_travel_m, value(p))).collect()
        };
        let series = [("camber_deg".to_string(), curve(|p| p.camber_deg)), ("toe_deg".to_string(), curve(|p| p.toe_deg))];
        roadrec_study::plots::lines(
            plot,
            &format!("{}: camber and toe over the wheel travel", m.name),
            "wheel travel (m, bump +)",
            "angle (deg)",
            &series,
        )?;
        text.push_str(&format!("plot: {}\n", plot.display()));
    }
    Ok(Output {
        text,
        json: json!({ "model": m.name, "points": points, "motion_ratio_spring": s.motion_ratio_spring, "motion_ratio_damper": s.motion_ratio_damper }),
    })
}

fn linear_modes(m: &Mechanism) -> CliResult<(Vec<roadrec_linear::modal::Mode>, Vec<roadrec_linear::Complex<f64>>)> {
    let (_, solution) = static_report(m).map_err(failed)?;
    let lin = linearise(m, &Problem::default(), &solution).map_err(|e| failed(e.into()))?;
    Ok((modes(&lin.state_matrix)?, eigenvalues(&lin.state_matrix)?))
}

pub fn modal(a: &ModelArgs) -> CliResult<Output> {
    let m = mechanism(a)?;
    let (modes, values) = linear_modes(&m)?;
    let mut text = format!("{} modes of {} about static equilibrium:\n", modes.len(), m.name);
    for mode in &modes {
        text.push_str(&format!("  {:>10.5} Hz  damping ratio {:.5}\n", mode.frequency_hz, mode.damping_ratio));
    }
    Ok(Output {
        text,
        json: json!({ "model": m.name, "modes": modes, "eigenvalues": values.iter().map(|v| json!({ "re": v.re, "im": v.im })).collect::<Vec<_>>() }),
    })
}

pub fn equivalent(a: &ModelArgs) -> CliResult<Output> {
    let m = mechanism(a)?;
    let (eq, f) = roadrec_coupling::plant::equivalent_quarter_car(&m).map_err(|e| usage(e.to_string()))?;
    Ok(super::analysis::equivalent_output(&m.name, &eq, &f))
}
