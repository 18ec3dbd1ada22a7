//! ASAM OpenCRG road surfaces: one long section as a longitudinal profile.
//!
//! Read: the `$ROAD_CRG` block (`REFERENCE_LINE_START_U`, `_END_U`, `_INCREMENT`,
//! `LONG_SECTION_V_RIGHT`, `_LEFT`, `_INCREMENT`, `REFERENCE_LINE_START_Z`, any case), the
//! `$KD_DEFINITION` block (`#:LRFI | LDFI | KRBI | KDBI`, one `D:` line per channel, a `U:` line
//! with start and increment of u), then the data after the `$$$$` separator line: text records
//! of 80 bytes with 8 x 10 (LRFI) or 4 x 20 (LDFI) character numbers, each u row starting a new
//! record, `*` placeholders for NaN; or big-endian IEEE binary, 4 (KRBI) or 8 (KDBI) bytes, rows
//! packed back to back and the last 80-byte record padded.
//!
//! Channels: `reference line slope` (m/m; row `r` holds over `(u_{r-1}, u_r]`, row 0 unused)
//! is integrated along u and added to
//! every section; `reference line banking` (m/m) adds `b v`; `reference line phi` (heading) only
//! bends the path in x-y and is ignored for elevation. A long section named `at v = X` sits at
//! `v = X`; unnamed sections `long section N` at `v_right + (N - 1) v_increment`, with `v_right`
//! defaulting to a grid centred on the reference line. The profile at lateral offset `v`
//! interpolates linearly between the two nearest sections; u is the distance (arc length along
//! the reference line; for a curved reference line an offset section's own path is longer by
//! the factor `1 - v kappa`, which is not applied).
//!
//! `$ROAD_CRG_FILE` references are followed (the name joined from its lines, a leading `$NAME`
//! from the environment; a relative name from the current directory, as OpenCRG says, then
//! beside the referencing file), the referencing file's other blocks ignored.
//!
//! Rejected, with a message: a reference to a file that is not there, an offset outside the grid, NaN (off-road) samples on the chosen section, a truncated data
//! block. Ignored: `$ROAD_CRG_OPTS`, `$ROAD_CRG_MODS`, geodetic and x-y data.

use crate::{Profile, RoadError};
use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq)]
enum DataFormat {
    Lrfi,
    Ldfi,
    Krbi,
    Kdbi,
}

#[derive(Debug, Clone, PartialEq)]
enum Channel {
    Slope,
    Banking,
    Other,
    Section(Option<f64>),
}

/// Reads the long section at lateral offset `lateral_m` (m, left positive) of an OpenCRG file.
///
/// # Errors
/// See the module documentation.
pub fn read_crg(path: &Path, lateral_m: f64) -> Result<Profile, RoadError> {
    read_crg_surface(path)?.long_section(lateral_m)
}

/// Reads the whole surface of an OpenCRG file.
///
/// # Errors
/// See the module documentation.
pub fn read_crg_surface(path: &Path) -> Result<CrgSurface, RoadError> {
    read_surface(path, 0)
}

/// References followed from one file at most (a chain longer than this is a loop).
const MAX_REFERENCES: usize = 8;

/// The file a `$ROAD_CRG_FILE` block names (`lines` its header lines after the block's own):
/// the lines up to the next block, comments (`*`, `%`) and what follows `!` left out, trimmed
/// and joined (a name may be split over lines), a leading `$NAME` replaced by that environment
/// variable. `None` where it names nothing.
fn reference_name(lines: &[(usize, String)]) -> Result<Option<String>, String> {
    let mut name = String::new();
    for (_, raw) in lines {
        if raw.starts_with('$') {
            break;
        }
        if raw.starts_with('*') || raw.starts_with('%') {
            continue;
        }
        name.push_str(raw.split('!').next().unwrap_or("").trim());
    }
    if let Some(rest) = name.strip_prefix('$') {
        let (variable, tail) = rest.split_at(rest.find(['/', '\\']).unwrap_or(rest.len()));
        let value = std::env::var(variable)
            .map_err(|_| format!("the reference '{name}' starts with ${variable}, which is not set in the environment"))?;
        name = format!("{value}{tail}");
    }
    Ok(Some(name).filter(|n| !n.is_empty()))
}

