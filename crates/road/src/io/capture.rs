//! Tables kept in memory as they are written: the Python package's way to return a command's
//! output without writing and parsing a CSV file. [`capture`] registers a path on this thread;
//! a [`super::CsvWriter`] created for it keeps its values, each as a reader would parse it
//! back from the file ([`super::numbers::round_scientific`], [`super::numbers::round_fixed9`]),
//! so the table equals the file's bit for bit. A table finished under that path is
//! [`take_captured`] until [`release_captures`].

use std::cell::RefCell;

/// How a registered path's table is kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Capture {
    /// In memory only: no file is written (an output the caller did not name).
    Only,
    /// The file is written as always, and its values kept.
    Tee,
}

/// A table finished under a registered path: headers and columns.
pub type Captured = (Vec<String>, Vec<Vec<f64>>);

thread_local! {
    static REGISTERED: RefCell<Vec<(String, Capture)>> = const { RefCell::new(Vec::new()) };
    static FINISHED: RefCell<Vec<(String, Captured)>> = const { RefCell::new(Vec::new()) };
}

/// Keeps the table written to `path` on this thread in memory, as `mode` says.
pub fn capture(path: &str, mode: Capture) {
    REGISTERED.with(|r| {
        let mut r = r.borrow_mut();
        r.retain(|(p, _)| p != path);
        r.push((path.to_string(), mode));
    });
}

/// How `path` is registered on this thread, if it is.
pub(crate) fn mode(path: &str) -> Option<Capture> {
    REGISTERED.with(|r| r.borrow().iter().find(|(p, _)| p == path).map(|(_, m)| *m))
}

/// Keeps a finished table under `path`.
pub(crate) fn finished(path: String, table: Captured) {
    FINISHED.with(|f| {
        let mut f = f.borrow_mut();
        f.retain(|(p, _)| *p != path);
        f.push((path, table));
    });
}

/// The table finished under `path` on this thread, taken out.
pub fn take_captured(path: &str) -> Option<Captured> {
    FINISHED.with(|f| {
        let mut f = f.borrow_mut();
        let k = f.iter().position(|(p, _)| p == path)?;
        Some(f.swap_remove(k).1)
    })
}

/// Forgets every registration and every table not taken on this thread.
pub fn release_captures() {
    REGISTERED.with(|r| r.borrow_mut().clear());
    FINISHED.with(|f| f.borrow_mut().clear());
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::{CsvWriter, read_table};

    fn write(path: &std::path::Path) {
        let headers = ["time_s", "value_m"].map(String::from);
        let mut out = CsvWriter::create(path, &headers).unwrap();
        for k in 0..1000 {
            let t = k as f64 / 512.0;
            out.row(&[t, (t * 7.3).sin() * 1e-3 / 3.0]).unwrap();
        }
        out.finish().unwrap();
    }

    #[test]
    fn a_captured_table_equals_its_file_bit_for_bit_and_only_writes_none() {
        let dir = tempfile::tempdir().unwrap();
        let (tee, only, plain) = (dir.path().join("tee.csv"), dir.path().join("only.csv"), dir.path().join("plain.csv"));
        capture(&tee.display().to_string(), Capture::Tee);
        capture(&only.display().to_string(), Capture::Only);
        write(&tee);
        write(&only);
        write(&plain);
        let file = read_table(&tee).unwrap();
        let (headers, columns) = take_captured(&tee.display().to_string()).unwrap();
        assert_eq!(headers, file.headers);
        for (kept, read) in columns.iter().zip(&file.columns) {
            assert!(kept.iter().zip(read).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
        assert!(!only.exists(), "a table kept in memory only writes no file");
        assert_eq!(take_captured(&only.display().to_string()).unwrap().1, columns);
        assert!(plain.exists() && take_captured(&plain.display().to_string()).is_none());
        // taken once; released with the registrations
        assert!(take_captured(&tee.display().to_string()).is_none());
        release_captures();
        assert!(mode(&tee.display().to_string()).is_none());
    }
}
