"""Speed of dynalab against scipy and GNU Octave on the paper's runs (issue 6).

Run:  python benchmarks/bench_speed.py [--quick] [--no-octave] [--out FILE]

What it measures, side by side in one run (the machine is shared and noisy: the
table quotes medians of many repeats and ratios; read those, never one time):

1. In-process solve of the paper's SCARA run (and, as a second row, the Furuta
   pendulum's default run), default tolerances:
   * ``dynalab.simulate(model, (0, 10), u=...)`` (the generated scalar fast path);
   * ``dynalab.ode45`` on the model's NumPy right-hand side;
   * scipy ``solve_ivp(method="RK45")`` on that same NumPy right-hand side;
   * GNU Octave's ``ode45`` on the same equations (``dynalab export-m``), timed
     inside one ``octave-cli`` process that calls ``ode45`` N times with tic/toc.
   Steps, failed steps and right-hand-side evaluations of each; whether
   dynalab's rows and steps equal Octave's. Targets: >= 50x faster than Octave,
   >= 5x faster than scipy (SCARA).
2. Cold start: wall time and peak memory (max RSS) of the whole process
   ``python -m dynalab run scara --format csv --out TMP`` against ``octave-cli``
   running the exported ``scara_run.m`` with the plot disabled. Targets: no
   slower than octave-cli, <= 60 MiB.
3. ``python -m dynalab paper --out TMP`` wall time (both figures). Target < 2 s.
4. Optional, when ``dynalab.sweep`` exists: 1000 SCARA variants with different
   ``u`` in one call, per-variant cost against one-by-one ``simulate``. Target
   >= 10x cheaper per variant, each variant equal to its own run.
5. When numba is installed: the compiled loop (``backend="numba"``) against the Python
   loop, ``simulate`` and the loop alone, and the C limit (``c_limit.c``, built with
   ``cc -O2 -ffp-contract=off``, timed inside C): see ``compiled_rows.py``.
6. When numba is installed: the compiled sweep (``sweep(..., backend="numba")``) of 10^4
   SCARA variants against the vectorised loop and the C limit per variant: see
   ``compiled_sweep_rows.py``. Target <= 2x the C limit per variant on one core.

It prints a table with the target of each line and PASS/MISS and writes the
results with a description of the machine to ``benchmarks/results/speed-<date>.json``
(``-2``, ``-3``, ... appended when that file exists). Octave's columns are skipped
when ``octave-cli`` is not installed.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import types

import numpy as np

import compiled_rows
import compiled_sweep_rows
from results_file import results_path
import dynalab
from dynalab.export_m import export_m
from dynalab.models import FurutaPendulum, Scara
from dynalab.signals import as_input

HERE = os.path.dirname(os.path.abspath(__file__))
OCTAVE = os.environ.get("DYNALAB_OCTAVE", "octave-cli")
OCTAVE_FLAGS = ("--no-gui", "--quiet", "--norc", "--no-window-system")
GNU_TIME = "/usr/bin/time"

#: The runs of part 1: name, model factory, time span, input (None: the model default).
RUNS = (
    ("scara", Scara, (0.0, 10.0), [3.0, 2.0, 0.0, 30.0]),
    ("furuta", FurutaPendulum, (0.0, 10.0), None),
)

TARGETS = {
    "vs_octave": 50.0,        # dynalab.simulate at least 50x faster than Octave's ode45
    "vs_scipy": 5.0,          # ... and 5x faster than scipy RK45 on a NumPy rhs
    "cold_ratio": 1.0,        # dynalab run wall <= octave-cli wall
    "cold_mib": 60.0,         # dynalab run peak RSS <= 60 MiB
    "paper_s": 2.0,           # dynalab paper < 2 s
    "sweep_ratio": 10.0,      # sweep per variant >= 10x cheaper than one-by-one
}


# ----------------------------------------------------------------------------- machine


def _octave_version():
    exe = shutil.which(OCTAVE)
    if exe is None:
        return None
    try:
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    first = out.splitlines()[0] if out else ""
    m = re.search(r"version\s+(\S+)", first)
    return m.group(1) if m else first.strip() or None


def machine():
    """CPU model, cores, memory, load and the versions of everything timed."""
    cpu = None
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem_mib = None
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemTotal:"):
                    mem_mib = round(int(line.split()[1]) / 1024)
                    break
    except OSError:
        pass
    try:
        import scipy
        scipy_version = scipy.__version__
    except ImportError:
        scipy_version = None
    try:
        commit = subprocess.run(["git", "-C", HERE, "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {
        "cpu": cpu or platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "memory_mib": mem_mib,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy_version,
        "octave": _octave_version(),
        "dynalab": getattr(dynalab, "__version__", None),
        "git_commit": commit,
        "loadavg_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


# ----------------------------------------------------------------------------- helpers


def _rounds(contenders, repeat):
    """Time every ``fn`` of ``contenders`` (name -> fn) once per round, ``repeat`` rounds
    interleaved (a slow spell of the machine hits all alike), after one warm-up call each
    (the fast path generates its code on first use); return name -> times (s) and
    name -> the last result."""
    times = {name: [] for name in contenders}
    last = {}
    for name, fn in contenders.items():
        last[name] = fn()
    for _ in range(repeat):
        for name, fn in contenders.items():
            start = time.perf_counter()
            last[name] = fn()
            times[name].append(time.perf_counter() - start)
    return times, last


def _ratio(slow, fast):
    if slow is None or fast is None or fast <= 0:
        return None
    return slow / fast


def _verdict(ok):
    return "-" if ok is None else ("PASS" if ok else "MISS")


def _run_octave(script, cwd, timeout=900):
    exe = shutil.which(OCTAVE)
    proc = subprocess.run([exe, *OCTAVE_FLAGS, "--eval", script], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"octave-cli exited with {proc.returncode}:\n{proc.stderr[-2000:]}")
    return proc.stdout


# ----------------------------------------------------------------------------- part 1


_OCTAVE_LOOP = """
x0 = {x0};
tspan = [{t0} {tf}];
opts = odeset('RelTol', 1e-3, 'AbsTol', 1e-6);
f = @(t, x) {name}_rhs(t, x);
[t, x] = ode45(f, tspan, x0, opts);   % warm-up: parse and cache the function files
N = {repeat};
times = zeros(N, 1);
for k = 1:N
  tic;
  [t, x] = ode45(f, tspan, x0, opts);
  times(k) = toc;
