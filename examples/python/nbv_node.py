#!/usr/bin/env python3
"""A next-best-view exploration node shaped like an rclpy node, running without ROS.

The node is what you would write for ROS 2: subscriptions for odometry, landmark
detections and laser scans store the latest messages; a timer asks the exploration core
(`qexplore.Explorer`) for the next cycle and publishes what it says — a velocity command
(`/cmd_vel`), and a new goal and path (`/goal_pose`, `/plan`) whenever it replans.

Here a tiny stand-in for rclpy (`MiniRos`: publishers, subscriptions, timers) and a
simulated robot driver (`SimDriver`, wrapping `qexplore.Sim`) take ROS's place. To run
it on a robot, subclass `rclpy.node.Node` instead of `Node`, keep the callbacks, and
convert the messages (nav_msgs/Odometry, your detector's message, sensor_msgs/LaserScan:
+inf ranges mean "no return", as in REP 117).

Two modes:
- default: the core drives (it publishes `/cmd_vel`);
- `--suggest-only`: the core only chooses goals; a stand-in for Nav2 (`PathFollower`)
  drives along the published path and reports when it gives up (`fail_goal`), and the
  node feeds the core the stack's pose (`step(pose=..., covariance=...)`).

With `--check` (default mode, timer period = simulator tick) the node's run is compared
with `qexplore.explore` for the same world and seed: they make the same decisions.

Run: python examples/python/nbv_node.py [--world arena] [--seed 0] [--max-steps 12]
"""

import argparse
import math
import sys
from collections import defaultdict

import numpy as np

import qexplore


# --- A stand-in for rclpy: topics, publishers, subscriptions, timers. -----------------

class MiniRos:
    """Just enough of a ROS graph: named topics, callbacks, timers on a simulated clock."""

    def __init__(self):
        self.subs = defaultdict(list)
        self.timers = []
        self.now = 0.0
        self.running = True

    def publish(self, topic, msg):
        for cb in self.subs[topic]:
            cb(msg)

    def spin_once(self):
        """Fire the timers that are due now."""
        for t in self.timers:
            if self.now + 1e-9 >= t["next"]:
                t["next"] += t["period"]
                t["callback"]()


class Node:
    """The part of rclpy.node.Node this example uses."""

    def __init__(self, name, ros):
        self.name = name
        self.ros = ros

    def create_subscription(self, topic, callback):
        self.ros.subs[topic].append(callback)

    def create_publisher(self, topic):
        return lambda msg: self.ros.publish(topic, msg)

    def create_timer(self, period, callback):
        self.ros.timers.append({"period": period, "next": self.ros.now, "callback": callback})

    def get_logger_info(self, text):
        print(f"[{self.name}] {text}", file=sys.stderr)


# --- The node: what you would run on the robot. ---------------------------------------

class NbvExplorerNode(Node):
    """Subscribes to /odom, /detections, /scan; a timer steps the core."""

    def __init__(self, ros, core, period, suggest_only=False, verbose=True):
        super().__init__("nbv_explorer", ros)
        self.core = core
        self.period = period
        self.suggest_only = suggest_only
        self.verbose = verbose
        self.odom = [0.0, 0.0]     # odometry accumulated since the last cycle (ds, dtheta)
        self.have_odom = False
        self.pose = None           # the localisation stack's pose (suggest-only mode)
        self.detections = None
        self.scan = None
        self.done = None
        self.goals = []
        self.cmd_vel = self.create_publisher("/cmd_vel")
        self.goal_pub = self.create_publisher("/goal_pose")
        self.create_subscription("/odom", self.on_odometry)
        self.create_subscription("/pose", self.on_pose)
        self.create_subscription("/detections", self.on_detections)
        self.create_subscription("/scan", self.on_scan)
        self.create_subscription("/goal_failed", self.on_goal_failed)
        self.create_timer(period, self.on_timer)

    # Callbacks: store the latest messages.
    def on_odometry(self, msg):
        self.odom[0] += msg["ds"]
        self.odom[1] += msg["dtheta"]
        self.have_odom = True

    def on_pose(self, msg):
        self.pose = msg

    def on_detections(self, msg):
        self.detections = msg

    def on_scan(self, msg):
        self.scan = msg

    def on_goal_failed(self, _msg):
        self.core.fail_goal()

    # The timer: one cycle of the core.
    def on_timer(self):
        if self.done is not None:
            return
        if self.suggest_only and self.pose is not None:
            motion = {"pose": self.pose["pose"], "covariance": self.pose["covariance"]}
        else:
            motion = {"odometry": tuple(self.odom) if self.have_odom else None}
        out = self.core.step(observations=self.detections, scan=self.scan, dt=self.period,
                             **motion)
        self.odom = [0.0, 0.0]
        self.have_odom = False
        if out["replanned"] is not None and out["goal"] is not None:
            self.goals.append(out["goal"])
            if self.verbose:
                self.get_logger_info(
                    f"t {self.ros.now:6.1f} s  {out['replanned']:<12} -> goal "
                    f"({out['goal'][0]:5.2f}, {out['goal'][1]:5.2f}) via "
                    f"{len(out['path'])} waypoints ({out['kind']})")
            self.goal_pub({"goal": out["goal"], "path": out["path"]})
        if out["status"] == "done":
            self.done = out["stop_reason"]
            if self.verbose:
                self.get_logger_info(f"done: {out['stop_detail']}")
            self.ros.running = False
        if not self.suggest_only:
            v, omega = out["velocity"]
            self.cmd_vel({"v": v, "omega": omega})


