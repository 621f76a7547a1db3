"""Atomic file writes: a result file is either the complete new one or the old one.

Every output of dynalab (CSV, ``.mat``, figures, ``compare.json``) is written to a
temporary file beside its target (same folder, so the same file system) and moved
over the target with `os.replace` only when it is complete. A full disk, a missing
permission, a plotting error or Ctrl-C in the middle leaves the old file as it was
and no temporary behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from typing import IO, Iterator

from .i18n import _

__all__ = ["FileWriteError", "atomic_open", "atomic_path"]


class FileWriteError(OSError):
    """A file could not be written; ``filename`` is the target, not the temporary."""

    def __str__(self) -> str:
        return _("cannot write {filename}: {reason}").format(filename=self.filename,
                                                              reason=self.strerror)


def _write_error(path: str, exc: OSError) -> FileWriteError:
    reason = exc.strerror or str(exc) or type(exc).__name__
    return FileWriteError(exc.errno, reason, path)


def _default_mode() -> int:
    # mkstemp makes the file 0600; a result file gets what open() would give (0666 - umask).
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _remove_quietly(path: str) -> None:
    with contextlib.suppress(OSError):
        os.remove(path)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open a temporary file beside `path`; on success it replaces `path`.

    Parameters
    ----------
    path : str or path
        The target file. Its folder must exist.
    mode : {"w", "wb"}
        Text or binary.
    **kwargs
        Passed to `open` (``newline``, ``encoding``).

    Yields
    ------
    file object
        Write the whole content to it. When the ``with`` block ends normally the
        file is flushed, synced and renamed over `path`; when it raises anything
        (including KeyboardInterrupt) the temporary is removed and `path` is untouched.

    Raises
    ------
    FileWriteError
        Any OSError while writing, with ``filename`` set to `path`.
    """
    if mode not in ("w", "wb"):
        raise ValueError(_("mode must be 'w' or 'wb', got {mode!r}").format(mode=mode))
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[str]:
    """A temporary file name beside `path`, moved over `path` when the block ends normally.

    For writers that take a file name (matplotlib's animation writers pick the format by
    its `suffix`); `atomic_open` is this with the file opened. When the block raises
    anything (including KeyboardInterrupt) the temporary is removed and `path` is
    untouched; an OSError becomes a `FileWriteError` naming `path`.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=suffix,
                                   dir=folder)
    except OSError as exc:
        raise _write_error(path, exc) from None
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _default_mode())
        os.replace(tmp, path)
    except BaseException as exc:
        _remove_quietly(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, FileWriteError):
            raise _write_error(path, exc) from None
        raise
