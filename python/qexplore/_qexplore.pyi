"""Type stubs of the native module ``qexplore._qexplore`` (re-exported by ``qexplore``).

Every function raises ``ValueError`` for bad input, with the command-line tool's message
(its ``error:`` line without the prefix, a flag ``--name`` written as the argument
``name``). Arrays are numpy arrays; documents the CLI prints (``estimate_triplet``,
``propagate``, ``explore``) are returned as the plain Python data ``json.loads`` makes
of them.
"""

from os import PathLike
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union, final, overload

import numpy as np
import numpy.typing as npt

__version__: str
STOP_REASONS: List[str]
"""Every stop-reason code: decision_budget, cycle_budget, complete, frontiers_blacklisted,
host_request."""

__all__ = [
    "__version__",
    "classify",
    "compose",
    "composition_table",
    "_bench_classify",
    "estimate_triplet",
    "propagate",
    "load_world",
    "generate_world",
    "builtin_worlds",
    "explore",
    "default_params",
    "World",
    "Sim",
    "Explorer",
    "STOP_REASONS",
]

_ArrayLike = npt.ArrayLike
_FloatArray = npt.NDArray[np.float64]
_Json = Dict[str, Any]
_WorldLike = Union["World", str, "PathLike[str]", Mapping[str, Any], None]

@overload
def classify(a: Sequence[float], b: Sequence[float], c: Sequence[float]) -> int:
    """The EDC state (1..20) of point ``c`` relative to the baseline from ``a`` to ``b``.

    Each argument has shape ``(2,)`` (one point) or ``(N, 2)`` (one per row; single
    points broadcast). Returns an ``int`` for three single points, else an ``int64``
    array of shape ``(N,)``; the loop runs in Rust. ``ValueError``: wrong shape, rows
    that disagree, a non-finite coordinate, coincident ``a`` and ``b`` (``row i: ...``).
    """

@overload
def classify(a: _ArrayLike, b: _ArrayLike, c: _ArrayLike) -> Union[int, npt.NDArray[np.int64]]: ...

def _bench_classify(a: _ArrayLike, b: _ArrayLike, c: _ArrayLike, repeats: int = 20) -> Dict[str, Any]:
    """Pure-Rust timing of ``classify`` on the same arrays (for ``bench_classify.py``):
    ``{"n", "batch_s", "batch_median_s", "call_s", "call_median_s", "passes_s"}``, the
    best and the median of ``repeats`` passes (seconds; a call is a pass over ``N``)."""

def compose(p1: _ArrayLike, p2: _ArrayLike) -> _FloatArray:
    """Compose P(AB:C) = ``p1`` and P(BC:D) = ``p2`` into P(AB:D) with the library's
    composition table. Shapes ``(20,)`` or ``(N, 20)`` (single distributions broadcast);
    each row finite, non-negative, summing to 1 (±1e-9). Returns ``(20,)`` or ``(N, 20)``.
    """

def composition_table(
    samples: Optional[int] = None,
    seed: int = 0,
    box: Optional[Sequence[float]] = None,
) -> _FloatArray:
    """The composition table ``T[i-1][j-1][k-1] = P(AB:D = k | AB:C = i, BC:D = j)``,
    shape ``(20, 20, 20)``: the library's own without arguments, else regenerated with
    ``samples`` per state pair from ``seed`` in ``box = (xmin, xmax, ymin, ymax)``
    (baselines), as ``qexplore compose-table`` does."""

def estimate_triplet(
    views: Sequence[Union[Mapping[str, float], Sequence[float]]],
    azimuth_noise_deg: float = 2.0,
    heading_noise_deg: float = 5.0,
    method: str = "full",
    seed: int = 0,
    params: Optional[Mapping[str, Any]] = None,
) -> _Json:
    """P(state of C in the AB frame) from camera views, as ``qexplore triplet estimate``.

    ``views``: ``[{"a": φA, "b": φB, "c": φC, "heading": ψ}, ...]`` (radians; ``heading``
    required on every view but the last; optional ``"move_length": {"length": ℓ,
    "rel_sd": σ}``, the move's measured length, which ``fast`` scores when every move has
    one; optional ``"heading_sd": σ``, the standard deviation of this view's ``heading``,
    which ``fast`` uses when every move has one). ``method``: ``"full"``, ``"fast"`` or
    ``"baseline"``. Returns ``{"distribution": [20], "map_state", "method",
    "camera_states": [[20], ...], "hypotheses", "views_used", "widened", "fallback", "fit",
    "elapsed_ms"}`` (``fit``: ``fast``'s ``{"chi2", "dof", "temper"}``, else ``None``), bit-identical to the CLI
    for the same seed (apart from ``elapsed_ms``).
    """

