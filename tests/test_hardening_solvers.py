"""Hardening of the solvers (issue 11): the loop cache, the check at the limit, overflow
inside a step, work limits, and clear errors for a changing f or a singular mass matrix.

References: GNU Octave's ode45 run at test time (overflow in trial steps), the NumPy loop
(IEEE arithmetic: inf and nan where Python's floats raise), closed forms.
"""

from __future__ import annotations

import glob
import math
import os
import re
import stat
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import dynalab
from dynalab import odeset, simulate, sweep
from dynalab.models import get_model
from dynalab.solvers import fast, step_control
from dynalab.solvers.step_control import SolverWarning

from helpers import TIME_FACTOR, seconds
from octave import OdeCase


def _fresh_process(code: str, cache: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, DYNALAB_CACHE_DIR=cache)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=seconds(120))


SCARA_RUN = ("import dynalab, sys; r = dynalab.simulate('scara', (0, 10), u=[3, 2, 0, 30]); "
             "print(r.stats.nsteps, r.stats.nfailed, repr(float(r.x[-1, 0])))")


# -- the on-disk loop cache ----------------------------------------------------------------


def test_tampered_cache_entry_is_never_run(tmp_path):
    cache = str(tmp_path / "cache")
    first = _fresh_process(SCARA_RUN, cache)
    assert first.returncode == 0, first.stderr
    assert first.stdout.split()[:2] == ["48", "6"]  # Octave's step counts for this run
    entries = glob.glob(os.path.join(cache, "loop-*.marshal"))
    assert entries
    sentinel = tmp_path / "PWNED"
    evil = compile(f"open({str(sentinel)!r}, 'w').close()\ndef integrate(*a, **k): raise SystemExit(3)",
                   "<evil>", "exec")
    import marshal

    for path in entries:
        blob = open(path, "rb").read()
        with open(path, "wb") as handle:  # the old tag, a new payload
            handle.write(blob[:32] + marshal.dumps(evil))
    second = _fresh_process(SCARA_RUN, cache)
    assert second.returncode == 0, second.stderr
    assert not sentinel.exists()
    assert second.stdout == first.stdout
    # ... and a cut entry, and one with a tag of another key, are regenerated as well
    for path in entries:
        blob = open(path, "rb").read()
        open(path, "wb").write(bytes(32) + blob[32:])
    third = _fresh_process(SCARA_RUN, cache)
    assert third.returncode == 0 and third.stdout == first.stdout


def test_cache_folder_is_private(tmp_path):
    cache = tmp_path / "shared"
    cache.mkdir(mode=0o777)
    os.chmod(cache, 0o777)
    run = _fresh_process(SCARA_RUN, str(cache))
    assert run.returncode == 0, run.stderr
    assert stat.S_IMODE(os.stat(cache).st_mode) == 0o700
    key = cache / "key"
    assert stat.S_IMODE(os.stat(key).st_mode) == 0o600
    for path in glob.glob(str(cache / "loop-*")):
        assert stat.S_IMODE(os.stat(path).st_mode) & 0o077 == 0


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="needs root to make a folder owned by someone else")
def test_cache_folder_of_another_user_is_not_used(tmp_path):
    cache = tmp_path / "theirs"
    cache.mkdir()
    os.chown(cache, 65534, 65534)
    run = _fresh_process(SCARA_RUN, str(cache))
    assert run.returncode == 0, run.stderr
    assert run.stdout.split()[:2] == ["48", "6"]
    assert os.listdir(cache) == []


