"""Input signals ``u(t)`` for models, and `as_input` to make any input uniform.

A signal is a small callable object: ``u(t)`` takes a scalar time ``t`` (s)
and returns a new 1-D float array of shape ``(n,)``; a scalar amplitude gives
shape ``(1,)``, a vector amplitude one channel per component. Amplitudes and
offsets broadcast against each other.

==================  ===========================================================
`constant`          ``value``
`step`              ``offset + amplitude`` for ``t >= t0``, ``offset`` before
`pulse`             ``offset + amplitude`` for ``t0 <= t < t0 + width`` (optionally periodic)
`ramp`              ``offset + slope * max(t - t0, 0)``
`sine`              ``offset + amplitude * sin(2 pi frequency t + phase)``
`chirp`             sine whose frequency sweeps from ``f0`` at ``t = 0`` to ``f1`` at ``t1``
`sampled`           samples held (zero-order hold) or linearly interpolated
==================  ===========================================================

`as_input` turns None, a constant vector, a signal ``u(t)`` or a feedback
law ``u(t, x)`` into one callable ``u(t, x)``; that is what a simulation
passes to a model's ``rhs(t, x, u)``.

The package: `shapes` (the signals), `input` (`as_input`); this module names them.

Examples
--------
>>> from dynalab import signals
>>> u = signals.step(1.0, [2.0, -1.0])
>>> u(0.5), u(1.0)
(array([0., 0.]), array([ 2., -1.]))
>>> f = signals.as_input(u, 2)
>>> f(3.0, None)
array([ 2., -1.])
"""


from __future__ import annotations

from .input import Input, as_input, call_arity
from .shapes import (Chirp, Constant, Pulse, Ramp, Sampled, Signal, Sine, Step, chirp, constant,
                     pulse, ramp, sampled, sine, step)

__all__ = [
    "Signal",
    "constant",
    "step",
    "pulse",
    "ramp",
    "sine",
    "chirp",
    "sampled",
    "Input",
    "as_input",
    # the kinds of signal, and the signature test as_input applies (u(t) or u(t, x))
    "Constant", "Step", "Pulse", "Ramp", "Sine", "Chirp", "Sampled", "call_arity",
]

