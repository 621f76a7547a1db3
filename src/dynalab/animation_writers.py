"""Animation files from RGBA frames: GIF (Pillow), MP4 (ffmpeg through a pipe), offline HTML.

`dynalab.animation` renders each frame once by blitting (`Animation.frames_rgba`)
and hands the arrays to these writers, so no writer redraws the figure:

* GIF: Pillow's ``save_all`` with a frame duration of ``1000 / fps`` ms, looping;
* MP4: raw RGBA frames piped to ``ffmpeg`` (H.264, yuv420p, padded to even sizes:
  what browsers and projectors' players read), at exactly `fps`;
* HTML: every frame a lossless PNG (RGB, zlib level 1: measured 1.5x faster than
  level 6 for 7 % more bytes, see ``benchmarks/README.md``) in a small player
  that needs no network (no CDN, no icon font).

Nothing here imports matplotlib except `ffmpeg_path` (its ``animation.ffmpeg_path``).
"""

from __future__ import annotations

import base64
import html
import io
import json
import os
import shutil
import subprocess
import uuid
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .i18n import N_, _

__all__ = ["write_gif", "write_mp4", "html_player", "player_texts", "ffmpeg_path", "require_ffmpeg",
           "MP4_MESSAGE", "PNG_LEVEL"]

#: What a user without ffmpeg is told (one line). The English source, marked for the
#: catalog; `require_ffmpeg` raises it in the current language.
MP4_MESSAGE = N_("mp4 needs ffmpeg (apt install ffmpeg); use gif or html")

#: zlib level of the HTML frames (1: fastest; the frames are flat colours and lines).
PNG_LEVEL = 1
#: Threads encoding the HTML frames while the next ones are drawn (zlib releases the GIL).
ENCODERS = 2


def ffmpeg_path() -> str | None:
    """The ffmpeg executable matplotlib is configured with, or None when it is missing."""
    import matplotlib

    return shutil.which(matplotlib.rcParams["animation.ffmpeg_path"])


def require_ffmpeg() -> str:
    """The ffmpeg executable (matplotlib's ``animation.ffmpeg_path``).

    Raises
    ------
    FigureError
        `MP4_MESSAGE` in the current language, when ffmpeg is not installed.
    """
    from .simulate import FigureError

    path = ffmpeg_path()
    if path is None:
        raise FigureError(_("mp4 needs ffmpeg (apt install ffmpeg); use gif or html"))
    return path


