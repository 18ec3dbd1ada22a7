//! `roadrec sweep`: the cartesian product of a manifest's list-valued keys, each case a
//! co-simulation (`roadrec cosim`) run in this process, in parallel on the local cores, one JSON
//! line per finished case, resumable.
//!
//! A case runs exactly the command line a user would type (`road generate` for an ISO road,
//! then `cosim ... --json`) through [`super::run`], so a case's figures equal that command's to
//! the bit, whichever process or machine runs it (the Python package's Dask sweep calls
//! [`run_case`] on its workers).

use super::{CliError, CliResult, Kind, Output, Path, usage};
use clap::Args;
use serde_json::{Map, Value, json};
use std::io::Write;

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The manifest (JSON): an object whose list-valued keys are swept (see `docs/sweep.md`).
    manifest: Path,
    /// Results, one JSON line per case (appended; a rerun skips the cases already there).
    #[arg(long)]
    out: Path,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// The keys a manifest may carry, with their defaults (`null`: the command's own default).
/// `h_per_s` is a pair `[body, wheel]`, so it is swept when it is a list of pairs; `road` is
/// always a list of road objects (or one object).
const KEYS: [(&str, &str); 16] = [
    ("test_model", "\"quarter-car\""),
    ("recovery_model", "null"),
    ("road", "null"),
    ("g_per_s", "2.0"),
    ("h_per_s", "null"),
    ("speed_mps", "10.0"),
    ("rate_hz", "512.0"),
    ("noise_rms_mps2", "0.0"),
    ("bias_mps2", "0.0"),
    ("seed", "1"),
    ("highpass_hz", "0.1"),
    ("highpass_order", "9"),
    ("formulation", "\"ode\""),
    ("method", "\"bdf\""),
    ("rtol", "1e-6"),
    ("name", "null"),
];

/// Road object keys.
const ROAD_KEYS: [&str; 4] = ["class", "length_m", "seed", "file"];

