"""World, load_world, generate_world: contents, shapes, agreement with the CLI, errors."""

import json

import numpy as np
import pytest

import qexplore as q

from conftest import as_python_message


def test_builtin_worlds():
    assert q.builtin_worlds() == ["arena", "office", "field"]
    for name in q.builtin_worlds():
        w = q.load_world(name)
        assert w.name == name
        n = len(w.landmark_ids)
        assert w.landmark_ids.dtype == np.uint32 and w.landmark_ids.shape == (n,)
        assert w.landmarks.dtype == np.float64 and w.landmarks.shape == (n, 3)
        assert all(o.shape[1] == 2 and o.dtype == np.float64 for o in w.obstacles)
        xmin, ymin, xmax, ymax = w.bounds
        assert xmin < xmax and ymin < ymax
        assert len(w.start) == 3
        assert set(w.robot) == {"radius", "max_speed", "max_yaw_rate"}
        assert set(w.sensor) == {"fov_deg", "max_range", "azimuth_noise_deg", "range_noise"}
        ids, states = w.true_states()
        assert ids.shape == (n * (n - 1) * (n - 2) // 6, 3) and ids.dtype == np.uint32
        assert states.shape == (len(ids),) and states.dtype == np.int64
        assert np.all(ids[:, 0] < ids[:, 1]) and np.all(ids[:, 1] < ids[:, 2])
        # The true state is classify() of the landmark centres.
        pos = {int(i): w.landmarks[k, :2] for k, i in enumerate(w.landmark_ids)}
        a = np.array([pos[int(i)] for i in ids[:, 0]])
        b = np.array([pos[int(i)] for i in ids[:, 1]])
        c = np.array([pos[int(i)] for i in ids[:, 2]])
        assert np.array_equal(q.classify(a, b, c), states)


def test_round_trips(tmp_path):
    w = q.load_world("office")
    assert q.World.from_dict(w.to_dict()) == w
    assert q.World.from_json(w.to_json()) == w
    path = tmp_path / "office.json"
    path.write_text(w.to_json())
    assert q.load_world(str(path)) == w
    assert q.load_world(path) == w
    assert q.load_world(w) == w
    assert q.load_world(w.to_dict()) == w
    assert "office" in repr(w)


def test_generate_world_is_the_clis(cli, tmp_path):
    for kind, seed, size in [("maze", 3, None), ("rooms", 1, 18.0), ("open", 5, 10.0)]:
        out = tmp_path / f"{kind}.json"
        args = ["worlds", "generate", "--kind", kind, "--seed", seed, "--out", out]
        if size is not None:
            args += ["--size", size]
        summary = cli.json(args)
        w = q.generate_world(kind, seed, size)
        assert w.to_dict() == json.loads(out.read_text())
        assert summary["landmarks"] == len(w.landmark_ids)
        # The gen: spec names the same world.
        spec = f"gen:{kind}:{seed}" + (f":{size:g}" if size is not None else "")
        assert q.load_world(spec) == w


def test_world_errors(cli, tmp_path):
    # Unknown world: the CLI's message (--world written as world).
    want = cli.error(["explore", "--world", "nowhere", "--out", tmp_path / "o"])
    with pytest.raises(ValueError) as e:
        q.load_world("nowhere")
    assert str(e.value) == as_python_message(want)
    # An invalid world file: the field is named.
    bad = q.load_world("arena").to_dict()
    bad["landmarks"][0]["radius"] = -1.0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    want = cli.error(["explore", "--world", path, "--out", tmp_path / "o"])
    with pytest.raises(ValueError) as e:
        q.load_world(str(path))
    assert str(e.value) == as_python_message(want)
    with pytest.raises(ValueError, match=r"landmarks\[0\]\.radius"):
        q.World.from_dict(bad)
    bad["landmarks"][0]["radius"] = float("nan")
    with pytest.raises(ValueError, match=r"landmarks\[0\]\.radius"):
        q.World.from_dict(bad)
    with pytest.raises(ValueError, match="world: "):
        q.World.from_json("{not json")
    with pytest.raises(ValueError, match="text must be a string"):
        q.World.from_json(3)
    with pytest.raises(ValueError):
        q.load_world(None)
    with pytest.raises(ValueError, match="world must be"):
        q.load_world(3.5)
    # generate_world: the CLI's messages.
    for args, call in [(["--kind", "mazes", "--seed", "1"], lambda: q.generate_world("mazes", 1)),
                       (["--kind", "maze", "--seed", "1", "--size", "100"],
                        lambda: q.generate_world("maze", 1, 100)),
                       (["--kind", "maze", "--seed", "1", "--size", "nan"],
                        lambda: q.generate_world("maze", 1, float("nan")))]:
        want = cli.error(["worlds", "generate", "--out", tmp_path / "w.json"] + args)
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == as_python_message(want)
    with pytest.raises(ValueError, match="seed must be an integer"):
        q.generate_world("maze", -3)
    with pytest.raises(ValueError, match="params: unknown field"):
        q.generate_world("maze", 1, params={"walls": 3})


def test_map_server_worlds_are_the_clis(cli, tmp_path):
    # The office as a ROS map_server map (map.yaml + image) and a landmarks file.
    d = tmp_path / "map"
    doc = cli.json(["export", "map", "--world", "office", "--out", d])
    office = q.load_world("office")
    start = office.start
    start_arg = ",".join(repr(v) for v in start)
    w = q.load_world(doc["yaml"], landmarks=doc["landmarks"], start=start)
    assert w.start == start
    assert np.array_equal(w.landmark_ids, office.landmark_ids)
    want = tmp_path / "cli"
    p = cli.run(["explore", "--world", doc["yaml"], "--landmarks", doc["landmarks"],
                 f"--start={start_arg}", "--max-steps", "3", "--out", want])
    assert p.returncode == 0, p.stderr
    rec = q.explore(w, max_steps=3)
    from conftest import strip_ms
    assert strip_ms(rec) == strip_ms(json.loads((want / "run.json").read_text()))
    # Landmarks and start replace those of another world too.
    moved = q.load_world("office", start=(start[0], start[1], 1.0))
    assert moved.start == (start[0], start[1], 1.0)
    # Errors: the CLI's messages with the flags written as arguments.
    want = cli.error(["explore", "--world", doc["yaml"], "--out", tmp_path / "o"])
    with pytest.raises(ValueError) as e:
        q.load_world(doc["yaml"])
    assert str(e.value) == as_python_message(want).replace("--start X,Y,THETA",
                                                           "start (x, y, theta)")
    with pytest.raises(ValueError, match="needs start"):
        q.explore(doc["yaml"])
    with pytest.raises(ValueError, match=r"start must have shape \(3,\)"):
        q.load_world(doc["yaml"], start=(1, 2))
    with pytest.raises(ValueError, match="landmarks: "):
        q.load_world("office", landmarks=tmp_path / "missing.json")
