//! Plots: recovered over true profile with the difference, PSDs with the ISO 8608 class bands,
//! the Bode diagram of the recovery system, and the rest. Each figure is drawn twice from the
//! same code, as `FILE.png` (plotters' bitmap back end and the DejaVu Sans font shipped in
//! `assets/`, no system font lookup) and as `FILE.svg` (vector, for papers). Each file is drawn
//! to a temporary name and renamed, so a failure leaves no half-written plot. Log axes are
//! labelled at their decades only (`0.001`, `0.01`, ..., `1e-5` below 0.001), linear axes
//! without `-0`; series longer than the figure can show are drawn as their min/max envelope.
//!
//! A figure whose data no table holds (PSDs, the Bode diagram, the x-y charts) also writes
//! what it draws as `FILE.json` beside it ([`write_data`]: title, then per panel its axis
//! labels and named series of `x`, `y`), so it can be redrawn elsewhere (the Python package
//! returns it). Profiles and fits draw columns their command writes as CSV.

use crate::StudyError;
use plotters::prelude::*;
use roadrec_signal::welch::Spectrum;
use std::path::Path;

const FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");
/// Most points drawn per curve: longer series are decimated by min/max pairs per bucket,
/// which keeps every extreme visible.
const MAX_POINTS: usize = 4000;

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // a font that fails to load leaves plotters without text: the plot still draws
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn fail(path: &Path, e: impl std::fmt::Debug) -> StudyError {
    StudyError::Output { path: path.display().to_string(), message: format!("cannot draw the plot: {e:?}") }
}

/// Draws into a temporary file beside `path`, then renames it into place.
fn with_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Result<(), StudyError>,
) -> Result<(), StudyError> {
    register_font();
    // the encoder picks the format from the extension, so the temporary ends in .png too
    let tmp = path.with_file_name(format!(".{}.tmp.png", path.file_stem().and_then(|s| s.to_str()).unwrap_or("plot")));
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(path, e))?;
        draw(&root)?;
        root.present().map_err(|e| fail(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| fail(path, e))
}

/// Draws into an SVG file beside `path`, via a temporary name.
fn with_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend, plotters::coord::Shift>) -> Result<(), StudyError>,
) -> Result<(), StudyError> {
    let svg = path.with_extension("svg");
    let tmp = svg.with_file_name(format!(".{}.tmp.svg", svg.file_stem().and_then(|s| s.to_str()).unwrap_or("plot")));
    {
        let root = SVGBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&svg, e))?;
        draw(&root)?;
        root.present().map_err(|e| fail(&svg, e))?;
    }
    std::fs::rename(&tmp, &svg).map_err(|e| fail(&svg, e))
}

/// Draws one figure to `path` as PNG and as SVG: the body is instantiated once per back end
/// (a macro, since a closure cannot be generic over the back end).
macro_rules! figure {
    ($path:expr, $size:expr, |$root:ident| $body:block) => {{
        with_png(&png_path($path), $size, |$root| $body)?;
        with_svg($path, $size, |$root| $body)
    }};
}

/// A log axis's label: the decades only, as plain numbers from 0.001 to 1e4 and in exponent
/// form beyond.
fn decade_label(v: &f64) -> String {
    let e = v.log10();
    if !v.is_finite() || *v <= 0.0 || (e - e.round()).abs() > 1e-6 {
        return String::new();
    }
    let k = e.round() as i32;
    if (-3..=4).contains(&k) { format!("{}", 10f64.powi(k)) } else { format!("1e{k}") }
}

