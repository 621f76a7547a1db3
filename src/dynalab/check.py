"""Is a run converged? Compare it with the same run at much tighter tolerances.

With ode45's default tolerances (RelTol 1e-3) a sensitive system, such as the
Furuta pendulum released near upright, leaves its true trajectory after about a
second and is wholly different later, while its curves still look smooth. The
check makes that visible: it solves the run again with both tolerances 1000x
tighter, compares the two at the run's own output times, and says from when a
state leaves a band of 1% of its range.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .i18n import _
from .solvers.step_control import ABSTOL_DEFAULT, RELTOL_DEFAULT

__all__ = ["ConvergenceCheck", "compare_runs", "reference_options", "cannot_check"]

#: Defaults of the check: tighten both tolerances by this factor ...
TIGHTEN = 1000.0
#: ... and call a state converged while it stays within this fraction of its range.
BAND = 0.01
#: The tightest RelTol a reference run may have: below 100 eps round-off dominates (the
#: solvers warn there too), so a reference tighter than this is no better a reference.
RTOL_FLOOR = 100 * np.finfo(float).eps
#: A reference less than this many times tighter than the run is no check at all.
MIN_TIGHTEN = 10.0


@dataclass
class ConvergenceCheck:
    """The verdict of a convergence check, attached to a run as ``res.check``.

    Attributes
    ----------
    converged : bool
        Every state stays within ``band`` (a fraction of its range over the
        reference run) of the reference at every output time.
    diverges_at : float or None
        The first output time (s) at which a state leaves its band.
    first_state : str or None
        The state that leaves first.
    max_deviation : dict
        Largest absolute difference from the reference, per state name.
    band : float
        The fraction of each state's range used as threshold (default 0.01).
    band_abs : dict
        The resulting absolute threshold per state (in the state's unit).
    tighten : float
        How much tighter the reference run's tolerances were (default 1000).
        When the run's RelTol is so tight that ``RelTol / tighten`` would fall below
        ``RTOL_FLOOR`` (100 eps), the reference is made as tight as that floor and
        ``tighten`` is the factor really used.
    reference : SimulationResult or None
        The reference run (its dense output gives the values compared); None when
        the check could not be made (``checked`` False).
    energy_drift : float or None
        For models with an energy: the largest change of the reference run's
        energy over the part of the run where it should be conserved (no input,
        no friction), relative to the energy exchanged in the run (the largest
        kinetic energy, or the swing of the potential energy); None if there is
        no such part.
    energy_drift_from : float or None
        Where that part starts (s).
    """

    converged: bool
    diverges_at: Optional[float]
    first_state: Optional[str]
    max_deviation: dict
    band: float
    band_abs: dict
    tighten: float
    reference: object = field(repr=False)
    energy_drift: Optional[float] = None
    energy_drift_from: Optional[float] = None
    #: False when the run's tolerances leave no room for a tighter reference (see
    #: :func:`reference_options`): then ``converged`` is False and nothing was compared.
    checked: bool = True
    limit_reason: str = ""
    #: The run's RelTol when no check could be made (`limit_reason` says it in English).
    limit_rtol: Optional[float] = None

    def verdict(self) -> str:
        """One line for a student: "converged", from when it is not, or why no check."""
        if not self.checked:
            return (_("cannot check: tolerances already at the limit ({reason})")
                    .format(reason=self.limit_text()))
        if self.converged:
            return (_("converged: every state within {band:g}% of its range of a run "
                      "{tighten:g}x tighter").format(band=100 * self.band, tighten=self.tighten))
        return (_("not converged after t = {t:.3g} s ({state} leaves the {band:g}% band): "
                  "tighten RelTol").format(t=self.diverges_at, state=self.first_state,
                                           band=100 * self.band))

    def limit_text(self) -> str:
        """Why no check could be made (`limit_reason`), in the current language."""
        if self.limit_rtol is None:
            return self.limit_reason
        return (_("RelTol = {rtol:g}; a reference {tighten:g}x tighter would be below "
                  "100*eps = {floor:.2g}")
                .format(rtol=self.limit_rtol, tighten=self.tighten, floor=RTOL_FLOOR))


def reference_options(options, tighten=TIGHTEN):
    """The run's options with RelTol and AbsTol divided by ``tighten`` (defaults 1e-3, 1e-6).

    Returns
    -------
    options : OdeOptions or None
        None when no reference at least ``MIN_TIGHTEN`` times tighter than the run
        fits above ``RTOL_FLOOR``: a check would compare the run with itself.
    factor : float
        The factor used: ``tighten``, or less where RelTol reaches ``RTOL_FLOOR``.
    """
    from .options import odeset

    rtol = options.RelTol if options is not None and options.RelTol is not None else RELTOL_DEFAULT
    atol = options.AbsTol if options is not None and options.AbsTol is not None else ABSTOL_DEFAULT
    factor = min(float(tighten), rtol / RTOL_FLOOR)
    if factor < MIN_TIGHTEN:
        return None, factor
    base = odeset() if options is None else options
    return odeset(base, RelTol=rtol / factor, AbsTol=np.asarray(atol) / factor), factor


def cannot_check(result, options, band=BAND, tighten=TIGHTEN) -> ConvergenceCheck:
    """The verdict for a run whose tolerances leave no room for a tighter reference."""
    rtol = options.RelTol if options is not None and options.RelTol is not None else RELTOL_DEFAULT
    reason = (f"RelTol = {rtol:g}; a reference {tighten:g}x tighter would be below "
              f"100*eps = {RTOL_FLOOR:.2g}")
    return ConvergenceCheck(converged=False, diverges_at=None, first_state=None,
                            max_deviation={}, band=band, band_abs={}, tighten=tighten,
                            reference=None, checked=False, limit_reason=reason,
                            limit_rtol=float(rtol))


def _conservative_part(model, result):
    """Index from which no input acts and no friction dissipates (or None)."""
    if not hasattr(model, "friction") or not hasattr(model, "n_dof"):
        return None
    n = model.n_dof
    dq = result.x[:, n:]
    try:
        friction = np.array([model.friction(v) for v in dq])
        forces = np.array([model.input_forces(u) for u in result.u]) if result.u.shape[1] \
            else np.zeros_like(friction)
    except (NotImplementedError, TypeError, ValueError):
        return None
    active = np.any(friction != 0, axis=1) | np.any(forces != 0, axis=1)
    if active[-1]:
        return None
    if not active.any():
        return 0
    return int(np.flatnonzero(active)[-1]) + 1


def _energy_scale(model, x):
    """The energy that moves around in the run: max kinetic energy or swing of potential.

    (The total energy itself can be near 0 by the choice of the potential's zero.)
    """
    n = model.n_dof
    kinetic = [model.kinetic_energy(row[:n], row[n:]) for row in x]
    potential = [model.potential_energy(row[:n]) for row in x]
    return max(float(np.max(kinetic)), float(np.ptp(potential)), 1e-300)


def compare_runs(result, reference, band=BAND, tighten=TIGHTEN) -> ConvergenceCheck:
    """Compare ``result`` with ``reference`` (a tighter run) at ``result``'s times."""
    if not 0 < band < 1:
        raise ValueError(_("band must be a fraction between 0 and 1, got {band!r}")
                         .format(band=band))
    names = list(result.model.state_names)
    ref_x = np.asarray(reference(result.t), dtype=float)
    deviation = np.abs(result.x - ref_x)
    extent = np.ptp(reference.x, axis=0)
    # A state that hardly moves is measured against its size instead (or 1e-12).
    fallback = np.maximum(np.max(np.abs(reference.x), axis=0), 1e-12)
    extent = np.where(extent > 1e-9 * fallback, extent, fallback)
    threshold = band * extent
    outside = deviation > threshold
    diverges_at = first_state = None
    if outside.any():
        row = int(np.flatnonzero(outside.any(axis=1))[0])
        diverges_at = float(result.t[row])
        first_state = names[int(np.argmax(deviation[row] / threshold))]
    drift = drift_from = None
    model = result.model
    if getattr(model, "has_energy", False):
        start = _conservative_part(model, reference)
        if start is not None and start < len(reference.t) - 1:
            energy = np.asarray(model.energy(reference.x[start:]), dtype=float)
            scale = _energy_scale(model, reference.x)
            drift = float(np.max(np.abs(energy - energy[0])) / scale)
            drift_from = float(reference.t[start])
    return ConvergenceCheck(
        converged=diverges_at is None, diverges_at=diverges_at, first_state=first_state,
        max_deviation={n: float(d) for n, d in zip(names, deviation.max(axis=0))},
        band=band, band_abs={n: float(v) for n, v in zip(names, threshold)}, tighten=tighten,
        reference=reference, energy_drift=drift, energy_drift_from=drift_from)
