"""The files a ``dynalab`` run writes: data files first, then the figures of
``--plot``/``--wrap`` and the animations; the summary and a figure error last."""

from __future__ import annotations

import os
import sys

from .cli_common import ANIMATION_FORMATS, DATA_FORMATS, CliError, one_line, wrote_line
from .cli_text import describe_input
from .i18n import _


def write_outputs(result, out_dir, stem, formats, figures=(("", {}),)):
    """Write the data files, then the figures; return the lines and a figure error.

    `figures` lists (file name suffix, keywords of ``result.plot``), one file each.

    Returns
    -------
    lines : list of str
        ``"  wrote <path>"``, with ``(replaced)`` when the file existed.
    error : str or None
        Why a figure could not be drawn (the data files are written by then).
    """
    from .simulate import FigureError

    os.makedirs(out_dir, exist_ok=True)
    lines = []
    ordered = [f for f in formats if f in DATA_FORMATS] + [f for f in formats
                                                           if f not in DATA_FORMATS]
    for fmt in ordered:
        single = fmt in DATA_FORMATS or fmt in ANIMATION_FORMATS
        for suffix, plot_kwargs in ((("", {}),) if single else figures):
            path = os.path.join(out_dir, f"{stem}{suffix}.{fmt}")
            existed = os.path.exists(path)
            if fmt == "csv":
                result.to_csv(path)
            elif fmt == "mat":
                result.to_mat(path)
            elif fmt in ANIMATION_FORMATS:
                try:
                    result.animate(path)
                except FigureError as exc:
                    return lines, str(exc)
            else:
                try:
                    result.plot(path, **plot_kwargs)
                except FigureError as exc:
                    return lines, str(exc)
            lines.append(wrote_line(path, existed))
    return lines, None


def finish_outputs(summary_first, wrote_lines, figure_error) -> int:
    """Print the summary; then a figure error as a `CliError` (the data files are kept)."""
    print(summary_first)
    if figure_error is not None:
        sys.stdout.flush()
        raise CliError(_("{error} (the data files were written)").format(error=figure_error)
                       if wrote_lines else figure_error)
    return 0


def add_plot_flags(p):
    """The figure flags of ``run``: ``--plot`` (which figures) and ``--wrap`` (angles)."""
    p.add_argument("--plot", metavar=_("VIEWS"),
                   help=_("figures, comma-separated: 'time' (states and inputs against t, "
                          "the default: <model>.png) and/or 'phase:X,Y' (phase portrait, state "
                          "Y against state X: <model>_phase.png; more pairs: phase:X,Y,X2,Y2). "
                          "Both: time,phase:th,dth (two files, as two MATLAB figures)"))
    p.add_argument("--wrap", action="store_true",
                   help=_("show angles (states in rad) in (-pi, pi], the line broken at each "
                          "wrap; velocities (rad/s) are never wrapped"))


def plot_figures(args, model, formats):
    """(file suffix, plot keywords) per figure of ``--plot``/``--wrap``, checked before the run."""
    from .plotting import parse_plot_spec

    if (args.plot is not None or args.wrap) and all(f in DATA_FORMATS + ANIMATION_FORMATS
                                                    for f in formats):
        flag = "--plot" if args.plot is not None else "--wrap"
        raise CliError(_("{flag} is for figures: add png, svg or pdf to --format")
                       .format(flag=flag))
    try:
        views = parse_plot_spec("time" if args.plot is None else args.plot, model.state_names)
    except ValueError as exc:
        raise CliError(f"--plot: {one_line(exc)}") from None  # i18n: not translated (names)
    # for the title: what was typed, or the model's default in short form
    label = args.u
    if label is None and model.n_inputs:
        text = describe_input(model.default_u, model.n_inputs)
        label = text if isinstance(text, str) else ", ".join(text)
    base = {"wrap": args.wrap, "input_label": label}
    return tuple(("", base) if kind == "time" else ("_phase", {**base, "phase": pairs})
                 for kind, pairs in views)
