"""ci/compare-results: bit for bit by default; with --rtol, floating-point values to rounding and nothing else."""

import importlib.machinery
import importlib.util
from pathlib import Path

import h5py
import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "ci" / "compare-results"


def compare_results():
    loader = importlib.machinery.SourceFileLoader("compare_results", str(SCRIPT))
    spec = importlib.util.spec_from_loader("compare_results", loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def results(root, displacement, valid, table):
    for i in range(10):  # (it refuses a results directory of fewer HDF5 files)
        path = root / "results" / "actor1" / f"take{i}.h5"
        path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(path, "w") as f:
            f["displacement"] = displacement * (i + 1)
            f["valid"] = valid
            f.attrs["energy"] = 0.25
    (root / "results" / "actor1" / "coordinates.csv").write_text(table)
    return root


@pytest.fixture()
def runs(tmp_path):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(50, 3)) * 4.0
    d[3] = np.nan
    valid = ~np.isnan(d[:, 0])
    table = "take,mode,coordinate\n" + "".join(f"take{i},{i + 1},{v!r}\n" for i, v in enumerate(d[:5, 0]))
    before = results(tmp_path / "before", d, valid, table)
    return before, d, valid, table, tmp_path


def test_rounding_passes_with_rtol_only_and_any_other_change_fails_either_way(runs, capsys):
    compare = compare_results().compare
    before, d, valid, table, tmp = runs
    rounded = d * (1 + 1e-13)
    rounded_table = table.replace(repr(d[0, 0]), repr(d[0, 0] * (1 + 1e-13)))
    after = results(tmp / "rounded", rounded, valid, rounded_table)
    with pytest.raises(SystemExit):
        compare(before, after)
    compare(before, after, rtol=1e-9)
    assert "to 1e-09 of their largest" in capsys.readouterr().out
    changes = {"value": (d + 1e-6 * (np.arange(50) == 7)[:, None], valid, table),
               "NaN moved": (np.where(np.arange(50)[:, None] == 9, np.nan, d), valid, table),
               "flag": (d, valid ^ (np.arange(50) == 11), table),
               "text": (d, valid, table.replace("take1,", "take7,"))}
    for name, (displacement, flags, text) in changes.items():
        with pytest.raises(SystemExit):
            compare(before, results(tmp / name.replace(" ", "_"), displacement, flags, text), rtol=1e-9)
