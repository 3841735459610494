"""qexplore: active exploration with a probabilistic qualitative map.

The Extended Double Cross (EDC) describes where a landmark C lies relative to the
baseline from landmark A to landmark B as one of 20 qualitative states. qexplore keeps a
probabilistic map of those states for every triplet of landmarks a robot has seen (and
composes the unseen ones), and chooses where to go next to learn the most about them.

This module binds the Rust library:

- ``classify``, ``compose``, ``composition_table``: EDC states and their composition;
- ``estimate_triplet``: one triplet's distribution from camera views (the CLI's
  ``triplet estimate``);
- ``propagate``: marginals of a triplet graph (the CLI's ``propagate``);
- ``World``, ``load_world``, ``generate_world``, ``builtin_worlds``: simulator worlds;
- ``explore``: one closed-loop simulated run, returning the run record (``run.json``);
- ``Explorer``: the per-cycle exploration core for a host loop (a ROS 2 node, a Nav2
  script), with a suggest-only mode; ``Sim``: the simulated robot to drive it with.

Bad input raises ``ValueError`` with the command-line tool's message.
"""

from ._qexplore import (
    STOP_REASONS,
    Explorer,
    Sim,
    World,
    __version__,
    builtin_worlds,
    classify,
    compose,
    composition_table,
    default_params,
    estimate_triplet,
    explore,
    generate_world,
    load_world,
    propagate,
)

__all__ = [
    "STOP_REASONS",
    "Explorer",
    "Sim",
    "World",
    "__version__",
    "builtin_worlds",
    "classify",
    "compose",
    "composition_table",
    "default_params",
    "estimate_triplet",
    "explore",
    "generate_world",
    "load_world",
    "propagate",
]
