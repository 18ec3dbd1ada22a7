//! `problem`: the system `simulate` or `cosim` integrates, described for integrators outside
//! roadrec ([`roadrec_coupling::cosim::Problem`]), with its reference solution. The Python
//! package builds the same problem from the same words (`roadrec.problem`) and hands its
//! right-hand side, Jacobian, mass matrix and output map to scipy's solvers.

use super::coupled::{ControllerArgs, IntegratorArgs, MeasurementArgs, progress_bar, road_inputs, statistics_json};
use super::road::RoadArgs;
use super::{CliResult, Output, check_output, usage};
use crate::files::write_record;
use crate::model_choice::{Chosen, parse_params};
use clap::Args;
use roadrec_coupling::Measurement;
use roadrec_coupling::cosim::{Formulation, Problem};
use roadrec_coupling::integrate::SolverConfig;
use roadrec_linear::recovery::Gains;
use serde_json::json;

/// The reference solution's tolerance: rtol = atol, velocities at atol.
pub const REFERENCE: super::coupled::Defaults = super::coupled::Defaults {
    tolerance: 1e-10,
    velocity_scale_per_s: 1.0,
    method: roadrec_coupling::integrate::Method::Bdf,
    radau_steps: roadrec_coupling::integrate::STEPS_PER_SAMPLE,
    radau_error_control: true,
    radau_steps_at: None,
};

#[derive(Debug, Args)]
pub struct ProblemArgs {
    /// The plant alone over the road (simulate's problem); give --test-model and
    /// --recovery-model instead for the pair through the controller (cosim's problem).
    #[arg(long)]
    model: Option<String>,
    /// --params of --model.
    #[arg(long)]
    params: Option<String>,
    /// Test model of the pair [default: the recovery model].
    #[arg(long = "test-model")]
    test_model: Option<String>,
    /// Test model --params.
    #[arg(long = "test-params")]
    test_params: Option<String>,
    /// Recovery model of the pair [default: the test model].
    #[arg(long = "recovery-model")]
    recovery_model: Option<String>,
    /// Recovery model --params.
    #[arg(long = "recovery-params")]
    recovery_params: Option<String>,
    #[command(flatten)]
    road: RoadArgs,
    /// Write roadrec's solution here (CSV, the run's records by name), at the integrator
    /// settings [default: rtol = atol = 1e-10, velocities at atol: a reference].
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    #[command(flatten)]
    controller: ControllerArgs,
    #[command(flatten)]
    integrator: IntegratorArgs,
    #[command(flatten)]
    measurement: MeasurementArgs,
}

/// What a problem is built from, resolved and checked: owns the models its plants borrow.
pub struct ProblemSpec {
    test: Chosen,
    /// The pair's recovery model, its gains and formulation and the measurement; `None` for a
    /// plant alone.
    pair: Option<(Chosen, Gains, Formulation, Measurement)>,
    inputs: Vec<f64>,
    rate_hz: f64,
    /// The integrator settings of the reference solution.
    pub config: SolverConfig,
    /// Where to write it.
    pub out: Option<std::path::PathBuf>,
}

