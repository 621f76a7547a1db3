"""What `dynalab.simulate` returns: a run with its names, exports and figures.

`SimulationResult` wraps the solver's `OdeResult` with the model's state and input
names and units, the input history, ``to_csv``/``to_mat`` (written atomically: a
failure leaves no half-written file), ``plot`` and ``animate``; `save_figure` writes a
matplotlib figure as PNG, SVG or PDF and names the file on failure (`FigureError`).
"""

from __future__ import annotations

import csv
import os
from typing import Any

import numpy as np

from ._files import atomic_open
from .i18n import _, language
from .models import Model
from .result import OdeResult

__all__ = ["SimulationResult", "FigureError", "FIGURE_FORMATS", "save_figure"]


class SimulationResult:
    """What :func:`simulate` returns: the trajectory with names, units and exports.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times (s).
    x : ndarray, shape (n, n_states)
        States, one column per state in ``model.state_names`` order.
    u : ndarray, shape (n, n_inputs)
        The input at each output time.
    model : Model
    solution : OdeResult
        The solver's own result (``stats``, events, dense output).
    lang : str or None
        The language of ``simulate(..., lang=)`` (None: not given), in which
        :meth:`plot` and :meth:`animate` draw unless told otherwise.
    """

    def __init__(self, model: Model, solution: OdeResult, u_history: np.ndarray, solver: str):
        self.model = model
        self.solution = solution
        self.t = solution.t
        self.x = solution.y
        self.u = u_history
        self.solver = solver
        self.check = None  # a ConvergenceCheck when simulate(..., check=True)
        self.lang = None  # simulate(..., lang=): the language of the figures

    # -- access ---------------------------------------------------------------
    @property
    def stats(self):
        return self.solution.stats

    @property
    def success(self) -> bool:
        return self.solution.success

    @property
    def message(self) -> str:
        return self.solution.message

    @property
    def state_names(self) -> tuple:
        return tuple(self.model.state_names)

    @property
    def input_names(self) -> tuple:
        return tuple(self.model.input_names)

    def __getitem__(self, name: str) -> np.ndarray:
        """A state or input by name: ``res["q1"]``, ``res["tau1"]``, or ``res["t"]``."""
        if name == "t":
            return self.t
        if name in self.state_names:
            return self.x[:, self.state_names.index(name)]
        if name in self.input_names:
            return self.u[:, self.input_names.index(name)]
        valid = ", ".join(("t",) + self.state_names + self.input_names)
        raise KeyError(_("{name!r} is not a state or input of {model}; valid: {valid}")
                       .format(name=name, model=self.model.name, valid=valid))

    def __call__(self, tq):
        """States at any time(s) inside the run (dense output of the solver)."""
        return self.solution(tq)

    def energy(self) -> np.ndarray:
        """Total energy at each output time (J), for models that define it."""
        return np.asarray(self.model.energy(self.x), dtype=float)

    def __repr__(self) -> str:
        return (f"SimulationResult(model={self.model.name!r}, solver={self.solver!r}, "
                f"rows={len(self.t)}, nsteps={self.stats.nsteps}, success={self.success})")

    # -- export -----------------------------------------------------------------
    def columns(self, inputs: bool = True):
        """Column names and the matrix behind :meth:`to_csv`."""
        names = ["t", *self.state_names]
        blocks = [self.t[:, None], self.x]
        if inputs and self.u.shape[1]:
            names += list(self.input_names)
            blocks.append(self.u)
        return names, np.hstack(blocks)

    def to_csv(self, path: str | os.PathLike, inputs: bool = True) -> str:
        """Write ``t``, the states (and inputs) as CSV with a header row.

        Values are written with 17 significant digits, so reading the file
        back gives the same doubles.
        """
        names, data = self.columns(inputs)
        with atomic_open(path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(names)
            for row in data:
                writer.writerow([f"{v:.17g}" for v in row])
        return os.fspath(path)

    def to_mat(self, path: str | os.PathLike) -> str:
        """Write a MATLAB/Octave ``.mat`` file (``load('scara.mat')`` in MATLAB).

        Variables: ``t`` (n x 1), ``x`` (n x n_states), ``u`` (n x n_inputs),
        one variable per state and input by name, ``state_names``,
        ``state_units``, ``input_names``, ``params`` (a struct) and ``stats``.
        """
        from scipy.io import savemat

        data: dict[str, Any] = {
            "t": self.t[:, None], "x": self.x, "u": self.u,
            "state_names": np.array(self.state_names, dtype=object),
            "state_units": np.array(self.model.state_units, dtype=object),
            "input_names": np.array(self.input_names, dtype=object),
            "params": {k: float(v) for k, v in self.model.params.items()},
            "stats": {"nsteps": self.stats.nsteps, "nfailed": self.stats.nfailed,
                      "nfevals": self.stats.nfevals},
            "model": self.model.name, "solver": self.solver,
        }
        for i, name in enumerate(self.state_names):
            data.setdefault(name, self.x[:, i][:, None])
        for i, name in enumerate(self.input_names):
            data.setdefault(name, self.u[:, i][:, None])
        with atomic_open(path, "wb") as handle:
            savemat(handle, data, oned_as="column")
        return os.fspath(path)

    def plot(self, path: str | os.PathLike | None = None, *, lang: str | None = None,
             **kwargs):
        """Plot the run (see :func:`dynalab.plotting.plot_simulation`); save it if ``path``.

        ``res.plot()`` draws the states and inputs against time;
        ``res.plot(wrap=True)`` shows the angles in (-pi, pi];
        ``res.plot(phase=("th", "dth"))`` draws a phase portrait (one or more pairs).
        The other keywords (``states``, ``inputs``, ``title``, ``figsize``, ``dpi``,
        ``input_label``) are those of ``plot_simulation``.

        The figure format follows the suffix of ``path`` (``.png``, ``.svg``, ``.pdf``).
        The file is written atomically: if the figure cannot be drawn, an existing
        file of that name is left as it was.

        Parameters
        ----------
        path : str or path, optional
            Where to save the figure.
        lang : {"en", "es"} or None, optional
            The language of the titles, labels and messages (None: ``self.lang``, the
            one ``simulate(..., lang=)`` was given, else the current language).
        **kwargs
            Those of ``plot_simulation``.

        Raises
        ------
        FigureError
            The figure cannot be drawn (e.g. values near 1e308, whose axis range
            overflows) or saved in that format; the message names the file.
        FileWriteError
            The file cannot be written (full disk, no permission).
        """
        from .plotting import plot_simulation

        with language(lang or getattr(self, "lang", None)):
            fig = plot_simulation(self, **kwargs)
            if path is not None:
                save_figure(fig, path, self.x, dpi=kwargs.get("dpi") or 150)
        return fig

    def animate(self, path: str | os.PathLike | None = None, fps: float = 30,
                speed: float = 1.0, trail: float | None = None, view=None,
                lang: str | None = None, **kwargs):
        """Animate the run in real time; write it to `path` if given.

        Frames are drawn at ``t0 + k * speed / fps`` (s), evaluated through the dense
        output ``res(t)``, with the time shown. Built-in models draw themselves
        (``model.geometry``); other models get their time plot with a moving cursor.

        Parameters
        ----------
        path : str or path, optional
            ``*.gif`` (Pillow), ``*.mp4`` (needs ffmpeg) or ``*.html`` (plays offline),
            written atomically.
        fps : float, optional
            Frames per second (default 30).
        speed : float, optional
            Simulated seconds per second of film (default 1: real time).
        trail : float or None, optional
            Seconds of the traced point's path to show (None: all of it so far; 0: none).
        view : (float, float), "top", "side" or "time", optional
            Elevation and azimuth (degrees) of a 3-D drawing, a 3-D drawing seen flat
            from above or from the side, or "time" for the time plot with a cursor.
        lang : {"en", "es"} or None, optional
            The language of the figure's texts and of the messages (None: ``self.lang``,
            else the current language).
        **kwargs
            ``figsize`` (inches), ``dpi`` (default 100); for controlled runs
            ``reference`` (callable ``t -> state``, or the positions: its dashed path
            and ghost), ``target`` (one state: a ghost), ``plots`` (True, False or
            names: time plots beside the mechanism; default when there is a reference,
            target or hand-over). Hand-overs (``res.switches``) are marked.

        Returns
        -------
        dynalab.animation.Animation
            Displays inline in Jupyter; ``.save(path)``, ``.save_frame(png, k)``.

        Raises
        ------
        ValueError
            A bad argument (the message names it).
        FigureError
            Unknown suffix, or mp4 without ffmpeg.
        FileWriteError
            The file cannot be written.
        """
        from .animation import animate

        with language(lang or getattr(self, "lang", None)):
            return animate(self, path, fps=fps, speed=speed, trail=trail, view=view,
                           **kwargs)


class FigureError(ValueError):
    """A figure cannot be drawn or saved; the message names the file."""


#: Figure formats by file suffix (what ``savefig`` is told explicitly: the temporary
#: file it writes has no meaningful suffix).
FIGURE_FORMATS = ("png", "svg", "pdf")


def save_figure(fig, path, data=None, dpi=150) -> str:
    """Draw `fig` into `path` atomically, in the format of its suffix.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or path
        ``*.png``, ``*.svg`` or ``*.pdf``.
    data : array_like, optional
        The plotted values, only to explain a failure (largest finite magnitude).
    dpi : float, optional

    Returns
    -------
    str
        The path written.

    Raises
    ------
    FigureError
        Unknown suffix, or matplotlib cannot draw the figure.
    FileWriteError
        The file cannot be written.
    """
    path = os.fspath(path)
    fmt = os.path.splitext(path)[1].lstrip(".").lower()
    if fmt not in FIGURE_FORMATS:
        raise FigureError(_("cannot draw the figure {path}: unknown format {fmt!r} (use {use})")
                          .format(path=path, fmt=fmt,
                                  use=", ".join("." + f for f in FIGURE_FORMATS)))
    try:
        # overflow warnings of matplotlib's axis arithmetic would be lines of noise
        with np.errstate(all="ignore"), atomic_open(path, "wb") as handle:
            fig.savefig(handle, format=fmt, dpi=dpi)
    except OSError:
        raise
    except (ValueError, ArithmeticError, RuntimeError, MemoryError, IndexError) as exc:
        # matplotlib fails deep inside its tick locators when an axis range overflows
        # (an IndexError of an empty tick array in matplotlib 3.6, Debian 12's)
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if data is not None:
            values = np.asarray(data, dtype=float)
            finite = values[np.isfinite(values)]
            if finite.size and np.max(np.abs(finite)) > 1e300:
                raise FigureError(_("cannot draw the figure {path}: {reason} (values up to "
                                    "{largest:.3g} are too large to plot)")
                                  .format(path=path, reason=reason,
                                          largest=np.max(np.abs(finite)))) from None
        raise FigureError(_("cannot draw the figure {path}: {reason}")
                          .format(path=path, reason=reason)) from None
    return path
