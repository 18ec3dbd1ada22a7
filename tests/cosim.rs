//! End-to-end tests of the integrator-driven commands: `cosim`, and `simulate` / `recover` with
//! multibody models, including their bad-input and failure paths.

mod common;

use common::{json_ok, roadrec};

fn exit_code(args: &[&str], code: i32, needle: &str) -> String {
    let out = roadrec(args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(code), "roadrec {args:?}: stderr {stderr}");
    assert!(stderr.contains(needle), "roadrec {args:?}: stderr lacks '{needle}': {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// An ISO road of `class` at 10 m/s and 512 Hz (seed 4) in `dir`; its path.
fn generate(dir: &std::path::Path, class: &str, length_m: &str) -> String {
    generate_seeded(dir, class, length_m, "4")
}

fn generate_seeded(dir: &std::path::Path, class: &str, length_m: &str, seed: &str) -> String {
    let road = dir.join(format!("road_{class}.csv")).display().to_string();
    json_ok(&[
        "road",
        "generate",
        "--class",
        class,
        "--length-m",
        length_m,
        "--speed-mps",
        "10",
        "--rate-hz",
        "512",
        "--seed",
        seed,
        "--out",
        &road,
    ]);
    road
}

/// Linear pair: the contract's files and keys; identical models recover the road to within
/// 1e-4 m (measured 2e-6 m on D-E over 25 s; here 5 s of C-D).
#[test]
fn cosim_linear_pair_writes_the_contract_files() {
    let dir = tempfile::tempdir().unwrap();
    let road = generate(dir.path(), "C-D", "50");
    let out = dir.path().join("run").display().to_string();
    let v = json_ok(&[
        "cosim",
        "--test-model",
        "quarter-car",
        "--recovery-model",
        "quarter-car",
        "--road",
        &road,
        "--out",
        &out,
        "--highpass-hz",
        "0.3",
    ]);
    assert!(v["max_error_m"].as_f64().unwrap() < 1e-4, "{v}");
    assert!(v["max_error_filtered_m"].as_f64().is_some());
    assert!(v["statistics"]["number_of_steps"].as_u64().unwrap() > 0);
    assert_eq!(v["slow_poles"].as_array().unwrap().len(), 2, "the drift pair: {v}");
    let text = std::fs::read_to_string(dir.path().join("run/recovered.csv")).unwrap();
    assert!(text.starts_with("time_s,road_true_m,road_m,road_true_filtered_m,road_filtered_m\n"), "{}", &text[..80]);
    assert_eq!(text.lines().count(), 2562, "header and 5 s at 512 Hz");
    let acc = std::fs::read_to_string(dir.path().join("run/accelerations.csv")).unwrap();
    assert!(acc.starts_with("time_s,test_body_acc_mps2,test_wheel_acc_mps2,recovery_body_acc_mps2,recovery_wheel_acc_mps2"));
    // the DAE formulation agrees
    let dae = json_ok(&["cosim", "--road", &road, "--out", &out, "--formulation", "dae"]);
    assert!(dae["max_error_m"].as_f64().unwrap() < 1e-4, "{dae}");
}

/// The thesis's failed case, section 6.2.2: MacPherson accelerations recorded by `simulate`,
/// recovered offline by the MacPherson model, 3 s of D-E. The default, sampled formulation holds
/// the road as the recording did and matches the samples themselves: measured 0.44 um max error
/// by its default Radau collocation (BDF 0.13 um, which repeats the BDF recording's own
/// integration error; from a recording at 1e-10 0.13 and 0.32 um). The bound, 2 um, leaves room
/// for the integration error at rtol = atol = 1e-8 on other platforms; the target is
/// 1 mm. The controller ODE, which interpolates the accelerations between samples, measured 56 um.
#[test]
fn macpherson_offline_recovery_from_recorded_accelerations() {
    let dir = tempfile::tempdir().unwrap();
    let road = generate(dir.path(), "D-E", "30");
    let accel = dir.path().join("acc.csv").display().to_string();
    let sim = json_ok(&["simulate", "--model", "macpherson", "--road", &road, "--out", &accel]);
    assert!(sim["statistics"]["number_of_rhs_evaluations"].as_u64().unwrap() > 0);
    assert_eq!(sim["rtol"], 1e-8, "simulate records at the tight default: {sim}");
    let rec = dir.path().join("rec.csv").display().to_string();
    let sampled = json_ok(&["recover", "--model", "macpherson", "--accel", &accel, "--out", &rec, "--truth", &road]);
    assert_eq!(sampled["formulation"], "sampled", "{sampled}");
    // by Radau collocation with its error estimate: every interval solved once at one step,
    // those the estimate rejects (a damper table's kink, a stiff transient) again at 4 and 16
    // steps (measured on 156 s of D-E: 2.6 steps and 1.4 solutions per interval)
    assert_eq!(sampled["method"], "radau", "{sampled}");
    let statistics = &sampled["statistics"];
    let (solved, rejected) =
        (statistics["number_of_interval_integrations"].as_u64().unwrap(), statistics["number_of_error_test_failures"].as_u64().unwrap());
    assert!(rejected > 0 && solved >= 1536 + rejected, "{sampled}");
    assert!(statistics["number_of_steps"].as_u64().unwrap() > 1536 + 3 * rejected, "{sampled}");
    assert!(std::fs::read_to_string(&rec).unwrap().starts_with("time_s,road_m\n"));
    let ode = json_ok(&["recover", "--model", "macpherson", "--accel", &accel, "--out", &rec, "--truth", &road, "--formulation", "ode"]);
    let (sampled, ode) = (sampled["max_error_m"].as_f64().unwrap(), ode["max_error_m"].as_f64().unwrap());
    assert!(sampled < 2e-6, "sampled: max error {sampled} m");
    assert!(ode < 1e-3 && ode > 10.0 * sampled, "controller ODE: max error {ode} m against sampled {sampled} m");
}

#[test]
fn bad_input_and_failures_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name).display().to_string();
    let road = generate(dir.path(), "C", "20");
    // unstable gains: refused with the poles
    exit_code(&["cosim", "--road", &road, "--out", &d("x"), "--h-per-s=-8.998e6,1.075e6"], 2, "unstable");
    exit_code(&["cosim", "--road", &road, "--out", &d("x"), "--formulation", "index3"], 2, "ode or dae");
    exit_code(&["cosim", "--road", &road, "--out", &d("x"), "--formulation", "sampled"], 2, "is for recover");
    exit_code(&["cosim", "--road", &road, "--out", &d("x"), "--rtol", "0"], 2, "rtol");
    exit_code(&["cosim", "--road", &road, "--out", &d("no/such/dir"), "--rtol", "1e-6"], 2, "does not exist");
    // acceleration files: NaN, a gap (a varying rate), a repeated time, too short, a missing sensor
    let write = |name: &str, text: &str| {
        std::fs::write(d(name), text).unwrap();
        d(name)
    };
    let nan = write("nan.csv", "time_s,body_acc_mps2,wheel_acc_mps2\n0,0,0\n0.001953125,NaN,0\n");
    exit_code(&["recover", "--model", "macpherson", "--accel", &nan, "--out", &d("r.csv")], 2, "nan.csv");
    let gap = write("gap.csv", "time_s,body_acc_mps2,wheel_acc_mps2\n0,0,0\n0.001953125,0,0\n0.01,0,0\n");
    exit_code(&["recover", "--model", "quarter-car", "--accel", &gap, "--out", &d("r.csv")], 2, "gap.csv");
    let repeated = write("repeated.csv", "time_s,body_acc_mps2,wheel_acc_mps2\n0,0,0\n0.001953125,0,0\n0.001953125,0,0\n");
    exit_code(
        &["recover", "--model", "quarter-car", "--accel", &repeated, "--out", &d("r.csv")],
        2,
        "line 4: time_s is not strictly increasing",
    );
    let short = write("short.csv", "time_s,body_acc_mps2,wheel_acc_mps2\n0,0,0\n0.001953125,0,0\n0.00390625,0,0\n");
    exit_code(
        &["recover", "--model", "macpherson", "--accel", &short, "--out", &d("r.csv")],
        2,
        "shorter than the recovery's settling time",
    );
    let one_sensor = write("one.csv", "time_s,body_acc_mps2\n0,0\n0.001953125,0\n");
    exit_code(&["recover", "--model", "macpherson", "--accel", &one_sensor, "--out", &d("r.csv")], 2, "no wheel_acc_mps2 column");
    assert!(!std::path::Path::new(&d("r.csv")).exists());
    // integrator failure: exit 1 with the time and reason; the partial records are kept, marked
    let out = d("fail");
    let stderr = exit_code(
        &["cosim", "--test-model", "macpherson", "--recovery-model", "macpherson", "--road", &road, "--out", &out, "--max-steps", "50"],
        1,
        "integration failed at t =",
    );
    assert!(stderr.contains("incomplete"), "{stderr}");
    assert!(std::path::Path::new(&out).join("recovered.incomplete.csv").exists());
    assert!(!std::path::Path::new(&out).join("recovered.csv").exists());
    // the same for the sampled offline recovery: its step budget runs out inside the shooting
    let accel = d("acc.csv");
    json_ok(&["simulate", "--model", "macpherson", "--road", &road, "--out", &accel]);
    let stderr = exit_code(
        &["recover", "--model", "macpherson", "--accel", &accel, "--out", &d("rec.csv"), "--max-steps", "500"],
        1,
        "integration failed at t =",
    );
    assert!(stderr.contains("incomplete"), "{stderr}");
    let partial = std::fs::read_to_string(d("rec.incomplete.csv")).unwrap();
    assert!(partial.starts_with("time_s,road_m\n") && partial.lines().count() > 2, "{partial}");
    assert!(!std::path::Path::new(&d("rec.csv")).exists());
    // ... and in a later piece of a streamed recovery (pieces of 16384 samples, 32 s, of a 50 s
    // recording: the budget is the whole recovery's, so it runs out in the second piece)
    let long = generate(dir.path(), "D", "500");
    let accel = d("acc-long.csv");
    let simulated = json_ok(&["simulate", "--model", "reduced:macpherson", "--road", &long, "--out", &accel]);
    let done = json_ok(&["recover", "--model", "reduced:macpherson", "--accel", &accel, "--out", &d("rec-long.csv")]);
    // a reduced corner recovers by the fixed-step collocation by default
    assert_eq!(done["method"], "radau", "{done}");
    let steps = done["statistics"]["number_of_steps"].as_u64().unwrap();
    let budget = (steps * 4 / 5).to_string();
    let stderr = exit_code(
        &["recover", "--model", "reduced:macpherson", "--accel", &accel, "--out", &d("rec-fail.csv"), "--max-steps", &budget],
        1,
        "integration failed at t =",
    );
    let partial = std::fs::read_to_string(d("rec-fail.incomplete.csv")).unwrap();
    assert!(partial.lines().count() > 16_385, "{stderr}");
    assert!(!std::path::Path::new(&d("rec-fail.csv")).exists());
    // the message names the recovery's budget, not what the failing piece had left of it
    assert!(stderr.contains(&format!("step budget of {budget} steps")), "{stderr}");
    // and `simulate`, which streams in the same pieces: the rows of the first piece and of the
    // failing one up to the failure are kept, in the complete file's layout
    assert_eq!(simulated["pieces"], 2, "{simulated}");
    let steps = simulated["statistics"]["number_of_steps"].as_u64().unwrap();
    let budget = (steps * 4 / 5).to_string();
    let stderr = exit_code(
        &["simulate", "--model", "reduced:macpherson", "--road", &long, "--out", &d("sim-fail.csv"), "--max-steps", &budget],
        1,
        "integration failed at t =",
    );
    assert!(stderr.contains(&format!("step budget of {budget} steps")), "{stderr}");
    let partial = std::fs::read_to_string(d("sim-fail.incomplete.csv")).unwrap();
    let complete = std::fs::read_to_string(&accel).unwrap();
    assert_eq!(partial.lines().next(), complete.lines().next(), "the complete file's columns");
    assert!(partial.lines().count() > 16_385 && partial.lines().count() < complete.lines().count(), "{stderr}");
    assert!(!std::path::Path::new(&d("sim-fail.csv")).exists());
}

