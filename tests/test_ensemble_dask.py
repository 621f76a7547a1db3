"""Sweeps on a Dask cluster (issue 18, ``sweep(client=)``): the same numbers as here.

The reference is the local sweep (``dynalab.sweep`` without ``client``, unchunked
"full", itself tested against ``simulate`` variant by variant in test_sweep*.py): a
cluster must not change a bit. One ``LocalCluster`` (2 worker processes, one thread each,
no dashboard) serves the module; the tests that need distributed are skipped without it,
and fail instead with ``DYNALAB_REQUIRE_DASK=1`` (CI).
"""

from __future__ import annotations

import os
import socket
import sys

import numpy as np
import pytest

import dynalab
from dynalab.solvers.step_control import SolverWarning
from dynalab import dist
from dynalab.ensembles import distributed as ens_distributed
from dynalab.ensembles.chunks import PILOT, chunk_bounds, guided_bounds
from dynalab.i18n import language
from dynalab.models import Scara

from helpers import EXAMPLES, derived_double_pendulum, require_distributed

N = 40
U_SCARA = [dist.normal(3.0, 0.2), 2.0, 0.0, 30.0]
SAMPLED = {"m1": dist.normal(15.0, 1.5), "B1": dist.uniform(0.4, 0.6)}
TSPAN = (0, 0.3)


def _local_cluster(distributed, workers):
    # loopback only, and no fixed port (8787 may be another test process's)
    return distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                    host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                    scheduler_kwargs={"dashboard": False})


@pytest.fixture(scope="module")
def client():
    distributed = require_distributed()
    with _local_cluster(distributed, 2) as cluster, distributed.Client(cluster) as c:
        yield c


def _scara(**kw):
    kw.setdefault("params", SAMPLED)
    kw.setdefault("n", N)
    return dynalab.sweep(Scara(), TSPAN, u=U_SCARA, seed=5, **kw)


@pytest.fixture(scope="module")
def scara_full():
    return _scara()


def _max_th1(res):
    return float(np.abs(res.x[:, 0]).max())


def _assert_runs_equal(got, ref):
    assert len(got) == len(ref)
    np.testing.assert_array_equal(got.success, ref.success)
    for i in range(len(ref)):
        assert np.array_equal(got[i].t, ref[i].t) and np.array_equal(got[i].x, ref[i].x), i
        assert got[i].stats == ref[i].stats


def _assert_final_equal(got, ref):
    """An EnsembleFinal against the local "full" sweep's last rows, bit for bit."""
    np.testing.assert_array_equal(got.x_final, ref.final_states())
    np.testing.assert_array_equal(got.t_final, [ref[i].t[-1] for i in range(len(ref))])
    np.testing.assert_array_equal(got.success, ref.success)
    for name in ref.samples:
        np.testing.assert_array_equal(got.samples[name], ref.samples[name])


# ------------------------------------------------------------------ equal to the local sweep


def test_scara_final_equals_local_bit_for_bit(client, scara_full):
    _assert_final_equal(_scara(output="final", chunk=7, client=client), scara_full)


def test_scara_callable_equals_local(client, scara_full):
    got = _scara(output=_max_th1, chunk=6, client=client)
    np.testing.assert_array_equal(got.values, [_max_th1(scara_full[i]) for i in range(N)])
    assert got.success.all()


def test_scara_lambda_and_closure_travel(client, scara_full):
    scale = 2.5  # a closure's cell goes by cloudpickle with the function
    got = _scara(output=lambda r: (scale * r.x[-1, 0], r.t[-1]), chunk=9, client=client)
    np.testing.assert_array_equal(got.values[:, 0], scale * scara_full.final_states()[:, 0])
    np.testing.assert_array_equal(got.values[:, 1], np.full(N, TSPAN[1], dtype=float))


def test_full_is_chunked_on_a_cluster_and_equal(client):
    # 600 variants: 3 chunks of at least 256 (by hand: 256, 256, 88), not one big task
    n = 600
    assert chunk_bounds(n, None, "full", distributed=True) == [(0, 256), (256, 512), (512, n)]
    assert chunk_bounds(n, None, "full") == [(0, n)]
    ref = _scara(n=n)
    _assert_runs_equal(_scara(n=n, client=client), ref)


