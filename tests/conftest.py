"""Shared pytest fixtures.

``requires_octave`` (a marker and a fixture): the test needs GNU Octave's ``octave-cli``.
It is skipped when Octave is absent, unless the environment has
``DYNALAB_REQUIRE_OCTAVE=1`` (CI), where a missing Octave fails the test instead.

``octave_references`` (session): Octave's reference runs, each solved once per test run.
A test module lists the :class:`octave.OdeCase` runs it compares with in ``OCTAVE_CASES``;
the cases of every collected module are registered before the first test, so the first
module that asks (``octave_references.solve(cases)``) starts octave-cli once for all of
them, and the pytest-xdist workers of one run share that batch through a file.
"""

from __future__ import annotations

import functools
import os
import sys

import pytest

# The tests read dynalab's English messages: whatever this machine's locale, English here
# (and in the processes the tests start); the Spanish tests ask for Spanish explicitly.
for _variable in ("LC_ALL", "LC_MESSAGES"):
    os.environ.pop(_variable, None)
os.environ["LANGUAGE"] = "en"

sys.path.insert(0, os.path.dirname(__file__))

import octave  # noqa: E402  (tests/octave.py, the Octave harness)


# (test modules import these from helpers.py; kept here for the modules of other branches)
from helpers import TIME_FACTOR, seconds  # noqa: E402,F401


def octave_required_by_env() -> bool:
    return os.environ.get("DYNALAB_REQUIRE_OCTAVE", "").strip() not in ("", "0")


@functools.lru_cache(maxsize=1)
def _octave_available() -> bool:
    return octave.octave_available()


def check_octave() -> None:
    """Skip (or fail, with DYNALAB_REQUIRE_OCTAVE=1) when octave-cli is not usable."""
    if _octave_available():
        return
    msg = f"GNU Octave ({octave.OCTAVE}) is not available"
    if octave_required_by_env():
        pytest.fail(msg + " but DYNALAB_REQUIRE_OCTAVE=1", pytrace=False)
    pytest.skip(msg)


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "requires_octave: needs octave-cli (skipped without it, fails with DYNALAB_REQUIRE_OCTAVE=1)",
    )


def pytest_collection_modifyitems(session, config, items):
    """Register the ``OCTAVE_CASES`` of the modules that have collected tests (one batch)."""
    seen = set()
    for item in items:
        module = getattr(item, "module", None)
        if module is not None and module.__name__ not in seen:
            seen.add(module.__name__)
            octave.REFERENCES.register(getattr(module, "OCTAVE_CASES", ()))


def pytest_runtest_setup(item):
    if item.get_closest_marker("requires_octave") is not None:
        check_octave()


@pytest.fixture(scope="session")
def requires_octave():
    """Fixture form of the marker; returns the ``tests/octave.py`` harness module."""
    check_octave()
    return octave


@pytest.fixture(scope="session")
def octave_references(requires_octave, tmp_path_factory):
    """The session's :class:`octave.ReferenceRuns`; ``.solve(cases)`` -> ``{name: OdeOutput}``."""
    base = tmp_path_factory.getbasetemp()
    # pytest-xdist workers have base temp folders side by side in the run's folder
    octave.REFERENCES.cache_dir = str(base.parent if os.environ.get("PYTEST_XDIST_WORKER")
                                      else base)
    return octave.REFERENCES


@pytest.fixture(params=["auto", "numpy"], ids=["scalar loop", "numpy loop"])
def both_loops(request):
    """The ``loop`` argument of ode45/ode23 that runs a test through the generated scalar
    loop ("auto": where the options allow it) and through the NumPy loop ("numpy"): both
    must give Octave's numbers."""
    return request.param
