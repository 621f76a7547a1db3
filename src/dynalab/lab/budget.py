"""The lab's budget and its bounded pool of worker processes.

Every simulation of the lab runs in a worker *process*, never on the event loop:
a process can be killed when a run passes its wall-time budget (a thread cannot),
and the server keeps answering meanwhile. The pool holds at most
``Budget.workers`` processes; at most ``Budget.queue`` requests wait for one,
more get `ServerBusy` (HTTP 503). Steps and rows are capped inside the run by
the ``MaxSteps``/``MaxRows`` odeset options (`Budget.max_steps`, `max_rows`).

Workers are fresh interpreters (``python -m dynalab.lab.worker``: no inherited
threads or event loop) and say ``ready`` once their imports are done, so a run's wall time does
not include a fresh worker's start-up.
"""

from __future__ import annotations

import contextvars
import os
import queue
import socket
import subprocess
import sys
import threading
from multiprocessing.connection import Connection
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from ..i18n import _


__all__ = ["Budget", "BudgetExceeded", "ServerBusy", "WorkerPool", "WorkerError", "serve_worker"]

#: Seconds a fresh worker may take to import numpy and dynalab (a Raspberry Pi is slow).
START_TIMEOUT = 120.0


@dataclass(frozen=True)
class Budget:
    """Limits of every lab run and of the pool.

    Attributes
    ----------
    wall_s : float
        Wall time of one run (s); the worker is killed past it.
    max_steps : int
        ``MaxSteps`` of every run (step attempts).
    max_rows : int
        ``MaxRows`` of every run (solver output rows).
    workers : int
        Worker processes (simulations at the same time).
    queue : int
        Requests that may wait for a worker; more are refused (503).
    """

    wall_s: float = 10.0
    max_steps: int = 200_000
    max_rows: int = 400_000
    workers: int = 2
    queue: int = 64

    def __post_init__(self):
        for name in ("wall_s", "max_steps", "max_rows", "workers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(_("Budget: `{name}` must be a number > 0, got {got!r}")
                                 .format(name=name, got=value))
        if isinstance(self.queue, bool) or not isinstance(self.queue, int) or self.queue < 0:
            raise ValueError(_("Budget: `queue` must be an integer >= 0, got {got!r}")
                             .format(got=self.queue))


