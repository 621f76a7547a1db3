"""The quantile sketch (issue 18, ``ensembles/quantiles.py``).

References: ``np.quantile`` on the full set (exact while ``count <= capacity``), and the
true ranks of the returned values among all the values (sorted with ``np.sort``) beyond:
within ``EPS * n`` of ``q * n``, ``EPS = 2.5 / capacity`` (the bound the module states).
"""

import pickle

import numpy as np
import pytest

from dynalab.ensembles.quantiles import METHODS, QuantileSketch
from dynalab.i18n import language

CAPACITY = 200
EPS = 2.5 / CAPACITY
Q = np.array([0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99])
T = 3


def _data(kind, n, seed):
    rng = np.random.default_rng(seed)
    if kind == "normal":
        return rng.normal(1.0, 2.0, size=(n, T))
    if kind == "uniform":
        return rng.uniform(-1.0, 3.0, size=(n, T))
    # A bimodal mixture: 30 % near -3, 70 % near 2 (a swing-up that succeeds or not).
    left = rng.random((n, T)) < 0.3
    return np.where(left, rng.normal(-3.0, 0.5, (n, T)), rng.normal(2.0, 1.0, (n, T)))


def _worst_rank_error(values, estimate, q):
    """The largest distance (as a fraction of n) of [#< v, #<= v] from q * n, over cells."""
    ordered = np.sort(values, axis=0)
    n = len(values)
    worst = 0.0
    for cell in range(values.shape[1]):
        lo = np.searchsorted(ordered[:, cell], estimate[:, cell], side="left")
        hi = np.searchsorted(ordered[:, cell], estimate[:, cell], side="right")
        target = q * n
        off = np.where(target < lo, lo - target, np.where(target > hi, target - hi, 0.0))
        worst = max(worst, float(off.max()) / n)
    return worst


def _chunks(values, size):
    return [values[i:i + size] for i in range(0, len(values), size)]


# -- exact up to capacity -------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
def test_exact_up_to_capacity_bit_for_bit_with_numpy(method):
    values = _data("bimodal", CAPACITY, 3)
    sketch = QuantileSketch(T, capacity=CAPACITY)
    for chunk in _chunks(values, 37):
        sketch.add(chunk)
    assert sketch.exact and sketch.count == CAPACITY
    np.testing.assert_array_equal(sketch.quantiles(Q, method=method),
                                  np.quantile(values, Q, axis=0, method=method))


def test_exact_after_merges_and_for_other_shapes():
    values = np.random.default_rng(1).normal(size=(90, 4, 2))
    parts = [QuantileSketch((4, 2), capacity=100).add(c) for c in _chunks(values, 30)]
    merged = parts[2].merge(parts[0]).merge(parts[1])
    assert merged.exact
    np.testing.assert_array_equal(merged.quantiles(Q), np.quantile(values, Q, axis=0))
    assert merged.quantiles(0.5).shape == (4, 2)
    assert merged.quantiles([0.5]).shape == (1, 4, 2)


def test_one_more_value_than_capacity_compacts():
    sketch = QuantileSketch(T, capacity=10).add(np.zeros((11, T)))
    assert not sketch.exact and sketch.count == 11
    np.testing.assert_array_equal(sketch.quantiles([0, 1]), np.zeros((2, T)))


# -- the rank error bound beyond --------------------------------------------------------------

@pytest.mark.parametrize("kind", ["normal", "uniform", "bimodal"])
@pytest.mark.parametrize("n", [10**5, 10**6])
def test_rank_error_within_the_bound_add_only_and_merged(kind, n):
    values = _data(kind, n, seed=n % 97)
    chunks = _chunks(values, 10_000)
    stream = QuantileSketch(T, capacity=CAPACITY, seed=1)
    for chunk in chunks:
        stream.add(chunk)
    assert stream.count == n and not stream.exact
    assert _worst_rank_error(values, stream.quantiles(Q), Q) <= EPS

    # Workers' sketches (each its own seed), merged in two different orders.
    parts = [QuantileSketch(T, capacity=CAPACITY, seed=10 + i).add(c)
             for i, c in enumerate(chunks)]
    forward = QuantileSketch(T, capacity=CAPACITY, seed=2)
    for part in parts:
        forward.merge(part)
    order = np.random.default_rng(4).permutation(len(parts))
    pairwise = [pickle.loads(pickle.dumps(parts[i])) for i in order]
    while len(pairwise) > 1:       # a tree of merges, as a reduction would do
        pairwise = [a.merge(b) for a, b in zip(pairwise[::2], pairwise[1::2])] + (
            pairwise[-1:] if len(pairwise) % 2 else [])
    for merged in (forward, pairwise[0]):
        assert merged.count == n
        assert _worst_rank_error(values, merged.quantiles(Q), Q) <= EPS


@pytest.mark.parametrize("capacity", [16, 1000])
def test_the_bound_scales_with_the_capacity(capacity):
    values = _data("bimodal", 10**5, seed=capacity)
    q = np.linspace(0.01, 0.99, 21)
    parts = [QuantileSketch(T, capacity=capacity, seed=i).add(c)
             for i, c in enumerate(_chunks(values, 3000))]
    merged = parts[-1]
    for part in parts[-2::-1]:
        merged.merge(part)
    assert _worst_rank_error(values, merged.quantiles(q), q) <= 2.5 / capacity


