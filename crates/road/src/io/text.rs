//! Two-column text: distance (m) and elevation (m) per line, separated by white space, commas or
//! semicolons; `#` or `%` start comments; blank lines are skipped.

use crate::{Profile, RoadError};
use std::path::Path;

/// Reads a two-column distance/elevation text file.
///
/// # Errors
/// Unreadable file, a line without two numbers, non-finite values, distance not strictly
/// increasing, fewer than 2 samples; each names the line.
pub fn read_two_column(path: &Path) -> Result<Profile, RoadError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| RoadError::file(&name, None, format!("cannot read as text: {e}")))?;
    let (mut distance, mut elevation) = (Vec::new(), Vec::new());
    for (index, raw) in text.lines().enumerate() {
        let line = raw.split(['#', '%']).next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(|c: char| c.is_whitespace() || c == ',' || c == ';').filter(|f| !f.is_empty()).collect();
        if fields.len() < 2 {
            return Err(RoadError::file(&name, Some(index + 1), format!("'{line}': expected two numbers, distance_m and elevation_m")));
        }
        let parse = |f: &str| -> Result<f64, RoadError> {
            let v: f64 = f.parse().map_err(|_| RoadError::file(&name, Some(index + 1), format!("'{f}' is not a number")))?;
            if v.is_finite() { Ok(v) } else { Err(RoadError::file(&name, Some(index + 1), format!("{f} is not finite"))) }
        };
        let (d, z) = (parse(fields[0])?, parse(fields[1])?);
        if let Some(&last) = distance.last() {
            if d <= last {
                return Err(RoadError::file(&name, Some(index + 1), format!("distance {d:?} does not increase (previous {last:?})")));
            }
        }
        distance.push(d);
        elevation.push(z);
    }
    Profile::new(distance, elevation).map_err(|e| RoadError::file(&name, None, e.to_string()))
}
