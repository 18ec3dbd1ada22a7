//! End-to-end: `roadrec gains-check`, the recovery system on a corner linearised about
//! equilibria displaced over the wheel travel.

mod common;

use common::{json_ok, roadrec};

/// The multibody quarter car (`models/quarter_car.urdf`: vertical sliders, linear spring,
/// damper and tire) is the same system at every travel, so its recovery poles must equal the
/// linear quarter car's (Table 4.1, an independent model) at each point: slowest non-drift pole
/// -14.0554 rad/s (from `roadrec poles --model quarter-car`), to 1e-6 relative (the
/// linearisation's finite differences).
#[test]
fn a_linear_corner_is_the_same_at_every_travel() {
    let linear = json_ok(&["poles", "--model", "quarter-car"]);
    let reference = linear["poles"][2]["re"].as_f64().unwrap();
    let v = json_ok(&["gains-check", "--model", "models/quarter_car.urdf", "--travel-m=-0.08:0.08:0.04"]);
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 5);
    for p in points {
        let slowest = p["slowest_pole_re_per_s"].as_f64().unwrap();
        assert!((slowest / reference - 1.0).abs() < 1e-6, "{p} vs {reference}");
        assert!((p["reached_travel_m"].as_f64().unwrap() - p["wheel_travel_m"].as_f64().unwrap()).abs() < 1e-9, "{p}");
    }
    // a linear twin is stable for every positive gain: the whole searched range
    for axis in ["body_h_per_s", "wheel_h_per_s"] {
        assert_eq!(v["stable_range"][axis], serde_json::json!([1.0, 1e12]), "{axis}: {}", v["stable_range"]);
    }
}

/// The MacPherson corner with the thesis gains stays stable over +-80 mm; its least damped
/// non-drift pole (the plant's 22 Hz mode, damping 0.059) barely moves with travel.
#[test]
fn macpherson_with_thesis_gains_is_stable_over_its_travel() {
    let v = json_ok(&["gains-check", "--model", "macpherson", "--travel-m=-0.08:0.08:0.02"]);
    assert_eq!(v["stable_everywhere"], true);
    for p in v["points"].as_array().unwrap() {
        let damping = p["min_damping_ratio"].as_f64().unwrap();
        assert!(damping > 0.05 && damping < 0.07, "{p}");
        assert!(p["max_response_error"].as_f64().unwrap() < 1e-5, "{p}");
    }
    // the body gain has an upper edge (a 190 Hz structural pair crosses over, measured near
    // 4.9e8 1/s with the wheel gain at the thesis's), the wheel gain a lower one (near 2.1e4)
    let range = &v["stable_range"];
    let body_hi = range["body_h_per_s"][1].as_f64().unwrap();
    let wheel_lo = range["wheel_h_per_s"][0].as_f64().unwrap();
    assert!(body_hi > 1e8 && body_hi < 1e9, "{range}");
    assert!(wheel_lo > 1e4 && wheel_lo < 1e5, "{range}");
    // and just beyond the edge, poles confirms the instability independently of the search
    let beyond = json_ok(&["poles", "--model", "macpherson", "--h-per-s", &format!("{},1.075e6", body_hi * 1.1)]);
    assert_eq!(beyond["stable"], false);
}

