//! A road CSV on its time grid, read row by row: [`RoadCsvScan`] checks the file in one pass
//! as [`super::read_road_csv`] and a timed read of it do (the same errors, in the same order),
//! and [`Tracks`] then reads it forward once for every wheel on it, each at its own cursor, as
//! [`TimedRoadCsv`] does for one wheel on the file's time grid. Memory does not grow with the
//! file: the checks keep running extremes, not columns, and read the file again only to name
//! the line of a failure they found (or, where the distance steps span more than
//! [`MAX_STEP_RATIO`], to find their median); the readers keep the rows between their rearmost
//! and foremost cursors.

use super::{MAX_ELEVATION_M, MAX_STEP_RATIO, Rows};
use crate::{RoadError, check_positive};
use std::path::{Path, PathBuf};

/// Where a road CSV's columns are (indices into its header).
#[derive(Debug, Clone, Copy)]
struct Columns {
    time: Option<usize>,
    distance: Option<usize>,
    elevation: usize,
}

/// The line at which a check first failed, with the values it saw.
#[derive(Debug, Clone, Copy)]
struct Failure {
    line: usize,
    before: f64,
    value: f64,
}

/// A road CSV checked in full ([`RoadCsvScan::open`]): its grid, before its heights are read.
#[derive(Debug, Clone)]
pub struct RoadCsvScan {
    path: PathBuf,
    columns: Columns,
    /// Speed that turns a time-only file's time into distance, m/s.
    time_only_speed_mps: f64,
    rows: usize,
    first_time_s: f64,
    last_time_s: f64,
    first_distance_m: f64,
    last_distance_m: f64,
    /// The time column's interval, when the file has one (checked uniform).
    time_step_s: Option<f64>,
}

impl RoadCsvScan {
    /// Reads and checks the road CSV at `path` in any of its three forms (`speed_mps` is needed
    /// for `time_s,elevation_m`), its time column uniform within `time_tolerance` when it has
    /// one.
    ///
    /// # Errors
    /// Those of [`super::read_road_csv`] and then of a uniform time column, with the same
    /// messages: unreadable file, missing columns, non-numeric or non-finite cells, time or
    /// distance not strictly increasing, fewer than two rows, an implausible elevation or
    /// distance step, a time column that is not uniform.
    pub fn open(path: &Path, speed_mps: Option<f64>, time_tolerance: f64) -> Result<Self, RoadError> {
        let mut rows = Rows::open(path)?;
        let name = rows.path().to_string();
        let headers = rows.headers().to_vec();
        let find = |h: &str| headers.iter().position(|x| x == h);
        // checked after every cell parses, as the whole-file reader does
        let columns = match (find("elevation_m").or_else(|| find("road_m")), find("time_s"), find("distance_m")) {
            (None, _, _) => Err(RoadError::file(
                &name,
                Some(1),
                format!(
                    "no elevation_m (or recovered road_m) column (found: {}): a road CSV has time_s,distance_m,elevation_m, distance_m,elevation_m or time_s,elevation_m",
                    headers.join(",")
                ),
            )),
            (Some(elevation), time, Some(distance)) => Ok((Columns { time, distance: Some(distance), elevation }, f64::NAN)),
            (Some(elevation), Some(time), None) => match speed_mps {
                None => Err(RoadError::file(&name, Some(1), "the file has time_s but no distance_m: give --speed-mps")),
                Some(speed) => check_positive("speed_mps", speed).map(|s| (Columns { time: Some(time), distance: None, elevation }, s)),
            },
            (Some(_), None, None) => {
                Err(RoadError::file(&name, Some(1), "no distance_m or time_s column: a road CSV has time_s,distance_m,elevation_m"))
            }
        };
        let mut pass = Pass::default();
        while let Some((line, values)) = rows.next_row()? {
            if let Ok((c, speed)) = &columns {
                pass.row(line, values, c, *speed);
            }
        }
        let (columns, speed) = columns?;
        pass.finish(path, &name, columns, speed, time_tolerance)
    }

    /// Length from the first to the last sample, m.
    pub fn length_m(&self) -> f64 {
        self.last_distance_m - self.first_distance_m
    }