# --- Stand-ins for the robot's drivers and for Nav2. -----------------------------------

class SimDriver:
    """The robot: publishes detections and scans, executes /cmd_vel, publishes /odom."""

    def __init__(self, ros, sim):
        self.ros = ros
        self.sim = sim
        self.cmd = (0.0, 0.0)
        ros.subs["/cmd_vel"].append(self.on_cmd_vel)

    def on_cmd_vel(self, msg):
        self.cmd = (msg["v"], msg["omega"])

    def sense(self):
        self.ros.publish("/detections", self.sim.observe_landmarks())
        self.ros.publish("/scan", self.sim.scan())
        # A localisation stack's output (suggest-only mode uses it): here the truth.
        self.ros.publish("/pose", {"pose": self.sim.pose,
                                   "covariance": np.diag([1e-4, 1e-4, 1e-5])})

    def act(self):
        self.ros.publish("/odom", self.sim.step(*self.cmd))


class PathFollower:
    """A crude stand-in for Nav2: drives along the last published path, gives up
    (publishes /goal_failed) when it makes no progress for `patience` seconds."""

    def __init__(self, ros, sim, speed=0.35, patience=20.0):
        self.ros = ros
        self.sim = sim
        self.path = []
        self.speed = speed
        self.patience = patience
        self.best = math.inf
        self.since = 0.0
        ros.subs["/goal_pose"].append(self.on_goal)

    def on_goal(self, msg):
        self.path = [tuple(p) for p in msg["path"][1:]] or [tuple(msg["goal"])]
        self.best = math.inf
        self.since = self.ros.now

    def command(self):
        x, y, th = self.sim.pose
        while self.path and math.hypot(self.path[0][0] - x, self.path[0][1] - y) < 0.15:
            self.path.pop(0)
        if not self.path:
            return 0.0, 0.0
        gx, gy = self.path[-1]
        d = math.hypot(gx - x, gy - y)
        if d < self.best - 0.1:
            self.best, self.since = d, self.ros.now
        elif self.ros.now - self.since > self.patience:
            self.path = []
            self.ros.publish("/goal_failed", {})
            return 0.0, 0.0
        tx, ty = self.path[0]
        err = math.atan2(ty - y, tx - x) - th
        err = math.atan2(math.sin(err), math.cos(err))
        omega = max(-1.5, min(1.5, 2.0 * err))
        v = self.speed if abs(err) < 0.5 else 0.0
        return v, omega


def run(world_name="arena", seed=0, max_steps=12, suggest_only=False, verbose=True,
        period=None):
    world = qexplore.load_world(world_name)
    params = {"max_steps": max_steps, "suggest_only": suggest_only}
    sim = qexplore.Sim(world, seed=seed, params=params)
    ros = MiniRos()
    driver = SimDriver(ros, sim)
    follower = PathFollower(ros, sim) if suggest_only else None
    core = qexplore.Explorer.for_world(world, params=params, policy="nbv", seed=seed)
    node = NbvExplorerNode(ros, core, period or sim.dt, suggest_only, verbose)
    ticks_cap = core.budget[1] + 10
    while ros.running and sim.ticks <= ticks_cap:
        driver.sense()          # the drivers publish what the robot senses now
        ros.spin_once()         # the node's timer runs a cycle of the core
        if not ros.running:
            break
        if follower is not None:
            driver.on_cmd_vel(dict(zip(("v", "omega"), follower.command())))
        driver.act()            # the base executes /cmd_vel for one tick, publishes /odom
        ros.now += sim.dt
    core.propagate()
    score = world.score(core.qualmap())
    return {"world": world, "sim": sim, "node": node, "core": core, "score": score,
            "params": params}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="arena")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=12)
    ap.add_argument("--suggest-only", action="store_true")
    ap.add_argument("--check", action="store_true",
                    help="compare with qexplore.explore (default mode only)")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args()
    r = run(a.world, a.seed, a.max_steps, a.suggest_only, not a.quiet)
    s, sim, node = r["score"], r["sim"], r["node"]
    print(f"{a.world} seed {a.seed}: stopped ({node.done}) after {r['core'].decisions} "
          f"decisions, {sim.ticks} ticks, {sim.path_length:.2f} m, {sim.collisions} "
          f"colliding ticks; {len(r['core'].landmarks_seen)} landmarks seen; "
          f"mean ISC {s['mean_isc']:.3f}, map accuracy {s['map_accuracy']:.3f}")
    if a.check:
        if a.suggest_only:
            sys.exit("--check compares the default mode only")
        rec = qexplore.explore(r["world"], seed=a.seed, params=r["params"])
        same = (rec["final"] == s and rec["ticks"] == sim.ticks
                and rec["path_length"] == sim.path_length and rec["stop_reason"] == node.done
                and [st["goal"] for st in rec["steps"] if st["goal"]] ==
                [list(g) for g in node.goals])
        print("same run as qexplore.explore:", same)
        if not same:
            sys.exit(1)


if __name__ == "__main__":
    main()
