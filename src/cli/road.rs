//! `roadrec road generate | classify | iri | import`.

use super::{CliResult, Output, Path, check_output, usage};
use clap::{Args, Subcommand};
use roadrec_road::io::{ImportOptions, import, read_road_csv, write_road_csv};
use roadrec_road::iso8608::{IsoRoad, RoadClass};
use roadrec_road::shapes::Shape;
use roadrec_road::{Profile, classify, iri};
use serde_json::json;

#[derive(Debug, Subcommand)]
pub enum RoadCommand {
    /// Generate an ISO 8608 random road or a deterministic shape.
    Generate(GenerateArgs),
    /// Welch PSD fit over the ISO band: G_d(n0), class, waviness.
    Classify(ClassifyArgs),
    /// International Roughness Index (ASTM E1926), overall and per segment.
    Iri(IriArgs),
    /// Convert CSV, two-column text, ERD or OpenCRG to a road CSV on a time grid.
    Import(ImportArgs),
}

#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// ISO 8608 class A..H (geometric mean) or boundary A-B..G-H.
    #[arg(long, conflicts_with_all = ["gd_n0_m3", "shape"])]
    class: Option<String>,
    /// Any G_d(n0), m^3.
    #[arg(long = "gd-n0-m3", conflicts_with = "shape", allow_negative_numbers = true)]
    gd_n0_m3: Option<f64>,
    /// PSD waviness w.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    waviness: f64,
    /// Deterministic shape instead: bump (1-cos), ramp, sine, planks.
    #[arg(long)]
    shape: Option<String>,
    /// Shape height (bump, ramp, planks) or amplitude (sine), m.
    #[arg(long = "height-m", default_value_t = 0.05, allow_negative_numbers = true)]
    height_m: f64,
    /// Shape length: bump base, ramp rise, plank length, m.
    #[arg(long = "shape-length-m", default_value_t = 0.5, allow_negative_numbers = true)]
    shape_length_m: f64,
    /// Shape start, m.
    #[arg(long = "start-m", default_value_t = 5.0, allow_negative_numbers = true)]
    start_m: f64,
    /// Sine wavelength, m.
    #[arg(long = "wavelength-m", default_value_t = 5.0, allow_negative_numbers = true)]
    wavelength_m: f64,
    /// Plank pitch, m.
    #[arg(long = "pitch-m", default_value_t = 2.0, allow_negative_numbers = true)]
    pitch_m: f64,
    /// Number of planks.
    #[arg(long, default_value_t = 10)]
    count: usize,
    /// Road length, m.
    #[arg(long = "length-m", default_value_t = 250.0, allow_negative_numbers = true)]
    length_m: f64,
    /// Speed, m/s.
    #[arg(long = "speed-mps", value_parser = crate::cli::positive_number, allow_hyphen_values = true, default_value_t = 10.0)]
    speed_mps: f64,
    /// Sample rate, Hz.
    #[arg(long = "rate-hz", value_parser = crate::cli::positive_number, allow_hyphen_values = true, default_value_t = 512.0)]
    rate_hz: f64,
    /// Seed of the random phases.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output road CSV.
    #[arg(long)]
    out: Path,
}

#[derive(Debug, Args)]
pub struct FileArgs {
    /// Road file (road CSV, two-column text, ERD, OpenCRG).
    road: Path,
    /// Speed for time-only road CSVs, m/s.
    #[arg(long = "speed-mps", value_parser = crate::cli::positive_number, allow_hyphen_values = true)]
    speed_mps: Option<f64>,
    /// OpenCRG lateral offset of the long section, m.
    #[arg(long = "lateral-m", allow_hyphen_values = true)]
    lateral_m: Option<f64>,
}

#[derive(Debug, Args)]
pub struct ClassifyArgs {
    #[command(flatten)]
    file: FileArgs,
    /// The road's PSD with its two ISO fits over the class boundaries, PNG (and SVG and the
    /// curves as JSON beside it).
    #[arg(long)]
    plot: Option<Path>,
}