def test_chunks_sized_from_the_pilot_by_hand():
    # 0.01 s a variant, 2 workers: at most 100 variants (1 s), at least 10 (0.1 s), each
    # a quarter of those left: ceil(100/4) = 25, ceil(75/4) = 19, 14, 11, then 10, 10 and
    # the last 11 (10 would leave 1, below the floor)
    assert guided_bounds(0, 100, 0.01, 2, keeps_steps=False) == [
        (0, 25), (25, 44), (44, 58), (58, 69), (69, 79), (79, 89), (89, 100)]
    # 1000 of them: the cap while a quarter is more (seven of 100, down to 400 left), then
    # ceil(300/4) = 75, 57, 42, 32, 24, 18, 13, 10, 10 and the last 19
    sizes = [stop - start for start, stop in guided_bounds(0, 1000, 0.01, 2, keeps_steps=False)]
    assert sizes == [100] * 7 + [75, 57, 42, 32, 24, 18, 13, 10, 10, 19]
    # outputs that keep every step: 4096 variants at most, whatever the time
    assert guided_bounds(0, 20_000, 1e-6, 1, keeps_steps=True)[0] == (0, 4096)
    # a slow model (1 s a variant): one variant a chunk; a sweep too small to split: one
    assert guided_bounds(512, 515, 1.0, 4, keeps_steps=False) == [(512, 513), (513, 514),
                                                                  (514, 515)]
    assert guided_bounds(512, 1212, 13e-6, 2, keeps_steps=False) == [(512, 1212)]


@pytest.mark.parametrize("output", ["final", "callable", "summary"])
def test_pilot_sized_chunks_equal_the_local_sweep(client, output, capsys):
    # chunk=None on a cluster: for "final" and callables PILOT variants run here and the
    # rest in chunks sized from them; a summary keeps its fixed chunks (its sums depend on
    # the chunks in the last bits), so it equals the local chunk=None sweep bit for bit
    n = PILOT + 700
    out = _max_th1 if output == "callable" else output
    local = _scara(n=n, output=out, chunk=n if output != "summary" else None)
    there = _scara(n=n, output=out, client=client, progress=True)
    assert f"{n}/{n}" in capsys.readouterr().err  # the pilot's variants counted too
    if output == "final":
        np.testing.assert_array_equal(there.x_final, local.x_final)
        np.testing.assert_array_equal(there.t_final, local.t_final)
    elif output == "callable":
        np.testing.assert_array_equal(there.values, local.values)
    else:
        np.testing.assert_array_equal(there.mean, local.mean)
        np.testing.assert_array_equal(there.std, local.std)
        np.testing.assert_array_equal(there.quantiles, local.quantiles)
        assert there.count.tolist() == local.count.tolist()
    if output != "summary":
        np.testing.assert_array_equal(there.success, local.success)


def test_lagrangian_model_on_workers(client):
    model = derived_double_pendulum()
    params = {"m1": dist.normal(1.3, 0.1), "l2": dist.uniform(0.7, 0.9)}
    kw = dict(x0=[0.5, -0.3, 0.0, 0.0], params=params, n=12, seed=3)
    ref = dynalab.sweep(model, (0, 0.5), **kw)
    _assert_final_equal(dynalab.sweep(model, (0, 0.5), output="final", chunk=5,
                                      client=client, **kw), ref)
    _assert_runs_equal(dynalab.sweep(model, (0, 0.5), chunk=4, client=client, **kw), ref)


def test_model_file_model_on_workers(client):
    from dynalab.symbolic import load_model

    model = load_model(EXAMPLES / "damped_pendulum.toml", m=1.2)
    kw = dict(params={"b": dist.uniform(0.1, 0.3)}, n=10, seed=8)
    ref = dynalab.sweep(model, (0, 1), **kw)
    got = dynalab.sweep(model, (0, 1), chunk=3, client=client, **kw)
    _assert_runs_equal(got, ref)
    # the override m=1.2 travelled with the model: the default mass gives other numbers
    default = dynalab.sweep(load_model(EXAMPLES / "damped_pendulum.toml"), (0, 1), **kw)
    assert not np.array_equal(default[0].x, got[0].x)


def test_client_local_starts_and_closes_its_cluster(scara_full):
    require_distributed()
    _assert_final_equal(_scara(output="final", chunk=10, client="local"), scara_full)


def _worker_settings():
    import dask

    return {"profiler": dask.config.get("distributed.worker.profile.enabled"),
            "trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
            "omp": os.environ.get("OMP_NUM_THREADS")}


def test_local_cluster_runs_without_what_only_a_dashboard_needs(scara_full):
    # client="local" starts this cluster: no profiler in the workers, no malloc trim
    # threshold set by Dask (unless this process has one), no work stealing, the event
    # loop checked every 0.5 s; BLAS still one thread per worker
    distributed = require_distributed()
    with ens_distributed.local_cluster(2) as cluster, distributed.Client(cluster) as c:
        settings = c.run(_worker_settings)
        assert len(settings) == 2
        for got in settings.values():
            assert got == {"profiler": False, "omp": "1",
                           "trim": os.environ.get("MALLOC_TRIM_THRESHOLD_")}
        assert "stealing" not in cluster.scheduler.extensions
        assert cluster.scheduler.io_loop is not None
        assert {w.address.split("://")[1].split(":")[0]
                for w in cluster.workers.values()} == {"127.0.0.1"}
        _assert_final_equal(_scara(output="final", chunk=10, client=c), scara_full)


