//! Helpers shared by the end-to-end tests: run the `roadrec` binary, read its JSON.

#![allow(dead_code)]

use serde_json::Value;
use std::process::{Command, Output};

/// Runs the built `roadrec` with `args` (CI=true: no progress bars).
pub fn roadrec(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_roadrec")).args(args).env("CI", "true").output().expect("run roadrec")
}

/// Runs `roadrec --json args`, asserts success and returns the JSON on stdout.
pub fn json_ok(args: &[&str]) -> Value {
    let mut all = vec!["--json"];
    all.extend_from_slice(args);
    let out = roadrec(&all);
    assert!(out.status.success(), "roadrec {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("roadrec {args:?}: stdout is not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}
