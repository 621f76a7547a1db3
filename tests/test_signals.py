"""Input signals against closed forms, and `as_input` for every kind of input."""

from __future__ import annotations

import doctest
import functools
import math

import numpy as np
import pytest
from scipy.signal import chirp as scipy_chirp

import dynalab.signals
from dynalab import signals
from dynalab.signals import as_input

T = np.linspace(-1.0, 7.0, 161)


def values(u, ts=T):
    return np.array([u(t) for t in ts])


def test_constant():
    """constant returns its value as a fresh 1-D array at any time."""
    u = signals.constant([1.0, -2.0])
    np.testing.assert_array_equal(values(u), np.tile([1.0, -2.0], (T.size, 1)))
    a = u(0.0)
    a[0] = 99.0
    assert u(0.0)[0] == 1.0
    assert signals.constant(3).size == 1 and u.size == 2


def test_step_closed_form():
    """step is offset before t0 and offset + amplitude from t0 on, per channel."""
    u = signals.step(2.0, [1.0, -3.0], offset=0.5)
    expected = 0.5 + np.where(T[:, None] >= 2.0, [1.0, -3.0], 0.0)
    np.testing.assert_array_equal(values(u), expected)
    assert u(2.0).tolist() == [1.5, -2.5] and u(math.nextafter(2.0, 0)).tolist() == [0.5, 0.5]


def test_pulse_single_and_periodic():
    """pulse is on for t0 <= t < t0 + width, repeating every period when given."""
    u = signals.pulse(1.0, 0.5, 4.0)
    np.testing.assert_array_equal(values(u)[:, 0], np.where((T >= 1.0) & (T < 1.5), 4.0, 0.0))
    train = signals.pulse(1.0, 0.25, 2.0, offset=-1.0, period=1.0)
    phase = np.mod(T - 1.0, 1.0)
    expected = np.where((T >= 1.0) & (phase < 0.25), 1.0, -1.0)
    np.testing.assert_array_equal(values(train)[:, 0], expected)


def test_ramp_closed_form():
    """ramp is offset + slope * max(t - t0, 0)."""
    u = signals.ramp(1.5, [2.0, -1.0], offset=[0.0, 3.0])
    expected = np.array([0.0, 3.0]) + np.array([2.0, -1.0]) * np.maximum(T - 1.5, 0)[:, None]
    np.testing.assert_allclose(values(u), expected, rtol=1e-15)


def test_sine_closed_form_and_broadcasting():
    """sine is offset + A sin(2 pi f t + phase); vector arguments give one channel each."""
    u = signals.sine([1.0, 2.0], 0.5, phase=[0.0, math.pi / 2], offset=1.0)
    expected = 1.0 + np.column_stack([np.sin(math.pi * T), 2.0 * np.cos(math.pi * T)])
    np.testing.assert_allclose(values(u), expected, rtol=1e-13, atol=1e-14)
    assert signals.sine(3.0, 0.25)(1.0)[0] == pytest.approx(3.0)


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_matches_scipy(method):
    """chirp equals scipy.signal.chirp shifted by -90 degrees (a sine instead of a cosine)."""
    ts = np.linspace(0.0, 8.0, 401)
    u = signals.chirp(0.5, 4.0, 5.0, amplitude=2.0, offset=0.1, method=method)
    expected = 0.1 + 2.0 * scipy_chirp(ts, f0=0.5, t1=5.0, f1=4.0, method=method, phi=-90)
    np.testing.assert_allclose(values(u, ts)[:, 0], expected, atol=1e-9)


def test_chirp_instantaneous_frequency():
    """The zero crossings of a linear chirp are where its phase f0 t + (f1 - f0) t^2 / (2 t1) is a half-integer."""
    f0, f1, t1 = 1.0, 3.0, 2.0
    u = signals.chirp(f0, f1, t1)
    # phase cycles c(t) = f0 t + (f1 - f0) t^2 / (2 t1); c = k/2 is a zero
    for k in range(1, 8):
        t = (-f0 + math.sqrt(f0**2 + 2 * (f1 - f0) / t1 * (k / 2))) / ((f1 - f0) / t1)
        assert abs(u(t)[0]) < 1e-12


def test_sampled_zero_order_hold():
    """hold=True keeps each sample until the next time; first/last samples extend outside."""
    times = np.array([0.0, 1.0, 2.5, 4.0])
    vals = np.array([[0.0, 1.0], [2.0, 3.0], [-1.0, 0.0], [5.0, 5.0]])
    u = signals.sampled(times, vals)
    for t in T:
        k = max(0, int(np.sum(times <= t)) - 1)
        np.testing.assert_array_equal(u(t), vals[k])
    np.testing.assert_array_equal(u(1.0), [2.0, 3.0])


def test_sampled_linear_matches_numpy_interp():
    """hold=False interpolates linearly like numpy.interp, channel by channel."""
    times = np.array([0.0, 1.0, 2.5, 4.0])
    vals = np.array([[0.0, 1.0], [2.0, 3.0], [-1.0, 0.0], [5.0, 5.0]])
    u = signals.sampled(times, vals, hold=False)
    expected = np.column_stack([np.interp(T, times, vals[:, j]) for j in range(2)])
    np.testing.assert_allclose(values(u), expected, rtol=1e-14, atol=1e-15)
    one = signals.sampled([0.0, 2.0], [1.0, 3.0], hold=False)
    assert one(0.5).shape == (1,) and one(0.5)[0] == pytest.approx(1.5)


