//! End-to-end tests of the `roadrec` command line: the contract of the design document and README.md.

mod common;

use common::{json_ok, roadrec};
use std::path::{Path, PathBuf};

/// Asserts exit code 2, a one-line message on stderr containing `needle`, and no output file.
fn assert_bad_input(args: &[&str], needle: &str, out_file: Option<&Path>) {
    let out = roadrec(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "roadrec {args:?}: expected exit 2, got {:?}; stderr: {stderr}", out.status.code());
    assert!(stderr.contains(needle), "roadrec {args:?}: stderr lacks '{needle}': {stderr}");
    assert!(!stderr.contains("panicked"), "roadrec {args:?} panicked: {stderr}");
    if let Some(path) = out_file {
        assert!(!path.exists(), "roadrec {args:?} left {} behind", path.display());
    }
}

fn data(path: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(path).display().to_string()
}

struct Dir(tempfile::TempDir);

impl Dir {
    fn new() -> Self {
        Dir(tempfile::tempdir().expect("temp dir"))
    }
    fn file(&self, name: &str) -> String {
        self.0.path().join(name).display().to_string()
    }
    fn write(&self, name: &str, text: &str) -> String {
        let path = self.file(name);
        std::fs::write(&path, text).expect("write");
        path
    }
}

#[test]
fn generate_classify_simulate_recover_round_trip() {
    let dir = Dir::new();
    let road = dir.file("road.csv");
    let generated = json_ok(&[
        "road",
        "generate",
        "--class",
        "C",
        "--length-m",
        "250",
        "--speed-mps",
        "10",
        "--rate-hz",
        "512",
        "--seed",
        "1",
        "--out",
        &road,
    ]);
    assert_eq!(generated["samples"], 12801);
    let header = std::fs::read_to_string(&road).unwrap();
    assert!(header.starts_with("time_s,distance_m,elevation_m\n"));
    let class = json_ok(&["road", "classify", &road]);
    assert_eq!(class["class"], "C", "{class}");
    let accel = dir.file("accel.csv");
    let sim = json_ok(&["simulate", "--model", "quarter-car", "--road", &road, "--out", &accel]);
    assert_eq!(sim["samples"], 12801);
    assert!(std::fs::read_to_string(&accel).unwrap().starts_with("time_s,body_acc_mps2,wheel_acc_mps2,road_m"));
    let rec = dir.file("rec.csv");
    let result = json_ok(&[
        "recover",
        "--model",
        "quarter-car",
        "--accel",
        &accel,
        "--out",
        &rec,
        "--truth",
        &road,
        "--highpass-hz",
        "0.3",
        "--highpass-order",
        "9",
    ]);
    assert_eq!(result["samples"], 12801);
    // exact linear data, linear hold: the issue's target is 0.05 mm max (see iso_recovery.rs)
    assert!(result["max_error_m"].as_f64().unwrap() < 5e-5, "{result}");
    assert!(result["max_error_filtered_m"].as_f64().unwrap() < 5e-5, "{result}");
    assert!(std::fs::read_to_string(&rec).unwrap().starts_with("time_s,road_m,road_filtered_m\n"));
    // the sampled recovery of the same data: the road held linearly, each sample solved at its
    // sample time; exact data come back to the G term's slow pull (measured 0.5 um unfiltered,
    // 0.0005 um filtered, against 12 um and 10 um for the ODE recovery above)
    let sampled = json_ok(&[
        "recover",
        "--model",
        "quarter-car",
        "--accel",
        &accel,
        "--out",
        &rec,
        "--truth",
        &road,
        "--formulation",
        "sampled",
        "--highpass-hz",
        "0.3",
    ]);
    assert_eq!(sampled["formulation"], "sampled");
    assert!(sampled["max_error_m"].as_f64().unwrap() < 2e-6, "{sampled}");
    assert!(sampled["max_error_filtered_m"].as_f64().unwrap() < 1e-8, "{sampled}");
    assert!(sampled["max_error_filtered_m"].as_f64().unwrap() * 100.0 < result["max_error_filtered_m"].as_f64().unwrap());
}

#[test]
fn half_and_full_car_recover_their_own_accelerations() {
    let dir = Dir::new();
    let road = dir.file("road.csv");
    json_ok(&["road", "generate", "--class", "B", "--length-m", "80", "--out", &road]);
    for model in ["half-car-pitch", "half-car-roll", "full-car"] {
        let accel = dir.file(&format!("{model}.csv"));
        json_ok(&["simulate", "--model", model, "--road", &road, "--out", &accel]);
        let rec = dir.file(&format!("{model}-rec.csv"));
        let result = json_ok(&["recover", "--model", model, "--accel", &accel, "--out", &rec, "--truth", &road]);
        // same tolerance as the quarter car: exact data, linear hold
        assert!(result["max_error_m"].as_f64().unwrap() < 5e-5, "{model}: {result}");
    }
}

