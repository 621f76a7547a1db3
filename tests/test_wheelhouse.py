"""The offline install of the teacher's guide, really done (docs/teachers-guide.md).

From the repository: build dynalab's wheel (``pip wheel --no-deps``: the build hook compiles
the translation catalogs into it), ``pip download`` its dependencies with the ``lab`` extra
into a wheelhouse, make a fresh venv (no system site packages, no PYTHONPATH, outside the
repository) and ``pip install --no-index --find-links WHEELHOUSE dynalab[lab]`` in it. Then
the installed ``dynalab`` runs: the same numbers as the development install, Spanish where
asked (``LANG=es_MX.UTF-8``), the lab's modules importable. A second test resolves the
Raspberry Pis' wheelhouse (``--platform manylinux2014_aarch64 --platform
manylinux_2_28_aarch64 --only-binary=:all: --python-version 3.11``, download only).

``pip download`` needs the network: the tests run with ``DYNALAB_REQUIRE_WHEELHOUSE=1``
(CI sets it on the README stage; a failure is then a failure) and are skipped otherwise.
Measured on the shared 2-core x86-64 machine, pip's cache warm, the whole module: 46 s
(wheel 4 s, download 7 s, venv 5 s, offline install 19 s, aarch64 download 6 s; 38 s of CPU)
with the machine quiet, up to 170 s with it loaded by other work (load average 15). The
wheelhouses: 20 files, 76 MiB (x86-64, lab); 22 files, 80 MiB (aarch64, lab and symbolic).
"""

from __future__ import annotations

import csv
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
REQUIRED = os.environ.get("DYNALAB_REQUIRE_WHEELHOUSE", "").strip() not in ("", "0")

pytestmark = pytest.mark.skipif(
    not REQUIRED,
    reason="the offline-install test downloads wheels from PyPI: set DYNALAB_REQUIRE_WHEELHOUSE=1 "
           "to run it (CI does)")

# What the build reads from the repository (pyproject.toml: packages, readme, licence, hook).
SOURCES = ("pyproject.toml", "hatch_build.py", "README.md", "LICENSE", ".gitignore", "src",
           "tools")
PIP = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
# The Raspberry Pi OS bookworm (64-bit) target of the guide: Python 3.11, aarch64, glibc 2.36.
PI_PLATFORM = ["--platform", "manylinux2014_aarch64", "--platform", "manylinux_2_28_aarch64",
               "--only-binary=:all:", "--python-version", "3.11"]


def _run(cmd, timeout=600, **kwargs):
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kwargs)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n"
                    f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}", pytrace=False)
    return proc


def _timed(times, name, cmd, **kwargs):
    start = time.perf_counter()
    proc = _run(cmd, **kwargs)
    times[name] = round(time.perf_counter() - start, 1)
    return proc


def _folder_mb(folder: pathlib.Path) -> float:
    return round(sum(p.stat().st_size for p in folder.iterdir()) / 2**20, 1)