def test_changed_step_law_constant_never_reuses_an_old_loop(tmp_path, monkeypatch):
    monkeypatch.setenv("DYNALAB_CACHE_DIR", str(tmp_path))
    fast.clear_cache()
    model = get_model("scara")
    default = simulate(model, (0, 10), u=[3, 2, 0, 30])
    entries = set(glob.glob(str(tmp_path / "loop-*")))
    assert entries

    monkeypatch.setattr(step_control, "FACMAX", 1.3)
    fast.clear_cache()  # (a new process: only the disk is left)
    changed = simulate(model, (0, 10), u=[3, 2, 0, 30])
    assert set(glob.glob(str(tmp_path / "loop-*"))) > entries  # a new entry was made
    # The NumPy loop reads FACMAX as it runs: the reference for the changed constant.
    reference = dynalab.ode45(lambda t, x: model.rhs(t, x, np.array([3.0, 2, 0, 30])),
                              (0, 10), model.default_x0, loop="numpy")
    assert (changed.stats.nsteps, changed.stats.nfailed) == (reference.stats.nsteps,
                                                             reference.stats.nfailed)
    assert (changed.stats.nsteps, changed.stats.nfailed) != (default.stats.nsteps,
                                                             default.stats.nfailed)
    np.testing.assert_allclose(changed.x, reference.y, rtol=1e-12, atol=1e-12)


# -- the convergence check at the limit of double precision ------------------------------


def test_check_at_the_limit_says_it_cannot_check():
    res = simulate("double_pendulum", (0, 2), check=True,
                   options=odeset(RelTol=1e-13, AbsTol=1e-16))
    assert res.check.checked is False and res.check.converged is False
    assert res.check.reference is None
    assert res.check.verdict().startswith("cannot check: tolerances already at the limit")
    res.plot()  # the figure takes it too


def test_check_near_the_limit_uses_the_tightest_reference_it_can():
    rtol = 1e-11
    res = simulate("double_pendulum", (0, 2), check=True,
                   options=odeset(RelTol=rtol, AbsTol=1e-14))
    check = res.check
    assert check.checked
    # The reference is really tighter: RelTol at the floor 100 eps, more steps.
    assert check.tighten == pytest.approx(rtol / (100 * np.finfo(float).eps))
    assert 10 < check.tighten < 1000
    assert check.reference.stats.nsteps > res.stats.nsteps


# -- overflow inside a step: a failed step, as in Octave --------------------------------


def _assert_close_to_range(actual, expected, fraction):
    """Every column within ``fraction`` of that column's range (as `compare` measures)."""
    worst = np.max(np.abs(actual - expected) / np.ptp(expected, axis=0), axis=0)
    assert np.all(worst < fraction), worst


def _octic(t, y):  # a pendulum in the potential th^8, in Python floats: 1e50**7 raises
    return [y[1], -8.0 * y[0] ** 7]


def _octic_numpy(t, y):  # the same in NumPy: inf where the floats raise
    return np.array([y[1], -8.0 * np.power(y[0], 7)])


#: th'' = -8 th^7 in Octave (solved once per test run: conftest.octave_references)
OCTIC = OdeCase(name="octic", f="@(t, y) [y(2); -8*y(1)^7]", tspan=[0, 2], y0=[5.0, 0.0],
                options={"RelTol": 1e-6, "AbsTol": 1e-9}, stats=True)
OCTAVE_CASES = [OCTIC]


@pytest.mark.requires_octave
def test_overflow_in_trial_steps_gives_octaves_steps(both_loops, octave_references):
    """th^8 from x0 = 5: early trial steps overflow; Octave rejects them and goes on."""
    ref = octave_references.solve([OCTIC])["octic"]
    opts = odeset(RelTol=1e-6, AbsTol=1e-9, Refine=1)
    with np.errstate(over="ignore", invalid="ignore"):
        numpy_run = dynalab.ode45(_octic_numpy, (0, 2), [5.0, 0.0], opts, loop=both_loops)
    float_run = dynalab.ode45(_octic, (0, 2), [5.0, 0.0], opts, loop=both_loops)
    for sol in (float_run, numpy_run):
        assert sol.success
        assert (sol.stats.nsteps, sol.stats.nfailed, sol.stats.nfevals) == \
            (ref.nsteps, ref.nfailed, ref.nfevals)
        # (y^7 is rounded differently by Octave's and C's pow: the error norms, and so the
        # step sizes, differ in the 10th digit; the decisions are the same)
        np.testing.assert_allclose(sol.t, ref.t, rtol=1e-8)
        _assert_close_to_range(sol.y, ref.y, 1e-7)
    assert ref.nfailed > 0  # the case does exercise rejected steps


