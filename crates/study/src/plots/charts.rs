//! The x-y charts: work-precision, convergence, log-log and linear line charts, and the gain
//! check over wheel travel.

use super::*;

/// Work-precision diagram: max difference from the reference (mm) against wall time (s), one
/// series per method, log-log.
///
/// # Errors
/// Drawing or file failures.
pub fn work_precision(path: &Path, title: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<(), StudyError> {
    loglog(path, title, "wall time (s)", y_label, series)
}

/// A search's convergence: the best penalty so far against the evaluation (log x, linear y).
///
/// # Errors
/// Drawing or file failures.
pub fn convergence(path: &Path, title: &str, points: &[(f64, f64)]) -> Result<(), StudyError> {
    if points.is_empty() {
        return Ok(());
    }
    write_data(
        path,
        title,
        &[Panel { x_label: "evaluation", y_label: "best penalty", series: vec![("best penalty".into(), points.to_vec())] }],
    )?;
    let x1 = points.iter().map(|p| p.0).fold(1.0, f64::max);
    let (y0, y1) = range(&points.iter().map(|p| p.1).collect::<Vec<_>>());
    figure!(path, (1200, 800), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 26))
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d((1.0..x1 * 1.2).log_scale(), y0..y1)
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_label_formatter(&decade_label)
            .y_label_formatter(&linear_label)
            .x_desc("evaluation")
            .y_desc("best penalty")
            .draw()
            .map_err(|e| fail(path, e))?;
        chart.draw_series(LineSeries::new(points.to_vec(), BLUE.stroke_width(2))).map_err(|e| fail(path, e))?;
        Ok(())
    })
}

/// Named series on log-log axes, markers at the points (non-positive points left out).
///
/// # Errors
/// Drawing or file failures.
pub fn loglog(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<(), StudyError> {
    let all: Vec<(f64, f64)> = series.iter().flat_map(|(_, p)| p.iter().copied()).filter(|(t, e)| *t > 0.0 && *e > 0.0).collect();
    if all.is_empty() {
        return Ok(());
    }
    write_data(path, title, &[Panel { x_label, y_label, series: series.to_vec() }])?;
    let (t0, t1) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (e0, e1) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
    figure!(path, (1200, 900), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 26))
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d((t0 / 1.5..t1 * 1.5).log_scale(), (e0 / 3.0..e1 * 3.0).log_scale())
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(if t1 / t0 >= 4.0 { &decade_label } else { &linear_label })
            .y_label_formatter(if e1 / e0 >= 1.2 { &decade_label } else { &linear_label })
            .draw()
            .map_err(|e| fail(path, e))?;
        let colours = [BLUE, RED, GREEN, MAGENTA];
        for (k, (name, points)) in series.iter().enumerate() {
            let colour = colours[k % colours.len()];
            let points: Vec<(f64, f64)> = points.iter().copied().filter(|(t, e)| *t > 0.0 && *e > 0.0).collect();
            chart
                .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
                .map_err(|e| fail(path, e))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
            chart.draw_series(points.iter().map(|p| Circle::new(*p, 5, colour.filled()))).map_err(|e| fail(path, e))?;
        }
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.85)).draw().map_err(|e| fail(path, e))?;
        Ok(())
    })
}

/// Series on linear axes, the first as a line, the others as lines with points.
///
/// # Errors
/// Drawing or file failures.
pub fn lines(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<(), StudyError> {
    let all: Vec<(f64, f64)> = series.iter().flat_map(|(_, p)| p.iter().copied()).collect();
    if all.is_empty() {
        return Ok(());
    }
    write_data(path, title, &[Panel { x_label, y_label, series: series.to_vec() }])?;
    let (x0, x1) = range(&all.iter().map(|p| p.0).collect::<Vec<_>>());
    let (y0, y1) = range(&all.iter().map(|p| p.1).collect::<Vec<_>>());
    figure!(path, (1200, 800), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 26))
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&linear_label)
            .y_label_formatter(&linear_label)
            .draw()
            .map_err(|e| fail(path, e))?;
        let colours = [BLUE, RED, GREEN, MAGENTA];
        for (k, (name, points)) in series.iter().enumerate() {
            let colour = colours[k % colours.len()];
            chart
                .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
                .map_err(|e| fail(path, e))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
            if k > 0 {
                chart.draw_series(points.iter().map(|p| Circle::new(*p, 5, colour.filled()))).map_err(|e| fail(path, e))?;
            }
        }
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.85)).draw().map_err(|e| fail(path, e))?;
        Ok(())
    })
}