/// The offline recovery does not give up on good data: the double wishbone's recording of
/// 250 m of ISO D-E, recovered with gains `[5.23e8, 2.14e6]` by BDF's shooting, once
/// failed at sample 9559 ("did not converge in 12 integrations of its interval", the
/// correction stalled at 2.3e-8 against its 2e-9 m tolerance, the recording's own integration
/// error). The shooting now accepts a sample whose best iterate stalls within 100 times the
/// tolerance and counts it (3 samples of 12 800 here); the recovery stays within 0.01 mm.
#[test]
fn offline_recovery_accepts_samples_that_stall_at_the_integration_floor() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "D-E", "--length-m", "250", "--seed", "4", "--out", &p("road.csv")]);
    // recorded by BDF too, as when it failed: BDF's recovery repeats its recording's integration
    // error, which keeps this case's error at micrometres (from `simulate`'s default recording by
    // the collocation it is 0.13 mm, BDF's own drift)
    json_ok(&["simulate", "--model", "double-wishbone", "--road", &p("road.csv"), "--out", &p("acc.csv"), "--method", "bdf"]);
    let v = json_ok(&[
        "recover",
        "--model",
        "double-wishbone",
        "--accel",
        &p("acc.csv"),
        "--truth",
        &p("road.csv"),
        "--h-per-s",
        "5.22959e8,2.13789e6",
        "--method",
        "bdf",
        "--out",
        &p("rec.csv"),
    ]);
    assert!(v["max_error_m"].as_f64().unwrap() < 1e-5, "{}", v["max_error_m"]);
    let relaxed = v["statistics"]["number_of_relaxed_samples"].as_u64().unwrap_or(0);
    assert!(relaxed < 100, "{relaxed} samples relaxed");
}

