"""A model's parameter: name, default value, unit, description and allowed values."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..i18n import _
from .texts import translated

__all__ = ["Parameter", "DOMAINS"]

#: The allowed values a parameter may declare.
DOMAINS = ("real", "positive", "nonnegative")


@dataclass(frozen=True)
class Parameter:
    """A named model parameter with a default value and a unit.

    Parameters
    ----------
    name : str
        Keyword used to override the value, e.g. ``"m1"``.
    default : float
        Default value, in `unit`.
    unit : str
        SI unit as plain text, e.g. ``"kg"``, ``"N m s/rad"``; ``"1"`` for a
        dimensionless parameter.
    description : str
        Short English description, e.g. ``"mass of link 1"``, marked for the
        catalog where it is written (``N_("mass of link 1")``); `describe` gives it
        in the current language.
    domain : {"real", "positive", "nonnegative"}, optional
        Allowed values. Masses and lengths are ``"positive"``, friction
        coefficients ``"nonnegative"``.
    """

    name: str
    default: float
    unit: str
    description: str
    domain: str = "real"

    def __post_init__(self) -> None:
        if self.domain not in DOMAINS:
            raise ValueError(_("Parameter {name!r}: domain must be one of {domains}, got "
                               "{domain!r}.").format(name=self.name, domains=DOMAINS,
                                                     domain=self.domain))

    def describe(self) -> str:
        """The description in the current language (`dynalab.i18n.language`)."""
        return translated(self.description)

    def check(self, value: Any) -> tuple[float | None, str | None]:
        """Return ``(clean_value, None)`` or ``(None, problem)`` for `value`.

        The problem is one clause in the current language, e.g. ``"m1 must be
        positive, got -1"``.
        """
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            return None, _("{name} must be a real number, got {value!r}").format(
                name=self.name, value=value)
        value = float(value)
        if not math.isfinite(value):
            return None, _("{name} must be finite, got {value!r}").format(
                name=self.name, value=value)
        if self.domain == "positive" and not value > 0:
            return None, _("{name} must be positive, got {value!r}").format(
                name=self.name, value=value)
        if self.domain == "nonnegative" and not value >= 0:
            return None, _("{name} must be zero or positive, got {value!r}").format(
                name=self.name, value=value)
        return value, None

    def valid(self, values: np.ndarray) -> np.ndarray:
        """Which of the float ``values`` :meth:`check` accepts (a boolean mask, same shape).

        The same rule on a whole array at once (a sweep checks each sampled value)."""
        values = np.asarray(values, dtype=float)
        with np.errstate(invalid="ignore"):
            if self.domain == "positive":
                return (values > 0) & np.isfinite(values)
            if self.domain == "nonnegative":
                return (values >= 0) & np.isfinite(values)
        return np.isfinite(values)