@pytest.fixture(scope="module")
def built_wheel(tmp_path_factory):
    """dynalab's wheel, built from a copy of the repository (the build writes .mo files)."""
    base = tmp_path_factory.mktemp("wheel")
    src = base / "dynalab-src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.mo", "*.egg-info")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    dist = base / "dist"
    times = {}
    _timed(times, "pip wheel", PIP + ["wheel", "--no-deps", "--wheel-dir", str(dist), str(src)])
    wheels = list(dist.glob("dynalab-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0], times


def _clean_env(**extra):
    """The environment of a user's shell: no PYTHONPATH to the sources, no venv active."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "LANGUAGE", "LC_ALL",
                        "LC_MESSAGES", "LANG")}
    env.update(MPLBACKEND="Agg", LANGUAGE="en", COLUMNS="200")
    env.update(extra)
    return env


def _offline_pip_env():
    """No pip configuration (files or PIP_* variables: no other index or folder of wheels)."""
    env = {k: v for k, v in _clean_env().items() if not k.startswith("PIP_")}
    env["PIP_CONFIG_FILE"] = os.devnull
    return env


def _spanish_env():
    env = _clean_env(LANG="es_MX.UTF-8")
    del env["LANGUAGE"]
    return env


def _dev_env(env):
    """The same environment for the development install (this test's interpreter)."""
    dev = dict(env)
    if os.environ.get("PYTHONPATH"):  # absolute: the commands run in another folder
        dev["PYTHONPATH"] = os.pathsep.join(os.path.abspath(p) for p in
                                            os.environ["PYTHONPATH"].split(os.pathsep) if p)
    return dev


def _read_csv(path: pathlib.Path):
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(v) for v in row] for row in rows[1:]]


def _catalog_entries():
    """The Spanish catalog's translated singular entries without placeholders: msgid -> msgstr."""
    babel = pytest.importorskip("babel.messages.pofile")
    po = ROOT / "src" / "dynalab" / "locale" / "es" / "LC_MESSAGES" / "dynalab.po"
    with open(po, "rb") as f:
        catalog = babel.read_po(f)
    return {m.id: m.string for m in catalog
            if m.id and isinstance(m.id, str) and m.string and not m.fuzzy}


@pytest.fixture(scope="module")
def installed(built_wheel, tmp_path_factory):
    """A fresh venv with dynalab[lab] installed from the wheelhouse alone: (venv, work folder)."""
    wheel, times = built_wheel
    base = tmp_path_factory.mktemp("offline")
    house = base / "wheelhouse"
    house.mkdir()
    shutil.copy2(wheel, house)
    # the wheel's own file, as the guide says (no other "dynalab" can come from the index)
    _timed(times, "pip download", PIP + ["download", "--dest", str(house), "--only-binary=:all:",
                                         f"{house / wheel.name}[lab]"])
    venv = base / "venv"
    _timed(times, "venv", [sys.executable, "-m", "venv", str(venv)], env=_clean_env())
    # offline: no index, no pip configuration, only the wheelhouse
    _timed(times, "pip install --no-index",
           [str(venv / "bin" / "python"), "-m", "pip", "--disable-pip-version-check", "install",
            "--no-index", "--find-links", str(house), "dynalab[lab]"],
           env=_offline_pip_env(), cwd=base)
    print(f"\nwheelhouse: {len(list(house.iterdir()))} files, {_folder_mb(house)} MiB; "
          f"times (s): {json.dumps(times)}")
    work = base / "work"
    work.mkdir()
    return venv, work


def test_installed_from_the_wheelhouse_alone(installed):
    venv, work = installed
    assert "include-system-site-packages = false" in (venv / "pyvenv.cfg").read_text()
    where = _run([str(venv / "bin" / "python"), "-c",
                  "import dynalab, starlette, uvicorn; print(dynalab.__file__)"],
                 env=_clean_env(), cwd=work).stdout.strip()
    assert pathlib.Path(where).is_relative_to(venv), where
    mo = pathlib.Path(where).parent / "locale" / "es" / "LC_MESSAGES" / "dynalab.mo"
    assert mo.is_file(), "the wheel has no compiled Spanish catalog"
    assert (venv / "bin" / "dynalab").is_file()


def test_same_numbers_as_the_development_install(installed):
    venv, work = installed
    dev = _run([sys.executable, "-c", "import dynalab; print(dynalab.__file__)"],
               env=_dev_env(_clean_env()), cwd=work).stdout.strip()
    assert pathlib.Path(dev).resolve().is_relative_to(ROOT), f"not this repository's: {dev}"
    _run([str(venv / "bin" / "dynalab"), "run", "pendulum", "--format", "csv", "--out",
          str(work / "wheel")], env=_clean_env(), cwd=work)
    _run([sys.executable, "-m", "dynalab", "run", "pendulum", "--format", "csv", "--out",
          str(work / "dev")], env=_dev_env(_clean_env()), cwd=work)
    head_w, rows_w = _read_csv(work / "wheel" / "pendulum.csv")
    head_d, rows_d = _read_csv(work / "dev" / "pendulum.csv")
    assert head_w == head_d
    assert len(rows_w) == len(rows_d) > 10
    for a, b in zip(rows_w, rows_d):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-300)


