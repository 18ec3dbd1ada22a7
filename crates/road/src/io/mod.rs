//! Road file readers and writers.
//!
//! | format | reader | notes |
//! |---|---|---|
//! | road CSV `time_s,distance_m,elevation_m`, `distance_m,elevation_m`, `time_s,elevation_m` | [`read_road_csv`] | the last needs a speed |
//! | two-column text (distance, elevation), whitespace or comma separated, `#` comments | [`text::read_two_column`] | the real profile in `data/roads/` |
//! | ERD (UMTRI RoadRuf / ProVAL), text data | [`erd::read_erd`] | binary `.bin` data is rejected |
//! | OpenCRG, LRFI / LDFI text and KRBI / KDBI binary | [`crg::read_crg`] | a long section by lateral offset |
//!
//! [`import`] picks the reader from the file's content.

pub mod capture;
pub mod crg;
pub mod erd;
pub mod numbers;
pub mod stream;
pub mod table;
pub mod text;

use crate::{Profile, RoadError, TimedRoad};
use std::path::Path;
pub use stream::{RoadCsvScan, TimedRoadCsv, Tracks};
pub use table::{Rows, Table, is_provided, provide, read_table, withdraw_all};

/// A road read from a file: the profile, and the time column when the file had one.
#[derive(Debug, Clone)]
pub struct RoadFile {
    /// The profile in distance.
    pub profile: Profile,
    /// Time of each sample, s, when the file gave it.
    pub time_s: Option<Vec<f64>>,
    /// The table read, for line numbers in later checks.
    pub table: Table,
}

impl RoadFile {
    /// The sample interval of the time column, checked uniform within `relative_tolerance`.
    ///
    /// # Errors
    /// No time column; time not uniform (naming the line).
    pub fn uniform_time_step_s(&self, relative_tolerance: f64) -> Result<f64, RoadError> {
        let time = self.time_s.as_deref().ok_or_else(|| RoadError::file(&self.table.path, Some(1), "no time_s column"))?;
        self.table.check_uniform("time_s", time, relative_tolerance)
    }
}

/// Reads a road CSV in any of its three forms. `speed_mps` is required for `time_s,elevation_m`.
///
/// # Errors
/// Unreadable file, missing columns, non-numeric or non-finite cells, distance or time not
/// strictly increasing, a time-only file without a speed; each names the file and line.
pub fn read_road_csv(path: &Path, speed_mps: Option<f64>) -> Result<RoadFile, RoadError> {
    let table = read_table(path)?;
    let name = path.display().to_string();
    // a recovered CSV (`roadrec recover`) carries its elevation as road_m
    let elevation = table.column("elevation_m").or_else(|| table.column("road_m")).ok_or_else(|| {
        RoadError::file(&name, Some(1), format!("no elevation_m (or recovered road_m) column (found: {}): a road CSV has time_s,distance_m,elevation_m, distance_m,elevation_m or time_s,elevation_m", table.headers.join(",")))
    })?;
    let time = table.column("time_s");
    let distance = match (table.column("distance_m"), time) {
        (Some(d), _) => d.to_vec(),
        (None, Some(t)) => {
            let speed =
                speed_mps.ok_or_else(|| RoadError::file(&name, Some(1), "the file has time_s but no distance_m: give --speed-mps"))?;
            crate::check_positive("speed_mps", speed)?;
            t.iter().map(|v| (v - t[0]) * speed).collect()
        }
        (None, None) => {
            return Err(RoadError::file(&name, Some(1), "no distance_m or time_s column: a road CSV has time_s,distance_m,elevation_m"));
        }
    };
    if let Some(t) = time {
        table.check_strictly_increasing("time_s", t)?;
    }
    table.check_strictly_increasing("distance_m", &distance)?;
    let profile = Profile::new(distance, elevation.to_vec()).map_err(|e| RoadError::file(&name, None, e.to_string()))?;
    check_plausible(&profile, &name, |sample| Some(sample + 2))?;
    let time_s = time.map(|t| t.to_vec());
    Ok(RoadFile { profile, time_s, table })
}