    /// The file's own grid: a file with a time column driven at `speed_mps` (by default its
    /// length over its duration), as `timed_road` reads it; `None` for a distance-only file.
    ///
    /// # Errors
    /// The file cannot be read again.
    pub fn on_file_grid(&self, speed_mps: Option<f64>) -> Result<Option<TimedRoadCsv>, RoadError> {
        let Some(step) = self.time_step_s else { return Ok(None) };
        let speed = speed_mps.unwrap_or(self.length_m() / (self.last_time_s - self.first_time_s));
        TimedRoadCsv::new(self, Grid::File, 1.0 / step, speed, self.rows).map(Some)
    }

    /// The profile driven at `speed_mps` and sampled at `rate_hz` from its first sample, as
    /// [`crate::Profile::on_time_grid`] samples it.
    ///
    /// # Errors
    /// Those of [`crate::Profile::on_time_grid`]: a non-positive speed or rate, too many
    /// samples, less than one sample's duration; the file cannot be read again.
    pub fn on_time_grid(&self, speed_mps: f64, rate_hz: f64) -> Result<TimedRoadCsv, RoadError> {
        let count = crate::profile::time_grid_samples(self.length_m(), speed_mps, rate_hz)?;
        TimedRoadCsv::new(self, Grid::Uniform, rate_hz, speed_mps, count)
    }

    /// The distance of a row from its cells.
    fn distance(&self, values: &[f64]) -> f64 {
        distance_of(values, &self.columns, self.time_only_speed_mps, self.first_time_s)
    }
}

fn distance_of(values: &[f64], c: &Columns, time_only_speed_mps: f64, first_time_s: f64) -> f64 {
    match (c.distance, c.time) {
        (Some(d), _) => values[d],
        (None, Some(t)) => (values[t] - first_time_s) * time_only_speed_mps,
        (None, None) => unreachable!("a road CSV's columns have distance or time"),
    }
}

/// What the checking pass keeps: the first failure of each check and running extremes.
#[derive(Debug, Default)]
struct Pass {
    rows: usize,
    first_time_s: f64,
    last_time_s: f64,
    first_distance_m: f64,
    last_distance_m: f64,
    time_not_increasing: Option<Failure>,
    distance_not_increasing: Option<Failure>,
    /// `Profile::new`'s own check of a time-only file's distances: not finite.
    profile_failure: Option<String>,
    elevation_beyond: Option<(usize, f64)>,
    /// Smallest and largest distance and time steps.
    distance_steps: Option<(f64, f64)>,
    time_steps: Option<(f64, f64)>,
}

fn extend(range: &mut Option<(f64, f64)>, x: f64) {
    *range = Some(match *range {
        None => (x, x),
        Some((lo, hi)) => (lo.min(x), hi.max(x)),
    });
}

impl Pass {
    fn row(&mut self, line: usize, values: &[f64], c: &Columns, time_only_speed_mps: f64) {
        let i = self.rows;
        if let Some(t) = c.time {
            let t = values[t];
            if i == 0 {
                self.first_time_s = t;
            } else {
                if t <= self.last_time_s && self.time_not_increasing.is_none() {
                    self.time_not_increasing = Some(Failure { line, before: self.last_time_s, value: t });
                }
                extend(&mut self.time_steps, t - self.last_time_s);
            }
            self.last_time_s = t;
        }
        let d = distance_of(values, c, time_only_speed_mps, self.first_time_s);
        let z = values[c.elevation];
        if self.profile_failure.is_none() && !(d.is_finite() && z.is_finite()) {
            self.profile_failure = Some(format!("sample {i} is not finite (distance {d:?}, elevation {z:?})"));
        }
        if i == 0 {
            self.first_distance_m = d;
        } else {
            // a time-only file's distances too, as the whole-file reader checks them
            if d <= self.last_distance_m && self.distance_not_increasing.is_none() {
                self.distance_not_increasing = Some(Failure { line, before: self.last_distance_m, value: d });
            }
            extend(&mut self.distance_steps, d - self.last_distance_m);
        }
        self.last_distance_m = d;
        if z.abs() > MAX_ELEVATION_M && self.elevation_beyond.is_none() {
            self.elevation_beyond = Some((i, z));
        }
        self.rows += 1;
    }

