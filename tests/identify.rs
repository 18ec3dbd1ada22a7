//! End-to-end: `roadrec identify` on recordings made by `simulate`, exact and with sensor
//! noise, with the road known and unknown, and its refusals.

mod common;

use common::{json_ok, roadrec};

/// The test car: Table 4.1's sprung mass (known) and a spring, damper, tire and wheel mass
/// that differ from the defaults by 10-35 %.
const TRUTH: [(&str, f64); 4] =
    [("unsprung_mass_kg", 42.0), ("spring_stiffness_n_per_m", 24500.0), ("damping_ns_per_m", 1180.0), ("tire_stiffness_n_per_m", 195000.0)];

/// Gaussian noise from a fixed-seed xorshift generator and Box-Muller (the test's own, so the
/// recording does not depend on a crate's stream).
fn noise(samples: usize, sigma: f64, mut state: u64) -> Vec<f64> {
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    (0..samples).map(|_| sigma * (-2.0 * uniform().ln()).sqrt() * (2.0 * std::f64::consts::PI * uniform()).cos()).collect()
}

/// Writes `time_s,body_acc_mps2,wheel_acc_mps2` from a simulate output, the first `seconds`,
/// with `sigma` of white noise on both channels.
fn recording(simulated: &str, out: &str, seconds: f64, sigma: f64) {
    sensors_recording(simulated, out, seconds, sigma, 2);
}

/// Writes `time_s` and the first `sensors` columns of a simulate output (its accelerometers),
/// the first `seconds`, with `sigma` of white noise on every channel.
fn sensors_recording(simulated: &str, out: &str, seconds: f64, sigma: f64, sensors: usize) {
    let text = std::fs::read_to_string(simulated).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').take(sensors + 1).collect();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').take(sensors + 1).map(|c| c.parse().unwrap()).collect())
        .take_while(|r: &Vec<f64>| r[0] < seconds)
        .collect();
    let e = noise(sensors * rows.len(), sigma, 0x9E37_79B9_7F4A_7C15);
    let mut csv = header.join(",") + "\n";
    for (k, r) in rows.iter().enumerate() {
        csv.push_str(&format!("{:.9}", r[0]));
        for i in 0..sensors {
            csv.push_str(&format!(",{:.12e}", r[1 + i] + e[sensors * k + i]));
        }
        csv.push('\n');
    }
    std::fs::write(out, csv).unwrap();
}

fn relative_error(v: &serde_json::Value, key: &str, want: f64) -> f64 {
    (v["parameters"][key].as_f64().unwrap_or_else(|| panic!("no {key} in {v}")) / want - 1.0).abs()
}

