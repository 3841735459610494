"""The Python examples run (small settings) and the node makes the same run as explore."""

import subprocess
import sys

from conftest import REPO

EXAMPLES = REPO / "examples" / "python"


def run(script, *args):
    p = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True,
                       text=True, timeout=600, cwd=REPO)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def test_nbv_node_makes_the_same_run_as_explore():
    out = run("nbv_node.py", "--world", "arena", "--seed", "2", "--max-steps", "5", "--check",
              "--quiet")
    assert "same run as qexplore.explore: True" in out


def test_nbv_node_suggest_only():
    out = run("nbv_node.py", "--suggest-only", "--max-steps", "4", "--quiet")
    assert "stopped (decision_budget) after 4 decisions" in out


def test_compare_policies(tmp_path):
    png = tmp_path / "isc.png"
    out = run("compare_policies.py", "--seeds", "1", "--max-steps", "3", "--out", str(png))
    for policy in ("nbv", "frontier", "random"):
        assert f"\n{policy} " in out
    assert png.exists() == ("wrote" in out)