#[derive(Debug, Args)]
pub struct IriArgs {
    #[command(flatten)]
    file: FileArgs,
    /// Segment length, m.
    #[arg(long = "segment-m", allow_negative_numbers = true)]
    segment_m: Option<f64>,
}

#[derive(Debug, Args)]
pub struct ImportArgs {
    /// Input file.
    file: Path,
    /// Speed, m/s.
    #[arg(long = "speed-mps", value_parser = crate::cli::positive_number, allow_hyphen_values = true, default_value_t = 10.0)]
    speed_mps: f64,
    /// Sample rate, Hz.
    #[arg(long = "rate-hz", value_parser = crate::cli::positive_number, allow_hyphen_values = true, default_value_t = 512.0)]
    rate_hz: f64,
    /// OpenCRG lateral offset of the long section, m (default 0).
    #[arg(long = "lateral-m", allow_hyphen_values = true)]
    lateral_m: Option<f64>,
    /// ERD channel, 1-based.
    #[arg(long)]
    channel: Option<usize>,
    /// Remove the least-squares line (grade) before writing.
    #[arg(long)]
    detrend: bool,
    /// Envelope with a rigid tire of this radius, m (parry3d; with --envelope-width-m).
    #[arg(long = "envelope-radius-m", allow_negative_numbers = true)]
    envelope_radius_m: Option<f64>,
    /// Tire width for enveloping, m.
    #[arg(long = "envelope-width-m", default_value_t = 0.2, allow_negative_numbers = true)]
    envelope_width_m: f64,
    /// Output road CSV.
    #[arg(long)]
    out: Path,
}

pub fn run(command: &RoadCommand) -> CliResult<Output> {
    match command {
        RoadCommand::Generate(a) => generate(a),
        RoadCommand::Classify(a) => {
            if let Some(plot) = &a.plot {
                check_output(plot)?;
            }
            let profile = read_any(&a.file)?;
            let c = classify::classify(&profile)?;
            let mut text = format!("G_d(n0) = {:.4e} m^3, class {}, waviness {:.3}\n", c.gd_n0_m3, c.class, c.waviness);
            if let Some(plot) = &a.plot {
                let psd = classify::profile_psd(&profile)?;
                let n0 = roadrec_road::iso8608::N0_CYCLES_PER_M;
                let [lo, hi] = c.band_cycles_per_m;
                let fit = |gd: f64, w: f64| -> Vec<(f64, f64)> {
                    (0..=40).map(|k| lo * (hi / lo).powf(f64::from(k) / 40.0)).map(|n| (n, gd * (n / n0).powf(-w))).collect()
                };
                let curves = vec![
                    ("Welch PSD".to_string(), psd.frequency.iter().copied().zip(psd.density.iter().copied()).collect()),
                    (format!("ISO fit, waviness 2: class {}", c.class), fit(c.gd_n0_m3, 2.0)),
                    (format!("free fit, waviness {:.2}", c.waviness), fit(c.gd_n0_free_m3, c.waviness)),
                ];
                roadrec_study::plots::spectra(plot, &format!("{}: displacement PSD", a.file.road.display()), &curves)?;
                text.push_str(&format!("plot: {}\n", plot.display()));
            }
            Ok(Output {
                text,
                json: json!({ "gd_n0_m3": c.gd_n0_m3, "class": c.class, "waviness": c.waviness, "gd_n0_free_m3": c.gd_n0_free_m3, "band_cycles_per_m": c.band_cycles_per_m, "segments": c.segments, "length_m": profile.length_m() }),
            })
        }
        RoadCommand::Iri(a) => {
            let profile = read_any(&a.file)?;
            let result = iri::iri(&profile, a.segment_m)?;
            let mut text = format!("IRI {:.4} m/km over {:.2} m\n", result.iri_m_per_km, result.evaluated_length_m);
            for s in &result.segments {
                text.push_str(&format!("  {:>10.2} .. {:>10.2} m  {:.4} m/km\n", s.start_m, s.end_m, s.iri_m_per_km));
            }
            Ok(Output {
                text,
                json: json!({ "iri_m_per_km": result.iri_m_per_km, "evaluated_length_m": result.evaluated_length_m, "segments": result.segments }),
            })
        }
        RoadCommand::Import(a) => import_file(a),
    }
}

