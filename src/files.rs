//! Acceleration and output CSV files.

use roadrec_road::RoadError;
use roadrec_road::io::{CsvWriter, Rows};
use roadrec_signal::Record;
use std::path::Path;

/// Relative tolerance on the sample interval of a recording (time stamps printed to 1 us at
/// 512 Hz vary by 5e-4 of an interval).
pub const RATE_TOLERANCE: f64 = 1e-3;

/// A uniformly sampled recording of named channels: the same [`Record`] an integrator run
/// holds (it derefs to it), with the rate and the drive.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The samples of the channels asked for, in that order.
    pub record: Record,
    /// Sample rate, Hz.
    pub rate_hz: f64,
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
/// Intervals whose mean gives a recording's sample interval (all of them in a shorter one):
/// enough to average out time stamps printed to 1 us (5e-4 of an interval at 512 Hz) to 1e-7,
/// few enough to know the rate before the rest of a long file is read.
pub const RATE_WINDOW: usize = 4096;

/// Largest acceleration a recording may hold, m/s^2 (about 1000 g): beyond the range of any
/// accelerometer on a vehicle, so a larger value is a typo or a column in other units (mm/s^2).
pub const MAX_ACCELERATION_MPS2: f64 = 1e4;

/// One sample of a [`RecordingStream`].
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    /// Time, s.
    pub time_s: f64,
    /// The channels asked for, in that order.
    pub channels: &'a [f64],
    /// Distance along the road, m, when the file has `distance_m` (as recorded) or `speed_mps`
    /// (integrated from 0 by the trapezoidal rule).
    pub distance_m: Option<f64>,
    /// Speed, m/s (as recorded, or by central differences of `distance_m`).
    pub speed_mps: Option<f64>,
}

/// Which drive channel a recording has.
#[derive(Debug, Clone, Copy, PartialEq)]
enum DriveChannel {
    None,
    Speed,
    Distance,
}

/// A recording read sample by sample, checked as it goes: `time_s` strictly increasing and
/// uniform within [`RATE_TOLERANCE`] of the mean of its first [`RATE_WINDOW`] intervals (read
/// ahead, so the rate is known before the first sample), and the speed positive, at most
/// [`MAX_SPEED_MPS`] and changing by at most [`MAX_SPEED_CHANGE_MPS2`] (a stop carries no road
/// under the wheels and is refused). Memory does not grow with the file.
pub struct RecordingStream {
    rows: Rows,
    /// The channels asked for.
    pub channels: Vec<String>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    step_s: f64,
    drive: DriveChannel,
    /// Rows read ahead: line, `[time, channels.., drive]`.
    ahead: std::collections::VecDeque<(usize, Vec<f64>)>,
    /// Spare row buffers.
    spare: Vec<Vec<f64>>,
    /// The last row read from the file: line, time.
    last_read: Option<(usize, f64)>,
    /// The last sample given: time, speed, distance.
    previous: Option<(f64, f64, f64)>,
    current: Vec<f64>,
}

impl RecordingStream {
    /// Opens `path` (`time_s`, the named channels, and `speed_mps` or `distance_m` when the file
    /// has one; other columns are not read) and reads ahead to fix the rate.
    ///
    /// # Errors
    /// Missing file or columns, non-numeric or non-finite cells, time not strictly increasing or
    /// not uniform, fewer than 2 samples; each names the file and line.
    pub fn open(path: &Path, channels: &[String]) -> Result<Self, RoadError> {
        let mut rows = Rows::open(path)?;
        let name = path.display().to_string();
        let headers = rows.headers().to_vec();
        let find = |h: &str| headers.iter().position(|x| x == h);
        let time = find("time_s").ok_or_else(|| RoadError::File {
            path: name.clone(),
            line: Some(1),
            message: format!("no time_s column (found: {})", headers.join(",")),
        })?;
        let mut selected = vec![time];
        for channel in channels {
            selected.push(find(channel).ok_or_else(|| RoadError::File {
                path: name.clone(),
                line: Some(1),
                message: format!("no {channel} column: this model needs time_s,{} (found: {})", channels.join(","), headers.join(",")),
            })?);
        }
        let drive = match (find("speed_mps"), find("distance_m")) {
            (Some(i), _) => {
                selected.push(i);
                DriveChannel::Speed
            }
            (None, Some(i)) => {
                selected.push(i);
                DriveChannel::Distance
            }
            (None, None) => DriveChannel::None,
        };
        rows.select(&selected);
        let mut stream = RecordingStream {
            rows,
            channels: channels.to_vec(),
            rate_hz: f64::NAN,
            step_s: f64::NAN,
            drive,
            ahead: Default::default(),
            spare: Vec::new(),
            last_read: None,
            previous: None,
            current: vec![0.0; channels.len()],
        };
        while stream.ahead.len() <= RATE_WINDOW && stream.read_row()? {}
        let first = stream.ahead.front().map(|(line, row)| (*line, row[0]));
        let (line, t0) = first.unwrap_or((1, 0.0));
        if stream.ahead.len() < 2 {
            return Err(RoadError::File { path: name, line: Some(line), message: "time_s: at least 2 rows are needed".into() });
        }
        let t_last = stream.ahead.back().map_or(t0, |(_, row)| row[0]);
        stream.step_s = (t_last - t0) / (stream.ahead.len() - 1) as f64;
        stream.rate_hz = 1.0 / stream.step_s;
        for k in 1..stream.ahead.len() {
            let (line, d) = (stream.ahead[k].0, stream.ahead[k].1[0] - stream.ahead[k - 1].1[0]);
            stream.check_interval(line, d)?;
        }
        Ok(stream)
    }

