//! The integrator-driven commands: `cosim`, and `simulate` / `recover` with multibody models.

use super::road::{RoadArgs, TimedHeights, TimedInput};
use super::{CliError, CliResult, Kind, Output, Path, usage};
use crate::files::write_columns;
use crate::model_choice::{Chosen, parse_params};
use clap::Args;
use roadrec_coupling::CouplingError;
use roadrec_coupling::Measurement;
use roadrec_coupling::cosim::{Formulation, SAMPLED_INTEGRATION_TOLERANCE, check_gains, cosim, recover};
use roadrec_coupling::integrate::{
    DEFAULT_VELOCITY_ATOL_SCALE_PER_S, JACOBIAN_REFRESH_STEPS, Method, OFFLINE_VELOCITY_ATOL_SCALE_PER_S, Run, STEPS_PER_SAMPLE,
    SolverConfig, Statistics,
};
use roadrec_coupling::metrics::{Highpass, compare};
use roadrec_coupling::plant::Plant;
use roadrec_coupling::reduced::REDUCED_STEPS_PER_SAMPLE;
use serde_json::{Value, json};

/// Integrator settings on the command line.
#[derive(Debug, Args, Clone)]
pub struct IntegratorArgs {
    /// Integrator: bdf, esdirk34, tr-bdf2 (error-controlled, diffsol) or radau (Radau IIA at --steps-per-sample steps per sample interval, a sampled recovery's road solved with the stages: no restart at the road's kinks; an interval that crosses a damper table's kink is solved again with short steps around the kink, a step whose error estimate exceeds the tolerances (three times them in a multibody corner's sampled recovery) at more steps; see the README) [default: radau for simulate of a multibody corner (steps of at most 1/512 s: one per sample at 512 Hz) and recover's sampled formulation (one step per sample; a reduced corner at one fixed step), both refined where needed; bdf otherwise]
    #[arg(long)]
    pub method: Option<String>,
    /// Relative tolerance [default: 1e-6 for cosim and recover's ode and dae; 1e-8 for simulate, whose accelerations are the product, and recover's sampled formulation: nothing cancels their integration error]
    #[arg(long, allow_negative_numbers = true)]
    pub rtol: Option<f64>,
    /// Absolute tolerance of positions, rotations and road inputs (m, rad) [default: as --rtol]
    #[arg(long, allow_negative_numbers = true)]
    pub atol: Option<f64>,
    /// Absolute tolerance of velocities as a multiple of --atol, 1/s (velocities: atol x this, m/s, rad/s) [default: 100 for cosim; 1 for simulate and recover, whose integration error an offline recovery turns into drift]
    #[arg(long = "velocity-atol-scale-per-s", allow_negative_numbers = true)]
    pub velocity_atol_scale_per_s: Option<f64>,
    /// radau: steps per sample interval, 1 to 64 [default: for simulate of a multibody corner as many as keep a step within 1/512 s (1 at 512 Hz); 1 for recover's sampled formulation and when every model is a reduced corner, which has no stiff modes; 3 otherwise]; a step that crosses a damper table's kink is halved, and the half that holds it halved again, down to a sixteenth of the step; a step whose error estimate exceeds the tolerances is halved (split into 4 in a model that reports no kinks), and so again (up to 16 times these steps, at most 64); unless --fixed-steps
    #[arg(long = "steps-per-sample")]
    pub steps_per_sample: Option<usize>,
    /// radau: exactly --steps-per-sample steps in every interval, without refinement [default for reduced corners]
    #[arg(long = "fixed-steps", conflicts_with = "adaptive_steps")]
    pub fixed_steps: bool,
    /// radau: refinement of an interval around a damper table's kink and where the error estimate asks (steps halved, down to 16 times the steps) [default except for reduced corners]
    #[arg(long = "adaptive-steps")]
    pub adaptive_steps: bool,
    /// Step freely and interpolate the outputs instead of stopping at every sample.
    #[arg(long = "free-steps")]
    pub free_steps: bool,
    /// bdf, esdirk34, tr-bdf2: steps between fresh (finite-difference) Jacobians of the model; a Newton failure refreshes it at once [default: 1000]
    #[arg(long = "jacobian-steps")]
    pub jacobian_steps: Option<usize>,
    /// Step budget of the whole run [default: 10,000,000 or 1,000 per sample, whichever is larger]: the integration fails (exit 1, partial records kept) beyond it.
    #[arg(long = "max-steps")]
    pub max_steps: Option<usize>,
}

/// The step budget without `--max-steps`: at least this many steps ...
const DEFAULT_MAX_STEPS: usize = 10_000_000;
/// ... and this many per sample (the corners take 20-30 per sample at the defaults; a budget
/// fixed in steps alone stopped an hour's recording of the reduced corner at 28 minutes).
const DEFAULT_MAX_STEPS_PER_SAMPLE: usize = 1_000;

/// A command's defaults for what `IntegratorArgs` leaves open.
#[derive(Debug, Clone, Copy)]
pub struct Defaults {
    pub tolerance: f64,
    pub velocity_scale_per_s: f64,
    pub method: Method,
    /// Radau's steps per sample.
    pub radau_steps: usize,
    /// Radau's steps per sample from the sample rate instead ([`IntegratorArgs::config_at`]).
    pub radau_steps_at: Option<fn(f64) -> usize>,
    /// Radau's error estimate and refinement ([`SolverConfig::radau_error_control`]).
    pub radau_error_control: bool,
}

