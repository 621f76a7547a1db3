"""Speed of a model derived by dynalab.symbolic against the hand-written built-in one.

Run:  python benchmarks/bench_symbolic.py [--repeat N] [--calls N]

The SCARA robot and the Furuta pendulum are derived from their energies
(`from_lagrangian`) and compared with `dynalab.models.Scara` and
`FurutaPendulum`:

* ``rhs`` per call: the median over ``--repeat`` rounds of ``--calls`` calls
  each, at a fixed random state and input;
* ``scalar_rhs`` per call (the list form used by the fast solver path);
* a full ``dynalab.simulate`` of the paper's run (median of ``2 --repeat``
  interleaved runs).

It also prints the time of the derivation itself (sympy, once per model). The
machine is shared and noisy: read the medians and the ratios, not one time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "tests"))

import dynalab  # noqa: E402
from dynalab.models import FurutaPendulum, Scara  # noqa: E402
from dynalab.signals import as_input  # noqa: E402


def per_call(fn, args, calls, repeat):
    """Median time of one call of ``fn(*args)`` (s)."""
    rounds = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(calls):
            fn(*args)
        rounds.append((time.perf_counter() - start) / calls)
    return statistics.median(rounds)


def full_runs(models, tspan, u, repeat):
    """Median time of ``dynalab.simulate`` for each model, runs interleaved (s)."""
    rounds = [[] for _ in models]
    for _ in range(repeat):
        for times, model in zip(rounds, models):
            start = time.perf_counter()
            dynalab.simulate(model, tspan, u=u)
            times.append(time.perf_counter() - start)
    return [statistics.median(times) for times in rounds]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--calls", type=int, default=5000)
    args = parser.parse_args(argv)

    from test_symbolic import derived_furuta, derived_scara  # the energies, written from the geometry

    cases = []
    start = time.perf_counter()
    scara = derived_scara()
    cases.append(("SCARA", scara, Scara(), (0, 10), [3.0, 2.0, 0.0, 30.0], time.perf_counter() - start))
    start = time.perf_counter()
    furuta = derived_furuta(False)
    cases.append(("Furuta", furuta, FurutaPendulum(), (0, 10), None, time.perf_counter() - start))

    rng = np.random.default_rng(0)
    print(f"{'model':<8} {'what':<16} {'derived':>12} {'built-in':>12} {'ratio':>7}")
    for label, ours, ref, tspan, u, derive_time in cases:
        n = ref.n_states
        x = rng.uniform(-1, 1, n)
        uu = rng.uniform(-1, 1, ref.n_inputs)
        a = per_call(ours.rhs, (0.0, x, uu), args.calls, args.repeat)
        b = per_call(ref.rhs, (0.0, x, uu), args.calls, args.repeat)
        print(f"{label:<8} {'rhs per call':<16} {a * 1e6:>9.2f} us {b * 1e6:>9.2f} us {a / b:>7.2f}")
        if hasattr(ref, "scalar_rhs"):
            fa = ours.scalar_rhs(as_input(uu, len(uu)))
            fb = ref.scalar_rhs(as_input(uu, len(uu)))
            xl = x.tolist()
            a = per_call(fa, (0.0, xl), args.calls, args.repeat)
            b = per_call(fb, (0.0, xl), args.calls, args.repeat)
            print(f"{label:<8} {'scalar_rhs':<16} {a * 1e6:>9.2f} us {b * 1e6:>9.2f} us {a / b:>7.2f}")
        u = ref.default_u if u is None else u  # the same input for both (Furuta: its torque pulse)
        a, b = full_runs((ours, ref), tspan, u, 2 * args.repeat)
        print(f"{label:<8} {'simulate':<16} {a * 1e3:>9.2f} ms {b * 1e3:>9.2f} ms {a / b:>7.2f}")
        print(f"{label:<8} {'derivation':<16} {derive_time:>9.2f} s")


if __name__ == "__main__":
    main()