    fn fail(&self, line: usize, message: String) -> RoadError {
        RoadError::File { path: self.rows.path().to_string(), line: Some(line), message }
    }

    fn check_interval(&self, line: usize, d: f64) -> Result<(), RoadError> {
        if (d - self.step_s).abs() > RATE_TOLERANCE * self.step_s {
            return Err(self.fail(
                line,
                format!(
                    "time_s is not uniformly sampled: interval {d} here, {} on average (resample the file to a uniform rate)",
                    self.step_s
                ),
            ));
        }
        Ok(())
    }

    /// Reads one row into the queue (checking its time against the last); false at the end.
    fn read_row(&mut self) -> Result<bool, RoadError> {
        let Some((line, values)) = self.rows.next_row()? else { return Ok(false) };
        let mut row = self.spare.pop().unwrap_or_default();
        row.clear();
        row.extend_from_slice(values);
        if let Some((_, t)) = self.last_read {
            if !(row[0] > t) {
                return Err(self.fail(line, format!("time_s is not strictly increasing ({t:?} then {:?})", row[0])));
            }
            if self.step_s.is_finite() {
                self.check_interval(line, row[0] - t)?;
            }
        }
        self.last_read = Some((line, row[0]));
        self.ahead.push_back((line, row));
        Ok(true)
    }

    /// The next sample, or `None` at the end.
    ///
    /// # Errors
    /// As [`RecordingStream::open`], for the rows read now.
    pub fn next_sample(&mut self) -> Result<Option<Sample<'_>>, RoadError> {
        // one row of look-ahead: speed by central differences of distance
        if self.ahead.len() < 2 {
            self.read_row()?;
        }
        let Some((line, row)) = self.ahead.pop_front() else { return Ok(None) };
        let t = row[0];
        self.current.copy_from_slice(&row[1..1 + self.channels.len()]);
        if let Some(k) = self.current.iter().position(|a| a.abs() > MAX_ACCELERATION_MPS2) {
            return Err(self.fail(
                line,
                format!(
                    "{} = {:?} m/s^2 is beyond any vehicle accelerometer (|a| <= {MAX_ACCELERATION_MPS2} m/s^2, about 1000 g): a typo, or a column in other units",
                    self.channels[k], self.current[k]
                ),
            ));
        }
        let drive = row.get(1 + self.channels.len()).copied();
        let next = self.ahead.front().map(|(l, r)| (*l, r[0], r[1 + self.channels.len()..].first().copied()));
        self.spare.push(row);
        let (speed, distance) = match (self.drive, drive) {
            (DriveChannel::Speed, Some(v)) => {
                let d = self.previous.map_or(0.0, |(tp, vp, dp)| dp + 0.5 * (v + vp) * (t - tp));
                (v, d)
            }
            (DriveChannel::Distance, Some(d)) => {
                if let Some((_, _, dp)) = self.previous {
                    if !(d > dp) {
                        return Err(self.fail(
                            line,
                            format!(
                                "distance_m does not increase ({d:?} after {dp:?}): the vehicle stops or reverses here; a stop carries no road: cut the recording at the stop"
                            ),
                        ));
                    }
                }
                let back = self.previous.map_or((t, d), |(tp, _, dp)| (tp, dp));
                let ahead = match next {
                    Some((ln, _, Some(dn))) if !(dn > d) => {
                        return Err(self.fail(
                            ln,
                            format!(
                                "distance_m does not increase ({dn:?} after {d:?}): the vehicle stops or reverses here; a stop carries no road: cut the recording at the stop"
                            ),
                        ));
                    }
                    Some((_, tn, Some(dn))) => (tn, dn),
                    _ => (t, d),
                };
                ((ahead.1 - back.1) / (ahead.0 - back.0), d)
            }
            _ => {
                self.previous = Some((t, f64::NAN, f64::NAN));
                return Ok(Some(Sample { time_s: t, channels: &self.current, distance_m: None, speed_mps: None }));
            }
        };
        if !(speed > 0.0) {
            return Err(self.fail(
                line,
                format!("speed_mps = {speed}: the speed must be positive; a stop carries no road: cut the recording at the stop"),
            ));
        }
        if speed > MAX_SPEED_MPS {
            return Err(self.fail(line, format!("speed_mps = {speed} exceeds {MAX_SPEED_MPS} m/s: is the channel in km/h? give m/s")));
        }
        if let Some((tp, vp, _)) = self.previous {
            let change = (speed - vp).abs() / (t - tp);
            if change > MAX_SPEED_CHANGE_MPS2 {
                return Err(self.fail(
                    line,
                    format!(
                        "the speed jumps from {vp} to {speed} m/s ({change:.1} m/s^2, more than {MAX_SPEED_CHANGE_MPS2}): a gap or glitch in the speed channel; fill or cut it"
                    ),
                ));
            }
        }
        self.previous = Some((t, speed, distance));
        Ok(Some(Sample { time_s: t, channels: &self.current, distance_m: Some(distance), speed_mps: Some(speed) }))
    }

    /// Whether the file has a speed or distance channel.
    pub fn has_drive(&self) -> bool {
        self.drive != DriveChannel::None
    }
}

