//! A numeric CSV table with a header row, read with line numbers for error messages.

use crate::RoadError;
use std::path::Path;

/// Numeric columns by header name.
#[derive(Debug, Clone)]
pub struct Table {
    /// Path as given, for messages.
    pub path: String,
    /// Header names, trimmed.
    pub headers: Vec<String>,
    /// Columns, in header order.
    pub columns: Vec<Vec<f64>>,
    /// 1-based file line of each row.
    pub lines: Vec<usize>,
}

/// Reads a CSV file with a header row and numeric cells.
///
/// # Errors
/// Unreadable, empty or header-only file; a row with the wrong number of cells; a cell that is
/// not a finite number. Each names the file, line and column.
pub fn read_table(path: &Path) -> Result<Table, RoadError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| RoadError::file(&name, None, format!("cannot read: {e}")))?;
    let mut reader =
        csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).flexible(true).comment(Some(b'#')).from_reader(bytes.as_slice());
    let headers: Vec<String> = reader
        .headers()
        .map_err(|e| RoadError::file(&name, Some(1), format!("not a CSV file: {e}")))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    if headers.iter().all(|h| h.is_empty()) {
        return Err(RoadError::file(&name, Some(1), "the file is empty: expected a CSV header row"));
    }
    let mut columns = vec![Vec::new(); headers.len()];
    let mut lines = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| RoadError::file(&name, e.position().map(|p| p.line() as usize), format!("not a CSV row: {e}")))?;
        let line = record.position().map(|p| p.line() as usize).unwrap_or(0);
        if record.iter().all(|c| c.is_empty()) {
            continue;
        }
        if record.len() != headers.len() {
            return Err(RoadError::file(&name, Some(line), format!("{} cells but the header has {}", record.len(), headers.len())));
        }
        for (i, cell) in record.iter().enumerate() {
            let value: f64 =
                cell.parse().map_err(|_| RoadError::file(&name, Some(line), format!("column {}: '{cell}' is not a number", headers[i])))?;
            if !value.is_finite() {
                return Err(RoadError::file(&name, Some(line), format!("column {}: {cell} is not finite", headers[i])));
            }
            columns[i].push(value);
        }
        lines.push(line);
    }
    if lines.is_empty() {
        return Err(RoadError::file(&name, Some(1), "the file has a header but no data rows"));
    }
    Ok(Table { path: name, headers, columns, lines })
}

impl Table {
    /// The column named `name`, if present.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.headers.iter().position(|h| h == name).map(|i| self.columns[i].as_slice())
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.lines.len()
    }

    /// Checks that `values` (a column of this table) strictly increases.
    ///
    /// # Errors
    /// Names the line where it does not.
    pub fn check_strictly_increasing(&self, name: &str, values: &[f64]) -> Result<(), RoadError> {
        for i in 1..values.len() {
            if values[i] <= values[i - 1] {
                return Err(RoadError::file(
                    &self.path,
                    Some(self.lines[i]),
                    format!("{name} is not strictly increasing ({} then {})", values[i - 1], values[i]),
                ));
            }
        }
        Ok(())
    }

    /// Checks that `values` are uniformly spaced within `relative_tolerance` and returns the
    /// interval.
    ///
    /// # Errors
    /// Fewer than 2 rows; names the line where the spacing departs from the mean interval.
    pub fn check_uniform(&self, name: &str, values: &[f64], relative_tolerance: f64) -> Result<f64, RoadError> {
        if values.len() < 2 {
            return Err(RoadError::file(&self.path, self.lines.first().copied(), format!("{name}: at least 2 rows are needed")));
        }
        self.check_strictly_increasing(name, values)?;
        let step = (values[values.len() - 1] - values[0]) / (values.len() - 1) as f64;
        for i in 1..values.len() {
            let d = values[i] - values[i - 1];
            if (d - step).abs() > relative_tolerance * step {
                return Err(RoadError::file(
                    &self.path,
                    Some(self.lines[i]),
                    format!("{name} is not uniformly sampled: interval {d} here, {step} on average (resample the file to a uniform rate)"),
                ));
            }
        }
        Ok(step)
    }
}