/// Reads a road file of any supported format as a distance profile.
pub fn read_any(a: &FileArgs) -> CliResult<Profile> {
    let options = ImportOptions { speed_mps: a.speed_mps, lateral_m: a.lateral_m, channel: None };
    Ok(import(&a.road, &options)?)
}

fn generate(a: &GenerateArgs) -> CliResult<Output> {
    check_output(&a.out)?;
    for (name, v) in [("--length-m", a.length_m), ("--speed-mps", a.speed_mps), ("--rate-hz", a.rate_hz)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(usage(format!("{name} {v}: must be a positive number")));
        }
    }
    let step = a.speed_mps / a.rate_hz;
    let (profile, description) = if let Some(shape) = &a.shape {
        let shape = match shape.as_str() {
            "bump" => Shape::Bump { height_m: a.height_m, length_m: a.shape_length_m, start_m: a.start_m },
            "ramp" => Shape::Ramp { height_m: a.height_m, length_m: a.shape_length_m, start_m: a.start_m },
            "sine" => Shape::Sine { amplitude_m: a.height_m, wavelength_m: a.wavelength_m, start_m: a.start_m },
            "planks" => {
                Shape::Planks { height_m: a.height_m, length_m: a.shape_length_m, pitch_m: a.pitch_m, start_m: a.start_m, count: a.count }
            }
            other => {
                return Err(usage(format!("--shape {other}: unknown shape; choose bump, ramp, sine or planks")));
            }
        };
        (shape.generate(a.length_m, step)?, json!({ "shape": format!("{shape:?}") }))
    } else {
        let gd = match (&a.class, a.gd_n0_m3) {
            (Some(class), _) => RoadClass::parse(class)?.gd_n0_m3(),
            (None, Some(gd)) => gd,
            (None, None) => return Err(usage("give --class, --gd-n0-m3 or --shape")),
        };
        let mut generator = IsoRoad::for_gd_n0(gd, a.seed);
        generator.waviness = a.waviness;
        (generator.generate(a.length_m, step)?, json!({ "gd_n0_m3": gd, "waviness": a.waviness, "seed": a.seed }))
    };
    let road = profile.on_time_grid(a.speed_mps, a.rate_hz)?;
    write_road_csv(&a.out, &road)?;
    let (min, max) = road.elevation_m.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &z| (lo.min(z), hi.max(z)));
    Ok(Output {
        text: format!(
            "wrote {} samples ({:.1} m, {:.2} s) to {}\n",
            road.time_s.len(),
            profile.length_m(),
            road.time_s[road.time_s.len() - 1],
            a.out.display()
        ),
        json: json!({ "out": a.out, "samples": road.time_s.len(), "length_m": profile.length_m(), "duration_s": road.time_s[road.time_s.len() - 1], "min_elevation_m": min, "max_elevation_m": max, "road": description }),
    })
}

fn import_file(a: &ImportArgs) -> CliResult<Output> {
    check_output(&a.out)?;
    let options = ImportOptions { speed_mps: Some(a.speed_mps), lateral_m: a.lateral_m, channel: a.channel };
    let mut profile = match a.envelope_radius_m {
        None => import(&a.file, &options)?,
        Some(radius) => {
            use roadrec_multibody::envelope::{envelope, surface_of_profile};
            let surface = if roadrec_road::io::detect(&a.file)? == roadrec_road::io::Format::Crg {
                roadrec_road::io::crg::read_crg_surface(&a.file)?
            } else {
                surface_of_profile(&import(&a.file, &options)?, 2.0 * a.envelope_width_m)
            };
            let lateral = if surface.v_m.len() == 2 && surface.path == "profile" { 0.0 } else { a.lateral_m.unwrap_or(0.0) };
            envelope(&surface, radius, a.envelope_width_m, lateral).map_err(|e| usage(format!("{}: {e}", a.file.display())))?
        }
    };
    if a.detrend {
        profile = profile.detrended();
    }
    let road = profile.on_time_grid(a.speed_mps, a.rate_hz)?;
    write_road_csv(&a.out, &road)?;
    Ok(Output {
        text: format!("wrote {} samples ({:.2} m) to {}\n", road.time_s.len(), profile.length_m(), a.out.display()),
        json: json!({ "out": a.out, "samples": road.time_s.len(), "length_m": profile.length_m(), "start_m": profile.distance_m[0] }),
    })
}

