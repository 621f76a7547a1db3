"""``sweep(store=)`` (issue 18): every variant's run written chunk by chunk, read back.

The reference is ``dynalab.simulate`` of each variant alone (its sampled values taken from
the sweep's ``samples``): the stored rows must equal it bit for bit, for .npz and Parquet,
whatever the output and the order of the chunks.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import dynalab
from helpers import pyarrow_usable
from dynalab import dist
from dynalab.ensembles.store import MANIFEST, Store, load_store
from dynalab.models import Scara
from dynalab.solvers.step_control import SolverWarning

N = 11
U0 = [3.0, 2.0, 0.0, 30.0]
TSPAN = (0, 0.3)
SAMPLED = {"m1": dist.normal(15.0, 1.0), "B1": dist.uniform(0.0, 0.2)}


def _sweep(store, **kw):
    kw.setdefault("output", "final")
    kw.setdefault("chunk", 4)
    return dynalab.sweep(Scara(), TSPAN, u=U0, params=SAMPLED, n=N, seed=7, store=store, **kw)


def _alone(res, i):
    """The independent reference: variant ``i`` simulated on its own."""
    values = {name: float(res.samples[f"params.{name}"][i]) for name in SAMPLED}
    return dynalab.simulate(Scara(**values), TSPAN, u=U0)


FORMATS = ["npz", pytest.param("parquet", marks=pytest.mark.skipif(
    not pyarrow_usable(), reason="pyarrow not installed or not working"))]


@pytest.mark.parametrize("fmt", FORMATS)
def test_stored_rows_equal_simulate_bit_for_bit(tmp_path, fmt):
    folder = tmp_path / ("runs.parquet" if fmt == "parquet" else "runs")
    res = _sweep(str(folder))
    stored = load_store(folder)
    assert stored.manifest["format"] == fmt and len(stored) == N
    for i in range(N):
        alone, run = _alone(res, i), stored.variant(i)
        assert np.array_equal(run.t, alone.t)
        assert np.array_equal(run.x, alone.x)
        assert np.array_equal(run.u, alone.u)
    table = stored.table()
    lengths = [len(_alone(res, i).t) for i in range(N)]
    assert len(table["variant"]) == sum(lengths)
    np.testing.assert_array_equal(np.bincount(table["variant"]), lengths)
    assert list(table) == ["variant", "t", *Scara().state_names, *Scara().input_names]
    if fmt == "parquet":
        arrow = stored.table(arrow=True)
        assert arrow.num_rows == sum(lengths)
        np.testing.assert_array_equal(arrow.column("q1").to_numpy(), table["q1"])


@pytest.mark.parametrize("fmt", FORMATS)
def test_two_runs_write_the_same_bytes(tmp_path, fmt):
    ext = ".parquet" if fmt == "parquet" else ""
    _sweep(str(tmp_path / f"a{ext}"), chunk=4)
    _sweep(str(tmp_path / f"b{ext}"), chunk=4, output="full")
    names = sorted(os.listdir(tmp_path / f"a{ext}"))
    assert names == sorted(os.listdir(tmp_path / f"b{ext}")) and len(names) == 4
    for name in names:
        assert (tmp_path / f"a{ext}" / name).read_bytes() == (tmp_path / f"b{ext}" / name).read_bytes()


def test_store_object_chooses_parquet_and_npz_by_name(tmp_path):
    assert Store(str(tmp_path / "a.parquet")).format == "parquet"
    assert Store(str(tmp_path / "a")).format == "npz"
    assert Store(str(tmp_path / "a.parquet"), format="npz").format == "npz"
    with pytest.raises(ValueError, match="store format must be one of npz, parquet"):
        Store(str(tmp_path / "a"), format="hdf5")


def test_manifest_records_the_run_and_its_chunks(tmp_path):
    _sweep(str(tmp_path / "runs"), chunk=5)
    with open(tmp_path / "runs" / MANIFEST, encoding="utf-8") as fh:
        manifest = json.load(fh)
    assert manifest["model"] == "scara" and manifest["n"] == N and manifest["seed"] == 7
    assert manifest["states"] == list(Scara().state_names)
    assert manifest["inputs"] == list(Scara().input_names)
    assert manifest["chunks"] == [[0, 5], [5, 10], [10, 11]]
    assert sorted(os.listdir(tmp_path / "runs")) == [
        MANIFEST, "variants-000000-000004.npz", "variants-000005-000009.npz",
        "variants-000010-000010.npz"]


@pytest.mark.parametrize("output", ["full", "final", "values"])
def test_same_bytes_whatever_the_output(tmp_path, output):
    reference = tmp_path / "ref"
    _sweep(str(reference), output="final")
    out = tmp_path / output
    _sweep(str(out), output=(lambda r: r.x[-1, 0]) if output == "values" else output)
    for name in os.listdir(reference):
        if name.endswith(".npz"):
            assert (out / name).read_bytes() == (reference / name).read_bytes()


def test_a_non_empty_foreign_folder_is_refused(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("my thesis")
    with pytest.raises(ValueError, match=r"store .*mine: the folder is not empty"):
        _sweep(str(folder))
    assert os.listdir(folder) == ["notes.txt"]


def test_a_foreign_folder_is_refused_before_any_variant_runs(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("my thesis")
    calls = []
    with pytest.raises(ValueError, match="the folder is not empty"):
        _sweep(str(folder), output=lambda r: calls.append(1) or 0.0)
    assert calls == []


def test_a_finished_store_is_not_overwritten_by_a_new_run(tmp_path):
    folder = tmp_path / "runs"
    _sweep(str(folder))
    before = {name: (folder / name).read_bytes() for name in os.listdir(folder)}
    with pytest.raises(ValueError, match="the folder is not empty"):
        _sweep(str(folder))
    assert {name: (folder / name).read_bytes() for name in os.listdir(folder)} == before


def test_interrupted_sweep_leaves_whole_chunks_only(tmp_path):
    folder = tmp_path / "runs"
    calls = []

    def stop_at_variant_9(res):  # Ctrl-C while chunk [8, 12) runs
        calls.append(1)
        if len(calls) == 9:
            raise KeyboardInterrupt
        return res.x[-1, 0]

    with pytest.raises(KeyboardInterrupt):
        _sweep(str(folder), output=stop_at_variant_9)
    names = sorted(os.listdir(folder))
    assert names == [MANIFEST, "variants-000000-000003.npz", "variants-000004-000007.npz"]
    stored = load_store(folder)
    assert stored.manifest["chunks"] == [[0, 4], [4, 8]]
    res = _sweep(str(tmp_path / "whole"))
    for i in range(8):  # the whole chunks are right
        assert np.array_equal(stored.variant(i).x, _alone(res, i).x)
    with pytest.raises(IndexError, match="variant 9 is not in the store"):
        stored.variant(9)


def test_failed_variant_has_no_rows_and_the_others_are_stored(tmp_path):
    # a normal mass with mean 0.5 and std 2 draws negative masses: those variants fail
    folder = tmp_path / "runs"
    with pytest.warns(SolverWarning, match="variants of 11 failed"):
        res = dynalab.sweep(Scara(), TSPAN, u=U0, params={"m1": dist.normal(0.5, 2.0)}, n=N,
                            seed=3, output="final", chunk=4, store=str(folder))
    assert not res.success.all() and res.success.any()
    table = load_store(folder).table()
    assert set(np.unique(table["variant"])) == set(np.flatnonzero(res.success))


def test_to_csv_of_one_variant_for_octave(tmp_path):
    res = _sweep(str(tmp_path / "runs"))
    stored = load_store(tmp_path / "runs")
    stored.to_csv(3, tmp_path / "v3.csv")
    data = np.loadtxt(tmp_path / "v3.csv", delimiter=",", skiprows=1)
    alone = _alone(res, 3)
    np.testing.assert_array_equal(data, np.column_stack([alone.t, alone.x, alone.u]))
    header = (tmp_path / "v3.csv").read_text().splitlines()[0]
    assert header == ",".join(["t", *Scara().state_names, *Scara().input_names])


def test_load_store_of_a_plain_folder_says_so(tmp_path):
    with pytest.raises(ValueError, match="not a dynalab store"):
        load_store(tmp_path)


def test_an_interrupted_store_is_not_mixed_with_other_chunk_sizes(tmp_path):
    folder = tmp_path / "runs"

    calls = []

    def stop_in_second_chunk(res):  # Ctrl-C while chunk [4, 8) runs
        calls.append(1)
        if len(calls) == 6:
            raise KeyboardInterrupt
        return 0.0

    with pytest.raises(KeyboardInterrupt):
        _sweep(str(folder), output=stop_in_second_chunk)
    with pytest.raises(ValueError, match="the folder is not empty"):
        _sweep(str(folder), chunk=3)
    assert load_store(folder).manifest["chunks"] == [[0, 4]]