class BudgetExceeded(Exception):
    """A run passed its budget; ``kind`` is ``"time"``, ``"steps"`` or ``"rows"``."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


class ServerBusy(Exception):
    """Every worker is busy and the queue is full."""


class WorkerError(Exception):
    """A worker process ended without an answer (killed by the system, out of memory)."""


def serve_worker(conn) -> None:
    """A worker's loop: ``(function, argument)`` in, ``("ok", value)`` or ``("raise", exc)`` out.

    Run by ``python -m dynalab.lab.worker FD`` on its end of the pool's socketpair.

    Parameters
    ----------
    conn : multiprocessing.connection.Connection
        The worker's end; ``None`` or end of file stops the loop.
    """
    import dynalab.lab.jobs  # noqa: F401  (the imports of every job, before "ready")
    import dynalab.simulate  # noqa: F401

    conn.send("ready")
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        function, argument = message
        try:
            reply = ("ok", function(argument))
        except Exception as exc:  # sent back to the server, which answers the client
            reply = ("raise", exc)
        try:
            conn.send(reply)
        except Exception as exc:  # an unpicklable exception: its text only
            conn.send(("raise", RuntimeError(f"{type(exc).__name__}: {exc}")))


class _Worker:
    """One process (``python -m dynalab.lab.worker FD``) and its socket.

    A plain subprocess, not `multiprocessing`'s spawn: the parent's main script
    is not run again in the child (a script without ``if __name__ == "__main__"``
    would start servers recursively).
    """

    def __init__(self):
        import dynalab

        ours, theirs = socket.socketpair()
        env = dict(os.environ)
        root = os.path.dirname(os.path.dirname(os.path.abspath(dynalab.__file__)))
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "dynalab.lab.worker", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), env=env, stdin=subprocess.DEVNULL)
        theirs.close()
        self.conn = Connection(ours.detach())
        self.ready = False

    def call(self, message, wall_s: float):
        if not self.ready:
            if not self.conn.poll(START_TIMEOUT) or self.conn.recv() != "ready":
                raise WorkerError(_("a lab worker did not start"))
            self.ready = True
        self.conn.send(message)
        if not self.conn.poll(wall_s):
            raise TimeoutError
        return self.conn.recv()

    def kill(self) -> None:
        try:
            self.process.kill()
            self.process.wait(5.0)
        except (OSError, subprocess.TimeoutExpired):
            pass
        self.conn.close()

    def alive(self) -> bool:
        return self.process.poll() is None


class WorkerPool:
    """At most ``budget.workers`` processes running jobs, ``budget.queue`` jobs waiting.

    Parameters
    ----------
    budget : Budget
    """

    def __init__(self, budget: Budget):
        self.budget = budget
        self._idle: queue.LifoQueue = queue.LifoQueue()
        self._slots = threading.BoundedSemaphore(budget.workers)
        self._lock = threading.Lock()
        self._pending = 0  # jobs submitted and not finished (running + waiting)
        self._all: list[_Worker] = []
        self._threads = ThreadPoolExecutor(max_workers=budget.workers + budget.queue,
                                           thread_name_prefix="dynalab-lab")

    def start(self) -> None:
        """Start the worker processes now (else on first use)."""
        with self._lock:
            while len(self._all) < self.budget.workers:
                worker = _Worker()
                self._all.append(worker)
                self._idle.put(worker)

    def _take(self) -> _Worker:
        try:
            worker = self._idle.get_nowait()
        except queue.Empty:
            worker = None
        if worker is None or not worker.alive():
            worker = _Worker()
            with self._lock:
                self._all.append(worker)
        return worker

    def _retire(self, worker: _Worker) -> None:
        worker.kill()
        with self._lock:
            if worker in self._all:
                self._all.remove(worker)

    def _run_blocking(self, function, argument):
        with self._slots:
            worker = self._take()
            try:
                reply = worker.call((function, argument), self.budget.wall_s)
            except TimeoutError:
                self._retire(worker)
                raise BudgetExceeded("time", _(
                    "the run was stopped: wall-time budget of {seconds:g} s reached (shorten "
                    "tspan, loosen RelTol/AbsTol or raise MaxStep)")
                    .format(seconds=self.budget.wall_s)) from None
            except (EOFError, OSError, WorkerError) as exc:
                self._retire(worker)
                raise WorkerError(_("the simulation's worker process ended without an "
                                    "answer (out of memory?): {kind}")
                                  .format(kind=type(exc).__name__)) from None
            except BaseException:
                self._retire(worker)
                raise
            self._idle.put(worker)
        kind, value = reply
        if kind == "raise":
            raise value
        return value

    async def run(self, function, argument):
        """Run ``function(argument)`` in a worker process; its value or its exception.

        Raises
        ------
        ServerBusy
            The pool and its queue are full.
        BudgetExceeded
            The run passed ``budget.wall_s`` (kind ``"time"``); its worker was killed.
        WorkerError
            The worker died.
        """
        import asyncio

        with self._lock:
            if self._pending >= self.budget.workers + self.budget.queue:
                raise ServerBusy(_("the lab is busy: every worker is running and the queue "
                                   "is full; try again in a moment"))
            self._pending += 1
        try:
            loop = asyncio.get_running_loop()
            # in the caller's context: its messages in the request's language
            context = contextvars.copy_context()
            return await loop.run_in_executor(self._threads, context.run, self._run_blocking,
                                              function, argument)
        finally:
            with self._lock:
                self._pending -= 1

    def close(self) -> None:
        """Stop every worker process (a later job starts a new one)."""
        with self._lock:
            workers, self._all = list(self._all), []
        for worker in workers:
            worker.kill()
        while True:
            try:
                self._idle.get_nowait()
            except queue.Empty:
                break