/// Reads an acceleration CSV with `time_s` and the named channels (other columns are ignored),
/// and the drive's `speed_mps` or `distance_m` when the file has one ([`RecordingStream`]).
///
/// # Errors
/// As [`RecordingStream::open`].
pub fn read_recording(path: &Path, channels: &[String]) -> Result<Recording, RoadError> {
    let mut stream = RecordingStream::open(path, channels)?;
    let (rate_hz, drive) = (stream.rate_hz, stream.has_drive());
    let mut record = Record::with_capacity(channels.to_vec(), 0);
    let (mut distance, mut speed) = (Vec::new(), Vec::new());
    while let Some(s) = stream.next_sample()? {
        record.push(s.time_s, s.channels);
        if let (Some(d), Some(v)) = (s.distance_m, s.speed_mps) {
            distance.push(d);
            speed.push(v);
        }
    }
    let (distance_m, speed_mps) = if drive { (Some(distance), Some(speed)) } else { (None, None) };
    Ok(Recording { record, rate_hz, distance_m, speed_mps })
}

impl std::ops::Deref for Recording {
    type Target = Record;
    fn deref(&self) -> &Record {
        &self.record
    }
}

/// Writes a record as CSV, `time_s` then its channels by name, atomically ([`CsvWriter`]).
///
/// # Errors
/// The file cannot be written; two channels of one name.
pub fn write_record(path: &Path, record: &Record) -> Result<(), RoadError> {
    let mut headers = vec!["time_s".to_string()];
    headers.extend(record.channels.iter().cloned());
    let mut out = CsvWriter::create(path, &headers)?;
    let mut row = vec![0.0; headers.len()];
    for (&t, values) in record.time_s.iter().zip(record.rows()) {
        row[0] = t;
        row[1..].copy_from_slice(values);
        out.row(&row)?;
    }
    out.finish()
}

/// Writes columns under `headers` as CSV, atomically ([`CsvWriter`]).
///
/// # Errors
/// Columns of unequal length; I/O failures.
pub fn write_columns(path: &Path, headers: &[String], columns: &[&[f64]]) -> Result<(), RoadError> {
    let rows = columns.first().map(|c| c.len()).unwrap_or(0);
    if columns.iter().any(|c| c.len() != rows) || headers.len() != columns.len() {
        return Err(RoadError::InvalidProfile("output columns of unequal length".into()));
    }
    let mut out = CsvWriter::create(path, headers)?;
    let mut row = vec![0.0; columns.len()];
    for k in 0..rows {
        for (v, column) in row.iter_mut().zip(columns) {
            *v = column[k];
        }
        out.row(&row)?;
    }
    out.finish()
}