def propagate(
    graph: Union[Mapping[str, Any], str, "PathLike[str]"],
    method: str = "exact",
    max_factor_entries: Optional[int] = None,
    max_cluster_entries: Optional[int] = None,
) -> _Json:
    """Marginals of a triplet graph, as ``qexplore propagate``.

    ``graph``: ``{"nodes": [{"id": [a, b, c], "prior": [20] | None}], "factors":
    [{"p1", "p2", "t"}]}`` or the path of such a file. ``method``: ``"exact"``,
    ``"greedy"`` or ``"bp"``. Returns ``{"method", "marginals": [{"id", "p"}], "order",
    "nodes", "factors", "elapsed_ms"}`` (plus ``iterations``, ``converged`` for bp).
    Without the GIL; Ctrl-C raises ``KeyboardInterrupt``.
    """

def load_world(
    path_or_name: Union[str, "PathLike[str]", "World", Mapping[str, Any]],
    landmarks: Union[str, "PathLike[str]", None] = None,
    start: Optional[Sequence[float]] = None,
) -> "World":
    """A built-in world (``arena``, ``office``, ``field``), a generated one
    (``gen:KIND:SEED[:SIZE]``), a world file by path, or a ROS map_server ``map.yaml``
    with ``start = (x, y, theta)`` and a ``landmarks`` file (JSON list of ``{"id", "x",
    "y", "radius"}``), as the CLI's ``--world``, ``--landmarks``, ``--start``."""

def generate_world(
    kind: str,
    seed: int,
    size: Optional[float] = None,
    params: Optional[Mapping[str, Any]] = None,
) -> "World":
    """A connected world of ``kind`` (maze, rooms, loop, corridor, clutter, open) from
    ``seed``; ``size`` = longer side in metres (8 to 60, default per kind)."""

def builtin_worlds() -> List[str]:
    """Names of the built-in worlds."""

def default_params() -> _Json:
    """The full default exploration parameters (every key ``params`` accepts)."""

def explore(
    world: _WorldLike = None,
    policy: str = "nbv",
    seed: int = 0,
    max_steps: Optional[int] = None,
    params: Optional[Mapping[str, Any]] = None,
    sensor: str = "range-bearing",
    out: Union[str, "PathLike[str]", None] = None,
    map: str = "surfaces",
    progress: Optional[Callable[[Dict[str, float]], Any]] = None,
) -> _Json:
    """One closed-loop exploration in the simulator, as ``qexplore explore``; returns the
    run record (the content of ``run.json``: ``world``, ``policy``, ``seed``, ``dt``,
    ``ticks``, ``trajectory``, ``collisions``, ``path_length``, ``landmarks_observed``,
    ``estimates``, ``final``, ``planning_ms``, ``steps``, ``stop_reason``,
    ``stop_detail``, ``tfg_edges``, ``tfg_vertices``, ``elapsed_ms``).

    ``sensor``: ``"range-bearing"`` (a depth camera) or ``"bearing"`` (bearings only:
    no landmark ranges anywhere, the EKF initialises landmarks from bearings), as
    ``--sensor``. ``out``: a directory to write ``run.json`` to. ``progress``: called after every decision.
    Without the GIL; Ctrl-C stops the run at the next decision (``KeyboardInterrupt``).
    """

@final
class World:
    """A world: outer walls, polygonal obstacles, cylindrical landmarks, the start pose,
    the robot and the sensor. Immutable."""

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> "World": ...
    @staticmethod
    def from_json(text: str) -> "World": ...
    def to_dict(self) -> _Json: ...
    def to_json(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def bounds(self) -> Tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)``."""
    @property
    def start(self) -> Tuple[float, float, float]:
        """``(x, y, theta)``."""
    @property
    def landmark_ids(self) -> npt.NDArray[np.uint32]:
        """``(L,)``."""
    @property
    def landmarks(self) -> _FloatArray:
        """``(L, 3)``: ``x, y, radius`` per row, in the order of ``landmark_ids``."""
    @property
    def obstacles(self) -> List[_FloatArray]:
        """Polygons, each ``(P, 2)``."""
    @property
    def robot(self) -> _Json: ...
    @property
    def sensor(self) -> _Json: ...
    def true_states(self) -> Tuple[npt.NDArray[np.uint32], npt.NDArray[np.int64]]:
        """Canonical triplet ids ``(N, 3)`` (a < b < c) and their true states ``(N,)``."""
    def score(self, qualmap: Mapping[str, _ArrayLike]) -> _Json:
        """Score ``Explorer.qualmap()`` against the truth: the run record's ``final``."""

