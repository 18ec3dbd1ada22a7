//! The native half of the `roadrec` Python package: the command line run in-process with the
//! GIL released, the sweep's cases, input tables provided in memory and output CSV columns read
//! back, both moved as little-endian f64 bytes (numpy reads and writes them without a copy per
//! element). The Python half (`python/roadrec`) turns
//! keyword arguments into command lines and files into dicts of numpy arrays.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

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

/// The native module.
#[pymodule]
fn _roadrec(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_cases, m)?)?;
    m.add_function(wrap_pyfunction!(run_case, m)?)?;
    m.add_function(wrap_pyfunction!(write_csv, m)?)?;
    m.add_function(wrap_pyfunction!(provide, m)?)?;
    m.add_function(wrap_pyfunction!(read_csv, m)?)?;
    Ok(())
}