#[test]
fn modal_poles_bode_filter_equivalent_fit() {
    let modal = json_ok(&["modal", "--model", "quarter-car"]);
    let modes = modal["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    assert!(modes[0]["frequency_hz"].as_f64().unwrap() < modes[1]["frequency_hz"].as_f64().unwrap());
    assert_eq!(modal["eigenvalues"].as_array().unwrap().len(), 4);
    let poles = json_ok(&["poles", "--model", "quarter-car"]);
    let fastest = poles["poles"].as_array().unwrap().iter().map(|p| p["re"].as_f64().unwrap()).fold(0.0, f64::min);
    assert!((fastest / -3.225e9 - 1.0).abs() < 1e-3, "{fastest}");
    let bode = json_ok(&["bode", "--model", "quarter-car", "--frequencies-hz", "0.015,1,10"]);
    let points = bode["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    assert!((points[1]["magnitude"].as_f64().unwrap() - 1.0).abs() < 1e-3);
    let filter = json_ok(&["filter", "design", "--order", "9", "--highpass-hz", "0.3"]);
    let den: Vec<f64> = filter["denominator"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(den.len(), 10);
    assert!((den[9] - 300.4).abs() < 0.05, "thesis eq. 6.1: {den:?}");
    let eq = json_ok(&["equivalent", "--model", "quarter-car"]);
    for key in [
        "sprung_mass_kg",
        "unsprung_mass_kg",
        "spring_stiffness_n_per_m",
        "damping_ns_per_m",
        "tire_stiffness_n_per_m",
        "body_frequency_hz",
        "wheel_frequency_hz",
    ] {
        assert!(eq[key].is_number(), "{key} missing: {eq}");
    }
    let fit = json_ok(&[
        "fit-eigen",
        "--body-hz=-0.12225104,0.84442185",
        "--wheel-hz=-1.0712943,8.1388394",
        "--tire-stiffness-n-per-m",
        "308570",
        "--start",
        "15000,50,1000,500",
    ]);
    assert!(fit["penalty"].as_f64().unwrap() < 1e-12, "{fit}");
    assert_eq!(fit["tire_stiffness_n_per_m"], 308570.0);
}

#[test]
fn iri_of_the_measured_profile_per_segment() {
    let profile = data("roads/iri_example_profile_1.txt");
    let r20 = json_ok(&["road", "iri", &profile, "--segment-m", "20"]);
    let r100 = json_ok(&["road", "iri", &profile, "--segment-m", "100"]);
    let s20 = r20["segments"].as_array().unwrap();
    let s100 = r100["segments"].as_array().unwrap();
    assert_eq!(s20[0]["start_m"], 478.0);
    assert!(s20.len() >= 27 && s100.len() >= 5, "{} {}", s20.len(), s100.len());
    // segment IRI weighted by length averages to the overall IRI (same continuous filter)
    let weighted: f64 = s20
        .iter()
        .map(|s| s["iri_m_per_km"].as_f64().unwrap() * (s["end_m"].as_f64().unwrap() - s["start_m"].as_f64().unwrap()))
        .sum::<f64>()
        / r20["evaluated_length_m"].as_f64().unwrap();
    assert!((weighted - r20["iri_m_per_km"].as_f64().unwrap()).abs() < 1e-9, "{weighted} vs {}", r20["iri_m_per_km"]);
}

#[test]
fn imports_opencrg_text_and_binary() {
    let dir = Dir::new();
    let out = dir.file("crg.csv");
    let result = json_ok(&["road", "import", &data("crg/halfround_4in.crg"), "--out", &out]);
    assert_eq!(result["length_m"], 100.0);
    let text = std::fs::read_to_string(&out).unwrap();
    let peak = text.lines().skip(1).map(|l| l.split(',').nth(2).unwrap().parse::<f64>().unwrap()).fold(0.0, f64::max);
    // a 4 inch half-round bump: the 0.01 m grid and 4-byte floats keep it within 0.5 mm
    assert!((peak - 0.1016).abs() < 5e-4, "peak {peak}");
    json_ok(&["road", "import", &data("crg/handmade_straight.crg"), "--lateral-m=-1.0", "--out", &out]);
    assert_bad_input(
        &["road", "import", &data("crg/handmade_straight.crg"), "--lateral-m", "4", "--out", &dir.file("no.csv")],
        "outside",
        Some(Path::new(&dir.file("no.csv"))),
    );
    // a file that only references the data file ($ROAD_CRG_FILE, its name split over two lines
    // and commented as in ASAM's fileref.crg) reads as the data file, found beside it
    let direct = dir.file("direct.csv");
    json_ok(&["road", "import", &data("crg/handmade_sloped.crg"), "--out", &direct]);
    std::fs::copy(data("crg/handmade_sloped.crg"), dir.file("sloped.crg")).unwrap();
    let reference = "* a reference\n$ROAD_CRG_FILE  ! crg file reference\n* > /home/name/other.crg  ! a comment\n  slo  ! split\n  ped.crg\n$!****\n$ROAD_CRG_OPTS\n$!****\n";
    let referencing = dir.write("ref.crg", reference);
    let via = dir.file("via.csv");
    json_ok(&["road", "import", &referencing, "--out", &via]);
    assert_eq!(std::fs::read_to_string(&via).unwrap(), std::fs::read_to_string(&direct).unwrap());
    let dangling = dir.write("dangling.crg", "$ROAD_CRG_FILE\n  nowhere.crg\n$!****\n");
    assert_bad_input(&["road", "import", &dangling, "--out", &dir.file("no.csv")], "line 1: references the CRG file 'nowhere.crg'", None);
    let looping = dir.write("loop.crg", "$ROAD_CRG_FILE\n  loop.crg\n");
    assert_bad_input(&["road", "import", &looping, "--out", &dir.file("no.csv")], "a loop?", None);
}

#[test]
fn study_writes_report_summary_csvs_and_plots() {
    // the default study's structure on short roads (the full default runs in release:
    // `cargo run --release -- study`, about two minutes): every case, the accuracy study
    let dir = Dir::new();
    let out = dir.file("study");
    let config = dir.write(
        "study.json",
        r#"{"roads": [{"name": "A", "kind": "iso", "class": "A", "length_m": 30, "seed": 1},
                      {"name": "D-E", "kind": "iso", "class": "D-E", "length_m": 30, "seed": 4},
                      {"name": "G", "kind": "iso", "class": "G", "length_m": 30, "seed": 5}],
            "accuracy": {"case": "linear-pair", "road": "D-E", "duration_s": 1.0, "rtols": [1e-4, 1e-6]},
            "drives": {"roads": [{"name": "C", "kind": "iso", "class": "C", "length_m": 30, "seed": 1}],
                       "levels": [[0, 0], [0.01, 0]], "seed": 1},
            "knowing": {"duration_s": 3, "noise_levels_mps2": [0.1], "durations_s": [], "classes": [],
                        "recovery_classes": ["C"], "recovery_duration_s": 3}}"#,
    );
    let summary = json_ok(&["study", "--config", &config, "--out", &out]);
    // knowing the vehicle: the identification rows, and per corner the reduced corner
    // recovering the full corner's road better than the thesis equivalent
    let knowing = &summary["knowing"];
    assert_eq!(knowing["identification"].as_array().unwrap().len(), 6, "{knowing}");
    let recovery = knowing["recovery"].as_array().unwrap();
    assert_eq!(recovery.len(), 8);
    for corner in recovery.chunks(4) {
        let max = |i: usize| corner[i]["max_error_mm"].as_f64().unwrap();
        assert!(max(2) < 0.25 * max(0), "reduced {} mm against the thesis equivalent {} mm", max(2), max(0));
    }
    let roads = summary["roads"].as_array().unwrap();
    assert_eq!(roads.len(), 3);
    for name in [
        "report.md",
        "summary.json",
        "bode.png",
        "A.csv",
        "A_profile.png",
        "A_psd.png",
        "work_precision.png",
        "macpherson-pair_D-E_profile.png",
        "drives_C.png",
        "riva_band.png",
        "reduced_macpherson_curves.png",
        "reduced_macpherson_curves_wheel_rate.png",
    ] {
        assert!(Path::new(&out).join(name).exists(), "{name} missing");
    }
    // the data of the figures no table holds, beside them: the Bode diagram's two panels over
    // one frequency grid, the true and recovered PSDs
    let data = |name: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(Path::new(&out).join(name)).expect(name)).expect(name)
    };
    let bode = data("bode.json");
    let panels = bode["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 2);
    assert_eq!(panels[0]["series"][0]["x"], panels[1]["series"][0]["x"]);
    assert!(panels[0]["series"][0]["x"].as_array().unwrap().len() > 10);
    let psd = data("A_psd.json");
    assert_eq!(
        psd["panels"][0]["series"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect::<Vec<_>>(),
        ["true", "recovered"]
    );
    for name in ["work_precision.json", "drives_C.json", "reduced_macpherson_curves.json"] {
        assert!(data(name)["panels"][0]["series"].as_array().is_some_and(|s| !s.is_empty()), "{name}");
    }
    for r in roads.iter().take(2) {
        assert!(r["max_error_mm"].as_f64().unwrap() < 0.05, "{r}");
    }
    let cases = summary["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 21, "seven cases on three roads");
    // real drives: 2 levels x 2 sensor sets x 2 estimators; RIVA's case beside RIVA's figures
    let drives = summary["drives"]["points"].as_array().unwrap();
    assert_eq!(drives.len(), 8);
    for p in drives.iter().filter(|p| p["noise_rms_mps2"] == 0.0) {
        assert!(p["max_error_filtered_mm"].as_f64().unwrap() < 0.1, "exact data: {p}");
    }
    for p in summary["drives"]["riva"].as_array().unwrap() {
        let (rms, max, r) = (p["rms_error_mm"].as_f64().unwrap(), p["max_error_mm"].as_f64().unwrap(), p["correlation"].as_f64().unwrap());
        assert!(rms < 0.351 && max < 4.56 && r > 0.99945, "{p}");
    }
    for c in cases {
        let failure = c["failure"].as_str();
        if c["road"] == "G" && c["case"] != "linear-pair" {
            // the class-G road needs far more travel than the corners have
            assert!(failure.unwrap().contains("travel"), "{c}");
        } else if c["case"] != "double-wishbone-equivalent-linear" {
            assert!(failure.is_none(), "{c}");
            // identical models: the issue's 1 mm target on D-E (measured: hundredths of a mm)
            assert!(c["max_error_mm"].as_f64().unwrap() < 1.0, "{c}");
        }
    }
    assert_eq!(summary["accuracy"].as_array().unwrap().len(), 6);
    let noise = summary["noise"].as_array().unwrap();
    assert_eq!(noise.len(), 6);
    // noise costs accuracy, monotonically in its level (the same seed: the same sequence scaled)
    let max = |k: usize| noise[k]["max_error_mm"].as_f64().unwrap();
    assert!(max(0) < max(2) && max(2) < max(3), "{noise:?}");
}

/// `simulate` streams a road CSV (a linear model's wheels each at their offset on their track, a
/// corner's one wheel) and reads other formats whole: the same road as CSV and as two-column
/// text gives the same files, byte for byte, on a full car with a second track and on the
/// MacPherson corner.
#[test]
fn streamed_and_whole_roads_simulate_alike() {
    let dir = Dir::new();
    let (mut csv, mut text, mut right_csv, mut right_text) =
        ("distance_m,elevation_m\n".to_string(), String::new(), "distance_m,elevation_m\n".to_string(), String::new());
    for i in 0..1500 {
        let d = 0.013 * i as f64 + 1e-3 * (i as f64).sqrt();
        let (z, zr) = (0.01 * (0.21 * i as f64).sin(), 0.008 * (0.17 * i as f64).cos());
        csv.push_str(&format!("{d:.6},{z:e}\n"));
        text.push_str(&format!("{d:.6} {z:e}\n"));
        right_csv.push_str(&format!("{:.6},{zr:e}\n", d - 0.5));
        right_text.push_str(&format!("{:.6} {zr:e}\n", d - 0.5));
    }
    let (csv, text) = (dir.write("road.csv", &csv), dir.write("road.txt", &text));
    let (right_csv, right_text) = (dir.write("right.csv", &right_csv), dir.write("right.txt", &right_text));
    for model in ["full-car", "macpherson"] {
        let mut outputs = Vec::new();
        for (road, right) in [(&csv, &right_csv), (&text, &right_text)] {
            let out = dir.file(&format!("{model}_{}.csv", outputs.len()));
            let mut args = vec!["simulate", "--model", model, "--road", road, "--speed-mps", "9", "--out", &out];
            if model == "full-car" {
                args.extend(["--road-right", right]);
            }
            json_ok(&args);
            outputs.push(std::fs::read(&out).expect("output"));
        }
        assert!(outputs[0].len() > 10_000, "{model}: {} bytes", outputs[0].len());
        assert!(outputs[0] == outputs[1], "{model}: the streamed road CSV and the text file differ");
    }
}

/// A corner's `simulate` reads its road as it goes (`TimedHeights`), but checks the whole file
/// first: a bad row near the end of a road three pieces long is refused, with its line, before
/// anything is integrated or written.
#[test]
fn a_corner_checks_its_whole_road_before_it_starts() {
    let dir = Dir::new();
    let out = dir.file("out.csv");
    // row `bad` moved on by `late` s and raised to `z` m
    let road = |bad: usize, late: f64, z: f64| {
        let mut text = String::from("time_s,distance_m,elevation_m\n");
        for i in 0..40_000 {
            let t = i as f64 / 512.0 + if i == bad { late } else { 0.0 };
            let z = if i == bad { z } else { 0.0 };
            text.push_str(&format!("{t:.9},{:.9},{z:e}\n", 10.0 * t));
        }
        text
    };
    let high = dir.write("high.csv", &road(39_990, 0.0, 2e4));
    assert_bad_input(&["simulate", "--model", "macpherson", "--road", &high, "--out", &out], "line 39992", Some(Path::new(&out)));
    // 0.9 ms late: the interval before it departs from the mean by 46 %, no time goes back
    let late = dir.write("late.csv", &road(39_995, 0.9e-3, 0.0));
    assert_bad_input(&["simulate", "--model", "macpherson", "--road", &late, "--out", &out], "line 39997", Some(Path::new(&out)));
    let stderr =
        String::from_utf8_lossy(&roadrec(&["simulate", "--model", "macpherson", "--road", &late, "--out", &out]).stderr).to_string();
    assert!(stderr.contains("uniformly"), "{stderr}");
    assert!(!Path::new(&out).exists());
}

#[test]
fn bad_inputs_exit_2_with_a_message_and_no_file() {
    let dir = Dir::new();
    let out = dir.file("out.csv");
    let outp = Some(Path::new(&out));
    let missing = dir.file("missing.csv");
    assert_bad_input(&["road", "classify", &missing], "cannot read", None);
    let empty = dir.write("empty.csv", "");
    assert_bad_input(&["simulate", "--road", &empty, "--out", &out], "empty", outp);
    let binary = dir.write("bin.csv", "\u{1}\u{2}garbage,\u{3}\n\u{4}");
    assert_bad_input(&["simulate", "--road", &binary, "--out", &out], "", outp);
    let nan = dir.write("nan.csv", "time_s,distance_m,elevation_m\n0,0,0\n0.1,1,NaN\n");
    assert_bad_input(&["simulate", "--road", &nan, "--out", &out], "line 3", outp);
    let nocol = dir.write("nocol.csv", "time_s,height\n0,0\n0.1,0.01\n");
    assert_bad_input(&["simulate", "--road", &nocol, "--out", &out], "elevation_m", outp);
    let decreasing = dir.write("dec.csv", "time_s,distance_m,elevation_m\n0,0,0\n0.2,2,0\n0.1,1,0\n");
    assert_bad_input(&["simulate", "--road", &decreasing, "--out", &out], "strictly increasing", outp);
    let uneven = dir.write("uneven.csv", "time_s,distance_m,elevation_m\n0,0,0\n0.1,1,0\n0.3,3,0\n0.4,4,0\n");
    assert_bad_input(&["simulate", "--road", &uneven, "--out", &out], "uniformly", outp);
    let accel_nan = dir.write("acc.csv", "time_s,body_acc_mps2,wheel_acc_mps2\n0,0,0\n0.001953125,inf,0\n");
    assert_bad_input(&["recover", "--accel", &accel_nan, "--out", &out], "not finite", outp);
    let accel_short = dir.write("acc2.csv", "time_s,body_acc_mps2\n0,0\n0.001953125,0\n");
    assert_bad_input(&["recover", "--accel", &accel_short, "--out", &out], "wheel_acc_mps2", outp);
    assert_bad_input(&["road", "generate", "--class", "Q", "--out", &out], "unknown road class", outp);
    assert_bad_input(&["road", "generate", "--class", "C", "--length-m=-5", "--out", &out], "length", outp);
    assert_bad_input(&["road", "generate", "--class", "C", "--speed-mps", "0", "--out", &out], "speed", outp);
    assert_bad_input(&["road", "generate", "--class", "C", "--rate-hz", "0", "--out", &out], "rate", outp);
    assert_bad_input(&["modal", "--model", "hovercraft"], "unknown model", None);
    assert_bad_input(&["modal", "--params", "sprung_mass_kg=-500"], "sprung_mass_kg", None);
    assert_bad_input(&["modal", "--params", "tire_stiffness_n_per_m=0"], "tire_stiffness_n_per_m", None);
    assert_bad_input(&["modal", "--params", "mass=3"], "unknown key", None);
    let road = dir.file("road.csv");
    json_ok(&["road", "generate", "--class", "A", "--length-m", "30", "--out", &road]);
    let accel = dir.file("a.csv");
    json_ok(&["simulate", "--road", &road, "--out", &accel]);
    assert_bad_input(&["recover", "--accel", &accel, "--out", &out, "--h-per-s=-8.998e6,-1.075e6"], "unstable", outp);
    assert_bad_input(
        &["recover", "--model", "macpherson", "--accel", &accel, "--out", &out, "--method", "radau", "--free-steps"],
        "radau steps the sample intervals",
        outp,
    );
    // the linear models' exact recovery takes no integrator, but a bad --method is still refused
    assert_bad_input(&["recover", "--accel", &accel, "--out", &out, "--method", "rk4"], "choose bdf, esdirk34, tr-bdf2 or radau", outp);
    assert_bad_input(&["poles", "--h-per-s", "1,2,3"], "H values", None);
    assert_bad_input(&["bode", "--frequencies-hz", "1,abc"], "abc", None);
    assert_bad_input(&["bode", "--frequencies-hz=-1"], "positive", None);
    assert_bad_input(&["filter", "design", "--order", "0", "--highpass-hz", "0.3"], "order", None);
    assert_bad_input(&["fit-eigen", "--body-hz", "1", "--wheel-hz=-1,8", "--tire-stiffness-n-per-m", "1e5"], "RE,IM", None);
    assert_bad_input(&["road", "iri", &road, "--segment-m", "0"], "segment_m", None);
    assert_bad_input(&["simulate", "--road", &road, "--out", &dir.file("nodir/out.csv")], "does not exist", None);
    // a bad model file is reported as the file, with its line, by every command that reads it
    // (recover used to call it a --params error)
    let bad_model = dir.write("bad.urdf", "<robot name=\"x\"><link name=\"a\"/>\n<joint name=\"j\" type=\"bogus\"/></robot>\n");
    let reduced = format!("reduced:{bad_model}");
    let cosim_out = dir.file("cosim-out");
    for args in [
        vec!["simulate", "--model", &bad_model, "--road", &road, "--out", &out],
        vec!["recover", "--model", &bad_model, "--accel", &accel, "--out", &out],
        vec!["cosim", "--test-model", &bad_model, "--road", &road, "--out", &cosim_out],
        vec!["modal", "--model", &bad_model],
        vec!["recover", "--model", &reduced, "--accel", &accel, "--out", &out],
    ] {
        let stderr = String::from_utf8_lossy(&roadrec(&args).stderr).to_string();
        assert!(!stderr.contains("--params"), "roadrec {args:?}: {stderr}");
    }
    assert_bad_input(&["recover", "--model", &bad_model, "--accel", &accel, "--out", &out], "line 2, joint 'j'", outp);
    // an acceleration of 1e308 m/s^2 is refused, not recovered into a road of 1e305 m
    let huge = dir.write("huge.csv", "time_s,body_acc_mps2,wheel_acc_mps2\n0,0,0\n0.001953125,1e308,0\n0.00390625,0,0\n");
    assert_bad_input(&["recover", "--accel", &huge, "--out", &out], "line 3: body_acc_mps2 = 1e308", outp);
    // a speed or rate that is not positive is refused also where the road's own time grid
    // leaves it unused (it was ignored there, and a NaN speed made cosim panic)
    assert_bad_input(&["simulate", "--road", &road, "--out", &out, "--speed-mps", "0"], "'--speed-mps", outp);
    assert_bad_input(&["cosim", "--road", &road, "--out", &cosim_out, "--speed-mps=nan"], "positive, finite", None);
    assert_bad_input(&["recover", "--accel", &accel, "--out", &out, "--truth", &road, "--speed-mps", "-3"], "positive, finite", outp);
    assert_bad_input(&["tune", "--road", &road, "--rate-hz", "0", "--method", "nelder-mead"], "'--rate-hz", None);
    // a file with another separator is named so at its header
    let semicolons = dir.write("semi.csv", "time_s;distance_m;elevation_m\n0;0;0\n");
    assert_bad_input(&["simulate", "--road", &semicolons, "--out", &out], "separated by semicolons", outp);
    // a negative number is a value, not a flag: refused by the check it reaches (clap called it
    // an unexpected argument), and taken where it means something (a pothole)
    assert_bad_input(&["recover", "--accel", &accel, "--out", &out, "--highpass-hz", "-1"], "positive and finite", outp);
    assert_bad_input(&["kinematics", "--model", "macpherson", "--contact-radius-m", "-0.3"], "positive, finite", None);
    let pothole =
        json_ok(&["road", "generate", "--shape", "bump", "--height-m", "-0.05", "--length-m", "20", "--out", &dir.file("pothole.csv")]);
    assert!((pothole["min_elevation_m"].as_f64().unwrap() + 0.05).abs() < 1e-3, "{pothole}");
    // the sensors to choose from, each once (a quarter car's were listed twice)
    assert_bad_input(&["recover", "--accel", &accel, "--out", &out, "--sensors", "body,foo"], "choose from body, wheel\n", outp);
}

#[test]
fn multibody_statics_kinematics_modes_and_equivalent() {
    for model in ["double-wishbone", "macpherson"] {
        let eq = json_ok(&["equilibrium", "--model", model]);
        for key in ["body_com_z_m", "wheel_centre_z_m", "spring_length_m", "damper_length_m", "tire_deflection_m", "tire_force_n"] {
            assert!(eq[key].is_number(), "{model}: {key} missing: {eq}");
        }
        // the tire carries the whole corner's weight: 514 kg (double wishbone), 513 kg (MacPherson)
        let total: f64 = if model == "double-wishbone" { 514.0 } else { 513.0 };
        assert!((eq["tire_force_n"].as_f64().unwrap() - total * 9.81).abs() < 1e-3, "{model}: {eq}");
        let kin = json_ok(&["kinematics", "--model", model, "--travel-m=-0.08:0.08:0.005"]);
        assert_eq!(kin["points"].as_array().unwrap().len(), 33);
        // the grid is the decimal one: -0.08 + 16 * 0.005 is 0, not 1.4e-17
        assert_eq!(kin["points"][16]["wheel_travel_m"], 0.0);
        assert_eq!(kin["points"][4]["wheel_travel_m"], -0.06);
        assert!(kin["motion_ratio_spring"].as_f64().unwrap() > 0.0);
        let modal = json_ok(&["modal", "--model", model]);
        let first = modal["modes"][0]["frequency_hz"].as_f64().unwrap();
        // the vehicle files are designed for a body mode near 0.85 Hz
        assert!((first - 0.85).abs() < 0.05, "{model}: {first}");
        let equivalent = json_ok(&["equivalent", "--model", model]);
        assert_eq!(equivalent["sprung_mass_kg"], 450.0);
        assert_eq!(equivalent["tire_stiffness_n_per_m"], 150000.0);
    }
    let quarter = json_ok(&["equilibrium", "--model", "quarter-car"]);
    assert!((quarter["tire_force_n"].as_f64().unwrap() - 550.0 * 9.81).abs() < 1e-6);
    assert_bad_input(&["kinematics", "--model", "double-wishbone", "--travel-m", "0.1:-0.1:0.01"], "MIN:MAX:STEP", None);
    // a range beyond the mechanism's reach is the request's error, with how far it reached
    assert_bad_input(&["kinematics", "--model", "macpherson", "--travel-m=-0.5:0.5:0.1"], "the sweep reached 0.2 m", None);
    let dir = Dir::new();
    let accel = dir.write("a.csv", "time_s,body_acc_mps2,wheel_acc_mps2\n0,0,0\n0.001953125,0,0\n");
    assert_bad_input(&["recover", "--model", "macpherson", "--accel", &accel, "--out", &dir.file("r.csv")], "settling time", None);
    // a short bump through the double wishbone: exit 0, both sensors, statistics reported
    let road = dir.file("bump.csv");
    json_ok(&[
        "road",
        "generate",
        "--shape",
        "bump",
        "--height-m",
        "0.05",
        "--shape-length-m",
        "0.5",
        "--start-m",
        "1",
        "--length-m",
        "5",
        "--out",
        &road,
    ]);
    let out = dir.file("dw.csv");
    let sim = json_ok(&["simulate", "--model", "double-wishbone", "--road", &road, "--out", &out]);
    assert_eq!(sim["samples"], 257);
    assert!(sim["statistics"]["number_of_steps"].as_u64().unwrap() > 0);
    assert!(sim["max_constraint_residual"].as_f64().unwrap() < 1e-6, "{sim}");
    assert!(std::fs::read_to_string(&out).unwrap().starts_with("time_s,body_acc_mps2,wheel_acc_mps2,road_m"));
    let broken = dir.write("broken.urdf", "<robot name=\"b\"><link name=\"ground\"/><joint name=\"j\" type=\"fixed\"><parent link=\"ground\"/><child link=\"ghost\"/></joint></robot>");
    assert_bad_input(&["equilibrium", "--model", &broken], "line 1", None);
}

/// A standard URDF (joint origins as child frames with rotations, points in link frames) of the
/// thesis's quarter car has the modes and equilibrium of its hardpoint form
/// (`<roadrec:frames convention="vehicle"/>`): both describe the same mechanism, so the only
/// difference is round-off in the frame products, 1e-12 relative.
#[test]
fn standard_urdf_and_hardpoint_form_give_the_same_corner() {
    let standard = data("models/quarter_car_standard.urdf");
    let hardpoints = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/quarter_car.urdf").display().to_string();
    let near = |a: &serde_json::Value, b: &serde_json::Value, what: &str| {
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{what}: {a} vs {b}");
    };
    let (ms, mh) = (json_ok(&["modal", "--model", &standard]), json_ok(&["modal", "--model", &hardpoints]));
    for i in 0..2 {
        near(&ms["modes"][i]["frequency_hz"], &mh["modes"][i]["frequency_hz"], "frequency");
        near(&ms["modes"][i]["damping_ratio"], &mh["modes"][i]["damping_ratio"], "damping ratio");
    }
    let (es, eh) = (json_ok(&["equilibrium", "--model", &standard]), json_ok(&["equilibrium", "--model", &hardpoints]));
    for key in ["body_com_z_m", "wheel_centre_z_m", "spring_length_m", "tire_force_n"] {
        near(&es[key], &eh[key], key);
    }
}

/// A 50 mm, 0.5 m long 1-cos bump starting at 2 m on a road `length_m` long.
fn bump_road(dir: &Dir, length_m: &str) -> String {
    let road = dir.file("bump.csv");
    json_ok(&[
        "road",
        "generate",
        "--shape",
        "bump",
        "--height-m",
        "0.05",
        "--shape-length-m",
        "0.5",
        "--start-m",
        "2",
        "--length-m",
        length_m,
        "--out",
        &road,
    ]);
    road
}

/// The standard file as a ROS tool writes it (visual, collision, limits, a transmission, a
/// gazebo block, the accelerometer on a massless `imu_link` fixed to the body): the fixed joint
/// merges the massless link into the body, so it simulates exactly as the standard file does
/// (the body only translates, so the IMU's offset does not change its vertical acceleration;
/// its height, `body_z_m`, is 0.05 m higher), and every column of the record has its own name.
#[test]
fn a_ros_urdf_with_a_massless_imu_link_is_the_same_corner() {
    let dir = Dir::new();
    let road = bump_road(&dir, "10");
    let read = |file: &str| {
        let out = dir.file(file);
        let model = data(&format!("models/quarter_car_{}", file.replace(".csv", ".urdf")));
        json_ok(&["simulate", "--model", &model, "--road", &road, "--out", &out]);
        let text = std::fs::read_to_string(&out).unwrap();
        let mut lines = text.lines();
        let headers: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
        (headers, rows)
    };
    let ((hr, ros), (hs, standard)) = (read("ros.csv"), read("standard.csv"));
    assert_eq!(hr, hs);
    for (k, h) in hr.iter().enumerate() {
        assert!(!hr[..k].contains(h), "column '{h}' appears twice");
    }
    let at = |name: &str| hr.iter().position(|h| h == name).unwrap();
    assert_eq!(ros.len(), standard.len());
    for (r, s) in ros.iter().zip(&standard) {
        for name in ["body_acc_mps2", "wheel_acc_mps2", "body_com_z_m", "tire_force_n"] {
            assert!((r[at(name)] - s[at(name)]).abs() <= 1e-12 * s[at(name)].abs().max(1.0), "{name}: {} vs {}", r[at(name)], s[at(name)]);
        }
        assert!((r[at("body_z_m")] - s[at("body_z_m")] - 0.05).abs() < 1e-12);
    }
}

/// Tire enveloping (parry3d) on a 1-cos bump: the rigid tire bridges the bump's foot, so the
/// effective road starts rising earlier, and it never lies below the road (a rigid tire cannot
/// sink into it); its peak stays within 1 mm of the bump's (R = 0.3 m rolls over a 0.5 m bump
/// whose crest radius of curvature, L^2 / (2 pi^2 h) = 0.25 m, is close to R).
#[test]
fn enveloping_bridges_a_bump() {
    let dir = Dir::new();
    let road = bump_road(&dir, "4");
    let out = dir.file("env.csv");
    json_ok(&["road", "import", &road, "--envelope-radius-m", "0.3", "--envelope-width-m", "0.2", "--out", &out]);
    let read = |p: &str| -> Vec<(f64, f64)> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                (f[1], f[2])
            })
            .collect()
    };
    let (raw, env) = (read(&road), read(&out));
    // distances are absolute in both files (the enveloped road starts at the tire radius)
    let first_rise = |p: &[(f64, f64)]| p.iter().find(|(_, z)| *z > 1e-3).map(|(d, _)| *d).unwrap();
    // the smooth 1-cos foot is bridged by about 2 cm at the 1 mm level
    assert!(first_rise(&env) < first_rise(&raw) - 0.01, "no bridging: {} vs {}", first_rise(&env), first_rise(&raw));
    // never below the road
    for &(d, z) in &env {
        let under = raw.iter().min_by(|a, b| (a.0 - d).abs().total_cmp(&(b.0 - d).abs())).unwrap().1;
        assert!(z >= under - 1e-6, "at {d}: enveloped {z} below the road {under}");
    }
    let peak = |p: &[(f64, f64)]| p.iter().map(|(_, z)| *z).fold(f64::MIN, f64::max);
    assert!((peak(&env) - peak(&raw)).abs() < 1e-3);
}