/// cosim: the pair's identical integration errors cancel.
pub const COSIM: Defaults = Defaults {
    tolerance: 1e-6,
    velocity_scale_per_s: DEFAULT_VELOCITY_ATOL_SCALE_PER_S,
    method: Method::Bdf,
    radau_steps: STEPS_PER_SAMPLE,
    radau_error_control: true,
    radau_steps_at: None,
};
/// simulate: the accelerations are the product, and an offline recovery reproduces their
/// integration error as drift. MacPherson, 60 s of D-E recovered by the sampled formulation:
/// 4.4 mm max error from a recording at rtol = atol = 1e-6 (velocities at atol), 0.012-0.027 mm
/// from recordings at 1e-8 to 1e-10; 3 s at 1e-6 with velocities at 100 atol: 1.1 mm.
pub const RECORDING: Defaults = Defaults {
    tolerance: 1e-8,
    velocity_scale_per_s: OFFLINE_VELOCITY_ATOL_SCALE_PER_S,
    method: Method::Bdf,
    radau_steps: STEPS_PER_SAMPLE,
    radau_error_control: true,
    radau_steps_at: None,
};
/// simulate for a multibody corner: [`RECORDING`]'s tolerance, integrated by Radau collocation
/// at steps of at most 1/512 s refined around the damper tables' kinks (one per sample at 512 Hz,
/// [`roadrec_coupling::cosim::recording_steps_per_sample`]). Against BDF at 1e-10, 25 s of ISO
/// C (seed 1): MacPherson 1.3e-6 / 2.5e-7 of the body / wheel accelerations' RMS (max 1.0e-5 /
/// 1.5e-6), where BDF at 1e-8 is 6.8e-6 / 9.7e-6 off (max 4.3e-5 / 3.2e-5) (README, issue 14).
pub const MECHANISM_RECORDING: Defaults =
    Defaults { method: Method::Radau, radau_steps_at: Some(roadrec_coupling::cosim::recording_steps_per_sample), ..RECORDING };

/// recover with the controller ODE or DAE.
pub const OFFLINE: Defaults = Defaults {
    tolerance: 1e-6,
    velocity_scale_per_s: OFFLINE_VELOCITY_ATOL_SCALE_PER_S,
    method: Method::Bdf,
    radau_steps: STEPS_PER_SAMPLE,
    radau_error_control: true,
    radau_steps_at: None,
};
/// recover with the sampled formulation: Radau collocation at one step per sample, an interval
/// refined around a damper table's kink (halved down to the sixteenth that holds it) and where its
/// error estimate exceeds three times the tolerances. On 156 s of D-E (seed 6) recorded by the
/// MacPherson corner at 1e-10: 0.116 um max and 0.031 um RMS after the 0.1 Hz high pass, 0.047
/// mm of drift unfiltered, in 1.2M evaluations; refining whole intervals at the estimate (the
/// default until 2026-12-23) gave 0.85 um, 0.076 um and 0.23 mm in 2.0M, and error-controlled
/// BDF at 1e-8 0.27 um, 0.082 um and 0.35 mm in 4.1M (README, issue 14).
pub const SAMPLED: Defaults = Defaults {
    tolerance: SAMPLED_INTEGRATION_TOLERANCE,
    velocity_scale_per_s: OFFLINE_VELOCITY_ATOL_SCALE_PER_S,
    method: Method::Radau,
    radau_steps: roadrec_coupling::cosim::SAMPLED_STEPS_PER_SAMPLE,
    radau_error_control: true,
    radau_steps_at: None,
};
/// recover with a reduced corner (`reduced:M`, sampled): the fixed-step collocation. A reduced
/// corner stands in for a different vehicle (the full corner, a real car), whose mismatch sets
/// its error; the collocation's drift is below it and it is 5 times faster. 25 s of ISO C
/// recorded by the full corners: reduced MacPherson 0.220 mm max in 0.12 s against BDF's 0.230
/// mm in 0.59 s; reduced double wishbone 0.611 against 0.627 mm (README, issue 11). One step per
/// sample ([`REDUCED_STEPS_PER_SAMPLE`]: a reduced corner has no stiff modes).
pub const SAMPLED_REDUCED: Defaults =
    Defaults { method: Method::Radau, radau_steps: REDUCED_STEPS_PER_SAMPLE, radau_error_control: false, ..SAMPLED };

impl Defaults {
    /// These defaults for runs of `models`: one Radau step per sample when every model is a
    /// reduced corner (no stiff modes, [`REDUCED_STEPS_PER_SAMPLE`]).
    pub fn for_models(self, models: &[&Chosen]) -> Defaults {
        let reduced = models.iter().all(|m| matches!(m, Chosen::Reduced(_)));
        if reduced { Defaults { radau_steps: REDUCED_STEPS_PER_SAMPLE, radau_error_control: false, ..self } } else { self }
    }
}

/// The sampled recovery's defaults for a model.
pub fn sampled_defaults(model: &Chosen) -> Defaults {
    if matches!(model, Chosen::Reduced(_)) { SAMPLED_REDUCED } else { SAMPLED }
}

