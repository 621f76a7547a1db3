"""What the models made from generated code share: the class behaviour and its kernel constants.

`GeneratedModel` is the base of `dynalab.symbolic.lagrangian.LagrangianModel` and
`dynalab.symbolic.first_order.FirstOrderModel`; `kernel_constants_from` turns the generated
``kernel_constants(*values)`` into the model protocol's ``kernel_constants_of(params)``.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

__all__ = ["GeneratedModel", "kernel_constants_from", "rebuildable", "rebuilt_model"]

# The classes rebuilt in this process, by name, generated code and description (a Dask
# worker may receive the model once per task: the derivation runs once per worker).
_REBUILT: dict = {}


class GeneratedModel:
    """What the models made from generated code share (`from_lagrangian`, `from_equations`).

    The class holds the compiled factory ``_make`` and the defaults given when the model
    was made; each instance gets the functions for its parameter values. The names in
    ``_direct`` become instance attributes that shadow the methods, so that `simulate`
    calls the generated function without a Python layer in between.
    """

    _make: Any = None
    _x0: tuple = ()
    _u0: tuple = ()
    _direct: tuple = ("rhs",)
    #: The compiled `draw=` points (`dynalab.symbolic.drawing.Drawing`), or None; a class
    #: with one also has the method ``geometry(x)`` (a class without has none: animations
    #: then draw the time plot).
    _drawing: Any = None
    #: How another process makes this class again: ``(factory, args, kwargs)``, the call
    #: that made it (`rebuildable`). A class made at run time cannot be imported there.
    _definition: Any = None

    def __reduce__(self):
        definition = type(self)._definition
        if definition is None:
            return super().__reduce__()
        cls = type(self)
        key = (cls.__qualname__, getattr(cls, "source", None), cls.description)
        return rebuilt_model, (definition, key, self._options(), dict(self._params))

    def _setup(self) -> None:
        values = [self.params[p.name] for p in self.parameters]
        funcs = type(self)._make(*values)
        for key, fn in funcs.items():
            object.__setattr__(self, "_gen_" + key, fn)
        for name in self._direct:
            object.__setattr__(self, name, funcs[name])
        if self._drawing is not None:
            object.__setattr__(self, "_gen_points", self._drawing.make(*values))

    @property
    def default_x0(self) -> np.ndarray:
        """Initial state given when the model was made (zeros by default)."""
        return np.array(self._x0, dtype=float) if self._x0 else np.zeros(self.n_states)

    @property
    def default_u(self) -> np.ndarray:
        """Constant input given when the model was made (zeros by default)."""
        return np.array(self._u0, dtype=float) if self._u0 else np.zeros(self.n_inputs)


def kernel_constants_from(constants, names):
    """``kernel_constants_of(params)`` from the generated ``kernel_constants(*values)``.

    Parameter values may be arrays (a sweep): the constants are then computed for each
    variant with floats, as its own model computes them, so a variant's numbers are
    exactly those of its single run.
    """

    def kernel_constants(params):
        values = [params[name] for name in names]
        if not any(np.ndim(v) for v in values):
            return constants(*[float(v) for v in values])
        arrays = np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in values])
        rows = [constants(*row) for row in zip(*[a.ravel().tolist() for a in arrays])]
        return tuple(np.array(column).reshape(arrays[0].shape) for column in zip(*rows))

    return kernel_constants


def rebuildable(factory):
    """Decorate a model factory (`from_lagrangian`, `from_equations`) so that its models
    pickle as the call that made them: what a worker process receives is derived again
    there (once per process), since the generated class exists only where it was made."""

    @functools.wraps(factory)
    def make(*args, **kwargs):
        model = factory(*args, **kwargs)
        type(model)._definition = (make, args, kwargs)
        return model

    return make


def rebuilt_model(definition, key, options, params):
    """The model of ``definition`` (``(factory, args, kwargs)``) with these options and
    parameters (for pickle); the class is made once per process and ``key``.

    (sympy's ``dynamicsymbols`` pickle by cloudpickle, what Dask sends with; sympy 1.11,
    Debian 12's, does not pickle them with plain pickle.)"""
    cls = _REBUILT.get(key)
    if cls is None:
        factory, args, kwargs = definition
        cls = _REBUILT[key] = type(factory(*args, **kwargs))
    return cls(**options, **params)
