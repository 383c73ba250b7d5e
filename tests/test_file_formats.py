"""Each file-format promise the docs make, checked on the written file; and the registry of formats: every format
in it described by `facemodes info` from a file its writer wrote, and every file the workflow writes found in it."""

import dataclasses
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest

from facemodes.capture import face
from facemodes.fem import modal_basis as fem
from facemodes.io.modes import write_vtu


def small_basis(n_modes=6):
    v, f = face.face_mesh(300, face.actor_shape(1))
    return fem.modal_basis(v, f, n_modes=n_modes)


def test_the_modes_vtu_carries_each_modes_frequency_as_field_data(tmp_path):
    basis = small_basis()
    write_vtu(tmp_path / "modes.vtu", basis)
    mesh = meshio.read(tmp_path / "modes.vtu")
    assert np.array_equal(mesh.field_data["frequency_hz"], basis.frequency_hz)  # exact: written with 17 digits
    assert np.allclose(mesh.point_data["mode_002"], basis.shapes[1])
    # Where VTK's XML reader (ParaView) finds field data: UnstructuredGrid/FieldData, one tuple per mode.
    grid = ET.parse(tmp_path / "modes.vtu").getroot().find("UnstructuredGrid")
    array = grid.find("FieldData/DataArray")
    assert array.get("Name") == "frequency_hz" and int(array.get("NumberOfTuples")) == basis.n_modes
    assert np.allclose(np.array(array.text.split(), float), basis.frequency_hz, rtol=1e-15)
    assert not list(tmp_path.glob(".*"))


def test_the_fe_surface_has_a_vtu_copy_whose_flag_vtk_reads(tmp_path):
    """ParaView's PLY reader drops custom vertex properties: the flag is in FACE.vtu too, as VTK XML point data."""
    from facemodes.io.fe_surface import read_filled_flags, write_fe_surface

    v, f = face.face_mesh(300)
    flag = np.arange(len(v)) % 7 == 0
    write_fe_surface(tmp_path / "face.ply", v, f, flag, {"input_vertices": 300})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["face.ply", "face.repair.json", "face.vtu"]
    grid = ET.parse(tmp_path / "face.vtu").getroot().find("UnstructuredGrid/Piece")
    names = [a.get("Name") for a in grid.find("PointData")]
    assert names == ["in_filled_hole"] and int(grid.get("NumberOfPoints")) == len(v)
    assert np.array_equal(read_filled_flags(tmp_path / "face.vtu"), flag)
    assert np.allclose(meshio.read(tmp_path / "face.vtu").points, meshio.read(tmp_path / "face.ply").points)


def test_a_surface_written_twice_is_the_same_bytes(tmp_path):
    """meshio stamps a PLY header with the time of writing; the package's writer leaves it out, so that reruns and
    set manifests compare equal."""
    import time

    import meshio

    from facemodes.io.mesh import write_surface

    rng = np.random.default_rng(0)
    vertices, faces = rng.random((10, 3)), np.array([[0, 1, 2], [2, 3, 4]])
    write_surface(tmp_path / "a.ply", vertices, faces)
    time.sleep(0.01)
    write_surface(tmp_path / "b.ply", vertices, faces)
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()
    mesh = meshio.read(tmp_path / "a.ply")
    assert np.array_equal(mesh.points, vertices) and np.array_equal(mesh.get_cells_type("triangle"), faces)


# ---------------------------------------------------------------- the registry: every format, the workflow's files

ROOT = Path(__file__).resolve().parents[1]

