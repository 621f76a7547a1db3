"""A vectorised sweep equals each variant's own single run bit for bit, on every platform.

Issue 20: on aarch64 the stage sums of the vectorised loop (einsum) fused each
multiply-add, which the single runs (Python floats) round twice; the tests of the sweep
did not see it, as they ran at most 24 variants (all of them in the scalar tail of
``batch.py``) or compared to a tolerance. Here each model kind runs more variants than
``SCALAR_TAIL``, and also with the tail switched off (the whole run vectorised).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import dynalab
from dynalab import batch
from dynalab.solvers import libm_arrays, vectorised
from dynalab.models import Scara
from dynalab.symbolic import load_model
from helpers import derived_double_pendulum, derived_scara

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "models"
B = 40  # more than vectorised.SCALAR_TAIL: the vectorised loop takes steps


def _torques(base, spread):
    return np.asarray(base) + np.outer(np.linspace(-1, 1, B), spread)


def _cases():
    """name -> (model factory, tspan, sweep keyword arguments, single-run arguments of i)."""
    u_scara = _torques([3.0, 2.0, 0.0, 30.0], [1.0, 0.5, 0.2, 5.0])
    masses = np.linspace(0.3, 2.0, B)
    forces = np.linspace(-2.0, 2.0, B)[:, None]
    x0_pend = np.column_stack([np.linspace(0.2, 3.0, B), np.zeros(B)])
    return {
        "builtin-scara": (Scara, (0, 10), {"u": u_scara},
                          lambda m, i: dict(model=m, u=u_scara[i])),
        "lagrangian-scara": (derived_scara, (0, 10), {"u": u_scara},
                             lambda m, i: dict(model=m, u=u_scara[i])),
        "lagrangian-double-pendulum": (
            derived_double_pendulum, (0, 5), {"x0": [1.0, -0.5, 0.0, 0.0], "params": {"m2": masses}},
            lambda m, i: dict(model=m.with_params(m2=masses[i]), x0=[1.0, -0.5, 0.0, 0.0])),
        "toml-spring-pendulum": (
            lambda: load_model(EXAMPLES / "spring_pendulum.toml"), (0, 5), {"u": forces},
            lambda m, i: dict(model=m, u=forces[i])),
        "toml-damped-pendulum": (
            lambda: load_model(EXAMPLES / "damped_pendulum.toml"), (0, 10), {"x0": x0_pend},
            lambda m, i: dict(model=m, x0=x0_pend[i])),
    }


CASES = _cases()


@pytest.mark.parametrize("tail", [vectorised.SCALAR_TAIL, 0], ids=["with-scalar-tail", "all-vectorised"])
@pytest.mark.parametrize("name", CASES)
def test_sweep_equals_single_runs_bit_for_bit(name, tail):
    _check_sweep(name, tail)


@pytest.mark.parametrize("block", [1, 7, 16])
@pytest.mark.parametrize("name", ["builtin-scara", "toml-damped-pendulum"])
def test_variants_that_come_in_as_others_finish_equal_single_runs(name, block, monkeypatch):
    """At most `block` variants in the loop's arrays; the others come in as variants
    finish (with different step counts each, so they come in mid-run of the others)."""
    monkeypatch.setattr(vectorised, "BLOCK", block)
    _check_sweep(name, 0)
    _check_sweep(name, vectorised.SCALAR_TAIL)


def test_sweep_with_multiply_add_stage_sums_equals_single_runs():
    """The stage sums aarch64 takes (multiply, then add), checked on every platform."""
    _check_sweep("lagrangian-scara", 0, stage_sums="multiply-add")


@pytest.mark.parametrize("solver, tspan, opts", [
    ("ode45", (0, 10), {"NormControl": "on"}),
    ("ode23", (0, 10), {}),
    ("ode45", np.linspace(0, 10, 21), {"RelTol": 1e-7, "AbsTol": 1e-9}),
], ids=["normcontrol", "ode23", "explicit-times-tolerances"])
def test_sweep_options_equal_single_runs_bit_for_bit(solver, tspan, opts):
    """NormControl (its sums of squares), ode23's tableau, output times: all vectorised."""
    model = derived_scara()
    u = _torques([3.0, 2.0, 0.0, 30.0], [1.0, 0.5, 0.2, 5.0])
    options = dynalab.odeset(**opts)
    result = dynalab.sweep(model, tspan, u=u, solver=solver, options=options, scalar_tail=0)
    assert result.vectorised
    for i in (0, 17, 39):
        single = dynalab.simulate(model, tspan, u=u[i], solver=solver, options=options)
        assert result[i].stats == single.stats
        np.testing.assert_array_equal(result[i].t, single.t)
        np.testing.assert_array_equal(result[i].x, single.x)