impl ProblemSpec {
    /// Resolves the arguments.
    ///
    /// # Errors
    /// Unknown models or parameters, a bad road file, gains that do not fit.
    pub fn new(a: &ProblemArgs) -> CliResult<Self> {
        let resolve = |name: &str, params: &Option<String>| Chosen::resolve(name, &parse_params(params.as_deref().unwrap_or(""))?);
        let pair_given = a.test_model.is_some() || a.recovery_model.is_some();
        let (test, pair) = match (&a.model, pair_given) {
            (Some(_), true) => {
                return Err(usage("--model is the plant alone, --test-model/--recovery-model the pair: give one or the other"));
            }
            (model, false) => {
                let (c, m) = (&a.controller, &a.measurement);
                let pair_only = [
                    ("--h-per-s", c.h_per_s.is_some()),
                    ("--g-per-s", c.g_per_s != roadrec_linear::recovery::THESIS_G_PER_S),
                    ("--formulation", c.formulation != "ode"),
                    ("--noise-rms-mps2", !m.noise_rms_mps2.is_empty()),
                    ("--bias-mps2", !m.bias_mps2.is_empty()),
                ];
                if let Some((flag, _)) = pair_only.iter().find(|(_, given)| *given) {
                    return Err(usage(format!(
                        "{flag} is an option of the pair (the controller and its measurement): give --test-model and --recovery-model, or leave it out for --model"
                    )));
                }
                (resolve(model.as_deref().unwrap_or("quarter-car"), &a.params)?, None)
            }
            (None, true) => {
                let test_name = a.test_model.as_deref().or(a.recovery_model.as_deref()).unwrap_or("quarter-car");
                let recovery_name = a.recovery_model.as_deref().unwrap_or(test_name);
                let recovery = resolve(recovery_name, &a.recovery_params)?;
                let gains = a.controller.gains(&recovery)?;
                (resolve(test_name, &a.test_params)?, Some((recovery, gains, a.controller.formulation()?, a.measurement.measurement())))
            }
        };
        if let Some(out) = &a.out {
            check_output(out)?;
        }
        let road = a.road.timed()?;
        let mut config = a.integrator.config(REFERENCE)?;
        config.max_steps = a.integrator.max_steps_for(road.time_s.len());
        Ok(ProblemSpec { inputs: road_inputs(&test, &road), rate_hz: road.rate_hz, test, pair, config, out: a.out.clone() })
    }

    /// The problem, its plants borrowing these models.
    ///
    /// # Errors
    /// Plants that do not fit each other or the road, unstable gains, no static start.
    pub fn problem(&self) -> CliResult<Problem<'_>> {
        let test = self.test.plant()?;
        Ok(match &self.pair {
            None => Problem::simulation(test, self.inputs.clone(), self.rate_hz)?,
            Some((recovery, gains, formulation, measurement)) => {
                Problem::cosimulation(test, recovery.plant()?, gains.clone(), &self.inputs, self.rate_hz, *formulation, measurement)?
            }
        })
    }

    /// `simulation` or `cosimulation`.
    pub fn kind(&self) -> &'static str {
        if self.pair.is_some() { "cosimulation" } else { "simulation" }
    }
}

/// The problem's description as JSON (sizes, names, mass matrix, initial state, tolerances).
pub fn describe(spec: &ProblemSpec, problem: &mut Problem) -> serde_json::Value {
    json!({
        "kind": spec.kind(),
        "states": problem.states(),
        "state_names": problem.state_names(),
        "mass_diagonal": problem.mass_diagonal(),
        "initial_state": problem.initial(),
        "absolute_tolerances": problem.absolute_tolerances(&spec.config),
        "rtol": spec.config.rtol,
        "channels": problem.channels(),
        "samples": problem.samples(),
        "rate_hz": problem.rate_hz(),
        "jacobian_step": roadrec_coupling::cosim::JACOBIAN_STEP,
    })
}

pub fn problem_command(a: &ProblemArgs, quiet: bool) -> CliResult<Output> {
    let spec = ProblemSpec::new(a)?;
    let mut problem = spec.problem()?;
    let mut json = describe(&spec, &mut problem);
    let mut text = format!(
        "{} problem: {} states ({} algebraic), {} samples at {} Hz, {} outputs\n",
        spec.kind(),
        problem.states(),
        problem.mass_diagonal().iter().filter(|m| **m == 0.0).count(),
        problem.samples(),
        problem.rate_hz(),
        problem.channels().len()
    );
    if let Some(out) = &spec.out {
        let bar = progress_bar(problem.samples(), quiet);
        let run = problem.solve(&spec.config, &mut |k| {
            if k % 256 == 0 {
                bar.set_position(k as u64)
            }
        });
        bar.finish_and_clear();
        let run = run?;
        write_record(out, &run.record)?;
        if let Some(map) = json.as_object_mut() {
            map.insert("out".into(), json!(out));
            map.insert("method".into(), json!(spec.config.method.name()));
            map.insert("wall_time_s".into(), json!(run.wall_time_s));
            map.insert("statistics".into(), statistics_json(&run.statistics));
        }
        text.push_str(&format!(
            "  solved by {} at rtol {:e} in {:.2} s ({} steps); wrote {}\n",
            spec.config.method.name(),
            spec.config.rtol,
            run.wall_time_s,
            run.statistics.number_of_steps,
            out.display()
        ));
    }
    Ok(Output { text, json })
}
