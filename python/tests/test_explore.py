"""explore: the same run record as `qexplore explore`, parameters, errors, the GIL and
Ctrl-C."""

import json
import os
import signal
import threading

import pytest

import qexplore as q

from conftest import as_python_message, strip_ms, write_json


def cli_run(cli, tmp_path, name, args):
    out = tmp_path / name
    p = cli.run(["explore", "--out", out] + [str(a) for a in args])
    assert p.returncode == 0, p.stderr
    return json.loads((out / "run.json").read_text()), out


def test_same_record_as_the_cli(cli, tmp_path):
    want, _ = cli_run(cli, tmp_path, "a", ["--world", "arena", "--seed", 1, "--max-steps", 6])
    got = q.explore("arena", seed=1, max_steps=6)
    assert strip_ms(got) == strip_ms(want)
    assert got["policy"] == "nbv" and got["seed"] == 1
    assert got["elapsed_ms"] > 0 and got["planning_ms"]["max"] >= got["planning_ms"]["median"]
    # With a params file / dict, another policy, the TFG map and a World object.
    params = {"max_steps": 5, "keyframe_distance": 0.5, "sim": {"scan_beams": 120}}
    path = write_json(tmp_path / "params.json", params)
    want, _ = cli_run(cli, tmp_path, "b", ["--world", "office", "--policy", "frontier",
                                           "--seed", 2, "--params", path, "--map", "tfg"])
    got = q.explore(q.load_world("office"), policy="frontier", seed=2, params=params, map="tfg")
    assert strip_ms(got) == strip_ms(want)


def test_bearing_sensor_is_the_clis(cli, tmp_path):
    # Bearing-only mode: the same record as `qexplore explore --sensor bearing`, with and
    # without a params file, and not the range-bearing record.
    want, _ = cli_run(cli, tmp_path, "s", ["--world", "arena", "--seed", 5, "--max-steps", 5,
                                           "--sensor", "bearing"])
    got = q.explore("arena", seed=5, max_steps=5, sensor="bearing")
    assert strip_ms(got) == strip_ms(want)
    ranged = q.explore("arena", seed=5, max_steps=5, sensor="range-bearing")
    assert strip_ms(ranged) != strip_ms(got)
    params = {"keyframe_distance": 0.5, "sim": {"scan_beams": 90}}
    path = write_json(tmp_path / "bp.json", params)
    want, _ = cli_run(cli, tmp_path, "t", ["--world", "field", "--policy", "frontier",
                                           "--seed", 2, "--max-steps", 4, "--params", path,
                                           "--sensor", "bearing"])
    got = q.explore("field", policy="frontier", seed=2, max_steps=4, params=params,
                    sensor="bearing")
    assert strip_ms(got) == strip_ms(want)


def test_out_writes_the_same_run_json(cli, tmp_path):
    want, _ = cli_run(cli, tmp_path, "c", ["--world", "field", "--policy", "random", "--seed", 4,
                                           "--max-steps", 4])
    out = tmp_path / "py"
    rec = q.explore("field", policy="random", seed=4, max_steps=4, out=out)
    written = json.loads((out / "run.json").read_text())
    assert written == rec
    assert strip_ms(written) == strip_ms(want)
    assert sorted(os.listdir(out)) == ["run.json"]


def test_record_fields_and_progress():
    seen = []
    rec = q.explore("arena", seed=3, max_steps=4, progress=seen.append)
    assert [p["step"] for p in seen] == list(range(1, len(rec["steps"]) + 1))
    assert all(set(p) == {"step", "max_steps", "t", "path_length", "landmarks_observed",
                          "mean_isc"} for p in seen)
    assert rec["stop_reason"] in q.STOP_REASONS
    assert len(rec["trajectory"]) == rec["ticks"] + 1
    assert rec["final"]["mean_isc"] == seen[-1]["mean_isc"] or rec["final"]["mean_isc"] >= 0
    assert set(q.default_params()) >= {"max_steps", "qualmap", "nbv", "sim", "suggest_only"}