# ------------------------------------------------------------ reproducible, robust, reported


def test_seeds_reproducible_across_chunks_and_workers(client, scara_full):
    distributed = require_distributed()
    with _local_cluster(distributed, 1) as one, distributed.Client(one) as alone:
        for workers in (client, alone):
            for chunk in (3, 8, None):
                _assert_final_equal(_scara(output="final", chunk=chunk, client=workers),
                                    scara_full)


def _killing_output(marker):
    """A callable output whose first call anywhere kills its own worker process."""

    def f(res):
        if not os.path.exists(marker):
            with open(marker, "w", encoding="utf-8"):
                pass
            os._exit(13)  # the worker dies mid-chunk, as a Pi unplugged
        return _max_th1(res)

    return f


def test_worker_killed_mid_sweep_result_complete_and_equal(client, scara_full, tmp_path):
    marker = str(tmp_path / "killed")
    got = _scara(output=_killing_output(marker), chunk=4, client=client)
    assert os.path.exists(marker)  # a worker did die
    np.testing.assert_array_equal(got.values, [_max_th1(scara_full[i]) for i in range(N)])
    assert got.success.all()
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it, for the next tests


def test_failing_variants_reported_not_fatal(client):
    # m1 ~ normal(15, 20): some masses <= 0, each its variant's failure (by its own draw)
    params = {"m1": dist.normal(15.0, 20.0)}
    with pytest.warns(SolverWarning, match=r"variants of 40 failed"):
        got = _scara(params=params, output="final", chunk=6, client=client)
    bad = got.samples["params.m1"] <= 0
    assert bad.any() and not bad.all()
    np.testing.assert_array_equal(got.success, ~bad)
    assert all("m1" in got.messages[i] for i in np.flatnonzero(bad))
    assert np.isnan(got.x_final[bad]).all()
    with pytest.warns(SolverWarning):
        here = _scara(params=params, output="final", chunk=6)  # the local chunked sweep
    np.testing.assert_array_equal(got.x_final, here.x_final)
    assert list(got.messages) == list(here.messages)
    for i in np.flatnonzero(~bad)[:3]:  # and each as its own run (to round-off)
        alone = dynalab.simulate(Scara(m1=float(got.samples["params.m1"][i])), TSPAN,
                                 u=[float(got.samples["u[0]"][i]), 2.0, 0.0, 30.0])
        np.testing.assert_allclose(got.x_final[i], alone.x[-1], rtol=1e-12, atol=1e-12)


def test_callable_raising_marks_its_variants_failed(client, scara_full):
    threshold = np.median([_max_th1(scara_full[i]) for i in range(N)])

    def picky(res):
        value = _max_th1(res)
        if value > threshold:
            raise ArithmeticError("too far")
        return value

    with pytest.warns(SolverWarning, match=r"variants of 40 failed"):
        got = _scara(output=picky, chunk=5, client=client)
    ref = np.array([_max_th1(scara_full[i]) for i in range(N)])
    np.testing.assert_array_equal(got.success, ref <= threshold)
    np.testing.assert_array_equal(got.values[ref <= threshold], ref[ref <= threshold])
    assert all("too far" in got.messages[i] for i in np.flatnonzero(ref > threshold))


def test_full_with_invalid_draw_gives_the_local_line(client):
    params = {"m1": dist.normal(15.0, 20.0)}
    with pytest.raises(ValueError) as here:
        _scara(params=params)
    with pytest.raises(ValueError) as there:
        _scara(params=params, client=client)
    assert str(there.value) == str(here.value) and "\n" not in str(there.value)


def test_progress_bar_counts_every_variant(client, capsys):
    _scara(output="final", chunk=7, client=client, progress=True)
    err = capsys.readouterr().err
    assert f"{N}/{N}" in err  # tqdm's "40/40" or the plain line's


# ---------------------------------------------------------------------------- bad client


@pytest.mark.parametrize("bad, kind", [(42, TypeError), (["local"], TypeError),
                                       ("localhost", ValueError), ("tcp://a b:1", ValueError)])
def test_bad_client_one_line(bad, kind):
    with pytest.raises(kind, match="^client must be") as err:
        _scara(output="final", client=bad)
    assert "\n" not in str(err.value)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_address_where_nothing_listens_one_line(monkeypatch):
    require_distributed()
    monkeypatch.setattr(ens_distributed, "CONNECT_TIMEOUT", 1.0)
    address = f"tcp://127.0.0.1:{_free_port()}"
    with pytest.raises(OSError, match="no Dask scheduler answered") as err:
        _scara(output="final", client=address)
    assert address in str(err.value) and "\n" not in str(err.value)