/// A road input on the command line.
#[derive(Debug, Args, Clone)]
pub struct RoadArgs {
    /// Road file; with time_s its grid is used, otherwise --speed-mps and --rate-hz.
    #[arg(long)]
    pub road: Path,
    /// Speed, m/s (needed for distance-only roads).
    #[arg(long = "speed-mps", value_parser = crate::cli::positive_number, allow_hyphen_values = true)]
    pub speed_mps: Option<f64>,
    /// Sample rate for distance-only roads, Hz.
    #[arg(long = "rate-hz", value_parser = crate::cli::positive_number, allow_hyphen_values = true, default_value_t = 512.0)]
    pub rate_hz: f64,
}

impl RoadArgs {
    /// The road on its time grid ([`timed_road`]).
    pub fn timed(&self) -> CliResult<TimedInput> {
        timed_road(&self.road, self.speed_mps, self.rate_hz)
    }

    /// The heights under the wheel on the road's time grid, read as they are needed
    /// ([`timed_heights`]).
    pub fn timed_heights(&self) -> CliResult<TimedHeights> {
        timed_heights(&self.road, self.speed_mps, self.rate_hz)
    }
}

/// The heights under the reference wheel on a road's time grid ([`TimedInput::heights`]),
/// read piece by piece: a road CSV streamed from its file, so that memory does not grow with
/// its length; the other formats read whole.
pub enum TimedHeights {
    /// A road CSV.
    Streamed(Box<roadrec_road::io::TimedRoadCsv>),
    /// Any other road file.
    Whole {
        /// Every height, m.
        heights: Vec<f64>,
        /// The grid's rate, Hz.
        rate_hz: f64,
        /// Heights read so far.
        read: usize,
    },
}

impl TimedHeights {
    /// Samples on the grid.
    pub fn samples(&self) -> usize {
        match self {
            TimedHeights::Streamed(road) => road.samples(),
            TimedHeights::Whole { heights, .. } => heights.len(),
        }
    }

    /// The grid's rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        match self {
            TimedHeights::Streamed(road) => road.rate_hz(),
            TimedHeights::Whole { rate_hz, .. } => *rate_hz,
        }
    }

    /// Appends the next `count` heights (m) to `out`, fewer at the grid's end; returns how many.
    ///
    /// # Errors
    /// A streamed file that cannot be read again or changed since it was checked.
    pub fn read(&mut self, count: usize, out: &mut Vec<f64>) -> CliResult<usize> {
        match self {
            TimedHeights::Streamed(road) => Ok(road.read(count, out)?),
            TimedHeights::Whole { heights, read, .. } => {
                let next = &heights[*read..(*read + count).min(heights.len())];
                out.extend_from_slice(next);
                *read += next.len();
                Ok(next.len())
            }
        }
    }
}

/// The road inputs of a linear model on the time grid of its road, a sample at a time
/// ([`ModelInputs::next`]), as [`TimedInput::model_inputs`] gives them, bit for bit: road CSVs
/// streamed from their files (each input its own reader, at its offset), other formats whole.
pub enum ModelInputs {
    /// Road CSVs: the grid on the first track's file, the second track's file when there is
    /// one, and per input its file (0 the first, 1 the second), cursor and offset (m).
    Streamed {
        /// The grid, reading the first track.
        grid: Box<roadrec_road::io::TimedRoadCsv>,
        /// The second track's file.
        right: Option<Box<roadrec_road::io::Tracks>>,
        /// Per input: file, cursor, offset along the road (m).
        wheels: Vec<(usize, usize, f64)>,
    },
    /// Any other road files.
    Whole {
        /// The grid.
        road: TimedInput,
        /// Every input, row-major.
        inputs: Vec<f64>,
        /// Samples given so far.
        read: usize,
    },
}