/// A stable 64-bit FNV-1a hash of a manifest's canonical JSON (keys sorted): a results file
/// remembers which manifest wrote it.
pub fn manifest_id(manifest: &Value) -> String {
    let text = serde_json::to_string(manifest).unwrap_or_default();
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in text.bytes() {
        hash ^= u64::from(byte);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{hash:016x}")
}

fn check_road(road: &Value, at: &str) -> CliResult<()> {
    let Some(object) = road.as_object() else {
        return Err(usage(format!("{at}: a road is an object {{\"class\", \"length_m\", \"seed\"}} or {{\"file\"}}, found {road}")));
    };
    if let Some(bad) = object.keys().find(|k| !ROAD_KEYS.contains(&k.as_str())) {
        return Err(usage(format!("{at}: unknown road key '{bad}': use class, length_m, seed or file")));
    }
    match (object.get("class"), object.get("file")) {
        (Some(_), Some(_)) => Err(usage(format!("{at}: give class (an ISO 8608 road) or file, not both"))),
        (None, None) => Err(usage(format!("{at}: give class (with length_m) or file"))),
        (Some(class), None) if !class.is_string() => Err(usage(format!("{at}: class must be a string such as \"C\" or \"D-E\""))),
        (Some(class), None) if roadrec_road::iso8608::RoadClass::parse(class.as_str().unwrap_or_default()).is_err() => {
            Err(usage(format!("{at}: unknown road class {class}: use A..H or a boundary such as \"B-C\"")))
        }
        (Some(_), None) if !object.get("length_m").is_some_and(|v| v.as_f64().is_some_and(|l| l > 0.0)) => {
            Err(usage(format!("{at}: an ISO road needs a positive length_m")))
        }
        (None, Some(file)) if !file.is_string() => Err(usage(format!("{at}: file must be a path"))),
        _ => Ok(()),
    }
}

/// The cases of a manifest, in a fixed order (keys as in [`KEYS`], the first varying slowest),
/// each with every key resolved.
///
/// # Errors
/// Not an object, an unknown key, an empty list, a road that is not one.
pub fn cases(manifest: &Value) -> CliResult<Vec<Map<String, Value>>> {
    let Some(object) = manifest.as_object() else {
        return Err(usage("the manifest must be a JSON object of keys (test_model, road, h_per_s, ...)"));
    };
    if let Some(bad) = object.keys().find(|k| !KEYS.iter().any(|(key, _)| key == k)) {
        let known: Vec<&str> = KEYS.iter().map(|(k, _)| *k).collect();
        return Err(usage(format!("manifest: unknown key '{bad}': the keys are {}", known.join(", "))));
    }
    let mut axes: Vec<(&str, Vec<Value>)> = Vec::new();
    for (key, default) in KEYS {
        let value = object.get(key).cloned().unwrap_or_else(|| serde_json::from_str(default).unwrap_or(Value::Null));
        let swept = match (key, &value) {
            ("road", Value::Array(_)) => true,
            ("h_per_s", Value::Array(items)) => items.first().is_some_and(Value::is_array),
            ("name", _) => false,
            (_, Value::Array(_)) => true,
            _ => false,
        };
        let values = if swept { value.as_array().cloned().unwrap_or_default() } else { vec![value] };
        if values.is_empty() {
            return Err(usage(format!("manifest: '{key}' is an empty list: give at least one value, or leave the key out")));
        }
        if key == "road" {
            if values.iter().all(Value::is_null) {
                return Err(usage("manifest: give 'road': a list of {\"class\", \"length_m\", \"seed\"} or {\"file\"}"));
            }
            for (i, road) in values.iter().enumerate() {
                check_road(road, &format!("manifest road[{i}]"))?;
            }
        }
        axes.push((key, values));
    }
    let mut cases = vec![Map::new()];
    for (key, values) in &axes {
        cases = cases
            .into_iter()
            .flat_map(|case| {
                values.iter().map(move |v| {
                    let mut c = case.clone();
                    c.insert(key.to_string(), v.clone());
                    c
                })
            })
            .collect();
    }
    Ok(cases)
}

fn number(case: &Map<String, Value>, key: &str) -> CliResult<f64> {
    case.get(key).and_then(Value::as_f64).ok_or_else(|| usage(format!("case {}: '{key}' must be a number", Value::Object(case.clone()))))
}

fn text(case: &Map<String, Value>, key: &str) -> CliResult<String> {
    case.get(key).and_then(Value::as_str).map(str::to_string).ok_or_else(|| usage(format!("case: '{key}' must be a string")))
}

fn host() -> String {
    ["/proc/sys/kernel/hostname", "/etc/hostname"]
        .iter()
        .find_map(|p| std::fs::read_to_string(p).ok().map(|s| s.trim().to_string()).filter(|s| !s.is_empty()))
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// Runs a command line in this process and returns its JSON.
fn command(args: &[String]) -> CliResult<Value> {
    use clap::Parser;
    let cli = super::Cli::try_parse_from(std::iter::once("roadrec".to_string()).chain(args.iter().cloned()))
        .map_err(|e| usage(format!("roadrec {}: {e}", args.join(" "))))?;
    super::run(&cli).map(|o| o.json)
}

/// Runs one case: the road (generated, or the file), then `cosim ... --json`, in a temporary
/// directory. The figures are the worst road's (max over roads; RMS over all roads' samples).
fn run_case_inner(case: &Map<String, Value>) -> CliResult<Map<String, Value>> {
    let dir = tempfile::tempdir().map_err(|e| CliError { kind: Kind::Computation, message: format!("temporary directory: {e}") })?;
    let road = case.get("road").and_then(Value::as_object).ok_or_else(|| usage("case without a road"))?;
    let speed = number(case, "speed_mps")?;
    let rate = number(case, "rate_hz")?;
    let road_path = match road.get("file").and_then(Value::as_str) {
        Some(file) => file.to_string(),
        None => {
            let path = dir.path().join("road.csv").display().to_string();
            let class = road.get("class").and_then(Value::as_str).unwrap_or("C");
            let length = road.get("length_m").and_then(Value::as_f64).unwrap_or(0.0);
            let seed = road.get("seed").and_then(Value::as_u64).unwrap_or(1);
            command(
                &[
                    "road",
                    "generate",
                    "--class",
                    class,
                    "--length-m",
                    &length.to_string(),
                    "--speed-mps",
                    &speed.to_string(),
                    "--rate-hz",
                    &rate.to_string(),
                    "--seed",
                    &seed.to_string(),
                    "--out",
                    &path,
                    "--json",
                ]
                .map(str::to_string),
            )?;
            path
        }
    };
    let test = text(case, "test_model")?;
    let recovery = match case.get("recovery_model") {
        Some(Value::String(m)) => m.clone(),
        _ => test.clone(),
    };
    let out = dir.path().join("cosim").display().to_string();
    let mut args: Vec<String> = [
        "cosim",
        "--test-model",
        &test,
        "--recovery-model",
        &recovery,
        "--road",
        &road_path,
        "--speed-mps",
        &speed.to_string(),
        "--rate-hz",
        &rate.to_string(),
        "--out",
        &out,
        "--g-per-s",
        &number(case, "g_per_s")?.to_string(),
        "--formulation",
        &text(case, "formulation")?,
        "--method",
        &text(case, "method")?,
        "--rtol",
        &number(case, "rtol")?.to_string(),
        "--json",
    ]
    .map(str::to_string)
    .to_vec();
    if let Some(h) = case.get("h_per_s").and_then(Value::as_array) {
        let h: Vec<String> = h.iter().map(|v| v.as_f64().map(|x| x.to_string()).unwrap_or_default()).collect();
        args.extend(["--h-per-s".to_string(), h.join(",")]);
    }
    let noise = number(case, "noise_rms_mps2")?;
    let bias = number(case, "bias_mps2")?;
    if noise > 0.0 {
        args.extend(["--noise-rms-mps2".to_string(), noise.to_string(), "--seed".to_string(), number(case, "seed")?.to_string()]);
    }
    if bias != 0.0 {
        args.extend(["--bias-mps2".to_string(), bias.to_string()]);
    }
    if let Some(cutoff) = case.get("highpass_hz").and_then(Value::as_f64) {
        args.extend([
            "--highpass-hz".to_string(),
            cutoff.to_string(),
            "--highpass-order".to_string(),
            number(case, "highpass_order")?.to_string(),
        ]);
    }
    let result = command(&args)?;
    let worst = |prefix: &str| -> Option<f64> {
        result
            .as_object()?
            .iter()
            .filter(|(k, _)| k.starts_with(prefix) && (prefix.contains("filtered") || !k.contains("filtered")))
            .filter_map(|(_, v)| v.as_f64())
            .reduce(f64::max)
    };
    let rms = |prefix: &str| -> Option<f64> {
        let values: Vec<f64> = result
            .as_object()?
            .iter()
            .filter(|(k, _)| k.starts_with(prefix) && (prefix.contains("filtered") || !k.contains("filtered")))
            .filter_map(|(_, v)| v.as_f64())
            .collect();
        (!values.is_empty()).then(|| (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt())
    };
    let mut figures = Map::new();
    figures.insert("max_error_m".into(), json!(worst("max_error")));
    figures.insert("rms_error_m".into(), json!(rms("rms_error")));
    figures.insert("max_error_filtered_m".into(), json!(worst("max_error_filtered")));
    figures.insert("rms_error_filtered_m".into(), json!(rms("rms_error_filtered")));
    figures.insert("real_time_factor".into(), result.get("real_time_factor").cloned().unwrap_or(Value::Null));
    Ok(figures)
}

/// One case's result line: `case`, the figures (or `error`), `wall_s`, `host`, `pid`.
pub fn run_case(case: &Map<String, Value>, manifest: &str) -> Value {
    let started = std::time::Instant::now();
    let mut line = Map::new();
    line.insert("manifest".into(), json!(manifest));
    line.insert("case".into(), Value::Object(case.clone()));
    match run_case_inner(case) {
        Ok(figures) => {
            line.insert("status".into(), json!("ok"));
            line.extend(figures);
        }
        Err(e) => {
            line.insert("status".into(), json!("failed"));
            line.insert("error".into(), json!(e.message));
        }
    }
    line.insert("wall_s".into(), json!(started.elapsed().as_secs_f64()));
    line.insert("host".into(), json!(host()));
    line.insert("pid".into(), json!(std::process::id()));
    Value::Object(line)
}

/// The lines already in a results file, checked to come from `manifest`; a torn last line (a
/// sweep killed while writing) is dropped from the file.
fn finished(path: &std::path::Path, manifest: &str) -> CliResult<Vec<Value>> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(Vec::new()) };
    let mut lines = Vec::new();
    let all: Vec<&str> = text.lines().collect();
    let mut torn = false;
    for (i, line) in all.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<Value>(line) {
            Ok(v) => {
                let id = v.get("manifest").and_then(Value::as_str).unwrap_or("");
                if id != manifest {
                    return Err(usage(format!(
                        "{}, line {}: written for a different manifest (id {id}, this one is {manifest}): resume only with the manifest that wrote it, or give another --out",
                        path.display(),
                        i + 1
                    )));
                }
                lines.push(v);
            }
            Err(_) if i + 1 == all.len() && !text.ends_with('\n') => torn = true,
            Err(e) => return Err(usage(format!("{}, line {}: not a result line ({e}): give another --out", path.display(), i + 1))),
        }
    }
    if torn {
        let kept: String = lines.iter().map(|v| format!("{v}\n")).collect();
        roadrec_road::io::write_atomic(path, kept.as_bytes()).map_err(|e| usage(format!("{}: {e}", path.display())))?;
    }
    Ok(lines)
}

