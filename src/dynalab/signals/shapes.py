"""The signals ``u(t)``: `Signal` and its kinds (constant, step, pulse, ramp, sine,
chirp, sampled), made by the functions of the same names, every argument checked."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from ..i18n import _

__all__ = ["Signal", "Constant", "Step", "Pulse", "Ramp", "Sine", "Chirp", "Sampled",
           "constant", "step", "pulse", "ramp", "sine", "chirp", "sampled"]


# -- argument checks (each returns the cleaned value) -----------------------------


def _real(value: Any, name: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(_("`{name}` must be a real number, got {got!r}.").format(name=name, got=value))
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(_("`{name}` must be finite, got {got!r}.").format(name=name, got=value))
    if positive and not value > 0:
        raise ValueError(_("`{name}` must be positive, got {got!r}.").format(name=name, got=value))
    if nonnegative and not value >= 0:
        raise ValueError(_("`{name}` must be zero or positive, got {got!r}.").format(name=name, got=value))
    return value


def _vector(value: Any, name: str) -> np.ndarray:
    """A finite scalar or 1-D array as a 1-D float array."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(_("`{name}` must be a number or a 1-D array of numbers, got {got!r}.")
                        .format(name=name, got=value)) from None
    if arr.ndim > 1:
        raise ValueError(_("`{name}` must be a number or a 1-D array, got shape {shape}.")
                         .format(name=name, shape=arr.shape))
    arr = arr.reshape(-1)
    if arr.size == 0:
        raise ValueError(_("`{name}` must not be empty.").format(name=name))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("`{name}` must be finite, got {got!r}.").format(name=name, got=value))
    return arr


def _broadcast(**named: np.ndarray) -> list[np.ndarray]:
    """Broadcast 1-D channel arrays to one length, naming the culprits on failure."""
    sizes = {k: v.size for k, v in named.items()}
    n = max(sizes.values())
    bad = {k: s for k, s in sizes.items() if s not in (1, n)}
    if bad:
        listed = ", ".join(_("`{name}` has {n}").format(name=k, n=s) for k, s in sizes.items())
        raise ValueError(_("signal channels do not match: {listed} values (use 1 or {n}).")
                         .format(listed=listed, n=n))
    return [np.broadcast_to(v, (n,)).copy() for v in named.values()]


def _libm_sin(angles: np.ndarray) -> np.ndarray:
    """``sin`` of each angle as libm computes it (``math.sin``), not ``np.sin``: Octave and
    the compiled loop call libm, and NumPy's own ``sin`` need not be libm's (NumPy 1.24 of
    Debian 12, on an x86-64 CPU with AVX-512: 37 775 of 65 001 samples differed; NumPy 2.4
    there: none)."""
    return np.array([math.sin(a) for a in angles.tolist()])


def _time(t: Any) -> float:
    try:
        return float(t)
    except (TypeError, ValueError):
        raise TypeError(_("`t` must be a scalar time, got {got!r}.").format(got=t)) from None


