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
    /// Distance along the road at each sample, m, when the file has `distance_m` (as recorded:
    /// an odometer reading on the road's own axis) or `speed_mps` (integrated from 0).
    pub distance_m: Option<Vec<f64>>,
    /// Speed at each sample, m/s, with `distance_m`.
    pub speed_mps: Option<Vec<f64>>,
}

/// Highest plausible road vehicle speed, m/s (360 km/h).
pub const MAX_SPEED_MPS: f64 = 100.0;
/// Largest plausible change of speed, m/s^2 (1.5 g: more is a glitch or a gap in the channel).
pub const MAX_SPEED_CHANGE_MPS2: f64 = 15.0;

/// Speed and distance of a drive from a `speed_mps` or `distance_m` column: speed positive
/// (a stop carries no road under the wheels and is refused), at most [`MAX_SPEED_MPS`], changing
/// by at most [`MAX_SPEED_CHANGE_MPS2`]; distance by the trapezoidal rule from speed, or speed by
/// central differences of distance.
/// Speed and distance per sample, m/s and m.
type Drive = (Vec<f64>, Vec<f64>);

fn drive(table: &roadrec_road::io::Table, time: &[f64]) -> Result<Option<Drive>, RoadError> {
    let fail = |row: usize, message: String| RoadError::File { path: table.path.clone(), line: Some(table.lines[row]), message };
    let n = time.len();
    let (speed, distance) = match (table.column("speed_mps"), table.column("distance_m")) {
        (Some(v), _) => {
            let mut d = vec![0.0; n];
            for k in 1..n {
                d[k] = d[k - 1] + 0.5 * (v[k] + v[k - 1]) * (time[k] - time[k - 1]);
            }
            (v.to_vec(), d)
        }
        (None, Some(d)) => {
            for k in 1..n {
                if !(d[k] > d[k - 1]) {
                    return Err(fail(
                        k,
                        format!(
                            "distance_m does not increase ({} after {}): the vehicle stops or reverses here; a stop carries no road: cut the recording at the stop",
                            d[k],
                            d[k - 1]
                        ),
                    ));
                }
            }
            let v: Vec<f64> = (0..n)
                .map(|k| {
                    let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
                    (d[b] - d[a]) / (time[b] - time[a])
                })
                .collect();
            (v, d.to_vec())
        }
        (None, None) => return Ok(None),
    };
    for k in 0..n {
        if !(speed[k] > 0.0) {
            return Err(fail(
                k,
                format!("speed_mps = {}: the speed must be positive; a stop carries no road: cut the recording at the stop", speed[k]),
            ));
        }
        if speed[k] > MAX_SPEED_MPS {
            return Err(fail(k, format!("speed_mps = {} exceeds {MAX_SPEED_MPS} m/s: is the channel in km/h? give m/s", speed[k])));
        }
        if k > 0 {
            let change = (speed[k] - speed[k - 1]).abs() / (time[k] - time[k - 1]);
            if change > MAX_SPEED_CHANGE_MPS2 {
                return Err(fail(
                    k,
                    format!(
                        "the speed jumps from {} to {} m/s ({change:.1} m/s^2, more than {MAX_SPEED_CHANGE_MPS2}): a gap or glitch in the speed channel; fill or cut it",
                        speed[k - 1],
                        speed[k]
                    ),
                ));
            }
        }
    }
    Ok(Some((speed, distance)))
}

/// Reads an acceleration CSV with `time_s` and the named channels (other columns are ignored),
/// and the drive's `speed_mps` or `distance_m` when the file has one.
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
    let drive = drive(&table, time)?;
    let (speed_mps, distance_m) = match drive {
        Some((v, d)) => (Some(v), Some(d)),
        None => (None, None),
    };
    Ok(Recording { time_s: time.to_vec(), rate_hz: 1.0 / step, data, channels: channels.to_vec(), distance_m, speed_mps })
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
