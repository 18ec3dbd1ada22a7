//! ERD files (UMTRI's Engineering Research Division format, used by RoadRuf and ProVAL).
//!
//! Layout read here: line 1 starts with `ERDFILE`; line 2 holds comma-separated integers and
//! reals `NCHAN, NSCAN, KEY, ..., DX, ...` where field 1 is the number of channels, field 2 the
//! number of samples per channel, field 3 the data format key (-1 or 1: text; other values,
//! binary data in a `.bin` file, are rejected) and field 6 the sample interval. Keyword lines
//! follow (`TITLE`, `SHORTNAM`, `UNITSNAM`, `XUNITS`, ...) up to a line `END`; then the data as
//! numbers separated by white space or commas, one scan (all channels) after another.
//! `UNITSNAM` per channel converts `mm`, `m`, `in`, `ft` to metres; `XUNITS` (`m`, `ft`, `mm`)
//! the interval. Distance starts at 0. Ignored: titles, dates, other keywords.

use crate::{Profile, RoadError};
use std::path::Path;

fn unit_to_m(unit: &str) -> Option<f64> {
    match unit.trim().to_ascii_lowercase().as_str() {
        "m" | "meter" | "meters" | "metre" | "metres" => Some(1.0),
        "mm" => Some(1e-3),
        "cm" => Some(1e-2),
        "in" | "inch" | "inches" => Some(0.0254),
        "ft" | "feet" => Some(0.3048),
        "mils" | "mil" => Some(2.54e-5),
        _ => None,
    }
}

/// Reads channel `channel` (1-based) of an ERD file as a profile.
///
/// # Errors
/// Not an ERD file, binary data, unknown units, a channel out of range, fewer numbers than
/// the header promises, non-finite values; each names the line.
pub fn read_erd(path: &Path, channel: usize) -> Result<Profile, RoadError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| RoadError::file(&name, None, format!("cannot read as text: {e}")))?;
    let lines: Vec<&str> = text.lines().collect();
    if !lines.first().is_some_and(|l| l.trim().to_ascii_uppercase().starts_with("ERDFILE")) {
        return Err(RoadError::file(&name, Some(1), "not an ERD file: the first line must start with ERDFILE"));
    }
    let fields: Vec<&str> = lines.get(1).map(|l| l.split(',').map(str::trim).filter(|f| !f.is_empty()).collect()).unwrap_or_default();
    if fields.len() < 6 {
        return Err(RoadError::file(&name, Some(2), "expected at least 6 comma-separated fields: NCHAN, NSCAN, KEY, ..., DX"));
    }
    let int = |i: usize| {
        fields[i].parse::<i64>().map_err(|_| RoadError::file(&name, Some(2), format!("field {}: '{}' is not an integer", i + 1, fields[i])))
    };
    let (channels, scans, key) = (int(0)?, int(1)?, int(2)?);
    let dx: f64 = fields[5]
        .parse()
        .map_err(|_| RoadError::file(&name, Some(2), format!("field 6 (sample interval): '{}' is not a number", fields[5])))?;
    if channels < 1 || scans < 2 || !(dx.is_finite() && dx > 0.0) {
        return Err(RoadError::file(
            &name,
            Some(2),
            format!("need NCHAN >= 1, NSCAN >= 2 and a positive interval; found {channels}, {scans}, {dx}"),
        ));
    }
    if key != -1 && key != 1 {
        return Err(RoadError::file(
            &name,
            Some(2),
            format!("data format key {key} means binary data in a .bin file, which roadrec does not read: export the ERD as text"),
        ));
    }
    if channel == 0 || channel as i64 > channels {
        return Err(RoadError::file(&name, Some(2), format!("channel {channel} does not exist: the file has {channels} (1-based)")));
    }
    let mut end_line = None;
    let (mut units, mut x_units) = (Vec::new(), "m".to_string());
    for (i, line) in lines.iter().enumerate().skip(2) {
        let trimmed = line.trim_end();
        let upper = trimmed.to_ascii_uppercase();
        if upper.trim() == "END" {
            end_line = Some(i);
            break;
        }
        if let Some(rest) = upper.strip_prefix("UNITSNAM") {
            let _ = rest;
            units = trimmed[8..].split_whitespace().map(str::to_string).collect();
        } else if upper.starts_with("XUNITS") {
            x_units = trimmed[6..].trim().to_string();
        }
    }
    let end_line = end_line.ok_or_else(|| RoadError::file(&name, None, "no END line closes the header"))?;
    let channel_unit = units.get(channel - 1).map(String::as_str).unwrap_or("m");
    let scale = unit_to_m(channel_unit).ok_or_else(|| {
        RoadError::file(&name, None, format!("unknown unit '{channel_unit}' of channel {channel}: use m, mm, cm, in or ft"))
    })?;
    let x_scale =
        unit_to_m(&x_units).ok_or_else(|| RoadError::file(&name, None, format!("unknown XUNITS '{x_units}': use m, mm or ft")))?;
    let mut values = Vec::with_capacity((channels * scans) as usize);
    for (i, line) in lines.iter().enumerate().skip(end_line + 1) {
        for token in line.split(|c: char| c.is_whitespace() || c == ',').filter(|t| !t.is_empty()) {
            let v: f64 = token.parse().map_err(|_| RoadError::file(&name, Some(i + 1), format!("'{token}' is not a number")))?;
            if !v.is_finite() {
                return Err(RoadError::file(&name, Some(i + 1), format!("{token} is not finite")));
            }
            values.push(v);
        }
    }
    let needed = (channels * scans) as usize;
    if values.len() < needed {
        return Err(RoadError::file(
            &name,
            None,
            format!("the header promises {scans} scans of {channels} channels ({needed} numbers) but the data holds {}", values.len()),
        ));
    }
    let elevation = (0..scans as usize).map(|s| scale * values[s * channels as usize + channel - 1]).collect();
    Profile::uniform(0.0, dx * x_scale, elevation).map_err(|e| RoadError::file(&name, None, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_text_erd_in_millimetres() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.erd");
        std::fs::write(
            &path,
            "ERDFILEV2.00\n 2, 4, -1, 1, 5, 0.25, -1,\nTITLE test\nUNITSNAMmm      mm\nXUNITS  m\nEND\n1 10\n2 20\n3 30\n4 40\n",
        )
        .unwrap();
        let p = read_erd(&path, 2).unwrap();
        assert_eq!(p.elevation_m, vec![0.01, 0.02, 0.03, 0.04]);
        assert!((p.distance_m[3] - 0.75).abs() < 1e-15);
        assert!(read_erd(&path, 3).is_err());
    }
}
