"""``sweep(output="summary")`` (issue 18): statistics on a common time grid, chunk by chunk.

The references are independent of the summary's code: the unchunked ``output="full"``
sweep run with ``tspan=times`` (tested against ``simulate`` in test_sweep*.py), its
states stacked and reduced by NumPy (``np.quantile``, ``np.mean``, ``np.std(ddof=1)``,
``np.min``/``np.max``), and ranks counted in that full set. The mean and std are summed
by Chan's parallel update chunk by chunk, NumPy's by a pairwise sum: they agree to
round-off (1e-13 relative to the largest value), not bit for bit.
"""

from __future__ import annotations

import copy
import csv
import pickle
import random
import warnings

import numpy as np
import pytest

import dynalab
from dynalab import dist
from dynalab.ensembles import EnsembleSummary, Summary, run_chunk
from dynalab.ensembles.chunks import OrderedFold, chunk_bounds
from dynalab.i18n import language
from dynalab.models import MassSpringDamper
from dynalab.solvers.step_control import SolverWarning
from helpers import caught_chunk_spec

TSPAN = (0.0, 1.0)
TIMES = np.linspace(0.0, 1.0, 21)
LEVELS = (0.05, 0.25, 0.5, 0.75, 0.95)
SAMPLED = {"k": dist.normal(20.0, 3.0), "c": dist.uniform(0.5, 1.5)}
X0 = [dist.uniform(0.5, 1.5), 0.0]
N = 150


def _sweep(n=N, tspan=TIMES, **kw):
    kw.setdefault("params", SAMPLED)
    return dynalab.sweep(MassSpringDamper(), tspan, x0=X0, n=n, seed=5, **kw)


def _stacked(full, times=TIMES):
    """The states of every variant at ``times`` (n, T, n_states), from the full sweep."""
    out = []
    for i in range(len(full)):
        res = full[i]
        assert np.array_equal(res.t, times)
        out.append(res.x)
    return np.stack(out)


@pytest.fixture(scope="module")
def full():
    return _sweep()


@pytest.fixture(scope="module")
def stacked(full):
    return _stacked(full)


def _close(got, want):
    """Within 1e-13 of the largest magnitude (Chan's sums against NumPy's pairwise)."""
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())


def test_explicit_output_times_do_not_change_the_steps():
    """Octave's rule, which the summary relies on: output at given times is interpolated,
    the steps (their number and the final state) are those of the 2-point tspan."""
    model = MassSpringDamper(k=25.0)
    two = dynalab.simulate(model, TSPAN, x0=[1.0, 0.0])
    grid = dynalab.simulate(model, TIMES, x0=[1.0, 0.0])
    assert grid.stats.nsteps == two.stats.nsteps and grid.stats.nfevals == two.stats.nfevals
    np.testing.assert_array_equal(grid.x[-1], two.x[-1])
    a, b = _sweep(n=30, tspan=TSPAN), _sweep(n=30, tspan=TIMES)
    np.testing.assert_array_equal(a.final_states(), b.final_states())
    assert [s.nsteps for s in a.stats] == [s.nsteps for s in b.stats]


@pytest.mark.parametrize("chunk", [None, 1, 7, 64])
def test_exact_summary_equals_numpy_on_the_full_set(stacked, chunk):
    res = _sweep(output=Summary(TIMES, LEVELS), chunk=chunk)
    assert isinstance(res, EnsembleSummary) and res.exact and res.rank_error == 0.0
    assert res.size == N and res.failed == 0 and res.messages == [] and res.seed == 5
    np.testing.assert_array_equal(res.t, TIMES)
    np.testing.assert_array_equal(res.count, np.full(len(TIMES), N))
    np.testing.assert_array_equal(res.quantiles,
                                  np.quantile(stacked, LEVELS, axis=0, method="linear"))
    np.testing.assert_array_equal(res.quantile(0.25), np.quantile(stacked, 0.25, axis=0))
    np.testing.assert_array_equal(res.min, stacked.min(axis=0))
    np.testing.assert_array_equal(res.max, stacked.max(axis=0))
    _close(res.mean, np.mean(stacked, axis=0))
    _close(res.std, np.std(stacked, axis=0, ddof=1))
    assert res.state_names == ["x", "dx"] and res.units == ["m", "m/s"]