@pytest.mark.requires_octave
def test_derived_model_with_overflowing_potential_matches_octave(octave_references):
    """The same system from a Lagrangian (the generated kernel, inlined in the fast loop)."""
    sp = pytest.importorskip("sympy")
    from sympy.physics.mechanics import dynamicsymbols

    from dynalab.symbolic import from_lagrangian

    th = dynamicsymbols("th")
    dth = th.diff(dynamicsymbols._t)
    model = from_lagrangian(dth**2 / 2 - th**8, [th], params={})
    ref = octave_references.solve([OCTIC])["octic"]
    res = simulate(model, (0, 2), x0=[5.0, 0.0],
                   options=odeset(Refine=1, RelTol=1e-6, AbsTol=1e-9))
    assert res.success
    assert (res.stats.nsteps, res.stats.nfailed) == (ref.nsteps, ref.nfailed)
    assert ref.nfailed > 0
    np.testing.assert_allclose(res.t, ref.t, rtol=1e-8)  # (pow's rounding: see above)
    _assert_close_to_range(res.x, ref.y, 1e-7)


def test_blow_up_with_math_exp_stops_with_a_partial_solution(both_loops):
    """y' = exp(y), y(0) = 0: y = -log(1 - t) blows up at t = 1 (closed form)."""
    with pytest.warns(SolverWarning, match="too small"):
        sol = dynalab.ode45(lambda t, y: [math.exp(y[0])], (0, 2), [0.0], loop=both_loops)
    assert not sol.success
    assert 0.99 < sol.t[-1] < 1.01 and sol.y[-1, 0] > 10
    assert "try ode15s" in sol.message  # (a collapse may also be stiffness: say what helps)
    mid = sol.t < 0.9
    np.testing.assert_allclose(sol.y[mid, 0], -np.log(1 - sol.t[mid]), rtol=1e-2, atol=1e-3)


def test_overflow_at_the_initial_point_is_one_clear_error():
    with pytest.raises(ValueError, match=r"f\(t0, y0\) cannot be evaluated: no finite value"):
        dynalab.ode45(lambda t, y: [math.exp(y[0])], (0, 1), [1000.0])


def test_fixed_step_overflow_gives_a_message_not_an_exception():
    with pytest.warns(SolverWarning, match="non-finite"):
        sol = dynalab.euler(lambda t, y: [math.exp(y[0])], (0, 5), [0.0], 0.5)
    assert not sol.success


# -- work limits ---------------------------------------------------------------------------


@pytest.mark.parametrize("solver", [dynalab.ode45, dynalab.ode23, dynalab.ode15s])
def test_tiny_maxstep_is_refused_at_once(solver):
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"MaxStep = 1e-12 s needs at least 1e\+13 steps.*MaxSteps"):
        solver(lambda t, y: [-y[0]], (0, 10), [1.0], odeset(MaxStep=1e-12))
    assert time.perf_counter() - start < seconds(5)


def test_huge_refine_is_refused_at_once():
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"Refine = 100000000 .*MaxRows = 5000000"):
        simulate("pendulum", (0, 10), options=odeset(Refine=100_000_000))
    assert time.perf_counter() - start < seconds(5)


def test_max_steps_stops_a_long_run_with_its_message(both_loops):
    """A run that needs far more steps than allowed stops at MaxSteps, partial result kept."""
    with pytest.warns(SolverWarning, match=r"2000 step attempts \(MaxSteps\)"):
        sol = dynalab.ode45(lambda t, y: [y[1], -y[0]], (0, 1e9), [1.0, 0.0],
                            odeset(MaxSteps=2000, Refine=1, RelTol=1e-8, AbsTol=1e-10),
                            loop=both_loops)
    assert not sol.success
    assert sol.stats.nsteps + sol.stats.nfailed == 2000
    # what was computed is right: the harmonic oscillator's cos t
    np.testing.assert_allclose(sol.y[:, 0], np.cos(sol.t), atol=1e-5)


@pytest.mark.skipif(TIME_FACTOR > 1, reason="a wall-clock bound of this machine: a million "
                    "steps under emulation take minutes (the cap itself: the MaxSteps tests)")
