"""``dynalab sweep MODEL``: many variants of a model, gridded and/or sampled (issue 18).

``--vary NAME=a:b:n`` (repeatable) makes a grid of parameters (n values from a to b as
MATLAB's ``linspace(a, b, n)``; the first ``--vary`` varies slowest, :func:`dynalab.grid`);
``--sample "NAME=normal(m,s)"`` (repeatable; :mod:`dynalab.ensembles.sample_text`) draws
``-n N`` variants from ``--seed S``. With both, each grid point gets ``N`` samples: grid
size x N variants, variant ``g * N + k`` is sample ``k`` of grid point ``g``. The variants
run through :func:`dynalab.sweep` (here, ``--local`` or ``--client ADDR``: the same
numbers) and the tables and the figure land in ``--out``: ``final.csv`` (one row per
variant) or ``summary.csv`` and ``summary.png`` (the quantile bands), ``--format parquet``
for the tables, ``--store`` to keep every run in ``OUT/runs/``. ``--control NAME`` (with
``--track``, ``--umax``, ``--Ts``, as ``dynalab run`` takes them) runs a ready closed-loop
scenario's controller, designed once on the nominal model, on every variant: its robustness.
"""

from __future__ import annotations

import os
import re
import warnings

import numpy as np

from .cli_common import (CliError, add_option_flags, check_out_folder, input_from_args,
                         model_from_args, one_line, options_from_args, time_and_state,
                         u_count_error, wrote_line)
from .cli_control import add_control_flags, control_scenario
from .i18n import _, ngettext

__all__ = ["add_sweep_parser", "cmd_sweep", "parse_vary", "parse_times", "parse_quantiles"]

_NUMBER = r"\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*"
_VARY = re.compile(r"\s*([A-Za-z_]\w*)\s*=" + _NUMBER + ":" + _NUMBER + r":\s*(\d+)\s*")
_COLON = re.compile(_NUMBER + ":" + _NUMBER + ":" + _NUMBER)
#: Summary times when --times is not given: this many, evenly from t0 to tf.
DEFAULT_TIMES = 101


def add_sweep_parser(sub) -> None:
    """The ``sweep`` sub-command and its flags (registered by :mod:`dynalab.cli`)."""
    from .cli_common import MODEL_HELP
    from .ensembles.chunks import DEFAULT_CHUNK

    p = sub.add_parser("sweep", help=_("run many variants of a model (grid and/or Monte "
                                       "Carlo) and write a summary or the final states"),
                       description=_("Run many variants of a model: a grid (--vary) and/or "
                                     "random samples (--sample, -n, --seed), here or on a "
                                     "Dask cluster. Exit code 0: done; 1: some variants "
                                     "failed (the others are written); 2: an error."))
    p.add_argument("model", help=_(MODEL_HELP))
    p.add_argument("--t", help=_("time span t0,tf (s), default 0,10 (with --control: the "
                                 "scenario's span)"))
    p.add_argument("--x0", help=_("initial state, comma-separated, in state order (default: "
                                  "the model's, or the scenario's with --control)"))
    p.add_argument("--u", help=_("input: numbers '3,2,0,30' or expressions of t and the "
                                 "states, e.g. '0.02*sin(2*pi*t)'"))
    p.add_argument("--set", action="append", metavar=_("NAME=VALUE"),
                   help=_("change a parameter (repeatable), e.g. --set m1=10"))
    p.add_argument("--vary", action="append", metavar=_("NAME=a:b:n"),
                   help=_("a grid axis (repeatable): n values of parameter NAME from a to b, "
                          "as MATLAB's linspace(a,b,n); the first --vary varies slowest"))
    p.add_argument("--sample", action="append", metavar=_("NAME=DIST(a,b)"),
                   help=_("a random value (repeatable): NAME a parameter, x0[i] or u[i]; "
                          "DIST normal(mean,std), uniform(low,high) or lognormal(mu,sigma)"))
    p.add_argument("-n", type=int, help=_("the number of samples (with --sample); with "
                                          "--vary, samples at each grid point"))
    p.add_argument("--seed", type=int, help=_("seed of the samples, an integer >= 0 "
                                              "(default: a fresh one, printed)"))
    where = p.add_mutually_exclusive_group()
    where.add_argument("--client", metavar=_("ADDRESS"),
                       help=_("run on a Dask cluster, e.g. tcp://192.168.1.10:8786 "
                              "(needs dynalab[cluster])"))
    where.add_argument("--local", action="store_true",
                       help=_("run on a Dask cluster of this computer's cores"))
    p.add_argument("--chunk", type=int,
                   help=_("variants per chunk (default {n}; on a cluster with --output final, "
                          "sized from a first chunk timed here)").format(n=DEFAULT_CHUNK))
    p.add_argument("--solver", default="ode45", choices=("ode45", "ode23"),
                   help=_("ode45 (default) or ode23"))
    add_control_flags(p)  # a closed loop's variants: the robustness of its controller
    add_option_flags(p)
    p.add_argument("--output", default="summary", choices=("summary", "final"),
                   help=_("summary (default): mean, std and quantiles on a time grid; "
                          "final: the final state of each variant"))
    p.add_argument("--quantiles", default="5,50,95",
                   help=_("quantiles of the summary in percent, default 5,50,95"))
    p.add_argument("--times", help=_("times of the summary (s), a:step:b or comma-separated "
                                     "(default {n} times from t0 to tf)")
                   .format(n=DEFAULT_TIMES))
    p.add_argument("--format", default="csv", choices=("csv", "parquet"),
                   help=_("format of the tables and of --store, default csv (parquet needs "
                          "dynalab[parquet])"))
    p.add_argument("--store", action="store_true",
                   help=_("also keep every run in OUT/runs/ (.npz, or Parquet with --format "
                          "parquet; the folder must be new or empty)"))
    p.add_argument("--out", default="out", help=_("output folder, default ./out"))
    p.set_defaults(func=cmd_sweep)