/// A gain check over the wheel travel: the least damping ratio of the non-drift recovery
/// poles predicted at each travel (top; green stable, red unstable) and the co-simulated
/// recovery's error against the travel the wheel had at that sample (bottom, mm, log scale:
/// the largest error per 1/200 of the travel range).
///
/// # Errors
/// Drawing or file failures.
pub fn gains_check(path: &Path, name: &str, predicted: &[(f64, f64, bool)], trace: &[(f64, f64, bool)]) -> Result<(), StudyError> {
    let xs: Vec<f64> = predicted.iter().map(|p| p.0).chain(trace.iter().map(|t| t.0)).filter(|x| x.is_finite()).collect();
    if xs.is_empty() {
        return Ok(());
    }
    let (x0, x1) = range(&xs.iter().map(|x| x * 1e3).collect::<Vec<_>>());
    // the largest error per bucket of travel
    let buckets = 200;
    // before and after the recovery diverged (after it, the error no longer belongs to the
    // travel the wheel is at)
    let mut worst = [vec![0.0f64; buckets], vec![0.0f64; buckets]];
    for &(t, e, before) in trace {
        if t.is_finite() && e.is_finite() {
            let i = (((t * 1e3 - x0) / (x1 - x0)) * buckets as f64).floor().clamp(0.0, (buckets - 1) as f64) as usize;
            let w = &mut worst[usize::from(!before)][i];
            *w = w.max(e * 1e3);
        }
    }
    let points = |w: &[f64]| -> Vec<(f64, f64)> {
        w.iter().enumerate().filter(|(_, e)| **e > 0.0).map(|(i, e)| (x0 + (i as f64 + 0.5) * (x1 - x0) / buckets as f64, *e)).collect()
    };
    let (errors, after) = (points(&worst[0]), points(&worst[1]));
    write_data(
        path,
        &format!("{name}: gain check over the wheel travel"),
        &[
            Panel {
                x_label: "wheel travel (m)",
                y_label: "least damping ratio (stable 1, unstable 0 in `stable`)",
                series: vec![
                    ("min_damping_ratio".into(), predicted.iter().map(|p| (p.0, p.1)).collect()),
                    ("stable".into(), predicted.iter().map(|p| (p.0, if p.2 { 1.0 } else { 0.0 })).collect()),
                ],
            },
            Panel {
                x_label: "wheel travel (mm)",
                y_label: "largest co-simulated error per 1/200 of the travel (mm)",
                series: vec![("before divergence".into(), errors.clone()), ("after divergence".into(), after.clone())],
            },
        ],
    )?;
    figure!(path, (1400, 900), |root| {
        let (top, bottom) = root.split_vertically(430);
        let dampings: Vec<f64> = predicted.iter().map(|p| p.1).collect();
        let (d0, d1) = range(&dampings);
        let mut chart = ChartBuilder::on(&top)
            .caption(format!("{name}: predicted least damping of the recovery poles"), ("sans-serif", 24))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, d0..d1)
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_label_formatter(&linear_label)
            .y_label_formatter(&linear_label)
            .x_desc("wheel travel (mm)")
            .y_desc("least damping ratio")
            .draw()
            .map_err(|e| fail(path, e))?;
        chart
            .draw_series(
                predicted.iter().map(|&(t, d, stable)| Circle::new((t * 1e3, d), 6, if stable { GREEN.filled() } else { RED.filled() })),
            )
            .map_err(|e| fail(path, e))?;
        if errors.is_empty() && after.is_empty() {
            return Ok(());
        }
        let (e0, e1) = errors.iter().chain(&after).fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let mut chart = ChartBuilder::on(&bottom)
            .caption("nonlinear co-simulation: largest recovery error at each travel (mm)", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, (e0 / 2.0..e1 * 2.0).log_scale())
            .map_err(|e| fail(path, e))?;
        chart
            .configure_mesh()
            .x_desc("wheel travel (mm)")
            .y_desc("error (mm)")
            .x_label_formatter(&linear_label)
            .y_label_formatter(&decade_label)
            .draw()
            .map_err(|e| fail(path, e))?;
        chart
            .draw_series(errors.iter().map(|p| Circle::new(*p, 3, BLUE.filled())))
            .map_err(|e| fail(path, e))?
            .label("before any divergence")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, BLUE.filled()));
        if !after.is_empty() {
            chart
                .draw_series(after.iter().map(|p| Circle::new(*p, 3, RED.mix(0.5).filled())))
                .map_err(|e| fail(path, e))?
                .label("after the recovery diverged")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, RED.mix(0.5).filled()));
        }
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.85)).draw().map_err(|e| fail(path, e))?;
        Ok(())
    })
}