    /// The errors in the order the whole-file reader reports them, or the scan.
    fn finish(self, path: &Path, name: &str, columns: Columns, speed: f64, time_tolerance: f64) -> Result<RoadCsvScan, RoadError> {
        let not_increasing = |column: &str, f: Failure| {
            RoadError::file(name, Some(f.line), format!("{column} is not strictly increasing ({:?} then {:?})", f.before, f.value))
        };
        if let Some(f) = self.time_not_increasing {
            return Err(not_increasing("time_s", f));
        }
        if let Some(f) = self.distance_not_increasing {
            return Err(not_increasing("distance_m", f));
        }
        // the profile's own checks, as `read_road_csv` wraps them
        let profile = |message: String| RoadError::file(name, None, RoadError::InvalidProfile(message).to_string());
        if self.rows < 2 {
            return Err(profile(format!("{} samples: at least 2 are needed", self.rows)));
        }
        if let Some(message) = self.profile_failure {
            return Err(profile(message));
        }
        if !(self.last_distance_m - self.first_distance_m).is_finite() {
            return Err(profile(format!(
                "the distances span from {:e} to {:e} m, more than a number can hold",
                self.first_distance_m, self.last_distance_m
            )));
        }
        // `check_plausible`, its samples on the lines after the header
        if let Some((sample, z)) = self.elevation_beyond {
            return Err(RoadError::file(
                name,
                Some(sample + 2),
                format!("elevation {z:?} m is beyond any road (|z| <= {MAX_ELEVATION_M} m): a typo, or a column in other units"),
            ));
        }
        let scan = RoadCsvScan {
            path: path.to_path_buf(),
            columns,
            time_only_speed_mps: speed,
            rows: self.rows,
            first_time_s: self.first_time_s,
            last_time_s: self.last_time_s,
            first_distance_m: self.first_distance_m,
            last_distance_m: self.last_distance_m,
            time_step_s: None,
        };
        // no step can exceed the ratio times the median unless it exceeds it times the least
        let (least, most) = self.distance_steps.unwrap_or((0.0, 0.0));
        if most > MAX_STEP_RATIO * least {
            check_distance_steps(&scan, name)?;
        }
        let mut scan = scan;
        if columns.time.is_some() {
            let step = (self.last_time_s - self.first_time_s) / (self.rows - 1) as f64;
            let departs = |d: f64| (d - step).abs() > time_tolerance * step;
            let (least, most) = self.time_steps.unwrap_or((step, step));
            // |d - step| is monotone on either side of `step`: the extremes decide
            if departs(least) || departs(most) {
                return Err(first_time_departure(&scan, name, step, departs));
            }
            scan.time_step_s = Some(step);
        }
        Ok(scan)
    }
}

/// The distance steps against [`MAX_STEP_RATIO`] times their median, as `check_plausible` does
/// (a second reading of the file: the median needs every step).
fn check_distance_steps(scan: &RoadCsvScan, name: &str) -> Result<(), RoadError> {
    let mut distances = Vec::with_capacity(scan.rows);
    let mut rows = Rows::open(&scan.path)?;
    while let Some((_, values)) = rows.next_row()? {
        distances.push(scan.distance(values));
    }
    let steps: Vec<f64> = distances.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = steps.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    match steps.iter().position(|&step| step > MAX_STEP_RATIO * median) {
        Some(k) => Err(RoadError::file(
            name,
            Some(k + 3),
            format!(
                "distance jumps from {:?} to {:?} m, more than {MAX_STEP_RATIO} times the median step {median:?} m: a typo or a missing section; fill the gap or split the file there",
                distances[k],
                distances[k + 1]
            ),
        )),
        None => Ok(()),
    }
}