def test_beyond_capacity_each_quantile_within_the_stated_rank_error():
    n = 2000
    full = _sweep(n=n)
    X = _stacked(full)
    res = _sweep(n=n, output=Summary(TIMES, LEVELS, capacity=50), chunk=300)
    assert not res.exact and res.rank_error == pytest.approx(2.5 / 50)
    ordered = np.sort(X, axis=0)
    for j, q in enumerate(LEVELS):
        value = res.quantiles[j]
        # the ranks the returned value holds in the full set: [below, below + equal]
        below = (ordered < value).sum(axis=0)
        upto = (ordered <= value).sum(axis=0)
        assert (upto >= 1).all()          # a value of the set, not an interpolation
        target = q * n
        error = np.maximum(0, np.maximum(below - target, target - upto))
        assert error.max() <= res.rank_error * n, (q, error.max())
    np.testing.assert_array_equal(res.min, X.min(axis=0))
    np.testing.assert_array_equal(res.max, X.max(axis=0))
    _close(res.mean, X.mean(axis=0))
    _close(res.std, X.std(axis=0, ddof=1))


def _spec(**kw):
    """The ChunkSpec the sweep builds, caught at run_chunk."""
    return caught_chunk_spec(lambda: _sweep(**kw))


@pytest.mark.parametrize("capacity", [200, 20])
def test_parts_folded_in_any_completion_order_give_the_same_bits(capacity):
    """What a cluster does: the parts arrive in any order, OrderedFold folds them in
    variant order, so the summary is the same bits."""
    spec = _spec(n=120, output=Summary(TIMES, capacity=capacity), chunk=17)
    bounds = chunk_bounds(120, 17, spec.output)
    parts = [run_chunk(spec, a, b) for a, b in bounds]
    results = []
    for order in (list(range(len(parts))), random.Random(3).sample(range(len(parts)),
                                                                   len(parts))):
        fold = OrderedFold(spec, bounds)
        fresh = copy.deepcopy(parts)  # the fold merges into the first part's sketches
        for k in order:
            fold.add(fresh[k])
        results.append(fold.result())
    a, b = results
    assert a.exact == (capacity == 200)
    for name in ("mean", "std", "min", "max", "quantiles", "count"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    direct = _sweep(n=120, output=Summary(TIMES, capacity=capacity), chunk=17)
    np.testing.assert_array_equal(direct.quantiles, a.quantiles)


def test_failing_variants_counted_and_reported_the_others_summarised():
    """A sampled mass below zero (no run) and a stiff spring that hits MaxSteps (a run that
    stops early: its values count at the times it reached)."""
    n = 40
    stiff = np.where(np.arange(n) == 7, 1e6, 20.0)
    kw = dict(params={"m": dist.normal(0.3, 0.2), "k": stiff}, max_steps=600)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverWarning)
        drawn = _sweep(n=n, output=lambda r: 0.0, **kw)  # only for its draws
    masses, x0s = drawn.samples["params.m"], drawn.samples["x0[0]"]
    bad = np.flatnonzero(masses <= 0).tolist()
    assert bad and 7 not in bad
    # the reference: each variant alone (simulate), at the times it reached
    rows, stopped = np.full((n, len(TIMES), 2), np.nan), []
    for i in sorted(set(range(n)) - set(bad)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SolverWarning)
            run = dynalab.simulate(MassSpringDamper(m=masses[i], k=stiff[i]), TIMES,
                                   x0=[x0s[i], 0.0], max_steps=600)
        if not run.success:
            stopped.append(i)
        rows[i, np.isin(TIMES, run.t)] = run.x[np.isin(run.t, TIMES)]
    assert stopped == [7]
    with pytest.warns(SolverWarning) as caught:
        res = _sweep(n=n, output=Summary(TIMES, LEVELS), chunk=9, **kw)
    assert len(caught) == 1
    assert str(caught[0].message).startswith(f"sweep: {res.failed} variants of {n} failed")
    assert res.failed == len(bad) + 1 and res.size == n
    assert [i for i, _msg in res.messages] == sorted(bad + [7])[:10]
    assert "MaxSteps" in dict(res.messages)[7]
    assert "outside its domain" in dict(res.messages)[bad[0]]
    count = (~np.isnan(rows[:, :, 0])).sum(axis=0)
    np.testing.assert_array_equal(res.count, count)
    assert count[0] == n - len(bad) and count[-1] == n - len(bad) - 1
    np.testing.assert_array_equal(res.min, np.nanmin(rows, axis=0))
    np.testing.assert_array_equal(res.max, np.nanmax(rows, axis=0))
    _close(res.mean, np.nanmean(rows, axis=0))
    for t in (0, len(TIMES) - 1):
        values = rows[~np.isnan(rows[:, t, 0]), t]
        np.testing.assert_array_equal(res.quantiles[:, t], np.quantile(values, LEVELS, axis=0))


