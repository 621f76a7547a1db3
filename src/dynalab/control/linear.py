"""Linear state-space models and the linearization of a dynalab model about a point.

`linearize` returns a `LinearSystem`

.. math:: \\dot{\\delta x} = A\\,\\delta x + B\\,\\delta u, \\qquad
          \\delta y = C\\,\\delta x + D\\,\\delta u

with ``A = df/dx`` and ``B = df/du`` at ``(x0, u0, t)``. The Jacobians are
computed, in order of preference:

1. ``"symbolic"``: exactly, from the sympy equations that derived models keep
   (`dynalab.symbolic.from_lagrangian`: ``M(q) q'' = F``; `from_equations`:
   ``dx/dt = f``), evaluated with 30 significant digits, then rounded;
2. ``"complex-step"``: ``df/dx_j = Im f(x + i h e_j) / h`` with ``h = 1e-20``
   (Squire & Trapp 1998; Martins, Sturdza & Alonso 2003): no subtraction, so
   the result is exact to round-off. Used when the model's scalar kernel (or
   its ``rhs``) accepts complex numbers; the result is checked against finite
   differences, so a non-analytic operation (``abs``) cannot pass unnoticed;
3. ``"finite-difference"``: central differences at steps ``h, h/2, h/4``,
   Richardson-extrapolated to sixth order; the error estimate is the
   difference to the fourth-order value.

The method used and an estimate of the largest absolute error of an entry of
``A`` or ``B`` are recorded on the result (``sys.method``,
``sys.error_estimate``).

References
----------
.. [1] K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton
   University Press, 2021, sec. 6.4 (linearization), ch. 7 (reachability,
   observability).
.. [2] W. Squire, G. Trapp, "Using complex variables to estimate derivatives
   of real functions", SIAM Review 40(1), 1998, 110-112.
.. [3] J. R. R. A. Martins, P. Sturdza, J. J. Alonso, "The complex-step
   derivative approximation", ACM TOMS 29(3), 2003, 245-262.
"""

from __future__ import annotations

import cmath
import math
import warnings
from types import SimpleNamespace
from typing import Any, Callable, Sequence

import numpy as np

# (numpy.exceptions exists from NumPy 1.25; Debian 12 has 1.24, where it is numpy's own)
_ComplexWarning = getattr(getattr(np, "exceptions", np), "ComplexWarning")

from ..i18n import _, ngettext
from . import _checks

__all__ = ["LinearSystem", "linearize", "METHODS"]

#: The Jacobian methods `linearize` accepts.
METHODS = ("auto", "symbolic", "complex-step", "finite-difference")

_EPS = np.finfo(float).eps
_H_COMPLEX = 1e-20


