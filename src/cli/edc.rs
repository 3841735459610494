//! `qexplore edc ...`: Extended Double Cross utilities (contract: `docs/cli.md`).

use super::{CliError, CliResult};
use std::io::{BufRead, Write};

/// Subcommands of `qexplore edc`.
#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// Read JSON lines `{"a": [x, y], "b": [x, y], "c": [x, y]}` on stdin and write one
    /// line `{"state": k}` per input line (the EDC state of C relative to A→B).
    Classify,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Line {
    a: [f64; 2],
    b: [f64; 2],
    c: [f64; 2],
}

#[derive(serde::Serialize)]
struct Out {
    state: u8,
}

/// Run the subcommand.
pub fn run(cmd: Cmd) -> CliResult {
    match cmd {
        Cmd::Classify => classify(std::io::stdin().lock()),
    }
}

/// Classify every line of `input`; prints nothing unless every line is valid.
fn classify(input: impl BufRead) -> CliResult {
    let mut out = Vec::new();
    for (i, line) in input.lines().enumerate() {
        let n = i + 1;
        let line = line.map_err(|e| CliError::bad(format!("stdin line {n}: {e}")))?;
        if line.trim().is_empty() {
            continue;
        }
        let l: Line = serde_json::from_str(&line)
            .map_err(|e| CliError::bad(format!("stdin line {n}: {e}")))?;
        let s = qmap::edc::classify(l.a, l.b, l.c)
            .map_err(|e| CliError::bad(format!("stdin line {n}: {e}")))?;
        let text = serde_json::to_string(&Out { state: s.number() })
            .map_err(|e| CliError::Internal(e.into()))?;
        out.push(text);
    }
    let stdout = std::io::stdout();
    let mut lock = stdout.lock();
    for t in out {
        writeln!(lock, "{t}").map_err(|e| CliError::Internal(e.into()))?;
    }
    lock.flush().map_err(|e| CliError::Internal(e.into()))
}
