"""A sweep's chunks on a Dask cluster: ``sweep(..., client=)``.

``client`` is ``"local"`` (a ``distributed.LocalCluster`` on this machine, one
single-threaded worker process per core this process may use, no dashboard; started and
closed by the call), a ``distributed.Client`` (used as it is, not closed) or a scheduler's
address ``"tcp://HOST:PORT"`` (connected within :data:`CONNECT_TIMEOUT` seconds, closed
at the end). The chunk spec is sent once, as a task whose result each worker fetches
(made again if its worker dies, unlike scattered data); each chunk is a task
``run_chunk(spec, start, stop)`` (``pure=False``, :data:`RETRIES` retries) and the parts
are folded as they complete (the fold keeps variant order, so the result does not depend
on the order). A worker that dies has its tasks run again by Dask; a variant that fails
for its own reason is marked failed by its chunk.

Needs ``pip install "dynalab[cluster]"`` (dask[distributed], tqdm); Debian 12's
python3-distributed 2022.12 works (only ``Client.submit``, ``Client.map``, ``as_completed`` and
``LocalCluster`` are used).
"""

from __future__ import annotations

import os
import re
import warnings

from ..i18n import _
from .chunks import run_chunk

__all__ = ["CONNECT_TIMEOUT", "LEAN_SETTINGS", "RETRIES", "check_client", "local_cluster",
           "local_workers", "run_on_cluster"]

#: Seconds to wait for a scheduler given by its address before giving up (one line).
CONNECT_TIMEOUT = 10.0
#: Times a chunk that raises (not for a variant's own reason) is run again before the
#: sweep stops. A lost worker's chunks are recomputed by Dask apart from these.
RETRIES = 2

#: Dask settings of the cluster that ``client="local"`` starts (and
#: :func:`local_cluster`): what a sweep's short-lived cluster without a dashboard does
#: not need, measured on 2 cores to take CPU from the chunks. Idle, the scheduler's process
#: and 2 workers used 22 % of a core with Dask's defaults and 6 % with these; in a
#: 10^5-variant sweep, the calling process 0.42-0.48 s of CPU against 0.29 s, and the
#: workers without the trim threshold 1.13-1.16x the CPU of two plain processes against
#: 1.21-1.28x (docs/ensembles-design.md, "Dask's own cost").
LEAN_SETTINGS = {
    # the statistical profiler samples each worker's stack every 10 ms: for the dashboard
    "distributed.worker.profile.enabled": False,
    # the event loop's health check, every 20 ms by default
    "distributed.admin.tick.interval": "500ms",
    # host CPU/memory/disk readings for the dashboard, every 500 ms by default
    "distributed.admin.system-monitor.interval": "2s",
    # chunks are queued on the scheduler and sized by the sweep: nothing to steal
    "distributed.scheduler.work-stealing": False,
    # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, which also fixes glibc's mmap
    # threshold at 128 KiB: the loop's column arrays are then mapped and faulted afresh at
    # every step. The cluster lives for one sweep; its memory goes back when it closes.
    "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1,
                                            "OPENBLAS_NUM_THREADS": 1},
}

# What Dask's comms accept as a scheduler address (the CLI's --client): scheme://host:port.
_ADDRESS = re.compile(r"^(tcp|tls)://[^\s/:]+(:\d+)?$|^(tcp|tls)://\[[0-9a-fA-F:]+\](:\d+)?$")


def _distributed():
    """The distributed package, or ImportError with the install hint (one line)."""
    try:
        import distributed
    except ImportError:
        raise ImportError(_("client= needs Dask's distributed package: pip install "
                            "\"dynalab[cluster]\" (on Debian: apt install "
                            "python3-distributed)")) from None
    return distributed


def check_client(client):
    """``sweep(client=)`` checked before any work: None, "local", an address or a Client.

    Raises
    ------
    ImportError
        ``client`` given and distributed not installed (what to install).
    ValueError, TypeError
        Anything else: one line naming ``client`` and what was expected.
    """
    if client is None:
        return None
    if isinstance(client, str):
        if client == "local" or _ADDRESS.match(client):
            _distributed()
            return client
        raise ValueError(_("client must be \"local\" or a scheduler address "
                           "\"tcp://HOST:PORT\", got {got!r}").format(got=client))
    try:
        import distributed
    except ImportError:  # then it cannot be a Client either
        distributed = None
    if distributed is not None and isinstance(client, distributed.Client):
        return client
    raise TypeError(_("client must be None, \"local\", a distributed.Client or a scheduler "
                      "address \"tcp://HOST:PORT\", got {got}").format(
                          got=type(client).__name__))


