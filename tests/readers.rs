//! Readers that no input breaks: every reader is fed mutated copies of a valid file (byte flips,
//! truncation, repeated, swapped and deleted lines, inserted bytes, numbers replaced by NaN,
//! inf, 1e308, -0, empty or text) through the command a user would run, in this process
//! ([`roadrec::cli::run_args`]). Every case must end without a panic; a rejection exits 2 with a
//! message and leaves no output file; an accepted file gives an output that reads back.
//!
//! The CI runs `CI_CASES` cases per reader; `cargo test --release --test readers -- --ignored`
//! runs `LONG_CASES` per reader; `ROADREC_MUTATION_READERS=name,...` picks readers.

use roadrec::cli::run_args;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

const CI_CASES: usize = 1000;
const LONG_CASES: usize = 100_000;

/// A small deterministic generator (SplitMix64): the same seed gives the same cases everywhere.
struct Mutator(u64);

/// What a number may be replaced with.
const REPLACEMENTS: [&str; 16] =
    ["NaN", "nan", "inf", "-inf", "1e308", "-1e308", "-0", "", "x", "1e-320", "0", "-1", "99999999999999999999", "0x10", "1,5", "\"2\""];

/// Bytes that may be inserted.
const JUNK: &[u8] = b"\0\xff,;\n\r\t\" e-+.9<>/=";

impl Mutator {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next() % n as u64) as usize }
    }

    /// One to three mutations of `seed`, and what they were.
    fn mutate(&mut self, seed: &[u8]) -> (Vec<u8>, String) {
        let mut bytes = seed.to_vec();
        let mut what = Vec::new();
        for _ in 0..=self.below(3) {
            what.push(self.mutate_once(&mut bytes));
        }
        (bytes, what.join("; "))
    }

    fn mutate_once(&mut self, bytes: &mut Vec<u8>) -> String {
        let lines = line_spans(bytes);
        match self.below(8) {
            0 if !bytes.is_empty() => {
                let at = self.below(bytes.len());
                bytes[at] ^= 1 << self.below(8);
                format!("flip a bit of byte {at}")
            }
            1 => {
                let at = self.below(bytes.len() + 1);
                bytes.truncate(at);
                format!("truncate at byte {at}")
            }
            2 if !lines.is_empty() => {
                let (a, b) = lines[self.below(lines.len())];
                let line = bytes[a..b].to_vec();
                bytes.splice(b..b, line);
                format!("repeat the line at byte {a}")
            }
            3 if !lines.is_empty() => {
                let (a, b) = lines[self.below(lines.len())];
                bytes.drain(a..b);
                format!("delete the line at byte {a}")
            }
            4 if lines.len() > 1 => {
                let (i, j) = (self.below(lines.len()), self.below(lines.len()));
                let (first, second) = (lines[i.min(j)], lines[i.max(j)]);
                if first != second {
                    let mut swapped = bytes[..first.0].to_vec();
                    swapped.extend_from_slice(&bytes[second.0..second.1]);
                    swapped.extend_from_slice(&bytes[first.1..second.0]);
                    swapped.extend_from_slice(&bytes[first.0..first.1]);
                    swapped.extend_from_slice(&bytes[second.1..]);
                    *bytes = swapped;
                }
                format!("swap the lines at bytes {} and {}", first.0, second.0)
            }
            5 => {
                let at = self.below(bytes.len() + 1);
                let junk: Vec<u8> = (0..=self.below(6)).map(|_| JUNK[self.below(JUNK.len())]).collect();
                bytes.splice(at..at, junk.iter().copied());
                format!("insert {junk:?} at byte {at}")
            }
            _ => {
                let numbers = number_spans(bytes);
                if numbers.is_empty() {
                    return "no number to replace".into();
                }
                let (a, b) = numbers[self.below(numbers.len())];
                let with = REPLACEMENTS[self.below(REPLACEMENTS.len())];
                bytes.splice(a..b, with.bytes());
                format!("replace the number at byte {a} with '{with}'")
            }
        }
    }
}

