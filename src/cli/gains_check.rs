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
    /// Length of the nonlinear co-simulation that confirms the check, s (0: none). Its road is
    /// a sine whose amplitude grows linearly from 0 to what sweeps the largest travel asked for.
    #[arg(long = "confirm-s", default_value_t = 20.0, allow_negative_numbers = true)]
    confirm_s: f64,
    /// Frequency of that sine, Hz: between the body and wheel-hop modes, where the wheel
    /// follows the road and the body does not, so the road becomes wheel travel.
    #[arg(long = "confirm-hz", default_value_t = 3.0, allow_negative_numbers = true)]
    confirm_hz: f64,
    /// Sample rate of the co-simulation, Hz.
    #[arg(long = "rate-hz", value_parser = crate::cli::positive_number, allow_hyphen_values = true, default_value_t = 512.0)]
    rate_hz: f64,
    /// Plot the check and its confirmation against the travel (PNG).
    #[arg(long)]
    plot: Option<super::Path>,
    /// Write the confirmation's trace, the data behind the plot's error curve (CSV: time_s,
    /// wheel_travel_m, error_m, before_divergence 1 or 0).
    #[arg(long = "trace-out")]
    trace_out: Option<super::Path>,
}

/// Error of the co-simulated recovery, as a fraction of the sweep's road amplitude, below which
/// a bin counts as "recovered": the stable corners recover this road to 1e-5 of it (thesis
/// gains on the MacPherson corner: 6e-6).
const CONFIRM_FRACTION: f64 = 1e-3;

/// Error, as a fraction of the road amplitude, that marks the recovery as diverged: larger than
/// the road itself. An instability grows past it within a few of its time constants; a stable
/// but lightly damped recovery rings below it (the MacPherson corner at body gain 4.5e8 1/s,
/// damping 0.012 at the design travel, rings to 1e-3 of the road before its rebound
/// instability takes over).
const DIVERGED_FRACTION: f64 = 1.0;

/// What the co-simulation saw while the wheel was within half a step of a checked travel,
/// before the recovery diverged.
#[derive(Debug, Clone, Copy, Default)]
struct Bin {
    /// Largest |recovered - true|, m.
    max_error_m: f64,
    /// Samples.
    samples: usize,
}

/// Where and when the co-simulated recovery diverged.
struct Divergence {
    time_s: f64,
    travel_m: f64,
    /// The checked point whose bin the travel fell in.
    bin: Option<usize>,
    /// The travel's extremes over the sweep cycle before.
    extremes_m: [f64; 2],
    /// The linear check at those extremes.
    stable_at: [bool; 2],
}

/// The nonlinear co-simulation over a road that sweeps the travel.
struct Confirmation {
    amplitude_m: f64,
    bins: Vec<Bin>,
    reached_m: [f64; 2],
    max_error_m: f64,
    /// The first sample whose error exceeded `DIVERGED_FRACTION` of the amplitude. Later
    /// samples carry the diverged error wherever the wheel goes, so they say nothing about
    /// their travel.
    divergence: Option<Divergence>,
    failure: Option<(f64, String)>,
    refused: Option<String>,
    wall_s: f64,
    rate_hz: f64,
    /// (travel, error, before the divergence) of every sample, for the plot.
    trace: Vec<(f64, f64, bool)>,
}

impl Confirmation {
    /// The verdict on the prediction at point `i`.
    fn verdict(&self, i: usize, stable: bool, design: bool) -> &'static str {
        let bin = self.bins[i];
        let diverged_here = self.divergence.as_ref().is_some_and(|d| d.bin == Some(i));
        // a divergence in a stable point's bin where the wheel had swung into a stretch the
        // linear check finds unstable confirms the check, not refutes it
        let explained = self.divergence.as_ref().is_some_and(|d| d.stable_at.contains(&false));
        if self.refused.is_some() {
            // the co-simulation starts at the design travel; a refusal there says nothing of the rest
            return if design && !stable {
                "confirmed: refused as unstable at the design travel"
            } else {
                "not reached: refused at the design travel"
            };
        }
        match (stable, diverged_here, bin.samples > 0) {
            (false, true, _) => "confirmed: diverged here",
            (true, true, _) if explained => "confirmed: diverged after the wheel swung into a stretch predicted unstable",
            (true, true, _) => "refuted: diverged here",
            (true, false, true) if bin.max_error_m <= CONFIRM_FRACTION * self.amplitude_m => "confirmed: recovered",
            (true, false, true) => "confirmed: stable, but the error exceeded 1e-3 of the road",
            (false, false, true) if bin.max_error_m > CONFIRM_FRACTION * self.amplitude_m => "confirmed: not recovered here",
            (false, false, true) => "refuted: recovered here",
            (_, false, false) if self.divergence.is_some() => "not reached before the divergence",
            (_, false, false) if self.failure.is_some() => "not reached before the failure",
            (_, false, false) => "not reached",
        }
    }
}

