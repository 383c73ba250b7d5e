"""A damaged or edited facemodes HDF5 file is refused on reading, in one line naming the file and the dataset or
attribute and what is wrong, never read into silently wrong results: the modes file's checksum of its modes, a
take without /valid, NaN where NaN has no meaning, data stored outside the file, declared shapes that disagree or
that the file does not hold."""

import shutil
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from facemodes.capture import face
from facemodes.cli import main
from facemodes.fem import modal_basis as fem
from facemodes.io import animation, coordinates, displacements, neutral, semantic, statistics, take, truth
from facemodes.io.modes import ModesFileError, mesh_sha256, read_modes, write_modes


def run(capsys, *argv):
    """main()'s exit status and its one error line (checked to be one, without traceback)."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "error" in line]
    if code:
        assert len(lines) == 1 and "Traceback" not in err, err
    return code, lines[0] if lines else ""


def copy(src: Path, dst: Path) -> Path:
    shutil.copyfile(src, dst)
    return dst


def edit(path: Path, change) -> Path:
    with h5py.File(path, "r+") as f:
        change(f)
    return path


def replace_dataset(f, name, data=None, **kw):
    """Dataset `name` made again with `data` (or as `kw` say: shape, dtype, external=...), its attributes kept."""
    attrs = dict(f[name].attrs)
    del f[name]
    d = f.create_dataset(name, data=data, **kw)
    d.attrs.update(attrs)


def scaled(name, factor):
    """A change multiplying dataset `name` by `factor`."""
    def change(f):
        replace_dataset(f, name, f[name][()] * factor)
    return change


def _set(name, at, value=np.nan):
    """A change setting dataset `name` at `at` to `value`."""
    def change(f):
        values = f[name][()]
        values[at] = value
        replace_dataset(f, name, values)
    return change


# ---------------------------------------------------------------- one small file of each format


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A 300-node face's 4 modes (shell, scipy: with rotations), and one file of every format facemodes reads
    from HDF5, each written by its writer."""
    from facemodes.coding import projection as coding
    from facemodes.io.neutral import Reconstruction

    d = tmp_path_factory.mktemp("integrity")
    v, f = face.face_mesh(300, face.actor_shape(1))
    basis = fem.modal_basis(v, f, n_modes=4)
    write_modes(d / "modes.h5", basis)
    write_modes(d / "stiff.h5", replace(basis, stiffness_factor=np.linspace(0.5, 2.0, len(f))))
    c = np.random.default_rng(0).standard_normal((2, 4))
    fields = coding.synthesize(basis.shapes, c)
    valid = np.ones((2, len(v)), bool)
    valid[1, :20] = False
    displacements.write_displacements(d / "d.h5", displacements.Displacements(fields, valid, ["smile/t1", "sad/t1"]))
    p = coding.project(basis.shapes, basis.mass_translational, fields)
    coordinates.write_coordinates(d / "c.h5", p, ["smile/t1", "sad/t1"], basis.frequency_hz,
                                  {"modes_mesh_sha256": mesh_sha256(v, f)})
    stats = coding.expression_statistics(p.coordinates, ["smile", "sad"])
    statistics.write_statistics(d / "s.h5", d / "s.csv", stats, basis.frequency_hz)
    semantic.write_semantic(d / "sem.h5", stats.expressions, fields, basis.shapes)
    n = 40
    rng = np.random.default_rng(1)
    points = rng.random((n, 3)) * 10
    tracked = np.ones(n, bool)
    tracked[:5] = False
    moved = np.where(tracked[:, None], np.full((n, 3), 0.5), 0.0)
    take.write_track(d / "t.h5", take.Track(points, moved, np.full(n, 0.9), tracked),
                     SimpleNamespace(valid=np.ones(n, bool)))
    rows, cols = 4, 5
    ys, xs = np.mgrid[:rows, :cols]
    pixels = np.column_stack([xs.ravel(), ys.ravel()]) * 8.0 + 20
    ok = np.ones(rows * cols, bool)
    ok[0] = False
    grid_points = np.column_stack([pixels, np.full(len(pixels), 500.0)])
    grid_points[~ok] = np.nan
    matched = np.where(ok[:, None], pixels - 5, np.nan)
    rec = Reconstruction(pixels, matched, grid_points, np.where(ok, 0.95, np.nan), ok, (rows, cols), pixels + 0.5)
    neutral.write_neutral(d / "neutral", rec, np.zeros((64, 80), np.uint8))
    with truth.writing_truth(d / "truth.h5", {"seed": 0, "face": "procedural"}) as tf:
        K = np.array([[500.0, 0, 160], [0, 500, 128], [0, 0, 1]])
        tf.rig({"left": (K, np.zeros(5)), "right": (K, np.zeros(5))}, np.eye(3), np.array([-60.0, 0, 0]), (320, 256),
               np.eye(3), np.array([0, 0, 500.0]))
        tf.actor("ann", 1, v, f, v)
        tf.take("ann", "smile", "take1", fields[0], np.eye(3), np.zeros(3))
    (d / "anim").mkdir()
    animation.write_animation_xdmf(d / "anim" / "smile.xdmf", v, f, fields[0], 2)
    return SimpleNamespace(dir=d, basis=basis, v=v, f=f)


