"""Run GNU Octave (``octave-cli``) as a black box and read back its ODE solver output.

This is a helper module for the parity tests, not a test file. Octave is started once
per batch of cases: :func:`run_cases` writes one script that solves every case and
writes the results to a text file at full precision (``%.17g``), runs it, and parses
that file. Octave's startup costs about a second, so batch the cases.

Result file format (one record per case, lines separated by ``\\n``)::

    #case NAME
    #t N             then N lines, one value each
    #y N M           then N lines of M values
    #stats NSTEPS NFAILED NFEVALS
    #te K / #ye K M / #ie K   (only when the case has Events)
    #warn TEXT       (the last warning of the run, if any)
    #error TEXT      (the run failed; the other records are missing)
    #end
"""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

OCTAVE = os.environ.get("DYNALAB_OCTAVE", "octave-cli")
OCTAVE_FLAGS = ("--no-gui", "--quiet", "--norc", "--no-window-system")


class OctaveError(RuntimeError):
    """octave-cli failed, timed out, or a case raised an Octave error."""


def octave_available() -> bool:
    """True if ``octave-cli`` is on PATH and starts."""
    exe = shutil.which(OCTAVE)
    if exe is None:
        return False
    try:
        proc = subprocess.run(
            [exe, *OCTAVE_FLAGS, "--eval", "printf('%d', 1+1)"],
            capture_output=True, text=True, timeout=60,
        )
    except (OSError, subprocess.SubprocessError):
        return False
    return proc.returncode == 0 and proc.stdout.strip().endswith("2")


def octave_version() -> str:
    return run_octave("printf('%s\\n', version());").strip().splitlines()[-1]


def run_octave(script: str, timeout: float = 300.0, workdir: str | None = None) -> str:
    """Write ``script`` to a temporary directory, run it with octave-cli, return stdout."""
    with tempfile.TemporaryDirectory(prefix="dynalab-octave-") as tmp:
        wd = workdir or tmp
        path = os.path.join(wd, "dynalab_script.m")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(script)
        try:
            proc = subprocess.run(
                [OCTAVE, *OCTAVE_FLAGS, path],
                cwd=wd, capture_output=True, text=True, timeout=timeout,
            )
        except subprocess.TimeoutExpired as exc:
            raise OctaveError(f"octave-cli timed out after {timeout} s") from exc
        if proc.returncode != 0:
            raise OctaveError(
                f"octave-cli exited with {proc.returncode}\nstdout:\n{proc.stdout}\n"
                f"stderr:\n{proc.stderr}"
            )
        return proc.stdout


# --------------------------------------------------------------------------- literals


class Code(str):
    """A string that is pasted into the Octave script verbatim (not quoted)."""


def literal(value: Any) -> str:
    """Format a Python value as an Octave literal (numbers at full precision)."""
    if isinstance(value, Code):
        return str(value)
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.integer, np.floating)):
        x = float(value)
        if math.isnan(x):
            return "NaN"
        if math.isinf(x):
            return "Inf" if x > 0 else "-Inf"
        return repr(x)  # repr round-trips; Octave parses it exactly
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return literal(float(arr))
    if arr.ndim == 1:
        return "[" + ", ".join(literal(float(v)) for v in arr) + "]"
    if arr.ndim == 2:
        return "[" + "; ".join(", ".join(literal(float(v)) for v in row) for row in arr) + "]"
    raise TypeError(f"cannot format {value!r} for Octave")


# --------------------------------------------------------------------------- cases


