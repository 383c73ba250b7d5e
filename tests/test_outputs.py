"""No command writes over its inputs, a target it cannot write in is refused before the work, and the sets it
writes (a phantom session, a folder of animations) appear whole or not at all."""

import contextlib
import os
import subprocess
import sys

import numpy as np
import pytest

from facemodes.cli import main
from facemodes.io import atomic

from test_bad_input import run


def _old(*paths):
    for path in paths:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("old")


def _cases(tmp):
    """(argv, the inputs that must be left as they were): the issue's cases and their spellings."""
    d, n, t, c = tmp / "d.h5", tmp / "neutral", tmp / "take", tmp / "calibration"
    modes, rig, mesh = tmp / "modes.h5", tmp / "rig.json", tmp / "fe.ply"
    _old(d, modes, rig, mesh, n / "neutral.h5", t / "left.png", t / "right.png", c / "board.json",
         c / "left" / "01.png")
    os.link(mesh, tmp / "hard.ply")
    os.symlink(mesh, tmp / "soft.ply")
    return {
        "project onto its modes file": (["project", modes, d, "--out", modes], [modes]),
        "project by another spelling": (["project", modes, d, "--out", tmp / "x" / ".." / "modes.h5"], [modes]),
        "track into the neutral's folder": (["track", rig, n, t, "--out", n / "neutral.h5"], [n / "neutral.h5"]),
        "track onto a take's image": (["track", rig, n, t, "--out", t / "left.png"], [t / "left.png"]),
        "repair over its mesh": (["repair", mesh, "--out", mesh], [mesh]),
        "repair over a hard link": (["repair", mesh, "--out", tmp / "hard.ply"], [mesh]),
        "repair over a symbolic link": (["repair", tmp / "soft.ply", "--out", mesh], [mesh]),
        "deck over its mesh": (["deck", mesh, "--out", mesh], [mesh]),
        "transfer over its take": (["transfer", mesh, n / "neutral.h5", d, "--out", d, "--name", "a/b"], [d]),
        "calibrate over the board": (["calibrate", c, "--out", c / "board.json"], [c / "board.json"]),
        "recognize over its coordinates": (["recognize", d, "--out", d], [d]),
        "synthesize over its coordinates": (["synthesize", modes, d, "--take", "a/b", "--out", d], [d]),
        "modes over its config": (["modes", mesh, "--out", tmp / "c.yaml", "--config", tmp / "c.yaml"], []),
        "statistics replacing the takes' folder": (["statistics", modes, tmp / "s" / "d.h5", "--out", tmp / "s"],
                                                  [tmp / "s" / "d.h5"]),
        "reconstruct replacing the images' folder": (["reconstruct", rig, t / "left.png", t / "right.png", "--out",
                                                      t], [t / "left.png", t / "right.png"]),
        "one file for two outputs": (["modes", mesh, "--out", tmp / "m.h5", "--vtu", tmp / "m.h5"], []),
    }


CASES = ["project onto its modes file", "project by another spelling", "track into the neutral's folder",
         "track onto a take's image", "repair over its mesh", "repair over a hard link", "repair over a symbolic link",
         "deck over its mesh", "transfer over its take", "calibrate over the board", "recognize over its coordinates",
         "synthesize over its coordinates", "modes over its config", "statistics replacing the takes' folder",
         "reconstruct replacing the images' folder", "one file for two outputs"]


@pytest.mark.parametrize("case", CASES)
def test_no_command_writes_over_one_of_its_inputs(tmp_path, capsys, case):
    cases = _cases(tmp_path)
    (tmp_path / "c.yaml").write_text("{}\n")
    (tmp_path / "s" / "d.h5").parent.mkdir(exist_ok=True)
    (tmp_path / "s" / "d.h5").write_text("old")
    argv, kept = cases[case]
    before = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*"))
    code, line = run(capsys, *argv)
    assert code == 2 and ("is the input" in line or "input folder" in line or "holds the input" in line
                          or "is also --out" in line), line
    assert all(p.read_text() == "old" for p in kept)
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == before  # nothing new either


