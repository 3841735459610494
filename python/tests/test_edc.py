"""classify, compose, composition_table: shapes, dtypes, agreement with the CLI, errors."""

import json

import numpy as np
import pytest

import qexplore as q

from conftest import as_python_message


def random_points(rng, n):
    return rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, (n, 2))


def test_classify_single_points_give_an_int():
    s = q.classify([0.0, 0.0], [0.0, 1.0], [-1.0, 2.0])
    assert isinstance(s, int) and s == 1
    # Right of A->B, beyond B and far from it.
    assert q.classify((0, 0), (0, 1), (1, 2)) == 2
    # Tuples, lists, int and float32 arrays are all accepted.
    assert q.classify(np.array([0, 0], dtype=np.int32), np.array([0, 1], dtype=np.float32),
                      (0.0, -3.0)) in range(1, 21)


def test_classify_arrays_shapes_and_dtype():
    rng = np.random.default_rng(0)
    a, b, c = random_points(rng, 500)
    s = q.classify(a, b, c)
    assert isinstance(s, np.ndarray)
    assert s.shape == (500,) and s.dtype == np.int64
    assert s.min() >= 1 and s.max() <= 20
    # Row by row the same as single calls.
    assert all(s[i] == q.classify(a[i], b[i], c[i]) for i in range(0, 500, 7))
    # Broadcasting a single baseline against rows of C.
    s2 = q.classify([0.0, 0.0], [0.0, 1.0], c)
    assert s2.shape == (500,)
    assert all(s2[i] == q.classify([0, 0], [0, 1], c[i]) for i in range(0, 500, 11))
    # No rows: an empty array.
    e = q.classify(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)))
    assert e.shape == (0,) and e.dtype == np.int64
    # Non-contiguous views work too.
    big = rng.uniform(-3, 3, (200, 4))
    s3 = q.classify(big[:, 0:2], big[:, 2:4], big[::-1, 1:3])
    assert np.array_equal(s3, q.classify(big[:, 0:2].copy(), big[:, 2:4].copy(), big[::-1, 1:3].copy()))


def test_classify_agrees_with_the_cli(cli):
    rng = np.random.default_rng(7)
    a, b, c = random_points(rng, 300)
    # Exact ties on the region boundaries.
    a[:4] = 0.0
    b[:4] = [0.0, 1.0]
    c[:4] = [[0.0, 0.5], [0.0, 1.0], [1.0, 1.0], [0.0, -1.0]]
    lines = "\n".join(json.dumps({"a": list(a[i]), "b": list(b[i]), "c": list(c[i])})
                      for i in range(len(a)))
    p = cli.run(["edc", "classify"], lines + "\n")
    assert p.returncode == 0, p.stderr
    want = np.array([json.loads(l)["state"] for l in p.stdout.splitlines()])
    assert np.array_equal(q.classify(a, b, c), want)


def test_classify_errors(cli):
    # Coincident A and B: the CLI's message after its location prefix.
    cli_msg = cli.error(["edc", "classify"], '{"a": [1, 1], "b": [1, 1], "c": [0, 0]}\n')
    assert cli_msg.startswith("stdin line 1: ")
    with pytest.raises(ValueError) as e:
        q.classify([1, 1], [1, 1], [0, 0])
    assert str(e.value) == cli_msg[len("stdin line 1: "):]
    rows = np.zeros((3, 2))
    rows[:, 1] = 1.0
    a = np.zeros((3, 2))
    a[2] = [0.0, 1.0]
    with pytest.raises(ValueError) as e:
        q.classify(a, rows, np.ones((3, 2)))
    assert str(e.value) == "row 2: " + cli_msg[len("stdin line 1: "):]
    # NaN and infinities anywhere.
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        for args in ((bad, [0, 1], [1, 1]), ([0, 0], bad, [1, 1]), ([0, 0], [0, 1], bad)):
            with pytest.raises(ValueError, match="not a finite number"):
                q.classify(*args)
    with pytest.raises(ValueError, match="row 1: .*not a finite number"):
        q.classify(np.zeros((2, 2)), [0, 1], [[1, 1], [np.nan, 1]])
    # Wrong shapes, disagreeing rows, things that are not numbers.
    with pytest.raises(ValueError, match=r"a must have shape \(2,\) or \(N, 2\), got \(3,\)"):
        q.classify([0, 0, 0], [0, 1], [1, 1])
    with pytest.raises(ValueError, match=r"c must have shape .* got \(4, 3\)"):
        q.classify([0, 0], [0, 1], np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"b must have shape .* got \(2, 2, 2\)"):
        q.classify([0, 0], np.zeros((2, 2, 2)), [1, 1])
    with pytest.raises(ValueError, match="a has 3 rows but c has 4"):
        q.classify(np.zeros((3, 2)), [0, 1], np.zeros((4, 2)))
    with pytest.raises(ValueError):
        q.classify("ab", [0, 1], [1, 1])
    with pytest.raises(ValueError):
        q.classify(None, [0, 1], [1, 1])
    with pytest.raises(ValueError):
        q.classify({"x": 1}, [0, 1], [1, 1])