#[test]
fn gains_check_refuses_bad_input() {
    for (args, needle) in [
        (vec!["gains-check", "--model", "quarter-car"], "multibody corner"),
        (vec!["gains-check", "--model", "macpherson", "--travel-m=-0.3:0.3:0.1"], "outside the corners' modelled range"),
        (vec!["gains-check", "--model", "macpherson", "--band-hz", "30,0.1"], "--band-hz"),
        (vec!["gains-check", "--model", "macpherson", "--travel-m", "a:b:c"], "MIN:MAX:STEP"),
        (vec!["gains-check", "--model", "macpherson", "--band-hz", "1,300"], "below half of --rate-hz"),
        (vec!["gains-check", "--model", "macpherson", "--confirm-hz", "300"], "--confirm-hz"),
        (vec!["gains-check", "--model", "macpherson", "--confirm-s=-1"], "--confirm-s"),
    ] {
        let out = roadrec(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(needle), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

/// The tuner no longer runs to its lower bound (it returned [1e3, 1e3] while its stability
/// term counted the drift pair), writes its convergence, and its gains recover a validation
/// road (not the tuning road) at least as well as the thesis's: measured 0.023 against
/// 0.037 mm max on 250 m of ISO D-E.
#[test]
fn tuned_gains_beat_the_thesis_gains_on_a_validation_road() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "50", "--seed", "1", "--out", &p("tune.csv")]);
    let tuned = json_ok(&["tune", "--model", "quarter-car", "--road", &p("tune.csv"), "--history-out", &p("history.csv")]);
    let h: Vec<f64> = tuned["h_per_s"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(h.iter().all(|v| *v > 1e4), "at the lower bound: {h:?}");
    let history = std::fs::read_to_string(p("history.csv")).unwrap();
    // a header, then every evaluation of the search (the final recomputation of the best's
    // components is counted in `evaluations` but is not a search step)
    assert_eq!(history.lines().count() as u64, tuned["evaluations"].as_u64().unwrap());
    assert!(dir.path().join("history.png").exists());
    json_ok(&["road", "generate", "--class", "D-E", "--length-m", "250", "--seed", "4", "--out", &p("validation.csv")]);
    json_ok(&["simulate", "--model", "quarter-car", "--road", &p("validation.csv"), "--out", &p("acc.csv")]);
    let error = |gains: &str| {
        let v = json_ok(&[
            "recover",
            "--model",
            "quarter-car",
            "--accel",
            &p("acc.csv"),
            "--h-per-s",
            gains,
            "--truth",
            &p("validation.csv"),
            "--out",
            &p("r.csv"),
        ]);
        v["max_error_m"].as_f64().unwrap()
    };
    let (tuned_error, thesis_error) = (error(&format!("{},{}", h[0], h[1])), error("8.998e6,1.075e6"));
    assert!(tuned_error <= thesis_error, "tuned {tuned_error} m vs thesis {thesis_error} m");
    let out = roadrec(&["tune", "--model", "quarter-car", "--road", &p("tune.csv"), "--penalty", "speed"]);
    assert_eq!(out.status.code(), Some(2));
}

/// Body-only gains tuned on a road (`tune --sensors body`: the wheel gain held at 0, one gain
/// searched) against the thesis's body gain alone, on a validation road none of them saw
/// (250 m of ISO D-E, seed 4, the controller on the body sensor). Measured max error, raw /
/// after the 0.1 Hz high pass: thesis `[8.998e6, 0]` 0.162 / 0.162 mm, Nelder-Mead
/// `[1.51e7, 0]` 0.0556 / 0.0556, GA `[9.74e8, 0]` 0.0558 / 0.0557. Both searches must beat
/// the thesis's body gain raw and filtered. A subset that is not whole kinds, or that cannot
/// resolve every road, is refused.
#[test]
fn body_only_tuned_gains_beat_the_thesis_body_gain() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    json_ok(&["road", "generate", "--class", "C", "--length-m", "50", "--seed", "1", "--out", &p("tune.csv")]);
    json_ok(&["road", "generate", "--class", "D-E", "--length-m", "250", "--seed", "4", "--out", &p("validation.csv")]);
    json_ok(&["simulate", "--model", "quarter-car", "--road", &p("validation.csv"), "--out", &p("acc.csv")]);
    let errors = |gains: &str| {
        let v = json_ok(&[
            "recover",
            "--model",
            "quarter-car",
            "--accel",
            &p("acc.csv"),
            "--sensors",
            "body",
            "--estimator",
            "controller",
            "--h-per-s",
            gains,
            "--highpass-hz",
            "0.1",
            "--truth",
            &p("validation.csv"),
            "--out",
            &p("r.csv"),
        ]);
        (v["max_error_m"].as_f64().unwrap(), v["max_error_filtered_m"].as_f64().unwrap())
    };
    let thesis = errors("8.998e6,0");
    for method in ["nelder-mead", "genetic"] {
        let tuned = json_ok(&["tune", "--model", "quarter-car", "--road", &p("tune.csv"), "--sensors", "body", "--method", method]);
        assert_eq!(tuned["sensors"], serde_json::json!(["body_acc_mps2"]));
        let h: Vec<f64> = tuned["h_per_s"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(h[1], 0.0, "{method}: the wheel gain of a body-only search");
        let (raw, filtered) = errors(&format!("{:e},0", h[0]));
        assert!(raw < thesis.0 && filtered < thesis.1, "{method} {h:?}: {raw} / {filtered} m vs thesis {thesis:?}");
    }
    for (args, fix) in [
        (vec!["--model", "half-car-roll", "--sensors", "body_left"], "give body, wheel or body,wheel"),
        (vec!["--model", "full-car", "--sensors", "body"], "resolve only 3"),
    ] {
        let road = p("tune.csv");
        let mut all = vec!["tune", "--road", &road];
        all.extend(args);
        let out = roadrec(&all);
        assert_eq!(out.status.code(), Some(2));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(fix), "{stderr}");
    }
}