/// The line of the first time interval that departs from the mean (a second reading of the file).
fn first_time_departure(scan: &RoadCsvScan, name: &str, step: f64, departs: impl Fn(f64) -> bool) -> RoadError {
    let found = (|| -> Result<Option<(usize, f64)>, RoadError> {
        let mut rows = Rows::open(&scan.path)?;
        let t = scan.columns.time.unwrap_or(0);
        let mut last = None;
        while let Some((line, values)) = rows.next_row()? {
            if let Some(before) = last {
                let d = values[t] - before;
                if departs(d) {
                    return Ok(Some((line, d)));
                }
            }
            last = Some(values[t]);
        }
        Ok(None)
    })();
    match found {
        Ok(Some((line, d))) => RoadError::file(
            name,
            Some(line),
            format!("time_s is not uniformly sampled: interval {d} here, {step} on average (resample the file to a uniform rate)"),
        ),
        Ok(None) => changed(name),
        Err(e) => e,
    }
}

/// Where the heights are asked for.
#[derive(Debug, Clone, Copy)]
enum Grid {
    /// At the file's own times.
    File,
    /// At `k / rate_hz`.
    Uniform,
}

/// A row of a road CSV: its time (0 without a time column), distance and elevation.
#[derive(Debug, Clone, Copy)]
struct Node {
    time_s: f64,
    distance_m: f64,
    elevation_m: f64,
}

/// A checked road CSV read forward once for several cursors at once ([`Tracks::elevation_at`]
/// along its distance, [`TimedRoadCsv::next_time`] down its rows): the rows from the earliest a
/// cursor still needs to the latest read are kept, so memory follows the cursors' spread (a
/// wheelbase), not the file. The elevations are [`crate::Profile::elevation_at`]'s, bit for bit.
pub struct Tracks {
    scan: RoadCsvScan,
    rows: Rows,
    first: Node,
    buffer: std::collections::VecDeque<Node>,
    /// File row of `buffer[0]`.
    base: usize,
    /// Per cursor, the file row it stands at (the lower node of its last interpolation).
    cursors: Vec<usize>,
}

impl std::fmt::Debug for Tracks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracks").field("path", &self.scan.path).field("cursors", &self.cursors).finish()
    }
}

impl Tracks {
    /// Adds a cursor at the first row; returns its index. Cursors are added before any reads:
    /// the rows behind the cursors are dropped as they move.
    ///
    /// # Errors
    /// Rows were dropped already.
    pub fn cursor(&mut self) -> Result<usize, RoadError> {
        if self.base > 0 {
            return Err(RoadError::file(self.rows.path(), None, "a wheel added after the road was read past its start"));
        }
        self.cursors.push(0);
        Ok(self.cursors.len() - 1)
    }

    /// File row `i`, reading forward as needed; `None` past the end the check saw (a file cut
    /// shorter since is an error; rows added since are not read).
    fn row(&mut self, i: usize) -> Result<Option<Node>, RoadError> {
        while self.base + self.buffer.len() <= i {
            if self.base + self.buffer.len() == self.scan.rows {
                return Ok(None);
            }
            let Some((_, v)) = self.rows.next_row()? else { return Err(changed(self.rows.path())) };
            let node = node_of(&self.scan, v);
            self.buffer.push_back(node);
        }
        Ok(Some(self.buffer[i - self.base]))
    }

    /// Moves `cursor` to row `i` and drops the rows no cursor needs.
    fn set(&mut self, cursor: usize, i: usize) {
        self.cursors[cursor] = i;
        let least = self.cursors.iter().copied().min().unwrap_or(i);
        while self.base < least && !self.buffer.is_empty() {
            self.buffer.pop_front();
            self.base += 1;
        }
    }

    /// The elevation at distance `x` for `cursor` (linear between samples, held beyond the ends,
    /// as [`roadrec_signal::hold::interpolate_linear`]); each cursor's `x` at least its last.
    ///
    /// # Errors
    /// The file cannot be read again, or changed since it was checked.
    pub fn elevation_at(&mut self, cursor: usize, x: f64) -> Result<f64, RoadError> {
        if x <= self.first.distance_m {
            return Ok(self.first.elevation_m);
        }
        let mut lower = self.cursors[cursor];
        let lower_node = loop {
            let here = self.row(lower)?.ok_or_else(|| changed(self.rows.path()))?;
            match self.row(lower + 1)? {
                Some(upper) if upper.distance_m <= x => lower += 1,
                Some(upper) => {
                    let fraction = (x - here.distance_m) / (upper.distance_m - here.distance_m);
                    break here.elevation_m + fraction * (upper.elevation_m - here.elevation_m);
                }
                None => break here.elevation_m,
            }
        };
        self.set(cursor, lower);
        Ok(lower_node)
    }
}

