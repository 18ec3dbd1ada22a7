//! The native half of the `roadrec` Python package: the command line run in-process with the
//! GIL released, the sweep's cases, input tables provided in memory and output CSV columns read
//! back, both moved as little-endian f64 bytes (numpy reads and writes them without a copy per
//! element). The Python half (`python/roadrec`) turns
//! keyword arguments into command lines and files into dicts of numpy arrays.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use roadrec::cli::ProblemSpec;
use roadrec_coupling::cosim::Problem;
use roadrec_coupling::integrate::{Method, SolverConfig};
use std::sync::Mutex;

fn error(kind: roadrec::cli::Kind, message: String) -> PyErr {
    match kind {
        roadrec::cli::Kind::Usage => PyValueError::new_err(message),
        roadrec::cli::Kind::Computation => PyRuntimeError::new_err(message),
    }
}

/// Runs `roadrec ARGS` in this process with the GIL released. Returns `(exit_code, stdout,
/// error_message)`: exit 0 with the command's output (JSON with `--json`), 2 for bad input, 1 for
/// a failed computation.
#[pyfunction]
fn run(py: Python<'_>, args: Vec<String>) -> (u8, String, String) {
    py.detach(move || {
        let result = roadrec::cli::run_args(&args);
        // the tables provided for this command line only
        roadrec_road::io::withdraw_all();
        result
    })
}

/// Provides columns in memory under `path` for the next [`run`] on this thread: the command
/// reads them as if a CSV file there held exactly these numbers (no formatting or parsing).
/// `data` holds the columns one after the other, `rows` little-endian f64 each.
#[pyfunction]
fn provide(path: String, names: Vec<String>, data: Vec<u8>, rows: usize) -> PyResult<()> {
    if names.is_empty() || data.len() != names.len() * rows * 8 {
        return Err(PyValueError::new_err(format!("{path}: {} bytes for {} columns of {rows} rows", data.len(), names.len())));
    }
    let values: Vec<f64> = data.chunks_exact(8).map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])).collect();
    let columns: Vec<Vec<f64>> = if rows == 0 { vec![Vec::new(); names.len()] } else { values.chunks(rows).map(<[f64]>::to_vec).collect() };
    roadrec_road::io::provide(names, columns, &path).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The cases of a sweep manifest (JSON text) as JSON texts, and the manifest's id.
#[pyfunction]
fn sweep_cases(manifest: &str) -> PyResult<(Vec<String>, String)> {
    roadrec::cli::sweep_cases(manifest).map_err(|e| error(e.kind, e.message))
}

/// Runs one sweep case (JSON text) with the GIL released; returns its result line (JSON text).
#[pyfunction]
fn run_case(py: Python<'_>, case: String, manifest_id: String) -> PyResult<String> {
    py.detach(move || roadrec::cli::sweep_case(&case, &manifest_id)).map_err(|e| error(e.kind, e.message))
}

/// Writes columns as a CSV file the way every roadrec command writes them (atomically). `data`
/// holds the columns one after the other, `rows` little-endian f64 each.
#[pyfunction]
fn write_csv(py: Python<'_>, path: String, names: Vec<String>, data: Vec<u8>, rows: usize) -> PyResult<()> {
    if names.is_empty() || data.len() != names.len() * rows * 8 {
        return Err(PyValueError::new_err(format!("{path}: {} bytes for {} columns of {rows} rows", data.len(), names.len())));
    }
    py.detach(move || {
        let values: Vec<f64> = data.chunks_exact(8).map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])).collect();
        let columns: Vec<&[f64]> = values.chunks(rows.max(1)).take(names.len()).collect();
        let columns: Vec<&[f64]> = if rows == 0 { vec![&[][..]; names.len()] } else { columns };
        roadrec::files::write_columns(std::path::Path::new(&path), &names, &columns).map_err(|e| PyValueError::new_err(e.to_string()))
    })
}

/// Reads a CSV file as roadrec reads it: `(names, [column bytes])`, each column little-endian
/// f64.
#[pyfunction]
fn read_csv<'py>(py: Python<'py>, path: String) -> PyResult<(Vec<String>, Vec<Bound<'py, PyBytes>>)> {
    let table =
        py.detach(move || roadrec_road::io::read_table(std::path::Path::new(&path))).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let columns = table
        .columns
        .iter()
        .map(|c| {
            let bytes: Vec<u8> = c.iter().flat_map(|v| v.to_le_bytes()).collect();
            PyBytes::new(py, &bytes)
        })
        .collect();
    Ok((table.headers, columns))
}