# The file of each format in the registry, as the fixture below writes it (paths under its folder; the sample sheet,
# the user's file, is the repository's own): a format with no file here fails the first test.
FORMAT_FILES = {
    "facemodes-rig": "results/rig.json", "mrcal-cameramodel": "results/rig.left.cameramodel",
    "facemodes-phantom-truth": "resources/phantom/truth.h5",
    "calibration-board": "resources/phantom/calibration/board.json",
    "calibration-folder": "resources/phantom/calibration",
    "facemodes-neutral": "results/ann/neutral/neutral.h5", "neutral-folder": "results/ann/neutral",
    "surface-mesh": "results/ann/neutral/neutral.ply", "facemodes-set": "results/ann/neutral/facemodes-set.json",
    "facemodes-colmap-workspace": "results/ann/neutral/colmap/facemodes-workspace.json",
    "colmap-workspace": "results/ann/neutral/colmap",
    "facemodes-take": "results/ann/takes/smile/take1/track.h5",
    "facemodes-take-sequence": "other/sequence.h5",
    "fe-surface": "results/ann/face.ply", "repair-report": "results/ann/face.repair.json",
    "facemodes-displacements": "results/ann/displacements.h5",
    "facemodes-modes": "results/ann/modes.h5", "modes-vtu": "results/ann/modes.vtu",
    "calculix-deck": "results/ann/calculix/ann.inp", "model-fragment": "results/ann/model.yaml",
    "facemodes-coordinates": "results/ann/coordinates.h5", "coordinates-table": "results/ann/coordinates.csv",
    "coordinate-series-table": "other/series.csv",
    "facemodes-statistics": "results/ann/statistics.h5", "statistics-table": "results/ann/statistics.csv",
    "facemodes-semantic": "results/ann/semantic.h5", "recognition-table": "results/ann/recognition.csv",
    "accuracy-table": "results/ann/accuracy.csv", "table-page": "results/ann/accuracy.html",
    "avatar-folder": "results/ann/avatar", "avatar-ply": "results/ann/avatar/smile.ply", "textured-obj": "results/ann/avatar/smile.obj",
    "obj-material": "results/ann/avatar/smile.mtl", "animation-xdmf": "results/ann/avatar/smile.xdmf",
    "facemodes-animation": "results/ann/avatar/smile.h5", "glb": "results/ann/avatar.glb",
    "viewer-page": "results/ann/avatar.html",
    # not the workflow's: `facemodes animate`'s folder, a take as VTU point data, another program's XDMF
    "set-folder": "animate", "displacements-vtu": "other/take.vtu", "xdmf-heavy-data": "other/mesh.h5",
    "sample-sheet": str(ROOT / "config" / "takes.tsv"),
    "facemodes-correspondence": "results/ann/registration.h5",
    "population-recognition-table": "results/population/recognition.csv",
    "spread-table": "results/population/spread.csv",
}


def _neutral(rows=8, cols=10):
    """A measured neutral on a grid: a plane 600 mm away, 3 mm between points, one corner not measured."""
    from facemodes.io.neutral import Reconstruction

    j, i = np.meshgrid(np.arange(cols), np.arange(rows))
    pixels = np.column_stack([40 + 8.0 * j.ravel(), 40 + 8.0 * i.ravel()])
    points = np.column_stack([3.0 * j.ravel() - 15, 3.0 * i.ravel() - 12, np.full(rows * cols, 600.0)])
    valid = np.ones(rows * cols, bool)
    valid[0] = False
    return Reconstruction(pixels, pixels - [20.0, 0.0], points, np.full(rows * cols, 0.95), valid, (rows, cols),
                          pixels + 0.25)


def _rig():
    from facemodes.capture import phantom

    rig = phantom.make_rig(0, (320, 256))
    return rig, {"format": "facemodes-rig", "format_version": 1, "image_size": [320, 256],
                 "left": {"K": rig.left.K.tolist(), "dist": rig.left.dist.tolist()},
                 "right": {"K": rig.right.K.tolist(), "dist": rig.right.dist.tolist()},
                 "R": rig.right.R.tolist(), "T": rig.right.T.tolist(), "rms_px": 0.1, "epipolar_rms_px": 0.05,
                 "views": [{"name": "01", "used": True}, {"name": "02", "used": False, "reason": "blurred"}],
                 "board": {"type": "charuco"}, "backend": "mrcal test"}


CAMERAMODEL = """# written by mrcal
{
    'lensmodel':  'LENSMODEL_OPENCV8',
    'intrinsics': [ %s, 0, 0, 0, 0, 0, 0, 0, 0,],
    'extrinsics': [ 0, 0, 0, 0, 0, 0,],
    'imagersize': [ 320, 256,],
}
"""


