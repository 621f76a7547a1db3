"""Speed of dynalab.ode45 against scipy's solve_ivp(method="RK45"), in the same run.

Run:  python benchmarks/bench_ode45.py [--repeat N]

For each problem it prints the median time of both solvers, their ratio, the steps and
right-hand-side evaluations, and the per-step overhead of each solver's own loop (time
less the right-hand side's, measured separately). The machine is shared and noisy: read
the medians and the ratios, not one absolute time.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

import dynalab


def van_der_pol(t, y):
    return np.array([y[1], (1 - y[0] ** 2) * y[1] - y[0]])


def _scara_like():
    """An 8-state robot-arm right-hand side with a NumPy 4x4 solve (the paper's SCARA
    structure), or the real model when dynalab.models has it."""
    try:
        from dynalab.models import Scara
    except ImportError:
        Scara = None
    if Scara is not None:
        model = Scara()
        u = np.asarray(model.default_u(0.0, model.default_x0) if callable(model.default_u)
                       else model.default_u, dtype=float)
        x0 = np.asarray(model.default_x0, dtype=float)
        return "SCARA (paper run)", (lambda t, x: model.rhs(t, x, u)), [0, 10], x0
    tau = np.array([3.0, 2.0, 0.0, 30.0])

    def rhs(t, x):
        q2, dq = x[1], x[4:]
        c2 = np.cos(q2)
        m = np.array([[2.0 + c2, 0.5 + 0.5 * c2, 0, 0.1], [0.5 + 0.5 * c2, 0.5, 0, 0.1],
                      [0, 0, 6.0, 0], [0.1, 0.1, 0, 0.1]])
        cor = np.array([-np.sin(q2) * dq[1] * (2 * dq[0] + dq[1]), np.sin(q2) * dq[0] ** 2,
                        0, 0])
        g = np.array([0, 0, 6.0 * 9.81, 0])
        return np.concatenate((dq, np.linalg.solve(m, tau - cor - g)))
    return "8-state arm, np.linalg.solve", rhs, [0, 10], np.zeros(8)


def _median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def _rhs_cost(f, y0, repeat=2000):
    t0 = time.perf_counter()
    for _ in range(repeat):
        f(0.1, y0)
    return (time.perf_counter() - t0) / repeat


def bench(name, f, tspan, y0, rtol, atol, repeat):
    y0 = np.asarray(y0, dtype=float)
    opts1 = dynalab.odeset(RelTol=rtol, AbsTol=atol, Refine=1)
    opts4 = dynalab.odeset(RelTol=rtol, AbsTol=atol)
    t_dl1, sol1 = _median_time(lambda: dynalab.ode45(f, tspan, y0, opts1), repeat)
    t_dl4, _ = _median_time(lambda: dynalab.ode45(f, tspan, y0, opts4), repeat)
    t_sp, ref = _median_time(lambda: solve_ivp(f, tspan, y0, method="RK45", rtol=rtol,
                                               atol=atol), repeat)
    c_rhs = _rhs_cost(f, y0 + 0.1)
    attempts = sol1.stats.nsteps + sol1.stats.nfailed
    calls_dl = sol1.stats.nfevals + 2  # + the initial-step probe
    sp_steps = len(ref.t) - 1
    over_dl = (t_dl1 - calls_dl * c_rhs) / attempts
    over_sp = (t_sp - ref.nfev * c_rhs) / max(sp_steps, 1)
    print(f"{name}  (RelTol={rtol:g}, AbsTol={atol:g})")
    print(f"  scipy RK45           {t_sp * 1e3:8.2f} ms  steps={sp_steps:5d}  nfev={ref.nfev}")
    print(f"  dynalab ode45 Ref=1  {t_dl1 * 1e3:8.2f} ms  steps={sol1.stats.nsteps:5d}  "
          f"failed={sol1.stats.nfailed}  nfev={calls_dl}   ratio {t_dl1 / t_sp:5.2f}x")
    print(f"  dynalab ode45 Ref=4  {t_dl4 * 1e3:8.2f} ms  (default output)            "
          f"   ratio {t_dl4 / t_sp:5.2f}x")
    print(f"  rhs {c_rhs * 1e6:6.2f} us/call; loop overhead per step: dynalab "
          f"{over_dl * 1e6:6.1f} us, scipy {over_sp * 1e6:6.1f} us")
    return {"name": name, "ratio_refine1": t_dl1 / t_sp, "ratio_default": t_dl4 / t_sp,
            "overhead_dynalab_us": over_dl * 1e6, "overhead_scipy_us": over_sp * 1e6}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="runs per timing (median)")
    args = parser.parse_args(argv)
    results = [bench("Van der Pol mu=1, [0, 20]", van_der_pol, [0, 20], [2.0, 0.0],
                     1e-6, 1e-9, args.repeat)]
    name, f, tspan, y0 = _scara_like()
    results.append(bench(name, f, tspan, y0, 1e-3, 1e-6, args.repeat))
    results.append(bench(name + ", tight", f, tspan, y0, 1e-8, 1e-10, max(3, args.repeat // 3)))
    return results


if __name__ == "__main__":
    main()