fn node_of(scan: &RoadCsvScan, v: &[f64]) -> Node {
    // the selected cells: time (when the file has it), distance (when it has it), elevation
    let c = &scan.columns;
    let time_s = if c.time.is_some() { v[0] } else { 0.0 };
    let distance_m = match c.distance {
        Some(_) => v[usize::from(c.time.is_some())],
        None => (time_s - scan.first_time_s) * scan.time_only_speed_mps,
    };
    Node { time_s, distance_m, elevation_m: v[v.len() - 1] }
}

fn changed(path: &str) -> RoadError {
    RoadError::file(path, None, "the file changed while it was read: read it again")
}

impl RoadCsvScan {
    /// The file read forward for cursors ([`Tracks::cursor`]), from its first row.
    ///
    /// # Errors
    /// The file cannot be read again, or changed since it was checked.
    pub fn tracks(&self) -> Result<Tracks, RoadError> {
        let mut rows = Rows::open(&self.path)?;
        let Columns { time, distance, elevation } = self.columns;
        let selected: Vec<usize> = time.into_iter().chain(distance).chain([elevation]).collect();
        rows.select(&selected);
        let name = self.path.display().to_string();
        let first = match rows.next_row()? {
            Some((_, v)) => node_of(self, v),
            None => return Err(changed(&name)),
        };
        let mut tracks = Tracks { scan: self.clone(), rows, first, buffer: [first].into(), base: 0, cursors: Vec::new() };
        if tracks.row(1)?.is_none() {
            return Err(changed(&name));
        }
        Ok(tracks)
    }
}

/// A checked road CSV on a time grid: its times ([`TimedRoadCsv::next_time`]) and the heights
/// under the wheel there ([`TimedRoadCsv::read`]), the profile driven from its first sample at
/// the grid's speed; more wheels on the same file by [`TimedRoadCsv::tracks`].
pub struct TimedRoadCsv {
    rate_hz: f64,
    speed_mps: f64,
    samples: usize,
    start_m: f64,
    first_time_s: f64,
    tracks: Tracks,
    /// The wheel of [`TimedRoadCsv::read`] (added by its first call) and, on the file's own
    /// grid, the times' cursor.
    wheel: Option<usize>,
    time: Option<usize>,
    /// Times given so far.
    read: usize,
}

impl std::fmt::Debug for TimedRoadCsv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TimedRoadCsv").field("tracks", &self.tracks).field("samples", &self.samples).field("read", &self.read).finish()
    }
}

impl TimedRoadCsv {
    fn new(scan: &RoadCsvScan, grid: Grid, rate_hz: f64, speed_mps: f64, samples: usize) -> Result<Self, RoadError> {
        let mut tracks = scan.tracks()?;
        let time = match grid {
            Grid::File => Some(tracks.cursor()?),
            Grid::Uniform => None,
        };
        Ok(TimedRoadCsv {
            rate_hz,
            speed_mps,
            samples,
            start_m: scan.first_distance_m,
            first_time_s: scan.first_time_s,
            tracks,
            wheel: None,
            time,
            read: 0,
        })
    }

    /// Samples on the grid.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The grid's rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// The speed the road is driven at, m/s.
    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    /// The distance the grid starts at (the file's first), m.
    pub fn start_m(&self) -> f64 {
        self.start_m
    }

    /// The file read for more wheels: add a cursor ([`Tracks::cursor`]) per wheel before the
    /// first time is read (and use them instead of [`TimedRoadCsv::read`]).
    pub fn tracks(&mut self) -> &mut Tracks {
        &mut self.tracks
    }