class LinearSystem:
    """A linear time-invariant state-space model ``(A, B, C, D)``.

    Continuous time (``dt is None``): ``dx/dt = A x + B u``; discrete time
    (``dt = Ts`` in s, from `c2d`): ``x[k+1] = A x[k] + B u[k]``. In both,
    ``y = C x + D u``. For a linearization, ``x``, ``u`` and ``y`` are the
    deviations from the operating point ``x0``, ``u0``, ``y0``.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    C : array_like, shape (p, n), optional
        Default: the identity (every state is an output).
    D : array_like, shape (p, m), optional
        Default: zeros.
    dt : float, optional
        Sample time (s) of a discrete-time system; None (default) for continuous time.
    state_names, input_names, output_names : sequence of str, optional
        Default ``x1..xn``, ``u1..um``, ``y1..yp`` (outputs default to the
        state names when ``C`` is the identity).

    Attributes
    ----------
    A, B, C, D : ndarray
    dt : float or None
    state_names, input_names, output_names : tuple of str
    x0, u0 : ndarray or None
        The operating point of a linearization (None otherwise).
    method : str or None
        How `linearize` computed ``A`` and ``B`` (see `METHODS`); None otherwise.
    error_estimate : float or None
        Estimated largest absolute error of an entry of ``A`` or ``B`` (same
        units as that entry); None when not a linearization.
    """

    def __init__(self, A, B, C=None, D=None, *, dt=None, state_names=None, input_names=None,
                 output_names=None, x0=None, u0=None, method=None, error_estimate=None):
        A = _checks.square(A, "A")
        n = A.shape[0]
        B = _checks.matrix(B, "B", rows=n, allow_empty=True) if np.size(B) else np.zeros((n, 0))
        m = B.shape[1]
        identity = C is None
        C = np.eye(n) if C is None else _checks.matrix(C, "C", cols=n)
        p = C.shape[0]
        D = np.zeros((p, m)) if D is None else _checks.matrix(D, "D", rows=p, cols=m, allow_empty=True)
        if dt is not None:
            dt = float(dt)
            if not (math.isfinite(dt) and dt > 0):
                raise ValueError(_("`dt` must be a positive sample time in s, got {dt!r}.").format(dt=dt))
        self.A, self.B, self.C, self.D, self.dt = A, B, C, D, dt
        self.state_names = _names(state_names, n, "x", "state_names")
        self.input_names = _names(input_names, m, "u", "input_names")
        default_out = self.state_names if identity else None
        self.output_names = (_names(output_names, p, "y", "output_names") if output_names is not None
                             or default_out is None else default_out)
        self.x0 = None if x0 is None else np.asarray(x0, dtype=float)
        self.u0 = None if u0 is None else np.asarray(u0, dtype=float)
        self.method = method
        self.error_estimate = error_estimate

    # -- sizes ------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def is_discrete(self) -> bool:
        return self.dt is not None

    def __repr__(self) -> str:
        kind = "continuous" if self.dt is None else f"discrete, Ts = {self.dt!r} s"
        extra = f", method={self.method!r}" if self.method else ""
        return (f"LinearSystem({self.n_states} states, {self.n_inputs} inputs, "
                f"{self.n_outputs} outputs, {kind}{extra})")

    # -- analysis ---------------------------------------------------------------------
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (rad/s, or dimensionless for discrete time), sorted by real then imaginary part."""
        return sorted_by_real_part(np.linalg.eigvals(self.A))

    def ctrb(self) -> np.ndarray:
        """Controllability (reachability) matrix ``[B, AB, ..., A^(n-1) B]``, shape (n, n m)."""
        blocks = [self.B]
        for _power in range(self.n_states - 1):
            blocks.append(self.A @ blocks[-1])
        return np.hstack(blocks)

    def obsv(self) -> np.ndarray:
        """Observability matrix ``[C; CA; ...; C A^(n-1)]``, shape (n p, n)."""
        blocks = [self.C]
        for _power in range(self.n_states - 1):
            blocks.append(blocks[-1] @ self.A)
        return np.vstack(blocks)

    def is_controllable(self) -> bool:
        """True when ``(A, B)`` is controllable (PBH rank test at each eigenvalue of ``A``).

        The Popov-Belevitch-Hautus test, ``rank [A - lambda I, B] = n`` for every
        eigenvalue ``lambda`` of ``A`` ([1]_ sec. 7.1), is better conditioned than the
        rank of `ctrb` (whose columns grow like powers of ``A``).
        """
        return pbh_test(self.A, self.B, lambda lam: True)

    def is_observable(self) -> bool:
        """True when ``(A, C)`` is observable (PBH test on the dual pair ``(A', C')``)."""
        return pbh_test(self.A.T, self.C.T, lambda lam: True)

    def is_stabilizable(self) -> bool:
        """True when every uncontrollable mode is stable (PBH test at the unstable eigenvalues)."""
        return pbh_test(self.A, self.B, self._unstable)

    def is_detectable(self) -> bool:
        """True when every unobservable mode is stable."""
        return pbh_test(self.A.T, self.C.T, self._unstable)

    def _unstable(self, lam: complex) -> bool:
        tol = 1e-10 * max(1.0, float(np.max(np.abs(self.A), initial=0.0)))
        return abs(lam) >= 1.0 - tol if self.dt is not None else lam.real >= -tol

    # -- conversion -------------------------------------------------------------------
    def c2d(self, Ts: float) -> "LinearSystem":
        """Zero-order-hold discretization with sample time `Ts` (s).

        ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] Ts)`` (the input is held
        constant over each sample; [1]_ sec. 6.3; MATLAB/Octave ``c2d(sys, Ts)``,
        whose default method is ``'zoh'``). ``C`` and ``D`` are unchanged.

        Returns
        -------
        LinearSystem
            Discrete-time, ``dt = Ts``, with the names and operating point of this one.
        """
        from scipy.linalg import expm

        if self.dt is not None:
            raise ValueError(_("c2d: the system is already discrete-time."))
        if isinstance(Ts, bool) or not isinstance(Ts, (int, float, np.integer, np.floating)) \
                or not (math.isfinite(Ts) and Ts > 0):
            raise ValueError(_("c2d: `Ts` must be a positive sample time in s, got {Ts!r}.").format(Ts=Ts))
        n, m = self.n_states, self.n_inputs
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = self.A
        aug[:n, n:] = self.B
        E = expm(aug * float(Ts))
        return self._copy(A=E[:n, :n], B=E[:n, n:], dt=float(Ts))

    def to_control(self):
        """This system as a python-control ``StateSpace`` (needs the ``control`` package)."""
        try:
            import control
        except ImportError:
            raise ImportError(_("to_control needs the python-control package: pip install control")) from None
        kwargs = {} if self.dt is None else {"dt": self.dt}
        return control.ss(self.A, self.B, self.C, self.D, states=list(self.state_names),
                          inputs=list(self.input_names), outputs=list(self.output_names), **kwargs)

    def _copy(self, **changes) -> "LinearSystem":
        args = dict(A=self.A, B=self.B, C=self.C, D=self.D, dt=self.dt, state_names=self.state_names,
                    input_names=self.input_names, output_names=self.output_names, x0=self.x0,
                    u0=self.u0, method=self.method, error_estimate=self.error_estimate)
        args.update(changes)
        A, B, C, D = args.pop("A"), args.pop("B"), args.pop("C"), args.pop("D")
        return LinearSystem(A, B, C, D, **args)


def _names(names, n, prefix, what) -> tuple:
    if names is None:
        return tuple(f"{prefix}{k + 1}" for k in range(n))
    names = tuple(str(s) for s in names)
    if len(names) != n:
        raise ValueError(ngettext("`{what}` must have {n} names, got {got}.",
                                  "`{what}` must have {n} names, got {got}.", int(n))
                         .format(what=what, n=n, got=len(names)))
    return names


def sorted_by_real_part(values: np.ndarray) -> np.ndarray:
    """Eigenvalues by real part, then imaginary part; real if none has an imaginary part."""
    values = np.asarray(values)
    order = np.lexsort((values.imag, values.real))
    out = values[order]
    return out.real if np.all(out.imag == 0) else out


def pbh_test(A: np.ndarray, B: np.ndarray, check: Callable[[complex], bool]) -> bool:
    """Popov-Belevitch-Hautus: ``[A - lam I, B]`` has full rank at every eigenvalue `check` picks."""
    n = A.shape[0]
    if n == 0:
        return True
    scale = max(1.0, float(np.linalg.norm(A, 2)), float(np.linalg.norm(B, 2)) if B.size else 0.0)
    for lam in np.linalg.eigvals(A):
        if not check(complex(lam)):
            continue
        s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        # MATLAB's rank tolerance, max(size) * eps * norm
        if s[-1] <= max(n, n + B.shape[1]) * _EPS * scale * 10:
            return False
    return True


# -- linearize ----------------------------------------------------------------------------


def linearize(model, x0, u0=None, t: float = 0.0, *, method: str = "auto") -> LinearSystem:
    """Linearize ``dx/dt = f(t, x, u)`` (and the outputs, if any) about ``(x0, u0)``.

    Parameters
    ----------
    model : Model
        Any dynalab model (``model.rhs(t, x, u)``).
    x0 : array_like, shape (n_states,)
        Operating state, in the units of ``model.state_units``. Usually an
        equilibrium (`dynalab.control.equilibrium`); any point is accepted
        (then ``f(x0, u0) != 0`` and the model is the tangent one).
    u0 : array_like, shape (n_inputs,), optional
        Operating input. Default zeros (not the model's default signal).
    t : float, optional
        Time (s) for models with explicit time dependence. Default 0.
    method : {"auto", "symbolic", "complex-step", "finite-difference"}, optional
        ``"auto"`` (default) takes the first of the three that applies (see
        the module docstring). Asking for a method that does not apply to the
        model raises `ValueError`.

    Returns
    -------
    LinearSystem
        ``A`` (n x n), ``B`` (n x m); ``C``, ``D`` are the output Jacobians for
        models with named outputs (``from_equations(..., outputs=...)``), else
        the identity and zeros. Names from the model; ``x0``, ``u0``,
        ``method``, ``error_estimate`` recorded.

    Examples
    --------
    >>> from dynalab.models import FurutaPendulum
    >>> sys = linearize(FurutaPendulum(), [0, 0, 0, 0])
    >>> sys.method, sys.is_controllable()
    ('complex-step', True)
    """
    if method not in METHODS:
        raise ValueError(_("`method` must be one of {choices}, got {method!r}.")
                         .format(choices=", ".join(METHODS), method=method))
    n, m = model.n_states, model.n_inputs
    x0 = _checks.vector(x0, "x0", n) if np.ndim(x0) else _checks.vector(np.atleast_1d(x0), "x0", n)
    u0 = np.zeros(m) if u0 is None else _checks.vector(np.atleast_1d(u0) if np.ndim(u0) == 0 and m == 1
                                                      else u0, "u0", m)
    t = float(t)
    n_out = int(getattr(model, "n_outputs", 0) or 0)

    jac = None
    if method in ("auto", "symbolic"):
        jac = _symbolic_jacobian(model, x0, u0, t)
        if jac is None and method == "symbolic":
            raise ValueError(_("linearize: {kind} has no symbolic equations (only models made "
                               "by from_lagrangian or from_equations have them).")
                             .format(kind=type(model).__name__))
        used = "symbolic"
    z0 = np.concatenate([x0, u0])
    if jac is None:
        f = _stacked(model, n, t, n_out)
        fd, fd_err = _richardson(f, z0)
        if method in ("auto", "complex-step"):
            cs = _complex_step(model, n, m, t, n_out, z0)
            if cs is not None:
                # a non-analytic operation (abs, a branch) breaks the complex step silently
                tol = 1e3 * fd_err + 1e-6 * max(1.0, float(np.max(np.abs(fd))))
                if np.max(np.abs(cs - fd), initial=0.0) <= tol:
                    jac, used = cs, "complex-step"
                    err = 4 * _EPS * max(1.0, float(np.max(np.abs(cs[:n]), initial=0.0)))
                elif method == "complex-step":
                    raise ValueError(_("linearize: the complex step disagrees with finite "
                                       "differences (by {difference:.3g}); the model is not "
                                       "analytic at x0 (abs, min/max or a branch?); use "
                                       "method='finite-difference'.")
                                     .format(difference=np.max(np.abs(cs - fd))))
            elif method == "complex-step":
                raise ValueError(_("linearize: {kind} does not accept complex states (its rhs "
                                   "calls math functions or casts to float); use "
                                   "method='finite-difference'.").format(kind=type(model).__name__))
        if jac is None:
            jac, used, err = fd, "finite-difference", fd_err
    else:
        err = 4 * _EPS * max(1.0, float(np.max(np.abs(jac[:n]), initial=0.0)))

    A, B = jac[:n, :n], jac[:n, n:]
    if n_out:
        C, D = jac[n:, :n], jac[n:, n:]
        out_names = tuple(model.output_names)
    else:
        C, D, out_names = None, None, None
    return LinearSystem(A, B, C, D, state_names=model.state_names, input_names=model.input_names,
                        output_names=out_names, x0=x0, u0=u0, method=used, error_estimate=float(err))


def _stacked(model, n: int, t: float, n_out: int) -> Callable[[np.ndarray], np.ndarray]:
    """``z = [x, u] -> [f(t, x, u), y(t, x, u)]`` as a float vector."""

    def f(z):
        x, u = z[:n], z[n:]
        out = np.asarray(model.rhs(t, x, u), dtype=float).reshape(-1)
        if n_out:
            out = np.concatenate([out, np.asarray(model._gen_outputs(t, x.tolist(), u.tolist()),
                                                  dtype=float).reshape(-1)])
        return out

    return f


def _richardson(f: Callable[[np.ndarray], np.ndarray], z0: np.ndarray) -> tuple[np.ndarray, float]:
    """Central differences at ``h, h/2, h/4``, extrapolated to O(h^6); ``(J, error estimate)``."""
    f0 = f(z0)
    cols, err = [], 0.0
    for j in range(z0.size):
        # h near eps^(1/7) balances the O(h^6) truncation against round-off eps |f| / h
        h = _EPS ** (1.0 / 7.0) * max(1.0, abs(z0[j]))
        d = []
        for k in range(3):
            hk = h / 2 ** k
            zp, zm = z0.copy(), z0.copy()
            zp[j] += hk
            zm[j] -= hk
            d.append((f(zp) - f(zm)) / ((zp[j] - z0[j]) + (z0[j] - zm[j])))
        r1 = (4 * d[1] - d[0]) / 3
        r2 = (4 * d[2] - d[1]) / 3
        r = (16 * r2 - r1) / 15
        cols.append(r)
        roundoff = 10 * _EPS * max(1.0, float(np.max(np.abs(f0), initial=0.0))) / (h / 4)
        err = max(err, float(np.max(np.abs(r - r2), initial=0.0)) + roundoff)
    J = np.column_stack(cols) if cols else np.zeros((f0.size, 0))
    return J, err


def _complex_lib() -> SimpleNamespace:
    """The kernel functions (see ``codegen.KERNEL_FUNCTIONS``) that are analytic, for complex numbers."""
    names = ("sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "asinh",
             "acosh", "atanh", "exp", "log", "sqrt", "log10")
    lib = {k: getattr(cmath, k) for k in names}
    lib.update(log2=lambda z: cmath.log(z) / math.log(2.0), expm1=lambda z: cmath.exp(z) - 1.0,
               log1p=lambda z: cmath.log(1.0 + z), pow=lambda a, b: a ** b, pi=math.pi, e=math.e)
    # atan2, hypot, copysign are left out on purpose: they are not analytic
    return SimpleNamespace(**lib)


def _complex_step(model, n: int, m: int, t: float, n_out: int, z0: np.ndarray) -> np.ndarray | None:
    """Complex-step Jacobian of ``[f; y]``, or None when the model refuses complex numbers."""
    kernel = type(model).kernel if getattr(model, "has_kernel", False) else None
    if kernel is not None and n_out == 0:
        lib = _complex_lib()
        c = tuple(model.kernel_constants())

        def g(z):
            return np.array(kernel(list(z[:n]), list(z[n:]), c, lib), dtype=complex)
    elif n_out == 0:
        def g(z):
            return np.asarray(model.rhs(t, z[:n], z[n:]))
    else:
        return None
    cols = []
    try:
        with warnings.catch_warnings():
            # a complex value stored into a float array loses its imaginary part: refuse it
            warnings.simplefilter("error", _ComplexWarning)
            for j in range(z0.size):
                z = z0.astype(complex)
                z[j] += 1j * _H_COMPLEX
                out = g(z)
                if not np.iscomplexobj(out) or out.shape != (n,):
                    return None
                cols.append(out.imag / _H_COMPLEX)
    except (TypeError, ValueError, AttributeError, ArithmeticError, _ComplexWarning):
        return None
    return np.column_stack(cols) if cols else np.zeros((n, 0))


# -- symbolic ---------------------------------------------------------------------------


def _symbolic_jacobian(model, x0, u0, t) -> np.ndarray | None:
    """Exact ``d[f; y]/d[x, u]`` from a derived model's sympy equations, or None."""
    derivation = type(model).__dict__.get("derivation") or getattr(type(model), "derivation", None)
    system = getattr(type(model), "system", None)
    if derivation is None and system is None:
        return None
    import sympy as sp

    num = lambda v: sp.Float(repr(float(v)), 30)  # noqa: E731  (the exact double, as 30 digits)
    pvals = [model.params[p.name] for p in model.parameters]
    n = len(x0)
    if system is not None:
        zsyms = list(system.states) + list(system.inputs)
        values = {s: num(v) for s, v in zip(system.parameters, pvals)}
        values[system.time] = num(t)
        exprs = sp.Matrix(list(system.derivatives) + list(system.outputs))
        J = exprs.jacobian(zsyms)
        point = dict(values)
        point.update({s: num(v) for s, v in zip(zsyms, np.concatenate([x0, u0]))})
        return _evaluate(J, point)
    from sympy.physics.mechanics import dynamicsymbols

    T = dynamicsymbols._t
    k = len(derivation.coordinates)
    qs = [sp.Dummy(f"q{i}") for i in range(k)]
    dqs = [sp.Dummy(f"dq{i}") for i in range(k)]
    us = [sp.Dummy(f"u{i}") for i in range(len(derivation.inputs))]
    plain = {}
    for qi, dq, q in zip(derivation.coordinates, dqs, qs):
        plain[qi.diff(T)] = dq  # before qi itself: xreplace matches the outer node first
        plain[qi] = q
    plain.update(dict(zip(derivation.inputs, us)))
    params = {s: num(v) for s, v in zip(derivation.parameters, pvals)}
    M = derivation.mass_matrix.xreplace(plain).xreplace(params)
    F = derivation.forcing.xreplace(plain).xreplace(params)
    zsyms = qs + dqs + us
    point = {s: num(v) for s, v in zip(zsyms, np.concatenate([x0, u0]))}
    point[T] = num(t)
    # d(M^-1 F)/dz = M^-1 (dF/dz - dM/dz qdd), qdd = M^-1 F, all at the point
    Mn = sp.Matrix(M.xreplace(point)).evalf(30)
    Fn = sp.Matrix(F.xreplace(point)).evalf(30)
    qdd = Mn.LUsolve(Fn)
    rows = sp.zeros(k, len(zsyms))
    for j, z in enumerate(zsyms):
        dF = sp.Matrix(F.diff(z).xreplace(point)).evalf(30)
        dM = sp.Matrix(M.diff(z).xreplace(point)).evalf(30)
        rows[:, j] = dF - dM * qdd
    acc = Mn.LUsolve(rows)
    J = np.zeros((2 * k, len(zsyms)))
    J[:k, k:2 * k] = np.eye(k)
    J[k:, :] = np.array(acc.evalf(30).tolist(), dtype=float)
    assert J.shape[0] == n
    return J


def _evaluate(J, point) -> np.ndarray:
    import sympy as sp

    out = sp.Matrix(J.xreplace(point)).evalf(30)
    try:
        return np.array(out.tolist(), dtype=float).reshape(J.shape)
    except TypeError:
        raise ValueError(_("linearize: the Jacobian is not finite and real at x0 "
                           "(a singularity?).")) from None