/// A linear axis's label: the value to six significant digits, never `-0`.
fn linear_label(v: &f64) -> String {
    if *v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let digits = (6 - v.abs().log10().ceil() as i32).clamp(0, 12) as usize;
    let s = format!("{v:.digits$}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    if s == "-0" { "0".into() } else { s }
}

/// The min/max envelope of a series too long to draw point by point, as a closed polygon
/// (upper edge forward, lower edge back), or `None` when it fits.
fn envelope(x: &[f64], y: &[f64]) -> Option<Vec<(f64, f64)>> {
    if x.len() <= MAX_POINTS {
        return None;
    }
    let bucket = x.len().div_ceil(MAX_POINTS / 2);
    let mut upper = Vec::new();
    let mut lower = Vec::new();
    for (xs, ys) in x.chunks(bucket).zip(y.chunks(bucket)) {
        let mid = xs[xs.len() / 2];
        let (lo, hi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        upper.push((mid, hi));
        lower.push((mid, lo));
    }
    lower.reverse();
    upper.extend(lower);
    Some(upper)
}

/// A series as a line, or as its filled min/max envelope when it is too long to show.
fn trace<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>,
    x: &[f64],
    y: &[f64],
    colour: RGBColor,
    width: u32,
    path: &Path,
) -> Result<(), StudyError> {
    match envelope(x, y) {
        Some(polygon) => {
            // each bucket's span as a vertical stroke, and the two edges: a band a pixel wide
            // or more everywhere (a filled polygon that thin rasterises with gaps)
            let half = polygon.len() / 2;
            let (upper, lower) = polygon.split_at(half);
            let strokes = upper.iter().zip(lower.iter().rev()).map(|(u, l)| PathElement::new(vec![*u, *l], colour.stroke_width(width)));
            chart.draw_series(strokes).map_err(|e| fail(path, e))?;
            for edge in [upper.to_vec(), lower.to_vec()] {
                chart.draw_series(LineSeries::new(edge, colour.stroke_width(width))).map_err(|e| fail(path, e))?;
            }
            Ok(())
        }
        None => chart
            .draw_series(LineSeries::new(x.iter().copied().zip(y.iter().copied()), colour.stroke_width(width)))
            .map(|_| ())
            .map_err(|e| fail(path, e)),
    }
}

/// A legend entry without points.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>,
    label: &str,
    colour: RGBColor,
    path: &Path,
) -> Result<(), StudyError> {
    chart
        .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
        .map_err(|e| fail(path, e))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    Ok(())
}

fn decimate(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    if x.len() <= MAX_POINTS {
        return x.iter().copied().zip(y.iter().copied()).collect();
    }
    let bucket = x.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for (xs, ys) in x.chunks(bucket).zip(y.chunks(bucket)) {
        let (imin, imax) =
            ys.iter().enumerate().fold((0, 0), |(a, b), (i, v)| (if *v < ys[a] { i } else { a }, if *v > ys[b] { i } else { b }));
        let (first, second) = if imin < imax { (imin, imax) } else { (imax, imin) };
        out.push((xs[first], ys[first]));
        out.push((xs[second], ys[second]));
    }
    out
}

fn range(values: &[f64]) -> (f64, f64) {
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let pad = 0.05 * (hi - lo).max(1e-9);
    (lo - pad, hi + pad)
}

/// Measured against fitted accelerations, one panel per channel, over a window of at most
/// [`FIT_WINDOW_S`] from the middle of the record (the whole record is too dense to read).
///
/// # Errors
/// Drawing or file failures.
pub fn fit(path: &Path, title: &str, time_s: &[f64], channels: &[(String, Vec<f64>, Vec<f64>)]) -> Result<(), StudyError> {
    let n = time_s.len();
    let span = time_s[n - 1] - time_s[0];
    let (t_lo, t_hi) = if span > FIT_WINDOW_S {
        let mid = time_s[0] + 0.5 * span;
        (mid - 0.5 * FIT_WINDOW_S, mid + 0.5 * FIT_WINDOW_S)
    } else {
        (time_s[0], time_s[n - 1])
    };
    let (a, b) = (time_s.partition_point(|t| *t < t_lo), time_s.partition_point(|t| *t <= t_hi).max(1));
    let panel = 360;
    figure!(path, (1400, 60 + panel * channels.len() as u32), |root| {
        let (head, body) = root.split_vertically(60);
        head.titled(&format!("{title}: measured and fitted accelerations"), ("sans-serif", 26)).map_err(|e| fail(path, e))?;
        let panels = body.split_evenly((channels.len(), 1));
        for (area, (name, measured, fitted)) in panels.iter().zip(channels) {
            let rms = (measured.iter().zip(fitted).map(|(m, f)| (m - f).powi(2)).sum::<f64>() / n as f64).sqrt();
            let window: Vec<f64> = measured[a..b].iter().chain(&fitted[a..b]).copied().collect();
            let (y0, y1) = range(&window);
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{name}: residual RMS {rms:.3e} m/s^2 over the record"), ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(80)
                .build_cartesian_2d(time_s[a]..time_s[b - 1], y0..y1)
                .map_err(|e| fail(path, e))?;
            chart
                .configure_mesh()
                .x_label_formatter(&linear_label)
                .y_label_formatter(&linear_label)
                .x_desc("time (s)")
                .y_desc("acceleration (m/s^2)")
                .draw()
                .map_err(|e| fail(path, e))?;
            trace(&mut chart, &time_s[a..b], &measured[a..b], BLUE, 2, path)?;
            trace(&mut chart, &time_s[a..b], &fitted[a..b], RED, 1, path)?;
            legend(&mut chart, "measured", BLUE, path)?;
            legend(&mut chart, "fitted", RED, path)?;
            chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.85)).draw().map_err(|e| fail(path, e))?;
        }
        Ok(())
    })
}