impl IntegratorArgs {
    /// The step budget of a run of `samples` samples.
    pub fn max_steps_for(&self, samples: usize) -> usize {
        self.max_steps.unwrap_or(DEFAULT_MAX_STEPS.max(DEFAULT_MAX_STEPS_PER_SAMPLE.saturating_mul(samples)))
    }

    /// The settings, with `defaults` for what is not given (the step budget for a short run:
    /// set it with [`IntegratorArgs::max_steps_for`] once the length is known).
    /// [`IntegratorArgs::config`] for samples at `rate_hz`: Radau's steps per sample from the rate
    /// where the defaults take them so and `--steps-per-sample` is not given.
    pub fn config_at(&self, defaults: Defaults, rate_hz: f64) -> CliResult<SolverConfig> {
        let mut config = self.config(defaults)?;
        if let (None, Some(steps)) = (self.steps_per_sample, defaults.radau_steps_at) {
            config.radau_steps_per_sample = steps(rate_hz).min(roadrec_coupling::integrate::MAX_STEPS_PER_SAMPLE);
        }
        Ok(config)
    }

    pub fn config(&self, defaults: Defaults) -> CliResult<SolverConfig> {
        let method = match &self.method {
            None => defaults.method,
            Some(m) => Method::parse(m).ok_or_else(|| usage(format!("--method {m}: choose bdf, esdirk34, tr-bdf2 or radau")))?,
        };
        if method == Method::Radau && self.free_steps {
            return Err(usage("--free-steps: radau steps the sample intervals themselves; use --method bdf to step freely"));
        }
        if method != Method::Radau && self.steps_per_sample.is_some() {
            return Err(usage(format!("--steps-per-sample: {} chooses its own steps; it is an option of --method radau", method.name())));
        }
        if method != Method::Radau && (self.fixed_steps || self.adaptive_steps) {
            let flag = if self.fixed_steps { "--fixed-steps" } else { "--adaptive-steps" };
            return Err(usage(format!("{flag}: {} controls its own steps; it is an option of --method radau", method.name())));
        }
        if method == Method::Radau && self.jacobian_steps.is_some() {
            return Err(usage(
                "--jacobian-steps: radau refreshes its Jacobian when Newton contracts slowly; it is an option of bdf, esdirk34 and tr-bdf2",
            ));
        }
        let rtol = self.rtol.unwrap_or(defaults.tolerance);
        let config = SolverConfig {
            radau_steps_per_sample: self.steps_per_sample.unwrap_or(defaults.radau_steps),
            radau_error_control: if self.fixed_steps { false } else { self.adaptive_steps || defaults.radau_error_control },
            method,
            rtol,
            atol: self.atol.or(self.rtol).unwrap_or(defaults.tolerance),
            velocity_atol_scale_per_s: self.velocity_atol_scale_per_s.unwrap_or(defaults.velocity_scale_per_s),
            stop_at_samples: !self.free_steps,
            max_steps: self.max_steps_for(0),
            jacobian_refresh_steps: self.jacobian_steps.unwrap_or(JACOBIAN_REFRESH_STEPS),
        };
        config.check().map_err(|e| match e {
            CouplingError::RadauSteps { .. } => usage(format!("--steps-per-sample: {e}")),
            CouplingError::JacobianRefresh => usage(format!("--jacobian-steps: {e}")),
            e => usage(format!("--rtol/--atol/--velocity-atol-scale-per-s: {e}")),
        })?;
        Ok(config)
    }
}

/// Controller settings on the command line.
#[derive(Debug, Args, Clone)]
pub struct ControllerArgs {
    /// Controller G, 1/s.
    #[arg(long = "g-per-s", default_value_t = roadrec_linear::recovery::THESIS_G_PER_S, allow_negative_numbers = true)]
    pub g_per_s: f64,
    /// Controller H, 1/s: body,wheel (every corner) or the full roads x sensors matrix.
    #[arg(long = "h-per-s", value_delimiter = ',', allow_hyphen_values = true)]
    pub h_per_s: Option<Vec<f64>>,
    /// ode (u' = -G u + H (r - y)) or dae (its high-gain limit 0 = -G u + H (r - y)).
    #[arg(long, default_value = "ode")]
    pub formulation: String,
}

impl ControllerArgs {
    pub fn gains(&self, model: &Chosen) -> CliResult<roadrec_linear::recovery::Gains> {
        let h = self.h_per_s.clone().unwrap_or_else(|| roadrec_linear::recovery::THESIS_H_PER_S.to_vec());
        Ok(model.gains(self.g_per_s, &h)?)
    }

    pub fn formulation(&self) -> CliResult<Formulation> {
        match Formulation::parse(&self.formulation) {
            Some(Formulation::Sampled) => Err(usage("--formulation sampled is for recover (recorded samples); cosim takes ode or dae")),
            Some(f) => Ok(f),
            None => Err(usage(format!("--formulation {}: choose ode or dae", self.formulation))),
        }
    }
}