def test_default_max_steps_stops_within_seconds(monkeypatch):
    """--t 0,1e9 on a small model: stopped by the default 1e6 attempts, not a hang."""
    start = time.perf_counter()
    with pytest.warns(SolverWarning, match=r"1000000 step attempts \(MaxSteps\)"):
        res = simulate("mass_spring_damper", (0, 1e9), u=[0.0], x0=[1.0, 0.0],
                       options=odeset(Refine=1))
    assert time.perf_counter() - start < 60
    assert res.stats.nsteps + res.stats.nfailed == 1_000_000


def test_max_rows_stops_before_memory_runs_out(both_loops):
    with pytest.warns(SolverWarning, match=r"MaxRows = 10001"):
        sol = dynalab.ode45(lambda t, y: [y[1], -y[0]], (0, 1000), [1.0, 0.0],
                            odeset(Refine=1000, MaxRows=10001), loop=both_loops)
    assert not sol.success
    assert len(sol.t) == 10001
    np.testing.assert_allclose(sol.y[:, 0], np.cos(sol.t), atol=1e-2)


def test_sweep_keeps_the_limits_and_equals_single_runs():
    model = get_model("mass_spring_damper")
    x0 = np.column_stack([np.linspace(0.5, 2.0, 40), np.zeros(40)])
    opts = odeset(MaxSteps=300, RelTol=1e-8, AbsTol=1e-10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverWarning)
        batch = sweep(model, (0, 1000), x0=x0, u=[0.0], options=opts)
        for i in (0, 17, 39):
            single = simulate(model, (0, 1000), x0=x0[i], u=[0.0], options=opts)
            assert not batch[i].success and "MaxSteps" in batch[i].message
            assert batch[i].message == single.message
            assert batch[i].stats == single.stats
            np.testing.assert_array_equal(batch[i].x, single.x)


@pytest.mark.parametrize("kwargs, words", [
    ({"scalar_tail": -1}, "scalar_tail must be an integer >= 0 (a number of variants), got -1"),
    ({"scalar_tail": 2.5}, "scalar_tail must be an integer >= 0"),
    ({"stage_sums": "fma"}, "stage_sums must be one of 'auto', 'multiply-add', got 'fma'"),
], ids=["negative-tail", "fractional-tail", "unknown-stage-sums"])
def test_sweep_tuning_keywords_are_checked(kwargs, words):
    with pytest.raises(ValueError, match=re.escape(words)) as info:
        dynalab.sweep("scara", (0, 1), u=np.ones((3, 4)), **kwargs)
    assert "\n" not in str(info.value)


def test_stiff_solver_budget():
    with pytest.raises(ValueError, match=r"ode15s: more than 400 evaluations of f \(MaxSteps = 100\)"):
        dynalab.ode15s(lambda t, y: [y[1], -y[0]], (0, 1e6), [1.0, 0.0], odeset(MaxSteps=100))


@pytest.mark.parametrize("name", ["MaxSteps", "MaxRows"])
@pytest.mark.parametrize("value", [0, -1, 1.5, np.inf, np.nan, True, "10"])
def test_limits_must_be_positive_integers(name, value):
    with pytest.raises(ValueError, match=f"{name} must be a positive integer"):
        odeset(**{name: value})


# -- clear errors ----------------------------------------------------------------------------


def test_rhs_whose_length_changes_is_named(both_loops):
    def f(t, y):
        return [-y[0], -y[1]] if t < 0.5 else [-y[0]]

    with pytest.raises(ValueError, match=r"must return 2 values at every call"):
        dynalab.ode45(f, (0, 1), [1.0, 1.0], loop=both_loops)


def test_singular_mass_function_is_named():
    opts = odeset(Mass=lambda t, y: np.array([[1.0, 0.0], [0.0, 1.0 - (t > 0.3)]]))
    with pytest.raises(ValueError, match=r"Mass\(t, y\) is singular at t = "):
        dynalab.ode45(lambda t, y: [y[1], -y[0]], (0, 1), [1.0, 0.0], opts)
