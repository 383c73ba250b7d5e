"""Bad input, by class: each gets exit status 2 and one line naming the file, option or key and what is wrong, no
traceback, and nothing at the output's name; and outputs that belong together appear as a set, or not at all."""

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import h5py
import meshio
import numpy as np
import pytest

from facemodes.io.rig import RIG_FORMAT, RIG_VERSION, Rig, rig_sha256, write_rig
from facemodes.capture import face, phantom
from facemodes.coding import projection as coding
from facemodes.fem import modal_basis as fem
from facemodes.io import atomic
from facemodes.cli import main, parser
from facemodes.io.displacements import Displacements, write_displacements
from facemodes.io.mesh import structured_plate
from facemodes.io.modes import write_modes
from facemodes.io.neutral import read_neutral
from facemodes.io import images
from facemodes.io.truth import truth_rig


def run(capsys, *argv):
    """main()'s exit status and its stderr, checked to be one error line (or none)."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    if code:
        lines = [line for line in err.splitlines() if "error" in line]
        assert len(lines) == 1 and "Traceback" not in err, err
        return code, lines[0]
    return code, err


def refused(capsys, *argv, says=(), out=None):
    code, line = run(capsys, *argv)
    assert code == 2, line
    assert line.startswith(f"facemodes {argv[0]}: error: "), line
    for words in says:
        assert words in line, line
    if out is not None:
        assert not Path(out).exists()
        assert not [p for p in Path(out).parent.iterdir() if ".tmp-" in p.name]
    return line


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A small face (400 nodes), its 4 modes, a displacements file and its coordinates."""
    d = tmp_path_factory.mktemp("small")
    v, f = face.face_mesh(400, face.FaceShape())
    meshio.write(d / "face.ply", meshio.Mesh(v, [("triangle", f)]))
    basis = fem.modal_basis(v, f, 1.0, n_modes=4)
    write_modes(d / "modes.h5", basis)
    c = np.random.default_rng(0).standard_normal((2, 4))
    write_displacements(d / "d.h5", Displacements(coding.synthesize(basis.shapes, c), True, ["smile/t1", "sad/t1"]))
    assert main(["project", str(d / "modes.h5"), str(d / "d.h5"), "--out", str(d / "c.h5")]) == 0
    (d / "uniform.yaml").write_text("modes: {n_modes: 4}\nthickness: {upper_mm: null}\n")
    return d, v, f, basis


def test_project_records_the_options_that_ran(small, tmp_path):
    """The coordinates file's config checksum is that of the configuration that ran, options included."""
    import h5py

    from facemodes import config as cfg

    d = small[0]
    assert main(["project", str(d / "modes.h5"), str(d / "d.h5"), "--tikhonov", "0.01",
                 "--out", str(tmp_path / "c.h5")]) == 0
    with h5py.File(tmp_path / "c.h5") as f, h5py.File(d / "c.h5") as g:
        damped, plain = f.attrs["config_sha256"], g.attrs["config_sha256"]
    ran = cfg.load()
    ran["coding"]["tikhonov"] = 0.01
    assert damped == cfg.checksum(cfg.validate(ran)) != plain


@pytest.mark.parametrize("command, module, function, argv", [
    ("reconstruct", "facemodes.measure.reconstruct", "measure_neutral", ["rig.json", "l.png", "r.png", "--out", "n"]),
    ("track", "facemodes.measure.track", "measure_take", ["rig.json", "n", "take", "--out", "t.h5"]),
    ("transfer", "facemodes.surface.repair", "transfer_file", ["fe.ply", "n.ply", "t.h5", "--out", "d.h5", "--name",
                                                               "smile/take1"]),
])
def test_measurement_files_made_on_the_command_line_record_their_provenance(monkeypatch, tmp_path, command, module,
                                                                            function, argv):
    """As in the workflow: the package's versions and the checksum of the configuration that ran."""
    import importlib

    from facemodes import __version__, config as cfg

    seen = {}

    def capture(*args, **kw):
        seen.update(kw["attrs"])
        raise RuntimeError("stopped here")

    monkeypatch.setattr(importlib.import_module(module), function, capture)
    (tmp_path / "c.yaml").write_text("measure: {zncc_min: 0.85}\nrepair: {max_distance_mm: 0.4}\n")
    (tmp_path / "take").mkdir()
    for side in ("left", "right"):  # found by name; the stopped function never reads them
        (tmp_path / "take" / f"{side}.png").touch()
    main([command, *[str(tmp_path / a) if "." in a and "/" not in a or a in ("n", "take") else a for a in argv],
          "--config", str(tmp_path / "c.yaml")])  # stopped where the file would be written
    ran = cfg.load(tmp_path / "c.yaml")
    assert seen["config_sha256"] == cfg.checksum(cfg.validate(ran)) != cfg.checksum(cfg.load())
    assert seen["version_facemodes"] == __version__


# ---------------------------------------------------------------- command-line options: the schema's ranges