/// A multibody recovery streams: without `--truth` (which needs the whole record) the sampled
/// recovery runs in pieces of 16384 samples, each from where the last ended, so memory holds one
/// piece. 80 s of ISO C (two pieces and a part) through the reduced MacPherson corner gives
/// the in-memory path's samples and times exactly, and its road within 10 um (measured: 0.86
/// um): each piece starts the integrator afresh, and the recovery's drift pair carries the
/// difference. 10 um is the scale of the in-memory recoveries' own error on multibody
/// recordings (the full MacPherson corner over 40 s: 0.27 um apart, 8.1 um from the road).
#[test]
fn a_streamed_multibody_recovery_equals_the_in_memory_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name).display().to_string();
    let road = generate(dir.path(), "C", "800");
    let accel = d("acc.csv");
    json_ok(&["simulate", "--model", "reduced:macpherson", "--road", &road, "--out", &accel]);
    // by BDF: the reduced corner's default, the fixed-step collocation, drifts 0.2 mm on its own
    // recordings (README), so a restart's rounding-level difference grows to 0.13 mm there; the
    // pieces' hand-over is the same for both
    let bdf = ["--method", "bdf"];
    let streamed =
        json_ok(&[&["recover", "--model", "reduced:macpherson", "--accel", &accel, "--out", &d("streamed.csv")][..], &bdf].concat());
    assert_eq!(streamed["streamed"], true);
    assert_eq!(streamed["piece_samples"], 16_384);
    let whole = json_ok(
        &[&["recover", "--model", "reduced:macpherson", "--accel", &accel, "--out", &d("whole.csv"), "--truth", &road][..], &bdf].concat(),
    );
    assert!(whole.get("streamed").is_none());
    assert_eq!(streamed["samples"], whole["samples"]);
    let read = |name: &str| -> Vec<(f64, f64)> {
        let text = std::fs::read_to_string(d(name)).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("time_s,road_m"));
        lines
            .map(|l| {
                let (t, r) = l.split_once(',').unwrap();
                (t.parse().unwrap(), r.parse().unwrap())
            })
            .collect()
    };
    let (s, w) = (read("streamed.csv"), read("whole.csv"));
    assert_eq!(s.len(), 40_961);
    assert_eq!(s.len(), w.len());
    let mut worst: f64 = 0.0;
    for ((ts, rs), (tw, rw)) in s.iter().zip(&w) {
        assert_eq!(ts, tw);
        worst = worst.max((rs - rw).abs());
    }
    eprintln!("streamed against in-memory: {worst:.3e} m (in-memory error to the road {} m)", whole["max_error_m"]);
    assert!(worst < 1e-5, "{worst}");
}

