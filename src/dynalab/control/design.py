"""State-feedback design: LQR (continuous and discrete) and pole placement.

MATLAB's conventions throughout: the control law is ``u = -K x`` (about an
operating point, ``u = -K (x - x_ref) + u_ref``: see
`dynalab.control.StateFeedback`), and

* ``K, S, E = lqr(A, B, Q, R, N)`` minimizes
  ``J = integral (x' Q x + u' R u + 2 x' N u) dt`` with
  ``K = R^-1 (B' S + N')``, ``S`` the stabilizing solution of
  ``A' S + S A - (S B + N) R^-1 (B' S + N') + Q = 0`` and ``E = eig(A - B K)``;
* ``K, S, E = dlqr(A, B, Q, R, N)`` minimizes
  ``J = sum (x' Q x + u' R u + 2 x' N u)`` with
  ``K = (B' S B + R)^-1 (B' S A + N')`` and ``E = eig(A - B K)``;
* ``K = place(A, B, poles)`` gives ``eig(A - B K) = poles``.

References
----------
.. [1] K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton
   University Press, 2021, sec. 7.2 (eigenvalue assignment), 7.5 (LQR).
.. [2] The MathWorks, ``lqr``, ``dlqr`` and ``place`` reference pages (the
   conventions above); GNU Octave's control package follows them.
.. [3] J. Kautsky, N. K. Nichols, P. Van Dooren, "Robust pole assignment in
   linear state feedback", Int. J. Control 41(5), 1985, 1129-1155; A. L. Tits,
   Y. Yang, "Globally convergent algorithms for robust pole assignment by
   state feedback", IEEE Trans. Autom. Control 41(10), 1996 (the methods of
   `scipy.signal.place_poles`).
"""

from __future__ import annotations

import numpy as np

from ..i18n import _, ngettext
from . import _checks
from .linear import LinearSystem, pbh_test, sorted_by_real_part

__all__ = ["lqr", "dlqr", "place"]


def _system_args(name: str, args: tuple, want: int) -> tuple:
    """``(A, B, *rest)`` from ``(sys, *rest)`` or ``(A, B, *rest)``; `want` = count of rest."""
    if args and isinstance(args[0], LinearSystem):
        sys = args[0]
        rest = args[1:]
        A, B, dt = sys.A, sys.B, sys.dt
    else:
        if len(args) < 2:
            raise TypeError(_("{name}: give (A, B, ...) or (sys, ...).").format(name=name))
        A, B, rest, dt = args[0], args[1], args[2:], None
    if not want[0] <= len(rest) <= want[1]:
        raise TypeError(_("{name}: expected {low} to {high} arguments after A, B (or sys), "
                          "got {got}.").format(name=name, low=want[0], high=want[1], got=len(rest)))
    A = _checks.square(A, "A")
    n = A.shape[0]
    if n == 0:
        raise ValueError(_("{name}: `A` is empty.").format(name=name))
    B = _checks.matrix(B, "B", rows=n)
    if B.shape[1] == 0:
        raise ValueError(_("{name}: `B` has no columns (the system has no input).").format(name=name))
    return (A, B, *rest), dt


def _weights(name, A, B, Q, R, N):
    n, m = B.shape
    Q = _checks.symmetric(Q, "Q", n)
    R = _checks.symmetric(R, "R", m)
    N = np.zeros((n, m)) if N is None else _checks.matrix(N, "N", rows=n, cols=m)
    try:
        np.linalg.cholesky(R)
    except np.linalg.LinAlgError:
        raise ValueError(_("{name}: `R` must be positive definite.").format(name=name)) from None
    # the cost must be nonnegative: [[Q, N], [N', R]] >= 0, i.e. Q - N R^-1 N' >= 0
    Qs = Q - N @ np.linalg.solve(R, N.T)
    scale = max(1.0, float(np.max(np.abs(Q))))
    if np.min(np.linalg.eigvalsh(0.5 * (Qs + Qs.T))) < -1e-10 * scale:
        raise ValueError(_("{name}: `Q` (less N R^-1 N') must be positive semidefinite.")
                         .format(name=name))
    return Q, R, N


def lqr(*args):
    """Continuous-time linear-quadratic regulator, MATLAB's ``[K, S, E] = lqr(A, B, Q, R, N)``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix (or give a continuous `LinearSystem` ``sys`` in place of ``A, B``).
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight, symmetric positive semidefinite (units: 1 / state unit^2).
    R : array_like, shape (m, m)
        Input weight, symmetric positive definite (1 / input unit^2).
    N : array_like, shape (n, m), optional
        Cross weight. Default zeros.

    Returns
    -------
    K : ndarray, shape (m, n)
        The gain of ``u = -K x``: ``K = R^-1 (B' S + N')``.
    S : ndarray, shape (n, n)
        The stabilizing solution of the continuous algebraic Riccati equation.
    E : ndarray, shape (n,)
        Closed-loop eigenvalues ``eig(A - B K)`` (rad/s), sorted by real then imaginary part.

    Raises
    ------
    ValueError
        A matrix of the wrong shape (named), ``R`` not positive definite, ``(A, B)``
        not stabilizable, or no stabilizing solution (``(Q, A)`` with an
        unobservable mode on the imaginary axis).

    Examples
    --------
    >>> K, S, E = lqr([[0, 1], [0, 0]], [[0], [1]], [[1, 0], [0, 0]], 1)
    >>> K.round(6)
    array([[1.      , 1.414214]])
    """
    from scipy.linalg import solve_continuous_are

    (A, B, Q, R, *N), dt = _system_args("lqr", args, (2, 3))
    if dt is not None:
        raise ValueError(_("lqr: the system is discrete-time; use dlqr."))
    Q, R, N = _weights("lqr", A, B, Q, R, N[0] if N else None)
    if not pbh_test(A, B, lambda lam: lam.real >= -1e-10 * max(1.0, np.max(np.abs(A)))):
        raise ValueError(_("lqr: (A, B) is not stabilizable (an unstable mode cannot be moved by "
                           "the inputs)."))
    try:
        S = solve_continuous_are(A, B, Q, R, s=N)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(_("lqr: no stabilizing Riccati solution ({reason}); check that "
                           "Q weights every undamped mode.").format(reason=_first_line(exc))) from None
    K = np.linalg.solve(R, B.T @ S + N.T)
    E = np.linalg.eigvals(A - B @ K)
    if not np.all(np.isfinite(K)) or np.max(E.real) >= 0:
        raise ValueError(_("lqr: no stabilizing Riccati solution; check that Q weights every "
                           "undamped mode."))
    return K, 0.5 * (S + S.T), sorted_by_real_part(E)