def test_without_dask_the_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(ImportError, match=r'pip install "dynalab\[cluster\]"') as err:
        _scara(output="final", client="local")
    assert "\n" not in str(err.value)
    with pytest.raises(TypeError, match="^client must be"):  # still named, not a hint
        _scara(output="final", client=3.5)
    assert _scara(output="final").success.all()  # and the rest works


def test_bad_client_in_spanish():
    with language("es"), pytest.raises(ValueError) as err:
        _scara(output="final", client="localhost")
    assert "client" in str(err.value) and "se recibió" in str(err.value)


# ------------------------------------------------- models made at run time cross processes


@pytest.mark.parametrize("which", ["lagrangian", "damped_pendulum.toml", "predator_prey.toml"])
def test_generated_models_pickle_into_a_fresh_interpreter(which, tmp_path):
    """Pickled as Dask sends it (cloudpickle), read by a new Python (what a worker process
    is): the model is made again from its definition and runs the same steps."""
    import subprocess

    require_distributed()
    import cloudpickle  # distributed's own dependency

    from dynalab.symbolic import load_model

    model = derived_double_pendulum() if which == "lagrangian" else \
        load_model(EXAMPLES / which)
    model = model.with_params(**{model.parameters[0].name: 1.25})
    path = tmp_path / "model.pkl"
    path.write_bytes(cloudpickle.dumps(model))
    ref = dynalab.simulate(model, (0, 0.5))
    code = ("import pickle, sys, numpy as np, dynalab\n"
            "m = pickle.load(open(sys.argv[1], 'rb'))\n"
            "r = dynalab.simulate(m, (0, 0.5))\n"
            "np.save(sys.argv[2], r.x)\n")
    out = tmp_path / "x.npy"
    subprocess.run([sys.executable, "-c", code, str(path), str(out)], check=True,
                   env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    np.testing.assert_array_equal(np.load(out), ref.x)


# ------------------------------------------------------------------------------- progress


@pytest.mark.parametrize("tqdm_installed", [True, False])
def test_progress_here_with_and_without_tqdm(monkeypatch, capsys, tqdm_installed):
    if tqdm_installed:
        pytest.importorskip("tqdm")
    else:
        monkeypatch.setitem(sys.modules, "tqdm", None)  # import tqdm fails: the plain line
    _scara(n=9, output="final", chunk=4, progress=True)
    err = capsys.readouterr().err
    assert "sweep: 9/9 variants done" in err
    assert ("variant/s" in err) is tqdm_installed  # tqdm's speed, in variants


def test_progress_in_spanish(capsys):
    with language("es"):
        _scara(n=5, output="final", progress=True)
    assert "barrido: 5/5 variantes terminadas" in capsys.readouterr().err


def _always_killing(res):
    os._exit(14)  # every worker that runs it dies: not the variant's fault


def test_chunk_that_keeps_failing_stops_with_one_line():
    distributed = require_distributed()
    import dask

    # the scheduler gives up on a task after one death (the default is 3)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            _local_cluster(distributed, 1) as one, distributed.Client(one) as alone:
        with pytest.raises(RuntimeError, match=r"^chunk of variants \[0, 8\) failed on the "
                                               r"cluster: ") as err:
            _scara(n=8, output=_always_killing, chunk=8, client=alone)
    assert "\n" not in str(err.value)


# ------------------------------------------------------------------ summaries on the cluster


def test_summary_on_the_cluster_equals_numpy_on_the_full_set(client):
    """The issue's test: a summary made by 2 workers, its quantiles equal NumPy's on the full
    set (exact: N <= capacity) and every number equal to the same chunks folded here."""
    from dynalab.ensembles import Summary

    times = np.linspace(0.0, 0.3, 7)
    out = Summary(times=times, quantiles=(0.05, 0.5, 0.95))
    got = _scara(output=out, chunk=6, client=client)
    here = _scara(output=out, chunk=6)
    for name in ("mean", "std", "min", "max", "quantiles", "count"):
        np.testing.assert_array_equal(getattr(got, name), getattr(here, name))
    full = dynalab.sweep(Scara(), times, u=U_SCARA, seed=5, params=SAMPLED, n=N)
    X = np.stack([full[i].x for i in range(N)])            # (N, T, n): the full set
    assert got.exact
    np.testing.assert_array_equal(got.quantiles,
                                  np.quantile(X, [0.05, 0.5, 0.95], axis=0, method="linear"))
    np.testing.assert_allclose(got.mean, X.mean(axis=0), rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(got.min, X.min(axis=0))