/// `problem` describes the system `simulate` integrates and solves it as a reference: for the
/// linear quarter car, BDF at rtol = atol = 1e-12 (velocities at atol) against `simulate`'s
/// exact discretisation of the same linearly held road, two independent solutions.
#[test]
fn problem_describes_and_solves_what_simulate_integrates() {
    let dir = Dir::new();
    let road = dir.file("road.csv");
    json_ok(&["road", "generate", "--class", "C", "--length-m", "20", "--seed", "3", "--out", &road]);
    let (acc, reference) = (dir.file("acc.csv"), dir.file("ref.csv"));
    json_ok(&["simulate", "--model", "quarter-car", "--road", &road, "--out", &acc]);
    let d = json_ok(&["problem", "--model", "quarter-car", "--road", &road, "--out", &reference, "--rtol", "1e-12"]);
    assert_eq!(d["kind"], "simulation");
    assert_eq!(d["states"], 4);
    assert_eq!(d["mass_diagonal"], serde_json::json!([1.0, 1.0, 1.0, 1.0]));
    assert_eq!(d["samples"], 1025);
    let read = |path: &str, name: &str| roadrec_road::io::read_table(Path::new(path)).unwrap().column(name).unwrap().to_vec();
    for name in ["body_acc_mps2", "wheel_acc_mps2"] {
        let (exact, bdf) = (read(&acc, name), read(&reference, name));
        let scale = exact.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let worst = exact.iter().zip(&bdf).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        // measured 4.0e-11 and 5.7e-11 of the largest acceleration (at the default 1e-10: 4.3e-8
        // and 6.2e-8, the BDF's own error); the CSV's 13 digits are far below either
        assert!(worst < 1e-9 * scale, "{name}: {worst:e} of {scale:e}");
    }
    let pair = json_ok(&["problem", "--test-model", "quarter-car", "--formulation", "dae", "--road", &road]);
    assert_eq!(pair["kind"], "cosimulation");
    assert_eq!(pair["mass_diagonal"].as_array().map(|m| m.iter().filter(|v| v.as_f64() == Some(0.0)).count()), Some(1));
    let out = dir.file("never.csv");
    assert_bad_input(
        &["problem", "--model", "quarter-car", "--test-model", "macpherson", "--road", &road, "--out", &out],
        "give one or the other",
        Some(Path::new(&out)),
    );
    assert_bad_input(&["problem", "--model", "no-such", "--road", &road], "unknown model 'no-such'", None);
    assert_bad_input(&["problem", "--model", "quarter-car", "--noise-rms-mps2", "0.01", "--road", &road], "an option of the pair", None);
}