def parse_vary(texts) -> dict:
    """``--vary NAME=a:b:n`` items as ``{NAME: np.linspace(a, b, n)}``, in the order given."""
    axes = {}
    for text in texts or []:
        found = _VARY.fullmatch(text)
        if found is None:
            raise CliError(_("--vary {text!r}: expected NAME=a:b:n (n values from a to b), "
                             "e.g. m1=10:20:11").format(text=text))
        name, a, b, count = found[1], float(found[2]), float(found[3]), int(found[4])
        if not (np.isfinite(a) and np.isfinite(b)) or count < 2:
            raise CliError(_("--vary {text!r}: a and b must be finite and n >= 2 (one value: "
                             "--set NAME=VALUE)").format(text=text))
        if name in axes:
            raise CliError(_("--vary: {name} is given twice").format(name=name))
        axes[name] = np.linspace(a, b, count)
    return axes


def parse_times(text, tspan) -> np.ndarray:
    """``--times`` (``a:step:b`` or numbers) in ``[t0, tf]``; default `DEFAULT_TIMES`."""
    t0, tf = tspan[0], tspan[-1]
    if text is None:
        return np.linspace(t0, tf, DEFAULT_TIMES)
    found = _COLON.fullmatch(text)
    if found:
        a, step, b = (float(v) for v in found.groups())
        if not step > 0 or not np.isfinite(a + step + b) or b < a:
            raise CliError(_("--times {text!r}: a:step:b needs a finite step > 0 and b >= a")
                           .format(text=text))
        times = a + step * np.arange(int(np.floor((b - a) / step * (1 + 1e-12))) + 1)
    else:
        from .cli_common import parse_numbers

        times = np.array(parse_numbers(text, "--times"))
    if np.any(np.diff(times) <= 0) or times[0] < min(t0, tf) or times[-1] > max(t0, tf):
        raise CliError(_("--times {text!r}: expected increasing times within --t "
                         "[{t0:g}, {tf:g}]").format(text=text, t0=t0, tf=tf))
    return times


def parse_quantiles(text: str) -> tuple:
    """``--quantiles 5,50,95`` (percent) as fractions ``(0.05, 0.5, 0.95)``."""
    from .cli_common import parse_numbers

    values = parse_numbers(text, "--quantiles")
    if any(not 0 <= v <= 100 for v in values):
        raise CliError(_("--quantiles {text!r}: expected percentages from 0 to 100")
                       .format(text=text))
    return tuple(v / 100 for v in values)