/// Each line's byte range, its newline included.
fn line_spans(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'\n' {
            spans.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < bytes.len() {
        spans.push((start, bytes.len()));
    }
    spans
}

/// The byte ranges of numbers (runs of digits, signs, points and exponents with a digit).
fn number_spans(bytes: &[u8]) -> Vec<(usize, usize)> {
    let is_part = |b: u8| b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+' | b'e' | b'E');
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if is_part(bytes[i]) && (i == 0 || !bytes[i - 1].is_ascii_alphabetic()) {
            let start = i;
            while i < bytes.len() && is_part(bytes[i]) {
                i += 1;
            }
            if bytes[start..i].iter().any(u8::is_ascii_digit) {
                spans.push((start, i));
            }
        } else {
            i += 1;
        }
    }
    spans
}

/// A command run on files given as paths: its exit code and error message.
type Command = fn(&str) -> (u8, String);

/// A reader under test: the valid file it starts from and the command that reads it.
struct Reader {
    name: &'static str,
    /// File name of the mutated input (its extension can matter to the reader).
    file: &'static str,
    seed: Vec<u8>,
    /// Reads the input (path, output path) as a user would: exit code and error message.
    run: fn(&str, &str) -> (u8, String),
    /// The command writes its output to the output path.
    writes: bool,
    /// How an accepted output is read back (a command line given the output path).
    read_back: Option<Command>,
    /// A valid input may still fail to compute (exit 1 with its reason), e.g. a model whose
    /// mutated geometry has no static equilibrium.
    may_fail: bool,
}

#[derive(Debug, Default)]
struct Tally {
    accepted: usize,
    rejected: usize,
    /// Valid inputs whose computation failed (exit 1).
    failed: usize,
    /// What went wrong (the first ten).
    failures: Vec<String>,
}

/// Runs `cases` mutated inputs through `reader` and checks each outcome.
fn fuzz(reader: &Reader, cases: usize, seed: u64) -> Tally {
    let dir = tempfile::tempdir().expect("temporary directory");
    let input = dir.path().join(reader.file);
    let out = dir.path().join("out.csv");
    let (input_text, out_text) = (input.display().to_string(), out.display().to_string());
    std::fs::write(&input, &reader.seed).expect("write the seed");
    let (code, message) = (reader.run)(&input_text, &out_text);
    assert_eq!(code, 0, "{}: the unmutated seed is refused: {message}", reader.name);
    let show = std::env::var_os("ROADREC_SHOW_REJECTIONS").is_some();
    let mut mutator = Mutator(seed);
    let mut tally = Tally::default();
    let previous_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for case in 0..cases {
        let (bytes, what) = mutator.mutate(&reader.seed);
        std::fs::write(&input, &bytes).expect("write the mutated input");
        let _ = std::fs::remove_file(&out);
        let outcome = catch_unwind(AssertUnwindSafe(|| (reader.run)(&input_text, &out_text)));
        let failure = match outcome {
            Err(panic) => Some(format!("panicked: {}", panic_text(&panic))),
            Ok((0, _)) => {
                tally.accepted += 1;
                accepted_problem(reader, &out, &out_text)
            }
            Ok((2, message)) if !message.trim().is_empty() => {
                tally.rejected += 1;
                if show && tally.rejected % 50 == 1 {
                    eprintln!("  {} ({what}): {message}", reader.name);
                }
                out.exists().then(|| format!("rejected ({message}) but left an output file"))
            }
            Ok((1, message)) if reader.may_fail && !message.trim().is_empty() => {
                tally.failed += 1;
                out.exists().then(|| format!("failed ({message}) but left an output file"))
            }
            Ok((code, message)) => Some(format!("exit {code} with message '{message}'")),
        };
        if let Some(failure) = failure {
            let kept = keep(reader, case, &bytes);
            tally.failures.push(format!("{} case {case} ({what}): {failure}; the input is kept at {}", reader.name, kept.display()));
            if tally.failures.len() == 10 {
                break;
            }
        }
    }
    std::panic::set_hook(previous_hook);
    tally
}