/// A reader that stops early (`roadrec modal --json | head -1`) closes the pipe: the command
/// still succeeds, without a panic (it panicked in `println!` before).
#[test]
fn a_closed_stdout_is_not_a_panic() {
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_roadrec"))
        .args(["--json", "modal", "--model", "full-car"])
        .env("CI", "true")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run roadrec");
    // close the read end before the command writes
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(0), "{stderr}");
}

/// Every `--plot` draws its PNG and SVG (and the curves as JSON where no table holds them),
/// and a plot path in a missing directory is refused before the command runs.
#[test]
fn plots_are_drawn_where_asked() {
    let dir = Dir::new();
    let road = dir.file("road.csv");
    json_ok(&["road", "generate", "--class", "C", "--length-m", "40", "--out", &road]);
    let accel = dir.file("a.csv");
    let plot = |name: &str| dir.file(name);
    json_ok(&["simulate", "--road", &road, "--out", &accel, "--plot", &plot("sim.png")]);
    json_ok(&["recover", "--accel", &accel, "--out", &dir.file("r1.csv"), "--truth", &road, "--plot", &plot("truth.png")]);
    json_ok(&["recover", "--accel", &accel, "--out", &dir.file("r2.csv"), "--plot", &plot("alone.png")]);
    json_ok(&["road", "classify", &road, "--plot", &plot("psd.png")]);
    json_ok(&["bode", "--plot", &plot("bode.png")]);
    json_ok(&["kinematics", "--model", "double-wishbone", "--travel-m=-0.02:0.02:0.01", "--plot", &plot("kin.png")]);
    let cosim = dir.file("cosim");
    json_ok(&["cosim", "--road", &road, "--out", &cosim, "--plot"]);
    let cosim_plot = Path::new(&cosim).join("recovered.png").display().to_string();
    for (png, with_data) in [
        (plot("sim.png"), false),
        (plot("truth.png"), false),
        (plot("alone.png"), true),
        (plot("psd.png"), true),
        (plot("bode.png"), true),
        (plot("kin.png"), true),
        (cosim_plot, false),
    ] {
        let bytes = std::fs::read(&png).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert!(bytes.starts_with(b"\x89PNG"), "{png} is not a PNG");
        let svg = std::fs::read_to_string(Path::new(&png).with_extension("svg")).unwrap();
        assert!(svg.contains("<svg"), "{png}: no SVG beside it");
        assert_eq!(Path::new(&png).with_extension("json").exists(), with_data, "{png}: the JSON of its curves");
    }
    // the classify plot's curves: the PSD and the two fits, the ISO fit at the reported G_d(n0)
    let classified = json_ok(&["road", "classify", &road]);
    let data: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.file("psd.json")).unwrap()).unwrap();
    let series = data["panels"][0]["series"].as_array().unwrap();
    assert_eq!(series.len(), 3);
    let (n, g) = (series[1]["x"][0].as_f64().unwrap(), series[1]["y"][0].as_f64().unwrap());
    let gd = classified["gd_n0_m3"].as_f64().unwrap();
    assert!((g - gd * (n / 0.1).powi(-2)).abs() <= 1e-12 * g, "{g} against {gd} at {n}");
    assert_bad_input(
        &["recover", "--accel", &accel, "--out", &dir.file("r3.csv"), "--plot", &dir.file("nodir/p.png")],
        "does not exist",
        None,
    );
}
