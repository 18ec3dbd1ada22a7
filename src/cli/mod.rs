//! Command definitions, dispatch and the error -> exit code mapping.

mod analysis;
mod coupled;
mod estimate;
mod gains_check;
mod identify;
mod multibody;
mod problem;
mod road;
mod sweep;
mod tune;
mod vehicle;

use clap::{Args, Parser, Subcommand};
use serde_json::Value;
use std::path::PathBuf;

/// Road profile recovery from vertical body and wheel accelerations.
#[derive(Debug, Parser)]
#[command(name = "roadrec", version, about)]
pub struct Cli {
    /// Print one JSON object on stdout (keys carry unit suffixes).
    #[arg(long, global = true)]
    pub json: bool,
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands (each one's help is its contract).
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Road profiles: generate, classify, IRI, import.
    #[command(subcommand)]
    Road(road::RoadCommand),
    /// Drive a model over a road from static equilibrium; write its accelerations.
    Simulate(vehicle::SimulateArgs),
    /// Recover the road from measured accelerations (offline; any model).
    Recover(vehicle::RecoverArgs),
    /// Test and recovery model through the controller in one integrator.
    Cosim(coupled::CosimArgs),
    /// Linearised modes of a model, ascending frequency.
    Modal(ModelArgs),
    /// Poles of the recovery system (thesis eq. 4.9).
    Poles(analysis::PolesArgs),
    /// Road -> recovered road frequency response of the recovery system.
    Bode(analysis::BodeArgs),
    /// Filter design.
    #[command(subcommand)]
    Filter(analysis::FilterCommand),
    /// Equivalent linear quarter car (thesis eqs. 5.2-5.4).
    Equivalent(ModelArgs),
    /// Appendix A fit: quarter-car parameters from body and wheel eigenvalues (Hz).
    FitEigen(analysis::FitEigenArgs),
    /// Static equilibrium under gravity (multibody models; quarter-car uses models/quarter_car.urdf).
    Equilibrium(ModelArgs),
    /// Wheel-travel sweep: camber, toe, track change, spring and damper length, motion ratios.
    Kinematics(multibody::KinematicsArgs),
    /// Gain tuning by Nelder-Mead or a genetic algorithm on a road, or from the model alone.
    Tune(tune::TuneArgs),
    /// A gain choice on a multibody corner linearised about equilibria over the wheel travel,
    /// confirmed by a nonlinear co-simulation that sweeps that travel.
    GainsCheck(gains_check::GainsCheckArgs),
    /// Vehicle parameters from a recording: with the road known (output-error fit), or
    /// without it (the quarter car's spring and damper from its body and wheel).
    Identify(identify::IdentifyArgs),
    /// The system simulate (--model) or cosim (--test-model, --recovery-model) integrates,
    /// described for other integrators, with roadrec's reference solution (--out).
    Problem(problem::ProblemArgs),
    /// The main job: the built-in default study (report, CSVs, plots).
    Study(analysis::StudyArgs),
    /// The cartesian product of a manifest's list-valued keys, each case a co-simulation, in
    /// parallel, resumable (one JSON line per case).
    Sweep(sweep::SweepArgs),
}

/// A model and its parameter overrides.
#[derive(Debug, Args, Clone)]
pub struct ModelArgs {
    /// quarter-car, half-car-pitch, half-car-roll, full-car, double-wishbone, macpherson, a model
    /// file, or equivalent:M (the equivalent linear quarter car of a multibody model M).
    #[arg(long, default_value = "quarter-car")]
    pub model: String,
    /// Parameter overrides, key=value,... (quarter-car: sprung_mass_kg, unsprung_mass_kg,
    /// spring_stiffness_n_per_m, damping_ns_per_m, tire_stiffness_n_per_m).
    #[arg(long)]
    pub params: Option<String>,
}

/// A model with controller gains.
#[derive(Debug, Args, Clone)]
pub struct GainArgs {
    /// The model.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Controller G, 1/s.
    #[arg(long = "g-per-s", default_value_t = roadrec_linear::recovery::THESIS_G_PER_S, allow_negative_numbers = true)]
    pub g_per_s: f64,
    /// Controller H, 1/s: body,wheel (every corner) or the full roads x sensors matrix.
    #[arg(long = "h-per-s", value_delimiter = ',', allow_hyphen_values = true)]
    pub h_per_s: Option<Vec<f64>>,
}

/// What a command produced: JSON for `--json`, text otherwise.
pub struct Output {
    /// The `--json` object.
    pub json: Value,
    /// The text printed otherwise.
    pub text: String,
}

/// Exit 2 for bad input or usage, 1 for a failed computation.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    /// Bad input or usage (exit 2).
    Usage,
    /// A computation that failed (exit 1).
    Computation,
}

