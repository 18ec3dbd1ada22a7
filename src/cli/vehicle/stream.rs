//! `recover` sample by sample from the file to the output, memory independent of the
//! recording's length: a linear model's controller one sample at a time, a multibody or reduced
//! corner's sampled recovery in pieces of [`PIECE_SAMPLES`]. Taken when nothing needs the whole
//! record (no `--truth`, `--highpass-hz`, added noise, smoother, or gains tuned on the
//! recording).

use super::super::coupled::{partial_path, progress_bar, settling_time_s, statistics_json};
use super::super::{CliError, CliResult, Kind, Output, usage};
use super::RecoverArgs;
use crate::files::RecordingStream;
use roadrec_coupling::cosim::{Formulation, Resume, recover_sampled_from};
use roadrec_coupling::integrate::Statistics;
use roadrec_linear::VehicleModel;
use roadrec_linear::recovery::{LinearRecovery, RecoveryStepper, SampledLinearRecovery};
use roadrec_road::io::CsvWriter;
use roadrec_signal::Hold;
use serde_json::json;

use super::super::coupled::PIECE_SAMPLES;

/// What `recover` chose before streaming: the linear model and which of its sensors it reads.
pub struct Picked<'a> {
    pub model: &'a VehicleModel,
    pub chosen: &'a crate::model_choice::Chosen,
    pub used: &'a [usize],
    pub used_names: &'a [String],
    pub sensors: usize,
}

/// `recover` through a linear model's controller, sample by sample from the file to the output:
/// memory independent of the recording's length. Taken when nothing needs the whole record (no
/// `--truth`, `--highpass-hz`, added noise, smoother, or gains tuned on the recording); its
/// output equals the in-memory path's.
pub fn recover_streamed(
    a: &RecoverArgs,
    picked: &Picked,
    formulation: Formulation,
    hold: Hold,
    plant: &dyn roadrec_coupling::plant::Plant,
) -> CliResult<Output> {
    let Picked { model, chosen, used, used_names, sensors } = *picked;
    let mut stream = RecordingStream::open(&a.accel, used_names)?;
    let rate_hz = stream.rate_hz;
    let h = a.gains.h_per_s.clone().unwrap_or_else(|| roadrec_linear::recovery::THESIS_H_PER_S.to_vec());
    let gains = super::super::estimate::subset_gains(&chosen.gains(a.gains.g_per_s, &h)?, used);
    let settling = settling_time_s(plant, &gains)?;
    let ss = model.state_space();
    let (ode, sampled);
    let (mut stepper, mut info): (Box<dyn RecoveryStepper>, _) = if formulation == Formulation::Sampled {
        sampled = SampledLinearRecovery::new(&ss, &gains, rate_hz)?;
        (Box::new(sampled.stepper()), json!({ "formulation": formulation }))
    } else {
        ode = LinearRecovery::new(&ss, &gains, rate_hz, hold)?;
        (Box::new(ode.stepper()), json!({ "formulation": formulation, "hold": hold.name() }))
    };
    let mut headers = vec!["time_s".to_string()];
    if stream.has_drive() {
        headers.push("distance_m".into());
    }
    let first_road = headers.len();
    headers.extend(model.road_names.iter().cloned());
    let mut out = CsvWriter::create(&a.out, &headers)?;
    let (mut full, mut row) = (vec![0.0; sensors], vec![0.0; headers.len()]);
    let (mut samples, mut first_time, mut last_time) = (0usize, f64::NAN, f64::NAN);
    while let Some(s) = stream.next_sample()? {
        for (v, &j) in s.channels.iter().zip(used) {
            full[j] = *v;
        }
        let roads = stepper.step(&full);
        if roads.iter().any(|v| !v.is_finite()) {
            return Err(CliError {
                kind: Kind::Computation,
                message: format!("recovery diverged at t = {:.6} s (sample {samples}): the recovered road is not finite", s.time_s),
            });
        }
        row[0] = s.time_s;
        if let Some(d) = s.distance_m {
            row[1] = d;
        }
        row[first_road..].copy_from_slice(roads);
        out.row(&row)?;
        if samples == 0 {
            first_time = s.time_s;
        }
        last_time = s.time_s;
        samples += 1;
    }
    let duration = last_time - first_time;
    if duration < settling {
        return Err(usage(format!(
            "{}: {duration:.3} s of accelerations is shorter than the recovery's settling time {settling:.3} s (4 time constants of its slowest non-drift pole): record longer",
            a.accel.display()
        )));
    }
    out.finish()?;
    if let Some(map) = info.as_object_mut() {
        map.insert("estimator".into(), json!("controller"));
        map.insert("g_per_s".into(), json!(gains.g_per_s));
        map.insert("h_per_s".into(), json!(gains.h_per_s.as_slice()));
        map.insert("gains_tuned".into(), json!(null));
        map.insert("streamed".into(), json!(true));
        map.insert("out".into(), json!(a.out));
        map.insert("model".into(), json!(plant.name()));
        map.insert("samples".into(), json!(samples));
        map.insert("rate_hz".into(), json!(rate_hz));
        map.insert("sensors".into(), json!(used_names));
        map.insert("settling_time_s".into(), json!(settling));
    }
    let text = format!("recovered {samples} samples at {rate_hz:.3} Hz to {} (streamed)\n", a.out.display());
    Ok(Output { text, json: info })
}