/// 10 s of ISO D-E at 10 m/s, 512 Hz. Measured: exact recording 1e-13 relative (the fit is
/// to rounding: the recording is the same exact discretisation); 0.01 m/s^2 noise, road known,
/// at most 0.01 %; road unknown, spring and damper within 0.1 % (the wheel's acceleration is
/// held linearly between samples, which it is not). The tolerances are 10x those.
#[test]
fn quarter_car_parameters_from_exact_and_noisy_recordings() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "D-E", "--length-m", "120", "--seed", "7", "--out", &p("road.csv")]);
    let params: Vec<String> = TRUTH.iter().map(|(k, v)| format!("{k}={v}")).collect();
    json_ok(&[
        "simulate",
        "--model",
        "quarter-car",
        "--params",
        &params.join(","),
        "--road",
        &p("road.csv"),
        "--speed-mps",
        "10",
        "--out",
        &p("sim.csv"),
    ]);
    recording(&p("sim.csv"), &p("exact.csv"), 10.0, 0.0);
    recording(&p("sim.csv"), &p("noisy.csv"), 10.0, 0.01);
    let known = |accel: &str| {
        json_ok(&[
            "identify",
            "--model",
            "quarter-car",
            "--fix",
            "sprung_mass_kg=500",
            "--accel",
            accel,
            "--road",
            &p("road.csv"),
            "--speed-mps",
            "10",
            "--plot",
            &p("fit.png"),
            "--out",
            &p("fit.csv"),
        ])
    };
    let exact = known(&p("exact.csv"));
    for (key, want) in TRUTH {
        let e = relative_error(&exact, key, want);
        assert!(e < 1e-8, "exact {key}: relative error {e}");
    }
    assert_eq!(exact["identifiable"].as_array().unwrap().len(), 4, "{exact}");
    assert_eq!(exact["held"]["sprung_mass_kg"], 500.0);
    assert!(exact["explained_variance"].as_f64().unwrap() > 0.999_999);
    assert!(std::path::Path::new(&p("fit.png")).exists() && std::path::Path::new(&p("fit.svg")).exists());
    let header = std::fs::read_to_string(p("fit.csv")).unwrap().lines().next().unwrap().to_string();
    assert_eq!(header, "time_s,body_acc_measured_mps2,body_acc_fitted_mps2,wheel_acc_measured_mps2,wheel_acc_fitted_mps2");

    let noisy = known(&p("noisy.csv"));
    for (key, want) in TRUTH {
        let e = relative_error(&noisy, key, want);
        let sigma = noisy["uncertainty"][key].as_f64().unwrap() / want;
        eprintln!("noisy, road known: {key} error {:.4} % (1-sigma {:.4} %)", 100.0 * e, 100.0 * sigma);
        assert!(e < 1e-3, "noisy {key}: relative error {e}");
        // the error is within 5 sigma of the reported uncertainty
        assert!(e < 5.0 * sigma, "noisy {key}: error {e} against 1-sigma {sigma}");
    }
    let fit_rms = noisy["fit_rms_mps2"].as_f64().unwrap();
    assert!((fit_rms / 0.01 - 1.0).abs() < 0.05, "the residual is the noise: {fit_rms}");

    let unknown = json_ok(&["identify", "--model", "quarter-car", "--fix", "sprung_mass_kg=500", "--accel", &p("noisy.csv")]);
    assert_eq!(unknown["road_known"], false);
    for (key, want) in &TRUTH[1..3] {
        let e = relative_error(&unknown, key, *want);
        eprintln!("noisy, road unknown: {key} error {:.4} %", 100.0 * e);
        assert!(e < 1e-2, "road unknown {key}: relative error {e}");
    }
    let missing: Vec<&str> = unknown["unidentifiable"].as_array().unwrap().iter().map(|u| u["parameter"].as_str().unwrap()).collect();
    assert_eq!(missing, ["unsprung_mass_kg", "tire_stiffness_n_per_m"]);
}

/// Half and full car (linear), 10 s of ISO D-E at 10 m/s, 0.01 m/s^2 of noise on every body
/// and wheel accelerometer, road known, the body mass held: every other parameter within 0.1 %
/// and within 5 sigma of its reported uncertainty (measured with this test's noise: at most
/// 0.015 % for the half car, 0.0061 % for the full car, each within 1.6 sigma). The full car drives the same road under both tracks, so roll is
/// not excited: its inertia and anti-roll bar are reported so and held, not fitted to noise
/// through the initial state (which made the roll inertia 4.6 times too large with a 13 %
/// uncertainty before, and the fit take ten minutes).
#[test]
fn half_and_full_car_parameters_from_noisy_recordings() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "D-E", "--length-m", "120", "--seed", "7", "--out", &p("road.csv")]);
    let common = [
        ("front_unsprung_mass_kg", 45.0),
        ("rear_unsprung_mass_kg", 55.0),
        ("front_spring_stiffness_n_per_m", 20000.0),
        ("rear_spring_stiffness_n_per_m", 16000.0),
        ("front_damping_ns_per_m", 1400.0),
        ("rear_damping_ns_per_m", 1650.0),
        ("front_tire_stiffness_n_per_m", 160000.0),
        ("rear_tire_stiffness_n_per_m", 140000.0),
    ];
    for (model, body_mass, pitch_inertia, sensors) in [("half-car-pitch", "1000", 1900.0, 4), ("full-car", "2000", 3800.0, 8)] {
        let mut truth = common.to_vec();
        truth.push(("pitch_inertia_kg_m2", pitch_inertia));
        let params: Vec<String> = truth.iter().map(|(k, v)| format!("{k}={v}")).collect();
        let (sim, noisy) = (p(&format!("{model}.csv")), p(&format!("{model}_noisy.csv")));
        json_ok(&["simulate", "--model", model, "--params", &params.join(","), "--road", &p("road.csv"), "--out", &sim]);
        sensors_recording(&sim, &noisy, 10.0, 0.01, sensors);
        let fit = json_ok(&[
            "identify",
            "--model",
            model,
            "--fix",
            &format!("body_mass_kg={body_mass}"),
            "--accel",
            &noisy,
            "--road",
            &p("road.csv"),
            "--speed-mps",
            "10",
        ]);
        for (key, want) in &truth {
            let e = relative_error(&fit, key, *want);
            let sigma = fit["uncertainty"][*key].as_f64().unwrap() / want;
            eprintln!("{model}, noisy: {key} error {:.4} % (1-sigma {:.4} %)", 100.0 * e, 100.0 * sigma);
            assert!(e < 1e-3 && e < 5.0 * sigma, "{model} {key}: relative error {e}, 1-sigma {sigma}");
        }
        let missing: Vec<&str> = fit["unidentifiable"].as_array().unwrap().iter().map(|u| u["parameter"].as_str().unwrap()).collect();
        if model == "full-car" {
            assert_eq!(missing, ["front_anti_roll_stiffness_nm_per_rad", "roll_inertia_kg_m2"], "{fit}");
            assert!(fit["unidentifiable"][0]["reason"].as_str().unwrap().contains("does not excite"));
            assert_eq!(fit["parameters"]["roll_inertia_kg_m2"], 2000.0 * 0.775 * 0.775);
        } else {
            assert!(missing.is_empty(), "{fit}");
        }
    }
}