@dataclass
class OdeCase:
    """One Octave solver run.

    ``f`` (and ``events``) are Octave expressions for function handles, e.g.
    ``"@(t,y) -y"``. ``options`` maps Octave option names to values (see
    :func:`literal`). ``stats=True`` turns ``Stats`` on and reads the three
    printed lines (captured with ``evalc``) of the same run.

    ``refine=R``: first solve over ``[tspan(1) tspan(end)]``, then solve again with
    the explicit output times that split each of those steps into R equal parts
    (``t_old + (t_new - t_old)*k/R``, k = 1..R, the last one being t_new itself),
    i.e. the rows Octave >= 8 returns for Refine = R, computed with Octave 7.3's
    explicit-tspan interpolation (the step sequence is the same in both runs).
    """

    name: str
    f: str
    tspan: Sequence[float]
    y0: Sequence[float]
    options: Mapping[str, Any] = field(default_factory=dict)
    solver: str = "ode45"
    events: str | None = None
    stats: bool = True
    refine: int | None = None


@dataclass
class OdeOutput:
    name: str
    t: np.ndarray
    y: np.ndarray
    nsteps: int | None = None
    nfailed: int | None = None
    nfevals: int | None = None
    te: np.ndarray | None = None
    ye: np.ndarray | None = None
    ie: np.ndarray | None = None  # 1-based, as Octave returns them
    warning: str | None = None
    error: str | None = None


_PRELUDE = r"""
1;
function dl_write_matrix(fid, tag, a)
  fprintf(fid, '#%s %d %d\n', tag, rows(a), columns(a));
  if (! isempty(a))
    fmt = [repmat('%.17g ', 1, columns(a))(1:end-1), '\n'];
    fprintf(fid, fmt, a.');
  end
end
function dl_write_vector(fid, tag, v)
  v = v(:);
  fprintf(fid, '#%s %d\n', tag, numel(v));
  fprintf(fid, '%.17g\n', v);
end
warning('off', 'all');
warning('on', 'integrate_adaptive:unexpected_termination');
"""


def _case_block(case: OdeCase, index: int) -> str:
    opt_args = []
    for key, value in case.options.items():
        opt_args += [literal(str(key)), literal(value)]
    if case.events is not None:
        opt_args += ["'Events'", case.events]
    opts = "odeset(" + ", ".join(opt_args) + ")"
    tspan = literal(np.atleast_1d(np.asarray(case.tspan, dtype=float)))
    y0 = literal(np.atleast_1d(np.asarray(case.y0, dtype=float)))
    name = case.name.replace("\n", " ")
    lines = [
        f"% case {index}: {name}",
        f"fprintf(fid, '#case %s\\n', {literal(name)});",
        "try",
        f"  dl_f = {case.f};",
        f"  dl_opts = {opts};",
        f"  dl_tspan = {tspan};",
        f"  dl_y0 = {y0};",
        "  lastwarn('');",
    ]
    if case.refine is not None:
        lines += [
            f"  [dl_tb, dl_yb] = {case.solver}(dl_f, dl_tspan([1 end]), dl_y0, dl_opts);",
            f"  dl_tq = dl_tb(1:end-1) + diff(dl_tb) * ((1:{int(case.refine)}) / {int(case.refine)});",
            "  dl_tq(:, end) = dl_tb(2:end);",
            "  dl_tspan = [dl_tb(1); reshape(dl_tq.', [], 1)];",
        ]
    outs = "[dl_t, dl_y, dl_te, dl_ye, dl_ie]" if case.events is not None else "[dl_t, dl_y]"
    if case.stats:
        # Stats "on" prints three lines; capture them with evalc in the same run.
        lines += [
            "  dl_opts = odeset(dl_opts, 'Stats', 'on');",
            f"  dl_out = evalc('{outs} = {case.solver}(dl_f, dl_tspan, dl_y0, dl_opts);');",
        ]
    else:
        lines += [f"  {outs} = {case.solver}(dl_f, dl_tspan, dl_y0, dl_opts);"]
    lines += [
        "  dl_w = lastwarn();",
        "  dl_write_vector(fid, 't', dl_t);",
        "  dl_write_matrix(fid, 'y', dl_y);",
    ]
    if case.events is not None:
        lines += [
            "  dl_write_vector(fid, 'te', dl_te);",
            "  dl_write_matrix(fid, 'ye', dl_ye);",
            "  dl_write_vector(fid, 'ie', dl_ie);",
        ]
    if case.stats:
        lines += [
            "  dl_n = regexp(dl_out, ['successful steps:\\s*(\\d+).*failed attempts:\\s*(\\d+)'"
            " '.*function calls:\\s*(\\d+)'], 'tokens', 'once');",
            "  if (numel(dl_n) == 3)",
            "    fprintf(fid, '#stats %s %s %s\\n', dl_n{:});",
            "  end",
        ]
    lines += [
        "  if (! isempty(dl_w))",
        "    fprintf(fid, '#warn %s\\n', strrep(dl_w, \"\\n\", ' '));",
        "  end",
        "catch dl_err",
        "  fprintf(fid, '#error %s\\n', strrep(dl_err.message, \"\\n\", ' '));",
        "end",
        "fprintf(fid, '#end\\n');",
        "",
    ]
    return "\n".join(lines)


