"""Problems, cases and comparisons shared by the Octave parity tests (not a test file).

Each problem is written twice, as an Octave anonymous function and as a Python function,
with the same arithmetic in the same order where that is possible.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from octave import OdeCase, OdeOutput

_A = np.array([[-0.5, 2.0], [-2.0, -0.5]])


def _vdp(t, y):
    return [y[1], (1 - y[0] ** 2) * y[1] - y[0]]


def _lin(t, y):
    return _A @ y


def _forced(t, y):
    return _A @ y + np.array([0.0, np.sin(3 * t)])


def _decay(t, y):
    return -y


def _pendulum(t, y):
    return [y[1], -9.81 * np.sin(y[0]) - 0.1 * y[1]]


#: name -> (Octave function handle expression, Python right-hand side)
PROBLEMS: dict[str, tuple[str, Callable]] = {
    "vdp": ("@(t,y) [y(2); (1 - y(1)^2)*y(2) - y(1)]", _vdp),
    "lin": ("@(t,y) [-0.5 2; -2 -0.5]*y", _lin),
    "forced": ("@(t,y) [-0.5 2; -2 -0.5]*y + [0; sin(3*t)]", _forced),
    "decay": ("@(t,y) -y", _decay),
    "pendulum": ("@(t,y) [y(2); -9.81*sin(y(1)) - 0.1*y(2)]", _pendulum),
}


@dataclass
class ParityCase:
    """One comparison: ``problem`` on ``tspan`` from ``y0`` with Octave-named ``options``.

    ``rtol_t`` / ``rtol_y``: allowed relative differences of t and y (y is compared with
    ``|dy| <= rtol_y * (|y_oct| + scale)``, scale = the column's largest |y|). Long or tight
    runs get looser bounds: round-off (BLAS, see docs/octave-ode45.md §11) changes the
    last bits of each error estimate and so of each step size.
    """

    name: str
    problem: str
    tspan: Sequence[float]
    y0: Sequence[float]
    options: Mapping[str, Any] = field(default_factory=dict)
    rtol_t: float = 1e-11
    rtol_y: float = 1e-8

    @property
    def explicit_times(self) -> bool:
        return len(self.tspan) > 2

    def solver_options(self) -> dict[str, Any]:
        """Options for both sides: Refine = 1 for a two-element tspan (Octave 7.3's rows)."""
        opts = dict(self.options)
        if not self.explicit_times:
            opts.setdefault("Refine", 1)
        return opts

    def octave_case(self, solver: str) -> OdeCase:
        return OdeCase(self.name, PROBLEMS[self.problem][0], list(self.tspan), list(self.y0),
                       self.solver_options(), solver=solver)


#: Bounds for the runs with hundreds to thousands of steps at tight tolerances. A NumPy
#: re-implementation (not bit-identical BLAS) reached 3e-10 in t and 6e-9 in y on them.
TIGHT_RTOL_T = 1e-9
TIGHT_RTOL_Y = 1e-7


def standard_cases(tight_rtol_t: float = TIGHT_RTOL_T,
                   tight_rtol_y: float = TIGHT_RTOL_Y) -> list[ParityCase]:
    """The option sets both ode45 and ode23 are checked with."""
    return [
        ParityCase("vdp_default", "vdp", [0, 20], [2, 0]),
        ParityCase("vdp_tight", "vdp", [0, 20], [2, 0], dict(RelTol=1e-8, AbsTol=1e-10),
                   rtol_t=tight_rtol_t, rtol_y=tight_rtol_y),
        ParityCase("vdp_normcontrol", "vdp", [0, 20], [2, 0], dict(NormControl="on")),
        ParityCase("vdp_vector_abstol", "vdp", [0, 20], [2, 0],
                   dict(RelTol=1e-5, AbsTol=[1e-4, 1e-7])),
        ParityCase("lin_default", "lin", [0, 10], [1, 1]),
        ParityCase("lin_tight", "lin", [0, 10], [1, 1], dict(RelTol=1e-8, AbsTol=1e-10),
                   rtol_t=tight_rtol_t, rtol_y=tight_rtol_y),
        ParityCase("lin_maxstep", "lin", [0, 10], [1, 1], dict(MaxStep=0.05)),
        ParityCase("lin_initialstep", "lin", [0, 10], [1, 1], dict(InitialStep=0.01)),
        ParityCase("lin_backward", "lin", [5, 0], [1, 1]),
        ParityCase("forced_zero_state", "forced", [0, 6], [0, 0]),
        ParityCase("decay_short", "decay", [0, 0.3], [1]),
        ParityCase("decay_long", "decay", [0, 5], [1]),
        ParityCase("decay_backward", "decay", [5, 0], [1]),
        ParityCase("pendulum_default", "pendulum", [0, 10], [2.5, 0]),
        ParityCase("pendulum_tight", "pendulum", [0, 10], [2.5, 0], dict(RelTol=1e-7, AbsTol=1e-9),
                   rtol_t=tight_rtol_t, rtol_y=tight_rtol_y),
        ParityCase("vdp_times", "vdp", list(np.linspace(0, 20, 41)), [2, 0]),
        ParityCase("lin_times_backward", "lin", list(np.linspace(5, 0, 26)), [1, 1]),
        ParityCase("decay_times", "decay", list(np.linspace(0, 5, 11)), [1]),
        ParityCase("forced_times_tight", "forced", list(np.linspace(0, 6, 61)), [0, 0],
                   dict(RelTol=1e-6, AbsTol=1e-8)),
    ]


# --------------------------------------------------------------------------- comparisons


def first_bad_row(actual: np.ndarray, expected: np.ndarray, rtol: float,
                  scale: np.ndarray | float = 0.0) -> int | None:
    """Index of the first row where ``|a - e| > rtol * (|e| + scale)``, or None."""
    a = np.asarray(actual, dtype=float)
    e = np.asarray(expected, dtype=float)
    if a.ndim == 1:
        a, e = a[:, None], e[:, None]
    bad = np.abs(a - e) > rtol * (np.abs(e) + scale)
    rows = np.flatnonzero(bad.any(axis=1))
    return int(rows[0]) if rows.size else None


def describe_mismatch(name: str, t, y, stats, ref: OdeOutput, rtol_t: float,
                      rtol_y: float, check_stats: bool = True) -> list[str]:
    """Differences between a dynalab result and Octave's, as readable lines (empty if none)."""
    problems = []
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if check_stats and stats is not None:
        ours = (stats.nsteps, stats.nfailed, stats.nfevals)
        theirs = (ref.nsteps, ref.nfailed, ref.nfevals)
        if ours != theirs:
            problems.append(f"{name}: stats (nsteps, nfailed, nfevals) dynalab {ours} "
                            f"!= Octave {theirs}")
    if t.shape[0] != ref.t.shape[0] or y.shape != ref.y.shape:
        n = min(t.shape[0], ref.t.shape[0])
        i = first_bad_row(t[:n], ref.t[:n], rtol_t, scale=np.max(np.abs(ref.t)))
        where = (f"first differing t at row {i}: dynalab {float(t[i])!r} vs Octave {float(ref.t[i])!r}"
                 if i is not None else "common rows agree in t")
        problems.append(f"{name}: rows dynalab {t.shape[0]} (y {y.shape}) != Octave "
                        f"{ref.t.shape[0]} (y {ref.y.shape}); {where}")
        return problems
    tscale = np.max(np.abs(ref.t))
    i = first_bad_row(t, ref.t, rtol_t, scale=tscale)
    if i is not None:
        problems.append(f"{name}: t differs first at row {i}: dynalab {t[i]!r} vs Octave "
                        f"{ref.t[i]!r} (max rel diff "
                        f"{np.max(np.abs(t - ref.t) / (np.abs(ref.t) + tscale)):.3g}, "
                        f"allowed {rtol_t:g})")
    yscale = np.max(np.abs(ref.y), axis=0)
    j = first_bad_row(y, ref.y, rtol_y, scale=yscale)
    if j is not None:
        rel = np.max(np.abs(y - ref.y) / (np.abs(ref.y) + yscale))
        problems.append(f"{name}: y differs first at row {j} (t = {float(ref.t[j])!r}): dynalab "
                        f"{y[j].tolist()} vs Octave {ref.y[j].tolist()} (max rel diff "
                        f"{rel:.3g}, allowed {rtol_y:g})")
    return problems


def max_rel_diffs(t, y, ref: OdeOutput) -> tuple[float, float]:
    """(max relative t difference, max relative y difference) with the scales used above."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float).reshape(ref.y.shape)
    tscale = np.max(np.abs(ref.t))
    yscale = np.max(np.abs(ref.y), axis=0)
    return (float(np.max(np.abs(t - ref.t) / (np.abs(ref.t) + tscale))),
            float(np.max(np.abs(y - ref.y) / (np.abs(ref.y) + yscale))))
