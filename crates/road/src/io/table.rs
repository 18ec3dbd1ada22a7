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

thread_local! {
    /// Tables provided in memory on this thread, by path ([`provide`]).
    static PROVIDED: std::cell::RefCell<Vec<std::rc::Rc<Table>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Provides a table in memory under `table.path` for the calls made on this thread until
/// [`withdraw_all`]: [`read_table`] returns it (and [`super::detect`] calls it a CSV table) as if
/// a file there held exactly these numbers. The Python package passes numpy arrays this way, so
/// a command reads them without formatting and parsing a CSV file. Its rows are numbered as a
/// file's (the first on line 2) in messages.
///
/// # Errors
/// No column, columns of unequal length or no rows, a value that is not finite (the checks
/// [`read_table`] makes of a file).
pub fn provide(headers: Vec<String>, columns: Vec<Vec<f64>>, path: &str) -> Result<(), RoadError> {
    let rows = columns.first().map(Vec::len).unwrap_or(0);
    if headers.is_empty() || headers.len() != columns.len() || columns.iter().any(|c| c.len() != rows) {
        return Err(RoadError::file(path, Some(1), "the columns are empty or of unequal length"));
    }
    if rows == 0 {
        return Err(RoadError::file(path, Some(1), "the table has a header but no data rows"));
    }
    for (name, column) in headers.iter().zip(&columns) {
        if let Some(row) = column.iter().position(|v| !v.is_finite()) {
            return Err(RoadError::file(path, Some(row + 2), format!("column {name}: {} is not finite", column[row])));
        }
    }
    let table = Table { path: path.to_string(), headers, columns, lines: (2..rows + 2).collect() };
    PROVIDED.with(|p| {
        let mut p = p.borrow_mut();
        p.retain(|t| t.path != path);
        p.push(std::rc::Rc::new(table));
    });
    Ok(())
}

/// Forgets the tables [`provide`]d on this thread.
pub fn withdraw_all() {
    PROVIDED.with(|p| p.borrow_mut().clear());
}

/// Whether a table is provided in memory under `path` on this thread.
pub fn is_provided(path: &Path) -> bool {
    let name = path.display().to_string();
    PROVIDED.with(|p| p.borrow().iter().any(|t| t.path == name))
}

/// A CSV file's rows one at a time, checked as [`read_table`] checks a whole file (or a
/// [`provide`]d table's rows): the reader of files too long to hold. Only the selected columns
/// are parsed ([`Rows::select`]); by default all of them.
pub struct Rows {
    path: String,
    headers: Vec<String>,
    source: Source,
    record: csv::ByteRecord,
    /// Header indices parsed, in the order values are returned.
    selected: Vec<usize>,
    values: Vec<f64>,
    rows: usize,
}

enum Source {
    File(Box<csv::Reader<std::io::BufReader<std::fs::File>>>),
    /// Shared, not copied: a streamed road opens its table more than once.
    Provided(std::rc::Rc<Table>),
}

impl Rows {
    /// Opens `path` and reads its header row.
    ///
    /// # Errors
    /// Unreadable or empty file, no header row.
    pub fn open(path: &Path) -> Result<Self, RoadError> {
        let name = path.display().to_string();
        if let Some(table) = PROVIDED.with(|p| p.borrow().iter().find(|t| t.path == name).cloned()) {
            let headers = table.headers.clone();
            return Ok(Rows::with(name, headers, Source::Provided(table)));
        }
        let file = std::fs::File::open(path).map_err(|e| RoadError::file(&name, None, format!("cannot read: {e}")))?;
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            // cells are trimmed as they are parsed: csv's own trimming copies every record
            .trim(csv::Trim::Headers)
            .flexible(true)
            .comment(Some(b'#'))
            .from_reader(std::io::BufReader::with_capacity(1 << 16, file));
        let headers: Vec<String> = reader
            .headers()
            .map_err(|e| RoadError::file(&name, Some(1), format!("not a CSV file: {e}")))?
            .iter()
            .map(|h| h.trim().to_string())
            .collect();
        if headers.iter().all(|h| h.is_empty()) {
            return Err(RoadError::file(&name, Some(1), "the file is empty: expected a CSV header row"));
        }
        // a file written with another separator reads as one column: say so, not that its first
        // cell is not a number
        if let [only] = headers.as_slice() {
            let separators = [(';', "semicolons"), ('\t', "tabs"), (' ', "spaces")];
            if let Some((_, what)) = separators.iter().find(|(c, _)| only.split(*c).filter(|s| !s.is_empty()).count() > 1) {
                return Err(RoadError::file(
                    &name,
                    Some(1),
                    format!(
                        "the header '{only}' is one column: the file looks separated by {what}, and roadrec reads comma-separated CSV (replace them with commas)"
                    ),
                ));
            }
        }
        Ok(Rows::with(name, headers, Source::File(Box::new(reader))))
    }

    fn with(path: String, headers: Vec<String>, source: Source) -> Self {
        let selected: Vec<usize> = (0..headers.len()).collect();
        Rows { path, values: vec![0.0; selected.len()], selected, headers, source, record: csv::ByteRecord::new(), rows: 0 }
    }

    /// Header names, trimmed.
    pub fn headers(&self) -> &[String] {
        &self.headers
    }

    /// The path as given, for messages.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Parses only the columns at these header indices, returned in this order (other cells are
    /// not read as numbers).
    pub fn select(&mut self, columns: &[usize]) {
        self.selected = columns.iter().copied().filter(|&i| i < self.headers.len()).collect();
        self.values = vec![0.0; self.selected.len()];
    }

    /// The next data row: its 1-based file line and the selected values. Blank rows are skipped.
    ///
    /// # Errors
    /// A row with the wrong number of cells; a selected cell that is not a finite number; a
    /// file with a header but no data rows (at its end). Each names the file, line and column.
    pub fn next_row(&mut self) -> Result<Option<(usize, &[f64])>, RoadError> {
        let line = match &mut self.source {
            Source::Provided(table) => {
                if self.rows == table.rows() {
                    None
                } else {
                    for (v, &i) in self.values.iter_mut().zip(&self.selected) {
                        *v = table.columns[i][self.rows];
                    }
                    Some(table.lines[self.rows])
                }
            }
            Source::File(reader) => loop {
                let more = reader
                    .read_byte_record(&mut self.record)
                    .map_err(|e| RoadError::file(&self.path, e.position().map(|p| p.line() as usize), format!("not a CSV row: {e}")))?;
                if !more {
                    break None;
                }
                let line = self.record.position().map(|p| p.line() as usize).unwrap_or(0);
                if self.record.iter().all(|c| c.trim_ascii().is_empty()) {
                    continue;
                }
                if self.record.len() != self.headers.len() {
                    return Err(RoadError::file(
                        &self.path,
                        Some(line),
                        format!("{} cells but the header has {}", self.record.len(), self.headers.len()),
                    ));
                }
                for (v, &i) in self.values.iter_mut().zip(&self.selected) {
                    let cell = std::str::from_utf8(self.record[i].trim_ascii()).unwrap_or("");
                    let value: f64 = cell.parse().map_err(|_| {
                        RoadError::file(
                            &self.path,
                            Some(line),
                            format!(
                                "column {}: '{}' is not a number",
                                self.headers[i],
                                String::from_utf8_lossy(self.record[i].trim_ascii())
                            ),
                        )
                    })?;
                    if !value.is_finite() {
                        return Err(RoadError::file(&self.path, Some(line), format!("column {}: {cell} is not finite", self.headers[i])));
                    }
                    *v = value;
                }
                break Some(line);
            },
        };
        match line {
            Some(line) => {
                self.rows += 1;
                Ok(Some((line, &self.values)))
            }
            None if self.rows == 0 => Err(RoadError::file(&self.path, Some(1), "the file has a header but no data rows")),
            None => Ok(None),
        }
    }
}

/// Reads a CSV file with a header row and numeric cells (or the table [`provide`]d under that
/// path).
///
/// # Errors
/// Unreadable, empty or header-only file; a row with the wrong number of cells; a cell that is
/// not a finite number. Each names the file, line and column.
pub fn read_table(path: &Path) -> Result<Table, RoadError> {
    let mut rows = Rows::open(path)?;
    if let Source::Provided(table) = &rows.source {
        return Ok(Table::clone(table));
    }
    let mut columns = vec![Vec::new(); rows.headers.len()];
    let mut lines = Vec::new();
    while let Some((line, values)) = rows.next_row()? {
        for (column, &v) in columns.iter_mut().zip(values) {
            column.push(v);
        }
        lines.push(line);
    }
    Ok(Table { path: rows.path, headers: rows.headers, columns, lines })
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
                    format!("{name} is not strictly increasing ({:?} then {:?})", values[i - 1], values[i]),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A provided table is read back exactly, named a CSV table, forgotten on withdrawal, and
    /// checked as a file is.
    #[test]
    fn provided_tables_read_as_files_until_withdrawn() {
        let path = "/nonexistent/provided.csv";
        provide(vec!["time_s".into(), "elevation_m".into()], vec![vec![0.0, 0.1, 0.2], vec![1e-3, 0.1 + 0.2, -0.0]], path).unwrap();
        let t = read_table(Path::new(path)).unwrap();
        assert_eq!(t.headers, ["time_s", "elevation_m"]);
        assert_eq!(t.columns[1][1].to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(t.lines, [2, 3, 4]);
        assert_eq!(crate::io::detect(Path::new(path)).unwrap(), crate::io::Format::RoadCsv);
        withdraw_all();
        assert!(read_table(Path::new(path)).is_err());
        let e = provide(vec!["a".into()], vec![vec![1.0, f64::NAN]], path).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("not finite"), "{e}");
        assert!(provide(vec!["a".into(), "b".into()], vec![vec![1.0], vec![]], path).is_err());
    }

    /// A file separated by semicolons, tabs or spaces is refused at its header, naming the
    /// separator; a one-column file is still read.
    #[test]
    fn other_separators_are_named_at_the_header() {
        let dir = tempfile::tempdir().unwrap();
        for (text, what) in
            [("time_s;elevation_m\n0;0\n", "semicolons"), ("time_s\televation_m\n0\t0\n", "tabs"), ("time_s elevation_m\n0 0\n", "spaces")]
        {
            let path = dir.path().join("road.csv");
            std::fs::write(&path, text).unwrap();
            let e = read_table(&path).unwrap_err().to_string();
            assert!(e.contains("line 1") && e.contains(what) && e.contains("comma"), "{e}");
        }
        let path = dir.path().join("one.csv");
        std::fs::write(&path, "elevation_m\n0.5\n").unwrap();
        assert_eq!(read_table(&path).unwrap().columns, [vec![0.5]]);
    }
}
