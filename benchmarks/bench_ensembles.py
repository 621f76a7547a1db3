"""Ensembles on Dask (issue 18): variants per second here and on 2 workers, peak memory.

Run:  python benchmarks/bench_ensembles.py [--quick] [--n N] [--repeat R] [--mem-n N,N]

What it measures, side by side in one run (the machine is shared and noisy: the table
quotes medians of ``--repeat`` runs and the ratio of those medians; read those):

1. Throughput: ``--n`` (10^5) SCARA variants, the paper's run (``u = [3, 2, 0, 30]``)
   with ``m1 ~ normal(15, 1.5)`` kg and ``B1 ~ uniform(0.4, 0.6)`` N m s/rad (the paper's
   values +-10 %), ``tspan = (0, --tspan)``, ``output="final"``:
   * in this process (``client=None``, chunks of 4096 variants);
   * on two plain processes (a ``ProcessPoolExecutor``, half the variants each): the
     peer, what this machine's two cores give now without Dask;
   * on a ``LocalCluster`` of 2 single-threaded worker processes, as ``client="local"``
     starts it (``ensembles.distributed.local_cluster``: Dask's dashboard-only activity
     off); started once, not timed, one warm-up sweep; the same call with ``client=``.
   The three are taken in turn, ``--repeat`` times. Variants per second of each, the
   parallel efficiency ``local / (2 x cluster)`` (target >= 80 % on a 2-core machine),
   the machine's own ``local / (2 x plain)``, and the CPU seconds of each (the workers',
   and this process's: the scheduler and the fold); the local and cluster results must
   be equal bit for bit.
2. Peak memory of a summary run at each ``--mem-n`` (10^5 and 10^6), each in a fresh
   subprocess: ``ru_maxrss`` and the ``tracemalloc`` peak. Must stay flat in n. Until
   ``output="summary"`` exists, the same with ``output=lambda r: float(r.x[-1, 0])``
   (flat but for its (n,) values); both are measured when both exist.

It prints the table and writes the figures and the machine to
``benchmarks/results/ensembles-<date>.json`` (``-2``, ``-3``, ... when that file exists).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

import dynalab
from results_file import results_path
from dynalab import dist
from dynalab.ensembles.distributed import local_cluster
from dynalab.models import Scara

PAPER_U = [3.0, 2.0, 0.0, 30.0]
SAMPLED = {"m1": dist.normal(15.0, 1.5), "B1": dist.uniform(0.4, 0.6)}
WORKERS = 2


def machine():
    """CPU, cores, load and the versions of what is timed."""
    import distributed

    cpu = None
    try:
        with open("/proc/cpuinfo") as handle:
            cpu = next((line.split(":", 1)[1].strip() for line in handle
                        if line.startswith("model name")), None)
    except OSError:
        pass
    return {
        "cpu": cpu or platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "distributed": distributed.__version__,
        "dynalab": getattr(dynalab, "__version__", None),
        "loadavg_at_start": list(os.getloadavg()),
    }


def _sweep(n, tspan, **kw):
    return dynalab.sweep(Scara(), (0, tspan), u=PAPER_U, params=SAMPLED, n=n, seed=1,
                         progress=False, **kw)


def _cpu_seconds():
    """User + system CPU time of this process (s)."""
    t = os.times()
    return t.user + t.system


def _half_sweep(n, tspan):
    """A plain process's share of the peer: ``n`` variants, its wall and CPU seconds."""
    cpu, start = _cpu_seconds(), time.perf_counter()
    _sweep(n, tspan, output="final")
    return time.perf_counter() - start, _cpu_seconds() - cpu


def _timed(run):
    start = time.perf_counter()
    result = run()
    return time.perf_counter() - start, result


