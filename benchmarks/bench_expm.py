"""Matrix exponentials of a stack: ``numerics.expm_batch`` against ``scipy.linalg.expm``.

The zero-dynamics study exponentiates thousands of small matrices at once (the
transition steps of :func:`zerodyn.analysis.ltv.transition_growth`, the sampled-data
monodromy, the cross-check). ``scipy.linalg.expm`` accepts the same stack, so the
project keeps its own batch only while this benchmark shows scipy slower on the
study's sizes. For each size (n × n, a stack of ``--count`` matrices of 1-norm about
``scale``) it prints the best of ``--runs`` for both, the ratio scipy / batch and the
largest difference relative to the largest entry. Run it as the machine is (its BLAS
threads as set); ``OPENBLAS_NUM_THREADS=1`` shows the single-thread case.

Run: ``python benchmarks/bench_expm.py [--count N] [--runs N]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.linalg

from zerodyn.analysis.numerics import expm_batch

#: (n, scale): the zero dynamics of two links (4 states) and of four (12), at the
#: norms of the study's steps (about 0.5) and of a stiff arm's (about 5).
CASES = [(4, 0.5), (8, 0.5), (12, 0.5), (12, 5.0)]


def best(fn, runs: int) -> float:
    """Shortest of ``runs`` timings of ``fn()`` in seconds."""
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=2600)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    rng = np.random.default_rng(1)
    print(f"{'n':>3} {'scale':>6} {'batch ms':>9} {'scipy ms':>9} {'scipy/batch':>12} "
          f"{'rel. diff':>10}")
    for n, scale in CASES:
        A = rng.standard_normal((a.count, n, n)) * scale / np.sqrt(n)
        X, Y = expm_batch(A), scipy.linalg.expm(A)
        diff = float(np.max(np.abs(X - Y)) / np.max(np.abs(Y)))
        tb = best(lambda: expm_batch(A), a.runs)
        ts = best(lambda: scipy.linalg.expm(A), a.runs)
        print(f"{n:>3} {scale:>6} {tb * 1e3:>9.1f} {ts * 1e3:>9.1f} {ts / tb:>12.2f} "
              f"{diff:>10.1e}")


if __name__ == "__main__":
    main()