/// Accelerometer imperfections and the drift filter.
#[derive(Debug, Args, Clone)]
pub struct MeasurementArgs {
    /// Accelerometer noise standard deviation, m/s^2: one value or one per sensor.
    #[arg(long = "noise-rms-mps2", value_delimiter = ',')]
    pub noise_rms_mps2: Vec<f64>,
    /// Accelerometer bias, m/s^2: one value or one per sensor.
    #[arg(long = "bias-mps2", value_delimiter = ',', allow_hyphen_values = true)]
    pub bias_mps2: Vec<f64>,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

impl MeasurementArgs {
    /// No noise and no bias: the file's accelerations as they are.
    pub fn is_clean(&self) -> bool {
        self.noise_rms_mps2.iter().chain(&self.bias_mps2).all(|v| *v == 0.0)
    }

    pub fn measurement(&self) -> Measurement {
        Measurement { noise_rms_mps2: self.noise_rms_mps2.clone(), bias_mps2: self.bias_mps2.clone(), seed: self.seed }
    }
}

#[derive(Debug, Args)]
pub struct CosimArgs {
    /// Test model (drives the measured accelerations).
    #[arg(long = "test-model", default_value = "quarter-car")]
    test_model: String,
    /// Test model --params (linear models).
    #[arg(long = "test-params")]
    test_params: Option<String>,
    /// Recovery model: any model, or equivalent:M (the equivalent linear quarter car of M).
    #[arg(long = "recovery-model", default_value = "quarter-car")]
    recovery_model: String,
    /// Recovery model --params (linear models).
    #[arg(long = "recovery-params")]
    recovery_params: Option<String>,
    #[command(flatten)]
    road: RoadArgs,
    /// Output directory (created if missing; its parent must exist).
    #[arg(long)]
    out: Path,
    /// Also draw the first road, recovered over true with their difference, as
    /// DIR/recovered.png (and .svg).
    #[arg(long)]
    plot: bool,
    /// High-pass cut-off applied to true and recovered roads, Hz.
    #[arg(long = "highpass-hz", allow_negative_numbers = true)]
    highpass_hz: Option<f64>,
    /// High-pass order.
    #[arg(long = "highpass-order", default_value_t = 9)]
    highpass_order: usize,
    #[command(flatten)]
    controller: ControllerArgs,
    #[command(flatten)]
    integrator: IntegratorArgs,
    #[command(flatten)]
    measurement: MeasurementArgs,
}

impl From<CouplingError> for CliError {
    fn from(e: CouplingError) -> Self {
        let kind = match e {
            CouplingError::Dynamics(roadrec_multibody::dynamics::DynamicsError::MissingSensor { .. }) => Kind::Usage,
            _ if e.is_input() => Kind::Usage,
            _ => Kind::Computation,
        };
        CliError { kind, message: e.to_string() }
    }
}

impl From<roadrec_signal::NoChannel> for CliError {
    fn from(e: roadrec_signal::NoChannel) -> Self {
        CouplingError::from(e).into()
    }
}

pub fn statistics_json(s: &Statistics) -> Value {
    serde_json::to_value(s).unwrap_or_default()
}

/// A progress bar on stderr when it is a terminal (not for --json or CI).
pub fn progress_bar(len: usize, quiet: bool) -> indicatif::ProgressBar {
    let show = !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()) && std::env::var_os("CI").is_none();
    let bar = if show { indicatif::ProgressBar::new(len as u64) } else { indicatif::ProgressBar::hidden() };
    // a length of 0: a stream, whose length is not known ahead
    let template = if len == 0 { "{spinner} {pos} samples [{elapsed}]" } else { "{bar:30} {percent}% simulated [{elapsed} / ~{duration}]" };
    bar.set_style(indicatif::ProgressStyle::with_template(template).unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()));
    bar
}

/// Runs an integration; on failure writes the partial records to `partial` (marked incomplete
/// by its name) and reports the time and reason (exit 1).
fn finish(result: Result<Run, CouplingError>, partial: &std::path::Path) -> CliResult<Run> {
    match result {
        Ok(run) => Ok(run),
        Err(CouplingError::Integration(f)) => {
            let mut columns: Vec<Vec<f64>> = vec![f.partial.time_s.clone()];
            columns.extend((0..f.partial.width()).map(|k| f.partial.column(k)));
            let mut names = vec!["time_s".to_string()];
            names.extend(f.partial.channels.iter().cloned());
            let refs: Vec<&[f64]> = columns.iter().map(|c| c.as_slice()).collect();
            let kept = if f.partial.time_s.len() > 1 && write_columns(partial, &names, &refs).is_ok() {
                format!("; the {} samples up to there are kept, marked incomplete, in {}", f.partial.time_s.len(), partial.display())
            } else {
                String::new()
            };
            Err(CliError { kind: Kind::Computation, message: format!("{f}{kept}") })
        }
        Err(e) => Err(e.into()),
    }
}

pub fn partial_path(out: &std::path::Path) -> std::path::PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "out".into());
    out.with_file_name(format!("{stem}.incomplete.csv"))
}

/// Road inputs of a model on the time grid (one per wheel; rear wheels later by their offset,
/// every track on this road).
pub(super) fn road_inputs(model: &Chosen, road: &TimedInput) -> Vec<f64> {
    match model {
        Chosen::Linear(m) => road.model_inputs(m, &road.profile),
        _ => road.heights(),
    }
}