def test_composition_table_is_the_clis(cli):
    t = q.composition_table()
    assert t.shape == (20, 20, 20) and t.dtype == np.float64
    doc = cli.json(["compose-table"])
    assert np.array_equal(t, np.array(doc["table"]))
    np.testing.assert_allclose(t.sum(axis=2), 1.0, atol=1e-9)
    # Regenerated with few samples: the same as the CLI's for the same seed and box.
    t2 = q.composition_table(samples=40, seed=3, box=(-1.5, 1.5, -2, 2.5))
    doc2 = cli.json(["compose-table", "--samples", "40", "--seed", "3", "--box=-1.5,1.5,-2,2.5"])
    assert np.array_equal(t2, np.array(doc2["table"]))


def test_composition_table_errors(cli):
    for args, kw in [(["--samples", "0"], {"samples": 0}),
                     (["--box=1,-1,0,1"], {"box": (1, -1, 0, 1)})]:
        want = as_python_message(cli.error(["compose-table"] + args))
        with pytest.raises(ValueError) as e:
            q.composition_table(**kw)
        assert str(e.value) == want
    with pytest.raises(ValueError, match=r"box\[1\] is not a finite number"):
        q.composition_table(box=(0, np.nan, 0, 1))
    with pytest.raises(ValueError, match=r"box must have shape \(4,\)"):
        q.composition_table(box=(0, 1, 0))
    with pytest.raises(ValueError, match="samples must be an integer"):
        q.composition_table(samples=-5)


def test_compose_matches_the_table():
    t = q.composition_table()
    rng = np.random.default_rng(1)
    p1 = rng.dirichlet(np.ones(20), size=6)
    p2 = rng.dirichlet(np.ones(20), size=6)
    out = q.compose(p1, p2)
    assert out.shape == (6, 20) and out.dtype == np.float64
    want = np.einsum("ni,nj,ijk->nk", p1, p2, t)
    want /= want.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-15)
    one = q.compose(p1[0], p2[0])
    assert one.shape == (20,)
    assert np.array_equal(one, out[0])
    # One-hot inputs pick a row of the table.
    e = np.eye(20)
    np.testing.assert_allclose(q.compose(e[4], e[12]), t[4, 12] / t[4, 12].sum(), atol=1e-15)
    # Broadcasting a single distribution.
    assert q.compose(p1[0], p2).shape == (6, 20)


def test_compose_errors():
    u = np.full(20, 0.05)
    with pytest.raises(ValueError, match=r"p1 sums to 0\.5\d*, not 1"):
        q.compose(u / 2, u)
    bad = u.copy()
    bad[3] = -0.05
    bad[4] = 0.15
    with pytest.raises(ValueError, match=r"p2\[3\] is negative"):
        q.compose(u, bad)
    nan = u.copy()
    nan[0] = np.nan
    with pytest.raises(ValueError, match=r"p1\[0\] is not a finite number"):
        q.compose(nan, u)
    with pytest.raises(ValueError, match=r"p1 must have shape \(20,\) or \(N, 20\), got \(19,\)"):
        q.compose(u[:19], u)
    rows = np.tile(u, (3, 1))
    rows[1, 0] = 0.5
    with pytest.raises(ValueError, match=r"p2\[1\] sums to"):
        q.compose(u, rows)
    with pytest.raises(ValueError, match="p1 has 3 rows but p2 has 2"):
        q.compose(np.tile(u, (3, 1)), np.tile(u, (2, 1)))
