"""numba's disk cache of the compiled loop, under :mod:`.code_cache`'s rule.

numba's cache (``cache=True``) keeps a compiled function as an index (``.nbi``) and its
object code (``.nbc``), both **pickles**: loading them runs code. So dynalab never lets
numba read a file it has not checked (``docs/compiled-loop-design.md``, "numba's cache,
under dynalab's rule"):

* the generated loop is a real file ``<cache>/numba/<entry>.py`` inside dynalab's private
  cache folder (:func:`.code_cache.private_folder`: a real folder of this user, 0700);
  numba's in-tree locator puts its ``__pycache__/<entry>.*.nbi/.nbc`` beside it;
* the entry name is a hash of everything generation reads (``fast.generation_inputs``),
  the numba dialect's generator, numba's and llvmlite's versions;
* after a compile, ``<entry>.tags`` holds a keyed BLAKE2b tag (the folder's secret, kept
  by :mod:`.code_cache`) of the module and of each of numba's files;
* before the module is run, every file of the entry is checked against its tag: if any
  fails, or has no tag, numba's files of the entry are deleted (a failing module too, and
  written again), so numba compiles afresh. The module's text is run from the bytes that
  were checked (never through Python's import, which would write and later trust a
  ``.pyc``).

Any problem (no private folder, a foreign or linked ``numba`` folder, ``NUMBA_CACHE_DIR``
set, which would send numba's files elsewhere, numba choosing another folder) only means
the loop is compiled in memory: a solve never fails because of the cache.
"""

from __future__ import annotations

import contextlib
import os
import sys

from . import code_cache

__all__ = ["SUBFOLDER", "entry_for", "folder", "verified", "load", "load_module",
           "cached_jit", "after_first_call", "entry_files", "cached_bytes", "compile_lock"]

#: The folder inside dynalab's cache folder.
SUBFOLDER = "numba"
#: The generator's own modules (their text is part of every entry's name).
_GENERATOR = ("numba_kernel.py", "loop_dialect.py", "compiled.py", "compiled_cache.py",
              "compiled_signals.py")
_LIMIT = 256 << 20       # bytes read of one file at most
_SOURCES: list = []
_ENTRIES: dict = {}      # the loop's key -> its entry name (hashing reads files: once)
# id(jit) -> [jit, entry, folder, compiles tagged]: numba's files tagged after each call
# that compiled (a loop is also compiled as the compiled sweep's callee, for other types)
_UNSEALED: dict = {}


def _generator_sources() -> list:
    if not _SOURCES:
        here = os.path.dirname(__file__)
        for module in _GENERATOR:
            try:
                with open(os.path.join(here, module), "rb") as handle:
                    _SOURCES.append(handle.read())
            except OSError:  # (no source next to the bytecode: the versions must do)
                _SOURCES.append(b"")
    return _SOURCES


def entry_for(method, n, normcontrol, explicit, kernel_fn, signal_key: str = "") -> str:
    """The entry name of this compiled loop (``nb_<hash>``; imports numba).
    ``signal_key``: a time-varying input's shape (``compiled_signals.CompiledInput.key``;
    "" for a constant input)."""
    key = (method.name, n, bool(normcontrol), bool(explicit), kernel_fn, signal_key)
    if key not in _ENTRIES:
        import llvmlite
        import numba

        from . import fast

        parts = fast.generation_inputs(method, n, normcontrol, explicit, kernel_fn,
                                       bool(signal_key))
        parts = [*parts, repr(("numba dialect", numba.__version__, llvmlite.__version__,
                               sys.version)).encode(), *_generator_sources()]
        if signal_key:  # (the shape, its channels and flags: not the parameters' values)
            parts.append(("input " + signal_key).encode())
        _ENTRIES[key] = "nb_" + code_cache.digest(parts)
    return _ENTRIES[key]


def folder(create: bool = False):
    """``<cache>/numba`` if it (and its ``__pycache__``) can be used, else None."""
    base = code_cache.private_folder(create)
    if base is None:
        return None
    path = os.path.join(base, SUBFOLDER)
    pycache = os.path.join(path, "__pycache__")
    if not (code_cache.safe_folder(path, create) and code_cache.safe_folder(pycache, create)):
        return None
    return path


