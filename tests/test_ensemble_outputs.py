"""Chunked sweeps and their outputs (issue 18, slice 2): ``sweep(chunk=, output=)``.

The reference is the unchunked ``output="full"`` sweep (itself tested against
``simulate`` variant by variant in test_sweep*.py): chunking must not change a bit.
"""

from __future__ import annotations

import dataclasses
import pickle
import warnings

import numpy as np
import pytest

import dynalab
from dynalab import dist
from dynalab.ensembles import EnsembleFinal, EnsembleValues, run_chunk
from dynalab.ensembles.chunks import chunk_bounds
from dynalab.i18n import language
from dynalab.models import Scara
from dynalab.solvers.step_control import SolverWarning
from helpers import caught_chunk_spec

N = 23
U0 = [3.0, 2.0, 0.0, 30.0]
SAMPLED = {"m1": dist.normal(15.0, 0.5), "B1": dist.uniform(0.0, 0.2)}
CHUNKS = [1, 4, 5, N, 100]  # 5 does not divide 23


def _sweep(**kw):
    kw.setdefault("params", SAMPLED)
    return dynalab.sweep(Scara(), (0, 0.5), u=[dist.normal(3.0, 0.2), 2.0, 0.0, 30.0],
                         x0=[dist.uniform(-0.1, 0.1), 0, 0, 0, 0, 0, 0, 0],
                         n=N, seed=11, **kw)


@pytest.fixture(scope="module")
def full():
    return _sweep()


def _max_th1(res):
    return np.abs(res.x[:, 0]).max()


@pytest.mark.parametrize("chunk", CHUNKS)
def test_chunked_full_equals_unchunked_bit_for_bit(full, chunk):
    batch = _sweep(chunk=chunk)
    assert len(batch) == N and batch.seed == full.seed == 11
    for name in full.samples:
        np.testing.assert_array_equal(batch.samples[name], full.samples[name])
    for name in full.params:
        np.testing.assert_array_equal(batch.params[name], full.params[name])
    np.testing.assert_array_equal(batch.x0, full.x0)
    np.testing.assert_array_equal(batch.u, full.u)
    np.testing.assert_array_equal(batch.final_states(), full.final_states())
    np.testing.assert_array_equal(batch.success, full.success)
    for i in range(N):
        assert np.array_equal(batch[i].t, full[i].t) and np.array_equal(batch[i].x, full[i].x)
        assert batch[i].stats == full[i].stats


def test_chunked_full_one_by_one_equals_unchunked():
    """A shared signal u(t) runs the variants one by one: chunked the same."""
    kw = dict(u=lambda t: [np.sin(t), 2.0, 0.0, 30.0], n=7, seed=3,
              params={"m1": dist.normal(15.0, 0.5)})
    a = dynalab.sweep(Scara(), (0, 0.3), **kw)
    b = dynalab.sweep(Scara(), (0, 0.3), chunk=3, **kw)
    assert not b.vectorised
    for i in range(7):
        assert np.array_equal(a[i].x, b[i].x) and np.array_equal(a[i].t, b[i].t)


@pytest.mark.parametrize("chunk", [None, *CHUNKS])
def test_final_equals_the_full_sweeps_last_rows(full, chunk):
    res = _sweep(chunk=chunk, output="final")
    assert isinstance(res, EnsembleFinal) and len(res) == N
    assert res.x_final.shape == (N, 8) and res.t_final.shape == (N,)
    np.testing.assert_array_equal(res.x_final, np.array([full[i].x[-1] for i in range(N)]))
    np.testing.assert_array_equal(res.t_final, np.array([full[i].t[-1] for i in range(N)]))
    assert res.success.dtype == bool and res.success.all()
    assert list(res.messages) == [""] * N
    assert res.seed == 11
    np.testing.assert_array_equal(res.samples["params.m1"], full.samples["params.m1"])
    np.testing.assert_array_equal(res.params["B1"], full.params["B1"])


@pytest.mark.parametrize("chunk", [None, 1, 5])
def test_callable_equals_the_same_from_the_full_sweep(full, chunk):
    res = _sweep(chunk=chunk, output=_max_th1)
    assert isinstance(res, EnsembleValues) and res.values.shape == (N,)
    np.testing.assert_array_equal(res.values, [_max_th1(full[i]) for i in range(N)])
    pair = _sweep(chunk=chunk, output=lambda r: (r.x[-1, 1], r.t[-1]))
    assert pair.values.shape == (N, 2)
    np.testing.assert_array_equal(pair.values[:, 0], [full[i].x[-1, 1] for i in range(N)])


def test_default_chunk_size_for_final():
    assert chunk_bounds(10_000, None, "final") == [(0, 4096), (4096, 8192), (8192, 10_000)]
    assert chunk_bounds(10_000, None, "full") == [(0, 10_000)]
    assert chunk_bounds(7, 3, "final") == [(0, 3), (3, 6), (6, 7)]