/// Channels over a common axis, one panel each (`simulate --plot`: each sensor's acceleration
/// over time), a series longer than the figure can show drawn as its min/max envelope.
///
/// # Errors
/// Drawing or file failures.
pub fn channels(path: &Path, title: &str, x: &[f64], x_label: &str, channels: &[(String, Vec<f64>)]) -> Result<(), StudyError> {
    if x.len() < 2 || channels.is_empty() {
        return Ok(());
    }
    let panel = 320;
    figure!(path, (1400, 60 + panel * channels.len() as u32), |root| {
        let (head, body) = root.split_vertically(60);
        head.titled(title, ("sans-serif", 26)).map_err(|e| fail(path, e))?;
        let panels = body.split_evenly((channels.len(), 1));
        for (area, (name, y)) in panels.iter().zip(channels) {
            let rms = (y.iter().map(|v| v * v).sum::<f64>() / y.len().max(1) as f64).sqrt();
            let (y0, y1) = range(y);
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{name}: RMS {rms:.4}"), ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(80)
                .build_cartesian_2d(x[0]..x[x.len() - 1], y0..y1)
                .map_err(|e| fail(path, e))?;
            chart
                .configure_mesh()
                .x_label_formatter(&linear_label)
                .y_label_formatter(&linear_label)
                .x_desc(x_label)
                .y_desc(name.as_str())
                .draw()
                .map_err(|e| fail(path, e))?;
            trace(&mut chart, x, y, BLUE, 1, path)?;
        }
        Ok(())
    })
}

/// The longest window [`fit`] draws, s.
pub const FIT_WINDOW_S: f64 = 4.0;

/// Recovered over true profile (top) and their difference in mm (bottom).
///
/// # Errors
/// Drawing or file failures.
pub fn profile(path: &Path, name: &str, distance_m: &[f64], truth: &[f64], recovered: &[f64]) -> Result<(), StudyError> {
    figure!(path, (1400, 900), |root| {
        let (top, bottom) = root.split_vertically(560);
        let (x0, x1) = (distance_m[0], distance_m[distance_m.len() - 1]);
        let (y0, y1) = range(&truth.iter().chain(recovered).copied().collect::<Vec<_>>());
        let mut chart = ChartBuilder::on(&top)
            .caption(format!("{name}: recovered and true road"), ("sans-serif", 26))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_label_formatter(&linear_label)
            .y_label_formatter(&linear_label)
            .x_desc("distance (m)")
            .y_desc("elevation (m)")
            .draw()
            .map_err(|e| fail(path, e))?;
        trace(&mut chart, distance_m, truth, BLUE, 2, path)?;
        trace(&mut chart, distance_m, recovered, RED, 1, path)?;
        legend(&mut chart, "true", BLUE, path)?;
        legend(&mut chart, "recovered", RED, path)?;
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.85)).draw().map_err(|e| fail(path, e))?;
        let diff: Vec<f64> = recovered.iter().zip(truth).map(|(u, w)| 1e3 * (u - w)).collect();
        let (d0, d1) = range(&diff);
        let mut chart = ChartBuilder::on(&bottom)
            .caption("difference recovered - true (mm)", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, d0..d1)
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_label_formatter(&linear_label)
            .y_label_formatter(&linear_label)
            .x_desc("distance (m)")
            .y_desc("difference (mm)")
            .draw()
            .map_err(|e| fail(path, e))?;
        trace(&mut chart, distance_m, &diff, BLACK, 1, path)?;
        Ok(())
    })
}

