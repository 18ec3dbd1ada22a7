//! End-to-end: `roadrec sweep`, the cartesian product of a manifest's lists, resumable.

mod common;

use common::{json_ok, roadrec};
use serde_json::Value;

fn lines(path: &std::path::Path) -> Vec<Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// Four cases (two roads x two gain pairs) and a failing fifth (a road file that does not
/// exist): one line each, the failure recorded with its error while the others finish; a
/// rerun runs nothing; each case's figures equal `roadrec cosim` run by hand on the same road;
/// the lines carry host and pid.
#[test]
fn a_sweep_runs_every_case_once_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);
    let manifest = serde_json::json!({
        "test_model": "quarter-car",
        "road": [{"class": "C", "length_m": 40, "seed": 1}, {"class": "D-E", "length_m": 40, "seed": 4}, {"file": p("missing.csv")}],
        "h_per_s": [[8.998e6, 1.075e6], [1e9, 5e7]],
    });
    std::fs::write(p("m.json"), manifest.to_string()).unwrap();
    let out = p("r.jsonl").display().to_string();
    let first = json_ok(&["sweep", &p("m.json").display().to_string(), "--out", &out]);
    assert_eq!((first["cases"].as_u64(), first["run"].as_u64(), first["failed"].as_u64()), (Some(6), Some(6), Some(2)));
    let results = lines(&p("r.jsonl"));
    assert_eq!(results.len(), 6);
    for r in &results {
        assert!(r["host"].is_string() && r["pid"].is_u64() && r["wall_s"].is_f64(), "{r}");
        if r["case"]["road"].get("file").is_some() {
            assert_eq!(r["status"], "failed");
            assert!(r["error"].as_str().unwrap().contains("missing.csv"), "{r}");
        } else {
            assert_eq!(r["status"], "ok", "{r}");
            assert!(r["max_error_m"].as_f64().unwrap() < 1e-4, "{r}");
        }
    }
    assert!(p("r.png").exists());
    let again = json_ok(&["sweep", &p("m.json").display().to_string(), "--out", &out]);
    assert_eq!((again["run"].as_u64(), again["skipped"].as_u64()), (Some(0), Some(6)));
    assert_eq!(lines(&p("r.jsonl")).len(), 6);
    // the first case by hand
    json_ok(&["road", "generate", "--class", "C", "--length-m", "40", "--seed", "1", "--out", &p("c.csv").display().to_string()]);
    let by_hand = json_ok(&[
        "cosim",
        "--test-model",
        "quarter-car",
        "--recovery-model",
        "quarter-car",
        "--road",
        &p("c.csv").display().to_string(),
        "--h-per-s",
        "8998000,1075000",
        "--highpass-hz",
        "0.1",
        "--out",
        &p("cs").display().to_string(),
    ]);
    let case = results.iter().find(|r| r["case"]["road"]["class"] == "C" && r["case"]["h_per_s"][0] == 8.998e6).unwrap();
    assert_eq!(case["max_error_m"], by_hand["max_error_m"]);
    assert_eq!(case["max_error_filtered_m"], by_hand["max_error_filtered_m"]);
}

/// A results file from another manifest is refused on resume; a torn last line (a sweep killed
/// while writing) is dropped and its case run again; bad manifests name the key.
#[test]
fn resuming_checks_the_manifest_and_survives_a_torn_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    std::fs::write(p("a.json"), r#"{"road": [{"class": "C", "length_m": 30}], "h_per_s": [[1e7, 1e6], [1e8, 1e7]]}"#).unwrap();
    std::fs::write(p("b.json"), r#"{"road": [{"class": "C", "length_m": 30}], "h_per_s": [[1e7, 1e6], [1e9, 1e7]]}"#).unwrap();
    json_ok(&["sweep", &p("a.json"), "--out", &p("r.jsonl")]);
    let refused = roadrec(&["sweep", &p("b.json"), "--out", &p("r.jsonl")]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("different manifest"));
    // tear the last line
    let text = std::fs::read_to_string(p("r.jsonl")).unwrap();
    let keep = text.lines().next().unwrap().to_string() + "\n";
    std::fs::write(p("r.jsonl"), keep + "{\"manifest\": \"").unwrap();
    let resumed = json_ok(&["sweep", &p("a.json"), "--out", &p("r.jsonl")]);
    assert_eq!(resumed["run"].as_u64(), Some(1));
    assert_eq!(lines(std::path::Path::new(&p("r.jsonl"))).len(), 2);
    for (manifest, needle) in [
        (r#"{"road": [{"class": "C", "length_m": 30}], "gain": 1}"#, "unknown key 'gain'"),
        (r#"{"road": [{"class": "C", "length_m": 30}], "rtol": []}"#, "empty list"),
        (r#"{"road": [{"class": "C", "length_m": 30}],"#, "line 1"),
        (r#"{"road": [{"class": "Q", "length_m": 30}]}"#, "unknown road class \"Q\""),
    ] {
        std::fs::write(p("bad.json"), manifest).unwrap();
        let out = roadrec(&["sweep", &p("bad.json"), "--out", &p("bad.jsonl")]);
        assert_eq!(out.status.code(), Some(2), "{manifest}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(needle), "{manifest}: {}", String::from_utf8_lossy(&out.stderr));
    }
}
