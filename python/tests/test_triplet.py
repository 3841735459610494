"""estimate_triplet: bit-identical to `qexplore triplet estimate`, and its errors."""

import json
import math

import numpy as np
import pytest

import qexplore as q

from conftest import strip_ms, write_json


def wrap(x):
    return math.atan2(math.sin(x), math.cos(x))


def random_case(rng):
    """Views of three landmarks from 2-4 random camera poses, with random noise."""
    lm = rng.uniform(-3, 3, (3, 2))
    k = int(rng.integers(2, 5))
    poses = np.column_stack([rng.uniform(-3, 3, (k, 2)), rng.uniform(-math.pi, math.pi, k)])
    views = []
    for i, (x, y, th) in enumerate(poses):
        az = [wrap(math.atan2(ly - y, lx - x) - th + rng.normal(0, 0.02)) for lx, ly in lm]
        v = {"a": az[0], "b": az[1], "c": az[2]}
        if i + 1 < k:
            nx, ny, _ = poses[i + 1]
            v["heading"] = wrap(math.atan2(ny - y, nx - x) - th)
        views.append(v)
    return {
        "views": views,
        "azimuth_noise_deg": float(rng.uniform(0.5, 4)),
        "heading_noise_deg": float(rng.uniform(1, 8)),
    }


def test_identical_to_the_cli_on_100_random_inputs(cli, tmp_path):
    rng = np.random.default_rng(2024)
    methods = ["full", "fast", "baseline"]
    compared = errors = 0
    for n in range(100):
        case = random_case(rng)
        method = methods[n % 3]
        seed = int(rng.integers(0, 2**63))
        path = write_json(tmp_path / f"views{n}.json", case)
        p = cli.run(["triplet", "estimate", "--input", path, "--method", method, "--seed", seed])
        if p.returncode == 0:
            want = json.loads(p.stdout)
            got = q.estimate_triplet(case["views"], case["azimuth_noise_deg"],
                                     case["heading_noise_deg"], method=method, seed=seed)
            assert strip_ms(got) == strip_ms(want), (n, method)
            assert got["elapsed_ms"] >= 0
            compared += 1
        else:
            # Degenerate geometry: the same message.
            assert p.returncode == 2, p.stderr
            with pytest.raises(ValueError) as e:
                q.estimate_triplet(case["views"], case["azimuth_noise_deg"],
                                   case["heading_noise_deg"], method=method, seed=seed)
            assert "error: " + str(e.value) == p.stderr.strip()
            errors += 1
    assert compared >= 90, (compared, errors)


def test_output_document():
    case = random_case(np.random.default_rng(5))
    r = q.estimate_triplet(case["views"], method="fast")
    assert set(r) == {"distribution", "map_state", "method", "camera_states", "hypotheses",
                      "views_used", "widened", "fallback", "fit", "elapsed_ms"}
    assert len(r["distribution"]) == 20 and abs(sum(r["distribution"]) - 1) < 1e-9
    assert 1 <= r["map_state"] <= 20
    assert r["map_state"] == int(np.argmax(r["distribution"])) + 1
    assert len(r["camera_states"]) == len(case["views"])
    assert r["method"] == "fast"
    # Defaults are the CLI's: noise 2° and 5°, method full, seed 0.
    assert strip_ms(q.estimate_triplet(case["views"])) == strip_ms(
        q.estimate_triplet(case["views"], 2.0, 5.0, method="full", seed=0))
    # Views as sequences (a, b, c[, heading]) are the same views.
    seqs = [[v["a"], v["b"], v["c"]] + ([v["heading"]] if "heading" in v else [])
            for v in case["views"]]
    assert strip_ms(q.estimate_triplet(seqs, method="fast")) == strip_ms(r)
    # Estimator parameters as in the input file's "params".
    r2 = q.estimate_triplet(case["views"], method="fast", params={})
    assert strip_ms(r2) == strip_ms(r)