/// Recovered road with its 2-sigma band over the true road (top) and the error with the band
/// (bottom), mm.
///
/// # Errors
/// Drawing or file failures.
pub fn band(path: &Path, name: &str, distance_m: &[f64], truth: &[f64], recovered: &[f64], sigma: &[f64]) -> Result<(), StudyError> {
    let along = |v: &[f64]| distance_m.iter().copied().zip(v.iter().copied()).collect::<Vec<_>>();
    let series = vec![("true_m".into(), along(truth)), ("recovered_m".into(), along(recovered)), ("sigma_m".into(), along(sigma))];
    write_data(path, &format!("{name}: recovered road and its 1-sigma"), &[Panel { x_label: "distance (m)", y_label: "m", series }])?;
    figure!(path, (1400, 900), |root| {
        let (top, bottom) = root.split_vertically(560);
        let (x0, x1) = (distance_m[0], distance_m[distance_m.len() - 1]);
        let mm = |v: &[f64]| v.iter().map(|x| 1e3 * x).collect::<Vec<_>>();
        let (truth, recovered, sigma) = (mm(truth), mm(recovered), mm(sigma));
        let upper: Vec<f64> = recovered.iter().zip(&sigma).map(|(u, s)| u + 2.0 * s).collect();
        let lower: Vec<f64> = recovered.iter().zip(&sigma).map(|(u, s)| u - 2.0 * s).collect();
        let (y0, y1) = range(&truth.iter().chain(&upper).chain(&lower).copied().collect::<Vec<_>>());
        let mut chart = ChartBuilder::on(&top)
            .caption(name, ("sans-serif", 26))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_label_formatter(&linear_label)
            .y_label_formatter(&linear_label)
            .x_desc("distance (m)")
            .y_desc("elevation (mm)")
            .draw()
            .map_err(|e| fail(path, e))?;
        let grey = RGBColor(190, 190, 190);
        for (edge, label) in [(&upper, "recovered +- 2 sigma"), (&lower, "")] {
            let s = chart.draw_series(LineSeries::new(decimate(distance_m, edge), grey)).map_err(|e| fail(path, e))?;
            if !label.is_empty() {
                s.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
            }
        }
        trace(&mut chart, distance_m, &truth, BLUE, 2, path)?;
        trace(&mut chart, distance_m, &recovered, RED, 1, path)?;
        legend(&mut chart, "true", BLUE, path)?;
        legend(&mut chart, "recovered", RED, path)?;
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.85)).draw().map_err(|e| fail(path, e))?;
        let diff: Vec<f64> = recovered.iter().zip(&truth).map(|(u, w)| u - w).collect();
        let two: Vec<f64> = sigma.iter().map(|s| 2.0 * s).collect();
        let minus: Vec<f64> = two.iter().map(|s| -s).collect();
        let (d0, d1) = range(&diff.iter().chain(&two).chain(&minus).copied().collect::<Vec<_>>());
        let mut chart = ChartBuilder::on(&bottom)
            .caption("error recovered - true, and +- 2 sigma (mm)", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, d0..d1)
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_label_formatter(&linear_label)
            .y_label_formatter(&linear_label)
            .x_desc("distance (m)")
            .y_desc("mm")
            .draw()
            .map_err(|e| fail(path, e))?;
        for edge in [&two, &minus] {
            chart.draw_series(LineSeries::new(decimate(distance_m, edge), grey)).map_err(|e| fail(path, e))?;
        }
        trace(&mut chart, distance_m, &diff, BLACK, 1, path)?;
        Ok(())
    })
}

/// Both PSDs on log-log axes in cycles/m, with the ISO 8608 class boundaries.
///
/// # Errors
/// Drawing or file failures.
pub fn psd(path: &Path, name: &str, truth: &Spectrum, recovered: &Spectrum) -> Result<(), StudyError> {
    let spectrum = |s: &Spectrum| s.frequency.iter().copied().zip(s.density.iter().copied()).collect::<Vec<_>>();
    spectra(
        path,
        &format!("{name}: displacement PSD"),
        &[("true".to_string(), spectrum(truth)), ("recovered".to_string(), spectrum(recovered))],
    )
}

