"""Sampling and grids for sweeps (issue 18, slice 1): dist.*, grid, sweep(n=, seed=).

The references are independent of dynalab: the closed forms of each distribution
(:class:`statistics.NormalDist` for the normal quantiles), NumPy's own generator seeded as
``docs/ensembles-design.md`` states, ``np.meshgrid(indexing="ij")``, and a sweep given the
drawn values as plain arrays.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import FrozenInstanceError
from statistics import NormalDist

import numpy as np
import pytest

import dynalab
from dynalab import dist, grid, sweep
from dynalab.ensembles.sampling import BLOCK
from dynalab.i18n import language
from dynalab.models import Scara

N = 100_000
PROBS = (0.05, 0.25, 0.5, 0.75, 0.95)
Z = 5.0  # tolerances: 5 standard errors (a false failure has probability ~6e-7 per check)
U_SCARA = [3.0, 2.0, 0.0, 30.0]


def _se_quantile(p, density):
    """Standard error of the sample p-quantile: sqrt(p (1 - p) / n) / f(x_p)."""
    return math.sqrt(p * (1 - p) / N) / density


def test_normal_mean_std_and_quantiles_match_the_closed_forms():
    mean, std = 2.0, 3.0
    x = dist.normal(mean, std).sample(7, "params.m1", 0, N)
    # standard errors: of the mean std/sqrt(n); of the sample std about std/sqrt(2 n)
    assert abs(x.mean() - mean) < Z * std / math.sqrt(N)
    assert abs(x.std(ddof=1) - std) < Z * std / math.sqrt(2 * N)
    ref = NormalDist(mean, std)
    for p in PROBS:
        q = ref.inv_cdf(p)
        assert abs(np.quantile(x, p) - q) < Z * _se_quantile(p, ref.pdf(q)), p


def test_uniform_mean_std_and_quantiles_match_the_closed_forms():
    low, high = -1.0, 3.0
    x = dist.uniform(low, high).sample(7, "params.b1", 0, N)
    assert x.min() >= low and x.max() < high
    std = (high - low) / math.sqrt(12)
    assert abs(x.mean() - (low + high) / 2) < Z * std / math.sqrt(N)
    # var of the sample variance (mu4 - sigma^4) / n, mu4 = (b - a)^4 / 80; delta method
    se_std = math.sqrt(((high - low) ** 4 / 80 - std ** 4) / N) / (2 * std)
    assert abs(x.std(ddof=1) - std) < Z * se_std
    for p in PROBS:
        assert abs(np.quantile(x, p) - (low + p * (high - low))) \
            < Z * _se_quantile(p, 1 / (high - low)), p


def test_lognormal_mean_log_std_and_quantiles_match_the_closed_forms():
    mu, sigma = 0.3, 0.5
    x = dist.lognormal(mu, sigma).sample(7, "x0[1]", 0, N)
    assert x.min() > 0
    mean = math.exp(mu + sigma ** 2 / 2)
    sd = math.sqrt((math.exp(sigma ** 2) - 1) * math.exp(2 * mu + sigma ** 2))
    assert abs(x.mean() - mean) < Z * sd / math.sqrt(N)
    assert abs(np.log(x).std(ddof=1) - sigma) < Z * sigma / math.sqrt(2 * N)
    z = NormalDist()
    for p in PROBS:
        q = math.exp(mu + sigma * z.inv_cdf(p))
        density = z.pdf(z.inv_cdf(p)) / (q * sigma)
        assert abs(np.quantile(x, p) - q) < Z * _se_quantile(p, density), p


def test_draws_are_the_designs_streams():
    """Variant i: element i % 1024 of block i // 1024 of the stream seeded by
    SeedSequence(seed, spawn_key=(crc32(name), block)), built here with NumPy alone."""
    got = dist.normal(15.0, 0.5).sample(1, "params.m1", 0, 3000)
    key = zlib.crc32(b"params.m1")
    want = np.concatenate([
        15.0 + 0.5 * np.random.Generator(np.random.PCG64(
            np.random.SeedSequence(1, spawn_key=(key, b)))).standard_normal(BLOCK)
        for b in range(3)])[:3000]
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("d", [dist.normal(0, 1), dist.uniform(0, 1), dist.lognormal(0, 1)])
def test_slices_with_random_boundaries_equal_the_full_draw(d):
    total = 5 * BLOCK + 37
    full = d.sample(11, "u[0]", 0, total)
    rng = np.random.default_rng(5)
    for _ in range(5):
        cuts = np.sort(rng.integers(0, total, size=6))
        edges = [0, *cuts.tolist(), total]
        parts = [d.sample(11, "u[0]", a, b) for a, b in zip(edges[:-1], edges[1:])]
        np.testing.assert_array_equal(np.concatenate(parts), full)
        a, b = sorted(rng.integers(0, total, size=2).tolist())
        np.testing.assert_array_equal(d.sample(11, "u[0]", a, b), full[a:b])


def test_same_seed_same_draws_other_seed_or_name_different():
    d = dist.uniform(0, 1)
    first = d.sample(3, "params.m1", 0, 100)
    np.testing.assert_array_equal(d.sample(3, "params.m1", 0, 100), first)
    assert not np.any(d.sample(4, "params.m1", 0, 100) == first)
    assert not np.any(d.sample(3, "params.m2", 0, 100) == first)


def test_a_second_random_parameter_does_not_change_the_first():
    one = sweep(Scara(), (0, 0.01), u=U_SCARA, n=30, seed=9,
                params={"m1": dist.normal(15, 0.5)})
    two = sweep(Scara(), (0, 0.01), u=U_SCARA, n=30, seed=9,
                params={"m2": dist.uniform(11, 13), "m1": dist.normal(15, 0.5)})
    np.testing.assert_array_equal(two.samples["params.m1"], one.samples["params.m1"])
    assert set(two.samples) == {"params.m1", "params.m2"}


def test_grid_is_meshgrid_ij_flattened():
    a, b, c = np.linspace(10, 20, 5), [0.4, 0.5], [1.0, 2.0, 3.0]
    g = grid(m1=a, b1=b, l1=c)
    mesh = np.meshgrid(a, b, c, indexing="ij")
    assert list(g) == ["m1", "b1", "l1"]
    for name, m in zip(g, mesh):
        assert g[name].shape == (5 * 2 * 3,) and g[name].dtype == float
        np.testing.assert_array_equal(g[name], m.ravel())
    assert g["m1"][0] == g["m1"][5] and g["l1"][0] != g["l1"][1]  # first slowest


def test_grid_composes_with_sweep_params():
    g = grid(m1=[10.0, 20.0], m2=[11.0, 12.0, 13.0])
    res = sweep(Scara(), (0, 0.01), u=U_SCARA, params=g)
    assert len(res) == 6 and res.samples == {} and res.seed is None
    np.testing.assert_array_equal(res.params["m2"], g["m2"])


def test_sweep_with_a_distribution_equals_the_sweep_of_the_drawn_array_bit_for_bit():
    random = sweep(Scara(), (0, 1), u=U_SCARA, n=50, seed=1,
                   params={"m1": dist.normal(15.0, 0.5)})
    drawn = random.samples["params.m1"]
    np.testing.assert_array_equal(drawn, dist.normal(15.0, 0.5).sample(1, "params.m1", 0, 50))
    plain = sweep(Scara(), (0, 1), u=U_SCARA, params={"m1": drawn.copy()})
    assert random.seed == 1 and random.vectorised and plain.vectorised
    np.testing.assert_array_equal(random.params["m1"], drawn)
    for i in range(50):
        assert random[i].stats == plain[i].stats, i
        np.testing.assert_array_equal(random[i].t, plain[i].t, err_msg=f"variant {i}")
        np.testing.assert_array_equal(random[i].x, plain[i].x, err_msg=f"variant {i}")


def test_x0_and_u_entries_may_be_distributions():
    res = sweep(Scara(), (0, 0.01), x0=[0, dist.uniform(0.1, 0.3), 0, 0, 0, 0, 0, 0],
                u=[dist.normal(3.0, 0.1), 2.0, 0.0, 30.0], n=20, seed=2)
    assert set(res.samples) == {"x0[1]", "u[0]"}
    np.testing.assert_array_equal(res.x0[:, 1], res.samples["x0[1]"])
    np.testing.assert_array_equal(res.x0[:, 0], np.zeros(20))
    np.testing.assert_array_equal(res.u[:, 0], res.samples["u[0]"])
    np.testing.assert_array_equal(res.u[:, 3], np.full(20, 30.0))
    np.testing.assert_array_equal(res[4].x[0], res.x0[4])
    assert res.x0.shape == (20, 8)


def test_seed_none_is_recorded_and_reproduces_the_run():
    kwargs = dict(u=U_SCARA, n=10, params={"m1": dist.lognormal(math.log(15), 0.05)})
    first = sweep(Scara(), (0, 0.5), **kwargs)
    assert isinstance(first.seed, int) and first.seed >= 0
    again = sweep(Scara(), (0, 0.5), seed=first.seed, **kwargs)
    np.testing.assert_array_equal(again.samples["params.m1"], first.samples["params.m1"])
    np.testing.assert_array_equal(again.final_states(), first.final_states())
    other = sweep(Scara(), (0, 0.5), **kwargs)
    assert other.seed != first.seed


def test_n_alone_repeats_the_shared_variant():
    res = sweep(Scara(), (0, 0.01), u=U_SCARA, n=3)
    assert len(res) == 3 and res.seed is None


def test_distributions_are_frozen_and_their_repr_reads_back():
    for d in (dist.normal(0.2866, 0.02), dist.uniform(0, 1e-3), dist.lognormal(-1.5, 0.1)):
        assert eval(repr(d), {"dist": dist}) == d
        with pytest.raises(FrozenInstanceError):
            d.std = 1.0
    assert repr(dist.normal(1, 2)) == "dist.normal(mean=1.0, std=2.0)"


BAD = [
    (lambda: dist.normal(0, -1), ValueError, "std"),
    (lambda: dist.normal(float("nan"), 1), ValueError, "mean"),
    (lambda: dist.normal("1", 1), TypeError, "mean"),
    (lambda: dist.normal(0, float("inf")), ValueError, "std"),
    (lambda: dist.uniform(1, 1), ValueError, "high"),
    (lambda: dist.uniform(0, None), TypeError, "high"),
    (lambda: dist.lognormal(0, -0.1), ValueError, "sigma"),
    (lambda: dist.lognormal(True, 0.1), TypeError, "mu"),
    (lambda: dist.normal(0, 1).sample(-1, "x0[0]", 0, 3), ValueError, "seed"),
    (lambda: dist.normal(0, 1).sample(1, "x0[0]", 5, 3), ValueError, "stop"),
    (lambda: dist.normal(0, 1).sample(1, "x0[0]", -2, 3), ValueError, "start"),
    (lambda: dist.normal(0, 1).sample(1, 7, 0, 3), TypeError, "name"),
    (lambda: grid(), ValueError, "grid"),
    (lambda: grid(m1=[]), ValueError, "m1"),
    (lambda: grid(m1=[1, float("nan")]), ValueError, "m1"),
    (lambda: grid(m1=[[1, 2]]), ValueError, "m1"),
    (lambda: grid(m1="abc"), ValueError, "m1"),
    (lambda: grid(m1=5.0), ValueError, "m1"),
    (lambda: grid(m1=["a", "b"]), TypeError, "m1"),
    (lambda: sweep(Scara(), (0, 1), params={"m1": dist.normal(15, 1)}), ValueError, "n="),
    (lambda: sweep(Scara(), (0, 1), params={"m1": np.ones(4) * 15}, n=5), ValueError,
     "n makes 5 variants but another argument makes 4"),
    (lambda: sweep(Scara(), (0, 1), n=0), ValueError, "n must"),
    (lambda: sweep(Scara(), (0, 1), n=2.5), ValueError, "n must"),
    (lambda: sweep(Scara(), (0, 1), n=True), ValueError, "n must"),
    (lambda: sweep(Scara(), (0, 1), n=3, seed=-1), ValueError, "seed"),
    (lambda: sweep(Scara(), (0, 1), n=3, seed="one"), TypeError, "seed"),
    (lambda: sweep(Scara(), (0, 1), n=3, params={"mass": dist.normal(1, 0.1)}), TypeError,
     "'mass'"),
    # a sampled value outside the parameter's domain (a negative mass): the variant named
    (lambda: sweep(Scara(), (0, 1), n=50, seed=1, params={"m1": dist.normal(0.1, 1.0)}),
     ValueError, "variant "),
]


@pytest.mark.parametrize("call, error, named", BAD, ids=[str(k) for k in range(len(BAD))])
def test_bad_input_is_one_line_naming_the_argument(call, error, named):
    with pytest.raises(error) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and named in message, message


def test_a_sampled_value_outside_the_domain_names_variant_parameter_and_value():
    with pytest.raises(ValueError) as info:
        sweep(Scara(), (0, 1), n=50, seed=1, params={"m1": dist.normal(0.1, 1.0)})
    values = dist.normal(0.1, 1.0).sample(1, "params.m1", 0, 50)
    i = int(np.argmax(values <= 0))
    assert str(info.value).startswith(
        f"variant {i}: the sampled value of params['m1'] is outside its domain: "
        f"m1 must be positive, got {float(values[i])!r}")


@pytest.mark.parametrize("domain", ["real", "positive", "nonnegative"])
def test_the_array_domain_check_accepts_what_the_one_value_check_accepts(domain):
    # Parameter.valid (a sweep's sampled values at once) against Parameter.check (one value)
    p = dynalab.models.Parameter("m", 1.0, "kg", "mass", domain=domain)
    values = np.array([-np.inf, -1.0, -5e-324, -0.0, 0.0, 5e-324, 1.0, 1e308, np.inf, np.nan])
    expected = [p.check(float(v))[1] is None for v in values]
    assert p.valid(values).tolist() == expected
    assert sum(expected) == {"real": 7, "positive": 3, "nonnegative": 5}[domain]  # by hand


def test_messages_are_spanish_under_language_es_and_english_without():
    with pytest.raises(ValueError, match=r"^dist\.normal: std must be >= 0, got -1\.0$"):
        dist.normal(0, -1)
    with language("es"), pytest.raises(ValueError) as info:
        dist.normal(0, -1)
    assert str(info.value) == "dist.normal: std debe ser >= 0; se recibió -1.0"
    with language("es"), pytest.raises(ValueError) as info:
        sweep(Scara(), (0, 1), params={"m1": dist.normal(15, 1)})
    assert str(info.value).startswith("una distribución requiere n=")
    with pytest.raises(ValueError) as info:
        sweep(Scara(), (0, 1), params={"m1": dist.normal(15, 1)}, lang="es")
    assert "número de variantes" in str(info.value)


def test_dynalab_exposes_dist_and_grid_lazily():
    assert dynalab.dist is dist and dynalab.grid is grid
    assert "dist" in dynalab.__all__ and "grid" in dynalab.__all__


def test_a_single_state_or_input_may_be_one_distribution():
    from dynalab.ensembles.sampling import split_random
    x0, u, params, randoms = split_random(dist.normal(0, 1), dist.uniform(0, 1), None)
    assert x0 == [0.0] and u == [0.0] and [r[0] for r in randoms] == ["x0[0]", "u[0]"]


def test_the_docstring_examples_of_sampling_run():
    import doctest
    from dynalab.ensembles import sampling

    result = doctest.testmod(sampling, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 1 and result.failed == 0