def test_small_chunks_and_memory_flat_in_n():
    values = _data("normal", 10**5, seed=7)
    sketch = QuantileSketch(T, capacity=CAPACITY, seed=3)
    sizes = []
    for chunk in _chunks(values, 64):      # the smallest chunk size of the design
        sketch.add(chunk)
        sizes.append(sketch.nbytes)
    assert _worst_rank_error(values, sketch.quantiles(Q), Q) <= EPS
    levels = int(np.floor(np.log2(10**5 / CAPACITY))) + 2
    assert max(sizes) <= CAPACITY * levels * T * 8


def test_memory_at_a_million_values():
    sketch = QuantileSketch(1, capacity=CAPACITY)
    for chunk in _chunks(np.random.default_rng(0).random((10**6, 1)), 50_000):
        sketch.add(chunk)
    # <= capacity values on each of <= floor(log2(n / capacity)) + 2 levels: 22.4 kB.
    assert sketch.nbytes <= CAPACITY * 14 * 8


# -- reproducible, pickle-able ----------------------------------------------------------------

def test_reproducible_with_the_seed_and_different_with_another():
    values = _data("uniform", 20_000, seed=5)

    def run(seed):
        sketch = QuantileSketch(T, capacity=50, seed=seed)
        for chunk in _chunks(values, 1000):
            sketch.add(chunk)
        return sketch.quantiles(Q)

    np.testing.assert_array_equal(run(8), run(8))
    assert not np.array_equal(run(8), run(9))
    fresh = QuantileSketch(T, seed=None)
    assert isinstance(fresh.seed, int) and fresh.seed >= 0


def test_pickle_round_trip_keeps_values_and_the_generator():
    values = _data("normal", 5000, seed=2)
    sketch = QuantileSketch(T, capacity=64, seed=4).add(values[:3000])
    copy = pickle.loads(pickle.dumps(sketch))
    assert (copy.shape, copy.capacity, copy.seed, copy.count) == (sketch.shape, 64, 4, 3000)
    np.testing.assert_array_equal(copy.quantiles(Q), sketch.quantiles(Q))
    # The same generator state: the same compactions after the round trip.
    np.testing.assert_array_equal(copy.add(values[3000:]).quantiles(Q),
                                  sketch.add(values[3000:]).quantiles(Q))


# -- bad inputs: one line naming the argument ----------------------------------------------------

@pytest.mark.parametrize("call, name", [
    (lambda: QuantileSketch("3"), "shape"),
    (lambda: QuantileSketch((3, -1)), "shape"),
    (lambda: QuantileSketch(3, capacity=1), "capacity"),
    (lambda: QuantileSketch(3, capacity=2.5), "capacity"),
    (lambda: QuantileSketch(3, seed=-1), "seed"),
    (lambda: QuantileSketch(3).add(np.zeros((5, 4))), "values"),
    (lambda: QuantileSketch(3).add(np.zeros(3)), "values"),
    (lambda: QuantileSketch(3).add([["a", "b", "c"]]), "values"),
    (lambda: QuantileSketch(3).add([[0.0, np.nan, 1.0]]), "values"),
    (lambda: QuantileSketch(3).merge(np.zeros(3)), "other"),
    (lambda: QuantileSketch(3).merge(QuantileSketch(4)), "other"),
    (lambda: (lambda s: s.merge(s))(QuantileSketch(3)), "other"),
    (lambda: QuantileSketch(3).merge(QuantileSketch(3, capacity=10)), "other"),
    (lambda: QuantileSketch(3).add(np.ones((2, 3))).quantiles(1.5), "q"),
    (lambda: QuantileSketch(3).add(np.ones((2, 3))).quantiles([[0.5]]), "q"),
    (lambda: QuantileSketch(3).add(np.ones((2, 3))).quantiles("median"), "q"),
    (lambda: QuantileSketch(3).add(np.ones((2, 3))).quantiles(0.5, method="cubic"), "method"),
    (lambda: QuantileSketch(3).quantiles(0.5), "add()"),
])
def test_bad_inputs_raise_one_line_naming_the_argument(call, name):
    with pytest.raises((ValueError, TypeError)) as info:
        call()
    message = str(info.value)
    assert name in message and "\n" not in message


def test_nan_is_refused_and_the_sketch_is_unchanged():
    sketch = QuantileSketch(3).add(np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"values: NaN at index \(1, 2\) \(1 NaN in all\)"):
        sketch.add([[0.0, 1.0, 2.0], [0.0, 1.0, np.nan]])
    assert sketch.count == 2
    sketch.add(np.full((1, 3), np.inf))      # infinite values are accepted
    assert np.array_equal(sketch.quantiles(1.0, method="higher"), np.full(3, np.inf))


# -- Spanish ----------------------------------------------------------------------------------

def test_messages_in_spanish_and_english():
    with pytest.raises(ValueError, match="capacity must be an integer >= 2"):
        QuantileSketch(3, capacity=0)
    with language("es"):
        with pytest.raises(ValueError, match="capacity debe ser un entero >= 2"):
            QuantileSketch(3, capacity=0)
        with pytest.raises(ValueError, match="descarte las variantes fallidas"):
            QuantileSketch(1).add([[np.nan]])
        with pytest.raises(ValueError, match="el estimador de cuantiles aún no tiene muestras"):
            QuantileSketch(1).quantiles(0.5)