/// Gains from the model alone (`tune --method model`, no road) against the tuner's and the
/// thesis's on a validation road none of them saw (250 m of ISO D-E, seed 4): measured max /
/// RMS error 0.0242 / 0.0065 mm for the model's, 0.0234 / 0.0063 for the tuned (on 50 m of C),
/// 0.0374 / 0.0108 for the thesis's. The model's RMS must be within 10 % of the tuned (it is
/// designed for the road prior's mean, the tuner on one road) and its max below 0.8 of the
/// thesis's. For the sampled recovery the model method's gains (at the bound: its error falls
/// with H) recover the road to 1e-6 m (measured 4e-8 m on 1560 m).
#[test]
fn model_gains_do_as_well_as_tuned_gains_on_a_validation_road() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let gains = |v: &serde_json::Value| {
        let h: Vec<f64> = v["h_per_s"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        format!("{:e},{:e}", h[0], h[1])
    };
    let model = json_ok(&[
        "tune",
        "--model",
        "quarter-car",
        "--method",
        "model",
        "--history-out",
        &p("model.csv"),
        "--tradeoff-out",
        &p("trade.csv"),
    ]);
    assert!(dir.path().join("model.png").exists() && dir.path().join("trade.png").exists());
    // along the designed direction a faster (better damped) drift pair costs accuracy
    let trade = std::fs::read_to_string(p("trade.csv")).unwrap();
    let rows: Vec<Vec<f64>> = trade.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert!(rows.len() > 20);
    let (first, last) = (&rows[0], &rows[rows.len() - 1]);
    assert!(first[3] > last[3] && first[6] > last[6], "{first:?} {last:?}");
    assert!(model["predicted_error_m"].as_f64().unwrap() < model["start_predicted_error_m"].as_f64().unwrap());
    json_ok(&["road", "generate", "--class", "C", "--length-m", "50", "--seed", "1", "--out", &p("tune.csv")]);
    let tuned = json_ok(&["tune", "--model", "quarter-car", "--road", &p("tune.csv")]);
    json_ok(&["road", "generate", "--class", "D-E", "--length-m", "250", "--seed", "4", "--out", &p("validation.csv")]);
    json_ok(&["simulate", "--model", "quarter-car", "--road", &p("validation.csv"), "--out", &p("acc.csv")]);
    let error = |h: &str, formulation: &str| {
        let v = json_ok(&[
            "recover",
            "--model",
            "quarter-car",
            "--accel",
            &p("acc.csv"),
            "--h-per-s",
            h,
            "--formulation",
            formulation,
            "--truth",
            &p("validation.csv"),
            "--out",
            &p("r.csv"),
        ]);
        (v["max_error_m"].as_f64().unwrap(), v["rms_error_m"].as_f64().unwrap())
    };
    let (model_max, model_rms) = error(&gains(&model), "ode");
    let (_, tuned_rms) = error(&gains(&tuned), "ode");
    let (thesis_max, _) = error("8.998e6,1.075e6", "ode");
    assert!(model_rms <= 1.1 * tuned_rms, "model {model_rms} m vs tuned {tuned_rms} m RMS");
    assert!(model_max < 0.8 * thesis_max, "model {model_max} m vs thesis {thesis_max} m max");
    let sampled = json_ok(&["tune", "--model", "quarter-car", "--method", "model", "--formulation", "sampled"]);
    let (sampled_max, _) = error(&gains(&sampled), "sampled");
    assert!(sampled_max < 1e-6, "sampled: {sampled_max} m");
}