def test_a_new_file_beside_an_input_is_written(tmp_path, capsys):
    """Writing next to an input, even into its folder, harms nothing: only replacing one is refused."""
    calibration = tmp_path / "calibration"
    _old(calibration / "board.json")
    code, line = run(capsys, "face", "--nodes", 200, "--out", calibration / "face.ply")
    assert code == 0 and (calibration / "face.ply").stat().st_size > 0


@contextlib.contextmanager
def _mounted(folder, options):
    """A small tmpfs at `folder` (root only): a read-only or full file system, as a user's target may be."""
    folder.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True)
    if made.returncode:
        pytest.skip(f"cannot mount a tmpfs here ({made.stderr.decode().strip() or made.returncode})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


@pytest.mark.parametrize("options, reason", [("ro", "Read-only file system"), ("size=256k", "no space left")])
def test_a_target_that_cannot_be_written_is_refused_before_the_work(tmp_path, capsys, monkeypatch, options,
                                                                    reason):
    from facemodes.capture import face

    def never(*args, **kw):
        raise AssertionError("the work ran before the target was probed")

    monkeypatch.setattr(face, "face_mesh", never)
    with _mounted(tmp_path / "target", options) as target:
        code, line = run(capsys, "face", "--out", target / "sub" / "face.ply")
        assert code == 2 and str(target) in line and reason in line, line
        assert "tmp-" not in line  # the folder the user named, not a hidden temporary
        if options == "ro":
            assert not list(target.iterdir())
        else:
            assert not [p for p in target.rglob("*") if p.is_file()]


def test_a_writer_that_fails_names_the_file_asked_for_not_its_temporary(tmp_path):
    path = tmp_path / "modes.h5"
    with pytest.raises(OSError) as caught, atomic.replacing(path) as tmp:
        raise OSError(f"Unable to create file (unable to open file: name = '{tmp}', errno = 28)")
    assert str(path) in str(caught.value) and "tmp-" not in str(caught.value)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- the phantom session is one set

SMALL = dict(seed=4, actors=1, image_size=(320, 256), n_boards=3, chessboard=False, face_model="procedural")


def _files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def test_a_phantom_never_replaces_a_folder_of_the_users_files(tmp_path, capsys):
    real = tmp_path / "session"
    _old(real / "calibration" / "left" / "01.png", real / "calibration" / "board.json")
    code, line = run(capsys, "phantom", "--out", real, "--size", "320x256", "--face", "procedural")
    assert code == 2 and "not replacing it" in line and str(real) in line, line
    assert _files(real) == ["calibration/board.json", "calibration/left/01.png"]
    assert (real / "calibration" / "board.json").read_text() == "old"


def test_a_second_phantom_in_the_same_folder_replaces_the_first_whole(tmp_path):
    from facemodes.capture import phantom

    out = tmp_path / "session"
    phantom.write_dataset(out, takes=1, expression_names=("smile", "sad"), **SMALL)
    first = _files(out)
    phantom.write_dataset(out, takes=1, expression_names=("smile",), **SMALL)
    second = _files(out)
    assert any("sad" in f for f in first) and not any("sad" in f for f in second)
    atomic.check_set(out, [f for f in second if f != atomic.MANIFEST])  # every file from the second run


def test_a_phantom_killed_half_way_leaves_the_folder_as_it_was(tmp_path, monkeypatch):
    from facemodes.capture import phantom

    out = tmp_path / "session"
    phantom.write_dataset(out, takes=1, expression_names=("smile",), **SMALL)
    before = {f: (out / f).read_bytes() for f in _files(out)}

    def killed(*args, **kw):  # the boards are written, then the actor's images fail
        raise KeyboardInterrupt

    monkeypatch.setattr(phantom, "_write_procedural_actor", killed)
    with pytest.raises(KeyboardInterrupt):
        phantom.write_dataset(out, takes=1, expression_names=("smile",), **{**SMALL, "seed": 3})
    assert {f: (out / f).read_bytes() for f in _files(out)} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["session"]  # no temporary left beside it
    with pytest.raises(KeyboardInterrupt):
        phantom.write_dataset(tmp_path / "new", takes=1, expression_names=("smile",), **SMALL)
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------- animations: one set; recognition that can score


@pytest.fixture
def coded(tmp_path):
    """A modes file and a coordinates file of three expressions, two takes each, on it."""
    from facemodes.capture import face
    from facemodes.fem import modal_basis as fem
    from facemodes.io.coordinates import Projection, write_coordinates
    from facemodes.io.modes import write_modes

    v, f = face.face_mesh(300, face.actor_shape(1))
    basis_file = tmp_path / "modes.h5"
    write_modes(basis_file, fem.modal_basis(v, f, n_modes=6))
    k = 6
    rng = np.random.default_rng(0)
    takes = [f"{e}/take{t}" for e in ("smile", "frown", "jaw") for t in (1, 2)]
    centres = {e: rng.normal(size=k) for e in ("smile", "frown", "jaw")}
    c = np.array([centres[t.split("/")[0]] + 0.05 * rng.normal(size=k) for t in takes])
    p = Projection(coordinates=c, residual=np.zeros(len(c)), valid_fraction=np.ones(len(c)),
                   condition=np.ones(len(c)), method="projection")
    write_coordinates(tmp_path / "coordinates.h5", p, takes)
    return basis_file, tmp_path / "coordinates.h5", p, takes


def test_animations_appear_together_or_not_at_all(tmp_path, coded, monkeypatch):
    from facemodes.report import avatar

    modes, coordinates, _, _ = coded
    real = avatar.write_animation
    calls = []

    def cancelled_after_two(*args, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C or SIGTERM half-way through the takes
        return real(*args, **kw)

    monkeypatch.setattr(avatar, "write_animation", cancelled_after_two)
    out = tmp_path / "animations"
    with pytest.raises(KeyboardInterrupt):
        avatar.animation_files(modes, coordinates, out, frames=2)
    assert not out.exists() or not list(out.iterdir())
    monkeypatch.setattr(avatar, "write_animation", real)
    done = avatar.animation_files(modes, coordinates, out, only=["smile/take1", "jaw/take2"], frames=2)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f"{n}.{kind}" for n in ("smile_take1", "jaw_take2") for kind in ("xdmf", "h5", "gif"))
    assert [name for name, *_ in done] == ["smile/take1", "jaw/take2"]


def test_recognition_refuses_an_expression_with_a_single_take(tmp_path, coded, capsys):
    from facemodes.io.coordinates import write_coordinates

    _, coordinates, p, takes = coded
    code, line = run(capsys, "recognize", coordinates)
    assert code == 0
    keep = [i for i, t in enumerate(takes) if t != "jaw/take2"]
    p.coordinates, p.residual = p.coordinates[keep], p.residual[keep]
    p.valid_fraction, p.condition = p.valid_fraction[keep], p.condition[keep]
    write_coordinates(tmp_path / "one_jaw.h5", p, [takes[i] for i in keep])
    code, line = run(capsys, "recognize", tmp_path / "one_jaw.h5")
    assert code == 2 and "one only of jaw" in line and "one_jaw.h5" in line, line


def test_the_output_check_runs_in_every_command_that_writes():
    """Every subcommand's option that names a file or folder it writes is marked as an output (so checked and
    probed); an unmarked --out would slip past the check."""
    from facemodes.cli import parser

    sub = next(a for a in parser()._actions if a.dest == "command")
    for name, command in sub.choices.items():
        marked = {flag for _, flag, *_ in command.get_default("outputs_table")}
        for action in command._actions:
            if any(f in ("--out", "--figure", "--vtu", "--shapes", "--frequencies") for f in action.option_strings):
                assert set(action.option_strings) & marked, f"{name} {action.option_strings}"


def test_a_file_size_limit_under_the_probe_is_named(tmp_path):
    import resource

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (10_000, 10_000))

    run = subprocess.run([sys.executable, "-m", "facemodes.cli", "face", "--out", str(tmp_path / "f.ply")],
                         capture_output=True, text=True, preexec_fn=limited, timeout=120)
    assert run.returncode == 2 and "ulimit -f" in run.stderr and run.stderr.count("\n") == 1, run.stderr
    assert list(tmp_path.iterdir()) == []