/// Displacement PSDs `(n cycles/m, Gd m^3)` over the ISO 8608 class boundaries and letters,
/// the first curve drawn heavier (`road classify --plot`: the road's PSD and its fits; the
/// study: true and recovered).
///
/// # Errors
/// Drawing or file failures.
pub fn spectra(path: &Path, title: &str, curves: &[(String, Vec<(f64, f64)>)]) -> Result<(), StudyError> {
    write_data(path, title, &[Panel { x_label: "spatial frequency n (cycles/m)", y_label: "Gd(n) (m^3)", series: curves.to_vec() }])?;
    figure!(path, (1200, 900), |root| {
        let (n0, n1) = (0.01f64, 10.0f64);
        let (g0, g1) = (1e-12f64, 1e-1f64);
        let mut chart = ChartBuilder::on(root)
            .caption(format!("{title} and ISO 8608 classes"), ("sans-serif", 26))
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d((n0..n1).log_scale(), (g0..g1).log_scale())
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_desc("spatial frequency n (cycles/m)")
            .y_desc("Gd(n) (m^3)")
            .x_label_formatter(&decade_label)
            .y_label_formatter(&decade_label)
            .draw()
            .map_err(|e| fail(path, e))?;
        // class boundaries A/B .. G/H and the class letters between them
        let letters = ["A", "B", "C", "D", "E", "F", "G", "H"];
        for k in 0..7 {
            let gd = 32e-6 * 4f64.powi(k);
            let line = [(n0, gd * (n0 / 0.1f64).powi(-2)), (n1, gd * (n1 / 0.1f64).powi(-2))];
            chart.draw_series(LineSeries::new(line, BLACK.mix(0.35))).map_err(|e| fail(path, e))?;
        }
        for (k, letter) in letters.iter().enumerate() {
            let gd = 16e-6 * 4f64.powi(k as i32) * (0.03f64 / 0.1).powi(-2);
            if gd < g1 && gd > g0 {
                chart
                    .draw_series([Text::new(letter.to_string(), (0.03, gd), ("sans-serif", 20).into_font().color(&BLACK.mix(0.6)))])
                    .map_err(|e| fail(path, e))?;
            }
        }
        let colours = [BLUE, RED, GREEN, MAGENTA, CYAN];
        for (k, (name, curve)) in curves.iter().enumerate() {
            let colour = colours[k % colours.len()];
            let points: Vec<(f64, f64)> = curve.iter().copied().filter(|(f, d)| *f >= n0 && *f <= n1 && *d > g0).collect();
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(if k == 0 { 2 } else { 1 })))
                .map_err(|e| fail(path, e))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.85)).draw().map_err(|e| fail(path, e))?;
        Ok(())
    })
}

/// Bode diagram: magnitude (dB) and phase (deg) of the overall response.
///
/// # Errors
/// Drawing or file failures.
pub fn bode(path: &Path, points: &[(f64, f64, f64)]) -> Result<(), StudyError> {
    write_data(
        path,
        "recovery system: road -> recovered road",
        &[
            Panel {
                x_label: "frequency (Hz)",
                y_label: "magnitude",
                series: vec![("magnitude".into(), points.iter().map(|p| (p.0, p.1)).collect())],
            },
            Panel {
                x_label: "frequency (Hz)",
                y_label: "phase (deg)",
                series: vec![("phase".into(), points.iter().map(|p| (p.0, p.2)).collect())],
            },
        ],
    )?;
    figure!(path, (1200, 900), |root| {
        let (top, bottom) = root.split_vertically(450);
        let (f0, f1) = (points[0].0, points[points.len() - 1].0);
        let db: Vec<f64> = points.iter().map(|p| 20.0 * p.1.log10()).collect();
        let (d0, d1) = range(&db);
        let mut chart = ChartBuilder::on(&top)
            .caption("recovery system: road -> recovered road", ("sans-serif", 26))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d((f0..f1).log_scale(), d0.min(-1.0)..d1.max(1.0))
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc("magnitude (dB)")
            .x_label_formatter(&decade_label)
            .y_label_formatter(&linear_label)
            .draw()
            .map_err(|e| fail(path, e))?;
        chart
            .draw_series(LineSeries::new(points.iter().zip(&db).map(|(p, d)| (p.0, *d)), BLUE.stroke_width(2)))
            .map_err(|e| fail(path, e))?;
        let phase: Vec<f64> = points.iter().map(|p| p.2).collect();
        let (p0, p1) = range(&phase);
        let mut chart = ChartBuilder::on(&bottom)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d((f0..f1).log_scale(), p0.min(-5.0)..p1.max(5.0))
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc("phase (deg)")
            .x_label_formatter(&decade_label)
            .y_label_formatter(&linear_label)
            .draw()
            .map_err(|e| fail(path, e))?;
        chart.draw_series(LineSeries::new(points.iter().map(|p| (p.0, p.2)), RED.stroke_width(2))).map_err(|e| fail(path, e))?;
        Ok(())
    })
}