def test_times_inside_tspan_take_the_runs_rows_there():
    """Times that skip t0 and tf: the runs start at t0 all the same (the reference: the
    full sweep with tspan = [t0, times, tf], its inner rows)."""
    inner = np.linspace(0.1, 0.9, 9)
    full = _sweep(n=20, tspan=np.concatenate([[0.0], inner, [1.0]]))
    X = np.stack([full[i].x[1:-1] for i in range(20)])
    res = _sweep(n=20, tspan=TSPAN, output=Summary(inner), chunk=6)
    np.testing.assert_array_equal(res.t, inner)
    np.testing.assert_array_equal(res.quantiles, np.quantile(X, (0.05, 0.5, 0.95), axis=0))


def test_default_times_from_tspan():
    res = _sweep(n=5, tspan=TSPAN, output="summary")
    np.testing.assert_array_equal(res.t, np.linspace(0.0, 1.0, 101))
    assert res.quantile_levels.tolist() == [0.05, 0.5, 0.95] and res.exact
    listed = _sweep(n=5, tspan=[0.0, 0.25, 0.5, 1.0], output="summary")
    np.testing.assert_array_equal(listed.t, [0.0, 0.25, 0.5, 1.0])
    full = _sweep(n=5, tspan=np.linspace(0.0, 1.0, 101))
    X = np.stack([full[i].x for i in range(5)])
    np.testing.assert_array_equal(res.quantiles, np.quantile(X, (0.05, 0.5, 0.95), axis=0))


def test_a_gridded_sweep_summarised():
    grid = dynalab.grid(k=np.linspace(10.0, 30.0, 6), c=[0.5, 1.0, 2.0])
    full = dynalab.sweep(MassSpringDamper(), TIMES, x0=[1.0, 0.0], params=grid)
    X = _stacked(full)
    res = dynalab.sweep(MassSpringDamper(), TIMES, x0=[1.0, 0.0], params=grid,
                        output="summary", chunk=4)
    assert res.size == 18 and res.seed is None
    np.testing.assert_array_equal(res.quantiles, np.quantile(X, (0.05, 0.5, 0.95), axis=0))
    np.testing.assert_array_equal(res.max, X.max(axis=0))


@pytest.mark.parametrize("kw, message", [
    (dict(times=[0.0, 0.5, 0.5]), r"^times must be a non-empty 1-D sequence of increasing "),
    (dict(times="abc"), r"^times must be a non-empty 1-D"),
    (dict(times=[0.0, np.nan]), r"^times must be a non-empty 1-D"),
    (dict(quantiles=[0.5, 1.2]), r"^quantiles must be levels in \[0, 1\], got \[0.5, 1.2\]$"),
    (dict(quantiles=[0.9, 0.1]), r"^quantiles must be a non-empty 1-D sequence of increasing"),
    (dict(quantiles=[]), r"^quantiles must be a non-empty"),
    (dict(capacity=1), r"^capacity must be an integer >= 2 \(the values kept per time "
                       r"point\), got 1$"),
    (dict(capacity=True), r"^capacity must be an integer >= 2"),
    (dict(capacity=20.0), r"^capacity must be an integer >= 2"),
])
def test_bad_summary_arguments_one_line(kw, message):
    with pytest.raises(ValueError, match=message) as info:
        Summary(**kw)
    assert "\n" not in str(info.value)