def _write_measurement(root, basis):
    """The rig with mrcal's models, the phantom's truth and board, the neutral (with its COLMAP marker), a take."""
    import csv

    from facemodes.io.board import Board, write_board_json
    from facemodes.io.colmap import write_marker
    from facemodes.io.neutral import write_neutral
    from facemodes.io.rig import Rig, write_rig
    from facemodes.io.take import Track, write_sequence_track, write_track
    from facemodes.io.truth import writing_truth

    rig, spec = _rig()
    models = {side: CAMERAMODEL % ", ".join(f"{v:.3f}" for v in (c.K[0, 0], c.K[1, 1], c.K[0, 2], c.K[1, 2]))
              for side, c in (("left", rig.left), ("right", rig.right))}
    write_rig(root / "results/rig.json", dataclasses.replace(Rig.from_json(spec), cameramodels=models))
    v, f = basis.vertices, basis.faces
    with writing_truth(root / "resources/phantom/truth.h5", {"seed": 0, "face": "procedural"}) as truth:
        truth.rig({"left": (rig.left.K, rig.left.dist), "right": (rig.right.K, rig.right.dist)}, rig.right.R,
                  rig.right.T, (320, 256), rig.face_R, rig.face_t)
        truth.board("calibration", Board().spec(), np.eye(3)[None], np.zeros((1, 3)), main=True)
        truth.actor("ann", 1, v @ rig.face_R.T + rig.face_t, f, v)
        truth.take("ann", "smile", "take1", np.zeros_like(v), np.eye(3), np.zeros(3))
    write_board_json(root / "resources/phantom/calibration/board.json", Board())
    def colmap(folder):  # the workspace's marker alone (the workspace itself is pycolmap's and slow)
        (folder / "colmap").mkdir()
        write_marker(folder / "colmap", {"valid_points": 79, "triangles": 124, "images": {"left": "left.png"}})

    rec = _neutral()
    write_neutral(root / "results/ann/neutral", rec, np.zeros((256, 320), np.uint8), {"config_sha256": "4" * 64},
                  also=colmap)
    n = len(rec.valid)
    write_track(root / "results/ann/takes/smile/take1/track.h5",
                Track(rec.points, np.full((n, 3), 0.5), np.full(n, 0.9), rec.valid.copy()), rec)
    (root / "other").mkdir(exist_ok=True)
    write_sequence_track(root / "other/sequence.h5", [Track(rec.points, np.full((n, 3), 0.1 * f), np.full(n, 0.9),
                                                            rec.valid.copy()) for f in range(3)], [0.0, 0.04, 0.08],
                         rec)
    with open(root / "results/ann/accuracy.csv", "w", newline="") as out:  # as scripts/accuracy.py writes it
        w = csv.DictWriter(out, fieldnames=["quantity", "where", "n", "rms_mm", "max_mm"])
        w.writeheader()
        w.writerow({"quantity": "neutral distance to the true surface", "where": "measured points", "n": 79,
                    "rms_mm": 0.01, "max_mm": 0.05})


def _write_model_and_coding(root, basis):
    """The FE surface and its report, the takes on it, the modes and their VTU, the deck, a fitted model, the
    coordinates, statistics, semantic basis and recognition."""
    from facemodes.coding import projection as coding
    from facemodes.fem.calculix import write_deck
    from facemodes.io.coordinates import write_coordinates, write_coordinates_csv
    from facemodes.io.displacements import Displacements, write_displacements
    from facemodes.io.fe_surface import write_fe_surface
    from facemodes.io.fragment import write_fragment
    from facemodes.io.mesh import border_vertices
    from facemodes.io.modes import write_modes
    from facemodes.io.semantic import write_semantic
    from facemodes.io.statistics import write_statistics

    r = root / "results/ann"
    v, f = basis.vertices, basis.faces
    write_fe_surface(r / "face.ply", v, f, np.arange(len(v)) < 10, {"input_vertices": 400, "holes_filled": [2.5]})
    write_modes(r / "modes.h5", basis, {"config_sha256": "0" * 64})
    write_vtu(r / "modes.vtu", basis)
    write_deck(r / "calculix/ann.inp", v, f, 2.0, border_vertices(f), n_modes=4)
    write_fragment(r / "model.yaml", {"thickness": {"default_mm": 2.5}}, ["facemodes fit-model: a test", "fitted"])
    takes = ["smile/take1", "smile/take2", "sad/take1", "sad/take2"]
    c = np.random.default_rng(1).standard_normal((4, basis.n_modes))
    write_displacements(r / "displacements.h5", Displacements(coding.synthesize(basis.shapes, c),
                                                              np.ones((4, len(v)), bool), takes))
    p = coding.project(basis.shapes, basis.mass_translational, coding.synthesize(basis.shapes, c))
    write_coordinates(r / "coordinates.h5", p, takes, basis.frequency_hz)
    write_coordinates_csv(r / "coordinates.csv", p, takes)
    from facemodes.io.coordinates import write_coordinate_series_csv

    (root / "other").mkdir(exist_ok=True)
    write_coordinate_series_csv(root / "other/series.csv", p, [f"smile/take1#{i + 1:06d}" for i in range(len(takes))],
                                0.04 * np.arange(len(takes)))
    stats = coding.expression_statistics(p.coordinates, [t.split("/")[0] for t in takes])
    write_statistics(r / "statistics.h5", r / "statistics.csv", stats, basis.frequency_hz)
    write_semantic(r / "semantic.h5", stats.expressions, np.zeros((2, len(v), 3)), basis.shapes)
    coding.recognition_file(r / "coordinates.h5", r / "recognition.csv")


