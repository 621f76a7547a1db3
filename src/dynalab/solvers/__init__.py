"""ODE solvers: Octave-compatible adaptive pairs, fixed-step teaching methods, stiff wrappers."""

from .ode23 import ode23
from .ode45 import ode45

__all__ = ["ode45", "ode23"]
