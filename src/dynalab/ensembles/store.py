"""``sweep(..., store=PATH)``: every variant's run written to a folder, chunk by chunk.

The folder holds one file per chunk, named by its variant range
(``variants-000000-004095.npz``, both ends included) and a ``manifest.json``:

* the long table: one row per output time of each variant, columns ``variant`` (int64),
  ``t`` (s), each state by name, each input by name (float64). A variant that did not run
  (a sampled value outside its parameter's domain) has no row; one that stopped early
  has the rows it reached;
* format: ``.npz`` (NumPy, always available; one array per column) or Parquet (``pyarrow``,
  the extra ``dynalab[parquet]``; MATLAB reads it with ``parquetread``). The folder's name
  chooses it: ``store="runs.parquet"`` is Parquet, any other name ``.npz``; or
  ``Store("runs", format="parquet")``. GNU Octave reads neither: ``load_store(path)
  .to_csv(i, "variant.csv")`` writes one variant as CSV;
* each chunk file is written by the machine that called ``sweep`` as its chunk arrives
  (workers need no shared disk), to a temporary name and moved with ``os.replace``: a crash
  or Ctrl-C leaves only whole chunk files, and the manifest (also replaced whole) lists the
  chunks done. The same chunk bounds give the same bytes, whatever order the chunks came in;
* reading it elsewhere: MATLAB (R2019a and later) reads a Parquet chunk with
  ``T = parquetread("runs.parquet/variants-000000-004095.parquet");`` and one variant with
  ``v = T(T.variant == 7, :);``; Python reads either format with :func:`load_store`; GNU
  Octave (no Parquet, no ``.npz``) reads ``load_store(path).to_csv(7, "v7.csv")`` with
  ``data = dlmread("v7.csv", ",", 1, 0);``;
* the manifest records the run (model, n, seed, states, inputs, format, time span). A folder
  that holds anything else (another run's files) is refused with one line: a store starts
  empty or absent. Memory: one chunk's rows at a time.
"""

from __future__ import annotations

import bisect
import io
import json
import os
import zipfile
from dataclasses import dataclass

import numpy as np

from .._files import atomic_open, atomic_path
from ..i18n import _

__all__ = ["Store", "StoredRuns", "as_store", "load_store", "open_store", "store_part",
           "write_part", "MANIFEST", "FORMATS"]

MANIFEST = "manifest.json"
FORMATS = ("npz", "parquet")
#: What a chunk file's name looks like: the first and last variant, zero padded.
_NAME = "variants-{first:06d}-{last:06d}.{ext}"
#: The manifest's version (a reader refuses another).
_VERSION = 1
#: The stores this process is writing: folder -> the manifest being filled.
_OPEN: dict = {}


@dataclass(frozen=True)
class Store:
    """Where and how ``sweep(store=)`` writes the runs.

    Parameters
    ----------
    path : str or path-like
        The folder (created).
    format : {"npz", "parquet"} or None
        None: "parquet" when the folder's name ends in ``.parquet``, else "npz".
    """

    path: str
    format: str | None = None

    def __post_init__(self):
        if not isinstance(self.path, (str, os.PathLike)) or not os.fspath(self.path).strip():
            raise TypeError(_("store must be a folder name (str or path), got {got!r}")
                            .format(got=self.path))
        path = os.fspath(self.path)
        fmt = self.format
        if fmt is None:
            fmt = "parquet" if path.rstrip("/\\").lower().endswith(".parquet") else "npz"
        if fmt not in FORMATS:
            raise ValueError(_("store format must be one of {choices}, got {got!r}")
                             .format(choices=", ".join(FORMATS), got=self.format))
        object.__setattr__(self, "path", path)
        object.__setattr__(self, "format", fmt)


def as_store(store) -> Store:
    """``sweep(store=)``'s value (a folder name or a :class:`Store`) as a :class:`Store`."""
    return store if isinstance(store, Store) else Store(store)


def _require_pyarrow():
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError as exc:  # absent, or installed but broken (built for another NumPy)
        raise ImportError(_("the Parquet store needs a working pyarrow ({reason}): pip install "
                            "\"dynalab[parquet]\" (or use a store folder not ending in "
                            ".parquet, for .npz files)").format(
                                reason=str(exc).splitlines()[0] if str(exc) else "")
                          ) from None
    return pyarrow


def _run_record(spec, store: Store) -> dict:
    """What identifies a run in its manifest."""
    model = spec.model
    return {"version": _VERSION, "model": model.name, "n": int(spec.size),
            "seed": spec.seed, "states": list(model.state_names),
            "inputs": list(model.input_names), "format": store.format,
            "tspan": [float(t) for t in np.asarray(spec.tspan).ravel()],
            "columns": _column_names(model)}