def test_info_on_json_nested_too_deep_is_one_line(tmp_path, capsys):
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    code, line = run(capsys, "info", tmp_path / "deep.json")
    assert code == 2 and "deep.json: not readable JSON (nested too deep" in line


# ---------------------------------------------------------------- found by replaying the classes on new variants


def test_a_users_file_in_an_earlier_set_keeps_the_set_from_being_replaced(tmp_path):
    folder = tmp_path / "stats"
    with atomic.replacing_dir(folder) as tmp:
        (tmp / "statistics.h5").write_text("first")
    (folder / ".notes").write_text("mine")  # hidden, and not in the set's manifest
    (folder / "old").mkdir()
    (folder / "old" / "statistics.h5").write_text("mine too")
    with pytest.raises(FileExistsError, match=r"stats: holds other files \(.notes, old/statistics.h5\)"):
        with atomic.replacing_dir(folder) as tmp:
            (tmp / "statistics.h5").write_text("second")
    assert (folder / ".notes").read_text() == "mine" and (folder / "statistics.h5").read_text() == "first"


def test_a_folder_without_a_manifest_is_the_users_even_with_a_sets_names(tmp_path, capsys):
    mine = tmp_path / "mine"
    _old(mine / "statistics.csv")  # the user's own table, named as facemodes names its own
    code, line = run(capsys, "statistics", tmp_path / "modes.h5", tmp_path / "d.h5", "--out", mine)
    assert code == 2 and "holds other files (statistics.csv)" in line, line
    assert (mine / "statistics.csv").read_text() == "old"