self_cell::self_cell!(
    /// A problem and the models its plants borrow.
    struct Built {
        owner: ProblemSpec,
        #[covariant]
        dependent: Problem,
    }
);

/// Little-endian f64 bytes as values.
fn values(bytes: &[u8]) -> Vec<f64> {
    bytes.chunks_exact(8).map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])).collect()
}

fn bytes<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyBytes> {
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    PyBytes::new(py, &raw)
}

fn failed(e: roadrec_coupling::CouplingError) -> PyErr {
    match e {
        roadrec_coupling::CouplingError::Integration(_) => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// The system `roadrec problem WORDS...` describes (`roadrec_coupling::cosim::Problem`): its
/// right-hand side, Jacobian and output map for outside integrators, and roadrec's solution.
/// Arrays cross as little-endian f64 bytes; the Python class `roadrec.Problem` wraps them.
#[pyclass(name = "Problem", module = "roadrec._roadrec")]
struct NativeProblem {
    built: Mutex<Built>,
}

impl NativeProblem {
    fn with<R>(&self, f: impl FnOnce(&mut Problem) -> R) -> R {
        let mut guard = self.built.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        guard.with_dependent_mut(|_, problem| f(problem))
    }
}

/// A solution as it crosses to Python: channel names, column bytes, statistics (JSON text),
/// wall time (s).
type Solution<'py> = (Vec<String>, Vec<Bound<'py, PyBytes>>, String, f64);

#[pymethods]
impl NativeProblem {
    /// Builds the problem from the words of `roadrec problem` (tables provided in memory are
    /// read, then forgotten), with the GIL released (the static start is a solve).
    #[new]
    fn new(py: Python<'_>, words: Vec<String>) -> PyResult<Self> {
        let built = py.detach(move || {
            let spec = roadrec::cli::problem_spec(&words);
            roadrec_road::io::withdraw_all();
            let spec = spec.map_err(|e| error(e.kind, e.message))?;
            Built::try_new(spec, |spec| spec.problem()).map_err(|e| error(e.kind, e.message))
        })?;
        Ok(NativeProblem { built: Mutex::new(built) })
    }

    /// The description `roadrec problem --json` prints, as JSON text.
    fn describe(&self) -> String {
        let mut guard = self.built.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        guard.with_dependent_mut(|spec, problem| roadrec::cli::describe_problem(spec, problem).to_string())
    }

    /// The absolute tolerance per state for `atol` and the velocity scale (1/s).
    fn absolute_tolerances<'py>(&self, py: Python<'py>, atol: f64, velocity_atol_scale_per_s: f64) -> Bound<'py, PyBytes> {
        let config = SolverConfig { atol, velocity_atol_scale_per_s, ..SolverConfig::default() };
        bytes(py, &self.with(|p| p.absolute_tolerances(&config)))
    }

    /// `f(t, y)`.
    fn rhs<'py>(&self, py: Python<'py>, t: f64, y: &[u8]) -> PyResult<Bound<'py, PyBytes>> {
        let y = values(y);
        let mut dy = vec![0.0; y.len()];
        self.with(|p| p.rhs(t, &y, &mut dy)).map_err(failed)?;
        Ok(bytes(py, &dy))
    }

    /// `df/dy` at `(t, y)`, column-major.
    fn jacobian<'py>(&self, py: Python<'py>, t: f64, y: &[u8]) -> PyResult<Bound<'py, PyBytes>> {
        let y = values(y);
        let mut jacobian = vec![0.0; y.len() * y.len()];
        self.with(|p| p.jacobian(t, &y, &mut jacobian)).map_err(failed)?;
        Ok(bytes(py, &jacobian))
    }

    /// The records at times `t` of the states `y` (one state after another, row-major):
    /// channel after channel, each one value per time.
    fn outputs<'py>(&self, py: Python<'py>, t: Vec<f64>, y: &[u8]) -> PyResult<Bound<'py, PyBytes>> {
        let y = values(y);
        let result = self.with(|p| {
            let (n, width) = (p.states(), p.width());
            if y.len() != n * t.len() {
                return Err(roadrec_coupling::CouplingError::ProblemSize { what: "y", found: y.len(), expected: n * t.len() });
            }
            let mut row = vec![0.0; width];
            let mut columns = vec![0.0; width * t.len()];
            for (k, (&tk, yk)) in t.iter().zip(y.chunks_exact(n.max(1))).enumerate() {
                p.output(tk, yk, &mut row)?;
                for (c, v) in row.iter().enumerate() {
                    columns[c * t.len() + k] = *v;
                }
            }
            Ok(columns)
        });
        Ok(bytes(py, &result.map_err(failed)?))
    }

    /// `(rhs evaluations, Jacobians, rhs evaluations inside Jacobians)` since the last reset.
    fn counts(&self) -> (usize, usize, usize) {
        let c = self.with(|p| p.counts());
        (c.rhs_evaluations, c.jacobian_evaluations, c.rhs_evaluations_in_jacobians)
    }

    /// Forgets the counts.
    fn reset_counts(&self) {
        self.with(|p| p.reset_counts());
    }

    /// roadrec's solution at these settings, the GIL released: `(channels, [column bytes],
    /// statistics JSON text, wall time s)`, `time_s` first.
    #[allow(clippy::too_many_arguments)]
    fn solve<'py>(
        &self,
        py: Python<'py>,
        method: &str,
        rtol: f64,
        atol: f64,
        velocity_atol_scale_per_s: f64,
        free_steps: bool,
        max_steps: usize,
    ) -> PyResult<Solution<'py>> {
        let method = Method::parse(method)
            .ok_or_else(|| PyValueError::new_err(format!("method {method}: choose bdf, esdirk34, tr-bdf2 or radau")))?;
        if method == Method::Radau && free_steps {
            return Err(PyValueError::new_err("free_steps: radau steps the sample intervals themselves; use method='bdf' to step freely"));
        }
        let config = SolverConfig {
            method,
            rtol,
            atol,
            velocity_atol_scale_per_s,
            max_steps,
            stop_at_samples: !free_steps,
            // radau at its fixed steps per sample (the problem's reference integrators are
            // error-controlled; this one is the fixed-step baseline)
            radau_error_control: false,
            ..SolverConfig::default()
        };
        let run = py.detach(|| self.with(|p| p.solve(&config, &mut |_| {}))).map_err(failed)?;
        let mut names = vec!["time_s".to_string()];
        names.extend(run.channels.iter().cloned());
        let mut columns = vec![bytes(py, &run.time_s)];
        columns.extend((0..run.width()).map(|k| bytes(py, &run.column(k))));
        let statistics = serde_json::to_string(&run.statistics).unwrap_or_default();
        Ok((names, columns, statistics, run.wall_time_s))
    }
}

