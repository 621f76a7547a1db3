"""The few lines where the generated Python loop and the compiled (numba) loop differ.

:func:`dynalab.solvers.fast.integrator_source` writes one adaptive loop; its
coefficients, stages, error norm, accept/reject decision and step law are the same
text for both loops. A :class:`Dialect` supplies only what differs: the signature,
how an accepted step is stored, the guard around a failed evaluation, the monitor's
checkpoint, ``spacing``, the stop codes, the step law's power and the return value.

Python (:data:`PYTHON`): the loop of today, byte for byte (``tests/test_compiled_parity.py``
keeps hashes of its text). numba (:data:`NUMBA`, see ``docs/compiled-loop-design.md``):

* the arguments are tuples and one array (``times``); no ``f``, ``ufun`` nor ``monitor``;
* a step is a row of a preallocated ``(cap, width)`` array that doubles when full;
* no ``try`` (numba cannot compile the re-raise): a failed evaluation gives inf or nan
  (IEEE arithmetic), which fails the attempt through the error norm, as the exception does;
* at a checkpoint the loop returns its resume state with the stop code :data:`CHECK`
  and the caller runs the monitor in Python, then calls the loop again;
* ``(1.0 / err) ** exponent`` is libm's ``pow`` called through a symbol of ours, so that LLVM
  cannot rewrite it (``x ** 0.25`` into square roots).
"""

from __future__ import annotations

from dataclasses import dataclass

from .step_control import STOP_CODES

__all__ = ["Dialect", "PYTHON", "NUMBA", "CHECK"]

#: The compiled loop's stop code for "a monitor checkpoint: call the monitor, then resume".
CHECK = len(STOP_CODES)


def _names(prefix: str, n: int) -> str:
    return ", ".join(f"{prefix}{i}" for i in range(n))


@dataclass(frozen=True)
class Dialect:
    """How one loop writes the lines that differ (``compiled``: the numba loop)."""

    name: str
    compiled: bool

    def signature(self) -> str:
        """The loop's ``def`` line."""
        if self.compiled:
            return ("def integrate(t0, tf, x, k0, dt, direction, rtol, atol, maxstep, times,"
                    " __c, __u, comp, rejected, next_out, max_attempts, max_accepted,"
                    " checkpoint, cap):")
        return ("def integrate(f, t0, tf, x, k0, dt, direction, rtol, atol, maxstep, spacing,"
                " times, __c=None, __u=None, ufun=None, comp=0.0, rejected=0, next_out=1,"
                " max_attempts=1000000, max_accepted=1000000, monitor=None, checkpoint=0):")

    def stop(self, code) -> str:
        """A stop code as the loop writes it: a string (Python) or its index (compiled)."""
        return str(STOP_CODES.index(code)) if self.compiled else repr(code)

    def counters(self) -> str:
        """The counters' first values (and the step size the monitor saw, compiled)."""
        line = f"attempts = 0; accepted = 0; stop = {self.stop(None)}"
        return line + "; h_seen = 0.0" if self.compiled else line

    def steps_setup(self, width: int) -> str:
        """Where the accepted steps go."""
        if self.compiled:
            return f"steps = np.empty((cap, {width})); m = 0"
        return f"steps = []; append = steps.append; pack = Struct('{width}d').pack"

    def store_step(self, flat: list, indent: str) -> list:
        """Lines storing one accepted step's row (``flat``: its values' names)."""
        if not self.compiled:
            return [f"{indent}append(pack({', '.join(flat)}))"]
        out = [f"{indent}if m == steps.shape[0]:",
               f"{indent}    bigger = np.empty((2 * m, steps.shape[1])); bigger[:m] = steps;"
               " steps = bigger"]
        out += [f"{indent}steps[m, {j}] = {value}" for j, value in enumerate(flat)]
        return out + [f"{indent}m += 1"]

    def guarded(self, lines: list) -> list:
        """The stages and error norm (unindented ``lines``) with the failed-evaluation guard."""
        if self.compiled:
            return ["        " + line for line in lines]
        # The stages and the error norm run in a try block (free in CPython >= 3.11 unless it
        # raises): where Python's floats raise (overflow, 1/0, math domain) IEEE arithmetic
        # gives inf or nan, and the step fails and shrinks, as in the NumPy loop and Octave.
        return (["        try:"] + ["            " + line for line in lines]
                + ["        except Exception as exc:",
                   "            if not __failed(exc): raise",
                   "            err = __nan"])

    def checkpoint(self, n: int) -> str:
        """The monitor at a checkpoint (the line after the MaxSteps test)."""
        if self.compiled:
            return f"            stop = {CHECK}; h_seen = dt"
        return ("            checkpoint = max_attempts if monitor is None else "
                "monitor(t_old, accepted, attempts, dt, (" + _names("x", n) + ",))")

    def spacing(self) -> str:
        """eps(x): ``math.ulp`` handed in (Python), ``np.spacing`` (compiled)."""
        return "np.spacing" if self.compiled else "spacing"

    def power(self) -> str | None:
        """How the step law writes ``a ** b`` (None: ``**``)."""
        return "__libm_pow" if self.compiled else None

    def end_of_attempt(self) -> list:
        """After the next step size is set: return to the monitor (compiled)."""
        return [f"        if stop == {CHECK}: break"] if self.compiled else []

    def returned(self, n: int) -> str:
        """The loop's return line."""
        k0 = "(" + _names("k0_", n) + ",)"
        if self.compiled:
            return ("    return steps, m, attempts, accepted, stop, t_old, dt, comp, rejected,"
                    f" next_out, h_seen, ({_names('x', n)},), {k0}")
        return f"    return steps, attempts, accepted, stop, t_old, {k0}"


PYTHON = Dialect("python", compiled=False)
NUMBA = Dialect("numba", compiled=True)