def _readers(files):
    """Each HDF5 reader, as (the file it reads, a call reading it, the error it raises)."""
    d = files.dir
    return {
        "modes": (d / "modes.h5", read_modes, ModesFileError),
        "displacements": (d / "d.h5", displacements.read_displacements, displacements.DisplacementsFileError),
        "coordinates": (d / "c.h5", coordinates.read_coordinates, ValueError),
        "statistics": (d / "s.h5", statistics.read_statistics, ValueError),
        "semantic": (d / "sem.h5", semantic.read_semantic, ValueError),
        "take": (d / "t.h5", take.read_track, neutral.MeasurementError),
        "neutral": (d / "neutral" / "neutral.h5", lambda p: neutral.read_neutral(p.parent), neutral.MeasurementError),
        "truth": (d / "truth.h5", truth.truth_rig, ValueError),
        "truth-actor": (d / "truth.h5", lambda p: truth.read_actor(p, "ann"), ValueError),
        "truth-take": (d / "truth.h5", lambda p: truth.read_take(p, "ann", "smile", "take1"), ValueError),
        "animation": (d / "anim" / "smile.h5", animation.read_animation, ValueError),
    }


READERS = ["modes", "displacements", "coordinates", "statistics", "semantic", "take", "neutral", "truth", "truth-actor",
           "truth-take", "animation"]


def _copy_of(files, which, tmp_path) -> Path:
    """A copy of the reader's file in tmp_path (with the files beside it that it is read with)."""
    path = _readers(files)[which][0]
    if which == "neutral":
        shutil.copytree(path.parent, tmp_path / "neutral")
        return tmp_path / "neutral" / "neutral.h5"
    if which == "animation":
        shutil.copytree(path.parent, tmp_path / "anim")
        return tmp_path / "anim" / path.name
    return copy(path, tmp_path / path.name)


def _refused(files, which, path, *words):
    _, read, error = _readers(files)[which]
    with pytest.raises(error) as caught:
        read(path)
    message = str(caught.value)
    assert "\n" not in message and str(path) in message, message
    for w in words:
        assert w in message, message
    return message


def test_every_reader_reads_its_writers_file(files):
    for which in READERS:
        path, read, _ = _readers(files)[which]
        read(path)


# ---------------------------------------------------------------- 4. data outside the file


def _outside(kind, tmp_path):
    """A change adding to a file a dataset (or link) whose data is elsewhere on the machine."""
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(8.0).tobytes())
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as g:
        g["x"] = np.arange(3.0)

    def change(f):
        if kind == "external storage":
            f.create_dataset("extra", shape=(8,), dtype="<f8", external=[(str(secret), 0, 64)])
        elif kind == "virtual":
            layout = h5py.VirtualLayout(shape=(3,), dtype="f8")
            layout[:] = h5py.VirtualSource(str(other), "x", shape=(3,))
            f.create_virtual_dataset("extra", layout)
        elif kind == "soft link":
            f["extra"] = h5py.SoftLink("/" + next(iter(f)))
        else:
            f["extra"] = h5py.ExternalLink(str(other), "/x")
    return change