def test_a_phantom_session_with_a_users_file_added_is_not_replaced(tmp_path):
    from facemodes.capture import phantom

    out = tmp_path / "session"
    phantom.write_dataset(out, takes=1, expression_names=("smile",), **SMALL)
    (out / "actors" / "actor1" / "smile" / "take1" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="notes.txt"):
        phantom.write_dataset(out, takes=1, expression_names=("smile",), **SMALL)
    assert (out / "actors" / "actor1" / "smile" / "take1" / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("given", ["report", "view"])
def test_the_files_repair_writes_beside_its_output_are_checked_against_its_inputs_too(tmp_path, capsys, given):
    mesh, config = tmp_path / "n.vtu", tmp_path / "x.repair.json"
    _old(mesh)
    config.write_text("{}\n")  # a configuration, named like the report repair writes beside x.ply
    argv = (["repair", tmp_path / "in.ply", "--out", tmp_path / "x.ply", "--config", config] if given == "report"
            else ["repair", mesh, "--out", tmp_path / "n.ply"])
    code, line = run(capsys, *argv)
    assert code == 2 and "is the input" in line, line
    assert mesh.read_text() == "old" and config.read_text() == "{}\n"


def test_animate_replaces_earlier_animations_but_no_other_file(tmp_path, coded):
    from facemodes.report import avatar

    modes, coordinates, _, _ = coded
    out = tmp_path / "mine"
    _old(out / "smile_take1.gif")
    with pytest.raises(FileExistsError, match="smile_take1.gif: exists and is not part of an earlier animation"):
        avatar.animation_files(modes, coordinates, out, only=["smile/take1"], frames=2)
    assert (out / "smile_take1.gif").read_text() == "old"
    fresh = tmp_path / "fresh"
    for _ in range(2):  # written, then replaced: its own earlier animation
        avatar.animation_files(modes, coordinates, fresh, only=["smile/take1"], frames=2)
    assert sorted(p.name for p in fresh.iterdir()) == ["smile_take1.gif", "smile_take1.h5", "smile_take1.xdmf"]


def test_ctrl_c_is_one_line_not_a_traceback(tmp_path, capsys, monkeypatch):
    from facemodes.capture import face

    def interrupted(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(face, "face_mesh", interrupted)
    assert main(["face", "--out", str(tmp_path / "f.ply")]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cancelled (Ctrl-C)" in err and "Traceback" not in err


def test_a_truncated_hdf5_file_is_named(tmp_path, capsys, coded):
    _, coordinates, _, _ = coded
    cut = tmp_path / "cut.h5"
    cut.write_bytes(coordinates.read_bytes()[:3000])
    for argv in (["info", cut], ["recognize", cut]):
        code, line = run(capsys, *argv)
        assert code == 2 and f"{cut}: not a readable HDF5 file" in line, line