/// Writes a road CSV `time_s,distance_m,elevation_m` atomically (temporary file, then rename).
///
/// # Errors
/// I/O failures.
pub fn write_road_csv(path: &Path, road: &TimedRoad) -> Result<(), RoadError> {
    let headers = ["time_s", "distance_m", "elevation_m"].map(String::from);
    let mut out = CsvWriter::create(path, &headers)?;
    for ((t, d), z) in road.time_s.iter().zip(&road.distance_m).zip(&road.elevation_m) {
        out.row(&[*t, *d, *z])?;
    }
    out.finish()
}

/// A numeric CSV written row by row into a temporary file beside its path and renamed onto it
/// by [`CsvWriter::finish`]: a failure, or a writer dropped unfinished, leaves no half-written
/// output. Numbers as every roadrec file has them: `time_s` and `distance_m` fixed to 9
/// decimals (1 ns, 1 nm), every other column to 13 significant digits (`1.234567890123e-3`).
pub struct CsvWriter {
    name: String,
    path: std::path::PathBuf,
    /// The temporary file; `None` for a table kept in memory only ([`capture::Capture::Only`]).
    out: Option<std::io::BufWriter<tempfile::NamedTempFile>>,
    /// Headers and columns kept for a captured path ([`capture`]).
    kept: Option<capture::Captured>,
    fixed: Vec<bool>,
    line: Vec<u8>,
}

impl CsvWriter {
    /// Creates the temporary file and writes the header row.
    ///
    /// # Errors
    /// Two headers of one name; the directory is not writable.
    pub fn create(path: &Path, headers: &[String]) -> Result<Self, RoadError> {
        use std::io::Write;
        let name = path.display().to_string();
        // a channel is read by name: two of one name would leave the second unreachable
        if let Some((k, h)) = headers.iter().enumerate().find(|(k, h)| headers[..*k].contains(h)) {
            return Err(RoadError::file(
                &name,
                None,
                format!(
                    "column {} repeats the name '{h}': every column needs its own name (rename the link, sensor or element it comes from)",
                    k + 1
                ),
            ));
        }
        let mode = capture::mode(&name);
        let kept = mode.map(|_| (headers.to_vec(), vec![Vec::new(); headers.len()]));
        let out = if mode == Some(capture::Capture::Only) {
            None
        } else {
            let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            let tmp = tempfile::NamedTempFile::new_in(dir).map_err(|e| RoadError::file(&name, None, format!("cannot write: {e}")))?;
            let mut out = std::io::BufWriter::with_capacity(1 << 16, tmp);
            writeln!(out, "{}", headers.join(",")).map_err(|e| RoadError::file(&name, None, format!("cannot write: {e}")))?;
            Some(out)
        };
        let fixed = headers.iter().map(|h| h == "time_s" || h == "distance_m").collect();
        Ok(CsvWriter { name, path: path.to_path_buf(), out, kept, fixed, line: Vec::with_capacity(256) })
    }

    /// Writes one row, a value per header.
    ///
    /// # Errors
    /// A row of the wrong width; I/O failures.
    pub fn row(&mut self, values: &[f64]) -> Result<(), RoadError> {
        use std::io::Write;
        if values.len() != self.fixed.len() {
            return Err(RoadError::file(&self.name, None, format!("a row of {} values under {} headers", values.len(), self.fixed.len())));
        }
        if let Some((_, columns)) = &mut self.kept {
            for ((column, v), fixed) in columns.iter_mut().zip(values).zip(&self.fixed) {
                column.push(if *fixed { numbers::round_fixed9(*v) } else { numbers::round_scientific(*v) });
            }
        }
        let Some(out) = &mut self.out else { return Ok(()) };
        self.line.clear();
        for (i, (v, fixed)) in values.iter().zip(&self.fixed).enumerate() {
            if i > 0 {
                self.line.push(b',');
            }
            if *fixed { numbers::write_fixed9(&mut self.line, *v) } else { numbers::write_scientific(&mut self.line, *v) }
        }
        self.line.push(b'\n');
        out.write_all(&self.line).map_err(|e| RoadError::file(&self.name, None, format!("cannot write: {e}")))
    }