/// With sensor noise the model method trades tracking for noise: its gains are lower, and on
/// a noisy recording they beat the thesis's after the same high pass. Without --highpass-hz it
/// refuses (the raw error is the noise's double integral); bounds without a stable gain name
/// where the stable range lies.
#[test]
fn model_gains_with_noise_and_their_bad_input() {
    let quiet = json_ok(&["tune", "--model", "quarter-car", "--method", "model", "--highpass-hz", "0.1"]);
    let noisy = json_ok(&["tune", "--model", "quarter-car", "--method", "model", "--highpass-hz", "0.1", "--sensor-noise-mps2", "0.01"]);
    assert!(noisy["h_per_s"][0].as_f64().unwrap() < quiet["h_per_s"][0].as_f64().unwrap());
    assert!(noisy["predicted_noise_error_m"].as_f64().unwrap() > 0.0);
    assert!(noisy["predicted_error_m"].as_f64().unwrap() < noisy["start_predicted_error_m"].as_f64().unwrap());
    for (args, code, needle) in [
        (vec!["tune", "--model", "quarter-car", "--method", "model", "--sensor-noise-mps2", "0.01"], 2, "--highpass-hz"),
        (vec!["tune", "--model", "quarter-car", "--method", "model", "--road", "x.csv"], 2, "from the model alone"),
        (vec!["tune", "--model", "quarter-car"], 2, "give --road"),
        (vec!["tune", "--model", "quarter-car", "--method", "model", "--formulation", "dae"], 2, "ode or sampled"),
        (vec!["tune", "--model", "quarter-car", "--method", "model", "--duration-s", "0"], 2, "--duration-s"),
        (vec!["tune", "--model", "quarter-car", "--method", "model", "--bounds-h-per-s", "1e9,1e3"], 2, "--bounds-h-per-s"),
        (vec!["tune", "--model", "full-car", "--method", "model", "--sensors", "body"], 2, "resolve only 3"),
        (vec!["tune", "--model", "macpherson", "--method", "model", "--sensors", "body"], 1, "body gain stable from 1.000e0 to 2.6"),
    ] {
        let out = roadrec(&args);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stderr).contains(needle), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

/// The nonlinear co-simulation confirms the linear check. With the thesis gains the MacPherson
/// pair recovers a road that sweeps the wheel over +-60 mm to 1e-3 of the road's amplitude at
/// every checked travel (measured 3.4e-7 m on 0.053 m). With the body gain raised to 4.5e8 1/s
/// (inside the stable range at the design travel, 4.7e8) the check predicts instability in
/// rebound (-20 mm and below; the least damping is negative there), and the co-simulation
/// diverges once the wheel has swung into that stretch: no prediction is refuted.
#[test]
fn the_nonlinear_cosimulation_confirms_the_gain_check() {
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("check.png");
    let v = json_ok(&["gains-check", "--model", "macpherson", "--plot", &plot.display().to_string()]);
    assert!(plot.exists());
    let c = &v["confirmation"];
    assert!(c["divergence"].is_null() && c["failure"].is_null(), "{c}");
    assert!(c["max_error_m"].as_f64().unwrap() < 1e-3 * c["road_amplitude_m"].as_f64().unwrap(), "{c}");
    let reached = c["reached_travel_m"].as_array().unwrap();
    assert!(reached[0].as_f64().unwrap() <= -0.06 && reached[1].as_f64().unwrap() >= 0.06, "{c}");
    for p in v["points"].as_array().unwrap() {
        assert_eq!(p["verdict"], "confirmed: recovered", "{p}");
    }
    let v = json_ok(&["gains-check", "--model", "macpherson", "--h-per-s", "4.5e8,1.075e6"]);
    let points = v["points"].as_array().unwrap();
    let unstable: Vec<f64> = points.iter().filter(|p| p["stable"] == false).map(|p| p["wheel_travel_m"].as_f64().unwrap()).collect();
    assert!(!unstable.is_empty() && unstable.iter().all(|t| *t < 0.0), "{unstable:?}");
    let d = &v["confirmation"]["divergence"];
    assert!(d["predicted_stable_at_swing"].as_array().unwrap().contains(&serde_json::json!(false)), "{d}");
    for p in points {
        assert!(!p["verdict"].as_str().unwrap().starts_with("refuted"), "{p}");
    }
}