def test_errors_are_the_clis(cli, tmp_path):
    out = tmp_path / "o"
    cases = [
        (["--policy", "greedy"], {"policy": "greedy"}, {}),
        (["--max-steps", "0"], {"max_steps": 0}, {}),
        (["--map", "grid"], {"map": "grid"}, {}),
        (["--world", "nowhere"], {"world": "nowhere"}, {}),
        (["--world", "gen:maze:x"], {"world": "gen:maze:x"}, {}),
        (["--sensor", "sonar"], {"sensor": "sonar"}, {}),
        (["--sensor", "Bearing"], {"sensor": "Bearing"}, {}),
    ]
    for k, p in enumerate([{"keyframe_distance": -1.0}, {"nbv": {"path_step": -1.0}},
                           {"sim": {"dt": 0.0}}, {"qualmap": {"azimuth_noise_deg": -2.0}},
                           {"max_steps": 0}]):
        path = str(write_json(tmp_path / f"p{k}.json", p))
        cases.append((["--params", path], {"params": p}, {path: "params"}))
    for args, kwargs, files in cases:
        want = as_python_message(cli.error(["explore", "--out", out] + args), files)
        with pytest.raises(ValueError) as e:
            q.explore(**kwargs)
        assert str(e.value) == want, (args, want, str(e.value))
    # NaN parameters (JSON cannot carry them), wrong types, sensor modes.
    with pytest.raises(ValueError, match="params: invalid parameter keyframe_distance"):
        q.explore(params={"keyframe_distance": float("nan")})
    with pytest.raises(ValueError, match="params: "):
        q.explore(params={"keyframe_distance": "far"})
    # Checked when the core is built (not by the params' validation): still before the run.
    for belief in [{"gate": float("nan")}, {"min_parallax": float("inf")},
                   {"delayed_init_inflation": float("nan")}]:
        with pytest.raises(ValueError, match="params: "):
            q.explore(params={"belief": belief}, max_steps=1)
    with pytest.raises(ValueError, match="sensor must be a string"):
        q.explore(sensor=1)
    with pytest.raises(ValueError, match="seed must be an integer"):
        q.explore(seed=-1)
    with pytest.raises(ValueError, match="max_steps must be an integer"):
        q.explore(max_steps=2.5)
    with pytest.raises(ValueError, match="progress must be callable"):
        q.explore(progress=3)
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ValueError, match="out .*: exists and is not a directory"):
        q.explore(max_steps=1, out=f)
    # Explicit range-bearing is the default.
    assert strip_ms(q.explore(max_steps=2, sensor="range-bearing")) == strip_ms(
        q.explore(max_steps=2))


def test_a_failing_progress_callback_stops_the_run():
    calls = []

    def progress(p):
        calls.append(p["step"])
        if p["step"] == 2:
            raise RuntimeError("enough")

    with pytest.raises(RuntimeError, match="enough"):
        q.explore("office", seed=0, progress=progress)
    # The run stopped at the next decision (which reports itself, then stops).
    assert calls == [1, 2, 3]


def test_releases_the_gil_and_ctrl_c_interrupts():
    # While explore runs in a thread, this thread keeps running Python code: between two
    # decisions (seen by the progress callback) the counter below moves on.
    counter = [0]
    marks = []
    done = threading.Event()
    result = {}

    def progress(p):
        marks.append(counter[0])
        if len(marks) >= 4:
            raise KeyboardInterrupt

    def run():
        try:
            q.explore("office", seed=0, progress=progress)
            result["outcome"] = "finished"
        except KeyboardInterrupt:
            result["outcome"] = "interrupted"
        done.set()

    t = threading.Thread(target=run)
    t.start()
    while not done.is_set():
        counter[0] += 1
    t.join()
    assert result["outcome"] == "interrupted"
    assert len(marks) == 5  # the stopping decision reports itself too
    assert max(b - a for a, b in zip(marks, marks[1:])) > 1000, marks

    # SIGINT (Ctrl-C) to the main thread stops a run between decisions. Python's own
    # handler is installed for the test: a process started in the background (as CI
    # may be) inherits SIGINT ignored, and then Python installs none.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            q.explore("office", seed=1)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
