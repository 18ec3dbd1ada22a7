//! End-to-end: recoveries from real-drive recordings: a sensor subset, the Kalman smoother,
//! a drive at varying speed, and the bad inputs of each.

mod common;

use common::{json_ok, roadrec};
use std::path::Path;

fn assert_bad_input(args: &[&str], needle: &str, out_file: &Path) {
    let out = roadrec(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "roadrec {args:?}: expected exit 2, got {:?}; stderr: {stderr}", out.status.code());
    assert!(stderr.contains(needle), "roadrec {args:?}: stderr lacks '{needle}': {stderr}");
    assert!(!out_file.exists(), "roadrec {args:?} left {}", out_file.display());
}

/// A body-only recording (the file has no wheel column) recovers through the smoother by
/// default, with its 1-sigma band; measured on 30 m of ISO C at 10 m/s: 0.02 mm filtered max.
#[test]
fn body_only_recording_recovers_with_the_smoother() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "30", "--seed", "2", "--out", &p("road.csv")]);
    json_ok(&["simulate", "--model", "quarter-car", "--road", &p("road.csv"), "--out", &p("acc.csv")]);
    // keep time_s and the body column only
    let text = std::fs::read_to_string(p("acc.csv")).unwrap();
    let body: String = text.lines().map(|l| l.split(',').take(2).collect::<Vec<_>>().join(",") + "\n").collect();
    std::fs::write(p("body.csv"), body).unwrap();
    let v = json_ok(&[
        "recover",
        "--model",
        "quarter-car",
        "--sensors",
        "body",
        "--road-class",
        "C",
        "--accel",
        &p("body.csv"),
        "--truth",
        &p("road.csv"),
        "--highpass-hz",
        "0.1",
        "--out",
        &p("rec.csv"),
    ]);
    assert_eq!(v["estimator"], "kalman");
    assert_eq!(v["sensors"][0], "body_acc_mps2");
    let filtered = v["max_error_filtered_m"].as_f64().unwrap();
    assert!(filtered < 1e-4, "filtered max error {filtered} m");
    let header = std::fs::read_to_string(p("rec.csv")).unwrap().lines().next().unwrap().to_string();
    assert_eq!(header, "time_s,road_m,road_sigma_m,road_filtered_m");
    // the controller on a subset without gains tunes them on the recording's misfit
    let c = json_ok(&[
        "recover",
        "--model",
        "quarter-car",
        "--sensors",
        "body",
        "--estimator",
        "controller",
        "--accel",
        &p("body.csv"),
        "--truth",
        &p("road.csv"),
        "--highpass-hz",
        "0.1",
        "--out",
        &p("c.csv"),
    ]);
    assert_eq!(c["estimator"], "controller");
    let tuned = &c["gains_tuned"];
    assert!(tuned["evaluations"].as_u64().unwrap() > 5, "{tuned}");
    assert_eq!(tuned["h_body_wheel_per_s"][1], 0.0);
    assert_eq!(c["h_per_s"][1], 0.0, "the wheel column of H is zero");
    let filtered = c["max_error_filtered_m"].as_f64().unwrap();
    assert!(filtered < 1e-3, "tuned controller filtered max error {filtered} m");
    for (args, needle) in [
        (vec!["--sensors", "tyre"], "not a sensor of this model"),
        (vec!["--sensors", "body,wheel"], "no wheel_acc_mps2 column"),
        (vec!["--sensor-noise-mps2", "-0.1"], "--sensor-noise-mps2"),
        (vec!["--sensor-noise-mps2", "nan"], "--sensor-noise-mps2"),
        (vec!["--estimator", "particle"], "choose controller or kalman"),
    ] {
        let (body, out) = (p("body.csv"), p("y.csv"));
        let mut all = vec!["recover", "--model", "quarter-car", "--accel", &body, "--out", &out];
        if !args.contains(&"--sensors") {
            all.extend(["--sensors", "body"]);
        }
        all.extend(args.iter().copied());
        assert_bad_input(&all, needle, &dir.path().join("y.csv"));
    }
}

