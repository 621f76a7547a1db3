"""Part 5 of bench_speed.py: the compiled loop (backend="numba", issue 19) and the C limit.

Rows, all on the paper's SCARA run (ode45, default tolerances), interleaved rounds in one
process, ratios against the Python loop of the same run:

* ``simulate(backend="python")`` vs ``simulate(backend="numba")``, repeated on one model
  object, after a sweep has compiled (or loaded) the sweep's function: the repeated call's
  lane (``dynalab/simulate_lane.py``); target <= 3x the C limit, judged on paired rounds
  (each round: 100 calls, then 100 C runs; the median of the rounds' ratios: a slow spell
  of the shared machine then weighs on both), and the same numbers bit for bit;
* the loop alone, with the arguments ``simulate`` hands it: the generated Python loop vs
  the compiled loop through its driver (tuples in, the rows out as bytes);
* the C limit: ``c_limit.c`` built with ``cc -O2 -ffp-contract=off``, timed inside C
  (``clock_gettime`` around many runs), its rows checked equal to the Python loop's.

Skipped (with a line saying why) when numba is not installed; the C rows when there is no
``cc``.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import statistics
import subprocess
import time

import numpy as np

import dynalab
from dynalab.models import Scara
from dynalab.solvers import compiled, fast

HERE = os.path.dirname(os.path.abspath(__file__))
TSPAN, U = (0.0, 10.0), [3.0, 2.0, 0.0, 30.0]


def _interleaved(contenders, rounds, calls):
    """Median and minimum time per call (s) of each contender, rounds interleaved."""
    times = {k: [] for k in contenders}
    for fn in contenders.values():
        fn()
    for _ in range(rounds):
        for k, fn in contenders.items():
            start = time.perf_counter()
            for _ in range(calls):
                fn()
            times[k].append((time.perf_counter() - start) / calls)
    return {k: {"time_s": statistics.median(v), "min_s": min(v)} for k, v in times.items()}


def _captured_loop_call():
    """The arguments ``simulate`` hands the compiled loop on the paper's run."""
    box = {}
    choose = compiled.loop_for("numba")

    def capturing(method, n, normcontrol, explicit, kernel):
        driver, extra = choose(method, n, normcontrol, explicit, kernel)

        def recording(*args, **kw):
            box["args"], box["kw"] = args, dict(kw)
            return driver(*args, **kw)
        box["driver"], box["config"] = driver, (method, n, normcontrol, explicit, kernel)
        return recording, extra

    model = Scara()
    choice = dynalab.solvers.loop_choice.choose_loop(model, "ode45", None,
                                                     dynalab.signals.as_input(U, 4))
    fast.integrate_scalar(choice.method, choice.f, TSPAN, model.default_x0, None,
                          kernel=choice.kernel, loop_for=capturing)
    box["kw"].update(monitor=None, checkpoint=box["kw"]["max_attempts"])
    return box


def _c_limit(box, tmp, reps):
    """The C loop's time per run (s, median and min of 7 rounds of ``reps`` runs inside C),
    and whether its rows equal the Python loop's; and ``timer(reps)``, the C loop's time
    per run over ``reps`` runs (None without ``cc``)."""
    if shutil.which("cc") is None:
        return {"skipped": "no cc"}, None
    so = os.path.join(tmp, "libclimit.so")
    subprocess.run(["cc", "-O2", "-ffp-contract=off", "-fPIC", "-shared",
                    os.path.join(HERE, "c_limit.c"), "-o", so, "-lm"], check=True)
    lib = ctypes.CDLL(so)
    D = ctypes.POINTER(ctypes.c_double)
    argtypes = [ctypes.c_double, ctypes.c_double, D, D, ctypes.c_double, ctypes.c_double, D,
                ctypes.c_double, D, D, D, ctypes.c_long, ctypes.POINTER(ctypes.c_long), D]
    lib.dp5.restype, lib.dp5.argtypes = ctypes.c_long, argtypes
    lib.dp5_repeat.restype, lib.dp5_repeat.argtypes = ctypes.c_double, [ctypes.c_long] + argtypes
    (_f, t0, tf, x, k0, dt, _d, rtol, atol, maxstep, _s, _times) = box["args"]
    arrays = [np.ascontiguousarray(v, dtype=float) for v in
              (x, k0, atol, box["kw"]["__u"], box["kw"]["__c"])]
    out, att, xend = np.empty((4096, 9)), ctypes.c_long(), np.empty(8)

    def ptr(a):
        return a.ctypes.data_as(D)

    call = (t0, tf, ptr(arrays[0]), ptr(arrays[1]), dt, rtol, ptr(arrays[2]), maxstep,
            ptr(arrays[3]), ptr(arrays[4]), ptr(out), 4096, ctypes.byref(att), ptr(xend))
    m = lib.dp5(*call)
    py_loop = fast.compiled_loop(*box["config"][:4], box["config"][4][0], False)
    kw = {k: v for k, v in box["kw"].items() if k in ("__c", "__u", "max_attempts",
                                                      "max_accepted", "checkpoint")}
    steps = py_loop(*box["args"], ufun=None, monitor=None, **kw)[0]
    width = len(steps[0]) // 8
    rows = np.frombuffer(b"".join(steps), dtype=float).reshape(-1, width)[:, :9]
    same = bool(m == len(rows) and np.array_equal(out[:m], rows))
    times = [lib.dp5_repeat(reps, *call) for _ in range(7)]

    def timer(n, _alive=(arrays, out, xend, att)):  # (the buffers the pointers point to)
        return lib.dp5_repeat(n, *call)

    return ({"time_s": statistics.median(times), "min_s": min(times), "same_rows": same,
             "steps": int(m), "attempts": int(att.value)}, timer)