def local_workers() -> int:
    """The cores this process may use (``os.sched_getaffinity``): the workers of "local"."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def local_cluster(workers: int | None = None):
    """A ``distributed.LocalCluster`` as ``client="local"`` starts it: ``workers``
    single-threaded worker processes (default :func:`local_workers`) on 127.0.0.1, no
    dashboard, :data:`LEAN_SETTINGS`. Close it (``with``) when done.

    One single-threaded process per core: the loop holds the GIL, threads would not run
    chunks side by side. A benchmark or a session that runs many sweeps keeps one open
    and passes its ``distributed.Client(cluster)`` as ``client=``."""
    distributed = _distributed()
    import dask

    with dask.config.set(LEAN_SETTINGS):  # read as the scheduler, nannies and workers start
        return distributed.LocalCluster(
            n_workers=workers or local_workers(), threads_per_worker=1, processes=True,
            host="127.0.0.1", dashboard_address="127.0.0.1:0",  # any free port
            scheduler_kwargs={"dashboard": False})


class _Connection:
    """The client of ``client`` for the sweep, and what to close afterwards (``with``)."""

    def __init__(self, client):
        self.given, self.cluster, self.client = client, None, None

    def __enter__(self):
        distributed = _distributed()
        given = self.given
        if isinstance(given, distributed.Client):
            self.client = given
        elif given == "local":
            self.cluster = local_cluster()
            self.client = distributed.Client(self.cluster)
        else:
            self.client = _connect(distributed, given)
        return self.client

    def __exit__(self, *exc):
        # Also on an error and on KeyboardInterrupt: what the sweep opened, it closes.
        if self.client is not None and self.client is not self.given:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        return False


def _connect(distributed, address):
    """A Client of the scheduler at ``address``, or OSError in one line."""
    try:
        return distributed.Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise OSError(_("client: no Dask scheduler answered at {address} within {seconds} s "
                        "(is \"dask scheduler\" running there and its port open?): {error}")
                      .format(address=address, seconds=CONNECT_TIMEOUT,
                              error=_first_line(exc))) from None


def _first_line(exc) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _dashboard(client):
    """The dashboard's address of ``client``'s scheduler, or None."""
    try:
        return client.dashboard_link or None
    except Exception:  # an informative extra: never stops the sweep
        return None


def _the_spec(spec):
    return spec


def _send_once(client, spec):
    """``spec`` on the cluster once, as a task of its own (each worker fetches it once).

    Not ``scatter``: scattered data that dies with its worker cannot be made again (Dask
    2022.12 then cancels the chunks that need it); a task's result is recomputed."""
    with warnings.catch_warnings():  # a large grid's spec, sent once on purpose
        large = ".*[Ll]arge object"  # i18n: not translated (Dask's warning, matched)
        warnings.filterwarnings("ignore", message=large, category=UserWarning)
        return client.submit(_the_spec, spec, pure=False)


def run_on_cluster(spec, bounds, client, fold, bar) -> None:
    """Run the chunks ``bounds`` of ``spec`` on ``client``, each part into ``fold`` as it
    completes; ``bar`` advances by each part's variants. ``bounds`` may also be a
    function of the number of workers that returns them (called once connected).

    Raises
    ------
    RuntimeError
        A chunk kept failing (after :data:`RETRIES` retries, or its workers kept dying):
        one line naming the chunk's variants and the reason.
    ValueError
        What the same chunk raises here (a sampled value outside its domain, output "full").
    """
    check_client(client)
    distributed = _distributed()
    with _Connection(client) as dask_client:
        # "local" has no dashboard (its HTTP server answers health checks only)
        link = None if isinstance(client, str) and client == "local" else _dashboard(dask_client)
        if link:
            bar.note(_("Dask dashboard: {link}").format(link=link))
        shared = _send_once(dask_client, spec)  # (on its way while a pilot runs here)
        if callable(bounds):
            bounds = bounds(_worker_count(dask_client))
        done = spec.size - sum(stop - start for start, stop in bounds)  # (a pilot's, here)
        starts = [start for start, _stop in bounds]
        stops = [stop for _start, stop in bounds]
        futures = dask_client.map(run_chunk, [shared] * len(bounds), starts, stops,
                                  pure=False, retries=RETRIES)
        try:
            _gather(distributed, futures, bounds, fold, bar, done)
        except BaseException:
            bar.close()  # the error's line starts on a line of its own
            raise
        finally:
            # what is left of a sweep that stops (an error, Ctrl-C) does not run on
            dask_client.cancel(futures)
            dask_client.cancel([shared])


def _worker_count(client) -> int:
    """The workers the scheduler knows now (at least 1)."""
    try:
        return max(1, len(client.scheduler_info().get("workers", {})))
    except Exception:  # only sizes the chunks: never stops the sweep
        return 1


def _gather(distributed, futures, bounds, fold, bar, done=0) -> None:
    """Each part into ``fold`` as its task completes; a failed task stops the sweep."""
    chunk_of = {future.key: bound for future, bound in zip(futures, bounds)}
    for future in distributed.as_completed(futures):
        start, stop = chunk_of[future.key]
        if future.status != "finished":
            try:
                exc = future.exception()
            except Exception as lost:  # cancelled: its data is gone
                exc = lost
            exc = exc if exc is not None else future.status
            if isinstance(exc, ValueError):
                raise exc  # the chunk's own one line, as the local sweep gives it
            raise RuntimeError(_("chunk of variants [{start}, {stop}) failed on the "
                                 "cluster: {error}").format(start=start, stop=stop,
                                                            error=_first_line(exc))) from None
        fold.add(future.result())
        future.release()  # the part is folded: the worker may forget it
        done += stop - start
        bar.update(done)
