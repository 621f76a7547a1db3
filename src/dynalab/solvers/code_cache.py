"""A disk cache of compiled code that runs only what this user wrote there.

The generated loops of :mod:`dynalab.solvers.fast` are compiled once and kept on
disk, so that a new process (``dynalab run ...``) starts without generating them
again. Code read back from a file is executed, so the cache must never run a file
that someone else could have written or changed:

* the folder (``DYNALAB_CACHE_DIR``, else ``$XDG_CACHE_HOME/dynalab``, else
  ``~/.cache/dynalab``) must be a real folder (not a link) owned by this user and
  closed to others (mode 0700; a folder of ours that is more open is closed first);
  otherwise nothing is read or written there;
* every entry carries a keyed BLAKE2b tag (RFC 7693) made with a random secret kept
  in that folder (``key``, mode 0600): an entry that was replaced, cut or copied from
  another name is ignored and regenerated;
* an entry's name is a hash of everything the code was generated from (the caller's
  ``parts``), so a changed constant or generator never meets an old entry.

Any problem with the cache (no home, a read-only disk, a foreign folder) only means
that the code is generated again: a solve never fails because of the cache.
"""

from __future__ import annotations

import os

try:  # the C module behind hashlib.blake2b, without hashlib's ~10 ms of OpenSSL import
    from _blake2 import blake2b
except ImportError:  # pragma: no cover - every CPython build we know has it
    from hashlib import blake2b

__all__ = ["cache_folder", "entry_name", "digest", "load", "store", "private_folder",
           "safe_folder", "read_own_file", "tag", "verify"]

_TAG = 32      # bytes of the tag in front of each entry
_SECRET = 32   # bytes of the folder's secret
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def cache_folder() -> str:
    """The folder named by the environment (it may not exist yet)."""
    base = os.environ.get("DYNALAB_CACHE_DIR")
    if base:
        return base
    home_cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"),
                                                                 ".cache")
    return os.path.join(home_cache, "dynalab")


def digest(parts) -> str:
    """A hash (hex) of ``parts`` (a sequence of bytes), all of them and their split."""
    hashed = blake2b(digest_size=20)
    for part in parts:
        hashed.update(len(part).to_bytes(8, "little"))  # (lengths: no two splits collide)
        hashed.update(part)
    return hashed.hexdigest()


def entry_name(parts) -> str:
    """File name of the entry for ``parts`` (a sequence of bytes): a hash of all of them."""
    return f"loop-{digest(parts)}.marshal"


def _private_folder(create: bool):
    """The cache folder if it is safe to use (made if ``create``), else None."""
    if not hasattr(os, "geteuid"):  # (no owners to check: keep the cache in memory only)
        return None
    folder = cache_folder()
    return folder if safe_folder(folder, create, parents=True) else None


def safe_folder(path: str, create: bool, parents: bool = False) -> bool:
    """Whether ``path`` is a real folder (not a link) of this user, closed to others
    (0700), made if ``create`` (with its parents if ``parents``); a folder of ours that is
    open to others (made by an older dynalab) is closed first."""
    import stat

    if not hasattr(os, "geteuid"):
        return False
    if create:
        try:
            if parents:
                os.makedirs(path, mode=0o700, exist_ok=True)
            else:
                os.mkdir(path, 0o700)
        except FileExistsError:
            pass
        except OSError:
            return False
    try:
        info = os.lstat(path)
    except OSError:
        return False
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.geteuid():
        return False
    if info.st_mode & 0o077:
        try:
            os.chmod(path, 0o700)
        except OSError:
            return False
    return True


def _read_own_file(path: str, limit: int):
    """The bytes of ``path`` if it is a regular file of this user, not open to others."""
    import stat

    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if (not stat.S_ISREG(info.st_mode) or info.st_uid != os.geteuid()
                or info.st_mode & 0o022 or info.st_size > limit):
            return None
        with os.fdopen(fd, "rb", closefd=False) as handle:
            return handle.read(limit + 1)
    except OSError:
        return None
    finally:
        os.close(fd)


def _secret(folder: str, create: bool):
    path = os.path.join(folder, "key")
    secret = _read_own_file(path, _SECRET)
    if secret is not None and len(secret) == _SECRET:
        return secret
    if not create:
        return None
    secret = os.urandom(_SECRET)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o600)
    except FileExistsError:  # another process made it first (or a broken one is there)
        return _secret(folder, create=False)
    except OSError:
        return None
    with os.fdopen(fd, "wb") as handle:
        handle.write(secret)
    return secret


def _tag(secret: bytes, name: str, payload: bytes) -> bytes:
    return blake2b(name.encode() + b"\0" + payload, key=secret, digest_size=_TAG).digest()


def private_folder(create: bool = False):
    """The cache folder if it is safe to use (a real folder of this user, mode 0700; made
    if ``create``), else None. Other caches (:mod:`.compiled_cache`) live inside it."""
    return _private_folder(create)


def read_own_file(path: str, limit: int):
    """The bytes of ``path`` if it is a regular file of this user (not a link, not writable
    by others, at most ``limit`` bytes), else None."""
    return _read_own_file(path, limit)


def tag(name: str, payload: bytes):
    """The keyed tag (hex) of ``payload`` stored as ``name``, made with the folder's secret
    (made if needed); None when the folder cannot be used."""
    folder = _private_folder(create=True)
    secret = None if folder is None else _secret(folder, create=True)
    return None if secret is None else _tag(secret, name, payload).hex()


def verify(name: str, payload: bytes, tag_hex: str) -> bool:
    """Whether ``tag_hex`` is the folder secret's tag of ``payload`` as ``name``."""
    folder = _private_folder(create=False)
    secret = None if folder is None else _secret(folder, create=False)
    if secret is None or not isinstance(tag_hex, str):
        return False
    return _tag(secret, name, payload).hex() == tag_hex


def load(name: str):
    """The code object stored as ``name``, or None (missing, foreign or tampered)."""
    import marshal

    folder = _private_folder(create=False)
    if folder is None:
        return None
    secret = _secret(folder, create=False)
    if secret is None:
        return None
    blob = _read_own_file(os.path.join(folder, name), 64 << 20)
    if blob is None or len(blob) <= _TAG:
        return None
    tag, payload = blob[:_TAG], blob[_TAG:]
    # (a timing-safe comparison is not needed: only this user can write the folder)
    if tag != _tag(secret, name, payload):
        return None
    try:
        return marshal.loads(payload)
    except (ValueError, EOFError, TypeError):
        return None


def store(name: str, code) -> None:
    """Keep ``code`` as ``name``, tagged; written to a temporary file, then renamed."""
    import marshal
    import tempfile

    folder = _private_folder(create=True)
    if folder is None:
        return
    secret = _secret(folder, create=True)
    if secret is None:
        return
    payload = marshal.dumps(code)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")  # (mode 0600)
        with os.fdopen(fd, "wb") as handle:
            handle.write(_tag(secret, name, payload))
            handle.write(payload)
        os.replace(tmp, os.path.join(folder, name))
        tmp = None
    except OSError:
        pass
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