impl ModelInputs {
    /// The grid's rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        match self {
            ModelInputs::Streamed { grid, .. } => grid.rate_hz(),
            ModelInputs::Whole { road, .. } => road.rate_hz,
        }
    }

    /// The speed, m/s.
    pub fn speed_mps(&self) -> f64 {
        match self {
            ModelInputs::Streamed { grid, .. } => grid.speed_mps(),
            ModelInputs::Whole { road, .. } => road.speed_mps,
        }
    }

    /// The next sample's inputs into `row` (one per model road input) and its time (s), `None`
    /// past the grid's end.
    ///
    /// # Errors
    /// A streamed file that cannot be read again or changed since it was checked.
    pub fn next(&mut self, row: &mut [f64]) -> CliResult<Option<f64>> {
        match self {
            ModelInputs::Streamed { grid, right, wheels } => {
                let Some(t) = grid.next_time()? else { return Ok(None) };
                // `TimedInput::model_inputs`' distance, in its order
                let at = grid.start_m() + grid.speed_mps() * t;
                for (value, &(file, cursor, offset_m)) in row.iter_mut().zip(wheels.iter()) {
                    let tracks = match (file, right.as_deref_mut()) {
                        (1, Some(right)) => right,
                        _ => grid.tracks(),
                    };
                    *value = tracks.elevation_at(cursor, at + offset_m)?;
                }
                Ok(Some(t))
            }
            ModelInputs::Whole { road, inputs, read } => {
                let Some(&t) = road.time_s.get(*read) else { return Ok(None) };
                let m = row.len();
                row.copy_from_slice(&inputs[*read * m..(*read + 1) * m]);
                *read += 1;
                Ok(Some(t))
            }
        }
    }
}

/// The inputs of `model` driven over `left` (and `right`, the second track, else `left` again)
/// as the linear `simulate` takes them ([`ModelInputs`]).
pub fn model_inputs(left: &RoadArgs, right: Option<&std::path::Path>, model: &roadrec_linear::VehicleModel) -> CliResult<ModelInputs> {
    let is_csv = |path: &std::path::Path| -> CliResult<bool> { Ok(roadrec_road::io::detect(path)? == roadrec_road::io::Format::RoadCsv) };
    if is_csv(&left.road)? && right.map_or(Ok(true), is_csv)? {
        let scan = roadrec_road::io::RoadCsvScan::open(&left.road, left.speed_mps, crate::files::RATE_TOLERANCE)?;
        let grid = match scan.on_file_grid(left.speed_mps)? {
            Some(grid) => grid,
            None => {
                let speed =
                    left.speed_mps.ok_or_else(|| usage(format!("{}: distance-only road: give --speed-mps", left.road.display())))?;
                scan.on_time_grid(speed, left.rate_hz)?
            }
        };
        // the second track is read as a timed road at the first one's speed and rate
        let mut right = match right {
            Some(path) => {
                let right = roadrec_road::io::RoadCsvScan::open(path, Some(grid.speed_mps()), crate::files::RATE_TOLERANCE)?;
                if right.on_file_grid(Some(grid.speed_mps()))?.is_none() {
                    right.on_time_grid(grid.speed_mps(), grid.rate_hz())?;
                }
                Some(Box::new(right.tracks()?))
            }
            None => None,
        };
        let mut grid = Box::new(grid);
        let wheels = (0..model.roads())
            .map(|i| {
                Ok(match (model.road_track[i], right.as_deref_mut()) {
                    (0, _) | (_, None) => (0, grid.tracks().cursor()?, model.road_offsets_m[i]),
                    (_, Some(right)) => (1, right.cursor()?, model.road_offsets_m[i]),
                })
            })
            .collect::<CliResult<Vec<_>>>()?;
        return Ok(ModelInputs::Streamed { grid, right, wheels });
    }
    let road = left.timed()?;
    let right = match right {
        Some(path) => timed_road(&path.to_path_buf(), Some(road.speed_mps), road.rate_hz)?.profile,
        None => road.profile.clone(),
    };
    let inputs = road.model_inputs(model, &right);
    Ok(ModelInputs::Whole { road, inputs, read: 0 })
}

