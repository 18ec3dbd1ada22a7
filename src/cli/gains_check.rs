//! `roadrec gains-check`: a gain choice checked on a multibody corner linearised about
//! equilibria displaced over the wheel travel.

use super::{CliError, CliResult, GainArgs, Kind, Output, usage};
use clap::Args;
use roadrec_linear::Complex;
use roadrec_linear::recovery::RecoverySystem;
use roadrec_linear::tune::{RANGE_DECADES, drift_excluded, stable_range};
use serde_json::json;

/// Largest wheel travel checked, m: the corners model no bump stops, and twice the vehicle
/// files' +-0.08 m kinematics sweep is where the study stops driving them too.
const MAX_TRAVEL_M: f64 = 0.16;

#[derive(Debug, Args)]
pub struct GainsCheckArgs {
    #[command(flatten)]
    gains: GainArgs,
    /// Wheel travel range MIN:MAX:STEP, m (+ bump), within +-0.16 m.
    #[arg(long = "travel-m", default_value = "-0.06:0.06:0.02", allow_hyphen_values = true)]
    travel_m: String,
    /// Sensors the controller uses (default: every sensor).
    #[arg(long)]
    sensors: Option<String>,
    /// Band of the predicted response error LOW,HIGH, Hz.
    #[arg(long = "band-hz", value_delimiter = ',', default_value = "0.1,30")]
    band_hz: Vec<f64>,
}

/// Slowest non-drift pole's real part, least damping ratio of the non-drift oscillatory poles.
fn margins(poles: &[Complex<f64>]) -> (f64, f64) {
    let rest = drift_excluded(poles, 1);
    let slowest = rest.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
    let damping = rest.iter().filter(|p| p.im.abs() > 0.0).map(|p| -p.re / p.norm()).fold(1.0, f64::min);
    (slowest, damping)
}

pub fn gains_check(a: &GainsCheckArgs) -> CliResult<Output> {
    let model = &a.gains.model.model;
    let mechanism = match roadrec::model_choice::mechanism(model) {
        Some(m) if !roadrec::model_choice::LINEAR_MODELS.contains(&model.as_str()) => m.map_err(usage)?,
        _ => {
            return Err(usage(format!(
                "gains-check --model {model}: it sweeps the wheel travel of a multibody corner (double-wishbone, macpherson or a model file); a linear model is the same at every travel: use poles and bode"
            )));
        }
    };
    let travels = super::multibody::parse_range(&a.travel_m)?;
    if let Some(bad) = travels.iter().find(|t| t.abs() > MAX_TRAVEL_M) {
        return Err(usage(format!(
            "--travel-m: {bad} m is outside the corners' modelled range (+-{MAX_TRAVEL_M} m, no bump stops): narrow the range"
        )));
    }
    let band = match a.band_hz.as_slice() {
        [lo, hi] if *lo > 0.0 && hi > lo && hi.is_finite() => [*lo, *hi],
        _ => return Err(usage("--band-hz: give LOW,HIGH in Hz with 0 < LOW < HIGH, e.g. 0.1,30")),
    };
    let params = roadrec::model_choice::parse_params(a.gains.model.params.as_deref().unwrap_or(""))?;
    let chosen = roadrec::model_choice::Chosen::resolve(model, &params)?;
    let h = a.gains.h_per_s.clone().unwrap_or_else(|| roadrec_linear::recovery::THESIS_H_PER_S.to_vec());
    let plant = chosen.plant()?;
    let used = super::estimate::resolve_sensors(&plant.sensor_names(), a.sensors.as_deref())?;
    let gains = super::estimate::subset_gains(&chosen.gains(a.gains.g_per_s, &h)?, &used);
    let frequencies: Vec<f64> = (0..40).map(|i| band[0] * (band[1] / band[0]).powf(f64::from(i) / 39.0)).collect();
    let mut points = Vec::new();
    let mut text = String::from("travel_m reached_m stable slowest_pole_re_per_s min_damping_ratio max_response_error\n");
    let mut all_stable = true;
    for &travel in &travels {
        let (ss, reached) = roadrec_coupling::plant::mechanism_state_space_at(&mechanism, travel)
            .map_err(|e| CliError { kind: Kind::Computation, message: format!("travel {travel} m: {e}") })?;
        let system = RecoverySystem::new(&ss, &gains)?;
        let poles = system.poles();
        let stable = poles.iter().all(|p| p.re < 0.0);
        all_stable &= stable;
        let (slowest, damping) = margins(&poles);
        // the twin at this travel: how far the recovered road's response strays from 1 in band
        let error =
            frequencies.iter().map(|&f| (system.overall_response(&ss, f)[(0, 0)] - Complex::new(1.0, 0.0)).norm()).fold(0.0, f64::max);
        text.push_str(&format!("{travel:+.4} {reached:+.5} {stable} {slowest:+.4e} {damping:.5} {error:.3e}\n"));
        points.push(json!({ "wheel_travel_m": travel, "reached_travel_m": reached, "stable": stable, "slowest_pole_re_per_s": slowest,
            "min_damping_ratio": damping, "max_response_error": error }));
    }
    // the stable range of each used gain at the design travel, the other held
    let design = roadrec_coupling::plant::mechanism_state_space(&mechanism)?;
    let stable_at = |h: [f64; 2]| {
        let g = chosen.gains(a.gains.g_per_s, &h).map(|g| super::estimate::subset_gains(&g, &used));
        g.ok().and_then(|g| RecoverySystem::new(&design, &g).ok()).is_some_and(|s| s.poles().iter().all(|p| p.re < 0.0))
    };
    let base = [h.first().copied().unwrap_or(0.0), h.get(1).copied().unwrap_or(0.0)];
    let mut ranges = serde_json::Map::new();
    for (axis, name) in ["body", "wheel"].iter().enumerate() {
        if base[axis] > 0.0 {
            let range = stable_range(&stable_at, base, axis, RANGE_DECADES);
            if let Some([lo, hi]) = range {
                text.push_str(&format!("stable {name} gain at design travel, the other held: {lo:.3e} to {hi:.3e} 1/s\n"));
            }
            ranges.insert(format!("{name}_h_per_s"), json!(range));
        }
    }
    Ok(Output {
        text,
        json: json!({ "model": mechanism.name, "g_per_s": gains.g_per_s, "h_per_s": gains.h_per_s.as_slice(), "band_hz": band,
            "stable_everywhere": all_stable, "points": points, "stable_range": ranges,
            "stable_range_searched_h_per_s": [10f64.powf(RANGE_DECADES.0), 10f64.powf(RANGE_DECADES.1)] }),
    })
}
