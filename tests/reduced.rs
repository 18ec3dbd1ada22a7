//! End-to-end: the reduced corners (`--model reduced:M`) recover the road from the full
//! multibody corner's accelerations, and every model command takes them.

mod common;

use common::{json_ok, roadrec};

/// 4 s of ISO C at 10 m/s from the full MacPherson corner, recovered by its reduced corner.
/// Measured on 25 s of ISO C: 0.26 mm max, 0.072 mm RMS (the thesis equivalent: 9.4 / 3.5 mm);
/// the bound is 1 mm, a quarter of the target.
#[test]
fn reduced_macpherson_recovers_the_full_corners_road() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "42", "--seed", "11", "--out", &p("road.csv")]);
    json_ok(&["simulate", "--model", "macpherson", "--road", &p("road.csv"), "--speed-mps", "10", "--out", &p("full.csv")]);
    let v = json_ok(&[
        "recover",
        "--model",
        "reduced:macpherson",
        "--accel",
        &p("full.csv"),
        "--truth",
        &p("road.csv"),
        "--speed-mps",
        "10",
        "--out",
        &p("rec.csv"),
    ]);
    let (max, rms) = (v["max_error_m"].as_f64().unwrap(), v["rms_error_m"].as_f64().unwrap());
    eprintln!("reduced:macpherson on 4 s of ISO C: max {max} m, rms {rms} m");
    assert!(max < 1e-3 && rms < 3e-4, "max {max} m, rms {rms} m");
    // its modes are the full corner's body and wheel hop (0.850 and 8.44 Hz): within 1 %
    let modal = json_ok(&["modal", "--model", "reduced:macpherson"]);
    let f: Vec<f64> = modal["modes"].as_array().unwrap().iter().map(|m| m["frequency_hz"].as_f64().unwrap()).collect();
    assert_eq!(f.len(), 2, "{modal}");
    assert!((f[0] / 0.8503 - 1.0).abs() < 0.01 && (f[1] / 8.4386 - 1.0).abs() < 0.01, "{f:?}");
    // simulate, poles and bode take it too
    let s = json_ok(&["simulate", "--model", "reduced:macpherson", "--road", &p("road.csv"), "--speed-mps", "10", "--out", &p("red.csv")]);
    assert_eq!(s["model"], "reduced:macpherson");
    let poles = json_ok(&["poles", "--model", "reduced:macpherson"]);
    assert_eq!(poles["stable"], true);
    json_ok(&["bode", "--model", "reduced:macpherson", "--test-model", "macpherson"]);
    let out = roadrec(&["modal", "--model", "reduced:no-such-corner"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown model 'no-such-corner'"), "{}", String::from_utf8_lossy(&out.stderr));
}