impl Kind {
    /// The process exit code.
    pub fn code(self) -> u8 {
        match self {
            Kind::Usage => 2,
            Kind::Computation => 1,
        }
    }
}

/// A command's failure: its kind and the message printed after `error: `.
#[derive(Debug)]
pub struct CliError {
    /// Usage or computation.
    pub kind: Kind,
    /// What went wrong and the fix.
    pub message: String,
}

/// A command's result.
pub type CliResult<T> = Result<T, CliError>;

/// clap's parser of a positive, finite number (`--speed-mps`, `--rate-hz`): anything else is
/// refused with the flag named before the command starts, also where the value would go unused
/// (a road with its own time grid), so that a mistyped value is never silently ignored.
pub fn positive_number(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(_) => Err("must be a positive, finite number".to_string()),
        Err(_) => Err("not a number".to_string()),
    }
}

/// A usage error (exit 2).
pub fn usage(message: impl Into<String>) -> CliError {
    CliError { kind: Kind::Usage, message: message.into() }
}

impl From<roadrec_road::RoadError> for CliError {
    fn from(e: roadrec_road::RoadError) -> Self {
        usage(e.to_string())
    }
}

impl From<roadrec_signal::SignalError> for CliError {
    fn from(e: roadrec_signal::SignalError) -> Self {
        usage(e.to_string())
    }
}

impl From<roadrec_linear::LinearError> for CliError {
    fn from(e: roadrec_linear::LinearError) -> Self {
        let kind = if e.is_computation() { Kind::Computation } else { Kind::Usage };
        CliError { kind, message: e.to_string() }
    }
}

impl From<crate::model_choice::ModelChoiceError> for CliError {
    fn from(e: crate::model_choice::ModelChoiceError) -> Self {
        usage(e.to_string())
    }
}

impl From<roadrec_study::StudyError> for CliError {
    fn from(e: roadrec_study::StudyError) -> Self {
        let kind = match e {
            roadrec_study::StudyError::ConfigRead { .. }
            | roadrec_study::StudyError::ConfigJson { .. }
            | roadrec_study::StudyError::Setting { .. }
            | roadrec_study::StudyError::UnknownRoad { .. }
            | roadrec_study::StudyError::Road(_) => Kind::Usage,
            _ => Kind::Computation,
        };
        CliError { kind, message: e.to_string() }
    }
}

impl ModelArgs {
    /// The linear model named by the arguments.
    pub fn build(&self) -> CliResult<roadrec_linear::VehicleModel> {
        let params = crate::model_choice::parse_params(self.params.as_deref().unwrap_or(""))?;
        Ok(crate::model_choice::resolve(&self.model, &params)?)
    }
}

/// Checks a path for an output file before any work: its directory must exist.
pub fn check_output(path: &std::path::Path) -> CliResult<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    if !dir.is_dir() {
        return Err(usage(format!("{}: the output directory {} does not exist: create it first", path.display(), dir.display())));
    }
    if path.is_dir() {
        return Err(usage(format!("{}: is a directory: give a file name for --out", path.display())));
    }
    Ok(())
}

fn is_linear(model: &str) -> bool {
    crate::model_choice::LINEAR_MODELS.contains(&model)
}