/// The named columns of a CSV file written by roadrec.
fn csv_columns(path: &str, names: &[&str]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at: Vec<usize> = names.iter().map(|n| header.iter().position(|h| h == n).unwrap_or_else(|| panic!("{path} lacks {n}"))).collect();
    let mut columns = vec![Vec::new(); names.len()];
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        for (column, &k) in columns.iter_mut().zip(&at) {
            column.push(fields[k].parse::<f64>().unwrap());
        }
    }
    columns
}

/// `simulate` streams a road longer than one piece (16,384 samples, 32 s at 512 Hz; here 34 s
/// of ISO C, two pieces): every sample is written once on the uniform grid, the road column is
/// the road, and the restart of the collocation at the piece boundary adds nothing above its
/// integration error. Against BDF at rtol 1e-10, relative to each signal's RMS: measured 3.3e-6
/// (body) and 3.0e-6 (wheel) RMS over the run, the largest difference within 50 samples of the
/// boundary 8.5e-6 and 3.4e-6 (elsewhere up to 2.9e-5 and 1.7e-5); bounds 2.2 to 3.3 times those.
#[test]
fn simulate_streams_a_road_longer_than_a_piece() {
    let dir = tempfile::tempdir().unwrap();
    let road = generate_seeded(dir.path(), "C", "340", "1");
    let out = dir.path().join("acc.csv").display().to_string();
    let reference = dir.path().join("ref.csv").display().to_string();
    let v = json_ok(&["simulate", "--model", "macpherson", "--road", &road, "--out", &out]);
    assert_eq!(v["samples"], 17409, "{v}");
    assert_eq!(v["pieces"], 2, "{v}");
    json_ok(&["simulate", "--model", "macpherson", "--road", &road, "--method", "bdf", "--rtol", "1e-10", "--out", &reference]);
    let names = ["time_s", "road_m", "body_acc_mps2", "wheel_acc_mps2"];
    let (got, want) = (csv_columns(&out, &names), csv_columns(&reference, &names));
    let elevation = &csv_columns(&road, &["elevation_m"])[0];
    assert_eq!(got[0].len(), 17409);
    for (k, t) in got[0].iter().enumerate() {
        assert!((t - k as f64 / 512.0).abs() < 1e-9, "sample {k} at {t} s");
    }
    assert!(got[1].iter().zip(elevation).all(|(a, b)| a == b), "the road column is the road");
    let boundary = 16_384;
    for (k, (rms_bound, window_bound)) in [(2, (1.1e-5, 1.9e-5)), (3, (1e-5, 9e-6))] {
        let scale = (want[k].iter().map(|v| v * v).sum::<f64>() / want[k].len() as f64).sqrt();
        let d: Vec<f64> = got[k].iter().zip(&want[k]).map(|(a, b)| (a - b) / scale).collect();
        let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
        let window = d[boundary - 50..boundary + 50].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!(rms < rms_bound && window < window_bound, "{}: rms {rms:e}, near the boundary {window:e}", names[k]);
    }
}
