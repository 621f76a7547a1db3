"""Running an exported script in GNU Octave (``octave-cli``) and moving its files from
the private work folder into the output folder."""

from __future__ import annotations

import os
import shutil
import subprocess

from ..i18n import _
from .errors import CompareError

__all__ = ["run_octave_script", "octave_executable", "publish_files", "OCTAVE_FLAGS"]

#: Flags of every octave-cli run: no GUI, no user start-up files, no banner.
OCTAVE_FLAGS = ("--no-gui", "--norc", "--quiet")


def octave_executable() -> str:
    """The Octave command: ``$DYNALAB_OCTAVE`` if set, else ``octave-cli``."""
    return os.environ.get("DYNALAB_OCTAVE", "").strip() or "octave-cli"



def run_octave_script(folder: str, script_name: str, timeout: float = 300.0,
                      no_plot: bool = True) -> tuple[str, str]:
    """Run ``<script_name>.m`` in `folder` with octave-cli; return (stdout, Octave's version).

    Raises
    ------
    CompareError
        octave-cli is missing, timed out, or exited with an error.
    """
    exe = shutil.which(octave_executable())
    if exe is None:
        raise CompareError(_("GNU Octave not found ({command}); install it "
                             "(e.g. sudo apt install octave) or compare with --with FILE")
                           .format(command=octave_executable()))
    prelude = "dynalab_no_plot = true; " if no_plot else ""
    code = (f"fprintf('dynalab-octave-version %s\\n', version()); {prelude}{script_name}")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"} if no_plot else None
    try:
        proc = subprocess.run([exe, *OCTAVE_FLAGS, "--eval", code], cwd=folder,
                              capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        raise CompareError(_("octave-cli did not finish within {timeout:g} s")
                           .format(timeout=timeout)) from None
    except OSError as exc:
        raise CompareError(_("cannot start octave-cli: {error}")
                           .format(error=exc.strerror or exc)) from None
    version = ""
    for line in proc.stdout.splitlines():
        if line.startswith("dynalab-octave-version "):
            version = line.split(" ", 1)[1].strip()
    if proc.returncode != 0:
        errors = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip().startswith("error:")]
        detail = errors[0] if errors else (proc.stderr.strip().splitlines()
                                           or [_("no message")])[-1]
        raise CompareError(_("octave-cli failed (exit code {code}): {detail}")
                           .format(code=proc.returncode, detail=detail))
    return proc.stdout, version


def publish_files(staged: dict[str, str], out_dir: str) -> tuple[dict[str, str], set[str]]:
    """Move the staged files (key: path in the work folder) into `out_dir`.

    Returns the new path of each key and the paths that existed before (replaced).
    """
    files, replaced = {}, set()
    for key, path in staged.items():
        target = os.path.join(out_dir, os.path.basename(path))
        if os.path.exists(target):
            replaced.add(target)
        os.replace(path, target)  # same file system: atomic
        files[key] = target
    return files, replaced