end
s = [];
evalc('s = ode45(f, tspan, x0, odeset(opts, ''Stats'', ''on''));');
printf('DYNALAB_BENCH rows=%d nsteps=%d nfailed=%d nfevals=%d\\n', ...
       numel(t), s.stats.nsteps, s.stats.nfailed, s.stats.nfevals);
printf('DYNALAB_TIMES');
printf(' %.9g', times);
printf('\\n');
fid = fopen('bench_rows.csv', 'w');
fprintf(fid, [repmat('%.17g,', 1, columns(x)), '%.17g\\n'], [t, x].');
fclose(fid);
"""


def octave_block(name, model, tspan, repeat, folder):
    """One octave-cli run: ``repeat`` timed ode45 solves of the exported equations
    (``folder`` holds ``<name>_rhs.m``); returns the times, the stats and the rows."""
    x0 = "[" + "; ".join(repr(float(v)) for v in model.default_x0) + "]"
    script = _OCTAVE_LOOP.format(x0=x0, t0=repr(float(tspan[0])), tf=repr(float(tspan[1])),
                                 name=name, repeat=repeat)
    out = _run_octave(script, folder)
    m = re.search(r"DYNALAB_BENCH (.*)", out)
    times = re.search(r"DYNALAB_TIMES (.*)", out)
    if m is None or times is None:
        raise RuntimeError(f"unexpected octave output:\n{out[-2000:]}")
    fields = {k: int(v) for k, v in (item.split("=") for item in m.group(1).split())}
    fields["times"] = [float(v) for v in times.group(1).split()]
    fields["rows_data"] = np.loadtxt(os.path.join(folder, "bench_rows.csv"), delimiter=",", ndmin=2)
    return fields


def inprocess(name, factory, tspan, u, repeat, octave_repeat, blocks, use_octave, tmp):
    """Part 1 for one model: dynalab simulate / ode45, scipy RK45, Octave ode45.

    The Python rounds and the Octave loops are split into ``blocks`` alternating blocks,
    so that a slow spell of the shared machine weighs on both sides of the ratio."""
    from scipy.integrate import solve_ivp

    model = factory()
    x0 = np.asarray(model.default_x0, dtype=float)
    u_in = as_input(model.default_u if u is None else u, model.n_inputs)
    rhs_model = model.rhs
    if u_in.kind == "constant":
        u_const = u_in(0.0, x0)

        def rhs(t, x):
            return rhs_model(t, x, u_const)
    else:
        def rhs(t, x):
            return rhs_model(t, x, u_in(t, x))

    refine1 = dynalab.odeset(Refine=1)  # Octave 7.3's rows: one per step
    contenders = {
        "simulate": lambda: dynalab.simulate(model, tspan, u=u),
        "simulate_refine1": lambda: dynalab.simulate(model, tspan, u=u, options=refine1),
        "ode45_numpy": lambda: dynalab.ode45(rhs, tspan, x0),
        "scipy_rk45": lambda: solve_ivp(rhs, tspan, x0, method="RK45", rtol=1e-3, atol=1e-6),
    }
    start = time.perf_counter()
    dynalab.simulate(factory(), tspan, u=u)  # a new model instance, first call in this process
    first_s = time.perf_counter() - start
    times = {k: [] for k in contenders}
    oc_times, oc = [], None
    folder = os.path.join(tmp, f"octave_{name}")
    if use_octave:
        export_m(model, folder, tspan=tspan, u=u)
    for b in range(blocks):
        bt, last = _rounds(contenders, max(1, repeat // blocks))
        for k in contenders:
            times[k] += bt[k]
        if use_octave:
            oc = octave_block(name, model, tspan, max(1, octave_repeat // blocks), folder)
            oc_times += oc["times"]
    med = {k: statistics.median(v) for k, v in times.items()}
    mins = {k: min(v) for k, v in times.items()}
    sim, o45, sp = last["simulate"], last["ode45_numpy"], last["scipy_rk45"]
    row = {
        "model": name, "tspan": list(tspan), "repeat": len(times["simulate"]), "blocks": blocks,
        "simulate": {"time_s": med["simulate"], "min_s": mins["simulate"], "first_call_s": first_s,
                     "rows": len(sim.t), "nsteps": sim.stats.nsteps,
                     "nfailed": sim.stats.nfailed, "nfevals": sim.stats.nfevals},
        "simulate_refine1": {"time_s": med["simulate_refine1"], "min_s": mins["simulate_refine1"],
                             "rows": len(last["simulate_refine1"].t),
                             "nsteps": last["simulate_refine1"].stats.nsteps,
                             "nfailed": last["simulate_refine1"].stats.nfailed,
                             "nfevals": last["simulate_refine1"].stats.nfevals},
        "ode45_numpy": {"time_s": med["ode45_numpy"], "min_s": mins["ode45_numpy"], "rows": len(o45.t),
                        "nsteps": o45.stats.nsteps, "nfailed": o45.stats.nfailed,
                        "nfevals": o45.stats.nfevals},
        "scipy_rk45": {"time_s": med["scipy_rk45"], "min_s": mins["scipy_rk45"], "rows": len(sp.t), "nsteps": len(sp.t) - 1,
                       "nfailed": None, "nfevals": int(sp.nfev)},
        "octave_ode45": None,
    }
    scale = max(1.0, float(np.max(np.abs(o45.y))))
    row["simulate"]["equals_ode45_numpy"] = bool(
        len(sim.t) == len(o45.t) and sim.stats.nsteps == o45.stats.nsteps
        and float(np.max(np.abs(sim.x - o45.y))) <= 1e-9 * scale)
    if use_octave:
        # Octave 7.3 returns one row per step (Refine adds none); dynalab's default
        # Refine 4 adds interpolated rows, so the rows are compared at Refine=1.
        ref = dynalab.simulate(model, tspan, u=u, options=dynalab.odeset(Refine=1))
        rows = oc.pop("rows_data")
        same_rows = rows.shape == (len(ref.t), 1 + model.n_states)
        diff = None
        if same_rows:
            data = np.column_stack((ref.t, ref.x))
            col_scale = np.maximum(np.max(np.abs(rows), axis=0), 1.0)
            diff = float(np.max(np.abs(data - rows) / col_scale))
        oc.update({"time_s": statistics.median(oc_times), "min_s": min(oc_times),
                   "repeat": len(oc_times), "times": oc_times})
        oc["same_steps_as_simulate"] = bool(
            oc["nsteps"] == sim.stats.nsteps and oc["nfailed"] == sim.stats.nfailed
            and oc["nfevals"] == sim.stats.nfevals)
        oc["same_rows_as_simulate_refine1"] = bool(same_rows)
        oc["max_rel_diff_vs_simulate_refine1"] = diff
        row["octave_ode45"] = oc
    dl = row["simulate"]["time_s"]
    ot = row["octave_ode45"]["time_s"] if row["octave_ode45"] else None
    row["speedup_vs_octave"] = _ratio(ot, dl)
    row["speedup_vs_scipy"] = _ratio(row["scipy_rk45"]["time_s"], dl)
    row["speedup_vs_ode45_numpy"] = _ratio(row["ode45_numpy"]["time_s"], dl)
    row["dynalab_over_octave"] = _ratio(dl, ot)
    row["dynalab_over_scipy"] = _ratio(dl, row["scipy_rk45"]["time_s"])
    # ratios of the fastest solves: less sensitive to a slow spell of the shared machine
    row["speedup_vs_octave_min"] = _ratio(row["octave_ode45"]["min_s"] if ot else None,
                                          row["simulate"]["min_s"])
    row["speedup_vs_scipy_min"] = _ratio(row["scipy_rk45"]["min_s"], row["simulate"]["min_s"])
    return row


# ----------------------------------------------------------------------------- parts 2, 3


def _timed_process(cmd, cwd, env=None):
    """Wall time (s) and peak RSS (MiB) of one process; RSS from GNU time -v if present."""
    use_gnu_time = os.path.exists(GNU_TIME)
    full = [GNU_TIME, "-v", *cmd] if use_gnu_time else list(cmd)
    if not use_gnu_time:
        import resource
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    proc = subprocess.run(full, cwd=cwd, capture_output=True, text=True, timeout=600, env=env)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited with {proc.returncode}:\n{proc.stderr[-2000:]}")
    rss = None
    if use_gnu_time:
        m = re.search(r"Maximum resident set size \(kbytes\):\s*(\d+)", proc.stderr)
        rss = int(m.group(1)) / 1024 if m else None
    else:
        after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        # ru_maxrss of children is the largest child so far: exact only if this one is largest.
        rss = after / 1024 if after > before else None
    return wall, rss


def _median_processes(commands, repeat):
    """Run each command (name -> (cmd, cwd[, env])) once to warm the disk cache, then
    ``repeat`` interleaved rounds; return name -> {wall_s, peak_mib (median), peak_mib_max}."""
    walls = {name: [] for name in commands}
    rss = {name: [] for name in commands}
    for cmd, cwd, *env in commands.values():
        _timed_process(cmd, cwd, *env)
    for _ in range(repeat):
        for name, (cmd, cwd, *env) in commands.items():
            w, r = _timed_process(cmd, cwd, *env)
            walls[name].append(w)
            if r is not None:
                rss[name].append(r)
    return {name: {"wall_s": statistics.median(walls[name]),
                   "wall_min_s": min(walls[name]),
                   "peak_mib": statistics.median(rss[name]) if rss[name] else None,
                   "peak_mib_max": max(rss[name]) if rss[name] else None,
                   "repeat": repeat, "command": " ".join(commands[name][0])}
            for name in commands}


def cold_start(repeat, use_octave, tmp):
    out = os.path.join(tmp, "cold_dynalab")
    run = [sys.executable, "-m", "dynalab", "run", "scara", "--format", "csv", "--out", out]
    # As installed: Python keeps the compiled modules (__pycache__), whatever the caller's
    # PYTHONDONTWRITEBYTECODE (set on the machine this was written on; with it, every run
    # compiles dynalab's modules again).
    cached = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    commands = {"dynalab_run": (run, tmp, cached),
                # the floor of any Python command that uses NumPy (information only)
                "python_import_numpy": ([sys.executable, "-c", "import numpy"], tmp)}
    if use_octave:
        folder = os.path.join(tmp, "cold_octave")
        export_m(Scara(), folder, tspan=(0, 10), u=[3.0, 2.0, 0.0, 30.0])
        commands["octave_cli"] = ([shutil.which(OCTAVE), "--eval",
                                   "dynalab_no_plot = true; run('scara_run.m')"], folder)
    res = _median_processes(commands, repeat)
    if use_octave and os.path.exists(os.path.join(folder, "scara_octave.png")):
        res["octave_cli"]["note"] = "the plot was drawn (dynalab_no_plot not honoured)"
    return res


def paper(repeat, tmp):
    out = os.path.join(tmp, "paper")
    return _median_processes({"dynalab_paper": ([sys.executable, "-m", "dynalab", "paper",
                                                 "--out", out], tmp)}, repeat)["dynalab_paper"]


# ----------------------------------------------------------------------------- part 4 (optional)


def _sweep_function():
    """``dynalab.sweep`` as a function (it may be exported as a function or be the module)."""
    fn = getattr(dynalab, "sweep", None)
    if fn is None:
        try:  # the module may exist before __init__ exports it
            fn = importlib.import_module("dynalab.sweep")
        except ImportError:
            return None
    if isinstance(fn, types.ModuleType):
        fn = getattr(fn, "sweep", None)
    return fn if callable(fn) else None


def sweep_bench(n_variants, one_by_one, rounds):
    """OPTIONAL (issue 6 target 4): runs only if ``dynalab.sweep`` exists.

    1000 SCARA variants with different constant inputs ``u`` (shape (1000, 4)) in one
    ``dynalab.sweep`` call, against ``simulate`` run one by one on a subset; checks that
    ``batch[i]`` has the steps of its own run and values equal to 1e-9.
    """
    sweep = _sweep_function()
    if sweep is None:
        return None
    rng = np.random.default_rng(6)
    base = np.array([3.0, 2.0, 0.0, 30.0])
    u = base + rng.uniform(-1.0, 1.0, size=(n_variants, 4)) * np.array([1.0, 1.0, 0.5, 5.0])
    model = Scara()
    tspan = (0.0, 10.0)
    batch = sweep(model, tspan, u=u)  # warm-up
    dynalab.simulate(model, tspan, u=u[0])
    idx = np.linspace(0, n_variants - 1, one_by_one).astype(int)
    per_round = max(1, len(idx) // rounds)
    t_sweeps, t_singles, singles = [], [], {}
    for r in range(rounds):  # interleaved: one sweep, then a share of the single runs
        start = time.perf_counter()
        batch = sweep(model, tspan, u=u)
        t_sweeps.append(time.perf_counter() - start)
        for i in idx[r * per_round:(r + 1) * per_round]:
            start = time.perf_counter()
            singles[int(i)] = dynalab.simulate(model, tspan, u=u[i])
            t_singles.append(time.perf_counter() - start)
    t_sweep = statistics.median(t_sweeps)
    t_single = statistics.median(t_singles)
    idx = sorted(singles)
    singles = [singles[i] for i in idx]
    worst, same_steps = 0.0, True
    for i, single in zip(idx, singles):
        item = batch[int(i)]
        same_steps &= (len(item.t) == len(single.t) and item.stats.nsteps == single.stats.nsteps)
        if len(item.t) == len(single.t):
            worst = max(worst, float(np.max(np.abs(np.asarray(item.x) - single.x))))
        else:
            worst = float("inf")
    per_variant = t_sweep / n_variants
    return {"n_variants": n_variants, "rounds": rounds, "sweep_time_s": t_sweep,
            "per_variant_s": per_variant, "one_by_one_per_variant_s": t_single,
            "one_by_one_sample": len(idx), "speedup": _ratio(t_single, per_variant),
            "checked_variants": len(idx), "same_steps": bool(same_steps),
            "max_abs_diff": worst}


# ----------------------------------------------------------------------------- report


def _fmt_t(s):
    if s is None:
        return "-"
    if s < 1e-3:
        return f"{s * 1e6:.0f} us"
    if s < 1:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def _fmt_x(r):
    return "-" if r is None else f"{r:.1f}x"


def _fmt_mib(m):
    return "-" if m is None else f"{m:.0f} MiB"


def table(res):
    lines = []
    add = lines.append
    mach = res["machine"]
    add(f"machine: {mach['cpu']}, {mach['cores']} cores, Python {mach['python']}, numpy "
        f"{mach['numpy']}, scipy {mach['scipy']}, Octave {mach['octave'] or 'not installed'}")
    add(f"load average at start: {', '.join(f'{v:.2f}' for v in mach['loadavg_at_start'] or [])}"
        f"   mode: {'quick' if res['quick'] else 'full'}   date: {res['date']}")
    add("")
    reps = res["inprocess"][0]
    add("1. In-process solve, default tolerances: median per solve (Python "
        f"{reps['repeat']} rounds, Octave {reps['octave_ode45']['repeat'] if reps['octave_ode45'] else 0} "
        "solves, SCARA)")
    hdr = f"  {'run':8s} {'solver':32s} {'time':>10s} {'steps':>6s} {'fail':>5s} {'nfev':>6s} {'rows':>5s}"
    add(hdr)
    for row in res["inprocess"]:
        entries = [("dynalab.simulate (fast path)", row["simulate"]),
                   ("  same, Refine=1 (Octave's rows)", row["simulate_refine1"]),
                   ("dynalab.ode45, NumPy rhs", row["ode45_numpy"]),
                   ("scipy solve_ivp RK45, NumPy rhs", row["scipy_rk45"])]
        if row["octave_ode45"]:
            entries.append(("Octave ode45 (in-process loop)", row["octave_ode45"]))
        for label, e in entries:
            fail = "-" if e.get("nfailed") is None else str(e["nfailed"])
            add(f"  {row['model']:8s} {label:32s} {_fmt_t(e['time_s']):>10s} {e['nsteps']:6d} "
                f"{fail:>5s} {e['nfevals']:6d} {e['rows']:5d}")
        sim = row["simulate"]
        oc = row["octave_ode45"]
        add(f"  {'':8s} simulate: first call (new model, code generation) {_fmt_t(sim['first_call_s'])}"
            f"; rows = 4 per step + 1 (Refine 4)")
        if oc:
            diff = oc["max_rel_diff_vs_simulate_refine1"]
            add(f"  {'':8s} vs Octave: same steps/failed/f-evals "
                f"{'yes' if oc['same_steps_as_simulate'] else 'NO'}; at Refine=1 same rows "
                f"{'yes' if oc['same_rows_as_simulate_refine1'] else 'NO'}, max rel. diff "
                f"{'-' if diff is None else f'{diff:.1e}'} (Octave 7.3: 1 row per step)")
    add("")
    add("Targets")
    add(f"  {'line':58s} {'measured':>16s} {'target':>10s}  verdict")
    for name, measured, target, ok in res["verdicts"]:
        add(f"  {name:58s} {measured:>16s} {target:>10s}  {_verdict(ok)}")
    return "\n".join(lines)


def verdicts(res):
    out = []
    for row in res["inprocess"]:
        tag = "paper's SCARA run" if row["model"] == "scara" else "Furuta default run (info)"
        target = row["model"] == "scara"
        ot_ = row["octave_ode45"]["time_s"] if row["octave_ode45"] else None
        so = row["speedup_vs_octave"]
        ss = row["speedup_vs_scipy"]
        out.append((f"{row['model']}: simulate vs Octave ode45 ({tag})", _fmt_x(so) + " faster",
                    ">= 50x", (so >= TARGETS["vs_octave"]) if (so is not None and target) else None))
        out.append((f"{row['model']}: simulate vs scipy RK45 NumPy rhs", _fmt_x(ss) + " faster",
                    ">= 5x", (ss >= TARGETS["vs_scipy"]) if (ss is not None and target) else None))
        out.append((f"{row['model']}: same, ratios of minima (info): Octave, scipy",
                    f"{_fmt_x(row['speedup_vs_octave_min'])}, {_fmt_x(row['speedup_vs_scipy_min'])}",
                    "-", None))
        out.append((f"{row['model']}: simulate Refine=1 vs Octave, scipy (info)",
                    f"{_fmt_x(_ratio(ot_, row['simulate_refine1']['time_s']))}, "
                    f"{_fmt_x(_ratio(row['scipy_rk45']['time_s'], row['simulate_refine1']['time_s']))}",
                    "-", None))
        out.append((f"{row['model']}: simulate vs dynalab.ode45 NumPy rhs (info)",
                    _fmt_x(row["speedup_vs_ode45_numpy"]) + " faster", "-", None))
        if row["octave_ode45"] and target:
            out.append((f"{row['model']}: Octave-identical steps kept", "yes" if
                        row["octave_ode45"]["same_steps_as_simulate"] else "no", "same",
                        row["octave_ode45"]["same_steps_as_simulate"]))
    cold = res["cold_start"]
    d = cold["dynalab_run"]
    o = cold.get("octave_cli")
    out.append(("cold start: dynalab run scara --format csv, wall", _fmt_t(d["wall_s"]), "-", None))
    floor = cold.get("python_import_numpy")
    if floor:
        out.append(("cold start: python -c 'import numpy' (floor, info)",
                    f"{_fmt_t(floor['wall_s'])}, {_fmt_mib(floor['peak_mib'])}", "-", None))
    if o:
        out.append(("cold start: octave-cli scara_run.m (no plot), wall", _fmt_t(o["wall_s"]), "-", None))
        r = _ratio(d["wall_s"], o["wall_s"])
        out.append(("cold start: wall dynalab / octave-cli", f"{r:.2f}", "<= 1", r <= TARGETS["cold_ratio"]))
        out.append(("cold start: same, ratio of minima (info)",
                    f"{_ratio(d['wall_min_s'], o['wall_min_s']):.2f}", "-", None))
        out.append(("cold start: octave-cli peak RSS (info)", _fmt_mib(o["peak_mib"]), "-", None))
    out.append(("cold start: dynalab run peak RSS", _fmt_mib(d["peak_mib"]), "<= 60 MiB",
                None if d["peak_mib"] is None else d["peak_mib"] <= TARGETS["cold_mib"]))
    p = res["paper"]
    out.append(("dynalab paper --out TMP, wall (peak RSS " + _fmt_mib(p["peak_mib"]) + ")",
                _fmt_t(p["wall_s"]), "< 2 s", p["wall_s"] < TARGETS["paper_s"]))
    sw = res.get("sweep")
    if sw:
        out.append((f"sweep: {sw['n_variants']} SCARA variants (u), per variant",
                    _fmt_t(sw["per_variant_s"]), "-", None))
        out.append(("sweep: one-by-one simulate / sweep per variant", _fmt_x(sw["speedup"]),
                    ">= 10x", sw["speedup"] >= TARGETS["sweep_ratio"]))
        out.append(("sweep: batch[i] == own run (steps, values 1e-9)",
                    f"{sw['max_abs_diff']:.1e}", "<= 1e-9",
                    sw["same_steps"] and sw["max_abs_diff"] <= 1e-9))
    else:
        out.append(("sweep (issue 6 target 4): dynalab.sweep not available", "skipped", ">= 10x", None))
    if res.get("compiled") is not None:
        out += compiled_rows.verdict_rows(res["compiled"], _ratio, _fmt_t, _fmt_x)
        scara = next((r for r in res["inprocess"] if r["model"] == "scara"), None)
        if "skipped" not in res["compiled"] and scara and scara["octave_ode45"]:
            r = _ratio(scara["octave_ode45"]["time_s"],
                       res["compiled"]["simulate_numba"]["time_s"])
            out.append(("compiled: simulate(backend='numba') vs Octave ode45 (medians)",
                        _fmt_x(r) + " faster", ">= 1000x", r >= 1000))
    if res.get("compiled_sweep") is not None:
        out += compiled_sweep_rows.verdict_rows(res["compiled_sweep"], _ratio, _fmt_t, _fmt_x)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a rough look)")
    parser.add_argument("--no-octave", action="store_true", help="skip GNU Octave")
    parser.add_argument("--out", help="JSON file (default benchmarks/results/speed-<date>.json)")
    args = parser.parse_args(argv)
    quick = args.quick
    use_octave = (not args.no_octave) and shutil.which(OCTAVE) is not None
    rep = {"inproc": 30 if quick else 200, "inproc_furuta": 15 if quick else 100,
           "octave": 5 if quick else 40, "cold": 3 if quick else 7, "paper": 1 if quick else 3,
           "sweep": 1 if quick else 10, "one_by_one": 20 if quick else 200,
           "blocks": 1 if quick else 5}
    res = {"date": _dt.datetime.now().isoformat(timespec="seconds"), "quick": quick,
           "machine": machine(), "targets": TARGETS, "repeats": rep}
    if not use_octave:
        print("GNU Octave not found (or --no-octave): its columns are skipped", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="dynalab-bench-") as tmp:
        res["inprocess"] = []
        for name, factory, tspan, u in RUNS:
            print(f"[1] in-process: {name} ...", file=sys.stderr, flush=True)
            repeat = rep["inproc"] if name == "scara" else rep["inproc_furuta"]
            res["inprocess"].append(inprocess(name, factory, tspan, u, repeat, rep["octave"],
                                              rep["blocks"], use_octave, tmp))
        print("[2] cold start ...", file=sys.stderr, flush=True)
        res["cold_start"] = cold_start(rep["cold"], use_octave, tmp)
        print("[3] dynalab paper ...", file=sys.stderr, flush=True)
        res["paper"] = paper(rep["paper"], tmp)
        # ---- OPTIONAL: dynalab.sweep (issue 6 target 4), only if it exists ------------
        res["sweep"] = None
        if _sweep_function() is not None:
            print("[4] sweep ...", file=sys.stderr, flush=True)
            res["sweep"] = sweep_bench(1000, rep["one_by_one"], rep["sweep"])
        print("[5] compiled loop ...", file=sys.stderr, flush=True)
        res["compiled"] = compiled_rows.compiled_bench(5 if quick else 9, 100, tmp)
        print("[6] compiled sweep ...", file=sys.stderr, flush=True)
        c_limit = res["compiled"].get("c_limit") if "skipped" not in res["compiled"] else None
        res["compiled_sweep"] = compiled_sweep_rows.sweep_bench(
            1000 if quick else 10_000, 2 if quick else 5, tmp, c_limit)
    res["verdicts"] = verdicts(res)
    text = table(res)
    res["table"] = text
    print(text)
    path = args.out or results_path("speed")
    with open(path, "w") as handle:
        json.dump(res, handle, indent=2, default=str)
        handle.write("\n")
    print(f"\nwrote {os.path.relpath(path)}")
    return res


if __name__ == "__main__":
    main()
