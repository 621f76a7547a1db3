"""ODE solvers: Octave-compatible adaptive pairs, fixed-step teaching methods, stiff wrappers."""

from .fixed_step import euler, heun, rk4
from .ode23 import ode23
from .ode45 import ode45
from .stiff import ode15s, ode23s

__all__ = ["ode45", "ode23", "euler", "heun", "rk4", "ode15s", "ode23s"]