def _write_avatar(root, basis):
    """The avatar's files (without its pictures), the accuracy page, and files of other programs' kinds."""
    import contextlib

    from facemodes.io.animation import write_animation_xdmf
    from facemodes.io.atomic import replacing_dir
    from facemodes.io.avatar import write_avatar_ply, write_avatar_vtu
    from facemodes.io.glb import write_glb
    from facemodes.io.mesh import write_surface
    from facemodes.io.obj import write_textured_obj
    from facemodes.io.csv import write_table_page
    from facemodes.report import avatar, gltf, viewer

    r = root / "results/ann"
    v, f = basis.vertices, basis.faces
    d = basis.shapes[0] * 0.01
    write_avatar_ply(r / "avatar/smile.ply", v, f, d)
    write_avatar_vtu(r / "avatar/smile.vtu", v, f, d)
    avatar.write_texture(r / "avatar/texture.png", np.full((64, 64), 128, np.uint8))
    uv = (v[:, :2] - v[:, :2].min(0)) / np.ptp(v[:, :2], axis=0)
    write_textured_obj(r / "avatar/smile.obj", v + d, f, uv, r / "avatar/texture.png")
    write_animation_xdmf(r / "avatar/smile.xdmf", v, f, d, 3)
    glb = gltf.glb_bytes(v, f, uv, np.full((64, 64), 128, np.uint8), basis.shapes[:2], ["smile", "sad"],
                         {"smile": [1.0, 0.0]})
    write_glb(r / "avatar.glb", glb)
    viewer.write_viewer(r / "avatar.html", glb, "ann")
    write_table_page(r / "accuracy.csv", r / "accuracy.html", "accuracy")
    with replacing_dir(root / "animate") as folder:
        write_animation_xdmf(folder / "sad.xdmf", v, f, -d, 2)
    write_surface(root / "other/take.vtu", v, f, point_data={"displacement": d})
    (root / "other").mkdir(exist_ok=True)
    with contextlib.chdir(root / "other"), meshio.xdmf.TimeSeriesWriter("mesh.xdmf") as w:
        w.write_points_cells(v, [("triangle", f)])
        w.write_data(0.0, point_data={"u": d})


def _write_population(root, basis):
    """The population route's files: a correspondence (the template registered onto ann), the template and the
    population's face (FE surface sets), takes on them, and the population's coordinates, recognition and spread."""
    import shutil

    from facemodes.coding import population, projection as coding
    from facemodes.io.coordinates import write_coordinates, write_coordinates_csv
    from facemodes.io.correspondence import Correspondence, write_correspondence
    from facemodes.io.displacements import Displacements, write_displacements
    from facemodes.io.fe_surface import write_fe_surface

    v, f = basis.vertices, basis.faces
    n = len(v)
    write_correspondence(root / "results/ann/registration.h5", Correspondence(
        v, f, np.arange(n) % len(f), np.full((n, 3), 1 / 3), np.zeros(n), np.arange(n) < 5, np.arange(n) > n - 5,
        np.eye(3), np.zeros(3), {"template_sha256": "0" * 64, "actor_sha256": "1" * 64, "actor_nodes": n}))
    for name in ("template", "face"):
        write_fe_surface(root / f"results/population/{name}.ply", v, f, np.arange(n) < 10, {"nodes": n})
    takes = [f"{a}/{e}/take{t}" for a in ("ann", "bob") for e in ("smile", "sad") for t in (1, 2)]
    c = np.random.default_rng(2).standard_normal((len(takes), basis.n_modes))
    c[:, 0] += [4.0 if "smile" in t else -4.0 for t in takes]
    fields = coding.synthesize(basis.shapes, c)
    write_displacements(root / "results/population/displacements.h5",
                        Displacements(fields, np.ones((len(takes), n), bool), takes))
    shutil.copy(root / "results/population/displacements.h5", root / "results/ann/on_template.h5")
    p = coding.project(basis.shapes, basis.mass_translational, fields)
    write_coordinates(root / "results/population/coordinates.h5", p, takes, basis.frequency_hz)
    write_coordinates_csv(root / "results/population/coordinates.csv", p, takes)
    population.population_recognition_file(root / "results/population/coordinates.h5",
                                           root / "results/population/recognition.csv",
                                           root / "results/population/spread.csv")


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """One file of every format, each written by its own writer, under the workflow's names where it writes it."""
    root = tmp_path_factory.mktemp("formats")
    basis = small_basis(n_modes=6)
    _write_measurement(root, basis)
    _write_model_and_coding(root, basis)
    _write_avatar(root, basis)
    _write_population(root, basis)
    return root