/// The heights of the road at `path` on its time grid, as [`timed_road`] and
/// [`TimedInput::heights`] give them, bit for bit: a road CSV is checked in one pass (the same
/// errors) and then read as the heights are asked for.
pub fn timed_heights(path: &Path, speed_mps: Option<f64>, rate_hz: f64) -> CliResult<TimedHeights> {
    if roadrec_road::io::detect(path)? == roadrec_road::io::Format::RoadCsv {
        let scan = roadrec_road::io::RoadCsvScan::open(path, speed_mps, crate::files::RATE_TOLERANCE)?;
        if let Some(road) = scan.on_file_grid(speed_mps)? {
            return Ok(TimedHeights::Streamed(Box::new(road)));
        }
        let speed = speed_mps.ok_or_else(|| usage(format!("{}: distance-only road: give --speed-mps", path.display())))?;
        return Ok(TimedHeights::Streamed(Box::new(scan.on_time_grid(speed, rate_hz)?)));
    }
    let road = timed_road(path, speed_mps, rate_hz)?;
    Ok(TimedHeights::Whole { heights: road.heights(), rate_hz: road.rate_hz, read: 0 })
}

/// A road file on a time grid: the file's own grid when it has `time_s` (it must be
/// uniform), else the profile driven at `speed_mps` and sampled at `rate_hz`.
pub struct TimedInput {
    pub time_s: Vec<f64>,
    pub rate_hz: f64,
    pub speed_mps: f64,
    pub profile: Profile,
}

impl TimedInput {
    /// The heights under the reference wheel on the time grid (one road input).
    pub fn heights(&self) -> Vec<f64> {
        let d0 = self.profile.distance_m[0];
        self.time_s.iter().map(|t| self.profile.elevation_at(d0 + self.speed_mps * t)).collect()
    }

    /// The road inputs of a linear `model` on the time grid, row-major: input `i` sees its
    /// track (this road, or `right` for the right track) at `distance(t) + offset_i` (rear
    /// wheels later).
    pub fn model_inputs(&self, model: &roadrec_linear::VehicleModel, right: &Profile) -> Vec<f64> {
        let roads = model.roads();
        let d0 = self.profile.distance_m[0];
        let mut out = Vec::with_capacity(self.time_s.len() * roads);
        for &t in &self.time_s {
            for i in 0..roads {
                let profile = if model.road_track[i] == 0 { &self.profile } else { right };
                out.push(profile.elevation_at(d0 + self.speed_mps * t + model.road_offsets_m[i]));
            }
        }
        out
    }
}

pub fn timed_road(path: &Path, speed_mps: Option<f64>, rate_hz: f64) -> CliResult<TimedInput> {
    let format = roadrec_road::io::detect(path)?;
    if format == roadrec_road::io::Format::RoadCsv {
        let file = read_road_csv(path, speed_mps)?;
        if let Some(time) = file.time_s.clone() {
            let step = file.uniform_time_step_s(crate::files::RATE_TOLERANCE)?;
            let duration = time[time.len() - 1] - time[0];
            let speed = speed_mps.unwrap_or(file.profile.length_m() / duration);
            // the profile in time: distance from the file, so elevations match samples exactly
            return Ok(TimedInput {
                time_s: time.iter().map(|t| t - time[0]).collect(),
                rate_hz: 1.0 / step,
                speed_mps: speed,
                profile: file.profile,
            });
        }
        let speed = speed_mps.ok_or_else(|| usage(format!("{}: distance-only road: give --speed-mps", path.display())))?;
        let road = file.profile.on_time_grid(speed, rate_hz)?;
        return Ok(TimedInput { time_s: road.time_s, rate_hz, speed_mps: speed, profile: file.profile });
    }
    let speed = speed_mps.ok_or_else(|| usage(format!("{}: a profile file without time: give --speed-mps", path.display())))?;
    let profile = import(path, &ImportOptions { speed_mps: Some(speed), ..Default::default() })?;
    let road = profile.on_time_grid(speed, rate_hz)?;
    Ok(TimedInput { time_s: road.time_s, rate_hz, speed_mps: speed, profile })
}