def throughput(n, tspan, repeat):
    """The same sweep here, on two plain processes (the machine's peer) and on a
    LocalCluster of 2 workers, the three taken in turn ``repeat`` times; medians."""
    import concurrent.futures
    import distributed

    _sweep(64, tspan, output="final")  # warm-up here (kernels compiled)
    local_all, pair_all, there_all = [], [], []
    local_cpu, pair_cpu, workers_cpu, client_cpu = [], [], [], []
    with concurrent.futures.ProcessPoolExecutor(WORKERS) as pool, \
            local_cluster(WORKERS) as cluster, \
            distributed.Client(cluster) as client:
        list(pool.map(_half_sweep, [64] * WORKERS, [tspan] * WORKERS))  # warm-up
        _sweep(2 * 4096, tspan, output="final", client=client)  # warm-up on every worker
        for _ in range(repeat):
            cpu = _cpu_seconds()
            seconds, here = _timed(lambda: _sweep(n, tspan, output="final"))
            local_all.append(seconds)
            local_cpu.append(_cpu_seconds() - cpu)
            # the peer: what two processes give on this machine now, without Dask
            seconds, halves = _timed(lambda: list(pool.map(
                _half_sweep, [n // WORKERS] * WORKERS, [tspan] * WORKERS)))
            pair_all.append(seconds)
            pair_cpu.append(sum(c for _wall, c in halves))
            # the workers' CPU time tells a busy machine (other processes took the cores)
            # from overhead of the cluster's own; this process runs the scheduler and folds
            before, cpu = client.run(_cpu_seconds), _cpu_seconds()
            seconds, there = _timed(lambda: _sweep(n, tspan, output="final", client=client))
            after = client.run(_cpu_seconds)
            there_all.append(seconds)
            client_cpu.append(_cpu_seconds() - cpu)
            workers_cpu.append(sum(after[w] - before[w] for w in after))
    local, pair, there_t = (statistics.median(v) for v in (local_all, pair_all, there_all))
    equal = bool(np.array_equal(here.x_final, there.x_final, equal_nan=True)
                 and np.array_equal(here.success, there.success))
    return {"n": n, "tspan": tspan, "repeat": repeat, "local_s": local, "local_all": local_all,
            "pair_s": pair, "pair_all": pair_all,
            "cluster_s": there_t, "cluster_all": there_all, "workers": WORKERS,
            "local_variants_per_s": n / local, "pair_variants_per_s": n / pair,
            "cluster_variants_per_s": n / there_t,
            "efficiency": local / (WORKERS * there_t),
            "pair_efficiency": local / (WORKERS * pair), "cluster_vs_pair": pair / there_t,
            "equal": equal, "local_cpu_s": statistics.median(local_cpu),
            "pair_cpu_s": statistics.median(pair_cpu),
            "workers_cpu_s": statistics.median(workers_cpu),
            "client_cpu_s": statistics.median(client_cpu),
            "workers_cpu_share": statistics.median(
                [c / (WORKERS * s) for c, s in zip(workers_cpu, there_all)]),
            "loadavg_after": list(os.getloadavg())}


def _summary_available() -> bool:
    from dynalab.ensembles.outputs import check_output

    try:
        check_output("summary")
    except ValueError:
        return False
    return True


def memory_child(n, tspan, kind):
    """In a fresh process: one sweep of ``n`` variants; its peak memory, as JSON."""
    import tracemalloc

    # ru_maxrss of a forked child starts at its parent's: the value before the sweep says
    # what is inherited and imported, the growth is the sweep's
    before_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    start = time.perf_counter()
    output = "summary" if kind == "summary" else (lambda r: float(r.x[-1, 0]))
    _sweep(n, tspan, output=output)
    seconds = time.perf_counter() - start
    _current, peak = tracemalloc.get_traced_memory()
    rss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print(json.dumps({"n": n, "kind": kind, "seconds": seconds,
                      "maxrss_before_mib": before_kib / 1024, "maxrss_mib": rss_kib / 1024,
                      "tracemalloc_peak_mib": peak / 2**20}))


def memory(ns, tspan):
    """Each kind at each n, in its own subprocess."""
    kinds = (["summary"] if _summary_available() else []) + ["callable"]
    rows = []
    for kind in kinds:
        for n in ns:
            cmd = [sys.executable, os.path.abspath(__file__), "--memory-child", str(n),
                   "--tspan", str(tspan), "--kind", kind]
            out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
            rows.append(json.loads(out.strip().splitlines()[-1]))
    return rows


def table(res):
    t = res["throughput"]
    lines = [f"{t['n']} SCARA variants, tspan (0, {t['tspan']}) s, output='final', "
             f"median of {t['repeat']}",
             f"{'where':<24}{'time (s)':>10}{'variants/s':>14}",
             f"{'this process':<24}{t['local_s']:>10.2f}{t['local_variants_per_s']:>14.0f}",
             f"{'2 plain processes':<24}{t['pair_s']:>10.2f}{t['pair_variants_per_s']:>14.0f}",
             f"{'LocalCluster, 2 workers':<24}{t['cluster_s']:>10.2f}"
             f"{t['cluster_variants_per_s']:>14.0f}",
             f"parallel efficiency local/(2 x cluster): {100 * t['efficiency']:.0f} % "
             f"(target >= 80 %: {'PASS' if t['efficiency'] >= 0.8 else 'MISS'}); "
             f"results equal bit for bit: {t['equal']}",
             f"the machine's own, local/(2 x plain processes): {100 * t['pair_efficiency']:.0f} %;"
             f" the cluster reaches {100 * t['cluster_vs_pair']:.0f} % of the plain processes",
             f"CPU per run: here {t['local_cpu_s']:.2f} s, plain processes "
             f"{t['pair_cpu_s']:.2f} s, workers {t['workers_cpu_s']:.2f} s (+ scheduler and "
             f"fold here {t['client_cpu_s']:.2f} s); the workers had "
             f"{100 * t['workers_cpu_share']:.0f} % of {WORKERS} cores "
             f"(load average after: {t['loadavg_after'][0]:.1f})",
             "",
             f"{'peak memory':<12}{'n':>10}{'seconds':>10}{'maxrss before':>15}"
             f"{'maxrss MiB':>12}{'tracemalloc MiB':>17}"]
    for row in res["memory"]:
        lines.append(f"{row['kind']:<12}{row['n']:>10}{row['seconds']:>10.1f}"
                     f"{row['maxrss_before_mib']:>15.1f}{row['maxrss_mib']:>12.1f}{row['tracemalloc_peak_mib']:>17.1f}")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100_000, help="variants timed (10^5)")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs of each (median)")
    parser.add_argument("--tspan", type=float, default=2.0, help="end time of each run (s)")
    parser.add_argument("--mem-n", default="100000,1000000",
                        help="the n of the memory runs, comma-separated")
    parser.add_argument("--mem-tspan", type=float, default=0.5,
                        help="end time of each memory run (s)")
    parser.add_argument("--quick", action="store_true",
                        help="10^4 variants once, memory at 10^4 and 10^5 (a rough look)")
    parser.add_argument("--out", help="JSON file (default benchmarks/results/ensembles-<date>.json)")
    parser.add_argument("--memory-child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--kind", default="callable", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        memory_child(args.memory_child, args.tspan, args.kind)  # --tspan: the memory run's
        return 0
    if args.quick:
        args.n, args.repeat, args.mem_n = 10_000, 1, "10000,100000"
    res = {"machine": machine()}
    # memory first: its children fork from a parent that has not yet grown
    res["memory"] = memory([int(v) for v in args.mem_n.split(",")], args.mem_tspan)
    res["throughput"] = throughput(args.n, args.tspan, args.repeat)
    res["summary_output"] = _summary_available()
    print(table(res))
    if not res["summary_output"]:
        print("output='summary' is not there yet: memory measured with a callable output")
    path = args.out or results_path("ensembles")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(res, fh, indent=2)
    print(f"results: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
