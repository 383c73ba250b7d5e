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


def glb(positions, indices, image=b"\x89PNG-bytes"):
    """A minimal binary glTF: one float32 VEC3 accessor, one uint16 index accessor, an image's bytes."""
    import json
    import struct

    pos, idx = np.asarray(positions, "<f4").tobytes(), np.asarray(indices, "<u2").tobytes()
    binary = pos + idx + image
    binary += b"\0" * (-len(binary) % 4)
    gltf = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": len(binary)}],
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
                            {"buffer": 0, "byteOffset": len(pos), "byteLength": len(idx)},
                            {"buffer": 0, "byteOffset": len(pos) + len(idx), "byteLength": len(image)}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(positions), "type": "VEC3",
                           "max": [float(v) for v in np.max(positions, 0)]},
                          {"bufferView": 1, "componentType": 5123, "count": len(indices), "type": "SCALAR"}]}
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(binary), 0x004E4942) + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def test_a_glb_compares_accessor_by_accessor():
    """--rtol on glTF: the float accessors and the JSON's numbers to rounding; indices and other bytes exact."""
    glb_equal = compare_results().glb_equal
    rng = np.random.default_rng(2)
    p = rng.normal(size=(30, 3)).astype(np.float32) * 50
    i = np.arange(30)
    nudged = p.copy()
    nudged[4, 1] = np.nextafter(nudged[4, 1], np.float32(np.inf))  # one float32 step: rounding
    assert glb(p, i) != glb(nudged, i)
    assert glb_equal(glb(p, i), glb(nudged, i), 1e-6) and not glb_equal(glb(p, i), glb(nudged, i), 0.0)
    assert not glb_equal(glb(p, i), glb(p + np.float32(0.1) * (np.arange(30) == 3)[:, None], i), 1e-6)
    assert not glb_equal(glb(p, i), glb(p, i[::-1]), 1e-6)
    assert not glb_equal(glb(p, i), glb(p, i, image=b"\x89PNG-other"), 1e-6)