    /// Flushes and renames the file onto its path.
    ///
    /// # Errors
    /// I/O failures.
    pub fn finish(self) -> Result<(), RoadError> {
        let path = self.path.clone();
        self.finish_as(&path)
    }

    /// Flushes the rows written so far and renames the file to `path` instead (in the same
    /// directory: an incomplete run's rows kept under a name that says so).
    ///
    /// # Errors
    /// I/O failures.
    pub fn finish_as(self, path: &Path) -> Result<(), RoadError> {
        let fail = |e: std::io::Error| RoadError::file(&self.name, None, format!("cannot write: {e}"));
        if let Some(out) = self.out {
            let tmp = out.into_inner().map_err(|e| fail(e.into_error()))?;
            readable(&tmp).map_err(fail)?;
            tmp.persist(path).map_err(|e| fail(e.error))?;
        }
        if let Some(kept) = self.kept {
            capture::finished(path.display().to_string(), kept);
        }
        Ok(())
    }
}

/// Gives a temporary file the permissions of an ordinary output (owner read-write, others
/// read; a temporary file is created owner-only).
fn readable(tmp: &tempfile::NamedTempFile) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    #[cfg(not(unix))]
    let _ = tmp;
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so a
/// failure never leaves a half-written file.
///
/// # Errors
/// I/O failures, naming the path.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RoadError> {
    use std::io::Write;
    let name = path.display().to_string();
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let fail = |e: std::io::Error| RoadError::file(&name, None, format!("cannot write: {e}"));
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(fail)?;
    tmp.write_all(bytes).map_err(fail)?;
    readable(&tmp).map_err(fail)?;
    tmp.persist(path).map_err(|e| fail(e.error))?;
    Ok(())
}

/// Which reader a file needs, from its content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// OpenCRG.
    Crg,
    /// ERD.
    Erd,
    /// CSV with a header row.
    RoadCsv,
    /// Two numeric columns.
    TwoColumn,
}

/// Detects the format from the first bytes of the file.
///
/// # Errors
/// Unreadable or empty file.
pub fn detect(path: &Path) -> Result<Format, RoadError> {
    if table::is_provided(path) {
        return Ok(Format::RoadCsv);
    }
    let name = path.display().to_string();
    // the first 4096 bytes only: a road of an hour is 90 MB
    let mut bytes = Vec::with_capacity(4096);
    std::fs::File::open(path)
        .and_then(|f| std::io::Read::read_to_end(&mut std::io::Read::take(f, 4096), &mut bytes))
        .map_err(|e| RoadError::file(&name, None, format!("cannot read: {e}")))?;
    let head = String::from_utf8_lossy(&bytes).to_string();
    let first = head.lines().map(str::trim).find(|l| !l.is_empty()).ok_or_else(|| RoadError::file(&name, Some(1), "the file is empty"))?;
    if head.contains("$ROAD_CRG") || first.starts_with("$CT") || first.starts_with('$') {
        Ok(Format::Crg)
    } else if first.to_ascii_uppercase().starts_with("ERDFILE") {
        Ok(Format::Erd)
    } else if first.chars().any(|c| c.is_ascii_alphabetic() && c != 'e' && c != 'E') {
        Ok(Format::RoadCsv)
    } else {
        Ok(Format::TwoColumn)
    }
}

/// Options of [`import`].
#[derive(Debug, Clone, Default)]
pub struct ImportOptions {
    /// Speed for time-only CSV files, m/s.
    pub speed_mps: Option<f64>,
    /// Lateral offset of the OpenCRG long section, m (default 0, the reference line).
    pub lateral_m: Option<f64>,
    /// ERD channel, 1-based (default 1).
    pub channel: Option<usize>,
}