pub fn sweep(a: &SweepArgs, quiet: bool) -> CliResult<Output> {
    use rayon::prelude::*;
    let text =
        std::fs::read_to_string(&a.manifest).map_err(|e| usage(format!("{}: cannot read the manifest: {e}", a.manifest.display())))?;
    let manifest: Value = serde_json::from_str(&text)
        .map_err(|e| usage(format!("{}, line {}, column {}: {e}", a.manifest.display(), e.line(), e.column())))?;
    let all = cases(&manifest)?;
    let id = manifest_id(&manifest);
    super::check_output(&a.out)?;
    let done = finished(&a.out, &id)?;
    let done_cases: Vec<&Value> = done.iter().filter_map(|v| v.get("case")).collect();
    let todo: Vec<&Map<String, Value>> = all.iter().filter(|c| !done_cases.iter().any(|d| d.as_object() == Some(*c))).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()
        .map_err(|e| CliError { kind: Kind::Computation, message: format!("thread pool: {e}") })?;
    let bar = super::coupled::progress_bar(todo.len(), quiet);
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&a.out)
        .map_err(|e| usage(format!("{}: cannot open for appending: {e}", a.out.display())))?;
    let (sender, receiver) = std::sync::mpsc::channel::<Value>();
    let mut written = Vec::new();
    let mut write_error = None;
    std::thread::scope(|scope| {
        let todo = &todo;
        let id = &id;
        scope.spawn(move || {
            pool.install(|| {
                todo.par_iter().for_each_with(sender, |s, case| {
                    // a closed channel means the writer gave up; nothing left to report to
                    let _ = s.send(run_case(case, id));
                });
            });
        });
        // the only writer: one line per case, written whole and flushed before the next
        for line in receiver {
            let mut bytes = line.to_string().into_bytes();
            bytes.push(b'\n');
            if let Err(e) = file.write_all(&bytes).and_then(|_| file.flush()) {
                write_error = Some(e);
                break;
            }
            bar.inc(1);
            written.push(line);
        }
    });
    bar.finish_and_clear();
    if let Some(e) = write_error {
        return Err(CliError { kind: Kind::Computation, message: format!("{}: cannot append a result: {e}", a.out.display()) });
    }
    let results: Vec<Value> = done.into_iter().chain(written.iter().cloned()).collect();
    // every case of the manifest, in its order
    let ordered: Vec<&Value> =
        all.iter().filter_map(|c| results.iter().find(|r| r.get("case").and_then(Value::as_object) == Some(c))).collect();
    let failed = ordered.iter().filter(|r| r["status"] != "ok").count();
    let mut table = String::from("case test recovery road h_body h_wheel noise max_error_m rms_error_m max_error_filtered_m wall_s\n");
    for (i, r) in ordered.iter().enumerate() {
        let c = &r["case"];
        let road = c["road"].get("class").or_else(|| c["road"].get("file")).and_then(Value::as_str).unwrap_or("?").to_string();
        let h = |k: usize| c["h_per_s"].get(k).and_then(Value::as_f64).map(|v| format!("{v:.3e}")).unwrap_or_else(|| "default".into());
        let f = |k: &str| r.get(k).and_then(Value::as_f64).map(|v| format!("{v:.4e}")).unwrap_or_else(|| "-".into());
        table.push_str(&format!(
            "{i} {} {} {road} {} {} {} {} {} {} {:.2}{}\n",
            c["test_model"].as_str().unwrap_or("?"),
            c["recovery_model"].as_str().unwrap_or(c["test_model"].as_str().unwrap_or("?")),
            h(0),
            h(1),
            c["noise_rms_mps2"],
            f("max_error_m"),
            f("rms_error_m"),
            f("max_error_filtered_m"),
            r["wall_s"].as_f64().unwrap_or(0.0),
            if r["status"] == "ok" { String::new() } else { format!(" FAILED: {}", r["error"].as_str().unwrap_or("")) }
        ));
    }
    // error against the body gain, one series per road
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for r in &ordered {
        let (Some(h), Some(e)) = (r["case"]["h_per_s"].get(0).and_then(Value::as_f64), r.get("max_error_m").and_then(Value::as_f64)) else {
            continue;
        };
        let road = &r["case"]["road"];
        let label = road.get("class").or_else(|| road.get("file")).map(|v| v.as_str().unwrap_or("?").to_string()).unwrap_or_default();
        match series.iter_mut().find(|(name, _)| *name == label) {
            Some((_, points)) => points.push((h, e * 1e3)),
            None => series.push((label, vec![(h, e * 1e3)])),
        }
    }
    let plot = a.out.with_extension("png");
    if !series.is_empty() {
        crate::study::plots::loglog(
            &plot,
            "sweep: max recovery error against the body gain, per road",
            "h_body (1/s)",
            "max error (mm)",
            &series,
        )?;
    }
    Ok(Output {
        text: format!(
            "{} cases ({} run now, {} already in {}), {failed} failed\n{table}{}",
            all.len(),
            written.len(),
            all.len() - written.len(),
            a.out.display(),
            if series.is_empty() { String::new() } else { format!("plot: {}\n", plot.display()) }
        ),
        json: json!({ "manifest": id, "cases": all.len(), "run": written.len(), "skipped": all.len() - written.len(), "failed": failed,
            "out": a.out, "plot": (!series.is_empty()).then(|| plot.display().to_string()) }),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_product_of_list_valued_keys() {
        let m: Value = serde_json::from_str(
            r#"{"test_model": ["quarter-car", "half-car-pitch"], "road": [{"class": "C", "length_m": 50, "seed": 1}, {"class": "D", "length_m": 50}],
                "h_per_s": [[1e7, 1e6], [1e8, 1e7], [8.998e6, 1.075e6]], "noise_rms_mps2": 0.01}"#,
        )
        .unwrap();
        let c = cases(&m).unwrap();
        assert_eq!(c.len(), 12);
        assert!(c.iter().all(|c| c["noise_rms_mps2"] == 0.01 && c["g_per_s"] == 2.0));
        // a single pair is not swept
        let m: Value = serde_json::from_str(r#"{"road": {"class": "C", "length_m": 50}, "h_per_s": [1e7, 1e6]}"#).unwrap();
        let c = cases(&m).unwrap();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0]["h_per_s"], json!([1e7, 1e6]));
    }

    #[test]
    fn bad_manifests_are_refused_with_the_key() {
        for (text, needle) in [
            (r#"{"road": [{"class": "C", "length_m": 50}], "gains": 1}"#, "unknown key 'gains'"),
            (r#"{"road": []}"#, "'road' is an empty list"),
            (r#"{"road": [{"class": "C", "length_m": 50}], "speed_mps": []}"#, "'speed_mps' is an empty list"),
            (r#"{"road": [{"class": "C"}]}"#, "positive length_m"),
            (r#"{"road": [{"clas": "C"}]}"#, "unknown road key 'clas'"),
            (r#"{"test_model": "quarter-car"}"#, "give 'road'"),
            (r#"[1, 2]"#, "JSON object"),
        ] {
            let m: Value = serde_json::from_str(text).unwrap();
            let e = cases(&m).err().map(|e| e.message).unwrap_or_default();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }

    #[test]
    fn the_manifest_id_ignores_key_order_and_sees_values() {
        let a: Value = serde_json::from_str(r#"{"road": {"class": "C", "length_m": 50}, "g_per_s": 2}"#).unwrap();
        let b: Value = serde_json::from_str(r#"{"g_per_s": 2, "road": {"length_m": 50, "class": "C"}}"#).unwrap();
        let c: Value = serde_json::from_str(r#"{"g_per_s": 3, "road": {"length_m": 50, "class": "C"}}"#).unwrap();
        assert_eq!(manifest_id(&a), manifest_id(&b));
        assert_ne!(manifest_id(&a), manifest_id(&c));
    }
}