/// Keeps the table a command writes to `path` on this thread in memory: `only` (no file is
/// written) or not (the file is written as well). Its values equal the file's bit for bit.
#[pyfunction]
fn capture(path: &str, only: bool) {
    let mode = if only { roadrec_road::io::capture::Capture::Only } else { roadrec_road::io::capture::Capture::Tee };
    roadrec_road::io::capture::capture(path, mode);
}

/// The table written to a captured `path`, taken out: `(names, [column bytes])`, or `None`.
#[pyfunction]
fn take_captured<'py>(py: Python<'py>, path: &str) -> Option<(Vec<String>, Vec<Bound<'py, PyBytes>>)> {
    let (names, columns) = roadrec_road::io::capture::take_captured(path)?;
    Some((names, columns.iter().map(|c| bytes(py, c)).collect()))
}

/// Forgets the captured paths and tables of this thread.
#[pyfunction]
fn release_captures() {
    roadrec_road::io::capture::release_captures();
}

/// The native module.
#[pymodule]
fn _roadrec(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_cases, m)?)?;
    m.add_function(wrap_pyfunction!(run_case, m)?)?;
    m.add_function(wrap_pyfunction!(write_csv, m)?)?;
    m.add_function(wrap_pyfunction!(provide, m)?)?;
    m.add_function(wrap_pyfunction!(read_csv, m)?)?;
    m.add_function(wrap_pyfunction!(capture, m)?)?;
    m.add_function(wrap_pyfunction!(take_captured, m)?)?;
    m.add_function(wrap_pyfunction!(release_captures, m)?)?;
    m.add_class::<NativeProblem>()?;
    Ok(())
}