@pytest.mark.parametrize("kind, says", [("external storage", "stores its data outside the file (external storage"),
                                        ("virtual", "is virtual"), ("soft link", "is a soft link"),
                                        ("external link", "is an external link")])
@pytest.mark.parametrize("which", READERS)
def test_every_reader_refuses_data_stored_outside_the_file(files, tmp_path, which, kind, says):
    path = edit(_copy_of(files, which, tmp_path), _outside(kind, tmp_path))
    _refused(files, which, path, "/extra", says, "refused")


def test_info_refuses_a_take_whose_vertices_are_another_files_bytes(files, tmp_path, capsys):
    """`facemodes info` would have printed a summary of /etc/passwd's bytes read as the take's points."""
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(40 * 3, dtype="<f8").tobytes())
    path = edit(copy(files.dir / "t.h5", tmp_path / "t.h5"), lambda f: replace_dataset(
        f, "vertices", shape=(40, 3), dtype="<f8", external=[(str(secret), 0, 40 * 3 * 8)]))
    code, line = run(capsys, "info", path)
    assert code == 2 and line.startswith("facemodes info: error: "), line
    assert f"{path}: dataset /vertices stores its data outside the file (external storage" in line, line


# ---------------------------------------------------------------- 5. declared shapes


@pytest.mark.parametrize("layout", ["contiguous", "compressed"])
def test_a_dataset_declaring_rows_the_file_does_not_hold_is_refused_not_allocated(files, tmp_path, capsys, layout):
    """A trillion declared rows: no MemoryError (or worse, the memory taken), one line naming the dataset."""
    def change(f):
        kw = dict(chunks=(1000, 3), compression="gzip") if layout == "compressed" else {}
        replace_dataset(f, "vertices", shape=(10**12, 3), dtype="<f8", **kw)
        if layout == "compressed":
            f["vertices"][:1000] = 1.0  # one chunk stored
    path = edit(copy(files.dir / "t.h5", tmp_path / "t.h5"), change)
    code, line = run(capsys, "info", path)
    assert code == 2, line
    assert f"{path}: dataset /vertices declares 1000000000000 x 3 values" in line and "refused" in line, line


def _grow(name, axis, by=1):
    """A change making dataset `name` `by` longer along `axis` (its values repeated), as an edit would."""
    def change(f):
        values = f[name][()]
        replace_dataset(f, name, np.concatenate([values, values.take(range(by), axis=axis)], axis=axis))
    return change


@pytest.mark.parametrize("which, name, axis, refused, says", [
    ("modes", "modes/shapes", 1, "modes/shapes", "expected k x n x 3 (n = 300 from /mesh/vertices)"),
    ("modes", "modes/rotations", 0, "modes/rotations", "expected k x n x 3 (k = 4 from /modes/frequency_hz)"),
    ("modes", "modes/frequency_hz", 0, "modes/shapes", "expected k x n x 3 (k = 5 from /modes/frequency_hz)"),
    ("modes", "mesh/thickness", 0, "mesh/thickness", "expected m (m = "),
    ("modes", "mass/translational/indptr", 0, "mass/translational/indptr", "expected 901"),
    ("displacements", "takes", 0, "takes", "expected takes (takes = 2 from /displacement)"),
    ("displacements", "valid", 1, "valid", "expected takes x n (n = 300 from /displacement)"),
    ("coordinates", "residual", 0, "residual", "expected takes (takes = 2 from /coordinates)"),
    ("coordinates", "frequency_hz", 0, "frequency_hz", "expected k (k = 4 from /coordinates)"),
    ("statistics", "std", 1, "std", "expected E x k (k = 4 from /mean)"),
    ("semantic", "shapes", 1, "shapes", "expected k x n x 3 (n = 300 from /principal)"),
    ("take", "quality", 0, "quality", "expected n (n = 40 from /vertices)"),
    ("neutral", "points", 0, "points", "expected g x 3 (g = 20 from its grid_shape attribute"),
    ("truth-take", "actors/ann/smile/take1/displacement", 0, "actors/ann/smile/take1/displacement",
     "(n = 300 from /actors/ann/neutral/vertices)"),
])
def test_datasets_whose_shapes_disagree_are_refused_naming_the_dataset(files, tmp_path, which, name, axis, refused,
                                                                         says):
    path = edit(_copy_of(files, which, tmp_path), _grow(name, axis))
    _refused(files, which, path, f"dataset /{refused} is ", says)


