"""Inputs too large or too deep to use: each is refused up front, quickly, with one line naming the file (or key)
and what is wrong (exit status 2), before the stage spends minutes or all the memory on it or crashes."""

import json
import re
import struct
import subprocess
import sys
import time
import zlib

import cv2
import numpy as np
import pytest

from facemodes import config as cfg
from facemodes.capture import face
from facemodes.cli import main
from facemodes.io import board, images, mesh
from facemodes.io.fragment import read_fragment, write_fragment
from facemodes.io.rig import RIG_FORMAT, RIG_VERSION, read_rig, write_rig, Rig


def run(capsys, *argv):
    """main()'s exit status and its one error line (a bad input gives 2 and one line, no traceback)."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == (1 if code else 0) and "Traceback" not in err, err
    return code, lines[0] if lines else ""


def refused(capsys, *argv, says=()):
    start = time.perf_counter()
    code, line = run(capsys, *argv)
    assert code == 2, line
    assert line.startswith(f"facemodes {argv[0]}: error: ") and "unexpected" not in line, line
    for words in says:
        assert words in line, line
    assert time.perf_counter() - start < 10, "refused, but not up front"
    return line


@pytest.fixture(scope="module")
def surface(tmp_path_factory):
    """A small face's surface file."""
    d = tmp_path_factory.mktemp("surface")
    v, f = face.face_mesh(400, face.FaceShape())
    mesh.write_surface(d / "face.ply", v, f)
    return d / "face.ply"


# ---------------------------------------------------------------- configuration files (YAML)

def _alias_bomb(levels=7, width=9):
    """A "billion laughs" under a key the schema walks into: `width` ** `levels` integers from a few lines."""
    rows = ["&l0 [" + ", ".join(["1"] * width) + "]"]
    rows += [f"&l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]" for i in range(1, levels)]
    return "fit:\n  k: [" + ", ".join(rows) + "]\n"


def test_a_yaml_alias_bomb_is_refused_at_once(tmp_path, capsys, surface):
    """(before: the schema's validation walked the expanded tree, minutes; its error message printed it)"""
    path = tmp_path / "bomb.yaml"
    path.write_text(_alias_bomb())
    with pytest.raises(cfg.ConfigError, match=r"bomb.yaml: line 2: \d+ values with its aliases"):
        cfg.load(path)
    refused(capsys, "modes", surface, "--out", tmp_path / "m.h5", "--config", path, says=["bomb.yaml", "aliases"])
    assert not (tmp_path / "m.h5").exists()


def test_a_yaml_value_that_contains_itself_is_refused(tmp_path):
    path = tmp_path / "loop.yaml"
    path.write_text("fit:\n  k: &k [1, *k]\n")
    with pytest.raises(cfg.ConfigError, match=r"loop.yaml: line 2: .*itself"):
        cfg.load(path)


def test_yaml_anchors_that_expand_to_little_still_work(tmp_path):
    """A merge key or an alias as configurations use them is no bomb."""
    path = tmp_path / "merge.yaml"
    path.write_text("material:\n  regions:\n    - &mouth {stiffness_factor: 0.5, radius_mm: 20}\n"
                    "    - {<<: *mouth, radius_mm: 30}\n    - *mouth\n")
    regions = cfg.load(path)["material"]["regions"]
    assert [(r["stiffness_factor"], r["radius_mm"]) for r in regions] == [(0.5, 20), (0.5, 30), (0.5, 20)]