/// Reads any supported road file.
///
/// # Errors
/// As the chosen reader; a profile that [`check_plausible`] refuses.
pub fn import(path: &Path, options: &ImportOptions) -> Result<Profile, RoadError> {
    let profile = match detect(path)? {
        Format::Crg => crg::read_crg(path, options.lateral_m.unwrap_or(0.0))?,
        Format::Erd => erd::read_erd(path, options.channel.unwrap_or(1))?,
        Format::RoadCsv => return Ok(read_road_csv(path, options.speed_mps)?.profile),
        Format::TwoColumn => text::read_two_column(path)?,
    };
    check_plausible(&profile, &path.display().to_string(), |_| None)?;
    Ok(profile)
}

/// Largest elevation a road file may hold, m: beyond any road on earth (and a profile in
/// millimetres read as metres, or a typo, lands above it).
pub const MAX_ELEVATION_M: f64 = 1e4;

/// Largest ratio of one distance step to the median step: a longer gap is a typo or a missing
/// section, which linear interpolation would silently bridge with a straight line.
pub const MAX_STEP_RATIO: f64 = 1000.0;

/// Checks that a profile read from a file is a road: elevations within [`MAX_ELEVATION_M`] and
/// no distance step above [`MAX_STEP_RATIO`] times the median. `line` maps a sample to its
/// line in the file when the reader knows it.
///
/// # Errors
/// The first sample that breaks a rule, with the fix.
pub fn check_plausible(profile: &Profile, name: &str, line: impl Fn(usize) -> Option<usize>) -> Result<(), RoadError> {
    let at = |sample: usize| match line(sample) {
        Some(line) => (Some(line), String::new()),
        None => (None, format!("sample {} (distance {:?} m): ", sample + 1, profile.distance_m[sample])),
    };
    if let Some(sample) = profile.elevation_m.iter().position(|z| z.abs() > MAX_ELEVATION_M) {
        let (line, place) = at(sample);
        return Err(RoadError::file(
            name,
            line,
            format!(
                "{place}elevation {:?} m is beyond any road (|z| <= {MAX_ELEVATION_M} m): a typo, or a column in other units",
                profile.elevation_m[sample]
            ),
        ));
    }
    let steps: Vec<f64> = profile.distance_m.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = steps.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    if let Some(k) = steps.iter().position(|&step| step > MAX_STEP_RATIO * median) {
        let (line, place) = at(k + 1);
        return Err(RoadError::file(
            name,
            line,
            format!(
                "{place}distance jumps from {:?} to {:?} m, more than {MAX_STEP_RATIO} times the median step {median:?} m: a typo or a missing section; fill the gap or split the file there",
                profile.distance_m[k],
                profile.distance_m[k + 1]
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csv(text: &str) -> Result<RoadFile, RoadError> {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("road.csv");
        std::fs::write(&path, text).expect("write");
        read_road_csv(&path, None)
    }

    #[test]
    fn a_road_file_beyond_any_road_names_its_line() {
        assert!(csv("distance_m,elevation_m\n0,0.01\n1,0.02\n2,-0.01\n").is_ok());
        let high = csv("distance_m,elevation_m\n0,0.01\n1,12000\n2,-0.01\n").unwrap_err().to_string();
        assert!(high.contains("line 3") && high.contains("beyond any road"), "{high}");
        // one step of 5000 m among steps of 1 m: a typo, not a road
        let gap = csv("distance_m,elevation_m\n0,0\n1,0\n2,0\n5002,0\n5003,0\n").unwrap_err().to_string();
        assert!(gap.contains("line 5") && gap.contains("jumps from 2.0 to 5002.0"), "{gap}");
        // steps that vary by 100x (a speed from 0.3 to 30 m/s) are a road
        assert!(csv("distance_m,elevation_m\n0,0\n0.01,0\n0.02,0\n1.02,0\n2.02,0\n").is_ok());
    }

    #[test]
    fn profiles_from_other_readers_name_the_sample() {
        let p = Profile::new(vec![0.0, 1.0, 2.0, 1e6], vec![0.0; 4]).unwrap();
        let e = check_plausible(&p, "x.txt", |_| None).unwrap_err().to_string();
        assert!(e.contains("sample 4 (distance 1000000.0 m)"), "{e}");
    }
}