def _paired(simulate, timer, rounds, calls):
    """``simulate``'s time per call over the C loop's, round by round (each round: ``calls``
    calls, then as many C runs), so that a slow spell of the shared machine weighs on both:
    the median and the range of the rounds' ratios."""
    ratios = []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(calls):
            simulate()
        ratios.append((time.perf_counter() - start) / calls / timer(calls))
    return {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios),
            "rounds": rounds}


def compiled_bench(rounds, calls, tmp):
    """Part 5's results (a dict), or ``{"skipped": why}``."""
    if not compiled.numba_installed():
        return {"skipped": "numba is not installed"}
    start = time.perf_counter()
    box = _captured_loop_call()                      # (compiles the SCARA ode45 loop)
    compile_s = time.perf_counter() - start
    model = Scara()
    # A repeated simulate runs the sweep's compiled function for its one variant
    # (dynalab/simulate_lane.py): compiled (or loaded from the cache) here, as
    # `dynalab compile scara --sweep` would.
    start = time.perf_counter()
    dynalab.sweep(model, TSPAN, u=np.array([U, U]), backend="numba", progress=False)
    sweep_s = time.perf_counter() - start
    py_loop = fast.compiled_loop(*box["config"][:4], box["config"][4][0], False)
    kw_py = dict(box["kw"], ufun=None)
    driver = box["driver"]
    contenders = {
        "simulate_python": lambda: dynalab.simulate(model, TSPAN, u=U, backend="python"),
        "simulate_numba": lambda: dynalab.simulate(model, TSPAN, u=U, backend="numba"),
        "loop_python": lambda: py_loop(*box["args"], **kw_py),
        "loop_compiled": lambda: driver(*box["args"], **box["kw"]),
    }
    res = _interleaved(contenders, rounds, calls)
    a, b = contenders["loop_python"](), contenders["loop_compiled"]()
    res["loops_equal"] = bool(b"".join(a[0]) == b"".join(b[0]) and a[1:4] == b[1:4])
    res["first_compile_s"] = compile_s
    res["sweep_function_s"] = sweep_s
    sp, sn = (dynalab.simulate(model, TSPAN, u=U, backend=b) for b in ("python", "numba"))
    res["simulate_equal"] = bool(np.array_equal(sp.t, sn.t) and np.array_equal(sp.x, sn.x)
                                 and sp.stats == sn.stats and sn.solution.loop == "compiled")
    res["c_limit"], timer = _c_limit(box, tmp, 1000)
    if timer is not None:
        res["simulate_over_c"] = _paired(contenders["simulate_numba"], timer, 3 * rounds, calls)
    return res


def verdict_rows(cb, ratio, fmt_t, fmt_x):
    """Lines for bench_speed's table: (name, measured, target, verdict)."""
    if "skipped" in cb:
        return [("compiled loop (issue 19)", "skipped: " + cb["skipped"], "-", None)]
    sp, sn = cb["simulate_python"], cb["simulate_numba"]
    lp, lc = cb["loop_python"], cb["loop_compiled"]
    out = [("compiled: simulate python / numba backend (median, min)",
            f"{fmt_x(ratio(sp['time_s'], sn['time_s']))}, {fmt_x(ratio(sp['min_s'], sn['min_s']))}",
            "-", None),
           ("compiled: simulate(backend='numba'), median", fmt_t(sn["time_s"]), "-", None),
           ("compiled: simulate numba = python, bit for bit", "yes" if cb["simulate_equal"]
            else "NO", "same", cb["simulate_equal"]),
           ("compiled: loop alone, Python / compiled (median, min)",
            f"{fmt_x(ratio(lp['time_s'], lc['time_s']))}, {fmt_x(ratio(lp['min_s'], lc['min_s']))}",
            "-", None),
           ("compiled: loop alone (driver), median / min",
            f"{fmt_t(lc['time_s'])} / {fmt_t(lc['min_s'])}", "-", None),
           ("compiled: same steps and rows as the Python loop", "yes" if cb["loops_equal"]
            else "NO", "same", cb["loops_equal"]),
           ("compiled: first compile (SCARA ode45 loop)", fmt_t(cb["first_compile_s"]), "-", None),
           ("compiled: the sweep's function, compiled or loaded", fmt_t(cb["sweep_function_s"]),
            "-", None)]
    c = cb["c_limit"]
    if "skipped" in c:
        out.append(("C limit", "skipped: " + c["skipped"], "-", None))
    else:
        out += [("C limit (cc -O2, timed in C), median / min",
                 f"{fmt_t(c['time_s'])} / {fmt_t(c['min_s'])}", "-", None),
                ("C limit: rows equal the Python loop's", "yes" if c["same_rows"] else "NO",
                 "same", c["same_rows"]),
                ("compiled loop / C limit (min)", f"{ratio(lc['min_s'], c['min_s']):.2f}", "-",
                 None)]
        per_c = sn["time_s"] / c["time_s"]
        out.append(("compiled: simulate(backend='numba') / C limit (medians, info)",
                    f"{per_c:.2f}", "-", None))
        paired = cb["simulate_over_c"]
        out.append(("compiled: simulate(backend='numba') / C limit, paired rounds "
                    "(median; range)", f"{paired['median']:.2f}; {paired['min']:.2f}-"
                    f"{paired['max']:.2f}", "<= 3", paired["median"] <= 3))
    return out