def dlqr(*args):
    """Discrete-time linear-quadratic regulator, MATLAB's ``[K, S, E] = dlqr(A, B, Q, R, N)``.

    Parameters
    ----------
    A, B : array_like, shapes (n, n), (n, m)
        ``x[k+1] = A x[k] + B u[k]`` (or a discrete `LinearSystem`, e.g. from
        `LinearSystem.c2d`).
    Q, R, N : array_like
        Weights of ``J = sum x' Q x + u' R u + 2 x' N u``, as in `lqr`.

    Returns
    -------
    K : ndarray, shape (m, n)
        ``K = (B' S B + R)^-1 (B' S A + N')`` for ``u[k] = -K x[k]``.
    S : ndarray, shape (n, n)
        Solution of the discrete algebraic Riccati equation.
    E : ndarray, shape (n,)
        Closed-loop eigenvalues ``eig(A - B K)`` (inside the unit circle).
    """
    from scipy.linalg import solve_discrete_are

    (A, B, Q, R, *N), dt = _system_args("dlqr", args, (2, 3))
    if args and isinstance(args[0], LinearSystem) and dt is None:
        raise ValueError(_("dlqr: the system is continuous-time; discretize it with sys.c2d(Ts) "
                           "or use lqr."))
    Q, R, N = _weights("dlqr", A, B, Q, R, N[0] if N else None)
    if not pbh_test(A, B, lambda lam: abs(lam) >= 1.0 - 1e-10):
        raise ValueError(_("dlqr: (A, B) is not stabilizable (an unstable mode cannot be moved by "
                           "the inputs)."))
    try:
        S = solve_discrete_are(A, B, Q, R, s=N)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(_("dlqr: no stabilizing Riccati solution ({reason}).")
                         .format(reason=_first_line(exc))) from None
    K = np.linalg.solve(B.T @ S @ B + R, B.T @ S @ A + N.T)
    E = np.linalg.eigvals(A - B @ K)
    if not np.all(np.isfinite(K)) or np.max(np.abs(E)) >= 1:
        raise ValueError(_("dlqr: no stabilizing Riccati solution; check that Q weights every mode "
                           "on the unit circle."))
    return K, 0.5 * (S + S.T), sorted_by_real_part(E)


def place(*args):
    """Pole placement, MATLAB's ``K = place(A, B, p)``: ``eig(A - B K) = p``.

    Parameters
    ----------
    A, B : array_like, shapes (n, n), (n, m)
        (or a `LinearSystem` in their place). ``(A, B)`` must be controllable.
    poles : array_like, shape (n,)
        Desired closed-loop eigenvalues (rad/s for continuous time); complex
        ones in conjugate pairs; each repeated at most ``rank(B)`` times.

    Returns
    -------
    K : ndarray, shape (m, n)
        For one input the gain is unique (Ackermann's); for several inputs
        `scipy.signal.place_poles` picks a robust one (Tits & Yang's method [3]_), which need not be MATLAB's.
    """
    from scipy.signal import place_poles

    (A, B, poles), _dt = _system_args("place", args, (1, 1))
    n, m = B.shape
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.ndim != 1 or p.size != n:
        raise ValueError(ngettext("place: `poles` must have {n} values (one per state), got shape "
                                  "{shape}.",
                                  "place: `poles` must have {n} values (one per state), got shape "
                                  "{shape}.", int(n)).format(n=n, shape=np.shape(poles)))
    if not np.all(np.isfinite(p)):
        raise ValueError(_("place: `poles` must be finite."))
    if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj()), rtol=1e-12, atol=0):
        raise ValueError(_("place: complex `poles` must come in conjugate pairs."))
    rank = np.linalg.matrix_rank(B)
    for value in p:
        if np.sum(np.isclose(p, value, rtol=1e-12, atol=0)) > rank:
            raise ValueError(ngettext("place: pole {pole:g} is repeated more than rank(B) = {rank} times.",
                                      "place: pole {pole:g} is repeated more than rank(B) = {rank} times.",
                                      int(rank)).format(pole=value, rank=rank))
    if not pbh_test(A, B, lambda lam: True):
        raise ValueError(_("place: (A, B) is not controllable, so its poles cannot all be placed."))
    # conjugate pairs as scipy wants them: exact conjugates
    if np.all(p.imag == 0):
        p = p.real
    try:
        res = place_poles(A, B, p, method="YT")
    except ValueError as exc:
        raise ValueError(_("place: {reason}").format(reason=_first_line(exc))) from None
    return np.asarray(res.gain_matrix, dtype=float)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0].rstrip(".") if text else type(exc).__name__