@final
class Sim:
    """The simulated robot (the simulator ``explore`` runs): unicycle disc with noisy
    odometry, a landmark camera and a range scanner. ``params``: an ``explore`` params
    dict (its ``sim`` part is used)."""

    def __new__(
        cls,
        world: _WorldLike = None,
        seed: int = 0,
        params: Optional[Mapping[str, Any]] = None,
    ) -> "Sim": ...
    def observe_landmarks(self) -> Dict[str, np.ndarray]:
        """``{"id": uint32 (K,), "bearing": (K,), "range": (K,)}`` (NaN: no range)."""
    def scan(self) -> Dict[str, Any]:
        """``{"angles": (N,), "ranges": (N,), "max_range": float}`` (``inf``: no return)."""
    def step(self, v: float, omega: float) -> Dict[str, Any]:
        """One tick under ``(v, omega)``: ``{"ds", "dtheta", "collided"}``."""
    @property
    def pose(self) -> Tuple[float, float, float]: ...
    @property
    def odom_pose(self) -> Tuple[float, float, float]: ...
    @property
    def ticks(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def path_length(self) -> float: ...
    @property
    def collisions(self) -> int: ...
    @property
    def trajectory(self) -> _FloatArray:
        """``(ticks + 1, 3)``."""
    @property
    def world(self) -> World: ...

@final
class Explorer:
    """The per-cycle exploration core for a host loop. ``params``: the core's parameters
    (e.g. ``{"suggest_only": True}``); ``robot``: ``{"radius", "max_speed",
    "max_yaw_rate"}``; ``sensor``: ``{"fov_deg", "max_range", "azimuth_noise_deg",
    "range_noise"}`` (degrees, metres: a world's sensor names)."""

    def __new__(
        cls,
        bounds: _ArrayLike,
        start: _ArrayLike,
        params: Optional[Mapping[str, Any]] = None,
        policy: str = "nbv",
        seed: int = 0,
        robot: Optional[Mapping[str, float]] = None,
        sensor: Optional[Mapping[str, float]] = None,
    ) -> "Explorer": ...
    @staticmethod
    def for_world(
        world: _WorldLike = None,
        params: Optional[Mapping[str, Any]] = None,
        policy: str = "nbv",
        seed: int = 0,
    ) -> "Explorer":
        """Set up for a simulated world exactly as ``explore`` sets it up."""
    def step(
        self,
        pose: Optional[_ArrayLike] = None,
        odometry: Union[Mapping[str, float], Sequence[float], None] = None,
        covariance: Optional[_ArrayLike] = None,
        observations: Optional[Mapping[str, _ArrayLike]] = None,
        scan: Optional[Mapping[str, Any]] = None,
        dt: float = 0.1,
    ) -> Dict[str, Any]:
        """One cycle: motion (``odometry`` ``(ds, dtheta)``, or ``pose`` with its 3×3
        ``covariance``), detections ``{"id", "bearing", "range"}``, a scan ``{"angles",
        "ranges", "max_range"}``. Returns ``{"status", "velocity", "replanned", "goal",
        "path", "score", "kind", "stop_reason", "stop_detail"}``."""
    def plan(self) -> Optional[Dict[str, Any]]:
        """``{"goal": (x, y), "path": (M, 2), "score", "kind"}`` or ``None``."""
    def qualmap(self) -> Dict[str, np.ndarray]:
        """``{"ids": uint32 (N, 3), "p": float64 (N, 20), "observed": bool (N,), "source": list[str]}``."""
    def propagate(self) -> None: ...
    def fail_goal(self) -> None: ...
    def request_replan(self) -> None: ...
    def request_stop(self) -> None: ...
    @property
    def pose(self) -> Tuple[float, float, float]: ...
    @property
    def pose_covariance(self) -> _FloatArray: ...
    @property
    def landmarks(self) -> Dict[str, np.ndarray]:
        """``{"id": uint32 (L,), "xy": (L, 2)}``: the landmark estimates."""
    @property
    def landmarks_seen(self) -> npt.NDArray[np.uint32]: ...
    @property
    def surfaces(self) -> _FloatArray:
        """Known obstacle surfaces ``(E, 4)``: ``x0, y0, x1, y1``."""
    @property
    def decisions(self) -> int: ...
    @property
    def cycles(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def budget(self) -> Tuple[int, int]: ...
    @property
    def policy(self) -> str: ...
    @property
    def suggest_only(self) -> bool: ...
    @property
    def params(self) -> _Json: ...
    @property
    def stop_reason(self) -> Optional[str]: ...