fn confirm(
    mechanism: &roadrec_multibody::Mechanism,
    gains: &roadrec_linear::recovery::Gains,
    design: &roadrec_linear::StateSpace,
    travels: &[f64],
    a: &GainsCheckArgs,
) -> Result<Confirmation, CliError> {
    use roadrec_coupling::plant::MechanismPlant;
    let computation =
        |e: roadrec_coupling::CouplingError| CliError { kind: Kind::Computation, message: format!("confirming co-simulation: {e}") };
    // road -> travel at the sweep frequency, from the linearisation: displacements -acc / w^2
    let w = 2.0 * std::f64::consts::PI * a.confirm_hz;
    let r = design.frequency_response(a.confirm_hz);
    let ratio = ((r[(1, 0)] - r[(0, 0)]) / (w * w)).norm();
    let largest = travels.iter().fold(0.0f64, |m, t| m.max(t.abs()));
    let mut amplitude_m = largest / ratio.max(1e-9);
    let samples = (a.confirm_s * a.rate_hz).round() as usize;
    let sweep = |amplitude_m: f64| -> Vec<f64> {
        (0..samples)
            .map(|k| {
                let t = k as f64 / a.rate_hz;
                amplitude_m * (t / a.confirm_s) * (w * t).sin()
            })
            .collect()
    };
    let config = roadrec_coupling::integrate::SolverConfig { max_steps: 200 * samples.max(1), ..Default::default() };
    let mut test = MechanismPlant::new(mechanism).map_err(computation)?;
    let mut recovery = MechanismPlant::new(mechanism).map_err(computation)?;
    // The test corner's travel along the road (the trajectory the co-simulation drives). The
    // linear ratio misjudges a nonlinear corner's travel: the amplitude is scaled until both
    // ends asked for are reached (a few simulations of the test corner alone).
    let need = [travels.iter().copied().fold(0.0f64, f64::min), travels.iter().copied().fold(0.0f64, f64::max)];
    let (mut road, mut travel);
    let mut tries = 0;
    loop {
        road = sweep(amplitude_m);
        let run = roadrec_coupling::cosim::simulate(&mut test, &road, a.rate_hz, &config, &mut |_| {}).map_err(computation)?;
        let states_from = run.states_start();
        let gap: Vec<f64> = run
            .rows()
            .map(|row| {
                let mut h = [0.0; 2];
                test.dynamics().sensor_heights(&row[states_from..], &mut h);
                h[1] - h[0]
            })
            .collect();
        travel = gap.iter().map(|g| g - gap[0]).collect::<Vec<f64>>();
        let reached = [travel.iter().copied().fold(0.0f64, f64::min), travel.iter().copied().fold(0.0f64, f64::max)];
        let short = [need[0] / reached[0].min(-1e-12), need[1] / reached[1].max(1e-12)];
        let scale = short[0].max(short[1]);
        tries += 1;
        if scale <= 1.0 || tries == 4 || !scale.is_finite() {
            break;
        }
        amplitude_m *= 1.03 * scale;
    }
    let reached_m = [travel.iter().copied().fold(f64::INFINITY, f64::min), travel.iter().copied().fold(f64::NEG_INFINITY, f64::max)];
    let started = std::time::Instant::now();
    let result = roadrec_coupling::cosim::cosim(
        &mut test,
        &mut recovery,
        gains,
        &road,
        a.rate_hz,
        roadrec_coupling::cosim::Formulation::Ode,
        &Default::default(),
        &config,
        &mut |_| {},
    );
    let wall_s = started.elapsed().as_secs_f64();
    let (records, failure, refused) = match result {
        Ok(run) => (Some(run), None, None),
        Err(roadrec_coupling::CouplingError::Integration(f)) => {
            let at = (f.time_s, f.reason.to_string());
            (Some(*f.partial), Some(at), None)
        }
        Err(roadrec_coupling::CouplingError::Unstable { model, source }) => {
            (None, None, Some(format!("{source} (recovery model '{model}')")))
        }
        Err(e @ (roadrec_coupling::CouplingError::GainShape { .. } | roadrec_coupling::CouplingError::GainG { .. })) => {
            (None, None, Some(e.to_string()))
        }
        Err(e) => return Err(computation(e)),
    };
    let step = if travels.len() > 1 { (travels[1] - travels[0]).abs() } else { largest.max(1e-3) };
    let bin_of = |t: f64| travels.iter().position(|&centre| (t - centre).abs() <= 0.5 * step);
    let mut bins: Vec<Bin> = vec![Bin::default(); travels.len()];
    let mut trace = Vec::new();
    let mut max_error_m: f64 = 0.0;
    let mut divergence = None;
    let threshold = DIVERGED_FRACTION * amplitude_m;
    if let Some(run) = &records {
        let (truth, recovered) = (
            run.require_index("road_true_m").map_err(|e| computation(e.into()))?,
            run.require_index("road_m").map_err(|e| computation(e.into()))?,
        );
        for (k, row) in run.rows().enumerate() {
            let error = (row[recovered] - row[truth]).abs();
            let t = travel.get(k).copied().unwrap_or(f64::NAN);
            max_error_m = max_error_m.max(error);
            trace.push((t, error, divergence.is_none()));
            if divergence.is_some() {
                continue;
            }
            if error > threshold || !error.is_finite() {
                divergence = Some((k as f64 / a.rate_hz, t, bin_of(t), k));
                continue;
            }
            if let Some(i) = bin_of(t) {
                bins[i].max_error_m = bins[i].max_error_m.max(error);
                bins[i].samples += 1;
            }
        }
    }
    // Where it diverged, checked on its own: the travel's extremes over the last sweep cycle
    // before (the error grows while the wheel is in an unstable stretch and crosses the
    // threshold wherever the wheel has swung to by then), each linearised and its recovery
    // poles computed as at the checked points.
    let divergence = match divergence {
        None => None,
        Some((time_s, travel_m, bin, k)) => {
            let cycle = (a.rate_hz / a.confirm_hz).ceil() as usize;
            let window = &travel[k.saturating_sub(cycle)..=k.min(travel.len() - 1)];
            let extremes = [window.iter().copied().fold(f64::INFINITY, f64::min), window.iter().copied().fold(f64::NEG_INFINITY, f64::max)];
            let mut stable_at = [true; 2];
            for (flag, &x) in stable_at.iter_mut().zip(&extremes) {
                let (ss, _) = roadrec_coupling::plant::mechanism_state_space_at(mechanism, x).map_err(computation)?;
                *flag = roadrec_linear::recovery::RecoverySystem::new(&ss, gains)?.poles().iter().all(|p| p.re < 0.0);
            }
            Some(Divergence { time_s, travel_m, bin, extremes_m: extremes, stable_at })
        }
    };
    Ok(Confirmation { amplitude_m, bins, reached_m, max_error_m, divergence, failure, refused, wall_s, rate_hz: a.rate_hz, trace })
}