/// Runs a command line given as words (without the program name) in this process, as the
/// `roadrec` binary would: `(exit code, what it prints on stdout, the error message)`. Help and
/// version requests print their text with exit 0; a command line clap refuses exits 2.
pub fn run_args(args: &[String]) -> (u8, String, String) {
    use clap::Parser;
    let cli = match Cli::try_parse_from(std::iter::once("roadrec".to_string()).chain(args.iter().cloned())) {
        Ok(cli) => cli,
        Err(e) => {
            let text = e.render().to_string();
            return if e.use_stderr() { (2, String::new(), text) } else { (0, text, String::new()) };
        }
    };
    match run(&cli) {
        Ok(output) if cli.json => (0, serde_json::to_string_pretty(&output.json).unwrap_or_else(|_| "{}".into()), String::new()),
        Ok(output) => (0, output.text, String::new()),
        Err(error) => (error.kind.code(), String::new(), error.message),
    }
}

pub use problem::{ProblemSpec, describe as describe_problem};

/// The problem `roadrec problem WORDS...` describes, built from the same words (without the
/// command's name), for the Python package's solvers.
///
/// # Errors
/// A command line clap refuses or the problem's checks refuse (usage errors, the CLI's
/// message).
pub fn problem_spec(words: &[String]) -> CliResult<ProblemSpec> {
    use clap::Parser;
    let args = std::iter::once("roadrec".to_string()).chain(std::iter::once("problem".to_string())).chain(words.iter().cloned());
    let cli = Cli::try_parse_from(args).map_err(|e| usage(e.render().to_string()))?;
    match &cli.command {
        Command::Problem(a) => ProblemSpec::new(a),
        _ => Err(usage("not a problem command line")),
    }
}

/// The cases of a sweep manifest given as JSON text, each as JSON text, and the manifest's id.
///
/// # Errors
/// Invalid JSON or manifest (a usage error naming the key).
pub fn sweep_cases(manifest: &str) -> CliResult<(Vec<String>, String)> {
    let value: Value =
        serde_json::from_str(manifest).map_err(|e| usage(format!("manifest, line {}, column {}: {e}", e.line(), e.column())))?;
    let cases = sweep::cases(&value)?;
    Ok((cases.into_iter().map(|c| Value::Object(c).to_string()).collect(), sweep::manifest_id(&value)))
}

/// Runs one sweep case given as JSON text (as [`sweep_cases`] gives it) and returns its result
/// line as JSON text.
///
/// # Errors
/// A case that is not a JSON object.
pub fn sweep_case(case: &str, manifest_id: &str) -> CliResult<String> {
    let value: Value = serde_json::from_str(case).map_err(|e| usage(format!("case: {e}")))?;
    let object = value.as_object().ok_or_else(|| usage("a case is a JSON object"))?;
    Ok(sweep::run_case(object, manifest_id).to_string())
}

/// Runs a parsed command line.
pub fn run(cli: &Cli) -> CliResult<Output> {
    match &cli.command {
        Command::Road(c) => road::run(c),
        Command::Simulate(a) => vehicle::simulate(a, cli.json),
        Command::Identify(a) => identify::identify_command(a),
        Command::Recover(a) => vehicle::recover(a, cli.json),
        Command::Cosim(a) => coupled::cosim_command(a, cli.json),
        Command::Modal(a) if !is_linear(&a.model) && !a.model.contains(':') => multibody::modal(a),
        Command::Modal(a) => analysis::modal(a),
        Command::Equilibrium(a) => multibody::equilibrium(a),
        Command::Kinematics(a) => multibody::kinematics(a),
        Command::Poles(a) => analysis::poles(a),
        Command::Bode(a) => analysis::bode(a),
        Command::Filter(c) => analysis::filter(c),
        Command::Equivalent(a) if !is_linear(&a.model) => multibody::equivalent(a),
        Command::Equivalent(a) => analysis::equivalent(a),
        Command::FitEigen(a) => analysis::fit_eigen(a),
        Command::Tune(a) => tune::tune(a),
        Command::GainsCheck(a) => gains_check::gains_check(a),
        Command::Problem(a) => problem::problem_command(a, cli.json),
        Command::Study(a) => analysis::study(a, cli.json),
        Command::Sweep(a) => sweep::sweep(a, cli.json),
    }
}

/// `PathBuf` arguments, for brevity in the subcommand modules.
pub type Path = PathBuf;