@contextlib.contextmanager
def compile_lock(entry: str):
    """Held while this process compiles ``entry`` into the cache: another process that
    compiles the same entry (a second sweep's background child, ``dynalab compile
    --sweep``) waits here, then loads what this one wrote instead of compiling it again
    and writing the same files under this one's tags.

    An advisory ``flock`` on ``<cache>/numba/<entry>.lock``, so it is released when the
    process ends, however it ends. No lock (nothing waits) where the cache cannot be used
    or the system has no ``fcntl``."""
    try:
        import fcntl
    except ImportError:  # (not POSIX: two compiles may overlap, as without the lock)
        fcntl = None
    path = folder(create=True)
    fd = None
    if path is not None and fcntl is not None:
        try:
            fd = os.open(os.path.join(path, entry + ".lock"),
                         os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o600)
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:  # (a lock that cannot be taken never stops a compile)
            if fd is not None:
                os.close(fd)
            fd = None
    try:
        yield
    finally:
        if fd is not None:
            os.close(fd)  # (closing releases the lock)


def entry_files(path: str, entry: str) -> list:
    """numba's files of ``entry`` (names inside ``__pycache__``), sorted."""
    try:
        names = os.listdir(os.path.join(path, "__pycache__"))
    except OSError:
        return []
    return sorted(name for name in names if name.startswith(entry + "."))


def _read_tags(path: str, entry: str) -> dict:
    blob = code_cache.read_own_file(os.path.join(path, entry + ".tags"), 1 << 20)
    tags = {}
    for line in (blob or b"").decode("ascii", "replace").splitlines():
        name, _sep, value = line.partition(" ")
        tags[name] = value
    return tags


def _file_ok(path: str, name: str, tags: dict):
    """The bytes of ``name`` (relative to ``path``) if they match their tag, else None."""
    if name not in tags:
        return None
    data = code_cache.read_own_file(os.path.join(path, name), _LIMIT)
    if data is None or not code_cache.verify(name, data, tags[name]):
        return None
    return data


def _numba_names(path: str, entry: str) -> list:
    return ["__pycache__/" + name for name in entry_files(path, entry)]


def verified(entry: str, function: str | None = None) -> bool:
    """Whether ``entry`` is on disk with numba's index (of ``function``, if given: a
    function of the entry's module) and every file matching its tag (nothing is deleted,
    imported or unpickled; imports nothing)."""
    path = folder(create=False)
    if path is None:
        return False
    tags = _read_tags(path, entry)
    names = _numba_names(path, entry)
    index = "__pycache__/" + entry + "." + (function + "-" if function else "")
    if not any(name.endswith(".nbi") and name.startswith(index) for name in names):
        return False
    return all(_file_ok(path, name, tags) is not None for name in [entry + ".py", *names])


def cached_bytes(entry: str) -> int:
    """Bytes on disk of ``entry`` (module, tags, numba's files); 0 if none."""
    path = folder(create=False)
    if path is None:
        return 0
    total = 0
    for name in [entry + ".py", entry + ".tags", *_numba_names(path, entry)]:
        try:
            total += os.lstat(os.path.join(path, name)).st_size
        except OSError:
            pass
    return total


def _remove(path: str, names) -> None:
    for name in names:
        try:
            os.unlink(os.path.join(path, name))
        except OSError:
            pass


def _write(path: str, name: str, data: bytes) -> bool:
    """``data`` as ``path/name`` (0600), written to a temporary file then renamed."""
    import tempfile

    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path, suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, os.path.join(path, name))
        tmp = None
        return True
    except OSError:
        return False
    finally:
        if tmp is not None:
            _remove(path, [tmp])