fn recovery_poles_json(plant: &dyn Plant, gains: &roadrec_linear::recovery::Gains) -> CliResult<(Value, Vec<(f64, f64)>)> {
    let system = check_gains(plant, gains)?;
    let poles = system.poles();
    let slow: Vec<(f64, f64)> = poles.iter().filter(|p| p.norm() < gains.g_per_s).map(|p| (p.re, p.im)).collect();
    Ok((json!(poles.iter().map(|p| json!({ "re": p.re, "im": p.im })).collect::<Vec<_>>()), slow))
}

pub fn cosim_command(a: &CosimArgs, quiet: bool) -> CliResult<Output> {
    let parent = a.out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    if !parent.is_dir() {
        return Err(usage(format!("--out {}: its parent directory {} does not exist", a.out.display(), parent.display())));
    }
    if a.out.is_file() {
        return Err(usage(format!("--out {}: is a file: give a directory", a.out.display())));
    }
    let test_model = Chosen::resolve(&a.test_model, &parse_params(a.test_params.as_deref().unwrap_or(""))?)?;
    let recovery_model = Chosen::resolve(&a.recovery_model, &parse_params(a.recovery_params.as_deref().unwrap_or(""))?)?;
    let gains = a.controller.gains(&recovery_model)?;
    let formulation = a.controller.formulation()?;
    let mut config = a.integrator.config(COSIM.for_models(&[&test_model, &recovery_model]))?;
    let measurement = a.measurement.measurement();
    let highpass = a.highpass_hz.map(|cutoff_hz| Highpass { order: a.highpass_order, cutoff_hz });
    let road = a.road.timed()?;
    if let Some(h) = highpass {
        h.design(road.rate_hz)?;
    }
    config.max_steps = a.integrator.max_steps_for(road.time_s.len());
    let inputs = road_inputs(&test_model, &road);
    let mut test = test_model.plant()?;
    let mut recovery = recovery_model.plant()?;
    let (poles, slow) = recovery_poles_json(recovery.as_ref(), &gains)?;
    std::fs::create_dir_all(&a.out).map_err(|e| usage(format!("--out {}: cannot create it: {e}", a.out.display())))?;
    let samples = road.time_s.len();
    let bar = progress_bar(samples, quiet);
    let result = cosim(test.as_mut(), recovery.as_mut(), &gains, &inputs, road.rate_hz, formulation, &measurement, &config, &mut |k| {
        if k % 256 == 0 {
            bar.set_position(k as u64)
        }
    });
    bar.finish_and_clear();
    let run = finish(result, &a.out.join("recovered.incomplete.csv"))?;
    let mut rec_headers = vec!["time_s".to_string()];
    let mut rec_columns: Vec<Vec<f64>> = vec![run.time_s.clone()];
    let mut errors = serde_json::Map::new();
    let mut text = format!(
        "{} samples: test '{}', recovery '{}' ({:?}, {}) in {:.2} s ({:.1} x real time)\n",
        samples,
        test.name(),
        recovery.name(),
        formulation,
        config.method.name(),
        run.wall_time_s,
        run.time_s.last().copied().unwrap_or(0.0) / run.wall_time_s.max(1e-12)
    );
    let mut filtered_columns = Vec::new();
    // each true road `..._true_m` beside its recovered `..._m`
    let roads: Vec<(String, String)> =
        run.channels.iter().filter(|c| c.ends_with("_true_m")).map(|c| (c.clone(), c.replace("_true_m", "_m"))).collect();
    let m = roads.len();
    for (i, (true_name, name)) in roads.iter().enumerate() {
        let (truth, recovered) = (run.require(true_name)?, run.require(name)?);
        let c = compare(&truth, &recovered, road.rate_hz, highpass)?;
        let suffix = if m == 1 { String::new() } else { format!("_{i}") };
        errors.insert(format!("max_error{suffix}_m"), json!(c.raw.max_error_m));
        errors.insert(format!("rms_error{suffix}_m"), json!(c.raw.rms_error_m));
        text.push_str(&format!("  road {i}: error max {:.4} mm, rms {:.4} mm\n", c.raw.max_error_m * 1e3, c.raw.rms_error_m * 1e3));
        if let (Some(f), Some(tf), Some(rf)) = (c.filtered, c.truth_filtered, c.recovered_filtered) {
            errors.insert(format!("max_error_filtered{suffix}_m"), json!(f.max_error_m));
            errors.insert(format!("rms_error_filtered{suffix}_m"), json!(f.rms_error_m));
            text.push_str(&format!("  road {i} filtered: error max {:.4} mm, rms {:.4} mm\n", f.max_error_m * 1e3, f.rms_error_m * 1e3));
            filtered_columns.push((true_name.replace("_m", "_filtered_m"), tf));
            filtered_columns.push((name.replace("_m", "_filtered_m"), rf));
        }
        rec_headers.push(true_name.clone());
        rec_columns.push(truth);
        rec_headers.push(name.clone());
        rec_columns.push(recovered);
    }
    for (name, column) in filtered_columns {
        rec_headers.push(name);
        rec_columns.push(column);
    }
    let refs: Vec<&[f64]> = rec_columns.iter().map(|c| c.as_slice()).collect();
    let recovered_path = a.out.join("recovered.csv");
    write_columns(&recovered_path, &rec_headers, &refs)?;
    if a.plot && m > 0 {
        // the first road against the distance driven (columns 1 and 2: its truth, then it)
        let distance: Vec<f64> = run.time_s.iter().map(|t| road.speed_mps * t).collect();
        let title = format!("cosim {} / {}", test.name(), recovery.name());
        roadrec_study::plots::profile(&a.out.join("recovered.png"), &title, &distance, &rec_columns[1], &rec_columns[2])?;
        text.push_str(&format!("  plot: {}\n", a.out.join("recovered.png").display()));
    }
    let mut acc_headers = vec!["time_s".to_string()];
    let mut acc_columns: Vec<Vec<f64>> = vec![run.time_s.clone()];
    for (k, name) in run.channels.iter().enumerate().filter(|(_, c)| c.starts_with("test_") || c.starts_with("recovery_")) {
        acc_headers.push(name.clone());
        acc_columns.push(run.column(k));
    }
    let refs: Vec<&[f64]> = acc_columns.iter().map(|c| c.as_slice()).collect();
    write_columns(&a.out.join("accelerations.csv"), &acc_headers, &refs)?;
    let max_residual = |name: &str| run.require(name).map(|v| roadrec_signal::peak_rms(&v).0);
    let mut json = json!({
        "out": a.out, "recovered": recovered_path, "test_model": test.name(), "recovery_model": recovery.name(), "samples": samples,
        "rate_hz": road.rate_hz, "speed_mps": road.speed_mps, "formulation": formulation, "method": config.method.name(), "rtol": config.rtol,
        "atol": config.atol, "atol_velocity": config.atol_velocity(), "g_per_s": gains.g_per_s, "h_per_s": gains.h_per_s.as_slice(), "wall_time_s": run.wall_time_s,
        "real_time_factor": run.time_s.last().copied().unwrap_or(0.0) / run.wall_time_s.max(1e-12),
        "statistics": statistics_json(&run.statistics), "recovery_poles": poles,
        "slow_poles": slow.iter().map(|(re, im)| json!({ "re": re, "im": im })).collect::<Vec<_>>(),
        "max_test_constraint_residual": max_residual("test_constraint_residual")?, "max_recovery_constraint_residual": max_residual("recovery_constraint_residual")?,
        "highpass_hz": a.highpass_hz, "highpass_order": a.highpass_order, "noise_rms_mps2": measurement.noise_rms_mps2, "bias_mps2": measurement.bias_mps2,
    });
    if let Some(map) = json.as_object_mut() {
        map.extend(errors);
    }
    let st = run.statistics;
    text.push_str(&format!(
        "  {} steps, {} rhs evaluations, {} Jacobians, {} LU setups; wrote {} and accelerations.csv\n",
        st.number_of_steps,
        st.number_of_rhs_evaluations,
        st.number_of_jacobian_evaluations,
        st.number_of_linear_solver_setups,
        recovered_path.display()
    ));
    Ok(Output { text, json })
}

