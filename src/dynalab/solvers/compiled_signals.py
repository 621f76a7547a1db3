"""The built-in signals ``u(t)`` as lines of the compiled loop (issue 19).

Each shape of :mod:`dynalab.signals.shapes` has a compiled form here, written from the same
operations as its scalar ``__call__``, in the same order (``tests/test_compiled_signals.py``
checks them equal bit for bit on samples, the switching instants and their neighbours
included). The shape's parameters are not pasted into the code: they are one float64 array,
:attr:`CompiledInput.params`, which the loop takes as its ``__u`` argument, so one compile
serves every pulse (or sine, ...) of a model and solver; only the shape, its number of
channels and its structural flags (a periodic pulse, a logarithmic chirp, a sampled signal
held or interpolated) make a new loop (:attr:`CompiledInput.key`, part of the cache entry's
name).

The lines a stage runs (:meth:`CompiledInput.lines`) set ``__uv``, the tuple the kernel
reads as ``u``, from the stage's time. libm is called as the Python side calls it:
``math.sin`` (:func:`dynalab.signals.shapes` uses libm's sin, not NumPy's), ``math.fmod``,
``math.log`` and the float ``**`` through libm's functions registered as symbols of ours
(:func:`.numba_kernel.libm_function`), so neither LLVM nor numba can substitute their own.

Anything else is refused with ``NotCompilable`` and a reason in one line: a function
``u(t)`` of the user's (its code is Python), a feedback law ``u(t, x)``, a subclass of a
shape (its ``__call__`` may differ).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..i18n import _
from ..signals import Input, shapes
from .kernel_ir import NotCompilable

__all__ = ["CompiledInput", "compiled_input", "input_of", "LIBM_NAMES"]

#: libm's functions the lines call (``__libm_<name>``, of this many arguments; the loop's
#: module has them: :func:`.numba_kernel.module_globals`).
LIBM_NAMES = {"sin": 1, "fmod": 2, "log": 1, "pow": 2}
_PI = repr(math.pi)


@dataclass(frozen=True, eq=False)
class CompiledInput:
    """A signal in the compiled loop: its shape, channels, flags and parameters.

    ``kind``: the shape's class name; ``size``: the channels; ``flags``: the structural
    choices (``("periodic",)``, ``("logarithmic",)``, ``("hold",)`` or none); ``params``:
    the float64 array the loop takes as ``__u``.
    """

    kind: str
    size: int
    flags: tuple
    params: np.ndarray

    @property
    def key(self) -> str:
        """What the compiled code depends on (not the parameters' values)."""
        return f"{self.kind}[{self.size}]" + "".join(f"+{flag}" for flag in self.flags)

    def lines(self, t_expr: str) -> list:
        """Statements setting ``__uv`` (a tuple of ``size`` floats) at time ``t_expr``."""
        body = _EMITTERS[self.kind](self.size, self.flags)
        out = [f"__t = {t_expr}"] + body
        return out + ["__uv = (" + "".join(f"__uv{j}, " for j in range(self.size)) + ")"]


def _at(j: int) -> str:
    return f"__u[{j}]"


def _levels(n: int, on: bool, amp: int, off: int, indent: str = "") -> list:
    """``offset + amplitude`` (on) or ``offset`` per channel (numpy's ``offset + amplitude``)."""
    if on:
        return [f"{indent}__uv{j} = {_at(off + j)} + {_at(amp + j)}" for j in range(n)]
    return [f"{indent}__uv{j} = {_at(off + j)}" for j in range(n)]


def _constant(n, flags) -> list:
    # params: value (n)
    return [f"__uv{j} = {_at(j)}" for j in range(n)]


def _step(n, flags) -> list:
    # params: t0, amplitude (n), offset (n).  Step.__call__: t >= t0
    return (["if __t >= __u[0]:"] + _levels(n, True, 1, 1 + n, "    ")
            + ["else:"] + _levels(n, False, 1, 1 + n, "    "))


def _pulse(n, flags) -> list:
    # params: t0, width, period (0.0 when not periodic), amplitude (n), offset (n)
    out = ["__ts = __t - __u[0]"]
    if "periodic" in flags:  # Pulse.__call__: if s >= 0.0 and period: s = fmod(s, period)
        out.append("if __ts >= 0.0: __ts = __libm_fmod(__ts, __u[2])")
    return (out + ["if 0.0 <= __ts and __ts < __u[1]:"] + _levels(n, True, 3, 3 + n, "    ")
            + ["else:"] + _levels(n, False, 3, 3 + n, "    "))


def _ramp(n, flags) -> list:
    # params: t0, slope (n), offset (n).  max(t - t0, 0.0): the first unless 0.0 is greater
    return (["__ts = __t - __u[0]", "if 0.0 > __ts: __ts = 0.0"]
            + [f"__uv{j} = {_at(1 + n + j)} + {_at(1 + j)} * __ts" for j in range(n)])


def _sine(n, flags) -> list:
    # params: omega (n), phase (n), amplitude (n), offset (n)
    return [f"__uv{j} = {_at(3 * n + j)} + {_at(2 * n + j)} * "
            f"__libm_sin({_at(j)} * __t + {_at(n + j)})" for j in range(n)]


def _chirp(n, flags) -> list:
    # params: f0, f1, t1, amplitude (n), phase (n), offset (n).  Chirp._angle, then the sine
    if "logarithmic" in flags:
        out = ["if __u[0] == __u[1]:",
               f"    __ts = 2.0 * {_PI} * __u[0] * __t",
               "else:",
               "    __r = __u[1] / __u[0]",
               f"    __ts = 2.0 * {_PI} * __u[0] * __u[2] / __libm_log(__r) * "
               "(__libm_pow(__r, __t / __u[2]) - 1.0)"]
    else:
        out = [f"__ts = 2.0 * {_PI} * (__u[0] * __t + 0.5 * (__u[1] - __u[0]) * __t * __t "
               "/ __u[2])"]
    return out + [f"__uv{j} = {_at(3 + 2 * n + j)} + {_at(3 + j)} * "
                  f"__libm_sin(__ts + {_at(3 + n + j)})" for j in range(n)]


def _sampled(n, flags) -> list:
    # params: m, times (m), values (m * n, a row per time).  Sampled.__call__:
    # k = searchsorted(times, t, "right") - 1 (a binary search: how many times are <= t;
    # NumPy sorts a nan t after every time), then hold or interpolate
    out = ["__m = int(__u[0]); __lo = 0; __hi = __m",
           "if __t != __t: __lo = __m",
           "while __lo < __hi:",
           "    __mid = (__lo + __hi) // 2",
           "    if __u[1 + __mid] <= __t: __lo = __mid + 1",
           "    else: __hi = __mid",
           "__k = __lo - 1"]
    held = ["if __k < 0: __k = 0", f"__vb = 1 + __m + __k * {n}"]
    held += [f"__uv{j} = __u[__vb + {j}]" for j in range(n)]
    if "hold" in flags:
        return out + held
    lerp = ["    __w = (__t - __u[1 + __k]) / (__u[2 + __k] - __u[1 + __k])",
            f"    __vb = 1 + __m + __k * {n}"]
    lerp += [f"    __uv{j} = (1.0 - __w) * __u[__vb + {j}] + __w * __u[__vb + {n + j}]"
             for j in range(n)]
    return (out + ["if __k < 0 or __k >= __m - 1:"] + ["    " + line for line in held]
            + ["else:"] + lerp)


_EMITTERS = {"Constant": _constant, "Step": _step, "Pulse": _pulse, "Ramp": _ramp,
             "Sine": _sine, "Chirp": _chirp, "Sampled": _sampled}


def _params(signal) -> tuple:
    """``(flags, parameters)`` of a built-in shape, in the order its lines read them."""
    kind = type(signal).__name__
    if kind == "Constant":
        return (), [signal.value]
    if kind in ("Step", "Ramp"):
        amplitude = signal.amplitude if kind == "Step" else signal.slope
        return (), [[signal.t0], amplitude, signal.offset]
    if kind == "Pulse":
        periodic = signal.period is not None
        return (("periodic",) if periodic else ()), [
            [signal.t0, signal.width, signal.period if periodic else 0.0],
            signal.amplitude, signal.offset]
    if kind == "Sine":
        return (), [signal.omega, signal.phase, signal.amplitude, signal.offset]
    if kind == "Chirp":
        flags = ("logarithmic",) if signal.method == "logarithmic" else ()
        return flags, [[signal.f0, signal.f1, signal.t1], signal.amplitude, signal.phase,
                       signal.offset]
    return (("hold",) if signal.hold else ()), [[signal.times.size], signal.times,
                                                signal.values.reshape(-1)]


def input_of(ufun):
    """The :class:`dynalab.signals.Input` behind a kernel spec's ``ufun`` (None if none)."""
    owner = getattr(ufun, "__self__", None)
    return owner if isinstance(owner, Input) else None


def compiled_input(ufun) -> CompiledInput:
    """The compiled form of the time-varying input behind ``ufun`` (a kernel spec's fourth
    item, ``Input.values_list``), or ``NotCompilable`` saying in one line why not."""
    source = input_of(ufun)
    if source is not None and source.kind == "feedback":
        raise NotCompilable(_("a feedback law u(t, x): Python code"))
    signal = None if source is None else source.source
    kind = type(signal).__name__
    if kind not in _EMITTERS or type(signal) is not getattr(shapes, kind, None):
        raise NotCompilable(_("a time-varying input given as a function u(t) of your own: "
                              "Python code; the compiled loop takes the signals of "
                              "dynalab.signals"))
    flags, parts = _params(signal)
    params = np.concatenate([np.asarray(part, dtype=np.float64).reshape(-1) for part in parts])
    return CompiledInput(kind, int(signal.size), flags, np.ascontiguousarray(params))
