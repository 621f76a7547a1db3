"""Shared pytest fixtures.

``requires_octave`` (a marker and a fixture): the test needs GNU Octave's ``octave-cli``.
It is skipped when Octave is absent, unless the environment has
``DYNALAB_REQUIRE_OCTAVE=1`` (CI), where a missing Octave fails the test instead.
"""

from __future__ import annotations

import functools
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))

import octave  # noqa: E402  (tests/octave.py, the Octave harness)


#: Wall-clock bounds in tests are multiplied by this (``DYNALAB_TEST_TIME_FACTOR``): the arm64
#: stand-in runs under emulation, 10-30x slower than this machine, and the bounds there
#: prove "no hang", not speed.
TIME_FACTOR = float(os.environ.get("DYNALAB_TEST_TIME_FACTOR", "1") or 1)


def seconds(bound: float) -> float:
    """A wall-clock bound of a test, scaled for slow (emulated) machines."""
    return bound * TIME_FACTOR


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


def pytest_runtest_setup(item):
    if item.get_closest_marker("requires_octave") is not None:
        check_octave()


@pytest.fixture(scope="session")
def requires_octave():
    """Fixture form of the marker; returns the ``tests/octave.py`` harness module."""
    check_octave()
    return octave


@pytest.fixture(params=["auto", "numpy"], ids=["scalar loop", "numpy loop"])
def both_loops(request):
    """The ``loop`` argument of ode45/ode23 that runs a test through the generated scalar
    loop ("auto": where the options allow it) and through the NumPy loop ("numpy"): both
    must give Octave's numbers."""
    return request.param
