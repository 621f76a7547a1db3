"""Part 6 of bench_speed.py: the compiled sweep (``sweep(..., backend="numba")``, issue 19).

A sweep of 10^4 SCARA variants (the paper's run, ode45, torques spread as in part 4:
``u = (3, 2, 0, 30) + U(-1, 1) x (1, 1, 0.5, 5)``, seed 6), per variant, rounds
interleaved in one process:

* output "full" (every run's rows kept): the compiled sweep vs the vectorised loop
  (``backend="python"``);
* output "final" (only each variant's end: ``keep_steps=False``): the same two (the
  serial compiled function: one core);
* the C limit per variant: ``c_limit.c``'s time per attempt on the paper's run (part 5's
  C loop, timed inside C) times the sweep's mean attempts per variant.

Checked: the two backends' final states are equal bit for bit. The issue's target: the
compiled sweep <= 2x the C limit per variant on one core.

And the ``prange`` function (output "final", :func:`parallel_bench`) against the serial one
on the same variants, with CPU/wall of each (a CPU/wall near 1 for the parallel run says
the second core was busy with something else: contention, not the split). Target: >= 1.7x
on 2 cores.

Run alone: ``python benchmarks/compiled_sweep_rows.py [--variants N] [--rounds R]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np

import compiled_rows
import dynalab
from dynalab.models import Scara
from dynalab import compiled_batch
from dynalab.solvers import compiled, compiled_sweep

TSPAN = (0.0, 10.0)


def variants(n: int) -> np.ndarray:
    """The torques of part 4's sweep rows (seed 6)."""
    rng = np.random.default_rng(6)
    base = np.array([3.0, 2.0, 0.0, 30.0])
    return base + rng.uniform(-1.0, 1.0, size=(n, 4)) * np.array([1.0, 1.0, 0.5, 5.0])


def c_limit_per_attempt(tmp):
    """Part 5's C loop on the paper's run: ``{"per_attempt_s", "min_per_attempt_s", ...}``."""
    box = compiled_rows._captured_loop_call()
    c = compiled_rows._c_limit(box, tmp, 1000)[0]
    if "skipped" in c:
        return c
    return dict(c, per_attempt_s=c["time_s"] / c["attempts"],
                min_per_attempt_s=c["min_s"] / c["attempts"])


def sweep_bench(n_variants, rounds, tmp, c_limit=None):
    """Part 6's results (a dict), or ``{"skipped": why}``."""
    if not compiled.numba_installed():
        return {"skipped": "numba is not installed"}
    u, model = variants(n_variants), Scara()
    start = time.perf_counter()
    dynalab.sweep(model, TSPAN, u=u[:2], backend="numba")  # (compiles the sweep)
    compile_s = time.perf_counter() - start
    contenders = {
        "full_numba": lambda: dynalab.sweep(model, TSPAN, u=u, backend="numba"),
        "full_python": lambda: dynalab.sweep(model, TSPAN, u=u, backend="python"),
        "final_numba": lambda: dynalab.sweep(model, TSPAN, u=u, backend="numba",
                                             output="final"),
        "final_python": lambda: dynalab.sweep(model, TSPAN, u=u, backend="python",
                                              output="final"),
    }
    times = {k: [] for k in contenders}
    last = {}
    per_thread = compiled_sweep.PARALLEL_PER_THREAD
    compiled_sweep.PARALLEL_PER_THREAD = 1 << 62  # (one core: the serial function)
    try:
        for _ in range(rounds):
            for k, fn in contenders.items():
                t = time.perf_counter()
                last[k] = fn()
                times[k].append((time.perf_counter() - t) / n_variants)
    finally:
        compiled_sweep.PARALLEL_PER_THREAD = per_thread
    res = {k: {"per_variant_s": statistics.median(v), "min_s": min(v)}
           for k, v in times.items()}
    full = last["full_numba"]
    res["same_final_states"] = bool(
        np.array_equal(full.final_states(), last["full_python"].final_states())
        and np.array_equal(last["final_numba"].x_final, last["final_python"].x_final))
    res["loop"] = full[0].solution.loop
    attempts = np.array([s.nsteps + s.nfailed for s in full.stats], dtype=float)
    res.update(n_variants=n_variants, rounds=rounds, first_compile_s=compile_s,
               mean_attempts=float(attempts.mean()))
    res["parallel"] = parallel_bench(n_variants, rounds)
    c = c_limit_per_attempt(tmp) if c_limit is None else c_limit
    if "skipped" in c:
        res["c_limit"] = c
    else:
        per = c.get("per_attempt_s", c["time_s"] / c["attempts"])
        low = c.get("min_per_attempt_s", c["min_s"] / c["attempts"])
        res["c_limit"] = {"per_variant_s": per * attempts.mean(),
                          "min_s": low * attempts.mean(), "paper_attempts": c["attempts"]}
    return res