@pytest.mark.parametrize("tail", [vectorised.SCALAR_TAIL, 0], ids=["with-scalar-tail", "all-vectorised"])
@pytest.mark.parametrize("name", ["builtin-scara", "toml-damped-pendulum"])
@pytest.mark.filterwarnings("ignore:.*(stopped|failed):dynalab.solvers.step_control.SolverWarning")
@pytest.mark.parametrize("block", [vectorised.BLOCK, 7])
def test_final_output_equals_each_single_runs_end_bit_for_bit(name, tail, block, monkeypatch):
    """output="final" keeps no steps (only each variant's end): its end times and states
    are each variant's own run's last row, also where MaxSteps stops some runs early."""
    monkeypatch.setattr(vectorised, "BLOCK", block)
    factory, tspan, kwargs, single_args = CASES[name]
    model = factory()
    full = dynalab.sweep(model, tspan, **kwargs, scalar_tail=tail)
    # a MaxSteps between the fewest and the most steps any variant takes: some stop early
    steps = sorted(full[i].stats.nsteps + full[i].stats.nfailed for i in range(B))
    options = dynalab.odeset(MaxSteps=steps[B // 2])
    ends = dynalab.sweep(model, tspan, **kwargs, scalar_tail=tail, options=options,
                         output="final", chunk=B // 2)
    stopped = 0
    for i in range(B):
        args = single_args(model, i)
        single = dynalab.simulate(args.pop("model"), tspan, options=options, **args)
        stopped += not single.success
        assert ends.success[i] == single.success, (name, i)
        assert ends.t_final[i] == single.t[-1], (name, i)
        np.testing.assert_array_equal(ends.x_final[i], single.x[-1], err_msg=f"{name} {i}")
    assert 0 < stopped < B


def _check_sweep(name, tail, stage_sums="auto"):
    factory, tspan, kwargs, single_args = CASES[name]
    model = factory()
    assert model.has_kernel
    result = dynalab.sweep(model, tspan, **kwargs, scalar_tail=tail, stage_sums=stage_sums)
    assert result.vectorised and len(result) == B
    for i in (0, 7, 17, 26, 39):
        args = single_args(model, i)
        single = dynalab.simulate(args.pop("model"), tspan, **args)
        run = result[i]
        assert run.stats == single.stats, (name, i)
        np.testing.assert_array_equal(run.t, single.t, err_msg=f"{name} variant {i}")
        np.testing.assert_array_equal(run.x, single.x, err_msg=f"{name} variant {i}")


def _scalar_sum(x, products):
    acc = products[0]
    for p in products[1:]:
        acc = acc + p
    return x + acc


def test_einsum_probe_matches_this_platform():
    """The probe says what einsum does here (x86-64 builds: separate roundings; NumPy's
    aarch64 wheels: fused), and the sweep sums its stages the other way where it fuses."""
    a, b = 1.0 + 2.0 ** -52, 1.0 - 2.0 ** -52
    fused = np.einsum("jk,jnk->nk", np.array([[1.0] * 9, [a] * 9]),
                      np.array([[[-1.0] * 9], [[b] * 9]]))
    assert libm_arrays.einsum_rounds_each_product() == (not np.any(fused))


@pytest.fixture(params=["as-probed", "multiply-add"])
def stage_sums(request):
    """The stage sums as this platform's probe chooses them, and the other way forced
    (einsum where it fuses: the multiply-and-add path is what aarch64 runs): the
    ``multiply_add`` argument of ``combine``."""
    return request.param == "multiply-add"


@pytest.mark.parametrize("k", [1, 2, 3, 7, 8, 33, 1000])
def test_stage_sum_rounds_each_product(k, stage_sums):
    """``libm_arrays.combine`` rounds each product, then each sum, as Python floats do.

    -1*1 + a*b with a = 1 + 2^-52, b = 1 - 2^-52: a*b = 1 - 2^-104 rounds to 1, so the
    sum is 0; a fused multiply-add keeps the product exact and gives -2^-104.
    """
    a, b = 1.0 + 2.0 ** -52, 1.0 - 2.0 ** -52
    n = 3
    coefs = np.array([np.full(k, 1.0), np.full(k, a), np.full(k, 0.5)])
    K = np.array([np.full((n, k), -1.0), np.full((n, k), b), np.full((n, k), 0.0)])
    for count in (2, 3):
        got = libm_arrays.combine(np.zeros((n, k)), K, coefs[:count], count,
                                  multiply_add=stage_sums)
        expected = _scalar_sum(0.0, [-1.0 * 1.0, b * a, 0.0 * 0.5][:count])
        assert expected == 0.0 and math.copysign(1.0, expected) == 1.0
        np.testing.assert_array_equal(got, np.full((n, k), expected))
    # random operands, every count of stages the loop uses
    rng = np.random.default_rng(k)
    for count in range(1, 8):
        coefs = rng.uniform(-1, 1, (count, k)) * 0.05
        K = rng.uniform(-30, 30, (count, n, k))
        x = rng.uniform(-3, 3, (n, k))
        got = libm_arrays.combine(x, K, coefs, count, multiply_add=stage_sums)
        want = [[_scalar_sum(x[m, j], [K[i, m, j] * coefs[i, j] for i in range(count)])
                 for j in range(k)] for m in range(n)]
        np.testing.assert_array_equal(got, want)
