"""Which panels a figure has: the ``--plot`` views (`parse_plot_spec`), the input
panels and the phase pairs, each name checked against the model."""

from __future__ import annotations

from ..i18n import _

__all__ = ["PLOT_VIEWS", "parse_plot_spec", "chosen_inputs", "phase_pairs"]

#: Time-plot view and phase-portrait view names of :func:`parse_plot_spec`.
PLOT_VIEWS = ("time", "phase")


def parse_plot_spec(text: str, state_names) -> list[tuple[str, list]]:
    """Read the command line's ``--plot`` text into figure views.

    Parameters
    ----------
    text : str
        Comma-separated: ``time`` (states and inputs against time) and/or
        ``phase:X,Y`` (state Y against state X); more pairs follow the first:
        ``phase:th0,dth0,th1,dth1``. Example: ``time,phase:th,dth``.
    state_names : sequence of str
        The model's states (the names a pair may use).

    Returns
    -------
    list of (str, list)
        ``("time", [])`` and/or ``("phase", [(X, Y), ...])``, in the order given.

    Raises
    ------
    ValueError
        One line naming what is wrong and what was expected.
    """
    names = list(state_names)
    expected = _("expected time, phase:X,Y (states X and Y) or both, e.g. time,phase:th,dth")
    tokens = [item.strip() for item in str(text).split(",")]
    if not text or not text.strip() or any(not item for item in tokens):
        raise ValueError(_("{expected}; got {got!r}").format(expected=expected, got=text))
    views: list[tuple[str, list]] = []
    pending: list[str] | None = None  # the states of the phase view being read
    for token in tokens + [None]:
        if token is not None and pending is not None and token != "time" \
                and not token.startswith("phase:"):
            pending.append(token)
            continue
        if pending is not None:  # the phase view ends here: check its pairs
            if len(pending) % 2:
                raise ValueError(_("phase: expected pairs of states X,Y, got {got!r} (an odd "
                                   "number of names)").format(got=",".join(pending)))
            for name in pending:
                if name not in names:
                    raise ValueError(_("phase: {name!r} is not a state; valid: {valid}")
                                     .format(name=name, valid=", ".join(names)))
            views.append(("phase", list(zip(pending[::2], pending[1::2]))))
            pending = None
        if token is None:
            break
        if token == "time":
            views.append(("time", []))
        elif token.startswith("phase:") and token[len("phase:"):].strip():
            pending = [token[len("phase:"):].strip()]
        else:
            raise ValueError(_("unknown view {token!r}; {expected}")
                             .format(token=token, expected=expected))
    kinds = [kind for kind, _pairs in views]
    if len(set(kinds)) != len(kinds):
        raise ValueError(_("each view once (put all phase pairs after one phase:); got {got!r}")
                         .format(got=text))
    return views


def chosen_inputs(model, states, inputs) -> list[int]:
    """The input panels of a time plot (indices): all, none or those named."""
    names = list(model.input_names)
    if inputs is None:
        inputs = states is None
    if inputs is True:
        return list(range(len(names)))
    if inputs is False:
        return []
    chosen = [inputs] if isinstance(inputs, str) else list(inputs)
    for name in chosen:
        if name not in names:
            valid = ", ".join(names) if names else _("none (the model has no inputs)")
            raise ValueError(_("inputs: {name!r} is not an input of {model}; valid: {valid}")
                             .format(name=name, model=model.name, valid=valid))
    return [names.index(name) for name in chosen]


def phase_pairs(model, phase) -> list[tuple[int, int]]:
    """``phase`` as state index pairs ``(X, Y)``, every name checked."""
    names = list(model.state_names)
    if isinstance(phase, str) or (len(phase) == 2 and all(isinstance(p, str) for p in phase)):
        pairs = [phase]
    else:
        pairs = list(phase)
    out = []
    for pair in pairs:
        if isinstance(pair, str) or len(pair) != 2:
            raise ValueError(_("phase: expected a pair of state names (X, Y) or a list of "
                               "pairs, got {got!r}").format(got=pair))
        for name in pair:
            if name not in names:
                raise ValueError(_("phase: {name!r} is not a state of {model}; valid: {valid}")
                                 .format(name=name, model=model.name, valid=", ".join(names)))
        out.append((names.index(pair[0]), names.index(pair[1])))
    if not out:
        raise ValueError(_("phase: expected at least one pair of state names (X, Y)"))
    return out
