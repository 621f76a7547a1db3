"""Solver options with GNU Octave's / MATLAB's names: ``odeset`` and ``odeget``.

Names are matched case-insensitively (``reltol`` is ``RelTol``), as in Octave.
Every value is validated when it is set, so a mistake is reported where it is
made, with the option's name in the message.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from .i18n import _, N_

__all__ = ["OdeOptions", "odeset", "odeget", "OPTION_NAMES"]

#: Canonical option names, with a one-line description of what each expects (marked for
#: the catalog; show it with ``_(OPTION_NAMES[name])``).
OPTION_NAMES = {
    "RelTol": N_("relative tolerance, a positive scalar (default 1e-3)"),
    "AbsTol": N_("absolute tolerance, a positive scalar or one value per component (default 1e-6)"),
    "NormControl": N_("'on'/'off' or True/False: control the 2-norm of the error (default off)"),
    "InitialStep": N_("first step size, a positive scalar (default: automatic)"),
    "MaxStep": N_("largest step size, a positive scalar (default 0.1*|tf - t0|)"),
    "Refine": N_("output points per step, a positive integer (default 4 for ode45, 1 otherwise)"),
    "Events": N_("event function value, isterminal, direction = events(t, y)"),
    "OutputFcn": N_("function stop = outputfcn(t, y, flag) called after each step"),
    "Stats": N_("'on'/'off' or True/False: print step statistics (default off)"),
    "NonNegative": N_("indices (0-based) of components kept non-negative"),
    "Mass": N_("mass matrix M (constant, or a function M(t, y)) in M y' = f(t, y)"),
    # dynalab's own work limits (not in Octave or MATLAB): a run never hangs or fills memory.
    "MaxSteps": N_("most step attempts per run, a positive integer (default 1000000)"),
    "MaxRows": N_("most output rows per run, a positive integer (default 5000000)"),
}

#: Defaults of the work limits (see OPTION_NAMES): generous for a course, never a hang.
MAX_STEPS_DEFAULT = 1_000_000
MAX_ROWS_DEFAULT = 5_000_000

_CANONICAL = {name.lower(): name for name in OPTION_NAMES}


def _is_real_scalar(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) or (
        isinstance(value, np.ndarray) and value.ndim == 0 and np.isrealobj(value)
        and value.dtype.kind in "fiu"
    )


def _positive_scalar(name: str, value: Any) -> float:
    if not _is_real_scalar(value) or not np.isfinite(value) or value <= 0:
        raise ValueError(_("{name} must be a positive finite number, got {value!r}")
                         .format(name=name, value=value))
    return float(value)


def _on_off(name: str, value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, str) and value.lower() in ("on", "off"):
        return value.lower() == "on"
    raise ValueError(_("{name} must be 'on', 'off', True or False, got {value!r}")
                     .format(name=name, value=value))


def _validate(name: str, value: Any) -> Any:
    """Return the validated (possibly converted) value of option ``name``."""
    if value is None:
        return None
    if name in ("RelTol", "InitialStep", "MaxStep"):
        return _positive_scalar(name, value)
    if name == "AbsTol":
        if _is_real_scalar(value):
            return _positive_scalar(name, value)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                _("AbsTol must be a positive number or a vector of positive numbers, got {value!r}")
                .format(value=value)) from None
        if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(
                _("AbsTol must be a positive number or a vector of positive numbers, got {value!r}")
                .format(value=value))
        return arr.copy()
    if name in ("NormControl", "Stats"):
        return _on_off(name, value)
    if name in ("Refine", "MaxSteps", "MaxRows"):
        if (isinstance(value, bool) or not _is_real_scalar(value) or not np.isfinite(value)
                or value != int(value) or value < 1):
            raise ValueError(_("{name} must be a positive integer, got {value!r}")
                             .format(name=name, value=value))
        return int(value)
    if name in ("Events", "OutputFcn"):
        if not callable(value):
            raise TypeError(_("{name} must be a function, got {got}")
                            .format(name=name, got=type(value).__name__))
        return value
    if name == "NonNegative":
        items = np.atleast_1d(np.asarray(value))
        if items.ndim != 1 or items.dtype.kind not in "iu" or np.any(items < 0):
            raise ValueError(
                _("NonNegative must be a list of 0-based component indices, got {value!r}")
                .format(value=value))
        return tuple(int(i) for i in items)
    if name == "Mass":
        if callable(value):
            return value
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(_("Mass must be a square matrix or a function M(t, y), got {value!r}")
                             .format(value=value)) from None
        if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or not np.all(np.isfinite(arr)):
            raise ValueError(
                _("Mass must be a square matrix of finite numbers or a function M(t, y), "
                  "got shape {shape}").format(shape=arr.shape))
        return arr.copy()
    raise AssertionError(name)  # pragma: no cover - names are checked before


def _canonical(name: Any) -> str:
    if not isinstance(name, str):
        raise TypeError(_("option names must be strings, got {name!r}").format(name=name))
    try:
        return _CANONICAL[name.lower()]
    except KeyError:
        valid = ", ".join(OPTION_NAMES)
        raise TypeError(_("unknown option {name!r}; valid options are: {valid}")
                        .format(name=name, valid=valid)) from None


class OdeOptions:
    """A set of solver options, as made by :func:`odeset`.

    Unset options are ``None`` and mean "the solver's default". Read and write
    them as attributes with Octave's names (``opts.RelTol``); names are
    case-insensitive and every value is validated on assignment.
    """

    __slots__ = ("_values",)

    def __init__(self, **options: Any) -> None:
        object.__setattr__(self, "_values", dict.fromkeys(OPTION_NAMES))
        for name, value in options.items():
            setattr(self, name, value)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return self._values[_canonical(name)]

    def __setattr__(self, name: str, value: Any) -> None:
        canonical = _canonical(name)
        self._values[canonical] = _validate(canonical, value)

    def __getitem__(self, name: str) -> Any:
        return getattr(self, name)

    def __setitem__(self, name: str, value: Any) -> None:
        setattr(self, name, value)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OdeOptions):
            return NotImplemented
        return all(
            np.array_equal(a, b) if isinstance(a, np.ndarray) or isinstance(b, np.ndarray) else a == b
            for a, b in zip(self._values.values(), other._values.values())
        )

    def items(self):
        """The options that are set, as ``(name, value)`` pairs."""
        return [(k, v) for k, v in self._values.items() if v is not None]

    def copy(self) -> "OdeOptions":
        return OdeOptions(**dict(self.items()))

    def __reduce__(self):
        # Pickled as the options that are set (the slots' state would go through the
        # case-insensitive __setattr__): for process pools and Dask workers.
        return _options_from, (dict(self.items()),)

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self.items())
        return f"odeset({inner})"


def odeset(*args: Any, **options: Any) -> OdeOptions:
    """Create or update solver options, as Octave's and MATLAB's ``odeset``.

    Parameters
    ----------
    *args
        Optionally an existing :class:`OdeOptions` to start from, then
        name/value pairs: ``odeset("RelTol", 1e-6, "AbsTol", 1e-9)``.
    **options
        Options as keywords: ``odeset(RelTol=1e-6, AbsTol=1e-9)``.

    Returns
    -------
    OdeOptions

    Raises
    ------
    TypeError
        For an unknown option name (the message lists the valid names), or
        name/value pairs that do not pair up.
    ValueError
        For an invalid value; the message names the option.

    Examples
    --------
    >>> opts = odeset("reltol", 1e-6, AbsTol=1e-8)
    >>> opts.RelTol
    1e-06
    """
    base = OdeOptions()
    rest = list(args)
    if rest and isinstance(rest[0], OdeOptions):
        base = rest.pop(0).copy()
    if len(rest) % 2:
        raise TypeError(_("odeset expects name/value pairs, got an odd number of arguments"))
    for name, value in zip(rest[::2], rest[1::2]):
        setattr(base, name, value)
    for name, value in options.items():
        setattr(base, name, value)
    return base


def odeget(options: OdeOptions | None, name: str, default: Any = None) -> Any:
    """Return option ``name`` (case-insensitive) from ``options``, or ``default`` if unset."""
    canonical = _canonical(name)
    if options is None:
        return default
    if not isinstance(options, OdeOptions):
        raise TypeError(_("options must be made by odeset, got {got}")
                        .format(got=type(options).__name__))
    value = options._values[canonical]
    return default if value is None else value


def _options_from(values: dict) -> OdeOptions:
    """The options ``values`` (name -> value) as an OdeOptions (for pickle)."""
    return OdeOptions(**values)