def test_a_yaml_configuration_nested_too_deep_is_refused(tmp_path, capsys, surface):
    """(before: the YAML composer's recursion, "unexpected RecursionError")"""
    path = tmp_path / "deep.yaml"
    path.write_text("modes: " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(cfg.ConfigError, match=r"deep.yaml: line 1: nested deeper than \d+ levels"):
        cfg.load(path)
    refused(capsys, "modes", surface, "--out", tmp_path / "m.h5", "--config", path, says=["deep.yaml", "nested"])


def test_a_fitted_model_fragment_is_read_with_the_same_bounds(tmp_path):
    path = tmp_path / "model.yaml"
    path.write_text("# facemodes fit-model: test\n" + _alias_bomb())
    with pytest.raises(cfg.ConfigError, match=r"model.yaml: line 3: .*aliases"):
        read_fragment(path)


def test_a_fragment_whose_sections_share_a_value_is_written_without_aliases(tmp_path):
    """yaml.safe_dump writes an object met twice as an anchor and an alias; the reader need not expand any."""
    regions = [{"name": "mouth", "factor": 0.5}]
    write_fragment(tmp_path / "model.yaml", {"thickness": {"regions": regions}, "material": {"regions": regions}},
                   ["facemodes fit-model: test"])
    text = (tmp_path / "model.yaml").read_text()
    assert "&" not in text and "*" not in text, text
    assert read_fragment(tmp_path / "model.yaml")["material"]["regions"] == regions


def test_an_integer_key_given_a_float_is_refused_naming_the_key(tmp_path, capsys, surface):
    """n_modes: 6.0 is an integer to JSON Schema's 2020-12 draft, but a float to every use of it (before:
    "unexpected TypeError: slice indices must be integers" once the shell model was solved)."""
    path = tmp_path / "c.yaml"
    path.write_text("modes: {n_modes: 6.0}\n")
    with pytest.raises(cfg.ConfigError, match=r"c.yaml: key modes.n_modes: 6.0 is not of type 'integer'"):
        cfg.load(path)
    refused(capsys, "modes", surface, "--out", tmp_path / "m.h5", "--config", path,
            says=["c.yaml", "modes.n_modes", "integer"])
    with pytest.raises(cfg.ConfigError, match=r"key fit.k.1: 5.0 is not of type 'integer'"):
        cfg.validate({"fit": {"k": [3, 5.0]}})
    assert cfg.validate({"fit": {"k": [3, 5]}, "modes": {"n_modes": 6}})["modes"]["n_modes"] == 6


# ---------------------------------------------------------------- meshes a shell model is built on

def _ply_header_only(path, nodes, triangles):
    """A PLY file whose header declares `nodes` and `triangles`, with none of their data."""
    path.write_bytes(f"ply\nformat binary_little_endian 1.0\nelement vertex {nodes}\nproperty double x\n"
                     f"property double y\nproperty double z\nelement face {triangles}\n"
                     "property list uint8 int32 vertex_indices\nend_header\n".encode())
    return path


def test_a_mesh_declaring_more_nodes_than_a_shell_model_takes_is_refused_from_its_header(tmp_path, capsys):
    """A surface of millions of triangles ran `facemodes modes` out of memory (MemoryError after minutes): its
    header's counts are refused before its data is read, for every stage that builds a shell model on it."""
    path = _ply_header_only(tmp_path / "huge.ply", 1_000_000, 2_000_000)
    with pytest.raises(mesh.MeshError, match=r"huge.ply: 1000000 nodes \(its header says\), over the 200000 nodes"):
        mesh.read_face_surface(path)
    for command in ("modes", "deck"):
        refused(capsys, command, path, "--out", tmp_path / f"out.{'h5' if command == 'modes' else 'inp'}",
                says=["huge.ply", "1000000 nodes", f"{mesh.MAX_SHELL_NODES}", "facemodes repair --nodes"])
    assert not list(tmp_path.glob("out.*"))


def test_the_node_limit_is_what_repair_may_make(tmp_path):
    """Every FE surface facemodes repair (or face) can make is one a shell model is built on, and no larger."""
    assert cfg.key_schema("repair.target_nodes")["maximum"] == mesh.MAX_SHELL_NODES
    assert cfg.key_schema("face.nodes")["maximum"] == mesh.MAX_SHELL_NODES


@pytest.mark.parametrize("suffix, says", [(".ply", "400 nodes (its header says)"),
                                          (".vtu", "400 nodes (its header says)"),
                                          (".obj", "400 nodes,"),  # no header: once read
                                          (".stl", "725 triangles (its header says)")])  # binary: a count
def test_a_mesh_over_the_node_limit_is_refused_whatever_its_format(tmp_path, suffix, says):
    import meshio

    v, f = face.face_mesh(400, face.FaceShape())
    path = tmp_path / f"face{suffix}"
    meshio.write(path, meshio.Mesh(v, [("triangle", f)]), **({"binary": True} if suffix == ".stl" else {}))
    assert len(mesh.read_face_surface(path, max_nodes=400)[0]) == 400
    with pytest.raises(mesh.MeshError) as refusal:
        mesh.read_face_surface(path, max_nodes=300)
    assert str(refusal.value) == (f"{path}: {says.rstrip(',')}, over the 300 nodes a shell model is built on (its "
                                  "memory grows with the nodes): remesh it smaller with facemodes repair --nodes N "
                                  "(N at most 300)")


# ---------------------------------------------------------------- a file size limit while writing

def _limited(limit_bytes, *argv):
    """`python ARGV` in a process whose files may not grow past `limit_bytes` (ulimit -f)."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run([sys.executable, *map(str, argv)], capture_output=True, text=True, preexec_fn=limit)


def test_a_mesh_written_past_the_file_size_limit_is_an_os_error_naming_the_file(tmp_path):
    """Python ignores SIGXFSZ, so the write fails with EFBIG: an OSError (before: a MeshError) naming the file
    asked for, not its temporary, and the limit, and nothing left at its name."""
    out = tmp_path / "face.ply"
    why = (f"{out}: cannot be written (file too large: over the file size limit (ulimit -f) or the file system's "
           "largest file)")
    run = _limited(4096, "-c", "import sys; from facemodes.capture import face; from facemodes.io import mesh; "
                   "mesh.write_surface(sys.argv[1], *face.face_mesh(400, face.FaceShape()))", out)
    assert run.returncode == 1 and run.stderr.splitlines()[-1] == f"OSError: {why}", run.stderr
    # Through the command, with room for its output folder's probe but not for the mesh.
    run = _limited(3 << 19, "-c", "import sys; from facemodes.cli import main; sys.exit(main(sys.argv[1:]))",
                   "face", "--nodes", 40_000, "--out", out)
    assert run.returncode == 2 and run.stderr.strip() == f"facemodes face: error: {why}", run.stderr
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------- images

def _png(path, width, height, colour=2):
    """A PNG whose header (IHDR) declares width x height px, with a few bytes of image data."""
    chunk = lambda kind, data: (struct.pack(">I", len(data)) + kind + data
                                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, colour, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(bytes(16))) + chunk(b"IEND", b""))
    return path


def _bmp(path, width, height):
    """A 24-bit BMP whose header declares width x height px, with 16 bytes of pixels."""
    path.write_bytes(b"BM" + struct.pack("<IHHI", 70, 0, 0, 54)
                     + struct.pack("<IiiHHIIiiII", 40, width, height, 1, 24, 0, 16, 2835, 2835, 0, 0) + bytes(16))
    return path


def _tiff(path, sizes):
    """A little-endian 8-bit grey TIFF of len(sizes) pages, each declaring its (width, height), all of whose
    strips point at the same 16 bytes of pixels."""
    data = bytearray(b"II*\x00" + struct.pack("<I", 8 + 16)) + bytes(16)
    for i, (w, h) in enumerate(sizes):
        tags = [(256, 4, w), (257, 4, h), (258, 3, 8), (259, 3, 1), (262, 3, 1), (273, 4, 8), (277, 3, 1),
                (278, 4, h), (279, 4, 16)]
        at = len(data)
        nxt = at + 2 + len(tags) * 12 + 4 if i + 1 < len(sizes) else 0
        data += struct.pack("<H", len(tags))
        for tag, kind, value in tags:
            data += struct.pack("<HHI", tag, kind, 1) + (struct.pack("<HH", value, 0) if kind == 3
                                                         else struct.pack("<I", value))
        data += struct.pack("<I", nxt)
    path.write_bytes(bytes(data))
    return path


@pytest.fixture
def rig_file(tmp_path):
    """A rig file of 320 x 256 px images."""
    from facemodes.capture import phantom

    r = phantom.make_rig(0, (320, 256))
    as_list = lambda a: np.asarray(a, float).tolist()
    write_rig(tmp_path / "rig.json", Rig.from_json({
        "format": RIG_FORMAT, "format_version": RIG_VERSION, "image_size": [320, 256],
        "left": {"K": as_list(r.left.K), "dist": as_list(r.left.dist)},
        "right": {"K": as_list(r.right.K), "dist": as_list(r.right.dist)}, "R": as_list(r.right.R),
        "T": as_list(r.right.T)}))
    return tmp_path / "rig.json"


@pytest.mark.parametrize("make, says", [
    (lambda p: _png(p / "huge.png", 60_000, 60_000), "huge.png: 60000x60000 px (3600 megapixels, by its header), "
                                                     "over the 100 megapixels"),
    # under OpenCV's own limit: it would allocate it all before finding the data missing
    (lambda p: _png(p / "huge.png", 30_000, 30_000), "huge.png: 30000x30000 px (900 megapixels"),
    (lambda p: _tiff(p / "burst.tif", [(320, 256), (20_000, 20_000)]), "burst.tif: frame 2 of 2 is 20000x20000 px"),
    # any format Pillow reads the header of, not only the three of the cameras
    (lambda p: _bmp(p / "huge.bmp", 60_000, 60_000), "huge.bmp: 60000x60000 px (3600 megapixels, by its header)"),
])
def test_an_image_whose_header_declares_too_many_pixels_is_refused_before_decoding(tmp_path, capsys, rig_file, make,
                                                                                  says):
    """(before: "unexpected error: OpenCV ... pixels <= CV_IO_MAX_IMAGE_PIXELS", or, under OpenCV's limit, the
    whole image allocated and decoded)"""
    path = make(tmp_path)
    with pytest.raises(images.ImageFileError, match=f"^{re.escape(str(tmp_path))}/{re.escape(says)}"):
        images.read_grey(path)
    refused(capsys, "reconstruct", rig_file, path, path, "--out", tmp_path / "neutral", "--no-colmap", says=[says])
    assert not (tmp_path / "neutral").exists()


def test_the_pixel_limit_is_a_parameter(tmp_path):
    path = tmp_path / "small.png"
    cv2.imwrite(str(path), np.zeros((40, 50), np.uint8))
    assert images.check_image_file(path) == [(50, 40)]
    with pytest.raises(images.ImageFileError, match=r"small.png: 50x40 px .*over the 0.001 megapixels"):
        images.check_image_file(path, max_pixels=1000)


@pytest.mark.parametrize("make, says", [
    (lambda p, good: p.write_bytes(b""), "missing or not a readable image (empty: 0 bytes)"),
    (lambda p, good: p.write_text("left image to come\n"), "missing or not a readable image (not a PNG, JPEG or "
                                                           "TIFF image: it starts b'left ima')"),
    (lambda p, good: p.write_bytes(good(".png")[:-200]), "not a readable image (cut short or broken: Truncated "
                                                         "File Read)"),
    # OpenCV decodes a cut JPEG (grey below the cut) with no error: it was matched as a face
    (lambda p, good: p.write_bytes(good(".jpg")[:-200]), "not a readable image (cut short or broken: image file is "
                                                         "truncated"),
    (lambda p, good: p.write_bytes(good(".tif")[:len(good(".tif")) // 2]), "not a readable image (a TIFF whose "
                                                                           "headers cannot be read: cut short"),
    (lambda p, good: None, "missing or not a readable image (No such file or directory)"),
])
def test_an_empty_cut_or_false_image_is_named_with_what_is_wrong(tmp_path, capsys, rig_file, make, says):
    texture = np.random.default_rng(0).integers(0, 255, (256, 320), dtype=np.uint8)
    good = lambda suffix: cv2.imencode(suffix, texture)[1].tobytes()
    path = tmp_path / "left.png"
    make(path, good)
    with pytest.raises(images.ImageFileError) as refusal:
        images.read_grey(path)
    assert str(refusal.value).startswith(f"{path}: {says}"), refusal.value
    (tmp_path / "right.png").write_bytes(good(".png"))
    refused(capsys, "reconstruct", rig_file, path, tmp_path / "right.png", "--out", tmp_path / "neutral",
            "--no-colmap", says=[f"{path}: {says}"])


# ---------------------------------------------------------------- JSON files nested too deep

def test_a_rig_file_nested_too_deep_is_named(tmp_path, capsys):
    """(before: json's RecursionError, "unexpected RecursionError")"""
    path = tmp_path / "rig.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match=r"rig.json: not a readable rig file \(JSON nested too deep to read\)"):
        read_rig(path)
    image = tmp_path / "l.png"
    cv2.imwrite(str(image), np.random.default_rng(0).integers(0, 255, (256, 320), dtype=np.uint8))
    refused(capsys, "reconstruct", path, image, image, "--out", tmp_path / "neutral", "--no-colmap",
            says=["rig.json: not a readable rig file (JSON nested too deep to read)"])


def test_a_board_file_nested_too_deep_is_named(tmp_path, capsys):
    folder = tmp_path / "calibration"
    for side in ("left", "right"):
        (folder / side).mkdir(parents=True)
    (folder / "board.json").write_text('{"type": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(board.BoardFileError, match=r"board.json: not a usable board description \(JSON nested too "
                                                   r"deep to read\)"):
        board.read_board_json(folder / "board.json")
    refused(capsys, "calibrate", folder, "--out", tmp_path / "rig.json", says=["board.json", "nested too deep"])


@pytest.mark.parametrize("key, value, says", [("views", 5, "views is not a list of objects"),
                                              ("views", [[[]]], "views is not a list of objects"),
                                              ("board", [1], "board is a list; expected an object or null")])
def test_a_rig_files_report_of_the_wrong_kind_is_named(tmp_path, capsys, rig_file, key, value, says):
    """(before: views 5 was "unexpected TypeError" in reconstruct, and info's AttributeError)"""
    data = json.loads(rig_file.read_text())
    data[key] = value
    rig_file.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=f"rig.json: {re.escape(says)}"):
        read_rig(rig_file)
    image = tmp_path / "l.png"
    cv2.imwrite(str(image), np.random.default_rng(0).integers(0, 255, (256, 320), dtype=np.uint8))
    refused(capsys, "reconstruct", rig_file, image, image, "--out", tmp_path / "neutral", "--no-colmap",
            says=[f"rig.json: {says}"])


# ---------------------------------------------------------------- tables

@pytest.mark.parametrize("name, text", [
    ("takes.tsv", "actor\texpression\ttake\tleft\tright\nann\tsmile\ttake1\t" + "x" * 200_000 + "\tright.png\n"),
    ("accuracy.csv", "quantity,where,n,rms_mm,max_mm\n\"" + "x" * 200_000 + "\n"),
])
def test_a_table_with_a_field_past_the_csv_modules_limit_is_named(tmp_path, capsys, name, text):
    """(before: the csv module's own error, "unexpected Error: field larger than field limit")"""
    from facemodes.io.csv import read_table

    path = tmp_path / name
    path.write_text(text)
    if name.endswith(".csv"):
        with pytest.raises(ValueError, match=rf"{name}: not a readable table \(field larger than field limit"):
            read_table(path)
    refused(capsys, "info", path, says=[f"{name}: not a readable table (field larger than field limit"])


def test_a_configuration_too_large_to_be_one_is_refused_before_it_is_parsed(tmp_path, capsys, monkeypatch):
    from facemodes import config as cfg

    monkeypatch.setattr(cfg, "MAX_YAML_BYTES", 10_000)
    (tmp_path / "big.yaml").write_text("modes: {solver: " + "x" * 20_000 + "}\n")
    code, line = run(capsys, "modes", tmp_path / "f.ply", "--out", tmp_path / "m.h5", "--config", tmp_path / "big.yaml")
    assert code == 2 and "big.yaml: 20018 bytes, more than a configuration holds" in line


def test_a_long_wrong_value_is_quoted_in_a_line_not_whole(tmp_path, capsys):
    (tmp_path / "long.yaml").write_text("modes: {solver: " + "x" * 5_000 + "}\n")
    code, line = run(capsys, "modes", tmp_path / "f.ply", "--out", tmp_path / "m.h5", "--config", tmp_path / "long.yaml")
    assert code == 2 and "key modes.solver" in line and len(line) < 500 and "(cut from " in line, line


@pytest.mark.parametrize("text, says", [
    ("[1, 2]\n", "not a configuration (a YAML mapping of sections"),
    ("a,b,c\n1,2,3\n", "not a configuration (a YAML mapping of sections such as modes: or phantom:; this holds a "
                       "str)"),
    ('{"type": "charuco", "squares_x": 9}\n', "not a facemodes configuration: squares_x, type are no sections"),
])
def test_another_file_given_as_the_configuration_is_named_for_what_it_is(tmp_path, capsys, text, says):
    (tmp_path / "other.yaml").write_text(text)
    code, line = run(capsys, "modes", tmp_path / "f.ply", "--out", tmp_path / "m.h5", "--config", tmp_path / "other.yaml")
    assert code == 2 and f"other.yaml: {says}" in line, line


def test_a_mesh_whose_header_declares_more_nodes_than_it_holds_is_named_cut(tmp_path, capsys):
    """(before: repair read the 3 nodes there were and blamed the units: "in centimetres? scale it by 10")"""
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\n"
              "property float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n")
    (tmp_path / "cut.ply").write_bytes(header.encode() + struct.pack("<9f", *range(9)))
    code, line = run(capsys, "repair", tmp_path / "cut.ply", "--out", tmp_path / "fe.ply")
    assert code == 2 and "cut.ply: its header declares 1000000000 nodes but it holds 3 (cut short" in line, line