/// Slowest non-drift pole's real part, least damping ratio of the non-drift oscillatory poles.
fn margins(poles: &[Complex<f64>]) -> (f64, f64) {
    let rest = drift_excluded(poles, 1);
    let slowest = rest.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
    let damping = rest.iter().filter(|p| p.im.abs() > 0.0).map(|p| -p.re / p.norm()).fold(1.0, f64::min);
    (slowest, damping)
}

pub fn gains_check(a: &GainsCheckArgs) -> CliResult<Output> {
    for path in [&a.plot, &a.trace_out].into_iter().flatten() {
        super::check_output(path)?;
    }
    let model = &a.gains.model.model;
    let mechanism = match crate::model_choice::mechanism(model) {
        Some(m) if !crate::model_choice::LINEAR_MODELS.contains(&model.as_str()) => m?,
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
        [lo, hi] if *lo > 0.0 && hi > lo && *hi < 0.5 * a.rate_hz => [*lo, *hi],
        _ => {
            return Err(usage(format!(
                "--band-hz: give LOW,HIGH in Hz with 0 < LOW < HIGH below half of --rate-hz ({} Hz), e.g. 0.1,30",
                a.rate_hz
            )));
        }
    };
    let params = crate::model_choice::parse_params(a.gains.model.params.as_deref().unwrap_or(""))?;
    let chosen = crate::model_choice::Chosen::resolve(model, &params)?;
    let h = a.gains.h_per_s.clone().unwrap_or_else(|| roadrec_linear::recovery::THESIS_H_PER_S.to_vec());
    let plant = chosen.plant()?;
    let used = super::estimate::resolve_sensors(&plant.sensor_names(), a.sensors.as_deref())?;
    let gains = super::estimate::subset_gains(&chosen.gains(a.gains.g_per_s, &h)?, &used);
    let frequencies: Vec<f64> = (0..40).map(|i| band[0] * (band[1] / band[0]).powf(f64::from(i) / 39.0)).collect();
    if !(a.confirm_s >= 0.0 && a.confirm_s <= 600.0) {
        return Err(usage(format!("--confirm-s {}: give the co-simulation's length in seconds, 0 to 600 (0: none)", a.confirm_s)));
    }
    if !(a.rate_hz > 0.0 && a.rate_hz.is_finite() && a.confirm_hz > 0.0 && a.confirm_hz < 0.5 * a.rate_hz) {
        return Err(usage(format!(
            "--confirm-hz {} at --rate-hz {}: the sweep frequency must be positive and below half the sample rate",
            a.confirm_hz, a.rate_hz
        )));
    }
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
    let confirmation = if a.confirm_s > 0.0 { Some(confirm(&mechanism, &gains, &design, &travels, a)?) } else { None };
    if let Some(c) = &confirmation {
        text.push_str(&format!(
            "nonlinear co-simulation: {} s of a {} Hz sine up to {:.4} m of road, travel reached {:+.4} .. {:+.4} m, max error {:.3e} m ({:.2} s)\n",
            a.confirm_s, a.confirm_hz, c.amplitude_m, c.reached_m[0], c.reached_m[1], c.max_error_m, c.wall_s
        ));
        if let Some(reason) = &c.refused {
            text.push_str(&format!("  refused at the design travel: {reason}\n"));
        }
        if let Some((time, reason)) = &c.failure {
            text.push_str(&format!("  the co-simulation failed at {time:.3} s: {reason}\n"));
        }
        if let Some(d) = &c.divergence {
            text.push_str(&format!(
                "  the recovery diverged at {:.3} s (error above {DIVERGED_FRACTION} of the road amplitude) with the wheel at {:+.4} m; over the cycle before it swung between {:+.4} m (predicted {}) and {:+.4} m (predicted {})\n",
                d.time_s,
                d.travel_m,
                d.extremes_m[0],
                if d.stable_at[0] { "stable" } else { "unstable" },
                d.extremes_m[1],
                if d.stable_at[1] { "stable" } else { "unstable" }
            ));
        }
        text.push_str("travel_m predicted_stable cosim_max_error_m cosim_time_s verdict\n");
        for (i, point) in points.iter_mut().enumerate() {
            let stable = point["stable"].as_bool().unwrap_or(false);
            let bin = c.bins[i];
            let verdict = c.verdict(i, stable, travels[i].abs() < 1e-12);
            let seen = bin.samples > 0;
            text.push_str(&format!(
                "{:+.4} {stable} {} {:.3} {verdict}\n",
                travels[i],
                if seen { format!("{:.3e}", bin.max_error_m) } else { "-".into() },
                bin.samples as f64 / c.rate_hz
            ));
            point["cosim_max_error_m"] = json!(seen.then_some(bin.max_error_m));
            point["cosim_time_s"] = json!(bin.samples as f64 / c.rate_hz);
            point["verdict"] = json!(verdict);
        }
    }
    if let Some(path) = &a.trace_out {
        let trace = confirmation.as_ref().map(|c| c.trace.as_slice()).unwrap_or_default();
        let rate_hz = a.rate_hz;
        let time: Vec<f64> = (0..trace.len()).map(|k| k as f64 / rate_hz).collect();
        let travel: Vec<f64> = trace.iter().map(|t| t.0).collect();
        let error: Vec<f64> = trace.iter().map(|t| t.1).collect();
        let before: Vec<f64> = trace.iter().map(|t| if t.2 { 1.0 } else { 0.0 }).collect();
        let headers = ["time_s", "wheel_travel_m", "error_m", "before_divergence"].map(String::from);
        crate::files::write_columns(path, &headers, &[&time, &travel, &error, &before])?;
    }
    if let Some(path) = &a.plot {
        let predicted: Vec<(f64, f64, bool)> = points
            .iter()
            .map(|p| {
                (
                    p["wheel_travel_m"].as_f64().unwrap_or(0.0),
                    p["min_damping_ratio"].as_f64().unwrap_or(0.0),
                    p["stable"].as_bool().unwrap_or(false),
                )
            })
            .collect();
        let trace = confirmation.as_ref().map(|c| c.trace.clone()).unwrap_or_default();
        roadrec_study::plots::gains_check(path, &mechanism.name, &predicted, &trace)?;
    }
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
            "confirmation": confirmation.as_ref().map(|c| json!({ "duration_s": a.confirm_s, "frequency_hz": a.confirm_hz,
                "road_amplitude_m": c.amplitude_m, "reached_travel_m": c.reached_m, "max_error_m": c.max_error_m,
                "recovered_fraction": CONFIRM_FRACTION, "diverged_fraction": DIVERGED_FRACTION, "failure": c.failure.as_ref().map(|(t, r)| json!({ "time_s": t, "reason": r })),
                "divergence": c.divergence.as_ref().map(|d| json!({ "time_s": d.time_s, "wheel_travel_m": d.travel_m,
                    "swing_m": d.extremes_m, "predicted_stable_at_swing": d.stable_at })),
                "refused": c.refused, "wall_s": c.wall_s })),
            "stable_range_searched_h_per_s": [10f64.powf(RANGE_DECADES.0), 10f64.powf(RANGE_DECADES.1)] }),
    })
}