def _checked_module(path: str, entry: str, text: bytes):
    """The module's bytes, checked: what fails its tag is deleted (numba's files of the
    entry with it), and the module written and tagged again. None: the cache cannot be
    used."""
    tags = _read_tags(path, entry)
    module = entry + ".py"
    names = _numba_names(path, entry)
    data = _file_ok(path, module, tags)
    if data != text or not all(_file_ok(path, name, tags) is not None for name in names):
        _remove(path, names + [entry + ".tags"])
        if data != text:
            _remove(path, [module])
            tag = code_cache.tag(module, text)
            if tag is None or not _write(path, module, text):
                return None
            if not _write(path, entry + ".tags", f"{module} {tag}\n".encode()):
                return None
        else:
            _write(path, entry + ".tags", f"{module} {tags[module]}\n".encode())
        data = _file_ok(path, module, _read_tags(path, entry))
    return data


def _seal(path: str, entry: str) -> None:
    """Tag the module and numba's files of ``entry`` (after numba wrote them)."""
    lines = []
    for name in [entry + ".py", *_numba_names(path, entry)]:
        data = code_cache.read_own_file(os.path.join(path, name), _LIMIT)
        tag = None if data is None else code_cache.tag(name, data)
        if tag is None:  # (unreadable: leave no tags, so nothing of it is ever loaded)
            _remove(path, _numba_names(path, entry) + [entry + ".tags"])
            return
        lines.append(f"{name} {tag}\n")
    _write(path, entry + ".tags", "".join(lines).encode())


def load_module(entry: str, source: str, namespace: dict, what: str = "the compiled loop"):
    """The module of ``source`` as ``<cache>/numba/<entry>.py``, checked first (see the
    module docstring) and run from the checked bytes with ``namespace`` as its globals;
    None when the disk cache cannot be used (compile in memory then). ``what`` names the
    code in the module's first line."""
    import types

    import numba

    if getattr(numba.config, "CACHE_DIR", ""):  # (numba would write and read elsewhere)
        return None
    path = folder(create=True)
    if path is None:
        return None
    text = (f"# generated by dynalab ({what}); checked against {entry}.tags before each "
            f"use\n{source}").encode()
    data = _checked_module(path, entry, text)
    if data is None:
        return None
    module = types.ModuleType(entry)
    module.__file__ = os.path.join(path, entry + ".py")
    module.__dict__.update(namespace)
    sys.modules[entry] = module  # (numba rebuilds the cached code's environment by name)
    exec(compile(data, module.__file__, "exec"), module.__dict__)
    return module


def cached_jit(module, name: str, **options):
    """``numba.njit(cache=True, error_model="numpy", **options)`` of ``module.<name>``
    (a module of :func:`load_module`), or None if numba would keep its files anywhere but
    beside the module. Its new files are tagged after its first call
    (:func:`after_first_call`)."""
    import numba

    path, entry = os.path.dirname(module.__file__), module.__name__
    jit = numba.njit(getattr(module, name), error_model="numpy", cache=True, **options)
    cache_path = getattr(getattr(jit, "_cache", None), "_cache_path", None)
    if cache_path is None or (os.path.realpath(cache_path)
                              != os.path.realpath(os.path.join(path, "__pycache__"))):
        return None  # numba chose another folder (not writable?): nothing read from it
    _UNSEALED[id(jit)] = [jit, entry, path, 0]
    return jit


def load(entry: str, source: str, namespace: dict):
    """The loop ``integrate`` of ``source`` under ``numba.njit(cache=True)``, its module
    written as ``<cache>/numba/<entry>.py`` and checked first (see the module docstring);
    None when the disk cache cannot be used (compile in memory then)."""
    module = load_module(entry, source, namespace)
    return None if module is None else cached_jit(module, "integrate")


def after_first_call(jit) -> None:
    """Tag numba's new files once ``jit`` has compiled (and saved) code: after its first
    call, and after any later call that compiled it for other argument types (a jit of
    :func:`cached_jit`; anything else is ignored)."""
    pending = _UNSEALED.get(id(jit))
    if pending is None:
        return
    misses = sum(pending[0].stats.cache_misses.values())
    if misses > pending[3]:
        pending[3] = misses
        _seal(pending[2], pending[1])
