"""Which loop runs a problem, decided once for ``simulate`` and ``sweep``.

Three loops take Octave's ode45/ode23 steps (:mod:`.adaptive`'s NumPy loop, the generated
scalar loop of :mod:`.fast`, the vectorised loop of :mod:`.vectorised`); other solvers run
their own. :func:`choose_loop` says which one a run of a model takes, from the solver, the
options, the model (its scalar form and kernel) and the input; ``dynalab.simulate`` runs
its answer, and ``dynalab.sweep`` vectorises exactly the runs it says are vectorisable, so
that each variant takes the steps, with the same numbers, of its own single run.
"""

from __future__ import annotations

from ..i18n import _
from . import compiled, fast
from .adaptive import LOOPS
from .ode23 import ODE23
from .ode45 import ODE45

__all__ = ["LoopChoice", "choose_loop", "LOOP_METHODS"]

#: The solvers whose steps the generated scalar loop (and a sweep's vectorised loop) take.
LOOP_METHODS = {"ode45": ODE45, "ode23": ODE23}


class LoopChoice:
    """Which loop runs a problem: what :func:`choose_loop` decides, once.

    Attributes
    ----------
    loop : {"scalar", "numpy", "solver"}
        "scalar": the generated loop of :mod:`dynalab.solvers.fast`; "numpy": the NumPy
        loop of ode45/ode23 (every option); "solver": another solver's own.
    method : AdaptiveMethod or None
        The embedded pair of ode45 and ode23.
    f : callable or None
        The model's scalar form ``f(t, x) -> list`` for "scalar"; None there means the
        loop calls the model's NumPy ``rhs`` (a model without a scalar form).
    kernel : tuple or None
        ``(kernel, c, u_const, ufun)`` (``Model.kernel_spec``): the kernel the scalar
        loop pastes in.
    backend : {"python", "numba", "auto"}
        Who runs the scalar loop (:mod:`dynalab.solvers.compiled`): "python", the generated
        Python loop; "numba", the compiled loop; "auto", the compiled loop if it is in
        memory or verified in the disk cache when the run starts (numba already imported,
        a kernel, a constant input), else the Python loop.
    """

    __slots__ = ("loop", "method", "f", "kernel", "backend")

    def __init__(self, loop: str, method=None, f=None, kernel=None, backend="python"):
        self.loop, self.method, self.f, self.kernel = loop, method, f, kernel
        self.backend = backend

    def __repr__(self) -> str:
        return (f"LoopChoice(loop={self.loop!r}, method={getattr(self.method, 'name', None)!r}, "
                f"kernel={self.kernel is not None}, backend={self.backend!r})")

    @property
    def vectorisable(self) -> bool:
        """Whether a sweep can take such runs together (:func:`dynalab.sweep`): the scalar
        loop with the model's kernel and a constant input."""
        return self.loop == "scalar" and self.kernel is not None and self.kernel[3] is None


def choose_loop(model, solver, options, u, loop: str = "auto",
                backend: str = "auto") -> LoopChoice:
    """Decide which loop runs ``model`` with input ``u`` under ``solver`` and ``options``.

    Parameters
    ----------
    model : Model
    solver : str or None
        A solver's name, as ``dynalab.simulate`` takes it (None: a user's solver
        function, which runs as given).
    options : OdeOptions or None
    u : Input
        From :func:`dynalab.signals.as_input`.
    loop : {"auto", "numpy", "scalar"}
        As in :func:`dynalab.ode45`: "auto" is the scalar loop where it fits (ode45 or
        ode23, at most ``fast.MAX_FAST_STATES`` states, no Events, OutputFcn, Mass nor
        NonNegative), else the NumPy loop.
    backend : {"auto", "numba", "python"}
        Who runs the scalar loop (:data:`dynalab.solvers.compiled.BACKENDS`): "numba" raises
        one line when the run cannot take the compiled loop or numba is missing.

    Returns
    -------
    LoopChoice
    """
    if not isinstance(loop, str) or loop not in LOOPS:
        raise ValueError(_("loop must be one of {choices}, got {loop!r}")
                         .format(choices=", ".join(map(repr, LOOPS)), loop=loop))
    compiled.check_backend(backend)
    method = LOOP_METHODS.get(solver.lower()) if isinstance(solver, str) else None
    if method is None and backend == "numba":
        compiled.check_numba_run(None, model.n_states, False, solver_fits=False)
    if method is None:
        if loop != "auto":
            if isinstance(solver, str):
                raise ValueError(_("loop={loop!r} is for ode45 and ode23, not {solver!r}")
                                 .format(loop=loop, solver=solver))
            raise ValueError(_("loop={loop!r} is for ode45 and ode23, not a solver function")
                             .format(loop=loop))
        return LoopChoice("solver")
    fits = fast.scalar_loop_fits(options, model.n_states)
    if loop == "scalar" and not fits:
        raise ValueError(fast.scalar_loop_refused())
    if backend == "numba" and (loop == "numpy" or not fits):
        compiled.check_numba_run(None, model.n_states, False)
    if loop == "numpy" or not fits:
        return LoopChoice("numpy", method)
    f = model.scalar_rhs(u)  # None for models without a scalar form
    # With a kernel the loop runs its body inline; f (the same numbers, with the model's
    # own checks, e.g. a mass matrix that is not positive definite) gives the first slope.
    kernel = model.kernel_spec(u) if f is not None and hasattr(model, "kernel_spec") else None
    if backend == "numba":
        compiled.check_numba_run(kernel, model.n_states, True)
    elif backend == "auto" and not (compiled.numba_imported() and kernel is not None):
        backend = "python"  # (the compiled loop cannot be in memory)
    return LoopChoice("scalar", method, f, kernel, backend)