def _randoms(args, model, x0, u):
    """``--sample`` as sweep's params dict and the x0 / u with distributions in them."""
    from .ensembles.sample_text import parse_sample

    params = {}
    x0 = list(model.default_x0 if x0 is None else x0)
    for text in args.sample or []:
        try:
            where, key, distribution = parse_sample(text)
        except ValueError as exc:
            raise CliError(one_line(exc)) from None
        if where == "params":
            params[key] = distribution
            continue
        if where == "u" and args.control is not None:
            raise CliError(_("--sample {text!r}: u[{i}] cannot be sampled with --control (the "
                             "controller computes the input)").format(text=text, i=key))
        values, size, flag = (x0, model.n_states, "x0") if where == "x0" else (u, model.n_inputs,
                                                                               "u")
        if where == "u" and values is None and not callable(model.default_u):
            u = values = [float(v) for v in np.ravel(model.default_u)]
        if values is None or callable(values):
            raise CliError(_("--sample {text!r}: u[i] needs constant numbers in --u")
                           .format(text=text))
        if key >= size:
            raise CliError(_("--sample {text!r}: {flag} has {size} entries (index 0 to "
                             "{last})").format(text=text, flag=flag, size=size, last=size - 1))
        values[key] = distribution
    return params, x0, u


def _variants(args, model, scn=None):
    """Everything sweep needs from the flags: x0, u, params, n and seed (checked); with
    ``scn`` (``--control``), its initial state and controller."""
    from .ensembles.sampling import fresh_seed

    if scn is not None:
        x0, u = list(scn.x0), scn.controller
    else:
        _tspan, x0 = time_and_state(args, model)
        u = input_from_args(model, args.u)
    if isinstance(u, np.ndarray):
        if u.size != model.n_inputs:
            raise CliError(u_count_error(model, u.size))
        u = list(u)
    sampled, x0, u = _randoms(args, model, x0, u)
    axes = parse_vary(args.vary)
    twice = sorted(set(axes) & set(sampled))
    if twice:
        raise CliError(_("{name} is given to both --vary and --sample").format(name=twice[0]))
    random = bool(args.sample)
    if random and (args.n is None or args.n < 1):
        raise CliError(_("--sample needs -n N (N >= 1, the number of samples)"))
    if not random and args.n is not None:
        raise CliError(_("-n is the number of samples: give it with --sample"))
    if args.seed is not None and args.seed < 0:
        raise CliError(_("--seed must be an integer >= 0, got {got}").format(got=args.seed))
    # a fresh seed a person can retype (MATLAB's rng takes 0 to 2^32 - 1 too)
    seed = args.seed if args.seed is not None or not random else fresh_seed() % 2 ** 32
    params, size = {}, 1
    if axes:
        from .ensembles.sampling import grid

        # N samples at each grid point: variant g * N + k is sample k of point g
        repeat = args.n if random else 1
        params = {name: np.repeat(values, repeat) for name, values in grid(**axes).items()}
        size = len(next(iter(params.values())))
    params.update(sampled)
    n = (size if axes else args.n) if random else None
    return x0, u, params, n, seed


def _check_before_running(args):
    """What can be refused before any variant runs: the folders, the extras, the flags."""
    import importlib.util

    check_out_folder(args.out)
    if args.chunk is not None and args.chunk < 1:
        raise CliError(_("--chunk must be an integer >= 1, got {got}").format(got=args.chunk))
    if (args.local or args.client) and importlib.util.find_spec("distributed") is None:
        raise CliError(_("--local and --client need Dask: pip install \"dynalab[cluster]\""))
    if args.format == "parquet" and importlib.util.find_spec("pyarrow") is None:
        raise CliError(_("--format parquet needs pyarrow: pip install \"dynalab[parquet]\""))
    runs = os.path.join(args.out, "runs")
    if args.store and os.path.isdir(runs) and os.listdir(runs):
        raise CliError(_("--store: {path} is not empty (it holds another run); remove it or "
                         "choose another --out").format(path=runs))


