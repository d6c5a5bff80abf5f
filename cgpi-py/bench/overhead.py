"""Per-call overhead of the Python binding over the Rust core.

Runs the same stream (full steps of N candidates, episodes of 6 steps) through
`cgpi.Adapter` from Python and through the core from Rust with no Python in
between (`cgpi._cgpi._core_run`), timing every decide and observe call, at
both profiles, and checks that both runs end in the same state digest.

    python bench/overhead.py [--steps 2000] [--repeats 5]

Prints per profile and call the median time per call (over all calls of all
repeats; the median is robust to preemption on a busy machine) from Python
and from Rust, the minimum of each, and their differences: the binding's overhead (argument
checks and conversion, result objects and NumPy arrays, releasing the GIL).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import cgpi

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import make_stream, stream_arrays  # noqa: E402


def python_run(profile, stream):
    a = cgpi.Adapter(profile)
    td, to = [], []
    clock = time.perf_counter_ns
    for s in stream:
        if s.begin:
            a.begin_episode()
        t0 = clock()
        a.decide(s.z0, s.features, s.evidence, s.stop)
        t1 = clock()
        a.observe(s.action, s.grounded)
        t2 = clock()
        td.append(t1 - t0)
        to.append(t2 - t1)
    return td, to, a.digest()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"{args.steps} steps x {args.repeats} repeats; microseconds per call, median (and minimum)")
    print(f"{'profile':<10} {'call':<8} {'python':>18} {'rust':>18} {'overhead':>18}")
    for profile, n in (("firmware", 8), ("reference", 16)):
        stream = make_stream(profile, args.steps, seed=123, n=n)
        arrays = stream_arrays(stream)
        py_d, py_o, rs_d, rs_o = [], [], [], []
        for _ in range(args.repeats):
            td, to, dg_py = python_run(profile, stream)
            rd, ro, dg_rs = cgpi._cgpi._core_run(profile, *arrays)
            assert dg_py == dg_rs, "Python and Rust runs must end in the same state"
            py_d += td
            py_o += to
            rs_d += rd
            rs_o += ro
        for call, p, r in (("decide", py_d, rs_d), ("observe", py_o, rs_o)):
            mp, mr = np.median(p) / 1e3, np.median(r) / 1e3
            lp, lr = np.min(p) / 1e3, np.min(r) / 1e3
            print(f"{profile:<10} {call:<8} {mp:9.2f} ({lp:6.2f}) {mr:9.2f} ({lr:6.2f}) "
                  f"{mp - mr:9.2f} ({lp - lr:6.2f})")


if __name__ == "__main__":
    main()
