"""Explorer and Sim: a host loop written in Python (examples/nbv_embed.rs's loop) makes
the same run as explore(); suggest-only mode, host poses, readback, errors."""

import math

import numpy as np
import pytest

import qexplore as q

from conftest import strip_ms


def host_loop(world, seed, params=None, policy="nbv"):
    """examples/nbv_embed.rs in Python: sense, step the core, act, until done."""
    sim = q.Sim(world, seed=seed, params=params)
    core = q.Explorer.for_world(world, params=params, policy=policy, seed=seed)
    odometry = None
    decisions = []
    while True:
        detections = sim.observe_landmarks()
        scan = sim.scan()
        out = core.step(odometry=odometry, observations=detections, scan=scan, dt=sim.dt)
        if out["replanned"] is not None and out["goal"] is not None:
            decisions.append((sim.ticks, out["replanned"], out["goal"]))
        if out["status"] == "done":
            break
        odometry = sim.step(*out["velocity"])
    core.propagate()
    return sim, core, out, decisions


@pytest.mark.parametrize("world,seed,policy,params", [
    ("arena", 1, "nbv", {"max_steps": 8}),
    ("office", 2, "frontier", {"max_steps": 6, "sim": {"scan_beams": 90}}),
    # Bearing-only sensing: the parameters explore(sensor="bearing") sets.
    ("field", 3, "nbv", {"max_steps": 6, "sim": {"camera_range": False},
                         "qualmap": {"ranges": False}}),
])
def test_python_host_reaches_the_same_numbers_as_explore(world, seed, policy, params):
    w = q.load_world(world)
    sim, core, out, decisions = host_loop(w, seed, params, policy)
    rec = q.explore(w, policy=policy, seed=seed, params=params)
    if not params.get("sim", {}).get("camera_range", True):
        # The same run as the sensor mode that sets those parameters.
        bearing = q.explore(w, policy=policy, seed=seed, params={"max_steps": params["max_steps"]},
                            sensor="bearing")
        assert strip_ms(bearing) == strip_ms(rec)
    assert out["stop_reason"] == rec["stop_reason"]
    assert w.score(core.qualmap()) == rec["final"]
    assert sim.ticks == rec["ticks"]
    assert sim.path_length == rec["path_length"]
    assert sim.collisions == rec["collisions"]
    assert sim.trajectory.tolist() == rec["trajectory"]
    assert core.landmarks_seen.tolist() == rec["landmarks_observed"]
    assert core.decisions == len(rec["steps"])
    goals = [s["goal"] for s in rec["steps"] if s["goal"] is not None]
    assert [list(g) for _, _, g in decisions] == goals
    est = core.qualmap()
    assert [list(map(int, i)) for i in est["ids"]] == [e["id"] for e in rec["estimates"]]
    assert est["p"].tolist() == [e["p"] for e in rec["estimates"]]


def test_readback_shapes_and_dtypes():
    w = q.load_world("arena")
    sim, core, out, _ = host_loop(w, 0, {"max_steps": 3})
    m = core.qualmap()
    n = len(m["ids"])
    assert n > 0
    assert m["ids"].shape == (n, 3) and m["ids"].dtype == np.uint32
    assert m["p"].shape == (n, 20) and m["p"].dtype == np.float64
    assert m["observed"].shape == (n,) and m["observed"].dtype == np.bool_
    np.testing.assert_allclose(m["p"].sum(axis=1), 1.0, atol=1e-9)
    assert np.all(m["ids"][:, 0] < m["ids"][:, 1])
    assert core.pose_covariance.shape == (3, 3)
    lm = core.landmarks
    assert lm["id"].dtype == np.uint32 and lm["xy"].shape == (len(lm["id"]), 2)
    assert core.surfaces.shape[1] == 4
    assert sim.trajectory.shape == (sim.ticks + 1, 3)
    obs = sim.observe_landmarks()
    assert obs["id"].dtype == np.uint32 and obs["bearing"].dtype == np.float64
    assert obs["range"].shape == obs["id"].shape
    scan = sim.scan()
    assert scan["angles"].shape == scan["ranges"].shape and scan["max_range"] > 0
    assert out["status"] == "done" and out["stop_reason"] == "decision_budget"
    assert out["goal"] is None and out["path"] is None
    assert core.stop_reason == "decision_budget"


def test_a_step_reports_goal_path_and_velocity():
    w = q.load_world("arena")
    sim = q.Sim(w, seed=5)
    core = q.Explorer.for_world(w, seed=5, policy="frontier")
    out = core.step(observations=sim.observe_landmarks(), scan=sim.scan(), dt=sim.dt)
    assert out["status"] == "driving" and out["replanned"] == "start"
    assert len(out["goal"]) == 2 and out["path"].shape[1] == 2
    assert out["kind"] == "frontier"
    v, omega = out["velocity"]
    assert math.isfinite(v) and math.isfinite(omega)
    assert core.plan()["goal"] == out["goal"]
    # A second cycle without a new goal.
    out2 = core.step(odometry=sim.step(v, omega), observations=sim.observe_landmarks(),
                     scan=sim.scan(), dt=sim.dt)
    assert out2["replanned"] is None and out2["goal"] == out["goal"]