/// `recover` through a multibody or reduced corner's sampled recovery, [`PIECE_SAMPLES`] at a
/// time: each piece starts where the last ended ([`recover_sampled_from`]), so memory holds one
/// piece whatever the length. The pieces restart the integrator, so the roads agree with the
/// in-memory path's to the recovery's drift (micrometres over a minute), not to the bit. A
/// failure keeps the rows written so far in `*.incomplete.csv` (roads only).
pub fn recover_plant_streamed(
    a: &RecoverArgs,
    chosen: &crate::model_choice::Chosen,
    used: &[usize],
    used_names: &[String],
    sensors: usize,
    quiet: bool,
) -> CliResult<Output> {
    let config = a.integrator.config(super::super::coupled::sampled_defaults(chosen))?;
    let mut plant = chosen.plant()?;
    let h = a.gains.h_per_s.clone().unwrap_or_else(|| roadrec_linear::recovery::THESIS_H_PER_S.to_vec());
    let gains = super::super::estimate::subset_gains(&chosen.gains(a.gains.g_per_s, &h)?, used);
    let settling = settling_time_s(plant.as_ref(), &gains)?;
    let mut stream = RecordingStream::open(&a.accel, used_names)?;
    let rate_hz = stream.rate_hz;
    let m = plant.inputs();
    let mut headers = vec!["time_s".to_string()];
    if stream.has_drive() {
        headers.push("distance_m".into());
    }
    let first_road = headers.len();
    let road_names = roadrec_coupling::cosim::road_names(m);
    headers.extend(road_names.iter().cloned());
    let mut out = CsvWriter::create(&a.out, &headers)?;
    let bar = progress_bar(0, quiet);
    // the recovered roads in the records, by name
    let roads_in = |record: &roadrec_signal::Record| -> CliResult<Vec<usize>> {
        road_names.iter().map(|n| record.require_index(n).map_err(CliError::from)).collect()
    };
    let (mut times, mut distances, mut measured) = (Vec::new(), Vec::new(), Vec::new());
    let (mut row, mut samples, mut first_time) = (vec![0.0; headers.len()], 0usize, f64::NAN);
    let (mut resume, mut statistics, mut wall_time_s): (Option<Resume>, Statistics, f64) = (None, Statistics::default(), 0.0);
    loop {
        // a piece: the last sample of the previous piece, then up to PIECE_SAMPLES new ones
        let carried = times.len();
        while times.len() < PIECE_SAMPLES + carried.min(1) {
            let Some(s) = stream.next_sample()? else { break };
            times.push(s.time_s);
            distances.push(s.distance_m.unwrap_or(f64::NAN));
            let at = measured.len();
            measured.resize(at + sensors, 0.0);
            for (v, &j) in s.channels.iter().zip(used) {
                measured[at + j] = *v;
            }
        }
        if times.len() <= carried {
            break;
        }
        if samples == 0 {
            first_time = times[0];
        }
        let offset = samples;
        // the step budget is the whole recovery's (by default it grows with the samples read):
        // each piece gets what is left
        let mut piece = config;
        piece.max_steps = a.integrator.max_steps_for(samples + times.len()).saturating_sub(statistics.number_of_steps).max(1);
        let result = recover_sampled_from(
            plant.as_mut(),
            &gains,
            &measured,
            rate_hz,
            &piece,
            &mut |k| {
                if k % 256 == 0 {
                    bar.set_position((offset + k) as u64)
                }
            },
            resume.as_ref(),
        );
        let (run, next) = match result {
            Ok(pair) => pair,
            Err(roadrec_coupling::CouplingError::Integration(mut f)) => {
                // the piece's time from the recording's start, and the run's step budget
                f.time_s += times[0] - first_time;
                if let roadrec_coupling::integrate::Reason::StepBudget { max_steps } = &mut f.reason {
                    *max_steps = a.integrator.max_steps_for(samples + times.len());
                }
                // the rows before the failure, marked incomplete
                let kept = f.partial.rows().skip(carried.min(1)).count();
                let at = roads_in(&f.partial)?;
                for (k, values) in f.partial.rows().enumerate().skip(carried.min(1)) {
                    write_row(&mut row, times[k], distances[k], first_road, &at, values);
                    out.row(&row)?;
                }
                let partial = partial_path(&a.out);
                let message = match out.finish_as(&partial) {
                    Ok(()) => {
                        format!("{f}; the {} samples up to there are kept, marked incomplete, in {}", samples + kept, partial.display())
                    }
                    Err(_) => f.to_string(),
                };
                bar.finish_and_clear();
                return Err(CliError { kind: Kind::Computation, message });
            }
            Err(e) => return Err(e.into()),
        };
        // the first record of a resumed piece repeats the previous piece's last
        let at = roads_in(&run.record)?;
        for (k, values) in run.rows().enumerate().skip(carried.min(1)) {
            write_row(&mut row, times[k], distances[k], first_road, &at, values);
            out.row(&row)?;
            samples += 1;
        }
        statistics.add(&run.statistics);
        wall_time_s += run.wall_time_s;
        resume = Some(next);
        // keep the last sample for the next piece
        let last = times.len() - 1;
        times.drain(..last);
        distances.drain(..last);
        measured.drain(..last * sensors);
    }
    bar.finish_and_clear();
    if samples < 2 {
        return Err(usage(format!("{}: fewer than 2 samples: a recording needs at least 2", a.accel.display())));
    }
    let duration = times.last().copied().unwrap_or(first_time) - first_time;
    if duration < settling {
        return Err(usage(format!(
            "{}: {duration:.3} s of accelerations is shorter than the recovery's settling time {settling:.3} s (4 time constants of its slowest non-drift pole): record longer",
            a.accel.display()
        )));
    }
    out.finish()?;
    let json = json!({ "out": a.out, "model": plant.name(), "samples": samples, "rate_hz": rate_hz, "sensors": used_names,
        "settling_time_s": settling, "estimator": "controller", "g_per_s": gains.g_per_s, "h_per_s": gains.h_per_s.as_slice(),
        "gains_tuned": null, "streamed": true, "piece_samples": PIECE_SAMPLES,
        "method": config.method.name(), "rtol": config.rtol, "atol": config.atol, "atol_velocity": config.atol_velocity(),
        "formulation": Formulation::Sampled, "wall_time_s": wall_time_s, "statistics": statistics_json(&statistics) });
    let text = format!("recovered {samples} samples at {rate_hz:.3} Hz to {} (streamed in pieces of {PIECE_SAMPLES})\n", a.out.display());
    Ok(Output { text, json })
}

/// A row of the streamed output: time, distance (when the file has one), the roads (at `at`
/// in a record's `values`).
fn write_row(row: &mut [f64], time_s: f64, distance_m: f64, first_road: usize, at: &[usize], values: &[f64]) {
    row[0] = time_s;
    if first_road > 1 {
        row[1] = distance_m;
    }
    for (r, &k) in row[first_road..].iter_mut().zip(at) {
        *r = values[k];
    }
}