@pytest.mark.parametrize("argv, says", [
    (["modes", "face.ply", "--n-modes", "0"], ["--n-modes 0", "minimum of 1"]),
    (["modes", "face.ply", "--n-modes", "-3"], ["--n-modes -3", "minimum of 1"]),
    (["deck", "face.ply", "--n-modes", "0"], ["--n-modes 0"]),
    (["face", "--nodes", "0"], ["--nodes 0", "minimum of 100"]),
    (["repair", "face.ply", "--nodes", "0"], ["--nodes", "minimum of 100"]),
    (["repair", "face.ply", "--target-nodes", "0"], ["minimum of 100"]),  # the old spelling still works
    (["project", "modes.h5", "d.h5", "--tikhonov", "-1"], ["--tikhonov -1.0", "minimum of 0"]),
    (["project", "modes.h5", "d.h5", "--tikhonov", "nan"], ["--tikhonov nan", "not a finite number"]),
    (["synthesize", "modes.h5", "c.h5", "--take", "smile/t1", "--n-modes", "-5"], ["--n-modes -5"]),
    (["plot-modes", "modes.h5", "--shapes", "out.x", "-n", "0"], ["--n-modes 0"]),
    (["phantom", "--noise", "nan"], ["--noise nan", "not a finite number"]),
    (["phantom", "--actors", "0"], ["--actors 0", "minimum of 1"]),
    (["phantom", "--size", "32x32"], ["--size 32x32", "minimum of 64"]),
    (["phantom", "--size", "big"], ["--size", "WIDTHxHEIGHT"]),
    (["modes", "face.ply", "--n-modes", "many"], ["--n-modes", "invalid int value"]),
])
def test_options_out_of_the_schemas_range_are_refused(tmp_path, capsys, argv, says):
    out = tmp_path / "out.x"
    argv = [a if not a.endswith((".ply", ".h5")) else str(tmp_path / a) for a in argv]
    if argv[0] != "plot-modes":
        argv += ["--out", str(out)]
    refused(capsys, *argv, says=says, out=out)


def test_config_values_the_schema_lets_through_are_refused_naming_the_key(tmp_path, capsys, small):
    d = small[0]
    for text, key, words in [("material: {E_mpa: .inf}", "material.E_mpa", "not a finite number"),
                             ("coding: {tikhonov: .nan}", "coding.tikhonov", "not a finite number"),
                             ("thickness: {up: [0, 0, 0]}", "thickness.up", "no direction"),
                             ("thickness: {plane: {point: [0, 0, 0], normal: [0, 0, 0.0]}}", "thickness.plane.normal",
                              "no direction")]:
        (tmp_path / "c.yaml").write_text(text + "\n")
        refused(capsys, "modes", d / "face.ply", "--out", tmp_path / "m.h5", "--config", tmp_path / "c.yaml",
                says=["c.yaml", key, words], out=tmp_path / "m.h5")


def test_every_argument_has_help_and_every_optional_one_its_default():
    top = parser()
    subparsers = next(a for a in top._actions if a.dest == "command").choices
    assert len(subparsers) >= 13
    for name, sub in subparsers.items():
        for action in sub._actions:
            if action.dest in ("help",) or action.help == "==SUPPRESS==":
                continue
            assert action.help, f"{name} {action.option_strings or action.dest}: no help"
            if action.option_strings and not action.required:
                assert "default" in action.help, f"{name} {action.option_strings}: no default in {action.help!r}"