def test_errors_are_the_clis(cli, tmp_path):
    case = random_case(np.random.default_rng(9))
    views = case["views"]
    missing = [dict(v) for v in views]
    missing[0].pop("heading")
    for doc, kwargs in [
        ({"views": views, "azimuth_noise_deg": -1.0}, {"azimuth_noise_deg": -1.0}),
        ({"views": views, "heading_noise_deg": -0.5}, {"heading_noise_deg": -0.5}),
        ({"views": missing}, {}),
    ]:
        path = write_json(tmp_path / "bad.json", doc)
        want = cli.error(["triplet", "estimate", "--input", path])
        with pytest.raises(ValueError) as e:
            q.estimate_triplet(doc["views"], **kwargs)
        assert str(e.value) == want
    # NaN (the CLI's JSON cannot carry it): named by field.
    nan = [dict(v) for v in views]
    nan[1]["b"] = float("nan")
    with pytest.raises(ValueError, match=r"views\[1\]"):
        q.estimate_triplet(nan)
    with pytest.raises(ValueError, match="azimuth_noise_deg must be a finite number"):
        q.estimate_triplet(views, float("nan"))
    with pytest.raises(ValueError, match=r"views\[0\]: missing field `c`"):
        q.estimate_triplet([{"a": 0.1, "b": 0.2}])
    with pytest.raises(ValueError, match="views must be a sequence"):
        q.estimate_triplet(3)
    with pytest.raises(ValueError, match="method: `slow` is not one of full, fast, baseline"):
        q.estimate_triplet(views, method="slow")
    with pytest.raises(ValueError, match="seed must be an integer"):
        q.estimate_triplet(views, seed=-1)
    with pytest.raises(ValueError, match="params: "):
        q.estimate_triplet(views, params={"fast": 3})


def four_views(seed, per_move):
    """Views of three random landmarks from four fixed poses (azimuth noise 0.02 rad);
    ``per_move(i, pose, next_pose)`` gives the extra fields of every view but the last."""
    rng = np.random.default_rng(seed)
    lm = rng.uniform(-3, 3, (3, 2))
    poses = [(-2.0, -4.0, 1.2), (-0.5, -4.2, 1.4), (1.0, -3.9, 1.7), (2.2, -3.5, 1.9)]
    views = []
    for i, (x, y, th) in enumerate(poses):
        az = [wrap(math.atan2(ly - y, lx - x) - th + rng.normal(0, 0.02)) for lx, ly in lm]
        v = {"a": az[0], "b": az[1], "c": az[2]}
        if i + 1 < len(poses):
            nx, ny, _ = poses[i + 1]
            v["heading"] = wrap(math.atan2(ny - y, nx - x) - th)
            v.update(per_move(i, poses[i], poses[i + 1]))
        views.append(v)
    return views


def test_move_lengths_as_the_cli(cli, tmp_path):
    """A view's optional move_length {length, rel_sd} is the CLI's, errors included."""
    views = four_views(11, lambda i, p, q: {
        "move_length": {"length": math.hypot(q[0] - p[0], q[1] - p[1]), "rel_sd": 0.02}})
    path = write_json(tmp_path / "ml.json", {"views": views})
    want = cli.json(["triplet", "estimate", "--input", path, "--method", "fast"])
    got = q.estimate_triplet(views, method="fast")
    assert strip_ms(got) == strip_ms(want)
    bad = [dict(v) for v in views]
    bad[1]["move_length"] = {"length": 1.0, "rel_sd": 0.0}
    path = write_json(tmp_path / "bad.json", {"views": bad})
    err = cli.error(["triplet", "estimate", "--input", path, "--method", "fast"])
    assert "move_length" in err
    with pytest.raises(ValueError, match="move_length"):
        q.estimate_triplet(bad, method="fast")


def test_heading_sds_as_the_cli(cli, tmp_path):
    """A view's optional heading_sd is the CLI's, errors included; fast reports its fit."""
    views = four_views(12, lambda i, p, q: {"heading_sd": 0.03 * (i + 1)})
    path = write_json(tmp_path / "hs.json", {"views": views})
    want = cli.json(["triplet", "estimate", "--input", path, "--method", "fast"])
    got = q.estimate_triplet(views, method="fast")
    assert strip_ms(got) == strip_ms(want)
    assert got["fit"]["dof"] == 1 and got["fit"]["temper"] >= 1.0
    assert q.estimate_triplet(views, method="baseline")["fit"] is None
    bad = [dict(v) for v in views]
    bad[0]["heading_sd"] = -1.0
    path = write_json(tmp_path / "bad.json", {"views": bad})
    err = cli.error(["triplet", "estimate", "--input", path, "--method", "fast"])
    assert "heading_sd" in err
    with pytest.raises(ValueError, match="heading_sd"):
        q.estimate_triplet(bad, method="fast")