/// A drive at varying speed (8 -> 16 m/s) over a road on distance: the recovered CSV carries
/// distance_m and `road iri` reads it directly. The recording is made by the linear quarter
/// car driven on the distance the speed gives (exact first-order hold at 512 Hz).
#[test]
fn varying_speed_drive_recovers_on_distance() {
    use roadrec::linear::models::QuarterCarParams;
    use roadrec::linear::recovery::simulate;
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "400", "--seed", "3", "--out", &p("road.csv")]);
    let road = roadrec::road::io::read_road_csv(Path::new(&p("road.csv")), None).unwrap().profile;
    let rate = 512.0;
    let samples = (30.0 * rate) as usize;
    let speed: Vec<f64> = (0..samples).map(|k| 8.0 + 8.0 * k as f64 / (samples - 1) as f64).collect();
    let mut distance = vec![0.0; samples];
    for k in 1..samples {
        distance[k] = distance[k - 1] + 0.5 * (speed[k] + speed[k - 1]) / rate;
    }
    let heights: Vec<f64> = distance.iter().map(|d| road.elevation_at(*d)).collect();
    let ss = QuarterCarParams::default().model().unwrap().state_space();
    let sim = simulate(&ss, &heights, 1, rate, roadrec::signal::Hold::Linear).unwrap();
    let mut csv = String::from("time_s,speed_mps,body_acc_mps2,wheel_acc_mps2\n");
    for k in 0..samples {
        csv.push_str(&format!("{:.9},{:.12e},{:.12e},{:.12e}\n", k as f64 / rate, speed[k], sim.outputs[2 * k], sim.outputs[2 * k + 1]));
    }
    std::fs::write(p("drive.csv"), &csv).unwrap();
    let v = json_ok(&["recover", "--model", "quarter-car", "--accel", &p("drive.csv"), "--truth", &p("road.csv"), "--out", &p("rec.csv")]);
    let max = v["max_error_m"].as_f64().unwrap();
    assert!(max < 1e-4, "max error {max} m");
    let header = std::fs::read_to_string(p("rec.csv")).unwrap().lines().next().unwrap().to_string();
    assert!(header.starts_with("time_s,distance_m,road_m"), "{header}");
    let recovered = json_ok(&["road", "iri", &p("rec.csv")]);
    // the truth over the same distance
    let covered = distance[samples - 1];
    let mut truth = String::from("distance_m,elevation_m\n");
    let mut d = 0.0;
    while d <= covered {
        truth.push_str(&format!("{d:.6},{:.12e}\n", road.elevation_at(d)));
        d += 0.05;
    }
    std::fs::write(p("truth.csv"), truth).unwrap();
    let reference = json_ok(&["road", "iri", &p("truth.csv")]);
    let (a, b) = (recovered["iri_m_per_km"].as_f64().unwrap(), reference["iri_m_per_km"].as_f64().unwrap());
    eprintln!("varying-speed drive: IRI recovered {a} vs true {b} m/km, max error {max} m");
    assert!((a / b - 1.0).abs() < 0.02, "IRI recovered {a} vs true {b} m/km");
    // a stop, and a jump in the speed channel
    for (bad, needle) in [("0.000000000000e0", "must be positive"), ("9.000000000000e1", "jumps")] {
        let broken: String = csv
            .lines()
            .enumerate()
            .map(|(i, l)| {
                if i == 100 {
                    let mut f: Vec<String> = l.split(',').map(String::from).collect();
                    f[1] = bad.into();
                    f.join(",") + "\n"
                } else {
                    l.to_string() + "\n"
                }
            })
            .collect();
        std::fs::write(p("broken.csv"), broken).unwrap();
        assert_bad_input(
            &["recover", "--model", "quarter-car", "--accel", &p("broken.csv"), "--out", &p("z.csv")],
            needle,
            &dir.path().join("z.csv"),
        );
    }
}