/// `simulate` for a multibody model: accelerations, road, constraint residual, sensor heights
/// and every state.
pub fn simulate_mechanism(
    m: &roadrec_multibody::Mechanism,
    road: &mut TimedHeights,
    out: &std::path::Path,
    integrator: &IntegratorArgs,
    quiet: bool,
) -> CliResult<Output> {
    let mut plant = roadrec_coupling::plant::MechanismPlant::new(m)?;
    simulate_plant(&mut plant, road, out, integrator, MECHANISM_RECORDING, quiet)
}

/// Samples per piece of a streamed run (32 s at 512 Hz): `simulate` and the streamed multibody
/// recovery hold one piece's records in memory, whatever the length.
pub const PIECE_SAMPLES: usize = 16_384;

/// What `simulate` writes per sample, from a record of [`simulate`]'s layout (sensors, roads,
/// `constraint_residual`, the plant's states): those channels with a mechanism's sensor heights
/// and element forces between the residual and the states.
struct SimulationRows {
    writer: roadrec_road::io::CsvWriter,
    states_from: usize,
    road_at: Option<usize>,
    row: Vec<f64>,
    /// A mechanism's configuration and element forces of the row being written.
    configuration: Option<roadrec_multibody::Configuration>,
    forces: Vec<f64>,
    /// Peak and sum of squares of the body and wheel accelerations, the largest constraint
    /// residual, and the rows written.
    sensors: [(usize, f64, f64); 2],
    residual: (usize, f64),
    written: usize,
}

impl SimulationRows {
    fn create(
        path: &std::path::Path,
        record: &roadrec_signal::Record,
        dynamics: Option<&roadrec_multibody::dynamics::Dynamics>,
    ) -> CliResult<Self> {
        let states_from = record.index("constraint_residual").map_or(record.width(), |k| k + 1);
        let road_at = record.index("road_m");
        let mut headers = vec!["time_s".to_string()];
        headers.extend(record.channels[..states_from].iter().cloned());
        let mut configuration = None;
        if let (Some(d), Some(first)) = (dynamics, record.rows().next()) {
            headers.extend(["body_z_m".to_string(), "wheel_z_m".to_string()]);
            headers.extend(d.element_force_names());
            configuration = Some(d.configuration(&first[states_from..]));
        }
        headers.extend(record.channels[states_from..].iter().cloned());
        let sensor = |name: &str| record.require_index(name).map(|k| (k, 0.0, 0.0));
        Ok(SimulationRows {
            writer: roadrec_road::io::CsvWriter::create(path, &headers)?,
            states_from,
            road_at,
            row: vec![0.0; headers.len()],
            configuration,
            forces: Vec::new(),
            sensors: [sensor("body_acc_mps2")?, sensor("wheel_acc_mps2")?],
            residual: (record.require_index("constraint_residual")?, 0.0),
            written: 0,
        })
    }