fn assert_fails(args: &[&str], code: i32, needle: &str) {
    let out = roadrec(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "roadrec {args:?}: stderr {stderr}");
    assert!(stderr.contains(needle), "roadrec {args:?}: stderr lacks '{needle}': {stderr}");
}

/// Each refusal names the flag or file and the fix.
#[test]
fn identify_refuses_what_it_cannot_do() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "40", "--seed", "1", "--out", &p("road.csv")]);
    json_ok(&["simulate", "--model", "quarter-car", "--road", &p("road.csv"), "--speed-mps", "10", "--out", &p("sim.csv")]);
    recording(&p("sim.csv"), &p("acc.csv"), 3.0, 0.0);
    std::fs::write(p("flat.csv"), "distance_m,elevation_m\n0,0\n100,0\n").unwrap();
    // 3 s at 10 m/s drive 30 m
    std::fs::write(p("short.csv"), "distance_m,elevation_m\n0,0\n10,0.01\n20,0\n").unwrap();
    let (acc, road, flat, short) = (p("acc.csv"), p("road.csv"), p("flat.csv"), p("short.csv"));
    let base = ["identify", "--model", "quarter-car", "--accel", &acc, "--speed-mps", "10"];
    let with = |extra: &[&'static str], road: &str| -> Vec<String> {
        base.iter()
            .map(|s| s.to_string())
            .chain(["--road".to_string(), road.to_string()])
            .chain(extra.iter().map(|s| s.to_string()))
            .collect()
    };
    let cases: Vec<(Vec<String>, i32, &str)> = vec![
        // nothing fixed: the masses and stiffnesses scale together
        (with(&[], &road), 1, "only together"),
        (
            with(
                &["--fix", "sprung_mass_kg=500,unsprung_mass_kg=50,spring_stiffness_n_per_m=1,damping_ns_per_m=1,tire_stiffness_n_per_m=1"],
                &road,
            ),
            2,
            "leave at least one free",
        ),
        (with(&["--fix", "spring_rate=3"], &road), 2, "has no parameter 'spring_rate'"),
        (with(&["--fix", "sprung_mass_kg=500"], &short), 2, "give a road that covers the drive"),
        (with(&["--fix", "sprung_mass_kg=500"], &flat), 1, "explains"),
    ];
    for (args, code, needle) in cases {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_fails(&refs, code, needle);
    }
    assert_fails(
        &["identify", "--model", "macpherson", "--accel", &acc],
        2,
        "a multibody corner is identified from a drive over a known road",
    );
    assert_fails(&["identify", "--model", "no-such-model", "--accel", &acc, "--road", &road], 2, "unknown model");
    assert_fails(&["identify", "--model", "fitted:macpherson", "--accel", &acc, "--road", &road], 2, "derived, not identified");
    assert_fails(&["identify", "--model", "half-car-pitch", "--accel", &acc], 2, "only the quarter car is identified without the road");
    assert_fails(&["identify", "--model", "quarter-car", "--sensors", "body", "--accel", &acc], 2, "needs the body and the wheel");
}