    /// The next time of the grid from its start (s), `None` past its end.
    ///
    /// # Errors
    /// The file cannot be read again, or changed since it was checked.
    pub fn next_time(&mut self) -> Result<Option<f64>, RoadError> {
        if self.read == self.samples {
            return Ok(None);
        }
        let t = match self.time {
            Some(cursor) => {
                let node = self.tracks.row(self.read)?.ok_or_else(|| changed(self.tracks.rows.path()))?;
                self.tracks.set(cursor, self.read);
                node.time_s - self.first_time_s
            }
            None => self.read as f64 / self.rate_hz,
        };
        self.read += 1;
        Ok(Some(t))
    }

    /// Appends the heights (m) under the wheel at the next `count` times to `out` (fewer at the
    /// grid's end); returns how many.
    ///
    /// # Errors
    /// The file cannot be read again, or changed since it was checked.
    pub fn read(&mut self, count: usize, out: &mut Vec<f64>) -> Result<usize, RoadError> {
        let wheel = match self.wheel {
            Some(wheel) => wheel,
            None => *self.wheel.insert(self.tracks.cursor()?),
        };
        let mut read = 0;
        while read < count
            && let Some(t) = self.next_time()?
        {
            out.push(self.tracks.elevation_at(wheel, self.start_m + self.speed_mps * t)?);
            read += 1;
        }
        Ok(read)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::read_road_csv;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        path
    }

    /// The whole-file reader's heights on a time grid, as the command line computes them.
    fn whole(path: &Path, speed: Option<f64>, rate_hz: f64, tolerance: f64) -> Result<Vec<f64>, RoadError> {
        let file = read_road_csv(path, speed)?;
        let d0 = file.profile.distance_m[0];
        match &file.time_s {
            Some(time) => {
                file.uniform_time_step_s(tolerance)?;
                let duration = time[time.len() - 1] - time[0];
                let speed = speed.unwrap_or(file.profile.length_m() / duration);
                Ok(time.iter().map(|t| file.profile.elevation_at(d0 + speed * (t - time[0]))).collect())
            }
            None => Ok(file.profile.on_time_grid(speed.unwrap_or(10.0), rate_hz)?.elevation_m),
        }
    }

    fn streamed(path: &Path, speed: Option<f64>, rate_hz: f64, tolerance: f64, piece: usize) -> Result<Vec<f64>, RoadError> {
        let scan = RoadCsvScan::open(path, speed, tolerance)?;
        let mut road = match scan.on_file_grid(speed)? {
            Some(road) => road,
            None => scan.on_time_grid(speed.unwrap_or(10.0), rate_hz)?,
        };
        let mut out = Vec::new();
        while road.read(piece, &mut out)? > 0 {}
        assert_eq!(out.len(), road.samples());
        Ok(out)
    }

