"""Files a user takes elsewhere: the per-take coordinates table, `facemodes info` on every file kind,
`facemodes project --out` by extension, `facemodes animate`, and the report's HTML table."""

import json

import h5py
import numpy as np
import pytest

from facemodes.capture import face
from facemodes.coding import projection as coding
from facemodes.fem import modal_basis as fem
from facemodes.cli import main
from facemodes.io.displacements import Displacements, write_displacements
from facemodes.io.modes import write_modes
from facemodes.io.coordinates import read_coordinates, read_coordinates_csv, write_coordinates_csv
from facemodes.io.semantic import read_semantic, write_semantic
from facemodes.io.statistics import write_statistics


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A 300-node face, its 10 modes, and four takes in that basis (two with masked nodes)."""
    work = tmp_path_factory.mktemp("files")
    v, f = face.face_mesh(300, face.actor_shape(1))
    basis = fem.modal_basis(v, f, np.full(len(f), 1.0), n_modes=10)
    write_modes(work / "modes.h5", basis, {"config_sha256": "0" * 64})
    rng = np.random.default_rng(0)
    c = rng.standard_normal((4, basis.n_modes))
    valid = np.ones((4, len(v)), bool)
    valid[1, :40] = False
    valid[3, 100:130] = False
    takes = ["smile/take1", "smile/take2", "sad/take1", "sad/take2"]
    write_displacements(work / "d.h5", Displacements(coding.synthesize(basis.shapes, c), valid, takes,
                                                     {"config_sha256": "1" * 64}))
    return work, basis, takes


def test_the_per_take_table_round_trips_to_the_coordinates_file_bit_for_bit(small, tmp_path):
    work, basis, takes = small
    assert main(["project", str(work / "modes.h5"), str(work / "d.h5"), "--out", str(tmp_path / "c.h5")]) == 0
    p, names = read_coordinates(tmp_path / "c.h5")
    write_coordinates_csv(tmp_path / "c.csv", p, names)
    lines = (tmp_path / "c.csv").read_text().splitlines()
    assert lines[0] == "take,expression,residual,valid_fraction,condition," + ",".join(
        f"c{i:03d}" for i in range(1, 11))
    assert [line.split(",")[:2] for line in lines[1:]] == [[t, t.split("/")[0]] for t in takes]
    back, back_names = read_coordinates_csv(tmp_path / "c.csv")
    assert back_names == names
    for name in ("coordinates", "residual", "valid_fraction", "condition"):
        assert np.array_equal(getattr(back, name), getattr(p, name)), name
    assert 0.86 < p.valid_fraction[1] < 0.87  # 40 of 300 nodes masked
    # A table that is not one is refused, naming the file.
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="x.csv: not a facemodes per-take coordinates table"):
        read_coordinates_csv(tmp_path / "x.csv")
    (tmp_path / "y.csv").write_text(lines[0] + "\n" + lines[1] + ",7\n")
    with pytest.raises(ValueError, match="y.csv, line 2: 16 values, the header has 15"):
        read_coordinates_csv(tmp_path / "y.csv")


def test_project_writes_what_the_out_extension_says_or_refuses(small, tmp_path, capsys):
    work, _, takes = small
    args = ["project", str(work / "modes.h5"), str(work / "d.h5"), "--out"]
    assert main(args + [str(tmp_path / "c.csv")]) == 0
    assert main(args + [str(tmp_path / "c.h5")]) == 0
    from_csv, names = read_coordinates_csv(tmp_path / "c.csv")
    from_h5, _ = read_coordinates(tmp_path / "c.h5")
    assert names == takes and np.array_equal(from_csv.coordinates, from_h5.coordinates)
    assert not h5py.is_hdf5(tmp_path / "c.csv")
    capsys.readouterr()
    assert main(args + [str(tmp_path / "c.txt")]) == 2
    err = capsys.readouterr().err
    assert "c.txt" in err and ".h5" in err and ".csv" in err and "Traceback" not in err
    assert not (tmp_path / "c.txt").exists()


def test_info_names_the_kind_format_version_and_provenance(small, tmp_path, capsys):
    work, basis, takes = small
    assert main(["project", str(work / "modes.h5"), str(work / "d.h5"), "--out", str(tmp_path / "c.h5")]) == 0
    p, _ = read_coordinates(tmp_path / "c.h5")
    stats = coding.expression_statistics(p.coordinates, [t.split("/")[0] for t in takes])
    write_statistics(tmp_path / "s.h5", tmp_path / "s.csv", stats, basis.frequency_hz, {"config_sha256": "2" * 64})
    write_semantic(tmp_path / "sem.h5", stats.expressions, np.zeros((2, len(basis.vertices), 3)), basis.shapes,
                          {"config_sha256": "3" * 64})
    write_coordinates_csv(tmp_path / "c.csv", p, takes)
    expected = {work / "modes.h5": ("modal basis", "facemodes-modes", "300 nodes"),
                work / "d.h5": ("displacements", "facemodes-displacements", "4 takes on 300 nodes"),
                tmp_path / "c.h5": ("coordinates", "facemodes-coordinates", "4 takes (smile, sad), 10 coordinates"),
                tmp_path / "s.h5": ("expression statistics", "facemodes-statistics", "smile: 2 takes"),
                tmp_path / "sem.h5": ("semantic basis", "facemodes-semantic", "2 principal expressions smile, sad"),
                tmp_path / "c.csv": ("coordinates table", "", "4 takes, 10 coordinates"),
                tmp_path / "s.csv": ("expression statistics table", "", "2 expressions, 20 rows")}
    for path, (kind, fmt, summary) in expected.items():
        capsys.readouterr()
        assert main(["info", str(path)]) == 0, path
        out = capsys.readouterr().out
        assert out.startswith(f"{path}: {kind}") and summary in out, out
        if fmt:
            assert f"({fmt}, version " in out and "config_sha256: " in out, out
    capsys.readouterr()
    assert main(["info", "--json", str(tmp_path / "sem.h5"), str(work / "modes.h5")]) == 0
    both = json.loads(capsys.readouterr().out)
    assert [d["format_version"] for d in both] == [2, 2] and both[0]["provenance"]["config_sha256"] == "3" * 64
    assert read_semantic(tmp_path / "sem.h5")[0] == ["smile", "sad"]


def test_info_refuses_what_is_not_a_facemodes_file(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("hello\n")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.attrs["format"] = "someone-else"
    (tmp_path / "plain.json").write_text("{}")
    for name, message in (("notes.txt", "not a file facemodes writes"), ("other.h5", "'someone-else' is not one"),
                          ("plain.json", "without a facemodes format key"), ("missing.h5", "no such file")):
        capsys.readouterr()
        assert main(["info", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert f"{tmp_path / name}: " in err and message in err and "Traceback" not in err, err


@pytest.mark.slow  # a minute: every expression's GIF drawn frame by frame
def test_animate_makes_every_expressions_animation(small, tmp_path):
    work, basis, takes = small
    assert main(["project", str(work / "modes.h5"), str(work / "d.h5"), "--out", str(tmp_path / "c.h5")]) == 0
    p, _ = read_coordinates(tmp_path / "c.h5")
    stats = coding.expression_statistics(p.coordinates, [t.split("/")[0] for t in takes])
    write_statistics(tmp_path / "s.h5", tmp_path / "s.csv", stats, basis.frequency_hz)
    assert main(["animate", str(work / "modes.h5"), str(tmp_path / "s.h5"), "--out", str(tmp_path / "anim"),
                 "--frames", "4"]) == 0
    import meshio

    for name, mean in zip(stats.expressions, stats.mean):
        assert (tmp_path / "anim" / f"{name}.gif").stat().st_size > 1000
        with meshio.xdmf.TimeSeriesReader(str(tmp_path / "anim" / f"{name}.xdmf")) as reader:
            points, _ = reader.read_points_cells()
            assert reader.num_steps == 4
            t, point_data, _ = reader.read_data(3)
        assert t == 1.0 and np.allclose(point_data["displacement"], coding.synthesize(basis.shapes, mean))
        assert np.allclose(points, basis.vertices)
    # One take of a coordinates file; a name it does not have is refused.
    assert main(["animate", str(work / "modes.h5"), str(tmp_path / "c.h5"), "--out", str(tmp_path / "one"),
                 "--only", "sad/take2", "--frames", "3"]) == 0
    assert sorted(x.name for x in (tmp_path / "one").iterdir()) == ["sad_take2.gif", "sad_take2.h5",
                                                                    "sad_take2.xdmf"]
    assert main(["animate", str(work / "modes.h5"), str(tmp_path / "c.h5"), "--out", str(tmp_path / "two"),
                 "--only", "angry/take1"]) == 2
    # The semantic file's mean fields, whole.
    fields = np.random.default_rng(5).standard_normal((2, len(basis.vertices), 3))
    write_semantic(tmp_path / "sem.h5", ["smile", "sad"], fields, basis.shapes)
    assert main(["animate", str(work / "modes.h5"), str(tmp_path / "sem.h5"), "--out", str(tmp_path / "sem"),
                 "--only", "sad", "--frames", "2"]) == 0
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "sem" / "sad.xdmf")) as reader:
        reader.read_points_cells()
        assert np.allclose(reader.read_data(1)[1]["displacement"], fields[1])


def test_the_report_table_page_holds_every_row(tmp_path):
    from facemodes.io.csv import write_table_page

    (tmp_path / "a.csv").write_text("quantity,where,n,rms_mm,max_mm\nneutral,measured,1200,0.0123456,0.1\n"
                                    "take smile/take1,<all>,900,0.05,0.2\n")
    write_table_page(tmp_path / "a.csv", tmp_path / "a.html", "accuracy")
    page = (tmp_path / "a.html").read_text()
    assert page.count("<tr>") == 3 and '<td class="num">0.01235</td>' in page
    assert '<td class="num">1200</td>' in page and "&lt;all&gt;" in page


def test_a_scripts_log_gets_what_compiled_libraries_write_to_the_process_stderr(tmp_path, capfd):
    import os
    import sys

    from facemodes.scripting import logged

    with logged(tmp_path / "rule.log"):
        print("from python")
        os.write(2, b"I20261216 12:00:00.000000 1 fusion.cc:79] from C++\n")  # as glog writes
        os.write(1, b"from C stdout\n")
    print("after", file=sys.stderr)
    log = (tmp_path / "rule.log").read_text()
    assert log.splitlines() == ["from python", "I20261216 12:00:00.000000 1 fusion.cc:79] from C++", "from C stdout"]
    captured = capfd.readouterr()
    assert "from C++" not in captured.err and "from C stdout" not in captured.out and "after" in captured.err


def test_info_names_a_damaged_file_instead_of_a_traceback(small, tmp_path, capsys):
    work, _, _ = small
    with h5py.File(tmp_path / "broken.h5", "w") as f:  # says it is a truth file, holds nothing
        f.attrs["format"], f.attrs["format_version"] = "facemodes-phantom-truth", 1
    assert main(["info", str(tmp_path / "broken.h5")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'broken.h5'}: " in err and "Traceback" not in err
    assert main(["animate", str(work / "modes.h5"), str(work / "d.h5"), "--out", str(tmp_path / "a")]) == 2
    assert "not a coordinates, statistics or semantic basis file" in capsys.readouterr().err