fn read_surface(path: &Path, depth: usize) -> Result<CrgSurface, RoadError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| RoadError::file(&name, None, format!("cannot read: {e}")))?;
    let err = |line: Option<usize>, msg: String| RoadError::file(&name, line, msg);
    // Header: text lines up to the $$$$ separator.
    let mut offset = 0;
    let mut header_lines: Vec<(usize, String)> = Vec::new();
    let mut data_start = None;
    let mut line_number = 0;
    while offset < bytes.len() {
        let end = bytes[offset..].iter().position(|&b| b == b'\n').map(|p| offset + p).unwrap_or(bytes.len());
        line_number += 1;
        let line = String::from_utf8_lossy(&bytes[offset..end]).trim_end_matches('\r').to_string();
        offset = end + 1;
        if line.starts_with("$$$$") {
            data_start = Some((offset.min(bytes.len()), line_number));
            break;
        }
        header_lines.push((line_number, line));
    }
    // a reference to the file that holds the data: read that one (OpenCRG: a relative name is
    // relative to the reader's current directory; beside this file is tried next)
    if let Some(at) = header_lines.iter().position(|(_, l)| l.trim_start().to_ascii_uppercase().starts_with("$ROAD_CRG_FILE")) {
        let line = Some(header_lines[at].0);
        let referenced = reference_name(&header_lines[at + 1..])
            .map_err(|m| err(line, m))?
            .ok_or_else(|| err(line, "the $ROAD_CRG_FILE block names no file".into()))?;
        if depth >= MAX_REFERENCES {
            return Err(err(
                line,
                format!("more than {MAX_REFERENCES} $ROAD_CRG_FILE references in a row (a loop?): import the file with the data"),
            ));
        }
        let here = Path::new(&referenced);
        let beside = path.parent().map(|d| d.join(here));
        let found = if here.is_file() { Some(here.to_path_buf()) } else { beside.clone().filter(|b| b.is_file()) };
        return match found {
            Some(file) => read_surface(&file, depth + 1),
            None => Err(err(
                line,
                format!(
                    "references the CRG file '{referenced}' ($ROAD_CRG_FILE), which is neither in the current directory nor at {}: put it there or import it directly",
                    beside.map_or_else(|| referenced.clone(), |b| b.display().to_string())
                ),
            )),
        };
    }
    let (data_start, separator_line) =
        data_start.ok_or_else(|| err(None, "no $$$$ separator line before the data: not an OpenCRG file".into()))?;
    let mut block = String::new();
    let mut values: HashMap<String, (f64, usize)> = HashMap::new();
    let mut format = DataFormat::Krbi;
    let mut channels: Vec<Channel> = Vec::new();
    let mut u_definition: Option<(f64, f64)> = None;
    for (line_no, raw) in &header_lines {
        let line = raw.split('!').next().unwrap_or("").trim_end();
        if line.starts_with('$') {
            block = line.trim_start_matches('$').split_whitespace().next().unwrap_or("").to_ascii_uppercase();
            continue;
        }
        if line.starts_with('*') || line.starts_with('%') {
            continue;
        }
        match block.as_str() {
            "ROAD_CRG" => {
                if let Some((key, value)) = line.split_once('=') {
                    let v: f64 = value
                        .trim()
                        .parse()
                        .map_err(|_| err(Some(*line_no), format!("{}: '{}' is not a number", key.trim(), value.trim())))?;
                    values.insert(key.trim().to_ascii_lowercase(), (v, *line_no));
                }
            }
            "KD_DEFINITION" => {
                let upper = line.to_ascii_uppercase();
                if let Some(f) = upper.strip_prefix("#:") {
                    format = match f.trim() {
                        "LRFI" => DataFormat::Lrfi,
                        "LDFI" => DataFormat::Ldfi,
                        "KRBI" => DataFormat::Krbi,
                        "KDBI" => DataFormat::Kdbi,
                        other => {
                            return Err(err(
                                Some(*line_no),
                                format!("unknown data format #:{other}: OpenCRG defines LRFI, LDFI, KRBI, KDBI"),
                            ));
                        }
                    };
                } else if let Some(def) = line.strip_prefix("U:").or_else(|| line.strip_prefix("u:")) {
                    let parts: Vec<&str> = def.split(',').map(str::trim).collect();
                    if parts.len() >= 4 {
                        if let (Ok(start), Ok(step)) = (parts[2].parse(), parts[3].parse()) {
                            u_definition = Some((start, step));
                        }
                    }
                } else if let Some(def) = line.strip_prefix("D:").or_else(|| line.strip_prefix("d:")) {
                    let label = def.split(',').next().unwrap_or("").trim().to_ascii_lowercase();
                    let channel = if label.starts_with("reference line slope") {
                        Channel::Slope
                    } else if label.starts_with("reference line banking") {
                        Channel::Banking
                    } else if label.starts_with("long section") {
                        let v = label.split_once("v =").or_else(|| label.split_once("v=")).and_then(|(_, v)| v.trim().parse::<f64>().ok());
                        Channel::Section(v)
                    } else {
                        Channel::Other
                    };
                    channels.push(channel);
                }
            }
            _ => {}
        }
    }
    let sections = channels.iter().filter(|c| matches!(c, Channel::Section(_))).count();
    if sections == 0 {
        return Err(err(None, "no long-section channels (D:long section ...) in $KD_DEFINITION".into()));
    }
    let get = |key: &str| values.get(key).map(|v| v.0);
    let u_step = get("reference_line_increment")
        .or(u_definition.map(|u| u.1))
        .ok_or_else(|| err(None, "REFERENCE_LINE_INCREMENT is missing".into()))?;
    if !(u_step.is_finite() && u_step > 0.0) {
        return Err(err(
            values.get("reference_line_increment").map(|v| v.1),
            format!("REFERENCE_LINE_INCREMENT = {u_step} must be positive"),
        ));
    }
    let u_start = get("reference_line_start_u").or(u_definition.map(|u| u.0)).unwrap_or(0.0);
    let v_increment = get("long_section_v_increment");
    // Data
    let data = &bytes[data_start..];
    let width = channels.len();
    let raw: Vec<f64> = match format {
        DataFormat::Krbi | DataFormat::Kdbi => {
            let size = if format == DataFormat::Krbi { 4 } else { 8 };
            data.chunks_exact(size)
                .map(|c| {
                    if size == 4 {
                        f32::from_be_bytes([c[0], c[1], c[2], c[3]]) as f64
                    } else {
                        f64::from_be_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
                    }
                })
                .collect()
        }
        DataFormat::Lrfi | DataFormat::Ldfi => {
            let (field, per_record) = if format == DataFormat::Lrfi { (10, 8) } else { (20, 4) };
            let records_per_row = width.div_ceil(per_record);
            let text = String::from_utf8_lossy(data);
            let records: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
            let mut out = Vec::new();
            for (r, row) in records.chunks(records_per_row).enumerate() {
                if row.len() < records_per_row {
                    break;
                }
                let mut taken = 0;
                for (k, record) in row.iter().enumerate() {
                    let count = (width - k * per_record).min(per_record);
                    for j in 0..count {
                        let cell = record.get(j * field..((j + 1) * field).min(record.len())).unwrap_or("").trim();
                        let v = if cell.starts_with('*') {
                            f64::NAN
                        } else {
                            cell.parse::<f64>().map_err(|_| {
                                err(
                                    Some(separator_line + 1 + r * records_per_row + k),
                                    format!("'{cell}' is not a number ({field}-character fields)"),
                                )
                            })?
                        };
                        out.push(v);
                        taken += 1;
                    }
                }
                debug_assert_eq!(taken, width);
            }
            out
        }
    };
    let rows = match format {
        DataFormat::Krbi | DataFormat::Kdbi => {
            // expected rows from the header when given, else all complete rows (padding is NaN)
            let available = raw.len() / width;
            match (get("reference_line_end_u"), get("reference_line_start_u")) {
                (Some(end), _) => {
                    let expected = ((end - u_start) / u_step).round() as usize + 1;
                    if expected > available {
                        return Err(err(
                            None,
                            format!(
                                "truncated data: the header's u range needs {expected} rows of {width} channels, the file holds {available}"
                            ),
                        ));
                    }
                    expected
                }
                _ => available,
            }
        }
        _ => raw.len() / width,
    };
    if rows < 2 {
        return Err(err(None, format!("{rows} data rows: at least 2 are needed")));
    }
    // Lateral positions of the sections.
    let v_right_default = v_increment.map(|inc| -0.5 * (sections - 1) as f64 * inc);
    let v_right = get("long_section_v_right").or(v_right_default);
    let mut section_columns: Vec<(f64, usize)> = Vec::new();
    let mut section_number = 0;
    for (column, channel) in channels.iter().enumerate() {
        if let Channel::Section(named) = channel {
            let v = match (named, v_right, v_increment) {
                (Some(v), _, _) => *v,
                (None, Some(right), Some(inc)) => right + section_number as f64 * inc,
                (None, _, _) if sections == 1 => 0.0,
                _ => {
                    return Err(err(
                        None,
                        "long sections have no lateral positions: give LONG_SECTION_V_RIGHT and LONG_SECTION_V_INCREMENT".into(),
                    ));
                }
            };
            section_columns.push((v, column));
            section_number += 1;
        }
    }
    section_columns.sort_by(|a, b| a.0.total_cmp(&b.0));
    let slope_column = channels.iter().position(|c| *c == Channel::Slope);
    let banking_column = channels.iter().position(|c| *c == Channel::Banking);
    let z0 = get("reference_line_start_z").unwrap_or(0.0);
    let mut z = Vec::with_capacity(rows * section_columns.len());
    let mut reference_z = z0;
    for r in 0..rows {
        let row = &raw[r * width..(r + 1) * width];
        // OpenCRG: the slope of row r holds over the interval (r - 1, r]; row 0's is unused
        if let Some(c) = slope_column {
            if r > 0 {
                reference_z += row[c] * u_step;
            }
        }
        let banking = banking_column.map(|c| row[c]).unwrap_or(0.0);
        for &(v, column) in &section_columns {
            z.push(row[column] + reference_z + banking * v);
        }
    }
    Ok(CrgSurface { path: name.clone(), u_start_m: u_start, u_step_m: u_step, v_m: section_columns.iter().map(|s| s.0).collect(), z_m: z })
}