/// A MacPherson corner whose spring, damper and tire differ from the file (sprung mass known)
/// drives 8 s of ISO C; its body accelerometer alone, with 0.01 m/s^2 of noise and a 0.05 m/s^2
/// bias, gives the multibody --params keys through the reduced corner. Measured on 32 s:
/// spring +0.19 %, damper scale +0.56 %, tire +0.43 %, bias 0.0499 m/s^2; the bound is 3 %.
/// The reported uncertainty includes the reduced corner's mismatch (the full corner at the
/// identified values fitted again), so it covers the error (within 2 sigma, where the
/// statistical sigma alone was 17-59 times too small on the real-car calibration), and
/// `--correct-mismatch` takes each error at least 3 times closer (measured on the 30 s
/// calibration: 0.19 / 0.58 / 0.44 % -> 0.003 / 0.013 / 0.003 %).
#[test]
fn multibody_corner_parameters_from_one_noisy_body_accelerometer() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "82", "--seed", "21", "--out", &p("road.csv")]);
    let truth = [("spring_stiffness_n_per_m", 14000.0), ("damper_force_scale", 1.3), ("tire_stiffness_n_per_m", 180000.0)];
    let params: Vec<String> = truth.iter().map(|(k, v)| format!("{k}={v}")).collect();
    json_ok(&[
        "simulate",
        "--model",
        "macpherson",
        "--params",
        &params.join(","),
        "--road",
        &p("road.csv"),
        "--speed-mps",
        "10",
        "--out",
        &p("full.csv"),
    ]);
    let text = std::fs::read_to_string(p("full.csv")).unwrap();
    let e = noise(text.lines().count(), 0.01, 0x2545_F491_4F6C_DD1D);
    let mut csv = String::from("time_s,body_acc_mps2\n");
    for (k, line) in text.lines().skip(1).enumerate() {
        let cells: Vec<f64> = line.split(',').take(2).map(|c| c.parse().unwrap()).collect();
        csv.push_str(&format!("{:.9},{:.12e}\n", cells[0], cells[1] + 0.05 + e[k]));
    }
    std::fs::write(p("body.csv"), csv).unwrap();
    let v = json_ok(&[
        "identify",
        "--model",
        "macpherson",
        "--fix",
        "sprung_mass_kg=450",
        "--sensors",
        "body",
        "--accel",
        &p("body.csv"),
        "--road",
        &p("road.csv"),
        "--speed-mps",
        "10",
    ]);
    assert_eq!(v["fitted_through"], "reduced:macpherson");
    for (key, want) in truth {
        let e = relative_error(&v, key, want);
        eprintln!("macpherson, body only: {key} error {:.3} %", 100.0 * e);
        assert!(e < 0.03, "{key}: relative error {e}");
    }
    let bias = v["bias_mps2"]["body_acc_mps2"].as_f64().unwrap();
    assert!((bias - 0.05).abs() < 0.005, "bias {bias}");
    assert_eq!(v["held"]["bushing_stiffness_scale"], 1.0);
    for (key, want) in truth {
        let (value, sigma) = (v["parameters"][key].as_f64().unwrap(), v["uncertainty"][key].as_f64().unwrap());
        let (statistical, mismatch) = (v["uncertainty_statistical"][key].as_f64().unwrap(), v["model_mismatch"][key].as_f64().unwrap());
        eprintln!("{key}: error {:.3e}, sigma {sigma:.3e} (statistical {statistical:.3e}, mismatch {mismatch:+.3e})", value - want);
        assert!((value - want).abs() <= 2.0 * sigma, "{key}: error {} beyond 2 sigma {sigma}", value - want);
        assert!(statistical < sigma && (sigma - statistical.hypot(mismatch)).abs() <= 1e-9 * sigma);
    }
    let corrected = json_ok(&[
        "identify",
        "--model",
        "macpherson",
        "--fix",
        "sprung_mass_kg=450",
        "--sensors",
        "body",
        "--accel",
        &p("body.csv"),
        "--road",
        &p("road.csv"),
        "--speed-mps",
        "10",
        "--correct-mismatch",
    ]);
    assert_eq!(corrected["mismatch_corrected"], true);
    for (key, want) in truth {
        let (before, after) = (relative_error(&v, key, want), relative_error(&corrected, key, want));
        eprintln!("{key}: corrected error {:.4} % (uncorrected {:.4} %)", 100.0 * after, 100.0 * before);
        assert!(after < before / 3.0, "{key}: corrected {after} vs {before}");
    }
    let skipped = json_ok(&[
        "identify",
        "--model",
        "macpherson",
        "--fix",
        "sprung_mass_kg=450",
        "--sensors",
        "body",
        "--accel",
        &p("body.csv"),
        "--road",
        &p("road.csv"),
        "--speed-mps",
        "10",
        "--skip-mismatch",
    ]);
    assert!(skipped["model_mismatch"].is_null());
    assert_eq!(skipped["uncertainty"], skipped["uncertainty_statistical"]);
    assert_fails(
        &[
            "identify",
            "--model",
            "macpherson",
            "--accel",
            &p("body.csv"),
            "--road",
            &p("road.csv"),
            "--skip-mismatch",
            "--correct-mismatch",
        ],
        2,
        "leave out --skip-mismatch",
    );
    assert_fails(
        &["identify", "--model", "reduced:macpherson", "--accel", &p("body.csv"), "--road", &p("road.csv"), "--correct-mismatch"],
        2,
        "no mismatch to correct",
    );
    assert_fails(&["identify", "--model", "quarter-car", "--accel", &p("body.csv"), "--skip-mismatch"], 2, "options of a multibody corner");
}