def test_defaults_in_the_help_are_the_schemas(capsys):
    from facemodes import config

    with pytest.raises(SystemExit):
        main(["modes", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"(default: {config.key_schema('modes.n_modes')['default']}; config key modes.n_modes)" in text
    with pytest.raises(SystemExit):
        main(["repair", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"(default: {config.key_schema('repair.target_nodes')['default']}; config key repair.target_nodes)" in text
    assert "--target-nodes" not in text  # the old spelling works, hidden


def test_the_schema_is_read_once_however_many_defaults_the_parser_shows(monkeypatch):
    """Every option's help reads its default from the schema: reading the file for each made `facemodes --help`
    take seconds (bench/startup.py prints the time). A key's schema handed out is a copy, not the shared one."""
    from facemodes import cli, config

    reads = []
    read_text = type(config.SCHEMA_PATH).read_text
    monkeypatch.setattr(type(config.SCHEMA_PATH), "read_text",
                        lambda self, *a, **k: (reads.append(self) if self == config.SCHEMA_PATH else None)
                        or read_text(self, *a, **k))
    config._schema.cache_clear()
    config._validator.cache_clear()
    cli.parser()
    config.load()
    config.load()
    assert reads == [config.SCHEMA_PATH]
    config.key_schema("modes")["properties"]["n_modes"]["default"] = -1
    assert config.default("modes.n_modes") > 0


def test_an_option_and_the_config_key_it_stands_for_agree(tmp_path, small):
    d = small[0]
    cfg = tmp_path / "c.yaml"
    cfg.write_text("modes: {n_modes: 3}\nthickness: {upper_mm: null}\n")
    assert main(["modes", str(d / "face.ply"), "--out", str(tmp_path / "a.h5"), "--config", str(cfg)]) == 0
    assert main(["modes", str(d / "face.ply"), "--out", str(tmp_path / "b.h5"), "--config", str(cfg),
                 "--n-modes", "2"]) == 0
    with h5py.File(tmp_path / "a.h5") as a, h5py.File(tmp_path / "b.h5") as b:
        assert len(a["modes/frequency_hz"]) == 3 and len(b["modes/frequency_hz"]) == 2


# ---------------------------------------------------------------- boards and rigs


@pytest.mark.parametrize("spec, says", [
    ("charuco:9x7:0:15:DICT_5X5_100", "square size 0.0 mm"),
    ("charuco:9x7:20:25:DICT_5X5_100", "marker size 25.0 mm"),
    ("charuco:9x7:20:15:DICT_NOPE", "no ArUco dictionary 'DICT_NOPE'"),
    ("charuco:20x20:20:15:DICT_4X4_50", "holds 200 markers, but DICT_4X4_50 has only 50"),
    ("chessboard:1x1:25", "at least 3x3 squares"),
    ("chessboard:999999999x6:25", "at most 200 squares a side"),  # was a MemoryError in the corners' allocation
])
def test_boards_no_detector_can_find_are_refused(tmp_path, capsys, spec, says):
    (tmp_path / "left").mkdir()
    refused(capsys, "calibrate", tmp_path, "--board", spec, "--out", tmp_path / "rig.json", says=[spec, says],
            out=tmp_path / "rig.json")


def test_a_board_file_with_an_unknown_dictionary_is_named(tmp_path, capsys):
    spec = dict(phantom.Board().spec(), dictionary="DICT_7X7_12345")
    (tmp_path / "board.json").write_text(json.dumps(spec))
    refused(capsys, "calibrate", tmp_path, "--out", tmp_path / "rig.json",
            says=["board.json", "no ArUco dictionary 'DICT_7X7_12345'"], out=tmp_path / "rig.json")
    (tmp_path / "board.json").write_text(json.dumps(dict(spec, dictionary=["DICT_5X5_100"])))
    refused(capsys, "calibrate", tmp_path, "--out", tmp_path / "rig.json", says=["board.json"])


def rig_dict(size=(320, 256), seed=0):
    r = phantom.make_rig(seed, size)
    return {"format": RIG_FORMAT, "format_version": RIG_VERSION, "image_size": list(size),
            "left": {"K": r.left.K.tolist(), "dist": np.asarray(r.left.dist).tolist()},
            "right": {"K": r.right.K.tolist(), "dist": np.asarray(r.right.dist).tolist()},
            "R": np.asarray(r.right.R).tolist(), "T": np.asarray(r.right.T).tolist()}


def small_rig(size=(320, 256), seed=0) -> Rig:
    """rig_dict's rig."""
    return Rig.from_json(rig_dict(size, seed))


@pytest.mark.parametrize("change, says", [
    (lambda r: r.update(T=[0.0, 0.0, 0.0]), "baseline of 0 mm"),
    (lambda r: r.update(T=[t / 1000 for t in r["T"]]), "in metres?"),
    (lambda r: r.update(R=np.zeros((3, 3)).tolist()), "R is"),
    (lambda r: r["left"].update(K=np.zeros((3, 3)).tolist()), "left.K is"),
    (lambda r: r["right"].update(K=[[800, 0, 1e6], [0, 800, 128], [0, 0, 1]]), "principal point"),
    (lambda r: r.update(T=[float("nan"), 0, 0]), "finite numbers"),
])
def test_rigs_no_camera_pair_can_be_are_refused(tmp_path, capsys, change, says):
    rig = rig_dict()
    change(rig)
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    cv2.imwrite(str(tmp_path / "l.png"), np.random.default_rng(0).integers(0, 255, (256, 320), dtype=np.uint8))
    refused(capsys, "reconstruct", tmp_path / "rig.json", tmp_path / "l.png", tmp_path / "l.png",
            "--out", tmp_path / "neutral", says=["rig.json", says], out=tmp_path / "neutral")


@pytest.mark.parametrize("level", [0, 128, 255])
def test_black_or_constant_images_are_named(tmp_path, capsys, level):
    write_rig(tmp_path / "rig.json", small_rig())
    cv2.imwrite(str(tmp_path / "flat.png"), np.full((256, 320), level, np.uint8))
    refused(capsys, "reconstruct", tmp_path / "rig.json", tmp_path / "flat.png", tmp_path / "flat.png",
            "--out", tmp_path / "neutral", "--no-colmap", says=["flat.png", "black or constant image"],
            out=tmp_path / "neutral")


def _garbage(kind, size=(256, 320)):
    h, w = size
    rng = np.random.default_rng(1)
    if kind == "gradient":  # not constant, but no texture anywhere
        return np.tile(np.linspace(0, 255, w), (h, 1)).astype(np.uint8)
    if kind == "stripes":  # texture along one direction only: no match along the rows
        return np.repeat(((np.arange(w) // 8 % 2) * 200 + 20).astype(np.uint8)[None], h, axis=0)
    return rng.integers(0, 255, (h, w), dtype=np.uint8)  # noise: textured, unrelated to the other image


@pytest.mark.parametrize("left, right, cause", [("gradient", "gradient", "texture or focus"),
                                                ("stripes", "stripes", "matching"),
                                                ("noise", "gradient", "cause: ")])
def test_garbage_images_that_are_not_flat_are_named_with_a_cause(tmp_path, capsys, left, right, cause):
    """Images with grey levels enough to pass the flat-image check but nothing SGBM and the subsets can match:
    refused naming both images and the cause the coverage shows (before: numpy's "cannot reshape array of
    size 0" from a matcher given no subsets), nothing written, even with no coverage floor."""
    write_rig(tmp_path / "rig.json", small_rig())
    cv2.imwrite(str(tmp_path / "l.png"), _garbage(left))
    cv2.imwrite(str(tmp_path / "r.png"), _garbage(right) if right != left else _garbage(left))
    (tmp_path / "floor0.yaml").write_text("measure: {min_coverage: 0.0}\n")
    refused(capsys, "reconstruct", tmp_path / "rig.json", tmp_path / "l.png", tmp_path / "r.png", "--out",
            tmp_path / "neutral", "--no-colmap", "--config", tmp_path / "floor0.yaml",
            says=["l.png", "r.png", "of the face region", cause], out=tmp_path / "neutral")


# ---------------------------------------------------------------- meshes


def write_mesh(path, v, f):
    meshio.write(path, meshio.Mesh(v, [("triangle", f)]))
    return path


def test_a_mesh_format_meshio_cannot_write_is_named_not_its_temporary(tmp_path, capsys):
    line = refused(capsys, "face", "--out", tmp_path / "f.txt", says=["f.txt", "no .txt file"], out=tmp_path / "f.txt")
    assert ".tmp" not in line


def test_a_mesh_in_metres_is_refused(tmp_path, capsys, small):
    _, v, f, _ = small
    path = write_mesh(tmp_path / "metres.ply", v / 1000, f)
    for command in ("modes", "deck"):
        refused(capsys, command, path, "--out", tmp_path / "out.h5", says=["metres.ply", "in metres?"],
                out=tmp_path / "out.h5")
    refused(capsys, "repair", path, "--out", tmp_path / "fe.ply", says=["metres.ply", "in metres?"],
            out=tmp_path / "fe.ply")


def test_deck_refuses_the_closed_surface_modes_refuses(tmp_path, capsys):
    box = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    tris = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
                     [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    path = write_mesh(tmp_path / "closed.ply", 100 * box, tris)
    for command, out in (("modes", "m.h5"), ("deck", "m.inp")):
        refused(capsys, command, path, "--out", tmp_path / out, says=["closed.ply", "no border"], out=tmp_path / out)


def test_repair_names_the_file_of_a_nan_mesh(tmp_path, capsys):
    v, f = structured_plate(100.0, 100.0, 10, 10)
    v[7] = np.nan
    path = write_mesh(tmp_path / "nan.ply", v, f)
    refused(capsys, "repair", path, "--out", tmp_path / "fe.ply", says=["nan.ply", "NaN"], out=tmp_path / "fe.ply")


def test_repair_says_which_piece_when_two_are_alike_and_keeps_the_face_beside_an_island(tmp_path, capsys):
    v, f = structured_plate(100.0, 100.0, 25, 25)
    v[:, 2] = 0.002 * (v[:, 0] - 50) ** 2
    two = write_mesh(tmp_path / "two.ply", np.vstack([v, v + [400.0, 0, 0]]), np.vstack([f, f + len(v)]))
    refused(capsys, "repair", two, "--out", tmp_path / "fe.ply", says=["two.ply", "2 separate pieces", "which is the face"],
            out=tmp_path / "fe.ply")
    iv, i_f = structured_plate(10.0, 10.0, 5, 5)  # an island of 50 triangles, far off
    island = write_mesh(tmp_path / "island.ply", np.vstack([v, iv + [400.0, 0, 0]]), np.vstack([f, i_f + len(v)]))
    assert main(["repair", str(island), "--out", str(tmp_path / "fe.ply"), "--nodes", "300"]) == 0
    fe = meshio.read(tmp_path / "fe.ply")
    assert fe.points[:, 0].max() < 101.0 and 250 < len(fe.points) < 350


# ---------------------------------------------------------------- modes, displacements and coordinates files


def test_a_modes_file_without_or_with_a_wrong_mesh_checksum_is_refused(tmp_path, capsys, small):
    d = small[0]
    for name, change in (("no_sha.h5", lambda f: f.attrs.__delitem__("mesh_sha256")),
                         ("edited.h5", lambda f: f["mesh/vertices"].__setitem__((0, 0), 1e3))):
        path = tmp_path / name
        path.write_bytes((d / "modes.h5").read_bytes())
        with h5py.File(path, "r+") as f:
            change(f)
        refused(capsys, "project", path, d / "d.h5", "--out", tmp_path / "c.h5", says=[name, "mesh_sha256"],
                out=tmp_path / "c.h5")


def test_synthesize_refuses_coordinates_of_another_mesh(tmp_path, capsys, small):
    d, v, f, basis = small
    other = fem.modal_basis(v * 1.01, f, 1.0, n_modes=4)
    write_modes(tmp_path / "other.h5", other)
    refused(capsys, "synthesize", tmp_path / "other.h5", d / "c.h5", "--take", "sad/t1", "--out", tmp_path / "s.ply",
            says=["c.h5", "another mesh", "other.h5"], out=tmp_path / "s.ply")
    refused(capsys, "synthesize", d / "modes.h5", d / "c.h5", "--take", "sad/t1", "--n-modes", "9",
            "--out", tmp_path / "s.ply", says=["--n-modes 9", "only 4 coordinates"], out=tmp_path / "s.ply")
    assert main(["synthesize", str(d / "modes.h5"), str(d / "c.h5"), "--take", "sad/t1", "--n-modes", "2",
                 "--out", str(tmp_path / "s.ply")]) == 0


def test_project_codes_several_files_together_and_refuses_another_surfaces_or_a_take_twice(tmp_path, capsys, small):
    """Takes transferred one file each (as `facemodes transfer` writes them) are projected together; a file carried
    onto another FE surface of the same node count, or a take in two files, is refused naming the file."""
    from facemodes.io.coordinates import read_coordinates
    from facemodes.io.displacements import MESH_KEY
    from facemodes.io.modes import mesh_sha256

    d, v, f, basis = small
    c = np.random.default_rng(1).standard_normal((2, 4))
    fields = coding.synthesize(basis.shapes, c)
    own = {MESH_KEY: mesh_sha256(v, f)}
    for i, take in enumerate(("smile/t2", "sad/t2")):
        write_displacements(tmp_path / f"{i}.h5", Displacements(fields[i], True, [take], own))
    assert main(["project", str(d / "modes.h5"), str(tmp_path / "0.h5"), str(tmp_path / "1.h5"),
                 "--out", str(tmp_path / "c.h5")]) == 0
    p, takes = read_coordinates(tmp_path / "c.h5")
    assert takes == ["smile/t2", "sad/t2"] and np.allclose(p.coordinates, c, atol=1e-8)
    write_displacements(tmp_path / "other.h5", Displacements(fields[0], True, ["anger/t1"],
                                                             {MESH_KEY: mesh_sha256(v * 1.01, f)}))
    refused(capsys, "project", d / "modes.h5", tmp_path / "0.h5", tmp_path / "other.h5", "--out", tmp_path / "x.h5",
            says=["other.h5", "another FE surface"], out=tmp_path / "x.h5")
    refused(capsys, "project", d / "modes.h5", tmp_path / "0.h5", tmp_path / "0.h5", "--out", tmp_path / "x.h5",
            says=["0.h5", "'smile/t2'", "too"], out=tmp_path / "x.h5")


def test_transfer_records_the_fe_surface_so_another_surfaces_modes_refuse_it(tmp_path, capsys, measured):
    """`facemodes transfer` writes its FE surface's checksum (the one a modes file of that surface holds): project
    takes the file with that surface's modes and refuses it with another surface's of the same node count."""
    import h5py

    from facemodes.io.displacements import MESH_KEY
    from facemodes.io.mesh import write_surface
    from facemodes.io.modes import mesh_sha256
    from facemodes.io.neutral import neutral_mesh
    from facemodes.io.take import write_track

    vertices, faces = neutral_mesh(measured.rec)
    write_surface(tmp_path / "n.ply", vertices, faces)
    write_track(tmp_path / "t.h5", measured.take, measured.rec)
    # The FE surface: the measured neutral itself, no hole filled (transfer carries the take onto its own nodes).
    write_surface(tmp_path / "fe.ply", vertices, faces, point_data={"in_filled_hole": np.zeros(len(vertices))})
    assert main(["transfer", str(tmp_path / "fe.ply"), str(tmp_path / "n.ply"), str(tmp_path / "t.h5"),
                 "--out", str(tmp_path / "d.h5"), "--name", "smile/take1"]) == 0
    with h5py.File(tmp_path / "d.h5") as f:
        assert f.attrs[MESH_KEY] == mesh_sha256(vertices, faces)
    for name, v in (("own", vertices), ("other", vertices * 1.001)):
        write_modes(tmp_path / f"{name}.h5", fem.modal_basis(v, faces, 1.0, n_modes=3))
    assert main(["project", str(tmp_path / "own.h5"), str(tmp_path / "d.h5"), "--out", str(tmp_path / "c.csv")]) == 0
    refused(capsys, "project", tmp_path / "other.h5", tmp_path / "d.h5", "--out", tmp_path / "x.csv",
            says=["d.h5", "another FE surface than", "other.h5's mesh"], out=tmp_path / "x.csv")


def test_statistics_and_recognition_on_the_command_line(tmp_path, capsys, small):
    """`facemodes statistics` writes the actor's coordinates, statistics and semantic basis as one set, as the
    workflow's rule does; `facemodes recognize` tells its expressions apart leave-one-take-out."""
    import h5py

    from facemodes.io.coordinates import read_coordinates
    from facemodes.io.csv import read_table

    d, v, f, basis = small
    rng = np.random.default_rng(2)
    centres = {"smile": [3.0, 0, 0, 0], "sad": [0, 3.0, 0, 0], "anger": [0, 0, 3.0, 0]}
    c = np.array([centres[e] for e in centres for _ in range(3)]) + 0.3 * rng.standard_normal((9, 4))
    takes = [f"{e}/t{i}" for e in centres for i in range(3)]
    for i, take in enumerate(takes):
        write_displacements(tmp_path / f"{i}.h5", Displacements(coding.synthesize(basis.shapes, c[i : i + 1]), True,
                                                                [take]))
    files = [str(tmp_path / f"{i}.h5") for i in range(9)]
    out = tmp_path / "actor"
    assert main(["statistics", str(d / "modes.h5"), *files, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(["coordinates.h5", "statistics.h5", "statistics.csv",
                                                           "semantic.h5", atomic.MANIFEST])
    p, read_takes = read_coordinates(out / "coordinates.h5")
    assert read_takes == takes and np.allclose(p.coordinates, c, atol=1e-8)
    with h5py.File(out / "statistics.h5") as h:
        assert np.allclose(h["mean"][()], [c[3 * j : 3 * j + 3].mean(0) for j in range(3)], atol=1e-8)
    with h5py.File(out / "semantic.h5") as h:
        assert [x.decode() if isinstance(x, bytes) else x for x in h["expressions"][()]] == list(centres)
    capsys.readouterr()
    assert main(["recognize", str(out / "coordinates.h5"), "--out", str(tmp_path / "r.csv")]) == 0
    assert "accuracy 100.0 % over 9 takes" in capsys.readouterr().err
    header, *rows = read_table(tmp_path / "r.csv")
    assert header == ["true", *centres] and [int(r[1 + i]) for i, r in enumerate(rows)] == [3, 3, 3]
    # Refused: recognition of one expression, and a folder of the user's own files.
    one_expression = ["statistics", str(d / "modes.h5"), files[0], files[1], "--out", str(tmp_path / "one")]
    assert main(one_expression) == 0
    capsys.readouterr()
    refused(capsys, "recognize", tmp_path / "one" / "coordinates.h5", "--out", tmp_path / "x.csv",
            says=["coordinates.h5", "all of 'smile'"], out=tmp_path / "x.csv")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    refused(capsys, "statistics", d / "modes.h5", files[0], "--out", tmp_path / "mine", says=["mine", "other files"])
    assert [x.name for x in (tmp_path / "mine").iterdir()] == ["notes.txt"]


def test_project_through_the_command_line_and_the_workflows_script_writes_the_same_file(tmp_path, small):
    """Both doors onto project_file: `facemodes project` and scripts/project.py write the same coordinates file,
    provenance included."""
    import h5py
    from doors import run_script

    from facemodes import config as cfg

    d = small[0]
    assert main(["project", str(d / "modes.h5"), str(d / "d.h5"), "--tikhonov", "0.01", "--out",
                 str(tmp_path / "cli.h5")]) == 0
    settings = {"coding": {"tikhonov": 0.01}}
    run_script("project", config=settings, log=tmp_path / "p.log", params={"coding": cfg.validate(settings)["coding"]},
               input={"modes": d / "modes.h5", "displacement": d / "d.h5"}, output={"coordinates": tmp_path / "s.h5"})
    with h5py.File(tmp_path / "cli.h5") as a, h5py.File(tmp_path / "s.h5") as b:
        assert {k: str(v) for k, v in a.attrs.items()} == {k: str(v) for k, v in b.attrs.items()}
        assert list(a) == list(b) and all(np.array_equal(a[n][()], b[n][()]) for n in a)


def test_statistics_through_the_command_line_and_the_workflows_script_write_the_same_files(tmp_path, small):
    """Both doors onto statistics_files: `facemodes statistics` and scripts/statistics.py (given the coordinates the
    command wrote, as the workflow gives it its gathered projections) write the same statistics, table and
    semantic basis, provenance included."""
    import h5py
    from doors import run_script

    from facemodes import config as cfg

    d, v, f, basis = small
    rng = np.random.default_rng(5)
    c = np.repeat(np.eye(4)[:2] * 3.0, 3, axis=0) + 0.3 * rng.standard_normal((6, 4))
    takes = [f"{e}/t{i}" for e in ("smile", "sad") for i in range(3)]
    write_displacements(tmp_path / "d.h5", Displacements(coding.synthesize(basis.shapes, c), True, takes))
    assert main(["statistics", str(d / "modes.h5"), str(tmp_path / "d.h5"), "--out", str(tmp_path / "cli")]) == 0
    full = cfg.validate({})
    run_script("statistics", config={}, log=tmp_path / "s.log",
               params={"coding": full["coding"], "figures": full["report"]},
               input={"modes": d / "modes.h5", "displacements": tmp_path / "d.h5",
                      "coordinates": tmp_path / "cli" / "coordinates.h5"},
               output={"statistics": tmp_path / "statistics.h5", "table": tmp_path / "statistics.csv",
                       "semantic": tmp_path / "semantic.h5", "coordinates_figure": tmp_path / "c.png",
                       "truncation_figure": tmp_path / "t.png"})
    assert (tmp_path / "cli" / "statistics.csv").read_text() == (tmp_path / "statistics.csv").read_text()
    for name in ("statistics.h5", "semantic.h5"):
        with h5py.File(tmp_path / "cli" / name) as a, h5py.File(tmp_path / name) as b:
            assert dict(a.attrs).keys() == dict(b.attrs).keys()
            assert all(str(a.attrs[k]) == str(b.attrs[k]) for k in a.attrs), name
            names = []
            a.visit(names.append)
            assert names and all(np.array_equal(a[n][()], b[n][()]) for n in names if isinstance(a[n], h5py.Dataset))


@pytest.mark.parametrize("bad", ["invalid", "nan"])
def test_project_refuses_a_take_with_nothing_measured(tmp_path, capsys, small, bad):
    d, v, _, basis = small
    disp = np.zeros((2, len(v), 3))
    valid = np.ones((2, len(v)), bool)
    if bad == "invalid":
        valid[1] = False
    else:
        disp[1] = np.nan
    write_displacements(tmp_path / "d.h5", Displacements(disp, valid, ["smile/t1", "sad/t1"]))
    refused(capsys, "project", d / "modes.h5", tmp_path / "d.h5", "--out", tmp_path / "c.h5",
            says=["d.h5", "no measured node", "'sad/t1'"], out=tmp_path / "c.h5")


# ---------------------------------------------------------------- the phantom


def test_phantom_refuses_a_size_it_cannot_place_boards_in_and_writes_nothing(tmp_path, capsys):
    refused(capsys, "phantom", "--out", tmp_path / "s", "--size", "160x128", "--actors", "1", "--takes", "1",
            says=["160x128", "calibration board", "larger image size"], out=tmp_path / "s")


# ---------------------------------------------------------------- measurement folders: one set, one rig


def test_track_refuses_another_rig_and_a_mixed_neutral_folder(tmp_path, capsys, measured):
    from facemodes.measure import reconstruct

    rig = measured.rig
    write_rig(tmp_path / "rig.json", rig)
    write_rig(tmp_path / "other.json", small_rig((640, 512), seed=5))
    attrs = {"rig_sha256": rig_sha256(rig)}
    reconstruct.write_neutral(tmp_path / "neutral", measured.rec, measured.neutral_left, attrs)
    take = tmp_path / "take"
    take.mkdir()
    cv2.imwrite(str(take / "left.png"), measured.take_left)
    cv2.imwrite(str(take / "right.png"), measured.take_right)
    refused(capsys, "track", tmp_path / "other.json", tmp_path / "neutral", take, "--out", tmp_path / "t.h5",
            says=["other.json", "not the rig the neutral", "was measured with"], out=tmp_path / "t.h5")
    # Another take's neutral.h5 copied in beside this set's left.png: a mixed set.
    reconstruct.write_neutral(tmp_path / "second", measured.rec, np.flipud(measured.neutral_left).copy(), attrs)
    (tmp_path / "neutral" / "left.png").write_bytes((tmp_path / "second" / "left.png").read_bytes())
    refused(capsys, "track", tmp_path / "rig.json", tmp_path / "neutral", take, "--out", tmp_path / "t.h5",
            says=["left.png", "mixed set"], out=tmp_path / "t.h5")


def test_track_refuses_a_take_where_no_point_is_found(tmp_path, capsys, measured, monkeypatch):
    import dataclasses

    from facemodes.measure import reconstruct, track

    # What tracking another session's take gives (every point lost; running it on such images takes minutes).
    lost = dataclasses.replace(measured.take, valid=np.zeros_like(measured.take.valid))
    monkeypatch.setattr(track, "track", lambda *args, **kw: lost)

    write_rig(tmp_path / "rig.json", truth_rig(measured.root / "truth.h5"))
    reconstruct.write_neutral(tmp_path / "neutral", measured.rec, measured.neutral_left)
    take = tmp_path / "take"
    take.mkdir()
    noise = np.random.default_rng(1).integers(0, 255, measured.take_left.shape, dtype=np.uint8)
    cv2.imwrite(str(take / "left.png"), noise)
    cv2.imwrite(str(take / "right.png"), noise[:, ::-1].copy())
    refused(capsys, "track", tmp_path / "rig.json", tmp_path / "neutral", take, "--out", tmp_path / "t.h5",
            says=["left.png", "none of the", "was found in the take"], out=tmp_path / "t.h5")


def test_a_folder_set_replaces_its_predecessor_whole_and_never_the_users_files(tmp_path):
    folder = tmp_path / "neutral"
    with atomic.replacing_dir(folder) as tmp:
        (tmp / "a.txt").write_text("one")
        (tmp / "b.txt").write_text("one")
    with pytest.raises(RuntimeError):
        with atomic.replacing_dir(folder) as tmp:
            (tmp / "a.txt").write_text("two")
            raise RuntimeError("killed half-way")
    assert (folder / "a.txt").read_text() == "one" and (folder / "b.txt").read_text() == "one"
    atomic.check_set(folder, ["a.txt", "b.txt"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["neutral"]
    (folder / "b.txt").write_text("changed by hand")
    with pytest.raises(atomic.SetError, match="b.txt: not the file written with the rest"):
        atomic.check_set(folder, ["a.txt", "b.txt"])
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("keep me")
    with pytest.raises(FileExistsError, match="mine: holds other files \\(thesis.tex\\)"):
        with atomic.replacing_dir(mine):
            pass
    assert (mine / "thesis.tex").read_text() == "keep me"


# ---------------------------------------------------------------- files that belong together


def test_modes_with_an_unwritable_vtu_leaves_no_modes_file(tmp_path, capsys, small):
    d = small[0]
    blocker = tmp_path / "file"
    blocker.write_text("")
    refused(capsys, "modes", d / "face.ply", "--out", tmp_path / "m.h5", "--config", d / "uniform.yaml",
            "--vtu", blocker / "m.vtu", says=["m.vtu"], out=tmp_path / "m.h5")
    assert main(["modes", str(d / "face.ply"), "--out", str(tmp_path / "m.h5"), "--config", str(d / "uniform.yaml"),
                 "--vtu", str(tmp_path / "m.vtu")]) == 0
    assert (tmp_path / "m.h5").is_file() and (tmp_path / "m.vtu").is_file()


def test_plot_modes_with_one_unwritable_picture_writes_neither(tmp_path, capsys, small):
    d = small[0]
    blocker = tmp_path / "file"
    blocker.write_text("")
    refused(capsys, "plot-modes", d / "modes.h5", "--shapes", tmp_path / "s.png", "--frequencies", blocker / "f.png",
            "-n", "2", says=["f.png"], out=tmp_path / "s.png")


# ---------------------------------------------------------------- killed and cancelled writers


WRITER = textwrap.dedent("""
    import os, signal, sys, time
    from facemodes.io.atomic import replacing
    with replacing(sys.argv[1]) as tmp:
        tmp.write_bytes(b"x" * 1000)
        print(tmp, flush=True)
        os.kill(os.getpid(), getattr(signal, sys.argv[2]))
        time.sleep(30)
""")


def test_sigterm_removes_the_temporary_and_the_next_write_sweeps_what_sigkill_left(tmp_path):
    out = tmp_path / "big.h5"
    term = subprocess.run([sys.executable, "-c", WRITER, str(out), "SIGTERM"], capture_output=True, text=True,
                          timeout=60)
    assert term.returncode == 128 + signal.SIGTERM and "Traceback" not in term.stderr
    assert sorted(os.listdir(tmp_path)) == []
    kill = subprocess.run([sys.executable, "-c", WRITER, str(out), "SIGKILL"], capture_output=True, text=True,
                          timeout=60)
    assert kill.returncode == -signal.SIGKILL
    left = Path(kill.stdout.strip())
    assert left.exists() and left.name.startswith(".big.tmp-")  # what a SIGKILL leaves, nothing can remove then
    with atomic.replacing(tmp_path / "other.txt") as tmp:
        tmp.write_text("next run")
    assert sorted(os.listdir(tmp_path)) == ["other.txt"]


SET_WRITER = textwrap.dedent("""
    import os, signal, sys, threading, time
    from facemodes.io import atomic
    rename = os.replace
    idle = threading.Event()
    other = threading.Thread(target=idle.wait, daemon=True)  # as numpy's BLAS threads: signals not blocked
    other.start()
    def rename_then_cancel(src, dst):  # SIGTERM between the set's two renames
        rename(src, dst)
        if sys.argv[3] == "process":
            os.kill(os.getpid(), signal.SIGTERM)
        else:  # the kernel may give a process signal to any thread: here, for certain, to the other one
            signal.pthread_kill(other.ident, signal.SIGTERM)
            time.sleep(0.2)  # which takes it when next scheduled: before the second rename, not after the set
    atomic.os.replace = rename_then_cancel
    with atomic.replacing_all(sys.argv[1], sys.argv[2]) as (a, b):
        a.write_text("new")
        b.write_text("new")
""")


@pytest.mark.parametrize("to", ["process", "other-thread"])
def test_a_cancel_between_a_sets_renames_leaves_the_new_set_whole(tmp_path, to):
    a, b = tmp_path / "modes.h5", tmp_path / "modes.vtu"
    a.write_text("old")
    b.write_text("old")
    run = subprocess.run([sys.executable, "-c", SET_WRITER, str(a), str(b), to], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 128 + signal.SIGTERM and "Traceback" not in run.stderr, run.stderr
    assert (a.read_text(), b.read_text()) == ("new", "new")  # cancelled after the last rename, not between
    assert sorted(os.listdir(tmp_path)) == ["modes.h5", "modes.vtu"]


def test_a_failure_is_one_line_without_traceback_from_the_command(tmp_path):
    cli = [sys.executable, "-m", "facemodes.cli"]
    r = subprocess.run(cli + ["modes", str(tmp_path / "none.ply"), "--out", str(tmp_path / "m.h5"), "--n-modes", "0"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert r.stderr.startswith("facemodes modes: error: --n-modes 0")


def test_a_fault_that_is_no_bad_input_is_one_line_too_and_its_traceback_on_request(tmp_path, capsys, monkeypatch):
    from facemodes.capture import face as face_module

    def broken(*args, **kw):
        raise RuntimeError("a bug\nover two lines")

    monkeypatch.setattr(face_module, "face_mesh", broken)
    code, line = run(capsys, "face", "--out", tmp_path / "f.ply")
    assert code == 1 and "unexpected RuntimeError: a bug over two lines" in line
    monkeypatch.setenv("FACEMODES_TRACEBACK", "1")
    with pytest.raises(RuntimeError, match="a bug"):
        main(["face", "--out", str(tmp_path / "f.ply")])


def test_a_reconstruct_folder_killed_half_way_keeps_the_earlier_set_whole(tmp_path, measured):
    from facemodes.measure import reconstruct

    folder = tmp_path / "neutral"
    reconstruct.write_neutral(folder, measured.rec, measured.neutral_left)
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}

    def killed(tmp):  # the new neutral.h5, .ply and left.png are written; then the COLMAP step dies
        assert (tmp / "neutral.h5").is_file()
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        reconstruct.write_neutral(folder, measured.rec, np.flipud(measured.neutral_left).copy(), also=killed)
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["neutral"]
    rec, left = read_neutral(folder)
    assert np.array_equal(left, measured.neutral_left)


def test_a_takes_images_are_found_whatever_their_suffix_and_exactly_once(tmp_path, capsys):
    take = tmp_path / "take1"
    take.mkdir()
    image = np.random.default_rng(0).integers(0, 255, (64, 80), dtype=np.uint8)
    cv2.imwrite(str(take / "left.tif"), image)
    with pytest.raises(images.ImageFileError, match="take1: no right image"):
        images.view_images(take)
    cv2.imwrite(str(take / "right.jpg"), image)
    assert [p.name for p in images.view_images(take)] == ["left.tif", "right.jpg"]
    cv2.imwrite(str(take / "left.png"), image)  # a stale image beside the new one: which is the take?
    write_rig(tmp_path / "rig.json", small_rig())
    refused(capsys, "track", tmp_path / "rig.json", tmp_path, take, "--out", tmp_path / "t.h5",
            says=["take1", "more than one left image (left.png, left.tif)"], out=tmp_path / "t.h5")


def test_a_burst_whose_frames_do_not_match_is_named(tmp_path):
    cv2.imwritemulti(str(tmp_path / "left.tif"), [np.zeros((64, 80), np.uint8), np.zeros((64, 96), np.uint8)])
    with pytest.raises(images.ImageFileError, match=r"left.tif: frame 2 is 96x64 px uint8, frame 1 80x64"):
        images.read_grey(tmp_path / "left.tif")
    # Read a few frames at a time: a frame that differs after the first few is named by its own number.
    frames = [np.zeros((64, 80), np.uint8)] * (images.BURST_CHUNK + 1) + [np.zeros((64, 80), np.uint16)]
    cv2.imwritemulti(str(tmp_path / "right.tif"), frames)
    with pytest.raises(images.ImageFileError,
                       match=rf"right.tif: frame {images.BURST_CHUNK + 2} is 80x64 px uint16, frame 1 80x64 px uint8"):
        images.read_grey(tmp_path / "right.tif")


def test_a_dataset_take_with_two_left_images_is_refused_by_the_workflow(tmp_path):
    """A stale left.png beside a new left.tif (a burst): either could be the take, so the workflow names the
    folder instead of measuring one of them (a dry run, nothing made)."""
    root = Path(__file__).resolve().parents[1]
    for view in ("neutral", "smile/take1"):
        folder = tmp_path / "d" / "actors" / "ann" / view
        folder.mkdir(parents=True)
        for name in ("left.png", "right.png"):
            (folder / name).touch()
    (tmp_path / "d" / "actors" / "ann" / "smile" / "take1" / "left.tif").touch()
    (tmp_path / "d" / "calibration").mkdir()
    (tmp_path / "c.yaml").write_text(f"dataset: {tmp_path / 'd'}\n")
    run = subprocess.run([str(Path(sys.executable).parent / "snakemake"), "-n", "--cores", "1", "-s",
                          str(root / "Snakefile"), "-d", str(tmp_path / "run"), "--configfile",
                          str(tmp_path / "c.yaml")], capture_output=True, text=True)
    assert run.returncode != 0
    assert f"{tmp_path / 'd' / 'actors' / 'ann' / 'smile' / 'take1'}: more than one left image (left.png, left.tif)" \
        in run.stdout + run.stderr, run.stdout + run.stderr
    (tmp_path / "d" / "actors" / "ann" / "smile" / "take1" / "left.png").unlink()
    run = subprocess.run(run.args, capture_output=True, text=True)
    assert run.returncode == 0 and "take1/left.tif" in run.stdout + run.stderr, run.stdout + run.stderr