fn accepted_problem(reader: &Reader, out: &Path, out_text: &str) -> Option<String> {
    if !reader.writes {
        return None;
    }
    if !out.exists() {
        return Some("exit 0 but no output file".into());
    }
    let read_back = reader.read_back?;
    match catch_unwind(AssertUnwindSafe(|| read_back(out_text))) {
        Ok((0, _)) => None,
        Ok((code, message)) => Some(format!("its output does not read back: exit {code}: {message}")),
        Err(panic) => Some(format!("reading its output back panicked: {}", panic_text(&panic))),
    }
}

fn panic_text(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic.downcast_ref::<String>().cloned().or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_string())).unwrap_or_default()
}

/// Keeps a failing input under `target/` so that it can be replayed.
fn keep(reader: &Reader, case: usize, bytes: &[u8]) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("mutation-failures");
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("{}-{case}-{}", reader.name, reader.file));
    let _ = std::fs::write(&path, bytes);
    path
}

fn words(text: &str) -> Vec<String> {
    text.split_whitespace().map(str::to_string).collect()
}

/// Runs a command line given as one string: exit code and error message.
fn cli(line: &str) -> (u8, String) {
    let (code, _, message) = run_args(&words(line));
    (code, message)
}

/// A library reader's result as the command line reports it: exit 2 with the message.
fn as_exit<T, E: std::fmt::Display>(result: Result<T, E>) -> (u8, String) {
    result.map_or_else(|e| (2, e.to_string()), |_| (0, String::new()))
}

fn data(path: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(path)).expect("seed file")
}

/// The first `n` lines of a file.
fn head(bytes: &[u8], n: usize) -> Vec<u8> {
    line_spans(bytes).iter().take(n).flat_map(|&(a, b)| bytes[a..b].to_vec()).collect()
}

/// A road CSV and the recording a quarter car makes over it, from the commands themselves.
fn made_files() -> (Vec<u8>, Vec<u8>) {
    let dir = tempfile::tempdir().expect("temporary directory");
    let road = dir.path().join("road.csv").display().to_string();
    let accelerations = dir.path().join("acc.csv").display().to_string();
    assert_eq!(run_args(&words(&format!("road generate --class C --length-m 4 --out {road}"))).0, 0);
    assert_eq!(run_args(&words(&format!("simulate --model quarter-car --road {road} --out {accelerations}"))).0, 0);
    (std::fs::read(&road).expect("road"), std::fs::read(&accelerations).expect("recording"))
}

const ERD: &str =
    "ERDFILEV2.00\n 2, 6, -1, 1, 5, 0.25, -1,\nTITLE test\nUNITSNAMmm      mm\nXUNITS  m\nEND\n1 10\n2 20\n3 30\n4 40\n5 50\n6 60\n";

