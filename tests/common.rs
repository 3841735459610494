//! Helpers shared by the CLI tests.
#![allow(dead_code)]

use std::io::Write;
use std::process::{Command, Output, Stdio};

/// Path of the built `qexplore` binary.
pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_qexplore")
}

/// Run `qexplore args...` with `stdin` fed in, returning the finished output.
pub fn run(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(bin())
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn qexplore");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(stdin.as_bytes())
        .expect("write stdin");
    child.wait_with_output().expect("wait qexplore")
}

/// Parse stdout as one JSON document.
pub fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}): {}\nstderr: {}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// Run `qexplore args...`, assert it succeeded (showing stderr if not), and parse stdout
/// as one JSON document.
pub fn run_ok(args: &[&str], stdin: &str) -> serde_json::Value {
    let out = run(args, stdin);
    assert!(
        out.status.success(),
        "qexplore {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    json(&out)
}
