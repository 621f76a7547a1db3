"""Animations of a run: the mechanism moving in real time, as GIF, MP4 or offline HTML.

``res.animate("scara.gif")`` draws the model's own geometry (``model.geometry(x)``,
see `dynalab.models.geometry`) at the frame times ``t0 + k * speed / fps``,
evaluated through the solver's dense output ``res(t)``: the frames are evenly
spaced in time whatever steps the solver took. A model without ``geometry``
(a derived or TOML model) is animated as its time plot (`SimulationResult.plot`)
with a cursor moving over the curves.

Controlled runs (`dynalab.control`) may show a reference (dashed path and ghost), a
target (ghost), the hand-over of a switched controller and time plots beside the
mechanism with a cursor in step (`dynalab.animation_overlays`).

Each frame only moves the artists (``set_data``, ``set_3d_properties``); the
figure is built once and every frame is rendered once by blitting
(`Animation.frames_rgba`), then encoded by `dynalab.animation_writers` (GIF, MP4,
HTML). Files are written atomically (a temporary in the target's folder, then
``os.replace``): an interrupted or failed write leaves the old file.
matplotlib is imported here, never by ``import dynalab``.
"""

from __future__ import annotations

import math
import os

import numpy as np

from . import animation_overlays as overlays
from ._files import atomic_open, atomic_path
from .animation_writers import MP4_MESSAGE, require_ffmpeg
from .i18n import _

__all__ = ["Animation", "animate", "frame_times", "require_ffmpeg", "ANIMATION_FORMATS",
           "MP4_MESSAGE"]

#: File suffixes `Animation.save` writes.
ANIMATION_FORMATS = ("gif", "mp4", "html")
#: Most frames one animation may have (a 10 s run at 30 fps is 301).
MAX_FRAMES = 20000
#: Trace samples per frame: a fast point (Lorenz) still leaves a smooth path.
TRACE_SUBSTEPS = 4
#: Colours: the mechanism dark (it must read on a projector), the path light.
BODY_COLOR, JOINT_COLOR, TRACE_COLOR, CURSOR_COLOR = "0.15", "C0", "C1", "C3"
#: Named views of a 3-D drawing, drawn flat (lengths read true): the coordinates kept.
#: "top": from above (x, y); "side": from the side, looking along +y (x, z: heights).
VIEWS = {"top": (0, 1), "side": (0, 2)}
#: Default figure sizes (inches): the mechanism alone, and with time plots beside it.
FIGSIZE, FIGSIZE_WITH_PLOTS = (6.4, 4.8), (11.0, 4.8)


def _positive(value, name, upper=None):
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(_("{name} must be a positive number, got {value!r}")
                         .format(name=name, value=value)) from None
    if isinstance(value, bool) or not math.isfinite(number) or number <= 0.0:
        raise ValueError(_("{name} must be a positive finite number, got {value!r}")
                         .format(name=name, value=value))
    if upper is not None and number > upper:
        raise ValueError(_("{name} must be at most {upper:g}, got {value!r}")
                         .format(name=name, upper=upper, value=value))
    return number


def frame_times(t0: float, tf: float, fps: float, speed: float = 1.0) -> np.ndarray:
    """Times of the frames: ``t0 + k * speed / fps`` for every k with the time <= `tf` (s).

    Parameters
    ----------
    t0, tf : float
        The run's first and last time (s).
    fps : float
        Frames per second of the film.
    speed : float, optional
        Simulated seconds per second of film (2 plays twice as fast).

    Returns
    -------
    ndarray, shape (n_frames,)
    """
    fps = _positive(fps, "fps", upper=1000.0)
    speed = _positive(speed, "speed")
    span = float(tf) - float(t0)
    # the tiny slack keeps a last frame that lands on tf up to round-off
    n = int(math.floor(span * fps / speed * (1.0 + 1e-12) + 1e-9)) + 1
    if n > MAX_FRAMES:
        raise ValueError(_("fps: {n} frames is too many (at most {most}); lower fps "
                           "or raise speed").format(n=n, most=MAX_FRAMES))
    return float(t0) + np.arange(n) * speed / fps


def _states_at(result, times):
    """States at `times` through the dense output (linear between rows if there is none)."""
    try:
        x = np.asarray(result(times), dtype=float)
    except ValueError:  # a solver without dense output (fixed-step rows are evenly spaced)
        x = np.column_stack([np.interp(times, result.t, col) for col in result.x.T])
    return x.reshape(len(times), -1)


def _line(ax, dim, fmt, **style):
    """An empty line artist in a 2-D or 3-D axes."""
    line, = ax.plot(*([[]] * dim), fmt, **style)
    return line