def cmd_sweep(args) -> int:
    """``dynalab sweep``: run the variants, write the tables (and the figure), report."""
    from . import sweep

    _check_before_running(args)
    scn = control_scenario(args)  # (None without --control)
    model = model_from_args(args.model, args.set) if scn is None else scn.model
    tspan = time_and_state(args, model)[0] if scn is None else scn.tspan
    tspan = (0.0, 10.0) if tspan is None else tspan
    x0, u, params, n, seed = _variants(args, model, scn)
    output = "final"
    if args.output == "summary":
        output = _summary_output(args, tspan)
    store = None
    if args.store:
        from .ensembles.store import Store

        store = Store(os.path.join(args.out, "runs"), format="npz" if args.format == "csv"
                      else "parquet")
    if seed is not None and args.seed is None:
        print(_("seed: {seed} (repeat this run with --seed {seed})").format(seed=seed))
    client = "local" if args.local else args.client
    with warnings.catch_warnings():
        from .solvers.step_control import SolverWarning

        warnings.simplefilter("ignore", SolverWarning)  # the failures: one line below
        try:
            result = sweep(model, tspan, x0=x0, u=u, params=params or None,
                           solver=args.solver, options=options_from_args(args), n=n,
                           seed=seed, chunk=args.chunk, output=output, client=client,
                           store=store)
        except ImportError as exc:
            raise CliError(one_line(exc)) from None
    os.makedirs(args.out, exist_ok=True)
    lines = _write(args, result)
    size = n if n is not None else (len(next(iter(params.values()))) if params else 1)
    return _report(result, lines, store, size)


def _summary_output(args, tspan):
    """``--output summary``: the summary's times and quantiles as sweep's output."""
    try:
        from .ensembles import Summary
    except ImportError:
        raise CliError(_("--output summary is not available in this version of dynalab; use "
                         "--output final")) from None
    return Summary(times=parse_times(args.times, tspan),
                   quantiles=parse_quantiles(args.quantiles))


def _write(args, result) -> list:
    """Write the table (and the band figure of a summary); the ``wrote`` lines."""
    from ._files import atomic_path

    stem = "summary" if args.output == "summary" else "final"
    path = os.path.join(args.out, f"{stem}.{args.format}")
    existed = os.path.exists(path)
    if args.format == "csv":
        result.to_csv(path)
    else:
        _write_parquet(result, path)
    lines = [wrote_line(path, existed)]
    if args.output == "summary":
        figure = os.path.join(args.out, "summary.png")
        existed = os.path.exists(figure)
        fig = result.plot()
        try:
            with atomic_path(figure, suffix=".png") as tmp:
                fig.savefig(tmp, format="png")
        finally:
            import matplotlib.pyplot as plt

            plt.close(fig)
        lines.append(wrote_line(figure, existed))
    return lines


def _write_parquet(result, path) -> None:
    """The table as Parquet: the CSV's columns (final), or the CSV read back (summary)."""
    import tempfile

    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from ._files import atomic_path

    with tempfile.TemporaryDirectory() as folder:
        csv = os.path.join(folder, "table.csv")
        result.to_csv(csv)  # the same columns and numbers as --format csv
        table = pacsv.read_csv(csv)
    table = pa.table({name: table.column(name) for name in table.column_names})
    with atomic_path(path, suffix=".parquet") as tmp:
        pq.write_table(table, tmp)


def _failures(result, size):
    """How many variants failed, and the first one's message (None for a summary)."""
    if hasattr(result, "success"):  # EnsembleFinal
        success = np.asarray(result.success, dtype=bool)
        failed = int(np.sum(~success))
        first = next((m for m, ok in zip(result.messages, success) if not ok), None)
        return failed, first
    failed = np.asarray(result.failed)  # EnsembleSummary: a count, a mask or indices
    if failed.dtype == bool:
        return int(failed.sum()), None
    return (int(failed) if failed.ndim == 0 else int(failed.size)), None


def _report(result, lines, store, size) -> int:
    """Print what was written and how many variants failed; the exit code."""
    for line in lines:
        print(line)
    if store is not None:
        print(wrote_line(store.path + os.sep, False))
    failed, first = _failures(result, size)
    print(ngettext("{size} variant, {failed} failed", "{size} variants, {failed} failed",
                   size).format(size=size, failed=failed))
    if first:
        print(_("  first failure: {message}").format(message=one_line(first)))
    return 1 if failed else 0