    /// Writes `record`'s rows from `skip` on, sample `first` of the run being its first row.
    fn write(
        &mut self,
        record: &roadrec_signal::Record,
        skip: usize,
        first: usize,
        rate_hz: f64,
        dynamics: Option<&roadrec_multibody::dynamics::Dynamics>,
    ) -> CliResult<()> {
        let from = self.states_from;
        for (k, values) in record.rows().enumerate().skip(skip) {
            self.row[0] = (first + k) as f64 / rate_hz;
            self.row[1..=from].copy_from_slice(&values[..from]);
            let mut at = from + 1;
            if let (Some(d), Some(c)) = (dynamics, self.configuration.as_mut()) {
                let mut h = [0.0; 2];
                d.sensor_heights(&values[from..], &mut h);
                d.element_forces(&values[from..], self.road_at.map_or(0.0, |k| values[k]), c, &mut self.forces);
                self.row[at..at + 2].copy_from_slice(&h);
                at += 2;
                self.row[at..at + self.forces.len()].copy_from_slice(&self.forces);
                at += self.forces.len();
            }
            self.row[at..].copy_from_slice(&values[from..]);
            self.writer.row(&self.row)?;
            for (k, peak, squares) in &mut self.sensors {
                *peak = peak.max(values[*k].abs());
                *squares += values[*k] * values[*k];
            }
            self.residual.1 = self.residual.1.max(values[self.residual.0].abs());
            self.written += 1;
        }
        Ok(())
    }
}

/// Writes a failed piece's rows after those written so far (or alone, for a first piece) to
/// `out`'s `*.incomplete.csv`; the samples kept.
fn keep_incomplete(
    rows: Option<SimulationRows>,
    out: &std::path::Path,
    partial: &roadrec_signal::Record,
    skip: usize,
    first: usize,
    rate_hz: f64,
    dynamics: Option<&roadrec_multibody::dynamics::Dynamics>,
) -> CliResult<usize> {
    let mut r = match rows {
        Some(r) => r,
        None => SimulationRows::create(out, partial, dynamics)?,
    };
    r.write(partial, skip, first, rate_hz, dynamics)?;
    let kept = r.written;
    r.writer.finish_as(&partial_path(out))?;
    Ok(kept)
}