def build_script(cases: Sequence[OdeCase], outfile: str) -> str:
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise ValueError("case names must be unique")
    parts = [_PRELUDE, f"fid = fopen({literal(outfile)}, 'w');"]
    parts += [_case_block(c, i) for i, c in enumerate(cases)]
    parts.append("fclose(fid);\nprintf('dynalab-octave-done\\n');\n")
    return "\n".join(parts)


def parse_results(text: str) -> dict[str, OdeOutput]:
    lines = text.splitlines()
    out: dict[str, OdeOutput] = {}
    i = 0
    cur: dict[str, Any] | None = None

    def read_rows(n: int) -> list[list[float]]:
        nonlocal i
        rows = [[float(v) for v in lines[i + k].split()] for k in range(n)]
        i += n
        return rows

    while i < len(lines):
        line = lines[i]
        i += 1
        if not line.startswith("#"):
            raise ValueError(f"unexpected line {i}: {line!r}")
        tag, _, rest = line[1:].partition(" ")
        if tag == "case":
            cur = {"name": rest}
        elif cur is None:
            raise ValueError(f"record before #case at line {i}")
        elif tag in ("t", "te", "ie"):
            n = int(rest)
            cur[tag] = np.array([r[0] for r in read_rows(n)], dtype=float)
        elif tag in ("y", "ye"):
            n, m = (int(v) for v in rest.split())
            rows = read_rows(n)
            cur[tag] = np.array(rows, dtype=float).reshape(n, m)
        elif tag == "stats":
            cur["nsteps"], cur["nfailed"], cur["nfevals"] = (int(v) for v in rest.split())
        elif tag == "warn":
            cur["warning"] = rest
        elif tag == "error":
            cur["error"] = rest
        elif tag == "end":
            name = cur.pop("name")
            res = OdeOutput(
                name=name,
                t=cur.pop("t", np.empty(0)),
                y=cur.pop("y", np.empty((0, 0))),
                **cur,
            )
            if res.ie is not None:
                res.ie = res.ie.astype(int)
            out[name] = res
            cur = None
        else:
            raise ValueError(f"unknown record {tag!r} at line {i}")
    return out


#: The result file's name, relative to the folder the script runs in.
_RESULT_FILE = "results.txt"


def _results_text(script: str, timeout: float) -> str:
    """Run a script of :func:`build_script` (written for ``_RESULT_FILE``); its result text."""
    with tempfile.TemporaryDirectory(prefix="dynalab-octave-") as tmp:
        stdout = run_octave(script, timeout=timeout, workdir=tmp)
        if "dynalab-octave-done" not in stdout:
            raise OctaveError(f"the Octave script did not finish:\n{stdout}")
        with open(os.path.join(tmp, _RESULT_FILE), encoding="utf-8") as fh:
            return fh.read()


