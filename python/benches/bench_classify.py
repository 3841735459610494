#!/usr/bin/env python3
"""Timing of qexplore.classify from Python against the same work in pure Rust.

Two figures, each as a ratio to the pure-Rust call measured in the same run:
- a batch of N triples (default 20 000) in one vectorised call, against the Rust loop
  over the same triples (`qexplore._qexplore._bench_classify`, best of the repeats);
- one call on a single triple (the per-call overhead: argument conversion, the call,
  the int result), against one Rust `qmap::edc::classify` call.

Run: python python/benches/bench_classify.py [--n 20000] [--repeats 50]
"""

import argparse
import timeit

import numpy as np

import qexplore
from qexplore._qexplore import _bench_classify


def best(stmt, number, repeat):
    return min(timeit.repeat(stmt, number=number, repeat=repeat)) / number


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=50)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    A, B, C = (rng.uniform(-3, 3, (a.n, 2)) for _ in range(3))

    rust = _bench_classify(A, B, C, a.repeats)
    py_batch = best(lambda: qexplore.classify(A, B, C), 1, a.repeats)
    print(f"batch of {a.n} triples: python {py_batch * 1e3:.3f} ms, "
          f"rust {rust['batch_s'] * 1e3:.3f} ms, ratio {py_batch / rust['batch_s']:.2f}")

    a0, b0, c0 = A[0], B[0], C[0]
    lists = (list(a0), list(b0), list(c0))
    py_one = best(lambda: qexplore.classify(a0, b0, c0), 2000, 20)
    py_one_lists = best(lambda: qexplore.classify(*lists), 2000, 20)
    print(f"one triple: python {py_one * 1e6:.2f} us (numpy arrays), "
          f"{py_one_lists * 1e6:.2f} us (lists), rust {rust['call_s'] * 1e9:.1f} ns, "
          f"ratio {py_one / rust['call_s']:.0f} / {py_one_lists / rust['call_s']:.0f}")


if __name__ == "__main__":
    main()