def test_every_format_in_the_registry_is_described_from_a_file_its_writer_wrote(written, capsys):
    from facemodes.cli import main
    from facemodes.io import registry

    formats = registry.formats()
    assert sorted(f.name for f in formats) == sorted(FORMAT_FILES)  # a new format needs its file here
    for fmt in formats:
        path = written / FORMAT_FILES[fmt.name]
        assert registry.find(path).name == fmt.name, path
        capsys.readouterr()
        assert main(["info", str(path)]) == 0, path
        out = capsys.readouterr().out
        assert out.startswith(f"{path}: {fmt.kind}"), out
        head = registry.header(path, fmt)  # the format and version the file records (a folder: its marker)
        assert bool(head) >= bool(fmt.recorded), path
        if head:
            assert out.splitlines()[0].endswith(f"({head['format']}, version {head['format_version']})"), out
        assert len(out.splitlines()) >= 2, out  # a summary, not just the kind
    capsys.readouterr()
    assert main(["info", "--json", *(str(written / p) for p in FORMAT_FILES.values())]) == 0
    assert len(json.loads(capsys.readouterr().out)) == len(FORMAT_FILES)


def _workflow_outputs() -> dict[str, bool]:
    """Every file and folder the workflow's rules declare as output ({pattern: a folder}), read from the rules."""
    import re

    found = {}
    for smk in sorted((ROOT / "workflow" / "rules").glob("*.smk")):
        lines = smk.read_text().splitlines()
        for i, line in enumerate(lines):
            if line.strip() != "output:":
                continue
            indent = len(line) - len(line.lstrip())
            for body in lines[i + 1:]:
                if body.strip() and len(body) - len(body.lstrip()) <= indent:
                    break
                for m in re.finditer(r'(directory\()?f?"((?:results|\{PHANTOM\})/[^"]+)"', body):
                    found[m.group(2)] = bool(m.group(1))
    return found