def test_suggest_only_host_pose_and_requests():
    w = q.load_world("arena")
    sim = q.Sim(w, seed=0)
    x, y, th = w.start
    core = q.Explorer(w.bounds, w.start, params={"suggest_only": True}, policy="frontier",
                      seed=0, robot=w.robot,
                      sensor={"fov_deg": 360.0, "max_range": w.sensor["max_range"]})
    assert core.suggest_only
    cov = np.diag([1e-4, 1e-4, 1e-5])
    out = core.step(pose=sim.pose, covariance=cov, observations=sim.observe_landmarks(),
                    scan=sim.scan())
    assert out["status"] == "waiting" and out["velocity"] == (0.0, 0.0)
    assert out["replanned"] == "start"
    first = out["goal"]
    # The host's stack gives up on the goal: a new one is planned.
    core.fail_goal()
    out = core.step(pose=sim.pose, covariance=cov, observations=sim.observe_landmarks(),
                    scan=sim.scan())
    assert out["replanned"] == "goal_failed" and out["goal"] != first
    core.request_replan()
    out = core.step(pose=sim.pose, covariance=cov, scan=sim.scan())
    assert out["replanned"] == "host_request"
    # The host's own localisation is the pose estimate.
    assert core.pose == pytest.approx(sim.pose)
    core.request_stop()
    out = core.step(pose=sim.pose, covariance=cov)
    assert out["status"] == "done" and out["stop_reason"] == "host_request"
    assert "host asked" in out["stop_detail"]
    # Done stays done.
    assert core.step()["status"] == "done"


def test_bad_cycle_input_raises_before_anything_is_ingested():
    w = q.load_world("arena")
    sim = q.Sim(w, seed=0)
    core = q.Explorer.for_world(w, seed=0)
    core.step(observations=sim.observe_landmarks(), scan=sim.scan())
    cycles = core.cycles
    obs = sim.observe_landmarks()
    scan = sim.scan()
    nan_bearing = dict(obs, bearing=obs["bearing"].copy())
    nan_bearing["bearing"][0] = np.nan
    bad_range = dict(obs, range=obs["range"].copy())
    bad_range["range"][0] = -1.0
    nan_scan = dict(scan, ranges=scan["ranges"].copy())
    nan_scan["ranges"][3] = np.nan
    short_scan = dict(scan, ranges=scan["ranges"][:-1])
    cases = [
        (dict(odometry=(np.nan, 0.0)), r"odometry\[0\] is not a finite number"),
        (dict(odometry={"ds": 0.1}), "odometry: missing `dtheta`"),
        (dict(odometry=(1e308, 1e308)), "one cycle's motion must be within"),
        (dict(pose=(np.nan, 0, 0), covariance=np.eye(3)), r"host pose\[0\] is not a finite"),
        (dict(pose=(1, 1, 0)), "covariance .* is required with pose"),
        (dict(pose=(1, 1, 0), covariance=np.eye(2)), r"covariance must have shape \(3, 3\)"),
        (dict(pose=(1, 1, 0), odometry=(0, 0), covariance=np.eye(3)), "not both"),
        (dict(observations=nan_bearing), r"observations\[0\]\.bearing is not a finite number"),
        (dict(observations=bad_range), r"observations\[0\]\.range"),
        (dict(observations={"id": [1, 2], "bearing": [0.1]}),
         r"observations\['bearing'\] must have shape \(2,\)"),
        (dict(observations={"id": [-1], "bearing": [0.1]}), "not a landmark id"),
        (dict(observations=[1, 2]), "observations must be a dict"),
        (dict(scan=nan_scan), r"invalid scan: ranges\[3\]"),
        (dict(scan=short_scan), r"scan\['ranges'\] must have shape"),
        (dict(scan={"angles": [0.0], "ranges": [1.0], "max_range": -1.0}), "max_range"),
        (dict(dt=0.0), "invalid dt: must be positive and finite"),
        (dict(dt=np.nan), "invalid dt"),
    ]
    for kwargs, match in cases:
        with pytest.raises(ValueError, match=match):
            core.step(**kwargs)
        assert core.cycles == cycles, kwargs
    # A NaN range is a detection without range (a depth camera's dropout), not an error.
    dropout = dict(obs, range=obs["range"].copy())
    dropout["range"][0] = np.nan
    core.step(observations=dropout, scan=scan)
    assert core.cycles == cycles + 1


def test_constructor_errors():
    w = q.load_world("arena")
    with pytest.raises(ValueError, match=r"bounds must have shape \(4,\)"):
        q.Explorer([0, 0, 1], w.start)
    with pytest.raises(ValueError, match="setup.bounds"):
        q.Explorer([0, 0, -1, 1], w.start)
    with pytest.raises(ValueError, match="setup.start"):
        q.Explorer(w.bounds, (np.nan, 0, 0))
    with pytest.raises(ValueError, match="params: invalid"):
        q.Explorer(w.bounds, w.start, params={"reach_cell": 5.0})
    with pytest.raises(ValueError, match="policy: "):
        q.Explorer(w.bounds, w.start, policy="best")
    with pytest.raises(ValueError, match="robot: "):
        q.Explorer(w.bounds, w.start, robot={"radius": "big"})
    with pytest.raises(ValueError, match="setup.robot.radius"):
        q.Explorer(w.bounds, w.start, robot={"radius": -1.0})
    with pytest.raises(ValueError, match="world nowhere: unknown world"):
        q.Explorer.for_world("nowhere")
    with pytest.raises(ValueError, match="world nowhere: unknown world"):
        q.Sim("nowhere")
    with pytest.raises(ValueError, match="params: "):
        q.Sim("arena", params={"sim": {"dt": -1}})
    with pytest.raises(ValueError, match="v must be a number"):
        q.Sim("arena").step("fast", 0.0)
