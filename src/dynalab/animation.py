"""Animations of a run: the mechanism moving in real time, as GIF, MP4 or offline HTML.

``res.animate("scara.gif")`` draws the model's own geometry (``model.geometry(x)``,
see `dynalab.models.geometry`) at the frame times ``t0 + k * speed / fps``,
evaluated through the solver's dense output ``res(t)``: the frames are evenly
spaced in time whatever steps the solver took. A model without ``geometry``
(a derived or TOML model) is animated as its time plot (`SimulationResult.plot`)
with a cursor moving over the curves.

Each frame only moves the artists (``set_data``, ``set_3d_properties``); the
figure is built once. Files are written atomically (a temporary in the target's
folder, then ``os.replace``): an interrupted or failed write leaves the old file.
matplotlib is imported here, never by ``import dynalab``.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ._files import atomic_open, atomic_path

__all__ = ["Animation", "animate", "frame_times", "require_ffmpeg", "ANIMATION_FORMATS",
           "MP4_MESSAGE"]

#: File suffixes `Animation.save` writes.
ANIMATION_FORMATS = ("gif", "mp4", "html")
#: What a user without ffmpeg is told (one line).
MP4_MESSAGE = "mp4 needs ffmpeg (apt install ffmpeg); use gif or html"
#: Most frames one animation may have (a 10 s run at 30 fps is 301).
MAX_FRAMES = 20000
#: Trace samples per frame: a fast point (Lorenz) still leaves a smooth path.
TRACE_SUBSTEPS = 4
#: Colours: the mechanism dark (it must read on a projector), the path light.
BODY_COLOR, JOINT_COLOR, TRACE_COLOR, CURSOR_COLOR = "0.15", "C0", "C1", "C3"


def _positive(value, name, upper=None):
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(number) or number <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    if upper is not None and number > upper:
        raise ValueError(f"{name} must be at most {upper:g}, got {value!r}")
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
        raise ValueError(f"fps: {n} frames is too many (at most {MAX_FRAMES}); lower fps "
                         "or raise speed")
    return float(t0) + np.arange(n) * speed / fps


def _states_at(result, times):
    """States at `times` through the dense output (linear between rows if there is none)."""
    try:
        x = np.asarray(result(times), dtype=float)
    except ValueError:  # a solver without dense output (fixed-step rows are evenly spaced)
        x = np.column_stack([np.interp(times, result.t, col) for col in result.x.T])
    return x.reshape(len(times), -1)


def require_ffmpeg() -> None:
    """Raise FigureError(`MP4_MESSAGE`) unless matplotlib finds ffmpeg."""
    from matplotlib.animation import writers

    from .simulate import FigureError

    if not writers.is_available("ffmpeg"):
        raise FigureError(MP4_MESSAGE)


class Animation:
    """A run drawn frame by frame; save it, or show it inline in Jupyter.

    Made by `SimulationResult.animate` (see there for the parameters).

    Attributes
    ----------
    times : ndarray, shape (n_frames,)
        Simulated time of each frame (s): ``t0 + k * speed / fps``.
    states : ndarray, shape (n_frames, n_states)
        The state at each frame time (dense output).
    geometry : Geometry or None
        The model's drawing at every frame time; None for a time-plot animation.
    figure : matplotlib.figure.Figure
    fps, speed : float
    """

    def __init__(self, result, fps=30, speed=1.0, trail=None, view=None, figsize=None,
                 dpi=100):
        self.result = result
        self.fps = _positive(fps, "fps", upper=1000.0)
        self.speed = _positive(speed, "speed")
        if trail is not None:
            trail = float(_positive(trail, "trail")) if trail != 0 else 0.0
        self.trail = trail
        self.dpi = _positive(dpi, "dpi", upper=1200.0)
        t = np.asarray(result.t, dtype=float)
        if t.size < 2 or not t[-1] > t[0]:
            raise ValueError("animate: the run must span a positive time (tf > t0)")
        self.times = frame_times(t[0], t[-1], self.fps, self.speed)
        self.states = _states_at(result, self.times)
        model = result.model
        use_geometry = hasattr(model, "geometry") and view != "time"
        if view is not None and view != "time":
            view = self._check_view(view)
        self.geometry = model.geometry(self.states) if use_geometry else None
        if self.geometry is not None and view is not None and self.geometry.dim != 3:
            raise ValueError(f"view: (elevation, azimuth) is for 3-D drawings; {model.name} "
                             "is drawn in 2-D")
        self._view = view if view != "time" else None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self._figsize = figsize  # None: each kind of figure has its own default size
        self.figure = Figure(figsize=figsize or (6.4, 4.8), dpi=self.dpi)
        if self.geometry is None:
            self._build_time_plot()
        else:
            self._build_mechanism()
        # an Agg canvas of its own: savefig need not swap canvases per frame, and blitting works
        FigureCanvasAgg(self.figure)
        self._animation = None

    @staticmethod
    def _check_view(view):
        try:
            elev, azim = (float(v) for v in view)
        except (TypeError, ValueError):
            raise ValueError(f"view must be (elevation, azimuth) in degrees or 'time', "
                             f"got {view!r}") from None
        if not (math.isfinite(elev) and math.isfinite(azim)):
            raise ValueError(f"view must be finite angles in degrees, got {view!r}")
        return elev, azim

    # -- building the figure (once) ----------------------------------------------
    def _build_mechanism(self):
        geo = self.geometry
        self._segments = geo.segments()  # (frames, 3 links, dim), NaN-broken
        self._joints = geo.joint_array()  # (frames, joints, dim)
        self._trace = None
        if geo.trace is not None and self.trail != 0.0:
            step = self.speed / (self.fps * TRACE_SUBSTEPS)
            n = (len(self.times) - 1) * TRACE_SUBSTEPS + 1
            fine = self.times[0] + np.arange(n) * step
            fine[-1] = min(fine[-1], self.result.t[-1])
            self._trace = self.result.model.geometry(
                _states_at(self.result, fine)).points[geo.trace]
        # (as the figures' titles: the model and the solver, not the description, which
        # may name the paper's case while this is the user's own run)
        title = f"{self.result.model.name}: {self.result.solver}"
        if geo.dim == 3:
            ax = self.figure.add_subplot(projection="3d")
            self._links_line, = ax.plot([], [], [], "-", color=BODY_COLOR, lw=2.5)
            self._joints_line, = ax.plot([], [], [], "o", color=JOINT_COLOR, ms=6)
            self._trace_line, = ax.plot([], [], [], "-", color=TRACE_COLOR, lw=1.2)
            self._time_text = ax.text2D(0.02, 0.95, "", transform=ax.transAxes)
            elev, azim = self._view or geo.view or (30.0, -60.0)
            ax.view_init(elev=elev, azim=azim)
            ax.set_zlabel(geo.labels[2])
        else:
            ax = self.figure.add_subplot()
            self._links_line, = ax.plot([], [], "-", color=BODY_COLOR, lw=2.5,
                                        solid_capstyle="round")
            self._joints_line, = ax.plot([], [], "o", color=JOINT_COLOR, ms=7, zorder=3)
            self._trace_line, = ax.plot([], [], "-", color=TRACE_COLOR, lw=1.2, zorder=1)
            self._time_text = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top")
            ax.grid(True, alpha=0.3)
        ax.set_xlabel(geo.labels[0])
        ax.set_ylabel(geo.labels[1])
        ax.set_title(title, fontsize=11)
        self._set_limits(ax, geo)
        self.axes = ax
        self.figure.tight_layout()

    def _set_limits(self, ax, geo):
        """Axis ranges that hold every point of every frame (the model's limits if wider)."""
        clouds = [self._segments.reshape(-1, geo.dim), self._joints.reshape(-1, geo.dim)]
        if self._trace is not None:
            clouds.append(self._trace)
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
        else:  # x and y at one scale, z its own
            half[:2] = max(float(np.max(half[:2])), 1e-9)
            half[2] = max(float(half[2]), 1e-9)
        ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
        ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
        if geo.dim == 3:
            ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
            ax.set_box_aspect((1.0, 1.0, 1.0))
        else:
            ax.set_aspect("equal", adjustable="box")

    def _build_time_plot(self):
        from .plotting import plot_simulation

        fig = plot_simulation(self.result, figsize=self._figsize, dpi=self.dpi)
        self.figure = fig
        t0 = self.times[0]
        self._cursors = [ax.axvline(t0, color=CURSOR_COLOR, lw=1.2) for ax in fig.axes]
        self._time_text = fig.text(0.99, 0.005, "", ha="right", va="bottom")
        self.axes = fig.axes[0] if fig.axes else None

    # -- one frame ------------------------------------------------------------------
    def update(self, k: int):
        """Move the artists to frame `k`; return them (the FuncAnimation callback)."""
        t = self.times[k]
        self._time_text.set_text(f"t = {t:.2f} s")
        if self.geometry is None:
            for cursor in self._cursors:
                cursor.set_xdata([t, t])
            return [*self._cursors, self._time_text]
        seg, joints = self._segments[k], self._joints[k]
        self._links_line.set_data(seg[:, 0], seg[:, 1])
        self._joints_line.set_data(joints[:, 0], joints[:, 1])
        if self._trace is not None:
            end = k * TRACE_SUBSTEPS + 1
            start = 0 if self.trail is None else max(
                0, end - 1 - int(round(self.trail * self.fps * TRACE_SUBSTEPS / self.speed)))
            path = self._trace[start:end]
        else:
            path = np.empty((0, self.geometry.dim))
        self._trace_line.set_data(path[:, 0], path[:, 1])
        if self.geometry.dim == 3:
            self._links_line.set_3d_properties(seg[:, 2])
            self._joints_line.set_3d_properties(joints[:, 2])
            self._trace_line.set_3d_properties(path[:, 2])
        return [self._links_line, self._joints_line, self._trace_line, self._time_text]

    def _moving_artists(self):
        if self.geometry is None:
            return [*self._cursors, self._time_text]
        return [self._links_line, self._joints_line, self._trace_line, self._time_text]

    def frames_rgba(self):
        """Yield every frame as an RGBA array, shape (height, width, 4), by blitting.

        The static part (axes, grid, ticks, title) is drawn once; each frame restores it
        and draws only the moving artists: about 10x faster than drawing whole figures.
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

    def _matplotlib_animation(self):
        if self._animation is None:
            from matplotlib.animation import FuncAnimation

            self._animation = FuncAnimation(self.figure, self.update, frames=self.n_frames,
                                            interval=1000.0 / self.fps, blit=False,
                                            cache_frame_data=False)
        return self._animation

    # -- output ---------------------------------------------------------------------
    def to_jshtml(self) -> str:
        """The animation as an HTML fragment with every frame embedded (plays offline)."""
        import matplotlib

        # matplotlib drops frames beyond 20 MB by default: keep them all
        with matplotlib.rc_context({"animation.embed_limit": 2048.0}):
            text = self._matplotlib_animation().to_jshtml(fps=self.fps, default_mode="once")
        return _offline_player(text)

    def _repr_html_(self) -> str:  # Jupyter shows the player inline
        return self.to_jshtml()

    def save_frame(self, path, k: int = 0) -> str:
        """Draw frame `k` into an image file (``.png``, ``.svg``, ``.pdf``), atomically."""
        from .simulate import save_figure

        if not -self.n_frames <= int(k) < self.n_frames:
            raise ValueError(f"k must be a frame number from 0 to {self.n_frames - 1}, got {k!r}")
        self.update(int(k) % self.n_frames)
        return save_figure(self.figure, path, dpi=self.dpi)

    def save(self, path) -> str:
        """Write the animation to `path`: ``.gif`` (Pillow), ``.mp4`` (ffmpeg) or ``.html``.

        Raises
        ------
        FigureError
            Unknown suffix, or mp4 without ffmpeg (`MP4_MESSAGE`).
        FileWriteError
            The file cannot be written; an existing file of that name is kept.
        """
        from .simulate import FigureError

        path = os.fspath(path)
        fmt = os.path.splitext(path)[1].lstrip(".").lower()
        if fmt not in ANIMATION_FORMATS:
            raise FigureError(f"cannot write the animation {path}: unknown format {fmt!r} "
                              f"(use {', '.join('.' + f for f in ANIMATION_FORMATS)})")
        if fmt == "html":
            page = ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
                    f"<title>{_html_text(self.result.model.name)}</title></head><body>\n"
                    f"{self.to_jshtml()}\n</body></html>\n")
            with atomic_open(path, "w", encoding="utf-8") as handle:
                handle.write(page)
            return path
        if fmt == "mp4":
            require_ffmpeg()
            from matplotlib.animation import FFMpegWriter

            with atomic_path(path, ".mp4") as tmp:
                self._matplotlib_animation().save(tmp, writer=FFMpegWriter(fps=self.fps),
                                                  dpi=self.dpi)
            return path
        with atomic_path(path, ".gif") as tmp:
            self._save_gif(tmp)
        return path

    def _save_gif(self, filename):
        """GIF through matplotlib's PillowWriter, its frames taken from `frames_rgba`."""
        from matplotlib.animation import PillowWriter
        from PIL import Image

        writer = PillowWriter(fps=self.fps)
        with writer.saving(self.figure, filename, dpi=self.dpi):
            # PillowWriter.grab_frame would savefig the whole figure: append the blitted
            # frame to its list instead; setup() and finish() (the GIF itself) are its own
            for rgba in self.frames_rgba():
                writer._frames.append(Image.fromarray(rgba, "RGBA"))


#: Text glyphs for the player's buttons: matplotlib's player takes its icons from a web
#: font on a CDN, so offline (a lab without internet) the buttons would be blank.
_BUTTON_GLYPHS = {"fast-backward": "\u23ee", "step-backward": "\u23f4\u2759",
                  "play": "\u25b6", "pause": "\u23f8", "step-forward": "\u2759\u23f5",
                  "fast-forward": "\u23ed", "minus": "\u2212", "plus": "+"}


def _offline_player(text: str) -> str:
    """matplotlib's jshtml without its one online resource (the icon font's stylesheet)."""
    import re

    css = "".join(f'.fa-{name}:before{{content:"{glyph}";font-style:normal}}'
                  for name, glyph in _BUTTON_GLYPHS.items())
    style = f"<style>{css}.fa-flip-horizontal{{transform:scaleX(-1)}}</style>"
    out, n = re.subn(r"<link[^>]*font-awesome[^>]*>", style, text, flags=re.S)
    return out if n else style + text


def _html_text(text: str) -> str:
    import html

    return html.escape(str(text))


def animate(result, path=None, fps=30, speed=1.0, trail=None, view=None, figsize=None,
            dpi=100) -> Animation:
    """Build the animation of `result` and write it to `path` if given (see `SimulationResult.animate`)."""
    anim = Animation(result, fps=fps, speed=speed, trail=trail, view=view, figsize=figsize,
                     dpi=dpi)
    if path is not None:
        anim.save(path)
    return anim