/// RIVA's case (`data/riva/`, Apache-2.0: asmusskar/RIVA's synthetic events, golden
/// car, 1000 Hz, body acceleration only). RIVA's own inversion reaches RMS 0.351 mm, max
/// 4.56 mm, correlation 0.99945; both estimators must do better on all three. Measured: the
/// smoother 0.044 / 0.82 mm / 0.999991, the tuned controller 0.073 / 0.57 mm / 0.999977.
#[test]
fn riva_body_only_case_beats_rivas_own_figures() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/data/riva/");
    let golden = "sprung_mass_kg=1,unsprung_mass_kg=0.15,spring_stiffness_n_per_m=63.3,damping_ns_per_m=6,tire_stiffness_n_per_m=653";
    for estimator in ["kalman", "controller"] {
        let v = json_ok(&[
            "recover",
            "--model",
            "quarter-car",
            "--params",
            golden,
            "--sensors",
            "body",
            "--estimator",
            estimator,
            "--accel",
            &format!("{data}riva_body_acc.csv"),
            "--truth",
            &format!("{data}riva_truth.csv"),
            "--out",
            &p("rec.csv"),
        ]);
        let (rms, max, r) = (v["rms_error_m"].as_f64().unwrap(), v["max_error_m"].as_f64().unwrap(), v["correlation"].as_f64().unwrap());
        assert!(rms < 0.351e-3 && max < 4.56e-3 && r > 0.99945, "{estimator}: rms {rms} max {max} correlation {r}");
    }
}

/// Poles and Bode for a sensor subset: the wheel column of H is zeroed, so the body-only
/// recovery system has the plant's four states plus the road (5 poles), and its response is
/// flat across the band the road occupies (measured: |T| - 1 below 5e-5 from 0.1 to 100 Hz
/// with H_body = 1e6 1/s).
#[test]
fn poles_and_bode_for_a_sensor_subset() {
    let poles = json_ok(&["poles", "--model", "quarter-car", "--sensors", "body", "--h-per-s", "1e6,0"]);
    assert_eq!(poles["stable"], true);
    assert_eq!(poles["poles"].as_array().unwrap().len(), 5);
    let bode = json_ok(&["bode", "--model", "quarter-car", "--sensors", "body", "--h-per-s", "1e6,0", "--frequencies-hz", "0.1,1,10,100"]);
    for p in bode["points"].as_array().unwrap() {
        assert!((p["magnitude"].as_f64().unwrap() - 1.0).abs() < 1e-4, "{p}");
    }
    // sensors that cannot tell the roads apart: one body sensor of the pitch half car (two
    // roads), the full car's four body sensors (a rigid body: rank 3 for four roads)
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("r.csv");
    for (model, sensors, rank) in
        [("half-car-pitch", "body_front", "resolve 1 of the model's 2"), ("full-car", "body", "resolve 3 of the model's 4")]
    {
        let out_path = out_file.display().to_string();
        assert_bad_input(
            &["recover", "--model", model, "--sensors", sensors, "--accel", "missing.csv", "--out", &out_path],
            rank,
            &out_file,
        );
    }
    let out = roadrec(&["poles", "--model", "quarter-car", "--sensors", "tyre"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a sensor of this model"));
}

/// A linear recovery that needs nothing of the whole record streams from the file to the output
/// (memory independent of the length) and writes exactly what the in-memory path writes (which
/// `--truth` takes): the ODE and sampled formulations, the quarter and full car. A bad cell far
/// into the file is reported with its line, and no output is left.
#[test]
fn streamed_recovery_equals_the_in_memory_one() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "D", "--length-m", "60", "--seed", "4", "--out", &p("road.csv")]);
    let road_column = |path: &str| -> Vec<String> {
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let roads: Vec<usize> = (0..header.len()).filter(|&i| header[i].starts_with("road") && !header[i].contains("filtered")).collect();
        lines.map(|l| roads.iter().map(|&i| l.split(',').nth(i).unwrap()).collect::<Vec<_>>().join(",")).collect()
    };
    for (model, formulation) in [("quarter-car", "ode"), ("quarter-car", "sampled"), ("full-car", "ode")] {
        json_ok(&["simulate", "--model", model, "--road", &p("road.csv"), "--out", &p("acc.csv")]);
        let common = ["recover", "--model", model, "--accel", &p("acc.csv"), "--formulation", formulation];
        let streamed = json_ok(&[&common[..], &["--out", &p("streamed.csv")]].concat());
        assert_eq!(streamed["streamed"], true, "{model} {formulation}: {streamed}");
        let held = json_ok(&[&common[..], &["--out", &p("held.csv"), "--truth", &p("road.csv")]].concat());
        assert!(held.get("streamed").is_none(), "{model} {formulation}: --truth holds the record");
        for key in ["samples", "rate_hz", "settling_time_s", "h_per_s", "formulation", "sensors"] {
            assert_eq!(streamed[key], held[key], "{model} {formulation}: {key}");
        }
        let (a, b) = (road_column(&p("streamed.csv")), road_column(&p("held.csv")));
        assert_eq!(a.len(), b.len(), "{model} {formulation}: rows");
        if let Some(k) = (0..a.len()).find(|&k| a[k] != b[k]) {
            panic!("{model} {formulation}: row {k} streamed {} in memory {}", a[k], b[k]);
        }
    }
    // a cell that is not a number on line 2000 of the quarter car's file
    json_ok(&["simulate", "--model", "quarter-car", "--road", &p("road.csv"), "--out", &p("acc.csv")]);
    let text = std::fs::read_to_string(p("acc.csv")).unwrap();
    let broken: String =
        text.lines().enumerate().map(|(i, l)| if i == 1999 { l.replacen(",", ",x", 1) + "\n" } else { l.to_string() + "\n" }).collect();
    std::fs::write(p("broken.csv"), broken).unwrap();
    assert_bad_input(
        &["recover", "--model", "quarter-car", "--accel", &p("broken.csv"), "--out", &p("z.csv")],
        "line 2000",
        &dir.path().join("z.csv"),
    );
}

