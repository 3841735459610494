#!/usr/bin/env python3
"""Compare exploration policies: mean ISC against path length (notebook-style).

Each `# %%` block is a notebook cell (VS Code, Jupytext and Spyder run them as cells).
The runs use `qexplore.explore`, which releases the GIL, so the seeds of one policy run
on a thread pool in parallel. The plot needs matplotlib (`pip install matplotlib`);
without it the script prints the table only.

Run: python examples/python/compare_policies.py [--world arena] [--seeds 3]
     [--max-steps 30] [--out isc_vs_path.png]
"""

# %% Setup
import argparse
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import qexplore

ap = argparse.ArgumentParser(description="Compare exploration policies.")
ap.add_argument("--world", default="arena")
ap.add_argument("--seeds", type=int, default=3)
ap.add_argument("--max-steps", type=int, default=30)
ap.add_argument("--policies", default="nbv,frontier,random")
ap.add_argument("--out", default="isc_vs_path.png", help="the plot (PNG)")
args, _ = ap.parse_known_args()
policies = args.policies.split(",")
world = qexplore.load_world(args.world)
print(f"world {world.name}: {len(world.landmark_ids)} landmarks, bounds {world.bounds}")

# %% Run every policy on every seed
def run(policy, seed):
    return qexplore.explore(world, policy=policy, seed=seed, max_steps=args.max_steps)

records = {}
with ThreadPoolExecutor(max_workers=2) as pool:
    for policy in policies:
        records[policy] = list(pool.map(lambda s: run(policy, s), range(args.seeds)))

# %% Mean ISC against path length: each run's curve, and the mean curve per policy
def curve(rec):
    """(path length, mean ISC) at every decision, from (0, 0) to the final map."""
    pts = [(0.0, 0.0)] + [(s["path_length"], s["mean_isc"]) for s in rec["steps"]]
    pts.append((rec["path_length"], rec["final"]["mean_isc"]))
    return np.array(pts)

grid = np.linspace(0.0, max(r["path_length"] for rs in records.values() for r in rs), 100)
mean_curves = {}
for policy, rs in records.items():
    ys = [np.interp(grid, c[:, 0], c[:, 1]) for c in map(curve, rs)]
    mean_curves[policy] = np.mean(ys, axis=0)

# %% The table
print(f"{'policy':<10}{'mean ISC':>10}{'accuracy':>10}{'path m':>9}{'landmarks':>11}"
      f"{'ISC @ 10 m':>12}")
for policy, rs in records.items():
    isc = np.mean([r["final"]["mean_isc"] for r in rs])
    acc = np.mean([r["final"]["map_accuracy"] for r in rs])
    length = np.mean([r["path_length"] for r in rs])
    seen = np.mean([len(r["landmarks_observed"]) for r in rs])
    at10 = np.mean([np.interp(10.0, c[:, 0], c[:, 1]) for c in map(curve, rs)])
    print(f"{policy:<10}{isc:>10.3f}{acc:>10.3f}{length:>9.1f}{seen:>11.1f}{at10:>12.3f}")

# %% The plot (optional)
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    plt = None
    print("matplotlib is not installed: no plot")

if plt is not None:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    colours = dict(zip(policies, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    for policy, rs in records.items():
        for c in map(curve, rs):
            ax.plot(c[:, 0], c[:, 1], color=colours[policy], alpha=0.25, lw=1)
        ax.plot(grid, mean_curves[policy], color=colours[policy], lw=2.5, label=policy)
    ax.set_xlabel("path length (m)")
    ax.set_ylabel("mean ISC over the world's triplets")
    ax.set_title(f"{world.name}: {args.seeds} seeds, up to {args.max_steps} decisions")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