def _put(line, points):
    """Move `line` to `points`, shape (n, 2) or (n, 3)."""
    line.set_data(points[:, 0], points[:, 1])
    if points.shape[1] == 3:
        line.set_3d_properties(points[:, 2])


class Animation:
    """A run drawn frame by frame; save it, or show it inline in Jupyter.

    Made by `SimulationResult.animate` (see there for the parameters). Besides those,
    ``reference`` (a callable ``t -> state``, or positions only for a mechanical model),
    ``target`` (one state) and ``plots`` (True, False, or names of states and inputs
    drawn as time plots beside the mechanism; default: beside it when the run has a
    reference, a target or hand-overs) mark what a controller aims at
    (`dynalab.animation_overlays`).

    Attributes
    ----------
    times : ndarray, shape (n_frames,)
        Simulated time of each frame (s): ``t0 + k * speed / fps``.
    states : ndarray, shape (n_frames, n_states)
        The state at each frame time (dense output).
    geometry : Geometry or None
        The model's drawing at every frame time; None for a time-plot animation.
    reference_states : ndarray, shape (n_frames, n_states), or None
        The reference at each frame time (velocities 0 when only positions are given).
    switches : ndarray
        Hand-over times (s) of the run (``res.switches``); empty if none.
    figure : matplotlib.figure.Figure
    axes : Axes
        The mechanism's axes (the first time plot for a time-plot animation).
    plot_axes : list of Axes
        The time plots beside the mechanism (empty if none).
    fps, speed : float
    """

    def __init__(self, result, fps=30, speed=1.0, trail=None, view=None, figsize=None,
                 dpi=100, reference=None, target=None, plots=None):
        self.result = result
        self.fps = _positive(fps, "fps", upper=1000.0)
        self.speed = _positive(speed, "speed")
        if trail is not None:
            trail = float(_positive(trail, "trail")) if trail != 0 else 0.0
        self.trail = trail
        self.dpi = _positive(dpi, "dpi", upper=1200.0)
        t = np.asarray(result.t, dtype=float)
        if t.size < 2 or not t[-1] > t[0]:
            raise ValueError(_("animate: the run must span a positive time (tf > t0)"))
        self.times = frame_times(t[0], t[-1], self.fps, self.speed)
        self.states = _states_at(result, self.times)
        model = result.model
        use_geometry = hasattr(model, "geometry") and view != "time"
        if view is not None and view != "time":
            view = self._check_view(view)
        view = None if view == "time" else view
        self._view, self._flat = (view, None) if not isinstance(view, str) else (None, view)
        self.geometry = self._draw(self.states) if use_geometry else None
        self._fine = self._fine_times()
        self._marks(reference, target, plots)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self._figsize = figsize  # None: each kind of figure has its own default size
        self.figure = Figure(figsize=figsize or (FIGSIZE_WITH_PLOTS if self._channels
                                                 else FIGSIZE), dpi=self.dpi)
        self.plot_axes, self._cursors, self._handover = [], [], None
        if self.geometry is None:
            self._build_time_plot()
        else:
            self._build_mechanism()
        # an Agg canvas of its own: savefig need not swap canvases per frame, and blitting works
        FigureCanvasAgg(self.figure)

    @staticmethod
    def _check_view(view):
        if isinstance(view, str):
            if view not in VIEWS:
                raise ValueError(_("view must be (elevation, azimuth) in degrees, {names} or "
                                   "'time', got {view!r}").format(
                                       names=", ".join(map(repr, VIEWS)), view=view))
            return view
        try:
            elev, azim = (float(v) for v in view)
        except (TypeError, ValueError):
            raise ValueError(_("view must be (elevation, azimuth) in degrees, {names} or "
                               "'time', got {view!r}").format(
                                   names=", ".join(map(repr, VIEWS)), view=view)) from None
        if not (math.isfinite(elev) and math.isfinite(azim)):
            raise ValueError(_("view must be finite angles in degrees, got {view!r}")
                             .format(view=view))
        return elev, azim

    def _draw(self, x):
        """The model's geometry of state(s) `x`, flattened for a named view."""
        model = self.result.model
        geo = model.geometry(x)
        if self._view is not None or self._flat is not None:
            if geo.dim != 3:
                raise ValueError(_("view: {view!r} is for 3-D drawings; {model} is drawn in "
                                   "2-D").format(view=self._flat or self._view,
                                                 model=model.name))
            if self._flat is not None:
                geo = geo.projected(VIEWS[self._flat])
        return geo

    def _fine_times(self):
        """Times of the traced path: `TRACE_SUBSTEPS` per frame, ending at the last frame."""
        step = self.speed / (self.fps * TRACE_SUBSTEPS)
        n = (len(self.times) - 1) * TRACE_SUBSTEPS + 1
        fine = self.times[0] + np.arange(n) * step
        fine[-1] = min(fine[-1], self.result.t[-1])
        return fine

    def _marks(self, reference, target, plots):
        """Check and evaluate the reference, target, hand-overs and the plots beside."""
        model = self.result.model
        self.reference_states = self._ref_fine = self._target = None
        if reference is not None:
            self.reference_states, n_given = overlays.reference_states(
                model, reference, self.times)
            fine, _given = overlays.reference_states(model, reference, self._fine)
            self._ref_fine = (self._fine, fine, n_given)
        if target is not None:
            self._target = overlays.target_state(model, target)
        self.switches = overlays.switch_times(self.result)
        if plots is None:
            plots = bool(reference is not None or target is not None or self.switches.size)
        elif not isinstance(plots, (bool, str, list, tuple)):
            raise TypeError(_("plots must be True, False or a list of state and input names, "
                              "got {got}").format(got=type(plots).__name__))
        want = self.geometry is not None and plots is not False
        self._channels = overlays.plot_channels(model, plots) if want else []

    # -- building the figure (once) ----------------------------------------------
    def _build_mechanism(self):
        geo, model = self.geometry, self.result.model
        self._segments = geo.segments()  # (frames, 3 links, dim), NaN-broken
        self._joints = geo.joint_array()  # (frames, joints, dim)
        self._trace = None
        if geo.trace is not None and self.trail != 0.0:
            self._trace = self._draw(_states_at(self.result, self._fine)).points[geo.trace]
        # beside the plots: margins set here (tight_layout cannot place 3-D axes in a grid)
        slot = self.figure.add_gridspec(1, 2, width_ratios=(1.2, 1.0), wspace=0.3, left=0.07,
                                        right=0.98, bottom=0.11, top=0.9) \
            if self._channels else None
        if geo.dim == 3:
            ax = self.figure.add_subplot(slot[0, 0] if slot else 111, projection="3d")
            elev, azim = self._view or geo.view or (30.0, -60.0)
            ax.view_init(elev=elev, azim=azim)
            ax.set_zlabel(geo.labels[2])
            self._time_text = ax.text2D(0.02, 0.95, "", transform=ax.transAxes)
        else:
            ax = self.figure.add_subplot(slot[0, 0] if slot else 111)
            ax.grid(True, alpha=0.3)
            self._time_text = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top")
        self.axes = ax
        self._mechanism_lines(ax, geo)
        ax.set_xlabel(geo.labels[0])
        ax.set_ylabel(geo.labels[1])
        # (as the figures' titles: the model and the solver, not the description, which
        # may name the paper's case while this is the user's own run)
        ax.set_title(f"{model.name}: {self.result.solver}", fontsize=11)
        self._set_limits(ax, geo)
        if self.switches.size:
            maker = ax.text2D if geo.dim == 3 else ax.text
            self._handover = maker(0.02, 0.88, "", transform=ax.transAxes, va="top",
                                   color=overlays.HANDOVER_COLOR)
        if slot:
            self.plot_axes = overlays.draw_side_plots(
                self.figure, slot[0, 1], self.result, self._channels, self.switches,
                self._ref_fine, self._target)
            self._cursors = [a.axvline(self.times[0], color=CURSOR_COLOR, lw=1.2)
                             for a in self.plot_axes]
        else:
            self.figure.tight_layout()

    def _mechanism_lines(self, ax, geo):
        """The artists: body, joints, path; the reference's path and ghost; the target's ghost."""
        dim, model = geo.dim, self.result.model
        capstyle = {} if dim == 3 else {"solid_capstyle": "round"}
        self._links_line = _line(ax, dim, "-", color=BODY_COLOR, lw=2.5, zorder=2, **capstyle)
        self._joints_line = _line(ax, dim, "o", color=JOINT_COLOR, ms=7, zorder=3)
        self._trace_line = _line(ax, dim, "-", color=TRACE_COLOR, lw=1.2, zorder=1)
        self._ghost = self._ref_path = None
        if self._ref_fine is not None:
            ref = self._draw(self.reference_states)
            self._ghost = (ref.segments(), ref.joint_array(),
                           *self._ghost_lines(ax, dim, overlays.REFERENCE_COLOR))
            if geo.trace is not None:
                self._ref_path = self._draw(self._ref_fine[1]).points[geo.trace]
                _put(_line(ax, dim, "--", color=overlays.REFERENCE_COLOR, lw=1.3, zorder=1),
                     self._ref_path)
        if self._target is not None:
            tgt = self._draw(self._target[0])
            links, joints = self._ghost_lines(ax, dim, overlays.TARGET_COLOR)
            _put(links, tgt.segments())
            _put(joints, tgt.joint_array())

    @staticmethod
    def _ghost_lines(ax, dim, color):
        """A faint mechanism: its links and its joints."""
        alpha = overlays.GHOST_ALPHA
        return (_line(ax, dim, "-", color=color, lw=2.5, alpha=alpha, zorder=0),
                _line(ax, dim, "o", color=color, ms=6, alpha=alpha, zorder=0))

    def _set_limits(self, ax, geo):
        """Axis ranges that hold every point of every frame (the model's limits if wider)."""
        clouds = [self._segments.reshape(-1, geo.dim), self._joints.reshape(-1, geo.dim)]
        if self._trace is not None:
            clouds.append(self._trace)
        if self._ghost is not None:
            clouds += [self._ghost[0].reshape(-1, geo.dim), self._ghost[1].reshape(-1, geo.dim)]
        if self._ref_path is not None:
            clouds.append(self._ref_path)
        if self._target is not None:
            clouds.append(self._draw(self._target[0]).segments())
        cloud = np.concatenate(clouds)
        cloud = cloud[np.all(np.isfinite(cloud), axis=1)]
        lo, hi = (cloud.min(axis=0), cloud.max(axis=0)) if cloud.size else (
            np.full(geo.dim, -1.0), np.full(geo.dim, 1.0))
        if geo.limits is not None:
            lo = np.minimum(lo, [a for a, _ in geo.limits])
            hi = np.maximum(hi, [b for _, b in geo.limits])
        centre = 0.5 * (lo + hi)
        half = 0.5 * (hi - lo) * 1.08
        if geo.equal:
            half[:] = max(float(np.max(half)), 1e-9)
        elif geo.dim == 3:  # x and y at one scale, z its own
            half[:2] = max(float(np.max(half[:2])), 1e-9)
            half[2] = max(float(half[2]), 1e-9)
        else:
            half = np.maximum(half, 1e-9)
        ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
        ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
        if geo.dim == 3:
            ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
            ax.set_box_aspect((1.0, 1.0, 1.0))
        elif geo.equal:
            ax.set_aspect("equal", adjustable="box")

    def _build_time_plot(self):
        from .plotting import axis_label, plot_simulation

        fig = plot_simulation(self.result, figsize=self._figsize, dpi=self.dpi)
        self.figure = fig
        model = self.result.model
        # the panels' y labels name their state or input: the reference and target go there
        channels = {axis_label(n, u): c for c in overlays.plot_channels(
            model, list(model.state_names) + list(model.input_names)) for n, u in [c[2:]]}
        for ax in fig.axes:
            channel = channels.get(ax.get_ylabel())
            if channel is not None:
                run = self.result.x if channel[0] == "x" else self.result.u
                overlays.mark_time_axes(ax, channel, self.switches, self._ref_fine, self._target,
                                        end=float(run[-1, channel[1]]))
        self._cursors = [ax.axvline(self.times[0], color=CURSOR_COLOR, lw=1.2) for ax in fig.axes]
        self._time_text = fig.text(0.99, 0.005, "", ha="right", va="bottom")
        if self.switches.size:
            self._handover = fig.text(0.01, 0.005, "", ha="left", va="bottom",
                                      color=overlays.HANDOVER_COLOR)
        self.axes = fig.axes[0] if fig.axes else None

    # -- one frame ------------------------------------------------------------------
    def update(self, k: int):
        """Move the artists to frame `k`; return them (the FuncAnimation callback)."""
        t = self.times[k]
        self._time_text.set_text(f"t = {t:.2f} s")
        if self._handover is not None:
            self._handover.set_text(overlays.handover_text(self.switches, t))
        for cursor in self._cursors:
            cursor.set_xdata([t, t])
        if self.geometry is not None:
            _put(self._links_line, self._segments[k])
            _put(self._joints_line, self._joints[k])
            if self._trace is not None:
                end = k * TRACE_SUBSTEPS + 1
                start = 0 if self.trail is None else max(
                    0, end - 1 - int(round(self.trail * self.fps * TRACE_SUBSTEPS / self.speed)))
                path = self._trace[start:end]
            else:
                path = np.empty((0, self.geometry.dim))
            _put(self._trace_line, path)
            if self._ghost is not None:
                _put(self._ghost[2], self._ghost[0][k])
                _put(self._ghost[3], self._ghost[1][k])
        return self._moving_artists()

    def _moving_artists(self):
        moving = [*self._cursors, self._time_text]
        if self._handover is not None:
            moving.append(self._handover)
        if self.geometry is not None:
            moving += [self._trace_line, self._links_line, self._joints_line]
            if self._ghost is not None:
                moving = [*self._ghost[2:], *moving]  # under the mechanism
        return moving

    def frames_rgba(self):
        """Yield every frame as an RGBA array, shape (height, width, 4), by blitting.

        The static part (axes, grid, ticks, title, the reference's path, the target,
        the time plots) is drawn once; each frame restores it and draws only the
        moving artists: about 10x faster than drawing whole figures.
        """
        canvas = self.figure.canvas
        moving = self._moving_artists()
        for artist in moving:
            artist.set_animated(True)  # left out of the background
        try:
            canvas.draw()
            background = canvas.copy_from_bbox(self.figure.bbox)
            for k in range(self.n_frames):
                self.update(k)
                canvas.restore_region(background)
                for artist in moving:
                    self.figure.draw_artist(artist)
                yield np.asarray(canvas.buffer_rgba()).copy()
        finally:
            for artist in moving:
                artist.set_animated(False)

    @property
    def n_frames(self) -> int:
        return len(self.times)

    # -- output ---------------------------------------------------------------------
    def to_jshtml(self) -> str:
        """The animation as an HTML fragment with every frame embedded (plays offline)."""
        from .animation_writers import html_player

        return html_player(self.frames_rgba(), self.times, self.fps,
                           title=f"{self.result.model.name}: {self.result.solver}")

    def _repr_html_(self) -> str:  # Jupyter shows the player inline
        return self.to_jshtml()

    def save_frame(self, path, k: int = 0) -> str:
        """Draw frame `k` into an image file (``.png``, ``.svg``, ``.pdf``), atomically."""
        from .simulate import save_figure

        if not -self.n_frames <= int(k) < self.n_frames:
            raise ValueError(_("k must be a frame number from 0 to {last}, got {k!r}")
                             .format(last=self.n_frames - 1, k=k))
        self.update(int(k) % self.n_frames)
        return save_figure(self.figure, path, dpi=self.dpi)

    def save(self, path) -> str:
        """Write the animation to `path`: ``.gif`` (Pillow), ``.mp4`` (ffmpeg) or ``.html``.

        Raises
        ------
        FigureError
            Unknown suffix, or mp4 without ffmpeg (`MP4_MESSAGE`), or ffmpeg failed.
        FileWriteError
            The file cannot be written; an existing file of that name is kept.
        """
        from .animation_writers import write_gif, write_mp4
        from .simulate import FigureError

        path = os.fspath(path)
        fmt = os.path.splitext(path)[1].lstrip(".").lower()
        if fmt not in ANIMATION_FORMATS:
            raise FigureError(_("cannot write the animation {path}: unknown format {fmt!r} "
                                "(use {formats})").format(
                                    path=path, fmt=fmt,
                                    formats=", ".join("." + f for f in ANIMATION_FORMATS)))
        if fmt == "html":
            page = ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
                    f"<title>{_html_text(self.result.model.name)}</title></head><body>\n"
                    f"{self.to_jshtml()}\n</body></html>\n")
            with atomic_open(path, "w", encoding="utf-8") as handle:
                handle.write(page)
            return path
        if fmt == "mp4":
            ffmpeg = require_ffmpeg()
            with atomic_path(path, ".mp4") as tmp:
                try:
                    write_mp4(self.frames_rgba(), tmp, self.fps, ffmpeg)
                except RuntimeError as exc:
                    raise FigureError(_("cannot write the animation {path}: {reason}")
                                      .format(path=path, reason=exc)) from None
            return path
        with atomic_path(path, ".gif") as tmp:
            write_gif(self.frames_rgba(), tmp, self.fps)
        return path


def _html_text(text: str) -> str:
    import html

    return html.escape(str(text))


def animate(result, path=None, fps=30, speed=1.0, trail=None, view=None, figsize=None,
            dpi=100, reference=None, target=None, plots=None) -> Animation:
    """Build the animation of `result` and write it to `path` if given (see `SimulationResult.animate`)."""
    anim = Animation(result, fps=fps, speed=speed, trail=trail, view=view, figsize=figsize,
                     dpi=dpi, reference=reference, target=target, plots=plots)
    if path is not None:
        anim.save(path)
    return anim
