"""The browser lab under load, on loopback only (issue 16).

A lab server (`dynalab.lab.create_app` on uvicorn, 127.0.0.1, a free port) is started
in a subprocess. Two phases of ``--seconds`` (default 30) each:

1. ``--clients`` (default 50) concurrent clients, each posting the paper's SCARA run
   (``POST /api/simulate``, u = 3, 2, 0, 30, t = 0..10 s, 400 frames) again as soon as
   it is answered: every request must be answered 200; median and p95 latency.
2. the same, plus one runaway request (``MaxStep`` 1e-9) sent 1 s in: it must be cut at
   the wall-time budget (422, ``"budget": "time"``) while the others' p95 stays within
   2x of phase 1. The server's step/row caps are raised for this benchmark (MaxSteps
   1e9) so that only the wall time (``--wall``, default 5 s) can stop the runaway.

Before them, ``--starts`` (default 5) cold starts of ``dynalab serve``: the median time to
its address line and to its first answer (the issue's target: under 2 s).

Traffic is bounded: at most ``--clients`` requests in flight, for ``2 * --seconds``.
Results go to ``benchmarks/results/lab-<date>.json``.

    python benchmarks/bench_lab.py            # the issue's 30 s per phase
    python benchmarks/bench_lab.py --seconds 5
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time

import httpx

HERE = os.path.dirname(os.path.abspath(__file__))
SCARA = {"model": "scara", "u": [3, 2, 0, 30], "tspan": [0, 10], "points": 400}
RUNAWAY = {"model": "scara", "u": [3, 2, 0, 30], "tspan": [0, 1],
           "options": {"MaxStep": 1e-9, "Refine": 1}}
SERVER = """
import sys, uvicorn
from dynalab.lab import Budget, create_app
wall, workers, port = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
app = create_app(budget=Budget(wall_s=wall, max_steps=10**9, max_rows=10**10,
                               workers=workers, queue=256))
uvicorn.run(app, host="127.0.0.1", port=port, log_level="warning")
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _percentile(values, q):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def _phase(url, clients, seconds, runaway_at=None):
    """Latencies (s) and statuses of every request; the runaway's answer if sent."""
    stop = time.monotonic() + seconds
    latencies, statuses, lock = [], [], threading.Lock()
    runaway = {}

    def client():
        with httpx.Client(timeout=120.0) as http:
            while time.monotonic() < stop:
                start = time.monotonic()
                r = http.post(url + "/api/simulate", json=SCARA)
                with lock:
                    latencies.append(time.monotonic() - start)
                    statuses.append(r.status_code)

    def send_runaway():
        time.sleep(runaway_at)
        start = time.monotonic()
        r = httpx.post(url + "/api/simulate", json=RUNAWAY, timeout=120.0)
        runaway.update(status=r.status_code, seconds=time.monotonic() - start, body=r.json())

    threads = [threading.Thread(target=client) for _ in range(clients)]
    if runaway_at is not None:
        threads.append(threading.Thread(target=send_runaway))
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return latencies, statuses, runaway


def _summary(latencies, statuses):
    return {"requests": len(latencies), "answered_200": statuses.count(200),
            "other_status": sorted(set(statuses) - {200}),
            "median_s": statistics.median(latencies), "p95_s": _percentile(latencies, 0.95),
            "max_s": max(latencies)}


def _cold_start(env) -> tuple[float, float]:
    """Seconds from ``dynalab serve`` to its address line, and to its first answer."""
    port = _free_port()
    start = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "dynalab", "serve", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
    try:
        proc.stdout.readline()
        printed = time.monotonic() - start
        deadline = start + 60
        while True:
            try:
                httpx.get(f"http://127.0.0.1:{port}/api/models", timeout=2.0)
                return printed, time.monotonic() - start
            except httpx.HTTPError:
                if time.monotonic() > deadline:
                    raise SystemExit("bench_lab: dynalab serve did not answer")
                time.sleep(0.01)
    finally:
        proc.terminate()
        proc.wait(30)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=30.0, help="length of each phase (s)")
    p.add_argument("--clients", type=int, default=50)
    p.add_argument("--wall", type=float, default=5.0, help="the server's wall-time budget (s)")
    p.add_argument("--workers", type=int, default=2, help="the server's worker processes")
    p.add_argument("--starts", type=int, default=5, help="cold starts of dynalab serve timed")
    args = p.parse_args(argv)
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=os.path.join(os.path.dirname(HERE), "src"))
    starts = [_cold_start(env) for _ in range(args.starts)]
    startup = {"starts": len(starts),
               "printed_median_s": statistics.median(s[0] for s in starts) if starts else None,
               "answered_median_s": statistics.median(s[1] for s in starts) if starts else None}
    server = subprocess.Popen([sys.executable, "-c", SERVER, str(args.wall), str(args.workers),
                               str(port)], env=env)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                httpx.get(url + "/api/models", timeout=2.0)
                break
            except httpx.HTTPError:
                if time.monotonic() > deadline:
                    raise SystemExit("bench_lab: the server did not start")
                time.sleep(0.05)
        for _ in range(2 * args.workers):  # every worker ready, the loop compiled
            httpx.post(url + "/api/simulate", json=SCARA, timeout=120.0)
        base = _summary(*_phase(url, args.clients, args.seconds)[:2])
        lat, st, runaway = _phase(url, args.clients, args.seconds, runaway_at=1.0)
        loaded = _summary(lat, st)
    finally:
        server.terminate()
        server.wait(30)
    result = {"date": datetime.date.today().isoformat(), "clients": args.clients,
              "seconds": args.seconds, "workers": args.workers, "wall_s": args.wall,
              "cpus": os.cpu_count(), "startup": startup, "baseline": base, "with_runaway": loaded,
              "runaway": {"status": runaway.get("status"), "seconds": runaway.get("seconds"),
                          "budget": runaway.get("body", {}).get("budget"),
                          "error": runaway.get("body", {}).get("error")},
              "p95_ratio": loaded["p95_s"] / base["p95_s"]}
    out = os.path.join(HERE, "results", f"lab-{result['date']}.json")
    with open(out, "w") as handle:
        json.dump(result, handle, indent=2)
    if starts:
        print(f"dynalab serve, {len(starts)} cold starts: address printed after "
              f"{startup['printed_median_s']:.2f} s, first answer after "
              f"{startup['answered_median_s']:.2f} s (medians; target < 2 s)")
    for name in ("baseline", "with_runaway"):
        s = result[name]
        print(f"{name:<13} {s['requests']:5d} requests, {s['answered_200']} answered 200, "
              f"median {s['median_s'] * 1e3:.0f} ms, p95 {s['p95_s'] * 1e3:.0f} ms, "
              f"max {s['max_s'] * 1e3:.0f} ms")
    r = result["runaway"]
    print(f"runaway: {r['status']} after {r['seconds']:.2f} s, budget {r['budget']!r}: "
          f"{r['error']}")
    print(f"p95 with the runaway / without: {result['p95_ratio']:.2f} (target <= 2)")
    print(f"wrote {out}")
    ok = (base["answered_200"] == base["requests"] and loaded["answered_200"] == loaded["requests"]
          and r["budget"] == "time" and result["p95_ratio"] <= 2.0
          and (not starts or startup["printed_median_s"] < 2.0))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