@pytest.mark.parametrize(
    "make, error, message",
    [
        (lambda: signals.pulse(0.0, 0.0), ValueError, r"`width` must be positive, got 0.0"),
        (lambda: signals.pulse(0.0, 2.0, period=1.0), ValueError, r"`width` must not exceed `period`"),
        (lambda: signals.step("soon"), TypeError, r"`t0` must be a real number, got 'soon'"),
        (lambda: signals.step(0.0, [1.0, 2.0], offset=[0.0, 0.0, 0.0]), ValueError, r"channels do not match"),
        (lambda: signals.sine(1.0, -1.0), ValueError, r"`frequency` must be zero or positive"),
        (lambda: signals.sine(float("nan")), ValueError, r"`amplitude` must be finite"),
        (lambda: signals.ramp(0.0, [[1.0]]), ValueError, r"`slope` must be a number or a 1-D array"),
        (lambda: signals.constant([]), ValueError, r"`value` must not be empty"),
        (lambda: signals.chirp(1.0, 2.0, 0.0), ValueError, r"`t1` must be positive"),
        (lambda: signals.chirp(0.0, 2.0, 1.0, method="logarithmic"), ValueError, r"must be positive for method"),
        (lambda: signals.chirp(1.0, 2.0, 1.0, method="cubic"), ValueError, r"`method` must be 'linear' or"),
        (lambda: signals.sampled([0.0, 1.0, 1.0], [1, 2, 3]), ValueError, r"`times` must be strictly increasing"),
        (lambda: signals.sampled([0.0, 1.0], [1, 2, 3]), ValueError, r"`values` must have one row per time"),
        (lambda: signals.sampled([0.0, 1.0], [1, np.inf]), ValueError, r"`values` must be finite"),
        (lambda: signals.sampled([0.0, 1.0], [1, 2], hold="yes"), TypeError, r"`hold` must be True or False"),
    ],
)
def test_bad_signal_arguments(make, error, message):
    """Bad arguments raise clear errors naming the argument."""
    with pytest.raises(error, match=message):
        make()


def test_signal_rejects_array_time():
    """A signal takes a scalar time."""
    with pytest.raises(TypeError, match="`t` must be a scalar time"):
        signals.step()(np.array([0.0, 1.0]))


# -- as_input --------------------------------------------------------------------------


def test_as_input_none_and_constant():
    """None is a zero input; a constant vector is returned as a read-only array at every call."""
    zero = as_input(None, 3)
    assert zero.kind == "constant"
    np.testing.assert_array_equal(zero(1.0, None), np.zeros(3))
    assert as_input(None, 0)(0.0, None).shape == (0,)
    c = as_input([3, 2, 0, 30], 4)
    a = c(0.0, None)
    assert a is c(5.0, None) and a.dtype == float
    with pytest.raises(ValueError):
        a[0] = 1.0
    assert as_input(2.5, 1)(0.0, None).tolist() == [2.5]


def test_as_input_time_signal_and_feedback():
    """u(t) and u(t, x) are told apart by their signature."""
    f = as_input(signals.step(1.0, 2.0), 1)
    assert f.kind == "time" and f(0.0, None)[0] == 0.0 and f(1.0, None)[0] == 2.0
    g = as_input(lambda t: [t, 2 * t], 2)
    assert g.kind == "time" and g(1.5, None).tolist() == [1.5, 3.0]
    k = as_input(lambda t, x: -np.array([x[0] + x[1]]), 1)
    assert k.kind == "feedback" and k(0.0, np.array([1.0, 2.0])).tolist() == [-3.0]

    def with_default(t, gain=2.0):
        return gain * t

    assert as_input(with_default, 1).kind == "time"
    assert as_input(functools.partial(lambda a, t, x: a * x, 3.0), 2).kind == "feedback"
    assert as_input(lambda *args: [len(args)], 1)(0.0, None).tolist() == [2.0]
    ufunc = as_input(np.sin, 1)  # no Python signature: treated as u(t)
    assert ufunc.kind == "time" and ufunc(math.pi / 2, None)[0] == pytest.approx(1.0)

    class Law:
        def __call__(self, t, x):
            return [x[0]]

    assert as_input(Law(), 1).kind == "feedback"


def test_as_input_scalar_output_for_single_input():
    """A u(t) that returns a plain number is accepted for a single input."""
    f = as_input(lambda t: 4.0 * t, 1)
    out = f(0.5, None)
    assert out.shape == (1,) and out[0] == 2.0


@pytest.mark.parametrize(
    "u, n, error, message",
    [
        ([1.0, 2.0, 3.0], 4, ValueError, r"`u` must have 4 values \(one per input\), got 3"),
        ([[1.0, 2.0]], 2, ValueError, r"`u` must be a 1-D vector of 2 values"),
        ([1.0, math.nan], 2, ValueError, r"`u` must be finite"),
        ("fast", 1, TypeError, r"`u` must be None, a constant vector, u\(t\) or u\(t, x\)"),
        (lambda t, x, y: 0.0, 1, TypeError, r"`u` must take \(t\) or \(t, x\), but it requires 3 arguments"),
        (lambda: 0.0, 1, TypeError, r"takes no positional argument"),
        (signals.step(0.0, [1.0, 2.0]), 3, ValueError, r"`u` gives 2 values but the model has 3 inputs"),
        (None, -1, ValueError, r"`n_inputs` must be an integer >= 0"),
    ],
)
def test_as_input_errors(u, n, error, message):
    """Wrong lengths, types and signatures raise clear errors naming the argument."""
    with pytest.raises(error, match=message):
        as_input(u, n)


def test_as_input_checks_callable_output_length():
    """A callable returning the wrong number of values fails at the call, naming the time."""
    f = as_input(lambda t: [1.0, 2.0], 3, name="tau")
    with pytest.raises(ValueError, match=r"`tau` must return 3 values, got shape \(2,\) at t = 0.5"):
        f(0.5, None)


def test_doctests():
    """The examples in the signals docstrings run."""
    assert doctest.testmod(dynalab.signals).failed == 0
