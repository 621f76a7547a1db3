"""dynalab: a free simulation lab for nonlinear dynamical systems.

ODE solvers called the way MATLAB/Octave course scripts call them, giving
GNU Octave's numbers::

    import dynalab
    opts = dynalab.odeset("RelTol", 1e-6)
    t, y = dynalab.ode45(lambda t, y: [y[1], -y[0]], [0, 10], [1, 0], opts)
"""

from .options import OdeOptions, odeget, odeset
from .result import OdeResult, OdeStats
from .solvers import euler, heun, ode15s, ode23, ode23s, ode45, rk4
from .solvers.step_control import SolverWarning
from . import models, signals
from .simulate import SimulationResult, simulate

__version__ = "0.1.0"


def __getattr__(name):
    # Imported on first use, so that `dynalab run ...` starts without them.
    if name in ("sweep", "SweepResult"):
        import importlib

        module = importlib.import_module(".batch", __name__)
        globals().update(sweep=module.sweep, SweepResult=module.SweepResult)
        return globals()[name]
    if name in ("dist", "grid"):  # the sampling of sweeps (dynalab.ensembles)
        import importlib

        module = importlib.import_module(".ensembles.sampling", __name__)
        globals().update(dist=module.dist, grid=module.grid)
        return globals()[name]
    if name == "control":  # scipy and friends load only when control design is used
        import importlib

        return importlib.import_module(".control", __name__)
    from .i18n import _

    raise AttributeError(_("module 'dynalab' has no attribute {name!r}").format(name=name))

__all__ = ["odeset", "odeget", "OdeOptions", "OdeResult", "OdeStats", "SolverWarning",
           "ode45", "ode23", "euler", "heun", "rk4", "ode15s", "ode23s", "simulate",
           "SimulationResult", "sweep", "SweepResult", "dist", "grid", "models", "signals",
           "__version__"]