def test_spanish_where_asked(installed, tmp_path):
    venv, work = installed
    installed_cli = venv / "bin" / "dynalab"
    # the installed catalog gives every translation of the repository's
    entries = _catalog_entries()
    probe = tmp_path / "entries.json"
    probe.write_text(json.dumps(sorted(entries)), encoding="utf-8")
    got = _run([str(venv / "bin" / "python"), "-c",
                "import json, sys\nfrom dynalab.i18n import _, language\n"
                "ids = json.load(open(sys.argv[1], encoding='utf-8'))\n"
                "with language('es'):\n    print(json.dumps({i: _(i) for i in ids}))",
                str(probe)], env=_clean_env(), cwd=work).stdout
    assert json.loads(got) == entries
    # ... and the installed command speaks as the development one (LANG=es_MX.UTF-8)
    for args in (["list"], ["--help"], ["run", "--help"]):
        english = _run([str(installed_cli), *args], env=_clean_env(), cwd=work).stdout
        spanish = _run([str(installed_cli), *args], env=_spanish_env(), cwd=work).stdout
        dev_es = _run([sys.executable, "-m", "dynalab", *args], env=_dev_env(_spanish_env()),
                      cwd=work).stdout
        assert spanish == dev_es
        if args == ["list"]:
            assert "pendulum" in english and "pendulum" in spanish
        # every catalog text the English output shows (as a whole column of a line) is
        # shown translated in the Spanish output (whitespace aside: argparse wraps lines)
        cells = {c.strip() for line in english.splitlines() for c in re.split(r"\s{2,}", line)}
        flat = " ".join(spanish.split())
        for text in sorted(cells & set(entries)):
            assert " ".join(entries[text].split()) in flat, (args, text)
    bad = subprocess.run([str(installed_cli), "run", "pendulum", "--x0", "1"],
                         capture_output=True, text=True, env=_spanish_env(), cwd=work,
                         timeout=120)
    dev_bad = subprocess.run([sys.executable, "-m", "dynalab", "run", "pendulum", "--x0", "1"],
                             capture_output=True, text=True, env=_dev_env(_spanish_env()),
                             cwd=work, timeout=120)
    assert bad.returncode == dev_bad.returncode == 2
    assert bad.stderr == dev_bad.stderr and bad.stderr.strip()


def test_raspberry_pi_wheelhouse_resolves(built_wheel, tmp_path):
    """The guide's aarch64 download (from this x86-64 machine) finds a wheel for everything."""
    wheel, _times = built_wheel
    house = tmp_path / "wheelhouse-pi"
    house.mkdir()
    shutil.copy2(wheel, house)
    start = time.perf_counter()
    _run(PIP + ["download", "--dest", str(house), *PI_PLATFORM,
                f"{house / wheel.name}[lab,symbolic]"])
    seconds = round(time.perf_counter() - start, 1)
    names = sorted(p.name for p in house.iterdir())
    print(f"\naarch64 wheelhouse: {len(names)} files, {_folder_mb(house)} MiB, {seconds} s")
    for package in ("numpy", "scipy", "matplotlib", "sympy", "starlette", "uvicorn"):
        found = [n for n in names if n.lower().startswith(package + "-")]
        assert found, f"no wheel for {package} in {names}"
    compiled = [n for n in names if n.startswith(("numpy-", "scipy-", "matplotlib-"))]
    assert len(compiled) == 3 and all("aarch64" in n and "cp311" in n for n in compiled), compiled
    # with manylinux_2_28 beside manylinux2014 pip takes the current releases (numpy 2.3 and
    # later ship no manylinux2014 aarch64 wheel; Raspberry Pi OS bookworm has glibc 2.36)
    numpy = next(n for n in names if n.startswith("numpy-"))
    assert tuple(int(v) for v in numpy.split("-")[1].split(".")[:2]) >= (2, 3), numpy