class Signal:
    """Base class of the signals: a callable ``u(t)`` returning shape ``(size,)``.

    Attributes
    ----------
    size : int
        Number of channels (length of the returned array).
    """

    size: int

    def __call__(self, t: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={_short(v)}" for k, v in self._fields().items())
        return f"{type(self).__name__}({fields})"

    def _fields(self) -> dict[str, Any]:
        return {}


def _short(v: Any) -> str:
    if isinstance(v, np.ndarray):
        return repr(float(v[0])) if v.size == 1 else np.array2string(v, separator=", ", threshold=6)
    return repr(v)


class Constant(Signal):
    """``u(t) = value``; see `constant`."""

    def __init__(self, value: Any) -> None:
        self.value = _vector(value, "value")
        self.size = self.value.size

    def __call__(self, t: float) -> np.ndarray:
        return self.value.copy()

    def _fields(self) -> dict[str, Any]:
        return {"value": self.value}


class Step(Signal):
    """``offset + amplitude * (t >= t0)``; see `step`."""

    def __init__(self, t0: float, amplitude: Any, offset: Any) -> None:
        self.t0 = _real(t0, "t0")
        self.amplitude, self.offset = _broadcast(amplitude=_vector(amplitude, "amplitude"), offset=_vector(offset, "offset"))
        self.size = self.amplitude.size

    def __call__(self, t: float) -> np.ndarray:
        if _time(t) >= self.t0:
            return self.offset + self.amplitude
        return self.offset.copy()

    def _fields(self) -> dict[str, Any]:
        return {"t0": self.t0, "amplitude": self.amplitude, "offset": self.offset}


class Pulse(Signal):
    """Rectangular pulse (train); see `pulse`."""

    def __init__(self, t0: float, width: float, amplitude: Any, offset: Any, period: float | None) -> None:
        self.t0 = _real(t0, "t0")
        self.width = _real(width, "width", positive=True)
        self.period = None if period is None else _real(period, "period", positive=True)
        if self.period is not None and self.width > self.period:
            raise ValueError(_("`width` must not exceed `period`, got width={width!r}, period={period!r}.")
                             .format(width=self.width, period=self.period))
        self.amplitude, self.offset = _broadcast(amplitude=_vector(amplitude, "amplitude"), offset=_vector(offset, "offset"))
        self.size = self.amplitude.size

    def __call__(self, t: float) -> np.ndarray:
        s = _time(t) - self.t0
        if s >= 0.0 and self.period is not None:
            s = math.fmod(s, self.period)
        if 0.0 <= s < self.width:
            return self.offset + self.amplitude
        return self.offset.copy()

    def _fields(self) -> dict[str, Any]:
        f = {"t0": self.t0, "width": self.width, "amplitude": self.amplitude, "offset": self.offset}
        if self.period is not None:
            f["period"] = self.period
        return f


class Ramp(Signal):
    """``offset + slope * max(t - t0, 0)``; see `ramp`."""

    def __init__(self, t0: float, slope: Any, offset: Any) -> None:
        self.t0 = _real(t0, "t0")
        self.slope, self.offset = _broadcast(slope=_vector(slope, "slope"), offset=_vector(offset, "offset"))
        self.size = self.slope.size

    def __call__(self, t: float) -> np.ndarray:
        return self.offset + self.slope * max(_time(t) - self.t0, 0.0)

    def _fields(self) -> dict[str, Any]:
        return {"t0": self.t0, "slope": self.slope, "offset": self.offset}


class Sine(Signal):
    """``offset + amplitude * sin(2 pi frequency t + phase)``; see `sine`."""

    def __init__(self, amplitude: Any, frequency: Any, phase: Any, offset: Any) -> None:
        arrays = _broadcast(
            amplitude=_vector(amplitude, "amplitude"),
            frequency=_vector(frequency, "frequency"),
            phase=_vector(phase, "phase"),
            offset=_vector(offset, "offset"),
        )
        self.amplitude, self.frequency, self.phase, self.offset = arrays
        if np.any(self.frequency < 0):
            raise ValueError(_("`frequency` must be zero or positive (Hz), got {got!r}.").format(got=frequency))
        self.omega = 2.0 * np.pi * self.frequency  # rad/s, what the export writes too
        self.size = self.amplitude.size

    def __call__(self, t: float) -> np.ndarray:
        return self.offset + self.amplitude * _libm_sin(self.omega * _time(t) + self.phase)

    def _fields(self) -> dict[str, Any]:
        return {"amplitude": self.amplitude, "frequency": self.frequency, "phase": self.phase, "offset": self.offset}


class Chirp(Signal):
    """Swept sine; see `chirp`."""

    def __init__(self, f0: float, f1: float, t1: float, amplitude: Any, phase: Any, offset: Any, method: str) -> None:
        self.f0 = _real(f0, "f0", nonnegative=True)
        self.f1 = _real(f1, "f1", nonnegative=True)
        self.t1 = _real(t1, "t1", positive=True)
        if method not in ("linear", "logarithmic"):
            raise ValueError(_("`method` must be 'linear' or 'logarithmic', got {got!r}.").format(got=method))
        if method == "logarithmic" and (self.f0 == 0 or self.f1 == 0):
            raise ValueError(_("`f0` and `f1` must be positive for method='logarithmic'."))
        self.method = method
        self.amplitude, self.phase, self.offset = _broadcast(
            amplitude=_vector(amplitude, "amplitude"), phase=_vector(phase, "phase"), offset=_vector(offset, "offset")
        )
        self.size = self.amplitude.size

    def _angle(self, t: float) -> float:
        """Phase angle ``2 pi integral_0^t f(s) ds`` (rad)."""
        f0, f1, t1 = self.f0, self.f1, self.t1
        if self.method == "linear":
            return 2.0 * math.pi * (f0 * t + 0.5 * (f1 - f0) * t * t / t1)
        if f0 == f1:
            return 2.0 * math.pi * f0 * t
        r = f1 / f0
        return 2.0 * math.pi * f0 * t1 / math.log(r) * (r ** (t / t1) - 1.0)

    def __call__(self, t: float) -> np.ndarray:
        return self.offset + self.amplitude * _libm_sin(self._angle(_time(t)) + self.phase)

    def _fields(self) -> dict[str, Any]:
        return {"f0": self.f0, "f1": self.f1, "t1": self.t1, "amplitude": self.amplitude, "method": self.method}


class Sampled(Signal):
    """Signal from samples; see `sampled`."""

    def __init__(self, times: Any, values: Any, hold: bool) -> None:
        try:
            times = np.array(times, dtype=float)
            values = np.array(values, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(_("`times` and `values` must be arrays of numbers.")) from None
        if times.ndim != 1 or times.size == 0:
            raise ValueError(_("`times` must be a non-empty 1-D array, got shape {shape}.")
                             .format(shape=times.shape))
        if not np.all(np.isfinite(times)):
            raise ValueError(_("`times` must be finite."))
        if np.any(np.diff(times) <= 0):
            raise ValueError(_("`times` must be strictly increasing."))
        if values.ndim == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[0] != times.size:
            raise ValueError(
                _("`values` must have one row per time: shape ({m},) or ({m}, n), got {shape}.")
                .format(m=times.size, shape=values.shape)
            )
        if not np.all(np.isfinite(values)):
            raise ValueError(_("`values` must be finite."))
        if not isinstance(hold, (bool, np.bool_)):
            raise TypeError(_("`hold` must be True or False, got {got!r}.").format(got=hold))
        self.times, self.values, self.hold = times, values, bool(hold)
        self.size = values.shape[1]

    def __call__(self, t: float) -> np.ndarray:
        t = _time(t)
        times = self.times
        k = int(np.searchsorted(times, t, side="right")) - 1  # times[k] <= t < times[k + 1]
        if k < 0:
            return self.values[0].copy()
        if self.hold or k >= times.size - 1:
            return self.values[k].copy()
        w = (t - times[k]) / (times[k + 1] - times[k])
        return (1.0 - w) * self.values[k] + w * self.values[k + 1]

    def _fields(self) -> dict[str, Any]:
        return {"n_samples": self.times.size, "size": self.size, "hold": self.hold}


# -- public constructors -----------------------------------------------------------


def constant(value: Any) -> Signal:
    """Constant signal ``u(t) = value``.

    Parameters
    ----------
    value : float or array_like, shape (n,)
        The value, in the input's units.

    Returns
    -------
    Signal
        ``u(t)`` returning a copy of `value` as shape ``(n,)``.

    Examples
    --------
    >>> constant([3, 2, 0, 30])(7.0)
    array([ 3.,  2.,  0., 30.])
    """
    return Constant(value)


def step(t0: float = 0.0, amplitude: Any = 1.0, *, offset: Any = 0.0) -> Signal:
    """Step of height `amplitude` at time `t0`.

    ``u(t) = offset`` for ``t < t0`` and ``offset + amplitude`` for
    ``t >= t0`` (the new level holds at ``t0`` itself, as in Simulink).

    Parameters
    ----------
    t0 : float, optional
        Step time (s). Default 0.
    amplitude : float or array_like, shape (n,), optional
        Height of the step. Default 1.
    offset : float or array_like, shape (n,), optional
        Level before the step. Default 0.

    Returns
    -------
    Signal

    Examples
    --------
    >>> u = step(2.0, 5.0, offset=1.0)
    >>> u(1.9), u(2.0)
    (array([1.]), array([6.]))
    """
    return Step(t0, amplitude, offset)


def pulse(t0: float, width: float, amplitude: Any = 1.0, *, offset: Any = 0.0, period: float | None = None) -> Signal:
    """Rectangular pulse: ``offset + amplitude`` for ``t0 <= t < t0 + width``, else `offset`.

    Parameters
    ----------
    t0 : float
        Start of the (first) pulse (s).
    width : float
        Duration of the pulse (s), positive.
    amplitude : float or array_like, shape (n,), optional
        Height of the pulse. Default 1.
    offset : float or array_like, shape (n,), optional
        Level outside the pulse. Default 0.
    period : float, optional
        If given, the pulse repeats every `period` seconds from `t0` (a pulse
        train); `width` must not exceed it. Default: a single pulse.

    Returns
    -------
    Signal

    Examples
    --------
    >>> u = pulse(1.0, 0.5, 2.0)
    >>> u(0.9), u(1.0), u(1.5)
    (array([0.]), array([2.]), array([0.]))
    """
    return Pulse(t0, width, amplitude, offset, period)


def ramp(t0: float = 0.0, slope: Any = 1.0, *, offset: Any = 0.0) -> Signal:
    """Ramp starting at `t0`: ``u(t) = offset + slope * max(t - t0, 0)``.

    Parameters
    ----------
    t0 : float, optional
        Start time (s). Default 0.
    slope : float or array_like, shape (n,), optional
        Slope, in input units per second. Default 1.
    offset : float or array_like, shape (n,), optional
        Level before `t0`. Default 0.

    Returns
    -------
    Signal

    Examples
    --------
    >>> ramp(1.0, 2.0)(3.0)
    array([4.])
    """
    return Ramp(t0, slope, offset)


def sine(amplitude: Any = 1.0, frequency: Any = 1.0, *, phase: Any = 0.0, offset: Any = 0.0) -> Signal:
    """Sinusoid ``u(t) = offset + amplitude * sin(2 pi frequency t + phase)``.

    Parameters
    ----------
    amplitude : float or array_like, shape (n,), optional
        Amplitude. Default 1.
    frequency : float or array_like, shape (n,), optional
        Frequency in hertz (not rad/s: ``omega = 2 pi frequency``),
        zero or positive. Default 1 Hz.
    phase : float or array_like, shape (n,), optional
        Phase at ``t = 0`` (rad); ``pi/2`` gives a cosine. Default 0.
    offset : float or array_like, shape (n,), optional
        Mean value. Default 0.

    Returns
    -------
    Signal

    Examples
    --------
    >>> u = sine(2.0, 0.25)
    >>> u(1.0)
    array([2.])
    """
    return Sine(amplitude, frequency, phase, offset)


def chirp(
    f0: float,
    f1: float,
    t1: float,
    *,
    amplitude: Any = 1.0,
    phase: Any = 0.0,
    offset: Any = 0.0,
    method: str = "linear",
) -> Signal:
    """Swept sine ``u(t) = offset + amplitude * sin(phi(t) + phase)``.

    The instantaneous frequency ``f(t) = phi'(t) / (2 pi)`` goes from `f0`
    at ``t = 0`` to `f1` at ``t = t1`` and keeps the same law after `t1`:

    * ``"linear"``: ``f(t) = f0 + (f1 - f0) t / t1``;
    * ``"logarithmic"``: ``f(t) = f0 (f1 / f0)^(t / t1)`` (exponential sweep).

    This is `scipy.signal.chirp` with a sine instead of a cosine.

    Parameters
    ----------
    f0, f1 : float
        Frequencies (Hz) at ``t = 0`` and at ``t = t1``; zero or positive
        (positive for ``"logarithmic"``).
    t1 : float
        Time (s) at which the frequency reaches `f1`, positive.
    amplitude, phase, offset : float or array_like, shape (n,), optional
        As in `sine`.
    method : {"linear", "logarithmic"}, optional
        Sweep law. Default ``"linear"``.

    Returns
    -------
    Signal
    """
    return Chirp(f0, f1, t1, amplitude, phase, offset, method)


def sampled(times: Any, values: Any, *, hold: bool = True) -> Signal:
    """Signal from samples ``values[k]`` taken at ``times[k]``.

    Parameters
    ----------
    times : array_like, shape (m,)
        Sample times (s), strictly increasing.
    values : array_like, shape (m,) or (m, n)
        One sample per time (a row per time for ``n`` channels).
    hold : bool, optional, keyword-only
        True (default): zero-order hold, ``u(t) = values[k]`` for
        ``times[k] <= t < times[k+1]``. False: linear interpolation between
        samples. Either way the first sample holds before ``times[0]`` and
        the last one after ``times[-1]``.

    Returns
    -------
    Signal

    Examples
    --------
    >>> u = sampled([0.0, 1.0, 2.0], [0.0, 10.0, 20.0])
    >>> u(1.5)
    array([10.])
    >>> sampled([0.0, 1.0, 2.0], [0.0, 10.0, 20.0], hold=False)(1.5)
    array([15.])
    """
    return Sampled(times, values, hold)
