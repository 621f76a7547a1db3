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
(`lqr`, `dlqr`, `place`), `controllers` (`StateFeedback`, `Saturation`,
`DynamicController`), `pid` (`PID`: continuous or sampled), `augmented`
(`ControlledModel`: plant and controller states integrated together), `kinematics`
(SCARA `forward_kinematics`, `inverse_kinematics`), `tracking` (`PD`, `ComputedTorque`,
`tracking_report`; references from `dynalab.trajectories`).
"""

from .controllers import Saturation, StateFeedback, wrap_angle
from .design import dlqr, lqr, place
from .equilibrium import OperatingPoint, equilibrium
from .linear import LinearSystem, linearize

__all__ = ["LinearSystem", "linearize", "OperatingPoint", "equilibrium", "lqr", "dlqr", "place",
           "StateFeedback", "Saturation", "wrap_angle"]

# Issue 13 (SCARA tracking): kinematics, PD with gravity compensation, computed torque.
from .kinematics import forward_kinematics, inverse_kinematics, tip_height
from .tracking import PD, ComputedTorque, TrackingReport, tracking_report

__all__ += ["forward_kinematics", "inverse_kinematics", "tip_height", "PD", "ComputedTorque",
            "TrackingReport", "tracking_report"]

# -- issue 13, second part: swing-up, hand-over, sampled control, PD/PID -------
from .closed_loop import ClosedLoopResult, Region, Sampled, StatePD, Switched, simulate_closed_loop
from .swing_up import EnergySwingUp

__all__ += ["EnergySwingUp", "Region", "Switched", "Sampled", "StatePD", "ClosedLoopResult",
            "simulate_closed_loop"]

# -- issue 13: controllers with states (continuous PID), integrated with the plant --
from .augmented import ControlledModel
from .controllers import DynamicController, is_dynamic
from .pid import PID

__all__ += ["PID", "DynamicController", "is_dynamic", "ControlledModel"]

# -- issue 13, the ready scenarios (CLI, exports, animations) ------------------
from .scenarios import Scenario, scenario, settle_time

__all__ += ["Scenario", "scenario", "settle_time"]
