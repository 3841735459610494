"""propagate: the same document as `qexplore propagate`, and its errors."""

import itertools
import json

import numpy as np
import pytest

import qexplore as q

from conftest import as_python_message, strip_ms, write_json


def random_graph(rng, landmarks=5, observed=6):
    ids = [list(t) for t in itertools.permutations(range(1, landmarks + 1), 3) if t[0] < t[1]]
    rng.shuffle(ids)
    ids = ids[:14]
    nodes = []
    for i, t in enumerate(ids):
        prior = None
        if i < observed:
            prior = list(rng.dirichlet(np.full(20, 0.3)))
            prior = [x / sum(prior) for x in prior]
        nodes.append({"id": [int(x) for x in t], "prior": prior})
    return {"nodes": nodes}


@pytest.mark.parametrize("method", ["exact", "greedy", "bp"])
def test_same_document_as_the_cli(cli, tmp_path, method):
    rng = np.random.default_rng({"exact": 1, "greedy": 2, "bp": 3}[method])
    for k in range(3):
        g = random_graph(rng, landmarks=4 + k % 2)
        path = write_json(tmp_path / f"g{k}.json", g)
        want = cli.run(["propagate", "--graph", path, "--method", method])
        if want.returncode != 0:
            # Inconsistent priors: the same error.
            with pytest.raises(ValueError) as e:
                q.propagate(path, method=method)
            assert "error: " + str(e.value) == want.stderr.strip()
            continue
        doc = json.loads(want.stdout)
        got = q.propagate(g, method=method)
        assert strip_ms(got) == strip_ms(doc)
        # A path to the file gives the same.
        assert strip_ms(q.propagate(str(path), method=method)) == strip_ms(doc)
        assert strip_ms(q.propagate(path, method=method)) == strip_ms(doc)


def test_explicit_factors_and_defaults(cli, tmp_path):
    u = [0.05] * 20
    one_hot = [0.0] * 20
    one_hot[2] = 1.0
    g = {
        "nodes": [{"id": [1, 2, 3], "prior": one_hot}, {"id": [2, 3, 4], "prior": u},
                  {"id": [1, 2, 4]}],
        "factors": [{"p1": [1, 2, 3], "p2": [2, 3, 4], "t": [1, 2, 4]}],
    }
    path = write_json(tmp_path / "g.json", g)
    doc = cli.json(["propagate", "--graph", path, "--method", "exact"])
    got = q.propagate(g)  # the default method is exact
    assert got["method"] == "exact"
    assert strip_ms(got) == strip_ms(doc)
    assert got["nodes"] == 3 and got["factors"] == 1


def test_errors_are_the_clis(cli, tmp_path):
    u = [0.05] * 20
    cases = [
        {"nodes": [{"id": [1, 1, 2]}]},                                  # coincident ids
        {"nodes": [{"id": [1, 2]}]},                                     # wrong length
        {"nodes": [{"id": [1, 2, 3], "prior": u[:19]}]},                 # 19 values
        {"nodes": [{"id": [1, 2, 3], "prior": [0.1] * 20}]},             # sums to 2
        {"nodes": [{"id": [1, 2, 3], "prior": [-0.05] + [1.05 / 19] * 19}]},
        {"nodes": [{"id": [1, 2, 3]}, {"id": [1, 2, 3]}]},               # listed twice
        {"nodes": [{"id": [1, 2, 3]}], "factors": [{"p1": [1, 2, 3], "p2": [2, 3, 4],
                                                      "t": [1, 2, 4]}]},  # unknown node
    ]
    for k, g in enumerate(cases):
        path = write_json(tmp_path / f"bad{k}.json", g)
        want = cli.error(["propagate", "--graph", path])
        with pytest.raises(ValueError) as e:
            q.propagate(g, method="greedy")
        assert str(e.value) == want, k
    # NaN in a prior (JSON cannot carry it).
    nan = list(u)
    nan[7] = float("nan")
    with pytest.raises(ValueError, match=r"nodes\[0\]\.prior\[7\] is not a finite number"):
        q.propagate({"nodes": [{"id": [1, 2, 3], "prior": nan}]})
    # Too large for exact elimination: the CLI's message, with the file named as given.
    many = {"nodes": [{"id": list(t), "prior": u} for t in itertools.permutations(range(1, 8), 3)
                      if t[0] < t[1]]}
    path = write_json(tmp_path / "large.json", many)
    want = cli.error(["propagate", "--graph", path, "--method", "exact",
                      "--max-factor-entries", "1000"])
    with pytest.raises(ValueError) as e:
        q.propagate(str(path), method="exact", max_factor_entries=1000)
    assert str(e.value) == want
    with pytest.raises(ValueError) as e:
        q.propagate(many, method="exact", max_factor_entries=1000)
    assert str(e.value) == as_python_message(want, {str(path): "graph"})
    # Other bad arguments.
    with pytest.raises(ValueError, match="method: `loopy` is not one of exact, greedy, bp"):
        q.propagate({"nodes": []}, method="loopy")
    with pytest.raises(ValueError, match="cannot read /nonexistent/graph.json"):
        q.propagate("/nonexistent/graph.json")
    with pytest.raises(ValueError, match="graph must be a dict"):
        q.propagate(42)
    with pytest.raises(ValueError, match="graph: unknown field `edges`"):
        q.propagate({"edges": []})


def test_ctrl_c_interrupts_a_long_propagation():
    import os
    import signal
    import threading

    rng = np.random.default_rng(0)
    ids = [list(t) for t in itertools.combinations(range(1, 18), 3)]
    nodes = [{"id": t, "prior": list(rng.dirichlet(np.ones(20))) if i % 3 == 0 else None}
             for i, t in enumerate(ids)]
    # Python's own SIGINT handler (a background process inherits SIGINT ignored).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            q.propagate({"nodes": nodes}, method="bp")
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