def _rgb(rgba: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(rgba[..., :3])


def write_gif(frames, filename: str, fps: float) -> int:
    """Write `frames` (RGBA arrays) as a looping GIF at `fps`; return the number of frames."""
    from PIL import Image

    images = [Image.fromarray(rgba, "RGBA") for rgba in frames]
    if not images:
        raise ValueError(_("write_gif: no frames"))
    # what matplotlib's PillowWriter does, without redrawing the figure per frame
    images[0].save(filename, format="gif", save_all=True, append_images=images[1:],
                   duration=int(1000 / fps), loop=0)
    return len(images)


def write_mp4(frames, filename: str, fps: float, ffmpeg: str) -> int:
    """Pipe `frames` (RGBA arrays of one size) to `ffmpeg`, writing H.264 MP4 to `filename`.

    Raises
    ------
    RuntimeError
        ffmpeg failed; the message is its last line of error output.
    """
    proc = None
    count = 0
    try:
        for rgba in frames:
            if proc is None:
                height, width = rgba.shape[:2]
                proc = subprocess.Popen(
                    [ffmpeg, "-nostdin", "-y", "-loglevel", "error",
                     "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{width}x{height}",
                     "-framerate", repr(float(fps)), "-i", "pipe:0",
                     "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "h264",
                     "-pix_fmt", "yuv420p", "-f", "mp4", filename],
                    stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE)
            proc.stdin.write(np.ascontiguousarray(rgba).tobytes())
            count += 1
    except BrokenPipeError:
        pass  # ffmpeg stopped: its exit code and message below say why
    except BaseException:
        if proc is not None:
            proc.kill()
            proc.wait()
        raise
    if proc is None:
        raise ValueError(_("write_mp4: no frames"))
    _output, err = proc.communicate()
    if proc.returncode != 0:
        lines = err.decode("utf-8", "replace").strip().splitlines() or [
            _("exit code {code}").format(code=proc.returncode)]
        raise RuntimeError(_("ffmpeg failed: {reason}").format(reason=lines[-1]))
    return count


def _png_uri(rgba: np.ndarray) -> str:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(_rgb(rgba), "RGB").save(buffer, format="png", compress_level=PNG_LEVEL)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _encode_all(frames) -> list:
    """PNG data URIs of `frames`, encoded in `ENCODERS` threads, a few frames in flight."""
    workers = max(1, min(ENCODERS, os.cpu_count() or 1))
    uris, pending = [], deque()
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for rgba in frames:
            pending.append(pool.submit(_png_uri, rgba))
            if len(pending) > 2 * workers:  # bounded memory: ~1 MB per frame in flight
                uris.append(pending.popleft().result())
        uris.extend(future.result() for future in pending)
    return uris


#: The player: a picture, buttons (text glyphs: no icon font), a slider and the time.
#: Its words (``{first_frame}`` ...) are filled in the current language (`player_texts`).
_PLAYER = """<div class="dynalab-player" id="{uid}" style="display:inline-block;font-family:sans-serif">
<img id="{uid}-img" alt="{title}" style="max-width:100%;display:block">
<div style="margin-top:4px">
<button type="button" data-go="first" title="{first_frame}">&#x23EE;</button>
<button type="button" data-go="back" title="{previous_frame}">&#x25C0;&#x2759;</button>
<button type="button" data-go="play" title="{play_pause}">&#x25B6;</button>
<button type="button" data-go="next" title="{next_frame}">&#x2759;&#x25B6;</button>
<button type="button" data-go="last" title="{last_frame}">&#x23ED;</button>
<input type="range" min="0" max="{last}" value="0" aria-label="{frame}" style="width:40%;vertical-align:middle">
<label><input type="checkbox" data-go="loop"> {loop}</label>
<span id="{uid}-time" style="font-variant-numeric:tabular-nums"></span>
</div>
<script>
(function () {{
  var frames = {frames};
  var times = {times};
  var root = document.getElementById("{uid}");
  var img = document.getElementById("{uid}-img");
  var label = document.getElementById("{uid}-time");
  var slider = root.querySelector("input[type=range]");
  var loop = root.querySelector("input[data-go=loop]");
  var play = root.querySelector("button[data-go=play]");
  var k = 0, timer = null;
  function show(i) {{
    k = Math.max(0, Math.min(frames.length - 1, i));
    img.src = frames[k]; slider.value = k;
    label.textContent = "t = " + times[k].toFixed(2) + " s";
  }}
  function stop() {{ if (timer) {{ clearInterval(timer); timer = null; }} play.innerHTML = "&#x25B6;"; }}
  function tick() {{
    if (k + 1 < frames.length) {{ show(k + 1); }}
    else if (loop.checked) {{ show(0); }}
    else {{ stop(); }}
  }}
  function start() {{
    if (k + 1 >= frames.length) {{ show(0); }}
    timer = setInterval(tick, {interval}); play.innerHTML = "&#x23F8;";
  }}
  root.addEventListener("click", function (e) {{
    var go = e.target.getAttribute && e.target.getAttribute("data-go");
    if (go === "play") {{ if (timer) {{ stop(); }} else {{ start(); }} }}
    else if (go === "first") {{ stop(); show(0); }}
    else if (go === "last") {{ stop(); show(frames.length - 1); }}
    else if (go === "back") {{ stop(); show(k - 1); }}
    else if (go === "next") {{ stop(); show(k + 1); }}
  }});
  slider.addEventListener("input", function () {{ stop(); show(parseInt(slider.value, 10)); }});
  show(0);
}})();
</script>
</div>"""


def player_texts() -> dict:
    """The player's words in the current language, HTML-escaped, by template field."""
    texts = {"first_frame": _("first frame"), "previous_frame": _("previous frame"),
             "play_pause": _("play / pause"), "next_frame": _("next frame"),
             "last_frame": _("last frame"), "frame": _("frame"), "loop": _("loop")}
    return {key: html.escape(text) for key, text in texts.items()}


def html_player(frames, times, fps: float, title: str = "") -> str:
    """An HTML fragment playing `frames` (RGBA arrays) at `fps`, every frame embedded.

    Parameters
    ----------
    frames : iterable of ndarray, shape (height, width, 4)
    times : array_like
        Simulated time of each frame (s), shown under the picture.
    fps : float
        Frames per second of playback.
    title : str
        The picture's alternative text (escaped here).
    """
    uris = _encode_all(frames)
    if not uris:
        raise ValueError(_("html_player: no frames"))
    times = [float(t) for t in times]
    return _PLAYER.format(uid="dlp-" + uuid.uuid4().hex[:12], title=html.escape(str(title)),
                          last=len(uris) - 1, frames=json.dumps(uris),
                          times=json.dumps(times), interval=max(1, int(round(1000.0 / fps))),
                          **player_texts())