/// Drives any plant over the road and writes its accelerations, road and states; a
/// mechanism's sensor heights and element forces too ([`Plant::multibody`]). Streamed: the road
/// is integrated in pieces of [`PIECE_SAMPLES`], each from the last one's final state, and
/// written as it goes, and a road CSV is read piece by piece too ([`TimedHeights`]), so memory
/// holds one piece whatever the length (one hour of the MacPherson corner: 1.9 GB resident on
/// 2026-12-21, 136 MB with the road read whole). A road shorter than a piece is one run; on
/// longer ones each piece restarts the integrator, which moves the records by the integration
/// tolerance. A failure keeps the rows up to it in `*.incomplete.csv`.
pub fn simulate_plant(
    plant: &mut dyn Plant,
    road: &mut TimedHeights,
    out: &std::path::Path,
    integrator: &IntegratorArgs,
    defaults: Defaults,
    quiet: bool,
) -> CliResult<Output> {
    let rate_hz = road.rate_hz();
    let mut config = integrator.config_at(defaults, rate_hz)?;
    let samples = road.samples();
    let budget = integrator.max_steps_for(samples);
    if plant.inputs() != 1 {
        return Err(usage(format!("{}: simulate drives one road input; this model has {}", plant.name(), plant.inputs())));
    }
    // the road of a piece, read as the pieces come
    let mut piece = Vec::with_capacity(PIECE_SAMPLES + 1);
    road.read(PIECE_SAMPLES + 1, &mut piece)?;
    let bar = progress_bar(samples, quiet);
    let mut rows: Option<SimulationRows> = None;
    let (mut start, mut statistics, mut wall_time_s) = (None::<Vec<f64>>, Statistics::default(), 0.0);
    let mut first = 0;
    loop {
        // a piece: the last sample of the previous piece, then up to PIECE_SAMPLES new ones
        let last = (first + PIECE_SAMPLES).min(samples.max(1) - 1);
        config.max_steps = budget.saturating_sub(statistics.number_of_steps).max(1);
        let result = roadrec_coupling::cosim::simulate_from(
            plant,
            &piece,
            rate_hz,
            &config,
            &mut |k| {
                if k % 256 == 0 {
                    bar.set_position((first + k) as u64)
                }
            },
            start.as_deref(),
        );
        // the first record of a later piece repeats the previous piece's last
        let skip = usize::from(first > 0);
        let run = match result {
            Ok(run) => run,
            Err(CouplingError::Integration(mut f)) if first > 0 || f.partial.time_s.len() > 1 => {
                bar.finish_and_clear();
                let kept = match keep_incomplete(rows.take(), out, &f.partial.record, skip, first, rate_hz, plant.multibody()) {
                    Ok(n) => format!("; the {n} samples up to there are kept, marked incomplete, in {}", partial_path(out).display()),
                    Err(_) => String::new(),
                };
                f.time_s += first as f64 / rate_hz;
                // the piece's budget was what the earlier pieces left of the run's
                if let roadrec_coupling::integrate::Reason::StepBudget { max_steps } = &mut f.reason {
                    *max_steps = budget;
                }
                return Err(CliError { kind: Kind::Computation, message: format!("{f}{kept}") });
            }
            Err(e) => {
                bar.finish_and_clear();
                return Err(e.into());
            }
        };
        let dynamics = plant.multibody();
        let r = match &mut rows {
            Some(r) => r,
            None => rows.insert(SimulationRows::create(out, &run.record, dynamics)?),
        };
        r.write(&run.record, skip, first, rate_hz, dynamics)?;
        statistics.add(&run.statistics);
        wall_time_s += run.wall_time_s;
        start = Some(run.final_state.clone());
        if last + 1 >= samples {
            break;
        }
        first = last;
        let end = piece[piece.len() - 1];
        piece.clear();
        piece.push(end);
        // a road file changed since it was checked: no output (the writer is dropped unfinished)
        if let Err(e) = road.read(PIECE_SAMPLES, &mut piece) {
            bar.finish_and_clear();
            return Err(e);
        }
    }
    bar.finish_and_clear();
    let rows = rows.ok_or_else(|| usage(format!("{}: no samples to simulate", out.display())))?;
    let (written, sensors_seen, residual) = (rows.written, rows.sensors, rows.residual.1);
    rows.writer.finish()?;
    let mut sensors = serde_json::Map::new();
    let t_end = (written.max(1) - 1) as f64 / rate_hz;
    let mut text = format!(
        "wrote {written} samples of {} to {} in {wall_time_s:.2} s ({:.1} x real time)\n",
        plant.name(),
        out.display(),
        t_end / wall_time_s.max(1e-12)
    );
    for (name, (_, peak, squares)) in ["body", "wheel"].iter().zip(sensors_seen) {
        let rms = (squares / written.max(1) as f64).sqrt();
        text.push_str(&format!("  {name}_acc_mps2: peak {peak:.4} rms {rms:.4}\n"));
        sensors.insert(format!("{name}_acc_peak_mps2"), json!(peak));
        sensors.insert(format!("{name}_acc_rms_mps2"), json!(rms));
    }
    Ok(Output {
        text,
        json: json!({ "out": out, "model": plant.name(), "samples": written, "rate_hz": rate_hz, "accelerations": sensors,
            "max_constraint_residual": residual, "wall_time_s": wall_time_s, "real_time_factor": t_end / wall_time_s.max(1e-12),
            "method": config.method.name(), "rtol": config.rtol, "atol": config.atol, "atol_velocity": config.atol_velocity(), "statistics": statistics_json(&statistics),
            "pieces": samples.saturating_sub(2) / PIECE_SAMPLES + 1 }),
    })
}

/// Offline recovery with any plant through the integrator (multibody recovery models).
pub fn recover_with_plant(
    model: &Chosen,
    gains: &roadrec_linear::recovery::Gains,
    measured: &[f64],
    rate_hz: f64,
    formulation: Formulation,
    integrator: &IntegratorArgs,
    out: &std::path::Path,
    quiet: bool,
) -> CliResult<(Vec<Vec<f64>>, Value)> {
    let mut config =
        integrator.config(if formulation == Formulation::Sampled { sampled_defaults(model) } else { OFFLINE.for_models(&[model]) })?;
    let mut plant = model.plant()?;
    let samples = measured.len() / plant.sensors();
    config.max_steps = integrator.max_steps_for(samples);
    let bar = progress_bar(samples, quiet);
    let result = recover(plant.as_mut(), gains, measured, rate_hz, formulation, &config, &mut |k| {
        if k % 256 == 0 {
            bar.set_position(k as u64)
        }
    });
    bar.finish_and_clear();
    let run = finish(result, &partial_path(out))?;
    // the recovered roads: `road_m`, or `road0_m`, `road1_m`, ... (not the model's accelerations)
    let roads = run.channels.iter().enumerate().filter(|(_, c)| c.starts_with("road")).map(|(k, _)| run.column(k)).collect();
    let info = json!({ "method": config.method.name(), "rtol": config.rtol, "atol": config.atol, "atol_velocity": config.atol_velocity(), "formulation": formulation,
        "wall_time_s": run.wall_time_s, "statistics": statistics_json(&run.statistics) });
    Ok((roads, info))
}

/// The settling time of a recovery (4 time constants of its slowest pole that is not a drift
/// pole, i.e. of magnitude at least `G`), s.
pub fn settling_time_s(plant: &dyn Plant, gains: &roadrec_linear::recovery::Gains) -> CliResult<f64> {
    let system = check_gains(plant, gains)?;
    let slowest = system.poles().iter().filter(|p| p.norm() >= gains.g_per_s).map(|p| -p.re).fold(f64::INFINITY, f64::min);
    Ok(if slowest.is_finite() && slowest > 0.0 { 4.0 / slowest } else { 0.0 })
}