fn readers() -> Vec<Reader> {
    let (road, recording) = made_files();
    let import = |input: &str, out: &str| cli(&format!("road import {input} --out {out}"));
    let read_back: Option<Command> = Some(|out| cli(&format!("road import {out} --out {out}.again.csv")));
    vec![
        Reader { name: "road-csv", file: "road.csv", seed: road, run: import, writes: true, read_back, may_fail: false },
        Reader {
            name: "two-column",
            file: "profile.txt",
            seed: head(&data("tests/data/roads/iri_example_profile_1.txt"), 300),
            run: import,
            writes: true,
            read_back,
            may_fail: false,
        },
        Reader {
            name: "erd",
            file: "profile.erd",
            seed: ERD.as_bytes().to_vec(),
            run: |input, out| cli(&format!("road import {input} --channel 2 --out {out}")),
            writes: true,
            read_back,
            may_fail: false,
        },
        Reader {
            name: "opencrg",
            file: "surface.crg",
            seed: data("tests/data/crg/handmade_sloped.crg"),
            run: |input, out| cli(&format!("road import {input} --lateral-m 0.5 --out {out}")),
            writes: true,
            read_back,
            may_fail: false,
        },
        Reader {
            name: "acceleration-csv",
            file: "acc.csv",
            seed: recording,
            run: |input, out| cli(&format!("recover --model quarter-car --accel {input} --out {out}")),
            writes: true,
            read_back: Some(|out| cli(&format!("road import {out} --speed-mps 10 --out {out}.again.csv"))),
            may_fail: false,
        },
        Reader {
            name: "model-file",
            file: "corner.urdf",
            seed: data("models/macpherson.urdf"),
            run: |input, _| cli(&format!("equilibrium --model {input}")),
            writes: false,
            read_back: None,
            may_fail: true,
        },
        Reader {
            name: "standard-urdf",
            file: "standard.urdf",
            seed: data("tests/data/models/quarter_car_standard.urdf"),
            run: |input, _| cli(&format!("equilibrium --model {input}")),
            writes: false,
            read_back: None,
            may_fail: true,
        },
        Reader {
            name: "sweep-manifest",
            file: "sweep.json",
            seed: br#"{"road": [{"class": "C", "length_m": 20, "seed": 1}, {"class": "D", "length_m": 20}], "h_per_s": [[1e7, 1e6], [9e6, 1e6]], "g_per_s": [2.0, 3.0], "noise_rms_mps2": 0.01, "speed_mps": 10.0}"#.to_vec(),
            // the cases a sweep would run, without running them
            run: |input, _| as_exit(std::fs::read_to_string(input).map_err(|e| e.to_string()).and_then(|t| roadrec::cli::sweep_cases(&t).map_err(|e| e.message))),
            writes: false,
            read_back: None,
            may_fail: false,
        },
        Reader {
            name: "study-config",
            file: "study.json",
            seed: br#"{"speed_mps": 10.0, "rate_hz": 512.0, "g_per_s": 2.0, "h_per_s": [8.998e6, 1.075e6], "highpass_hz": 0.1, "method": "bdf"}"#.to_vec(),
            // the configuration as the study reads and checks it before it runs
            run: |input, _| as_exit(roadrec::study::StudyConfig::read(Path::new(input)).and_then(|c| c.check())),
            writes: false,
            read_back: None,
            may_fail: false,
        },
    ]
}

fn run_all(cases: usize) {
    let mut failures = Vec::new();
    // `ROADREC_MUTATION_READERS=standard-urdf,erd` runs those readers only (same seeds)
    let only = std::env::var("ROADREC_MUTATION_READERS").ok();
    let chosen = |name: &str| only.as_deref().is_none_or(|list| list.split(',').any(|n| n == name));
    for (i, reader) in readers().iter().enumerate() {
        if !chosen(reader.name) {
            continue;
        }
        let start = std::time::Instant::now();
        let tally = fuzz(reader, cases, 0x5eed + i as u64);
        eprintln!(
            "{}: {cases} cases in {:.1} s, {} accepted, {} rejected, {} failed to compute",
            reader.name,
            start.elapsed().as_secs_f64(),
            tally.accepted,
            tally.rejected,
            tally.failed
        );
        assert!(tally.rejected > 0, "{}: no mutation was rejected, so the cases test nothing", reader.name);
        failures.extend(tally.failures);
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn no_mutated_file_breaks_a_reader() {
    run_all(CI_CASES);
}

#[test]
#[ignore = "long: 1e5 cases per reader (cargo test --release --test readers -- --ignored)"]
fn no_mutated_file_breaks_a_reader_long() {
    run_all(LONG_CASES);
}

#[test]
fn the_mutator_changes_its_seed() {
    let mut m = Mutator(1);
    let seed = b"time_s,elevation_m\n0,1.5\n1,2.5\n";
    let changed = (0..200).filter(|_| m.mutate(seed).0 != seed).count();
    assert!(changed > 180, "only {changed} of 200 mutations changed the file");
    assert_eq!(number_spans(b"a1,2.5e-3\nx-1"), vec![(3, 9), (12, 13)], "a digit inside a name is not a number");
    assert_eq!(line_spans(b"a\nbc"), vec![(0, 2), (2, 4)]);
}