/// One panel of a figure's data: axis labels and named `(x, y)` series.
pub struct Panel<'a> {
    /// The x axis label.
    pub x_label: &'a str,
    /// The y axis label.
    pub y_label: &'a str,
    /// Named series, as drawn (before decimation).
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

/// Writes the data a figure draws beside it as `FILE.json`, atomically: `{"title", "panels":
/// [{"x_label", "y_label", "series": [{"name", "x": [...], "y": [...]}]}]}` (a value that is
/// not finite is `null`).
///
/// # Errors
/// The file cannot be written.
pub fn write_data(path: &Path, title: &str, panels: &[Panel]) -> Result<(), StudyError> {
    let panels: Vec<serde_json::Value> = panels
        .iter()
        .map(|p| {
            let series: Vec<serde_json::Value> = p
                .series
                .iter()
                .map(|(name, points)| {
                    serde_json::json!({ "name": name, "x": points.iter().map(|q| q.0).collect::<Vec<_>>(), "y": points.iter().map(|q| q.1).collect::<Vec<_>>() })
                })
                .collect();
            serde_json::json!({ "x_label": p.x_label, "y_label": p.y_label, "series": series })
        })
        .collect();
    let text = serde_json::json!({ "title": title, "panels": panels }).to_string();
    let json = path.with_extension("json");
    roadrec_road::io::write_atomic(&json, text.as_bytes())
        .map_err(|e| StudyError::Output { path: json.display().to_string(), message: e.to_string() })
}

fn png_path(path: &Path) -> std::path::PathBuf {
    path.with_extension("png")
}

// after `figure!`, which the charts use
mod charts;
pub use charts::{convergence, gains_check, lines, loglog, work_precision};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_axes_are_labelled_at_decades_and_linear_axes_without_minus_zero() {
        assert_eq!(decade_label(&0.001), "0.001");
        assert_eq!(decade_label(&1.0), "1");
        assert_eq!(decade_label(&100.0), "100");
        assert_eq!(decade_label(&1e-5), "1e-5");
        assert_eq!(decade_label(&2e-3), "");
        assert_eq!(linear_label(&-0.0), "0");
        assert_eq!(linear_label(&-1e-17), "0");
        assert_eq!(linear_label(&-20.0), "-20");
        assert_eq!(linear_label(&0.0589), "0.0589");
    }

    #[test]
    fn a_long_series_becomes_its_envelope() {
        let x: Vec<f64> = (0..20_000).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| (v * 0.37).sin()).collect();
        let polygon = envelope(&x, &y).unwrap();
        assert!(polygon.len() <= MAX_POINTS + 2);
        let top = polygon.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        let bottom = polygon.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!(top > 0.999 && bottom < -0.999);
        assert!(envelope(&x[..100], &y[..100]).is_none());
    }

    #[test]
    fn every_figure_is_written_as_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.png");
        let x: Vec<f64> = (0..10_000).map(|k| f64::from(k) * 0.01).collect();
        let y: Vec<f64> = x.iter().map(|v| v.sin() * 1e-3).collect();
        profile(&path, "test", &x, &y, &y).unwrap();
        assert!(path.exists() && dir.path().join("f.svg").exists());
        let svg = std::fs::read_to_string(dir.path().join("f.svg")).unwrap();
        assert!(svg.contains("<svg") && !svg.contains(">-0<"));
    }
}