/// The smoother on a reduced corner is relinearised along the road it recovers (an iterated
/// extended smoother): the JSON says so, with its steps, and `--relinearise 0` keeps the
/// linearisation about static equilibrium. On 10 s of ISO C with 0.01 m/s^2 of noise, body
/// only: measured 1.39 mm filtered max along the road against 16.3 mm about rest.
#[test]
fn the_smoother_on_a_reduced_corner_follows_its_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "100", "--seed", "4", "--out", &p("road.csv")]);
    json_ok(&["simulate", "--model", "reduced:macpherson", "--road", &p("road.csv"), "--out", &p("acc.csv")]);
    let run = |relinearise: &str| {
        json_ok(&[
            "recover",
            "--model",
            "reduced:macpherson",
            "--sensors",
            "body",
            "--accel",
            &p("acc.csv"),
            "--noise-rms-mps2",
            "0.01",
            "--truth",
            &p("road.csv"),
            "--highpass-hz",
            "0.1",
            "--relinearise",
            relinearise,
            "--out",
            &p("rec.csv"),
        ])
    };
    let along = run("6");
    assert_eq!(along["estimator"], "kalman");
    let linearisation = &along["linearisation"];
    assert_eq!(linearisation["along"], "the recovered trajectory", "{linearisation}");
    let steps = linearisation["relinearisations"].as_u64().unwrap();
    assert!((1..=6).contains(&steps), "{linearisation}");
    assert_eq!(linearisation["road_changes_m"].as_array().unwrap().len() as u64, steps);
    let rest = run("0");
    assert_eq!(rest["linearisation"], "static equilibrium");
    let (a, r) = (along["max_error_filtered_m"].as_f64().unwrap(), rest["max_error_filtered_m"].as_f64().unwrap());
    eprintln!("filtered max error: {a:e} m along the road, {r:e} m about rest");
    assert!(a < 0.3 * r, "along the road {a} m, about rest {r} m");
}