def _column_names(model) -> list:
    names = ["variant", "t", *model.state_names, *model.input_names]
    if len(set(names)) != len(names):
        raise ValueError(_("store: the model's state and input names must differ from each "
                           "other and from 'variant' and 't', got {names}")
                         .format(names=", ".join(names[2:])))
    return names


def _write_manifest(folder: str, record: dict) -> None:
    with atomic_open(os.path.join(folder, MANIFEST), "w", encoding="utf-8") as fh:
        json.dump(record, fh, indent=1, sort_keys=True)
        fh.write("\n")


def open_store(store, spec) -> Store:
    """Create the store's folder and its manifest for the run ``spec``, or refuse.

    Called once per run before its first chunk is written (by :func:`write_part` if not
    before). A folder with any file in it is refused (one line), unless it is the store
    this process is filling for the same run (same manifest record).

    Raises
    ------
    ValueError
        The folder holds other files, or is a file.
    """
    store = as_store(store)
    return _open_record(store, _run_record(spec, store))


def _open_record(store: Store, record: dict) -> Store:
    folder = os.path.abspath(store.path)
    record = dict(record)
    if store.format == "parquet":
        _require_pyarrow()
    current = _OPEN.get(folder)
    if current is not None and _same_run(current, record) and not _complete(current):
        return store  # the run goes on (an interrupted one, continued by the same run)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise ValueError(_("store {path}: this is a file, not a folder").format(path=store.path))
    if os.path.isdir(folder) and os.listdir(folder):
        raise ValueError(_("store {path}: the folder is not empty (it holds another run's "
                           "files); give a new or empty folder").format(path=store.path))
    os.makedirs(folder, exist_ok=True)
    record["chunks"] = []
    _write_manifest(folder, record)
    _OPEN[folder] = record
    return store


def _same_run(a: dict, b: dict) -> bool:
    return all(a.get(key) == value for key, value in b.items())


def _complete(record: dict) -> bool:
    return sum(stop - start for start, stop in record["chunks"]) >= record["n"]


def store_part(spec, start: int, stop: int, batch, good) -> dict:
    """The long table of variants ``[start, stop)`` (what a worker sends back).

    ``batch`` ran the ``good`` variants in order (None if none ran). Returns
    ``{"run": the manifest's record, "table": {column name: 1-D array}}``: ``variant``
    int64, the others float64."""
    model = spec.model
    names = _column_names(model)
    n, m = model.n_states, model.n_inputs
    blocks, variants = [], []
    for k, j in enumerate(np.flatnonzero(np.asarray(good)).tolist()):
        res = batch[k]
        rows = len(res.t)
        u = np.asarray(res.u, dtype=float).reshape(rows, m) if m else np.empty((rows, 0))
        blocks.append(np.column_stack([np.asarray(res.t, dtype=float),
                                       np.asarray(res.x, dtype=float).reshape(rows, n), u]))
        variants.append(np.full(rows, start + j, dtype=np.int64))
    values = np.concatenate(blocks) if blocks else np.empty((0, 1 + n + m))
    table = {"variant": np.concatenate(variants) if variants else np.empty(0, np.int64)}
    for c, name in enumerate(names[1:]):
        table[name] = np.ascontiguousarray(values[:, c])
    return {"run": _run_record(spec, as_store(spec.store)), "table": table}


def _npz_bytes(table: dict) -> bytes:
    """An ``.npz`` of the columns with fixed zip dates (``np.savez`` stamps the time)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        for name, column in table.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(column),
                                          allow_pickle=False)
    return buffer.getvalue()


def chunk_file(start: int, stop: int, fmt: str) -> str:
    """The name of the file of variants ``[start, stop)``."""
    return _NAME.format(first=start, last=stop - 1, ext=fmt)


def write_part(store, start: int, stop: int, stored: dict) -> str:
    """Write the rows of variants ``[start, stop)`` atomically; record the chunk; its path.

    ``stored`` is :func:`store_part`'s; the run's first chunk opens the store
    (:func:`open_store`: a folder of another run is refused here)."""
    store = as_store(store)
    folder = os.path.abspath(store.path)
    _open_record(store, stored["run"])
    record, table = _OPEN[folder], stored["table"]
    if any(a < stop and start < b and [a, b] != [start, stop] for a, b in record["chunks"]):
        # an interrupted run of other chunk sizes: its files are not this run's
        raise ValueError(_("store {path}: the folder is not empty (it holds another run's "
                           "files); give a new or empty folder").format(path=store.path))
    path = os.path.join(folder, chunk_file(start, stop, store.format))
    if store.format == "npz":
        with atomic_open(path, "wb") as fh:
            fh.write(_npz_bytes(table))
    else:
        pa = _require_pyarrow()
        import pyarrow.parquet as pq

        with atomic_path(path) as tmp:
            pq.write_table(pa.table({name: table[name] for name in record["columns"]}), tmp)
    if [start, stop] not in record["chunks"]:
        record["chunks"] = sorted(record["chunks"] + [[start, stop]])
    _write_manifest(folder, record)
    if _complete(record):
        _OPEN.pop(folder, None)  # the next run in this folder is another run: refused
    return path


@dataclass
class StoredVariant:
    """One variant's run read back from a store: ``t`` (s), ``x`` (rows, states), ``u``."""

    variant: int
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray


class StoredRuns:
    """A store read back (:func:`load_store`): ``manifest``, ``variant(i)``, ``table()``."""

    def __init__(self, folder: str, manifest: dict):
        self.folder = folder
        self.manifest = manifest
        self.chunks = [tuple(c) for c in manifest["chunks"]]
        self.starts = [start for start, _stop in self.chunks]

    def __len__(self) -> int:
        return int(self.manifest["n"])

    def _read(self, start: int, stop: int) -> dict:
        path = os.path.join(self.folder, chunk_file(start, stop, self.manifest["format"]))
        if self.manifest["format"] == "npz":
            with np.load(path, allow_pickle=False) as data:
                return {name: data[name] for name in self.manifest["columns"]}
        _require_pyarrow()
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        return {name: table.column(name).to_numpy() for name in self.manifest["columns"]}

    def variant(self, i: int) -> StoredVariant:
        """The rows of variant ``i`` (reads its chunk's file only).

        Raises
        ------
        IndexError
            ``i`` outside ``[0, n)``, or its chunk not written (an interrupted run).
        """
        c = bisect.bisect_right(self.starts, i) - 1
        if not 0 <= i < len(self) or c < 0 or not self.chunks[c][0] <= i < self.chunks[c][1]:
            raise IndexError(_("variant {i} is not in the store (n = {n}, chunks written: "
                               "{chunks})").format(i=i, n=len(self), chunks=len(self.chunks)))
        table = self._read(*self.chunks[c])
        rows = table["variant"] == i
        states, inputs = self.manifest["states"], self.manifest["inputs"]
        x = np.column_stack([table[s][rows] for s in states])
        u = (np.column_stack([table[name][rows] for name in inputs]) if inputs
             else np.empty((int(rows.sum()), 0)))
        return StoredVariant(i, table["t"][rows], x, u)

    def table(self, arrow: bool = False):
        """All the rows: ``{column: array}`` (numpy), or a ``pyarrow.Table`` (``arrow``)."""
        parts = [self._read(start, stop) for start, stop in self.chunks]
        names = self.manifest["columns"]
        columns = {name: np.concatenate([p[name] for p in parts]) if parts
                   else np.empty(0, np.int64 if name == "variant" else float) for name in names}
        if arrow:
            pa = _require_pyarrow()
            return pa.table(columns)
        return columns

    def to_csv(self, i: int, path) -> None:
        """Write variant ``i`` as a CSV (``t``, states, inputs; full precision), atomically."""
        run = self.variant(i)
        header = ["t", *self.manifest["states"], *self.manifest["inputs"]]
        with atomic_open(path, "w", newline="", encoding="utf-8") as fh:
            fh.write(",".join(header) + "\n")
            for row in np.column_stack([run.t, run.x, run.u]):
                fh.write(",".join(repr(float(v)) for v in row) + "\n")


def load_store(path) -> StoredRuns:
    """Read a store written by ``sweep(store=path)``.

    Returns
    -------
    StoredRuns
        ``variant(i)`` -> ``t``, ``x``, ``u`` of variant i; ``table()`` -> every row.

    Raises
    ------
    ValueError
        No readable ``manifest.json`` in the folder.
    """
    folder = os.path.abspath(os.fspath(path))
    try:
        with open(os.path.join(folder, MANIFEST), encoding="utf-8") as fh:
            manifest = json.load(fh)
    except (OSError, ValueError):
        raise ValueError(_("{path}: not a dynalab store (no readable {manifest})")
                         .format(path=path, manifest=MANIFEST)) from None
    if not isinstance(manifest, dict) or manifest.get("version") != _VERSION:
        raise ValueError(_("{path}: a store of another version").format(path=path))
    return StoredRuns(folder, manifest)