def test_indices_outside_the_mesh_are_refused(files, tmp_path):
    """Triangles and border nodes as write_modes wrote them (the checksums agree), a mass matrix edited."""
    b, n = files.basis, len(files.v)
    faces, border = b.faces.copy(), b.border.copy()
    faces[0, 1], border[0] = n, -1
    for name, basis in (("faces", replace(b, faces=faces)), ("border", replace(b, border=border))):
        write_modes(tmp_path / f"{name}.h5", basis)
        _refused(files, "modes", tmp_path / f"{name}.h5", f"dataset /mesh/{name} holds index ", "outside 0 to 299")
    path = edit(copy(files.dir / "modes.h5", tmp_path / "mass.h5"), _set("mass/translational/indices", (0,), 3 * n))
    _refused(files, "modes", path, "dataset /mass/translational/indices holds index 900 at [0], outside 0 to 899")


# ---------------------------------------------------------------- 1. the modes file's checksum of its modes


@pytest.mark.parametrize("source, change", [
    ("modes.h5", scaled("modes/shapes", 10)),
    ("modes.h5", scaled("modes/frequency_hz", 10)),
    ("modes.h5", scaled("modes/rotations", 10)),
    ("modes.h5", scaled("mass/translational/data", 2)),
    ("modes.h5", scaled("mesh/thickness", 2)),
    ("modes.h5", lambda f: replace_dataset(f, "mesh/border", f["mesh/border"][()][1:])),
    ("modes.h5", lambda f: f.__delitem__("modes/rotations")),
    ("stiff.h5", scaled("mesh/stiffness_factor", 2)),
    ("modes.h5", lambda f: f.attrs.__setitem__("basis", "laplace-beltrami")),
], ids=["shapes", "frequencies", "rotations", "mass", "thickness", "border", "rotations-removed", "stiffness",
        "basis-kind"])
def test_a_modes_file_whose_modes_were_changed_is_refused(files, tmp_path, source, change):
    path = edit(copy(files.dir / source, tmp_path / "edited.h5"), change)
    _refused(files, "modes", path, "basis_sha256", "run facemodes modes again")


def test_synthesize_refuses_a_modes_file_with_scaled_shapes(files, tmp_path, capsys):
    d, out = files.dir, tmp_path / "s.vtu"
    rest = [d / "c.h5", "--take", "sad/t1", "--out", out]
    assert run(capsys, "synthesize", d / "modes.h5", *rest)[0] == 0  # the file as written
    out.unlink()
    path = edit(copy(d / "modes.h5", tmp_path / "scaled.h5"), scaled("modes/shapes", 10))
    code, line = run(capsys, "synthesize", path, *rest)
    assert code == 2 and line.startswith("facemodes synthesize: error: "), line
    assert f"{path}: its basis_sha256 attribute is not the checksum of its modes" in line, line
    assert not out.exists()


def _as_version_1(f):
    """A file as version 1 wrote it: no basis_sha256."""
    f.attrs["format_version"] = 1
    if "basis_sha256" in f.attrs:
        del f.attrs["basis_sha256"]


def test_a_version_1_modes_file_is_read_and_its_scaled_shapes_refused_by_their_mass_norms(files, tmp_path):
    old = edit(copy(files.dir / "modes.h5", tmp_path / "old.h5"), _as_version_1)
    basis = read_modes(old)
    assert np.array_equal(basis.shapes, files.basis.shapes)
    for factor in (10, 0.1):
        path = edit(copy(old, tmp_path / f"old-{factor}.h5"), scaled("modes/shapes", factor))
        _refused(files, "modes", path, "mode 1's mass norm is", "version 1", "run facemodes modes again")


def test_a_version_2_modes_file_without_its_checksum_is_refused(files, tmp_path):
    def change(f):
        _as_version_1(f)
        f.attrs["format_version"] = 2
    path = edit(copy(files.dir / "modes.h5", tmp_path / "stripped.h5"), change)
    _refused(files, "modes", path, "no basis_sha256 attribute")