def parallel_bench(n_variants, rounds):
    """Output "final" through the prange function vs the serial one (same variants, one
    chunk), per variant, with CPU/wall; ``{"skipped": why}`` with one thread."""
    threads = compiled_sweep.threads()
    if threads < 2:
        return {"skipped": "one thread"}
    u, model = variants(n_variants), Scara()
    pays = compiled_batch.parallel_pays
    times, cpu, ends = {True: [], False: []}, {True: [], False: []}, {}
    start = time.perf_counter()
    try:
        for parallel in (True, False):  # (warm-up: compiles the prange function)
            compiled_batch.parallel_pays = lambda size, keep, p=parallel: p
            dynalab.sweep(model, TSPAN, u=u[:512], backend="numba", output="final", chunk=512)
        compile_s = time.perf_counter() - start
        for _ in range(rounds):
            for parallel in (True, False):
                compiled_batch.parallel_pays = lambda size, keep, p=parallel: p
                wall, clock = time.perf_counter(), time.process_time()
                ends[parallel] = dynalab.sweep(model, TSPAN, u=u, backend="numba",
                                               output="final", chunk=n_variants)
                wall = time.perf_counter() - wall
                times[parallel].append(wall / n_variants)
                cpu[parallel].append((time.process_time() - clock) / wall)
    finally:
        compiled_batch.parallel_pays = pays
    return {"threads": threads, "first_compile_s": compile_s,
            "parallel_per_variant_s": statistics.median(times[True]),
            "serial_per_variant_s": statistics.median(times[False]),
            "parallel_cpu_per_wall": statistics.median(cpu[True]),
            "serial_cpu_per_wall": statistics.median(cpu[False]),
            "same": bool(np.array_equal(ends[True].x_final, ends[False].x_final)
                         and np.array_equal(ends[True].t_final, ends[False].t_final))}


def _parallel_rows(par, ratio, fmt_t):
    if par is None:
        return []
    if "skipped" in par:
        return [("compiled sweep, prange", "skipped: " + par["skipped"], "-", None)]
    speedup = ratio(par["serial_per_variant_s"], par["parallel_per_variant_s"])
    return [(f"compiled sweep, final: prange ({par['threads']} threads) / serial per variant",
             f"{fmt_t(par['parallel_per_variant_s'])} / {fmt_t(par['serial_per_variant_s'])}",
             "-", None),
            ("compiled sweep, final: CPU/wall prange, serial",
             f"{par['parallel_cpu_per_wall']:.2f}, {par['serial_cpu_per_wall']:.2f}", "-", None),
            ("compiled sweep, final: prange speed-up", f"{speedup:.2f}x", ">= 1.7x",
             speedup >= 1.7),
            ("compiled sweep, final: prange equals serial", "yes" if par["same"] else "NO",
             "same", par["same"])]


def verdict_rows(sw, ratio, fmt_t, fmt_x):
    """Lines for bench_speed's table: (name, measured, target, verdict)."""
    if "skipped" in sw:
        return [("compiled sweep (issue 19)", "skipped: " + sw["skipped"], "-", None)]
    fn, fp = sw["full_numba"], sw["full_python"]
    en, ep = sw["final_numba"], sw["final_python"]
    k = sw["n_variants"]
    out = [(f"compiled sweep: {k} SCARA variants, full, per variant numba / python (median)",
            f"{fmt_t(fn['per_variant_s'])} / {fmt_t(fp['per_variant_s'])} "
            f"({fmt_x(ratio(fp['per_variant_s'], fn['per_variant_s']))})", "-", None),
           (f"compiled sweep: output final, per variant numba / python (median)",
            f"{fmt_t(en['per_variant_s'])} / {fmt_t(ep['per_variant_s'])} "
            f"({fmt_x(ratio(ep['per_variant_s'], en['per_variant_s']))})", "-", None),
           ("compiled sweep: final states equal the vectorised loop's",
            "yes" if sw["same_final_states"] else "NO", "same", sw["same_final_states"]),
           ("compiled sweep: first compile (sweep function and loop)",
            fmt_t(sw["first_compile_s"]), "-", None)]
    out += _parallel_rows(sw.get("parallel"), ratio, fmt_t)
    c = sw["c_limit"]
    if "skipped" in c:
        return out + [("compiled sweep: C limit", "skipped: " + c["skipped"], "-", None)]
    r_full = ratio(fn["per_variant_s"], c["per_variant_s"])
    r_final = ratio(en["per_variant_s"], c["per_variant_s"])
    return out + [
        (f"compiled sweep: C limit per variant ({sw['mean_attempts']:.1f} attempts), median",
         fmt_t(c["per_variant_s"]), "-", None),
        ("compiled sweep / C limit per variant, full (median)", f"{r_full:.2f}", "<= 2",
         r_full <= 2.0),
        ("compiled sweep / C limit per variant, final (median)", f"{r_final:.2f}", "<= 2",
         r_final <= 2.0)]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", type=int, default=10_000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="dynalab-bench-") as tmp:
        res = sweep_bench(args.variants, args.rounds, tmp)
    fmt_t = lambda s: f"{s * 1e6:.1f} us" if s < 1e-2 else f"{s:.2f} s"  # noqa: E731
    fmt_x = lambda r: f"{r:.1f}x"  # noqa: E731
    ratio = lambda slow, fast: slow / fast  # noqa: E731
    for name, measured, target, ok in verdict_rows(res, ratio, fmt_t, fmt_x):
        print(f"{name:78s} {measured:28s} {target:6s} {'' if ok is None else ok}")
    return res


if __name__ == "__main__":
    main()
