"""Control design for dynalab models: linearization, LQR, pole placement, controllers.

Typical use (MATLAB's conventions: ``u = -K (x - x_ref) + u_ref``)::

    from dynalab import control, simulate
    from dynalab.models import FurutaPendulum

    model = FurutaPendulum()
    x_eq, u_eq = control.equilibrium(model, [0, 0, 0, 0])
    sys = control.linearize(model, x_eq, u_eq)        # sys.A, sys.B, sys.poles()
    K, S, E = control.lqr(sys, Q=[[1, 0, 0, 0], [0, 10, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], R=10)
    ctrl = control.StateFeedback(K, x_eq, u_eq, wrap=["th1"], state_names=model.state_names)
    res = simulate(model, (0, 5), [0, 0.2, 0, 0], u=ctrl)

Modules: `linear` (`LinearSystem`, `linearize`), `equilibrium`, `design`
(`lqr`, `dlqr`, `place`), `controllers` (`StateFeedback`, `Saturation`).
"""

from .controllers import Saturation, StateFeedback, wrap_angle
from .design import dlqr, lqr, place
from .equilibrium import OperatingPoint, equilibrium
from .linear import LinearSystem, linearize

__all__ = ["LinearSystem", "linearize", "OperatingPoint", "equilibrium", "lqr", "dlqr", "place",
           "StateFeedback", "Saturation", "wrap_angle"]

# -- issue 13, second part: swing-up, hand-over, sampled control, PD/PID -------
from .closed_loop import PD, PID, ClosedLoopResult, Region, Sampled, Switched, simulate_closed_loop
from .swing_up import EnergySwingUp

__all__ += ["EnergySwingUp", "Region", "Switched", "Sampled", "PD", "PID", "ClosedLoopResult",
            "simulate_closed_loop"]