def test_the_chunk_task_is_pure(full):
    """run_chunk(spec, start, stop) of any slice gives those variants' rows; its arguments
    other than the model pickle (the model: see the xfail below)."""
    res = _sweep(output="final", chunk=N)
    spec = _spec_of_final()
    pickle.dumps(dataclasses.replace(spec, model=None))
    part = run_chunk(spec, 5, 9)
    np.testing.assert_array_equal(part["x_final"], res.x_final[5:9])
    np.testing.assert_array_equal(part["t_final"], res.t_final[5:9])
    assert part["start"] == 5 and part["stop"] == 9


def test_the_whole_chunk_spec_pickles():
    spec = pickle.loads(pickle.dumps(_spec_of_final()))
    assert len(run_chunk(spec, 0, 2)["success"]) == 2


def _spec_of_final():
    """The ChunkSpec the sweep builds for _sweep(output="final"), caught at run_chunks."""
    return caught_chunk_spec(lambda: _sweep(output="final"))


def _read_csv(path):
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.mark.parametrize("lang", ["en", "es"])
def test_csv_reads_back_equal_with_a_decimal_point(tmp_path, lang):
    with language(lang):
        res = _sweep(output="final", chunk=5)
        path = tmp_path / "final.csv"
        res.to_csv(path)
    header, data = _read_csv(path)
    state_names = Scara().state_names
    assert header == ["index", "m1", "B1", "x0[0]", "u[0]", *state_names, "t_final",
                      "success"]
    assert data.shape == (N, len(header))
    np.testing.assert_array_equal(data[:, 0], np.arange(N))
    np.testing.assert_array_equal(data[:, 1], res.params["m1"])
    np.testing.assert_array_equal(data[:, 2], res.params["B1"])
    # the sampled initial angle and torque: the seed's own streams, drawn here again
    np.testing.assert_array_equal(data[:, 3], dist.uniform(-0.1, 0.1).sample(11, "x0[0]", 0, N))
    np.testing.assert_array_equal(data[:, 4], dist.normal(3.0, 0.2).sample(11, "u[0]", 0, N))
    np.testing.assert_array_equal(data[:, 5:13], res.x_final)
    np.testing.assert_array_equal(data[:, 13], res.t_final)
    np.testing.assert_array_equal(data[:, 14], res.success)
    text = path.read_text(encoding="utf-8")
    assert "." in text.splitlines()[1] and ";" not in text


def test_values_csv(tmp_path):
    res = _sweep(output=lambda r: (r.x[-1, 0], r.t[-1]))
    res.to_csv(tmp_path / "v.csv")
    header, data = _read_csv(tmp_path / "v.csv")
    assert header == ["index", "m1", "B1", "x0[0]", "u[0]", "value0", "value1", "success"]
    np.testing.assert_array_equal(data[:, 5:7], res.values)


def _torques():
    # variant 3 takes many more steps than the others (a large torque)
    return np.column_stack([[1.0, 2.0, 3.0, 400.0, 5.0], np.full(5, 2.0), np.zeros(5),
                            np.full(5, 30.0)])


@pytest.mark.parametrize("output", ["final", _max_th1])
def test_a_failing_run_is_reported_not_fatal(output):
    with pytest.warns(SolverWarning, match="1 variant of 5 failed"):
        res = dynalab.sweep(Scara(), (0, 1), u=_torques(), output=output, max_steps=40,
                            chunk=2)
    assert res.success.tolist() == [True, True, True, False, True]
    assert res.messages[3].startswith("variant 3: ") and "MaxSteps" in res.messages[3]
    assert all(m == "" for k, m in enumerate(res.messages) if k != 3)
    if output == "final":
        assert res.t_final[3] < 1.0 and res.t_final[0] == 1.0
    else:
        assert np.isnan(res.values[3]) and np.isfinite(res.values[[0, 1, 2, 4]]).all()


def _negative_masses(**kw):
    return dynalab.sweep(Scara(), (0, 0.2), u=U0, n=30, seed=1,
                         params={"m1": dist.normal(0.5, 1.0)}, **kw)


def test_an_out_of_domain_sampled_mass_fails_only_its_variant():
    with pytest.warns(SolverWarning):
        res = _negative_masses(output="final", chunk=7)
    drawn = res.samples["params.m1"]
    bad = drawn <= 0
    assert bad.any() and not bad.all()
    np.testing.assert_array_equal(res.success, ~bad)
    first = int(np.flatnonzero(bad)[0])
    assert res.messages[first].startswith(f"variant {first}: the sampled value of "
                                          "params['m1'] is outside its domain")
    assert np.isnan(res.x_final[bad]).all() and np.isfinite(res.x_final[~bad]).all()
    # the others equal their runs in a sweep of the good masses alone
    good = dynalab.sweep(Scara(), (0, 0.2), u=U0, params={"m1": drawn[~bad]})
    np.testing.assert_array_equal(res.x_final[~bad], good.final_states())


@pytest.mark.parametrize("chunk", [None, 7])
def test_an_out_of_domain_mass_in_a_full_sweep_raises_one_line(chunk):
    with pytest.raises(ValueError, match=r"^variant \d+: the sampled value of params\['m1'\]"):
        _negative_masses(chunk=chunk)


