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

/// A reduced corner's sampled recovery takes one Radau step per sample by default (it has no
/// stiff modes), three with `--steps-per-sample 3`; both recover its own recording (4 s of ISO
/// C) to 0.05 mm (measured on 25 s: 0.0129 and 0.0105 mm max). The option is refused outside 1
/// to 64 and with an integrator that chooses its own steps; `--jacobian-steps` is BDF's.
#[test]
fn a_reduced_corner_takes_one_radau_step_per_sample() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "42", "--seed", "11", "--out", &p("road.csv")]);
    json_ok(&["simulate", "--model", "reduced:macpherson", "--road", &p("road.csv"), "--speed-mps", "10", "--out", &p("acc.csv")]);
    let samples = std::fs::read_to_string(p("acc.csv")).unwrap().lines().count() - 1;
    let recover = |extra: &[&str]| {
        let (accel, truth, out) = (p("acc.csv"), p("road.csv"), p("rec.csv"));
        let mut args = vec![
            "--json",
            "recover",
            "--model",
            "reduced:macpherson",
            "--accel",
            &accel,
            "--truth",
            &truth,
            "--speed-mps",
            "10",
            "--out",
            &out,
        ];
        args.extend(extra);
        roadrec(&args)
    };
    for (extra, steps) in [(vec![], 1), (vec!["--steps-per-sample", "3"], 3)] {
        let out = recover(&extra);
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["statistics"]["number_of_steps"].as_u64().unwrap() as usize, steps * (samples - 1), "{extra:?}");
        let max = v["max_error_m"].as_f64().unwrap();
        assert!(max < 5e-5, "{extra:?}: {max} m");
    }
    // with the error estimate (the full corners' default) the intervals across the damper
    // table's kinks are solved again at 4 and 16 steps (on 25 s of ISO C: 1,336 of 12,800)
    let out = recover(&["--adaptive-steps"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let refined = v["statistics"]["number_of_error_test_failures"].as_u64().unwrap() as usize;
    let steps = v["statistics"]["number_of_steps"].as_u64().unwrap() as usize;
    assert!(refined > 0 && steps >= samples - 1 + 3 * refined, "{v}");
    assert!(v["max_error_m"].as_f64().unwrap() < 5e-5, "{v}");
    // BDF: refreshing the Jacobian every 10 steps instead of the default 1000 builds many more
    // (fewer than one per 10 steps: a shooting restart hands diffsol the kept one) and recovers
    // the same road to the drift of the 1e-8 integration, which the Newton matrix moves
    // (measured 0.095 and 0.065 um max, 0.46 um refreshing every step; bound 2 um)
    let bdf = |steps: &str| {
        let out = recover(&["--method", "bdf", "--jacobian-steps", steps]);
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let (often, default) = (bdf("10"), bdf("1000"));
    let jacobians = |v: &serde_json::Value| v["statistics"]["number_of_jacobian_evaluations"].as_u64().unwrap();
    assert!(jacobians(&often) > 10 * jacobians(&default), "{} {}", jacobians(&often), jacobians(&default));
    for v in [&often, &default] {
        let max = v["max_error_m"].as_f64().unwrap();
        assert!(max < 2e-6, "{max} m");
    }
    for (extra, fix) in [
        (vec!["--steps-per-sample", "0"], "give 1 to 64"),
        (vec!["--steps-per-sample", "65"], "give 1 to 64"),
        (vec!["--steps-per-sample", "2", "--method", "bdf"], "an option of --method radau"),
        (vec!["--fixed-steps", "--method", "bdf"], "an option of --method radau"),
        (vec!["--adaptive-steps", "--fixed-steps"], "cannot be used with"),
        (vec!["--jacobian-steps", "10"], "an option of bdf"),
        (vec!["--jacobian-steps", "0", "--method", "bdf"], "give at least 1"),
    ] {
        let out = recover(&extra);
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(fix), "{extra:?}: {stderr}");
    }
}
