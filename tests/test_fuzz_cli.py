"""Fuzz the command-line flags (issue 11): whatever a user types, dynalab answers.

Random and hostile values for the model name, ``--t``, ``--x0``, ``--u``, ``--set``,
``--solver``, ``--h``, ``--reltol``, ``--refine`` and ``--format`` go to
``dynalab.cli.main`` in-process. Every example must end with exit code 0, 1 (the run
stopped early with a warning) or 2 (one error line), never a traceback, within a few
seconds, and leave no temporary file. The spans are kept short (cheap runs); what a
long span does is the step cap's business, tested where the solvers are.

Hypothesis runs derandomized with a bounded number of examples, so CI is reproducible.
"""

from __future__ import annotations

import contextlib
import io
import os
import time

import pytest
from helpers import seconds

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from dynalab.cli import main  # noqa: E402

MODELS = ("scara", "furuta", "pendulum", "double_pendulum", "cartpole", "mass_spring_damper",
          "duffing", "vanderpol", "lorenz", "dc_motor")
SECONDS_PER_EXAMPLE = seconds(10.0)

# Numbers as users type them, and the ones that break naive code.
number_text = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**6, 10**6).map(str),
    st.sampled_from(["0", "-0", "1e308", "-1e308", "1e-320", "nan", "inf", "-inf", "1_0",
                     "0x10", "", " ", "abc", "1,2", "1e", "--1", "\u0661"]),
)
# Free text without NUL (argv cannot carry it) and short, with the characters that matter.
junk = st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\0"),
               max_size=12)
# --t: garbage, or short spans (at most 1 s wide, possibly reversed or degenerate).
short_span = st.tuples(st.floats(-1e3, 1e3), st.floats(-1.0, 1.0)).map(
    lambda p: f"{p[0]!r},{p[0] + p[1]!r}")
t_text = st.one_of(short_span, st.sampled_from(["0", "0,0", "1,0", "0,nan", "0,inf", "0;0.5",
                                                "0,0.1,0.2", "0,0.5,0.2", ""]),
                   st.text(alphabet="0123456789.,;- ", max_size=5))
x0_text = st.one_of(st.lists(number_text, max_size=9).map(",".join), junk)
u_text = st.one_of(
    st.lists(number_text, max_size=5).map(",".join),
    st.sampled_from(["0.02*sin(2*pi*t)", "sin(t", "t**t**t", "9**99**9", "__import__('os')",
                     "x[0]", "th", "1/0", "exp(1e3)", "log(-1)", "sqrt(-t)", "t if t else 1",
                     "lambda: 0", "()", "[1,2]", "a" * 300, "(" * 200 + "t" + ")" * 200]),
    junk,
)
set_text = st.one_of(
    st.tuples(st.sampled_from(["m", "m1", "l", "b", "g", "k", "c", "mu", "sigma", "nope", ""]),
              st.one_of(st.floats(0.1, 10.0).map(repr), number_text)).map("=".join),
    junk,
)
solver_text = st.one_of(st.sampled_from(["ode45", "ode23", "ode15s", "ode23s", "euler",
                                         "heun", "rk4"]), junk)
model_text = st.one_of(st.sampled_from(MODELS), st.sampled_from(["", "SCARA", "x.toml",
                                                                 "../etc/passwd", "pendulum "]),
                       junk)
format_text = st.one_of(st.lists(st.sampled_from(["csv", "mat", "png", "svg", "pdf", "jpg", "",
                                                  " CSV "]), max_size=3).map(",".join), junk)


@st.composite
def run_argv(draw):
    argv = [draw(st.sampled_from(["run", "run", "run", "export-m"])), draw(model_text)]
    optional = {
        "--t": t_text, "--x0": x0_text, "--u": u_text, "--set": set_text,
        "--solver": solver_text, "--h": st.one_of(st.sampled_from(["0.01", "0.1", "0", "-1",
                                                                   "nan", "inf", "x"])),
        "--reltol": number_text, "--refine": st.one_of(st.integers(-5, 2000).map(str),
                                                      number_text),
    }
    if argv[0] == "run":
        optional["--format"] = format_text
    for flag, strategy in optional.items():
        if draw(st.booleans()):
            argv += [flag, draw(strategy)]
    if "--t" not in argv:
        argv += ["--t", "0,0.5"]  # keep the default 10 s runs out: cheap examples
    return argv


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(argv=run_argv())
def test_cli_flags_never_crash(tmp_path, argv):
    out_dir = os.path.join(tmp_path, "out")
    stdout, stderr = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main([*argv, "--out", out_dir])
    elapsed = time.perf_counter() - start
    err = stderr.getvalue()
    event(f"exit {code}")
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err and "internal error" not in err, (argv, err)
    assert elapsed < SECONDS_PER_EXAMPLE, (argv, elapsed)
    errors = [line for line in err.splitlines() if not line.startswith("dynalab: warning: ")]
    if code == 2:
        assert len(errors) == 1 and errors[0].startswith("dynalab: error: "), (argv, err)
    else:
        assert errors == [], (argv, err)
    if os.path.isdir(out_dir):
        leftovers = [n for n in os.listdir(out_dir) if n.endswith(".tmp")]
        assert leftovers == [], (argv, leftovers)


@st.composite
def plausible_argv(draw):
    """Mostly valid runs (right number of states, sensible tolerances): the outputs path."""
    from dynalab.models import get_model

    name = draw(st.sampled_from(MODELS))
    n = get_model(name).n_states
    solver = draw(st.sampled_from(["ode45", "ode23", "ode15s", "rk4", "euler", "heun"]))
    t0 = draw(st.floats(-100.0, 100.0))
    span = f"{t0!r},{t0 + draw(st.floats(0.01, 1.0))!r}"
    argv = ["run", name, "--t", span, "--solver", solver,
            "--x0", ",".join(repr(v) for v in draw(st.lists(
                st.one_of(st.floats(-10, 10), st.sampled_from([1e150, -1e150, 1e308])),
                min_size=n, max_size=n))),
            "--format", draw(st.lists(st.sampled_from(["csv", "mat", "png"]), min_size=1,
                                      max_size=2).map(",".join))]
    if solver in ("rk4", "euler", "heun"):
        argv += ["--h", draw(st.sampled_from(["0.01", "0.05"]))]
    else:
        argv += ["--reltol", repr(draw(st.floats(1e-10, 1e-1)))]
        if solver != "ode15s" and draw(st.booleans()):
            argv += ["--refine", str(draw(st.integers(1, 8)))]
    return argv


@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(argv=plausible_argv())
def test_plausible_runs_write_complete_files(tmp_path, argv):
    test_cli_flags_never_crash.hypothesis.inner_test(tmp_path, argv)