def test_a_raising_or_misshapen_callable_fails_its_variant_only():
    def f(res):
        if res.model.params["m1"] < 15.0:
            raise RuntimeError("too light\nsecond line")
        return res.x[-1, 0]
    with pytest.warns(SolverWarning):
        res = _sweep(output=f, chunk=4)
    light = res.params["m1"] < 15.0
    assert light.any() and not light.all()
    np.testing.assert_array_equal(res.success, ~light)
    i = int(np.flatnonzero(light)[0])
    assert res.messages[i] == f"variant {i}: the output function raised RuntimeError: too light"
    with pytest.warns(SolverWarning):
        res = _sweep(output=lambda r: np.zeros(2) if r.model.params["m1"] < 15 else 1.0)
    assert res.values.shape == (N,) or res.values.shape == (N, 2)
    assert not res.success.all() and "returned" in next(m for m in res.messages if m)


@pytest.mark.parametrize("chunk", [0, -3, 2.5, True, "4"])
def test_bad_chunk_is_one_line_naming_it(chunk):
    with pytest.raises(ValueError, match=r"^chunk must be an integer >= 1") as info:
        _sweep(chunk=chunk)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("output", ["summaries", "Final", 3, None])
def test_bad_output_is_one_line_naming_it(output):
    with pytest.raises(ValueError, match=r"^output must be \"full\", \"final\" or a function"):
        _sweep(output=output)


def test_spanish_messages():
    with language("es"):
        with pytest.raises(ValueError, match=r"^chunk debe ser un entero >= 1"):
            _sweep(chunk=0)
        with pytest.raises(ValueError, match=r"^output debe ser"):
            _sweep(output="summaries")
        with pytest.warns(SolverWarning, match="barrido: falló 1 variante de 5"):
            res = dynalab.sweep(Scara(), (0, 1), u=_torques(), output="final", max_steps=40)
        with pytest.warns(SolverWarning):
            neg = _negative_masses(output="final")
    assert res.messages[3].startswith("variante 3: ")
    assert next(m for m in neg.messages if m).startswith("variante ")
    assert "fuera de su dominio" in next(m for m in neg.messages if m)
    with pytest.warns(SolverWarning, match="1 variant of 5 failed"):
        dynalab.sweep(Scara(), (0, 1), u=_torques(), output="final", max_steps=40, lang="en")
    with pytest.warns(SolverWarning, match="fallaron 2 variantes de 5"):
        dynalab.sweep(Scara(), (0, 1), u=_torques(), output=_raise_twice, lang="es")


def _raise_twice(res):
    if res.u[0, 0] > 3.5:
        raise ValueError("no")
    return 0.0


def test_the_callables_own_warnings_go_through():
    def f(res):
        warnings.warn("mine", RuntimeWarning)
        return 0.0
    with pytest.warns(RuntimeWarning, match="mine"):
        res = dynalab.sweep(Scara(), (0, 0.1), u=U0, n=3, seed=0,
                            params={"m1": dist.normal(15.0, 0.1)}, output=f)
    assert res.success.all()


def test_a_spec_of_a_million_variants_pickles_in_a_few_kilobytes():
    """Values shared by all variants travel as one row (what a Dask worker receives)."""
    spec = _spec_of_final()
    big = dataclasses.replace(spec, X0=np.broadcast_to(spec.X0[0], (10 ** 6, spec.X0.shape[1])),
                              U=np.broadcast_to(spec.U[0], (10 ** 6, spec.U.shape[1])),
                              P={name: np.broadcast_to(arr[0], (10 ** 6,))
                                 for name, arr in spec.P.items()})
    data = pickle.dumps(big)
    assert len(data) < 20_000
    back = pickle.loads(data)
    assert back.size == 10 ** 6
    np.testing.assert_array_equal(back.X0[123_456], spec.X0[0])
    np.testing.assert_array_equal(back.U[-1], spec.U[0])


@pytest.mark.parametrize("chunk", [1, 3, 4, N])
def test_a_variant_returning_another_length_fails_alone(full, chunk):
    """The first variant's shape rules (a scalar here): variants 5 and 9 return 2 numbers and
    fail with that message, whatever the chunking; the others keep their value."""
    odd = {5, 9}

    def f(res):
        i = int(np.flatnonzero(full.final_states()[:, 0] == res.x[-1, 0])[0])
        return [res.x[-1, 0], 1.0] if i in odd else res.x[-1, 0]
    with pytest.warns(SolverWarning, match="2 variants of"):
        got = _sweep(output=f, chunk=chunk)
    expected = full.final_states()[:, 0].copy()
    expected[sorted(odd)] = np.nan
    np.testing.assert_array_equal(got.values, expected)
    assert [i for i in range(N) if not got.success[i]] == sorted(odd)
    for i in odd:
        assert got.messages[i] == (f"variant {i}: the output function returned 2 values, "
                                   "the other variants 1")