/// With the road unknown, `--road-prior` adds what the road prior can: 30 s of ISO D-E at 10 m/s
/// with 0.01 m/s^2 of noise on body and wheel. The spring and damper come from the body's
/// response to the wheel as without a prior (measured +0.05 %, +0.07 %), the tire and the
/// unsprung mass from the wheel's spectrum under the prior (measured +1.9 %, +1.4 % against
/// sigmas of 6.6 % and 5.9 %; with the waviness fitted +2.8 %, +1.6 %), each within 3 sigma
/// and listed as resting on the prior. Bad input is refused with the fix.
#[test]
fn the_road_prior_adds_the_tire_and_the_unsprung_mass() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "D-E", "--length-m", "300", "--seed", "7", "--out", &p("road.csv")]);
    let params: Vec<String> = TRUTH.iter().map(|(k, v)| format!("{k}={v}")).collect();
    json_ok(&[
        "simulate",
        "--model",
        "quarter-car",
        "--params",
        &params.join(","),
        "--road",
        &p("road.csv"),
        "--speed-mps",
        "10",
        "--out",
        &p("sim.csv"),
    ]);
    recording(&p("sim.csv"), &p("noisy.csv"), 30.0, 0.01);
    for prior in ["iso8608", "power-law"] {
        let v = json_ok(&[
            "identify",
            "--model",
            "quarter-car",
            "--fix",
            "sprung_mass_kg=500",
            "--accel",
            &p("noisy.csv"),
            "--road-prior",
            prior,
            "--speed-mps",
            "10",
        ]);
        assert_eq!(v["identifiable"].as_array().unwrap().len(), 4, "{v}");
        assert_eq!(v["prior_dependent"], serde_json::json!(["tire_stiffness_n_per_m", "unsprung_mass_kg"]), "{v}");
        for (key, want) in TRUTH {
            let (got, sigma) = (v["parameters"][key].as_f64().unwrap(), v["uncertainty"][key].as_f64().unwrap());
            eprintln!("road prior {prior}: {key} error {:.3} %, sigma {:.3} %", 100.0 * (got / want - 1.0), 100.0 * sigma / want);
            if key == "spring_stiffness_n_per_m" || key == "damping_ns_per_m" {
                // the transmissibility's floor from holding the wheel's acceleration linearly
                // (+0.05 %) is not in its statistical sigma
                assert!((got / want - 1.0).abs() < 0.005, "{prior} {key}: {got} vs {want}");
            } else {
                assert!((got - want).abs() <= 3.0 * sigma && sigma < 0.15 * want, "{prior} {key}: {got} vs {want}, sigma {sigma}");
            }
        }
    }
    let noisy = p("noisy.csv");
    let base = ["identify", "--model", "quarter-car", "--accel", noisy.as_str()];
    let with =
        |extra: &[&'static str]| -> Vec<String> { base.iter().map(|s| s.to_string()).chain(extra.iter().map(|s| s.to_string())).collect() };
    for (args, code, fix) in [
        (with(&["--fix", "sprung_mass_kg=500", "--road-prior", "iso"]), 2, "choose iso8608"),
        (with(&["--road-prior", "iso8608"]), 2, "one mass must be held"),
        (with(&["--fix", "sprung_mass_kg=500", "--road-prior", "iso8608", "--road", "x.csv"]), 2, "leave one of them out"),
    ] {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_fails(&refs, code, fix);
    }
    assert_fails(&["identify", "--model", "half-car-pitch", "--accel", &noisy, "--road-prior", "iso8608"], 2, "built for the quarter car");
}