# What the workflow writes and the format `facemodes info` finds it to be: the rules' outputs, with the folders'
# files (docs/avatar-files.md, docs/phantom.md) and the rig's mrcal models (mrcal backend). Images and figures
# (PNG, GIF, TIFF) are image files, whose module (io/images.py) declares no format yet.
IMAGES = (".png", ".gif", ".tif")
WORKFLOW_FILES = {
    "results/rig.json": "facemodes-rig", "results/rig.left.cameramodel": "mrcal-cameramodel",
    "{PHANTOM}/truth.h5": "facemodes-phantom-truth", "{PHANTOM}/calibration": "calibration-folder",
    "{PHANTOM}/calibration/board.json": "calibration-board",
    "results/{actor}/neutral/neutral.ply": "surface-mesh", "results/{actor}/neutral/neutral.h5": "facemodes-neutral",
    "results/{actor}/neutral/colmap": "colmap-workspace",
    "results/{actor}/takes/{expression}/{take}/track.h5": "facemodes-take",
    "results/{actor}/face.ply": "fe-surface", "results/{actor}/face.repair.json": "repair-report",
    "results/{actor}/face.vtu": "fe-surface",
    "results/{actor}/takes/{expression}/{take}/displacement.h5": "facemodes-displacements",
    "results/{actor}/displacements.h5": "facemodes-displacements",
    "results/{actor}/modes.h5": "facemodes-modes", "results/{actor}/modes.vtu": "modes-vtu",
    "results/{actor}/calculix/{actor}.inp": "calculix-deck", "results/{actor}/model.yaml": "model-fragment",
    "results/{actor}/takes/{expression}/{take}/coordinates.h5": "facemodes-coordinates",
    "results/{actor}/coordinates.h5": "facemodes-coordinates", "results/{actor}/coordinates.csv": "coordinates-table",
    "results/{actor}/statistics.h5": "facemodes-statistics", "results/{actor}/statistics.csv": "statistics-table",
    "results/{actor}/semantic.h5": "facemodes-semantic", "results/{actor}/recognition.csv": "recognition-table",
    "results/{actor}/accuracy.csv": "accuracy-table", "results/{actor}/accuracy.html": "table-page",
    "results/{actor}/avatar": "avatar-folder", "results/{actor}/avatar/{expression}.ply": "avatar-ply",
    "results/{actor}/avatar/{expression}.obj": "textured-obj",
    "results/{actor}/avatar/{expression}.vtu": "displacements-vtu",
    "results/{actor}/avatar/{expression}.mtl": "obj-material",
    "results/{actor}/avatar/{expression}.xdmf": "animation-xdmf",
    "results/{actor}/avatar/{expression}.h5": "facemodes-animation",
    "results/{actor}/avatar.glb": "glb", "results/{actor}/avatar.html": "viewer-page",
    "results/{actor}/registration.h5": "facemodes-correspondence", "results/{actor}/registration.ply": "surface-mesh",
    "results/{actor}/on_template.h5": "facemodes-displacements",
    "results/population/template.ply": "fe-surface", "results/population/template.repair.json": "repair-report",
    "results/population/template.vtu": "fe-surface",
    "results/population/face.ply": "fe-surface", "results/population/face.repair.json": "repair-report",
    "results/population/face.vtu": "fe-surface", "results/population/displacements.h5": "facemodes-displacements",
    "results/population/coordinates.h5": "facemodes-coordinates",
    "results/population/coordinates.csv": "coordinates-table",
    "results/population/recognition.csv": "population-recognition-table",
    "results/population/spread.csv": "spread-table",
    "results/{actor}/sequences/{expression}/{take}/track.h5": "facemodes-take-sequence",
    "results/{actor}/sequences/{expression}/{take}/displacement.h5": "facemodes-displacements",
    "results/{actor}/sequences/{expression}/{take}/coordinates.h5": "facemodes-coordinates",
    "results/{actor}/sequences/{expression}/{take}/series.csv": "coordinate-series-table",
    "results/{actor}/sequences/{expression}/{take}/replay.glb": "glb",
    "results/{actor}/sequences/{expression}/{take}/replay.html": "viewer-page",
}
# Where the fixture's file of that format is for an output it writes elsewhere (the per-take files are single takes).
SAME_AS = {"results/{actor}/takes/{expression}/{take}/displacement.h5": "results/ann/displacements.h5",
           "results/{actor}/takes/{expression}/{take}/coordinates.h5": "results/ann/coordinates.h5",
           "results/{actor}/sequences/{expression}/{take}/track.h5": "other/sequence.h5",
           "results/{actor}/sequences/{expression}/{take}/displacement.h5": "results/ann/displacements.h5",
           "results/{actor}/sequences/{expression}/{take}/coordinates.h5": "results/ann/coordinates.h5",
           "results/{actor}/sequences/{expression}/{take}/series.csv": "other/series.csv",
           "results/{actor}/sequences/{expression}/{take}/replay.glb": "results/ann/avatar.glb",
           "results/{actor}/sequences/{expression}/{take}/replay.html": "results/ann/avatar.html"}


def test_each_file_the_workflow_writes_is_found(written):
    import shutil

    from facemodes.io import registry

    outputs = _workflow_outputs()
    undeclared = sorted(p for p in outputs if p not in WORKFLOW_FILES and not p.endswith(IMAGES))
    assert undeclared == []  # a new output of the workflow needs its format here (and in the registry)
    for pattern, name in WORKFLOW_FILES.items():
        path = written / pattern.format(PHANTOM="resources/phantom", actor="ann", expression="smile", take="take1")
        if pattern in SAME_AS:
            path.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(written / SAME_AS[pattern], path)
        assert path.is_dir() if outputs.get(pattern) else path.is_file(), pattern
        assert registry.find(path).name == name, pattern
