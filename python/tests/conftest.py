"""Shared fixtures: the command-line tool to compare against, and helpers.

The CLI is located through ``QEXPLORE_BIN`` (set by ``.ci/run``), else
``$CARGO_TARGET_DIR/release/qexplore`` or ``<repo>/target/release/qexplore``, else it
is run through ``cargo run --release``.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import pytest

REPO = Path(__file__).resolve().parents[2]


def _find_cli() -> List[str]:
    env = os.environ.get("QEXPLORE_BIN")
    if env:
        return [env]
    candidates = []
    if os.environ.get("CARGO_TARGET_DIR"):
        candidates.append(Path(os.environ["CARGO_TARGET_DIR"]) / "release" / "qexplore")
    candidates.append(REPO / "target" / "release" / "qexplore")
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return [str(c)]
    cargo = shutil.which("cargo")
    if cargo is None:
        pytest.skip("no qexplore CLI: set QEXPLORE_BIN or build target/release/qexplore")
    return [cargo, "run", "--quiet", "--release", "--manifest-path", str(REPO / "Cargo.toml"),
            "--bin", "qexplore", "--"]


class Cli:
    """Runs the ``qexplore`` command-line tool."""

    def __init__(self, argv0: List[str]):
        self.argv0 = argv0

    def run(self, args: Sequence[str], stdin: str = "") -> subprocess.CompletedProcess:
        return subprocess.run(
            self.argv0 + [str(a) for a in args],
            input=stdin,
            capture_output=True,
            text=True,
            timeout=600,
        )

    def json(self, args: Sequence[str], stdin: str = "") -> Any:
        p = self.run(args, stdin)
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout)

    def error(self, args: Sequence[str], stdin: str = "") -> str:
        """The CLI's one-line message for bad input (exit 2), without ``error: ``."""
        p = self.run(args, stdin)
        assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1, p.stderr
        assert lines[0].startswith("error: "), lines[0]
        return lines[0][len("error: "):]


@pytest.fixture(scope="session")
def cli() -> Cli:
    return Cli(_find_cli())


def strip_ms(x: Any) -> Any:
    """A document without its ``elapsed_ms`` / ``*_ms`` fields (timings)."""
    if isinstance(x, dict):
        return {k: strip_ms(v) for k, v in x.items() if not k.endswith("_ms")}
    if isinstance(x, list):
        return [strip_ms(v) for v in x]
    return x


def as_python_message(cli_message: str, files: Optional[Dict[str, str]] = None) -> str:
    """The Python message for a CLI message: a flag ``--name`` is written as the argument
    ``name`` (``--max-steps`` as ``max_steps``), and ``--params FILE`` / a file the CLI
    read stand for the argument the Python call got instead."""
    msg = cli_message
    for path, arg in (files or {}).items():
        msg = msg.replace(f"--params {path}", arg).replace(path, arg)
    for flag in ["--world", "--policy", "--max-steps", "--map", "--kind", "--size", "--samples",
                 "--box", "--out", "--seed", "--sensor"]:
        if msg.startswith(flag):
            msg = flag[2:].replace("-", "_") + msg[len(flag):]
    return msg


def write_json(path: Path, doc: Any) -> Path:
    path.write_text(json.dumps(doc))
    return path
