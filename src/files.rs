//! Acceleration and output CSV files.

use roadrec_road::RoadError;
use roadrec_road::io::{read_table, write_atomic};
use std::path::Path;

/// Relative tolerance on the sample interval of a recording (time stamps printed to 1 us at
/// 512 Hz vary by 5e-4 of an interval).
pub const RATE_TOLERANCE: f64 = 1e-3;

/// A uniformly sampled recording of named channels.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Time of each sample, s.
    pub time_s: Vec<f64>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Channels, row-major `samples x channels`, in the order asked for.
    pub data: Vec<f64>,
    /// Channel names.
    pub channels: Vec<String>,
}

/// Reads an acceleration CSV with `time_s` and the named channels (other columns are ignored).
///
/// # Errors
/// Missing file or columns, non-numeric or non-finite cells, time not strictly increasing or
/// not uniform, fewer than 2 samples; each names the file and line.
pub fn read_recording(path: &Path, channels: &[String]) -> Result<Recording, RoadError> {
    let table = read_table(path)?;
    let name = path.display().to_string();
    let time = table.column("time_s").ok_or_else(|| RoadError::File {
        path: name.clone(),
        line: Some(1),
        message: format!("no time_s column (found: {})", table.headers.join(",")),
    })?;
    let mut columns = Vec::with_capacity(channels.len());
    for channel in channels {
        let column = table.column(channel).ok_or_else(|| RoadError::File {
            path: name.clone(),
            line: Some(1),
            message: format!("no {channel} column: this model needs time_s,{} (found: {})", channels.join(","), table.headers.join(",")),
        })?;
        columns.push(column);
    }
    let step = table.check_uniform("time_s", time, RATE_TOLERANCE)?;
    let samples = time.len();
    let mut data = Vec::with_capacity(samples * channels.len());
    for k in 0..samples {
        for column in &columns {
            data.push(column[k]);
        }
    }
    Ok(Recording { time_s: time.to_vec(), rate_hz: 1.0 / step, data, channels: channels.to_vec() })
}

/// Writes columns under `headers` as CSV, atomically.
///
/// # Errors
/// Columns of unequal length; I/O failures.
pub fn write_columns(path: &Path, headers: &[String], columns: &[&[f64]]) -> Result<(), RoadError> {
    let rows = columns.first().map(|c| c.len()).unwrap_or(0);
    if columns.iter().any(|c| c.len() != rows) || headers.len() != columns.len() {
        return Err(RoadError::InvalidProfile("output columns of unequal length".into()));
    }
    let mut out = String::with_capacity(rows * columns.len() * 22 + 64);
    out.push_str(&headers.join(","));
    out.push('\n');
    for k in 0..rows {
        for (i, column) in columns.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            let v = column[k];
            if i == 0 && headers[0] == "time_s" { out.push_str(&format!("{v:.9}")) } else { out.push_str(&format!("{v:.12e}")) }
        }
        out.push('\n');
    }
    write_atomic(path, out.as_bytes())
}