def test_bad_times_for_the_tspan_and_bad_outputs():
    with pytest.raises(ValueError, match=r"^times must lie within tspan \[0.0, 1.0\] s, "
                                         r"got 0.5 to 2.0$"):
        _sweep(n=3, tspan=TSPAN, output=Summary([0.5, 2.0]))
    with pytest.raises(ValueError, match=r"^output=\"summary\" needs an increasing tspan"):
        _sweep(n=3, tspan=(1.0, 0.0), output="summary")
    with pytest.raises(ValueError, match=r"^output must be .*\"summary\".*got 'summ'$"):
        _sweep(n=3, output="summ")
    res = _sweep(n=3, output="summary")
    with pytest.raises(ValueError, match=r"^q must be one of the summary's levels 0.05, 0.5, "
                                         r"0.95, got 0.3$"):
        res.quantile(0.3)
    with pytest.raises(ValueError, match=r"^states: 'th' is not a state of "
                                         r"mass_spring_damper; valid: x, dx$"):
        res.plot(states=["th"])


def test_csv_reads_back_equal_and_the_same_in_spanish(tmp_path):
    res = _sweep(n=30, output=Summary(TIMES, (0.025, 0.5, 0.975)), chunk=8)
    paths = []
    for lang in ("en", "es"):
        with language(lang):
            paths.append(tmp_path / f"summary_{lang}.csv")
            res.to_csv(paths[-1])
    assert paths[0].read_bytes() == paths[1].read_bytes()
    with open(paths[0], encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    stats = ["mean", "std", "min", "max", "q2.5", "q50", "q97.5"]
    assert header == ["t", *[f"{s}_{k}" for s in ("x", "dx") for k in stats], "count"]
    data = np.loadtxt(paths[0], delimiter=",", skiprows=1, ndmin=2)
    assert data.shape == (len(TIMES), len(header))
    np.testing.assert_array_equal(data[:, 0], TIMES)
    for k, state in enumerate(("x", "dx")):
        col = 1 + 7 * k
        np.testing.assert_array_equal(data[:, col], res.mean[:, k])
        np.testing.assert_array_equal(data[:, col + 1], res.std[:, k])
        np.testing.assert_array_equal(data[:, col + 2], res.min[:, k])
        np.testing.assert_array_equal(data[:, col + 3], res.max[:, k])
        np.testing.assert_array_equal(data[:, col + 4:col + 7].T, res.quantiles[:, :, k])
    np.testing.assert_array_equal(data[:, -1], res.count)
    assert ";" not in paths[0].read_text(encoding="utf-8")


def _texts(fig):
    axes = fig.axes
    return ([ax.get_ylabel() for ax in axes], [ax.get_xlabel() for ax in axes],
            [t.get_text() for t in axes[0].get_legend().get_texts()], fig._suptitle.get_text())


def test_band_figure_in_english_and_spanish_and_its_vertices_are_the_quantiles(tmp_path):
    res = _sweep(n=30, output=Summary(TIMES, LEVELS), chunk=8)
    fig = res.plot()
    ylabels, xlabels, legend, title = _texts(fig)
    assert ylabels == ["x [m]", "dx [m/s]"] and xlabels == ["", "t [s]"]
    assert legend == ["5-95 % band", "25-75 % band", "median", "mean"]
    assert title == "mass_spring_damper: summary of 30 variants (0 failed)"
    ylabels, xlabels, legend, title = _texts(res.plot(lang="es"))
    assert ylabels == ["x [m]", "dx [m/s]"] and xlabels == ["", "t [s]"]
    assert legend == ["banda 5-95 %", "banda 25-75 %", "mediana", "media"]
    assert title == "mass_spring_damper: resumen de 30 variantes (fallidas: 0)"
    with language("es"):
        spanish = res.plot()
    assert _texts(spanish)[2][0] == "banda 5-95 %"
    for k, ax in enumerate(fig.axes):
        outer, inner = ax.collections[:2]
        for band, (lo, hi) in zip((outer, inner), [(0, 4), (1, 3)]):
            vertices = band.get_paths()[0].vertices
            # fill_between's polygon: the lower curve forward, the upper one back
            for q in (lo, hi):
                curve = np.column_stack([TIMES, res.quantiles[q, :, k]])
                assert all((vertices == point).all(axis=1).any() for point in curve)
        median, mean = ax.lines[:2]
        np.testing.assert_array_equal(median.get_ydata(), res.quantiles[2, :, k])
        np.testing.assert_array_equal(mean.get_ydata(), res.mean[:, k])
        assert mean.get_linestyle() == "--"
    path = res.save_figure(tmp_path / "bands.svg")
    assert path.endswith("bands.svg") and (tmp_path / "bands.svg").stat().st_size > 0


def test_spanish_messages_and_warning():
    with language("es"):
        with pytest.raises(ValueError, match=r"^capacity debe ser un entero >= 2 \(los valores "
                                             r"que se guardan por punto de tiempo\); se "
                                             r"recibió 1$"):
            Summary(capacity=1)
        with pytest.raises(ValueError, match=r"^times debe estar dentro de tspan \[0.0, 1.0\] "
                                             r"s; se recibió de 0.5 a 2.0$"):
            _sweep(n=3, tspan=TSPAN, output=Summary([0.5, 2.0]))
        with pytest.warns(SolverWarning, match=r"^barrido: fallaron \d+ variantes de 40 \(vea "
                                               r"res.failed y res.messages\)$"):
            res = _sweep(n=40, params={"m": dist.normal(0.3, 0.2)}, output="summary")
    assert res.messages[0][1].startswith(f"variante {res.messages[0][0]}: ")


def test_many_failures_keep_ten_messages_and_the_fold_stays_flat_in_n():
    """Half the masses below zero: all counted, the first 10 messages kept; the fold holds
    per-time arrays and sketches only (nothing of size n), for any n."""
    with pytest.warns(SolverWarning):
        res = _sweep(n=60, params={"m": dist.normal(0.0, 1.0)}, output="summary", chunk=7)
    assert res.failed > 10 and len(res.messages) == 10
    assert res.count[0] == 60 - res.failed
    indices = [i for i, _msg in res.messages]
    assert indices == sorted(indices)
    sizes = {}
    for n in (400, 1600):
        spec = _spec(n=n, output=Summary(TIMES, capacity=20), chunk=50)
        bounds = chunk_bounds(n, 50, spec.output)
        fold = OrderedFold(spec, bounds)
        for a, b in bounds:
            part = run_chunk(spec, a, b)
            fold.add(pickle.loads(pickle.dumps(part)))  # what comes back from a worker
        state = fold.fold.acc
        for key in ("count", "mean", "M2", "min", "max"):
            assert state[key].shape[0] == len(TIMES) and state[key].size <= 2 * len(TIMES)
        # per time and state: <= capacity values on each of floor(log2(n / capacity)) + 2
        levels = np.floor(np.log2(n / 20)) + 2
        assert all(s.nbytes <= 20 * levels * 2 * 8 for s in state["sketches"])
        sizes[n] = len(pickle.dumps(state))
        assert fold.result().count[-1] == n
    # 4x the variants: the sketches' levels grow as log2(n / capacity) (a store of the
    # variants would grow 4x); measured 1.46x (NumPy 2.4) and 1.51x (Debian's NumPy 1.24)
    assert sizes[1600] < 2 * sizes[400]