def run_cases(cases: Sequence[OdeCase], timeout: float = 600.0,
              raise_on_error: bool = False) -> dict[str, OdeOutput]:
    """Solve all ``cases`` in one octave-cli run; return ``{name: OdeOutput}``."""
    results = parse_results(_results_text(build_script(cases, _RESULT_FILE), timeout))
    missing = [c.name for c in cases if c.name not in results]
    if missing:
        raise OctaveError(f"no Octave result for {missing}")
    if raise_on_error:
        bad = {n: r.error for n, r in results.items() if r.error}
        if bad:
            raise OctaveError(f"Octave errors: {bad}")
    return results


# --------------------------------------------------------------------------- session cache


def case_key(case: OdeCase) -> str:
    """What decides a case's output: its script block without its name (equal keys, equal runs)."""
    return _case_block(dataclasses.replace(case, name=""), 0)


class ReferenceRuns:
    """The Octave reference runs of one test session, each solved once.

    Test modules declare their cases (``OCTAVE_CASES``; ``conftest.py`` registers those of
    the collected modules before any test runs). The first :meth:`solve` runs every case
    registered and not yet solved in one octave-cli start-up; equal cases of different
    modules (the same script block under another name) are solved once. With
    ``cache_dir`` (the folder all pytest-xdist workers of a run share) the result text of
    a batch is kept there under the batch's hash, written under a file lock: the worker
    that comes second reads it instead of starting Octave again.
    """

    def __init__(self, cache_dir: str | None = None) -> None:
        self.cache_dir = cache_dir
        self._pending: dict[str, OdeCase] = {}  # key -> case, in registration order
        self._solved: dict[str, OdeOutput] = {}  # key -> output
        self.batches = 0  # octave-cli start-ups made by this process

    def register(self, cases: Sequence[OdeCase]) -> None:
        """Add ``cases`` to the next batch (those already solved or pending are skipped)."""
        for case in cases:
            key = case_key(case)
            if key not in self._solved:
                self._pending.setdefault(key, case)

    def solve(self, cases: Sequence[OdeCase]) -> dict[str, OdeOutput]:
        """``{case.name: OdeOutput}`` for ``cases``; OctaveError if one of them failed."""
        names = [c.name for c in cases]
        if len(set(names)) != len(names):
            raise ValueError("case names must be unique")
        self.register(cases)
        if self._pending:
            self._run_pending()
        out = {}
        for case in cases:
            ref = self._solved[case_key(case)]
            if ref.error:
                raise OctaveError(f"Octave error in {case.name!r}: {ref.error}")
            out[case.name] = dataclasses.replace(ref, name=case.name)
        return out

    def _run_pending(self, timeout: float = 600.0) -> None:
        keys = list(self._pending)
        batch = [dataclasses.replace(self._pending[k], name=f"case{i}") for i, k in enumerate(keys)]
        script = build_script(batch, _RESULT_FILE)
        results = parse_results(self._cached_text(script, timeout))
        for key, case in zip(keys, batch):
            if case.name not in results:
                raise OctaveError(f"no Octave result for {self._pending[key].name!r}")
            self._solved[key] = results[case.name]
            del self._pending[key]

    def _cached_text(self, script: str, timeout: float) -> str:
        if self.cache_dir is None:
            self.batches += 1
            return _results_text(script, timeout)
        digest = hashlib.sha256(script.encode("utf-8")).hexdigest()[:24]
        path = os.path.join(self.cache_dir, f"octave-references-{digest}.txt")
        with open(path + ".lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # the other workers wait for the first one
            if os.path.exists(path):
                with open(path, encoding="utf-8") as fh:
                    return fh.read()
            self.batches += 1
            text = _results_text(script, timeout)
            with open(path + ".part", "w", encoding="utf-8") as fh:
                fh.write(text)
            os.replace(path + ".part", path)
            return text


#: The session's reference runs (``conftest.py`` sets ``cache_dir``; fixture ``octave_references``).
REFERENCES = ReferenceRuns()