    /// Law: the streamed heights are the whole-file reader's bit for bit, on the three forms of
    /// a road CSV, uniform and uneven distances, speeds that sample finer and coarser than the
    /// file, and any piece length.
    #[test]
    fn streamed_heights_are_the_whole_files() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let n = 997;
        let z = |i: usize| 0.01 * (0.37 * i as f64).sin() + 1e-4 * i as f64;
        let mut timed = String::from("time_s,distance_m,elevation_m\n");
        let mut uneven = String::from("distance_m,elevation_m\n");
        let mut time_only = String::from("# a comment\ntime_s,elevation_m\n");
        for i in 0..n {
            timed.push_str(&format!("{:.9},{:.9},{:e}\n", i as f64 / 512.0, i as f64 * 0.02, z(i)));
            uneven.push_str(&format!("{:.6},{:e}\n", 0.05 * i as f64 + 0.01 * (i as f64).sqrt(), z(i)));
            time_only.push_str(&format!("{},{:e}\n", i as f64 / 100.0, z(i)));
            if i == 400 {
                time_only.push('\n');
            }
        }
        let cases = [
            (write(dir.path(), "timed.csv", &timed), None, 512.0),
            (write(dir.path(), "timed.csv", &timed), Some(7.3), 512.0),
            (write(dir.path(), "uneven.csv", &uneven), Some(10.0), 512.0),
            (write(dir.path(), "uneven.csv", &uneven), Some(31.0), 100.0),
            (write(dir.path(), "uneven.csv", &uneven), Some(1.0), 1000.0),
            (write(dir.path(), "time_only.csv", &time_only), Some(3.0), 512.0),
        ];
        for (path, speed, rate) in &cases {
            let expected = whole(path, *speed, *rate, 1e-3).expect("a valid road");
            for piece in [1, 7, 16_384] {
                let got = streamed(path, *speed, *rate, 1e-3, piece).expect("a valid road");
                assert_eq!(got.len(), expected.len(), "{path:?} {speed:?}");
                for (k, (a, b)) in got.iter().zip(&expected).enumerate() {
                    assert_eq!(a.to_bits(), b.to_bits(), "{path:?} {speed:?} sample {k}: {a} against {b}");
                }
            }
        }
    }

    /// A file cut short after its check is an error naming it, not a road held at its new end;
    /// a wheel added after reading began is refused.
    #[test]
    fn a_file_changed_after_its_check_is_an_error() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let rows: Vec<String> = (0..100).map(|i| format!("{},{:e}\n", i as f64 * 0.1, 0.01 * i as f64)).collect();
        let path = write(dir.path(), "road.csv", &format!("distance_m,elevation_m\n{}", rows.concat()));
        let scan = RoadCsvScan::open(&path, None, 1e-3).expect("a valid road");
        let mut road = scan.on_time_grid(1.0, 100.0).expect("a grid");
        let mut out = Vec::new();
        assert_eq!(road.read(50, &mut out).expect("the start is there"), 50);
        assert!(road.tracks().cursor().is_err());
        std::fs::write(&path, format!("distance_m,elevation_m\n{}", rows[..20].concat())).expect("write");
        let mut road = scan.on_time_grid(1.0, 100.0).expect("a grid");
        let e = road.read(road.samples(), &mut out).expect_err("a file cut short").to_string();
        assert!(e.contains("road.csv") && e.contains("changed"), "{e}");
    }

    /// Every bad file the whole-file reader refuses, the scan refuses with the same message.
    #[test]
    fn the_scan_refuses_what_the_whole_reader_refuses() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let mut long = String::from("distance_m,elevation_m\n");
        for i in 0..50 {
            long.push_str(&format!("{},0.0\n", if i < 30 { i as f64 * 0.1 } else { 1000.0 + i as f64 * 0.1 }));
        }
        let bad = [
            ("no_elevation.csv", "time_s,distance_m\n0,0\n1,1\n", None),
            ("no_distance.csv", "elevation_m\n0\n1\n", None),
            ("time_only.csv", "time_s,elevation_m\n0,0\n1,1\n", None),
            ("zero_speed.csv", "time_s,elevation_m\n0,0\n1,1\n", Some(0.0)),
            ("not_a_number.csv", "distance_m,elevation_m\n0,0\n1,x\n2,0\n", None),
            ("missing_column_and_bad_cell.csv", "time_s,distance_m\n0,0\n1,y\n", None),
            ("cells.csv", "distance_m,elevation_m\n0,0\n1\n", None),
            ("time_back.csv", "time_s,distance_m,elevation_m\n0,0,0\n1,1,0\n0.5,0.9,0\n", None),
            ("distance_back.csv", "time_s,distance_m,elevation_m\n0,0,0\n1,1,0\n2,1,0\n", None),
            ("one_row.csv", "distance_m,elevation_m\n0,0\n", None),
            ("header_only.csv", "distance_m,elevation_m\n", None),
            ("high.csv", "distance_m,elevation_m\n0,0\n1,2e4\n2,0\n", None),
            ("gap.csv", long.as_str(), Some(10.0)),
            ("uneven_time.csv", "time_s,distance_m,elevation_m\n0,0,0\n1,1,0\n2,2,0\n3.5,3,0\n4,4,0\n", None),
            ("time_only_back.csv", "time_s,elevation_m\n0,0\n1,0\n1,0\n", Some(2.0)),
        ];
        for (name, text, speed) in bad {
            let path = write(dir.path(), name, text);
            let expected = whole(&path, speed, 512.0, 1e-3).expect_err(name).to_string();
            let got = streamed(&path, speed, 512.0, 1e-3, 16).expect_err(name).to_string();
            assert_eq!(got, expected, "{name}");
        }
    }
}