# ---------------------------------------------------------------- 2. /valid


@pytest.mark.parametrize("which", ["displacements", "take"])
def test_a_file_without_valid_is_refused_not_read_as_measured_everywhere(files, tmp_path, which):
    path = edit(_copy_of(files, which, tmp_path), lambda f: f.__delitem__("valid"))
    _refused(files, which, path, "no dataset /valid")


# ---------------------------------------------------------------- 3. finite numbers


@pytest.mark.parametrize("name, at", [("vertices", (3, 1)), ("thickness", (2,)), ("frequency_hz", (1,)),
                                      ("shapes", (2, 10, 0)), ("rotations", (0, 5, 2))])
def test_a_modes_file_with_nan_or_inf_is_refused_naming_the_dataset(files, tmp_path, name, at):
    """Written so by write_modes (the checksums agree): the reader's own check refuses it."""
    b = files.basis
    values = getattr(b, name).copy()
    values[at] = np.nan if name != "thickness" else np.inf
    write_modes(tmp_path / "nan.h5", replace(b, **{name: values}))
    group = "mesh" if name in ("vertices", "thickness") else "modes"
    _refused(files, "modes", tmp_path / "nan.h5", f"dataset /{group}/{name} holds 1 NaN or infinite values",
             f"the first at [{', '.join(map(str, at))}]")


@pytest.mark.parametrize("which, name, at", [
    ("coordinates", "coordinates", (1, 2)), ("coordinates", "residual", (0,)),
    ("statistics", "mean", (0, 1)), ("semantic", "principal", (1, 7, 2)), ("semantic", "shapes", (0, 0, 0)),
    ("take", "displacement", (10, 1)), ("take", "vertices", (12, 0)),
    ("neutral", "points", (3, 2)), ("neutral", "pixels", (0, 0)),
    ("truth", "rig/left/K", (0, 0)), ("truth-actor", "actors/ann/neutral/vertices_face_frame", (2, 2)),
    ("truth-take", "actors/ann/smile/take1/displacement", (4, 1)),
])
def test_nan_where_it_has_no_meaning_is_refused_naming_the_dataset(files, tmp_path, which, name, at):
    path = edit(_copy_of(files, which, tmp_path), _set(name, at))
    _refused(files, which, path, f"dataset /{name} holds 1 NaN")


def test_nan_where_nothing_was_measured_is_read(files, tmp_path):
    """NaN where nothing was measured is no number: a take's row that was not tracked (and the fixture's neutral,
    NaN at its grid point not measured, is read above)."""
    path = edit(copy(files.dir / "t.h5", tmp_path / "t.h5"), _set("displacement", (0, 1)))  # row 0: not tracked
    assert np.isnan(take.read_track(path).displacement[0, 1])
    d = edit(copy(files.dir / "d.h5", tmp_path / "d.h5"), _set("displacement", (1, 0, 2)))  # take 2, node 0: valid
    # The displacements format's rule (other systems write it): a value that is not finite is not a measurement.
    read = displacements.read_displacements(d)
    assert not read.valid[1, 0] and read.valid[0, 0]


def test_an_animation_with_nan_or_its_data_elsewhere_is_refused(files, tmp_path):
    folder = Path(shutil.copytree(files.dir / "anim", tmp_path / "anim"))
    edit(folder / "smile.h5", _set("data3", (5, 1)))  # the last step's displacement (data0: points, data1: triangles)
    with pytest.raises(ValueError, match="displacement hold NaN"):
        animation.read_animation(folder / "smile.xdmf")
    xdmf = folder / "smile.xdmf"
    text = xdmf.read_text()
    xdmf.write_text(text.replace("smile.h5:", "../smile.h5:", 1))
    with pytest.raises(ValueError, match="not in its folder"):
        animation.read_animation(xdmf)
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.zeros(900).tobytes())
    head, _, rest = text.partition('Format="HDF"')
    xdmf.write_text(head + 'Format="Binary"' + rest.replace(rest[rest.index(">") + 1:rest.index("<")],
                                                              str(secret), 1))
    with pytest.raises(ValueError, match="format 'Binary'"):
        animation.read_animation(xdmf)