/// An OpenCRG surface on its grid: elevation (reference line, slope and banking applied) at
/// `u_start + i u_step` along and at the sorted lateral positions `v_m` across; NaN off-road.
#[derive(Debug, Clone, PartialEq)]
pub struct CrgSurface {
    /// File, for messages.
    pub path: String,
    /// First u, m.
    pub u_start_m: f64,
    /// u increment, m.
    pub u_step_m: f64,
    /// Lateral positions of the long sections, ascending, m (left positive).
    pub v_m: Vec<f64>,
    /// Elevation, rows along u, row-major (`rows x v_m.len()`), m.
    pub z_m: Vec<f64>,
}

impl CrgSurface {
    /// Number of rows along u.
    pub fn rows(&self) -> usize {
        self.z_m.len() / self.v_m.len().max(1)
    }

    /// The long section at lateral offset `lateral_m`, interpolated linearly between the two
    /// nearest sections.
    ///
    /// # Errors
    /// An offset outside the grid; NaN (off-road) samples on the section.
    pub fn long_section(&self, lateral_m: f64) -> Result<Profile, RoadError> {
        let err = |msg: String| RoadError::file(&self.path, None, msg);
        let (v_min, v_max) = (self.v_m[0], self.v_m[self.v_m.len() - 1]);
        let tolerance = 1e-9 * (1.0 + v_max.abs().max(v_min.abs()));
        if !(lateral_m >= v_min - tolerance && lateral_m <= v_max + tolerance) {
            return Err(err(format!(
                "lateral offset {lateral_m} m is outside the surface's long sections ({v_min} .. {v_max} m): choose --lateral-m inside"
            )));
        }
        let upper = self.v_m.partition_point(|&v| v < lateral_m - tolerance).min(self.v_m.len() - 1);
        let (lo, hi) = if upper == 0 || (self.v_m[upper] - lateral_m).abs() <= tolerance { (upper, upper) } else { (upper - 1, upper) };
        let weight = if lo == hi { 0.0 } else { (lateral_m - self.v_m[lo]) / (self.v_m[hi] - self.v_m[lo]) };
        let n = self.v_m.len();
        let mut elevation = Vec::with_capacity(self.rows());
        for r in 0..self.rows() {
            let z = (1.0 - weight) * self.z_m[r * n + lo] + weight * self.z_m[r * n + hi];
            if !z.is_finite() {
                return Err(err(format!(
                    "the long section at v = {lateral_m} m is off-road (NaN) at u = {:.3} m: choose another --lateral-m",
                    self.u_start_m + r as f64 * self.u_step_m
                )));
            }
            elevation.push(z);
        }
        Profile::uniform(self.u_start_m, self.u_step_m, elevation).map_err(|e| err(e.to_string()))
    }
}
