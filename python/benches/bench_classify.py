#!/usr/bin/env python3
"""Timing of qexplore.classify from Python against the same work in pure Rust.

Two figures, each as a ratio to the pure-Rust call measured in the same run (medians
over the repeats, the best in brackets; on a loaded machine quote the medians):
- a batch of N triples (default 20 000) in one vectorised call, against the Rust loop
  over the same triples (`qexplore._qexplore._bench_classify`);
- one call on a single triple (the per-call overhead: argument conversion, the call,
  the int result), against one Rust `qmap::edc::classify` call (a pass over the N
  triples divided by N).

The issue's targets: the batch of 20 000 in <= 10 ms, one triple in <= 20 us.

Run: python python/benches/bench_classify.py [--n 20000] [--repeats 50]
"""

import argparse
import os
import statistics
import timeit

import numpy as np

import qexplore
from qexplore._qexplore import _bench_classify


def per_call(stmt, number, repeat):
    """(median, best) seconds per call over `repeat` timings of `number` calls."""
    t = [x / number for x in timeit.repeat(stmt, number=number, repeat=repeat)]
    return statistics.median(t), min(t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=50)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    A, B, C = (rng.uniform(-3, 3, (a.n, 2)) for _ in range(3))
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    # Interleaved: Rust, Python, Rust, ... so that both see the same load.
    rust_batch, py_batch = [], []
    for _ in range(a.repeats):
        rust_batch.append(_bench_classify(A, B, C, 1)["batch_s"])
        py_batch += timeit.repeat(lambda: qexplore.classify(A, B, C), number=1, repeat=1)
    rm, rb = statistics.median(rust_batch), min(rust_batch)
    pm, pb = statistics.median(py_batch), min(py_batch)
    print(f"batch of {a.n} triples: python {pm * 1e3:.3f} ms ({pb * 1e3:.3f}), "
          f"rust {rm * 1e3:.3f} ms ({rb * 1e3:.3f}), ratio {pm / rm:.2f} ({pb / rb:.2f})")

    rust = _bench_classify(A, B, C, a.repeats)
    rc, rcb = rust["call_median_s"], rust["call_s"]
    a0, b0, c0 = A[0], B[0], C[0]
    lists = (list(a0), list(b0), list(c0))
    om, ob = per_call(lambda: qexplore.classify(a0, b0, c0), 2000, 20)
    lm, lb = per_call(lambda: qexplore.classify(*lists), 2000, 20)
    print(f"one triple: python {om * 1e6:.2f} us ({ob * 1e6:.2f}) with numpy arrays, "
          f"{lm * 1e6:.2f} us ({lb * 1e6:.2f}) with lists; rust {rc * 1e9:.1f} ns "
          f"({rcb * 1e9:.1f}); ratio {om / rc:.0f} / {lm / rc:.0f} ({ob / rcb:.0f} / {lb / rcb:.0f})")


if __name__ == "__main__":
    main()
