"""The modal basis of a face: scipy against CalculiX, the modes file, bad meshes, the command line."""

import shutil

import h5py
import meshio
import numpy as np
import pytest
import scipy.sparse as sp

from facemodes import config
from facemodes.capture import face
from facemodes.fem import modal_basis as fem
from facemodes.fem import shell_model
from facemodes.cli import main
from facemodes.io.mesh import MeshError, border_vertices, read_surface, structured_plate
from facemodes.io.modes import ModesFileError, read_modes, write_modes, write_vtu

CFG = config.load()
# The thin shell with its thicker upper face (package 0.2's default model): the solver comparisons and the
# upper-face rule are checked on it; the default model is now the thick one coding needs (docs/modal-basis.md).
THIN = config.validate({"thickness": {"default_mm": 1.0, "upper_mm": 3.0, "regions": []},
                        "modes": {"boundary": "clamped"}})


def mass_mac(a, b, M):
    """Modal assurance criterion in the translational mass product, (ka, kb)."""
    A, B = a.reshape(len(a), -1), b.reshape(len(b), -1)
    cross = A @ (M @ B.T)
    return cross**2 / np.outer(np.einsum("ij,ji->i", A, M @ A.T), np.einsum("ij,ji->i", B, M @ B.T))


@pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX ccx is not installed")
def test_scipy_and_calculix_s6_agree_on_a_face():
    vertices, faces = face.face_mesh(1500)
    thickness = shell_model.ShellModel.from_config(vertices, faces, THIN).thickness
    assert len(set(thickness)) == 2  # the thicker upper face is part of the comparison
    ours = fem.modal_basis(vertices, faces, thickness, n_modes=12)
    ccx = fem.calculix_modal_basis(vertices, faces, thickness, 14, "clamped", shell_model.Material(), "lumped",
                                   border_vertices(faces), element="S6", threads=1)
    mac = mass_mac(ours.shapes[:10], ccx.shapes, ours.mass_translational)
    pair = mac.argmax(axis=1)
    assert len(set(pair)) == 10
    assert mac[np.arange(10), pair].min() > 0.95
    error = ours.frequency_hz[:10] / ccx.frequency_hz[pair] - 1
    assert np.abs(error).max() < 0.02, error


def test_no_mode_of_the_face_is_a_spurious_rotation():
    # With rotary inertia, the drilling penalty and the rotations' inertia make modes of almost pure rotation high
    # in the spectrum; Kirchhoff's mass, the default, has none: every mode moves the skin, with the rotary energy
    # the plate modes' (h k)^2 / 12 at most.
    vertices, faces = face.face_mesh(1500)
    thickness = shell_model.ShellModel.from_config(vertices, faces, THIN).thickness
    kirchhoff = fem.modal_basis(vertices, faces, thickness, n_modes=150)
    assert kirchhoff.provenance["rotary_inertia"] is False
    assert fem.rotary_energy_share(kirchhoff).max() < 0.05
    mindlin = fem.modal_basis(vertices, faces, thickness, n_modes=150, rotary_inertia=True)
    spurious = np.flatnonzero(fem.rotary_energy_share(mindlin) > 0.5)
    assert len(spurious) > 10 and spurious[0] >= 100
    # Below the spurious band the two masses give the same plate modes, to the rotary inertia's small share.
    below = spurious[0]
    assert np.allclose(mindlin.frequency_hz[:below], kirchhoff.frequency_hz[:below], rtol=0.015)


def small_basis(n_modes=8):
    vertices, faces = face.face_mesh(400)
    thickness = shell_model.ShellModel.from_config(vertices, faces, CFG).thickness
    return fem.modal_basis(vertices, faces, thickness, n_modes=n_modes)


def test_modes_file_round_trips(tmp_path):
    basis = small_basis()
    path = tmp_path / "modes.h5"
    write_modes(path, basis, {"config_sha256": "abc"})
    back = read_modes(path)
    for name in ("vertices", "faces", "border", "thickness", "frequency_hz", "shapes", "rotations"):
        assert np.array_equal(getattr(back, name), getattr(basis, name)), name
    assert (back.mass_translational != basis.mass_translational).nnz == 0
    assert back.provenance["config_sha256"] == "abc"
    assert back.provenance["solver"] == "scipy"
    with h5py.File(path) as f:  # the paths other tools read
        n = len(basis.vertices)
        assert f["/modes/shapes"].shape == (8, n, 3)
        M = sp.csr_matrix((f["/mass/translational/data"][()], f["/mass/translational/indices"][()],
                           f["/mass/translational/indptr"][()]), shape=tuple(f["/mass/translational/shape"][()]))
        assert M.shape == (3 * n, 3 * n)
        # DOF order x0 y0 z0 x1 ...: every node's three translations carry the same lumped mass
        d = M.diagonal().reshape(n, 3)
        assert np.allclose(d, d[:, :1])
        assert np.isclose(d[:, 0].sum(), (shell_model.Material().rho_t_per_mm3 * basis.thickness
                                          * __import__("facemodes.io.mesh").io.mesh.face_areas(basis.vertices, basis.faces)).sum())
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary left behind
    # A second write of the same basis gives the same bytes (no timestamps in the file).
    write_modes(tmp_path / "again.h5", basis, {"config_sha256": "abc"})
    assert (tmp_path / "again.h5").read_bytes() == path.read_bytes()


def test_modes_vtu_has_one_point_field_per_mode(tmp_path):
    basis = small_basis(5)
    write_vtu(tmp_path / "modes.vtu", basis)
    mesh = meshio.read(tmp_path / "modes.vtu")
    assert sorted(mesh.point_data) == [f"mode_{i:03d}" for i in range(1, 6)]
    assert np.allclose(mesh.point_data["mode_003"], basis.shapes[2])


def test_an_unreadable_mesh_file_is_named(tmp_path):
    (tmp_path / "broken.vtu").write_text("<VTKFile> truncated")
    with pytest.raises(MeshError, match="broken.vtu.*cannot be read"):
        read_surface(tmp_path / "broken.vtu")


def test_reading_something_else_is_refused(tmp_path):
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(ModesFileError, match="other.h5.*not a facemodes modes file"):
        read_modes(tmp_path / "other.h5")
    with pytest.raises(ModesFileError, match="no such modes file"):
        read_modes(tmp_path / "absent.h5")


def write_mesh(path, vertices, faces):
    meshio.write(path, meshio.Mesh(vertices, [("triangle", faces)] if len(faces) else []))
    return path


@pytest.mark.parametrize(
    "name, make, message",
    [
        ("no_triangles.ply", lambda v, f: (v, f[:0]), "no triangles"),
        ("nan.vtu", lambda v, f: (np.where(np.arange(len(v))[:, None] == 3, np.nan, v), f), "NaN"),
        ("nonmanifold.vtu", lambda v, f: (np.vstack([v, [[5.0, 5.0, 9.0]]]),
                                          np.vstack([f, [[f[0, 1], f[0, 2], len(v)]]])), "non-manifold"),
        ("two_parts.vtu", lambda v, f: (np.vstack([v, v + [500.0, 0, 0]]), np.vstack([f, f + len(v)])),
         "2 separate components"),
    ],
)
def test_bad_meshes_get_a_clear_error_naming_the_file(tmp_path, name, make, message):
    v, f = structured_plate(10.0, 10.0, 3, 3)
    v, f = make(v, f)
    path = write_mesh(tmp_path / name, v, f)
    with pytest.raises(MeshError, match=f"{name}.*{message}"):
        read_surface(path)


def closed_box():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
                  [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return v * 10, f


def test_cli_refuses_a_closed_surface_for_a_clamped_border(tmp_path, capsys):
    path = write_mesh(tmp_path / "closed.vtu", *closed_box())
    assert main(["modes", str(path), "--out", str(tmp_path / "m.h5")]) == 2
    err = capsys.readouterr().err
    assert "closed.vtu" in err and "no border" in err
    assert not (tmp_path / "m.h5").exists()


def test_cli_builds_modes_of_a_mesh_file(tmp_path):
    assert main(["face", "--out", str(tmp_path / "face.ply"), "--nodes", "400", "--seed", "3"]) == 0
    cfg = tmp_path / "config.yaml"
    cfg.write_text("modes: {n_modes: 6}\nthickness: {default_mm: 1.0, upper_mm: null, regions: []}\n")
    out = tmp_path / "modes.h5"
    assert main(["modes", str(tmp_path / "face.ply"), "--out", str(out), "--config", str(cfg),
                 "--vtu", str(tmp_path / "modes.vtu")]) == 0
    basis = read_modes(out)
    vertices, _ = read_surface(tmp_path / "face.ply")
    assert np.allclose(basis.vertices, vertices)  # the input's vertex order is kept
    assert basis.n_modes == 6 and np.all(basis.thickness == 1.0)
    assert np.all(np.diff(basis.frequency_hz) >= 0) and basis.frequency_hz[0] > 0


def test_the_command_line_and_the_workflows_script_write_the_same_modes_file(tmp_path):
    """Both doors onto modes_file: `facemodes modes` and scripts/modes.py on one configuration and surface write
    the same modes file (shapes, frequencies, every attribute) and its VTU, softened along the same takes."""
    import h5py
    import yaml
    from doors import run_script

    from facemodes import config
    from facemodes.io.displacements import Displacements, write_displacements

    assert main(["face", "--out", str(tmp_path / "face.ply"), "--nodes", "400", "--seed", "3"]) == 0
    vertices, _ = read_surface(tmp_path / "face.ply")
    rng = np.random.default_rng(0)
    bump = np.exp(-((vertices - vertices[0]) ** 2).sum(axis=1) / 800.0)[:, None] * [0.0, 0.5, 1.0]
    write_displacements(tmp_path / "d.h5", Displacements(np.stack([bump, bump * rng.uniform(0.5, 1.5, 3)]),
                                                         np.ones((2, len(vertices)), bool), ["a/take1", "b/take1"]))
    settings = {"modes": {"n_modes": 6, "softening": 0.9, "softening_subspace_modes": 30}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(settings))
    assert main(["modes", str(tmp_path / "face.ply"), "--out", str(tmp_path / "cli.h5"), "--config",
                 str(tmp_path / "c.yaml"), "--vtu", str(tmp_path / "cli.vtu"), "--displacements",
                 str(tmp_path / "d.h5")]) == 0
    full = config.validate(settings)
    run_script("modes", config=settings, log=tmp_path / "modes.log",
               params={"modes": full["modes"], "material": full["material"], "thickness": full["thickness"]},
               input={"mesh": tmp_path / "face.ply", "displacements": tmp_path / "d.h5"},
               output={"modes": tmp_path / "script.h5", "vtu": tmp_path / "script.vtu"})
    with h5py.File(tmp_path / "cli.h5") as a, h5py.File(tmp_path / "script.h5") as b:
        ignore = {"wall_time_s"}
        assert {k: str(v) for k, v in a.attrs.items() if k not in ignore} == \
               {k: str(v) for k, v in b.attrs.items() if k not in ignore}
        names = []
        a.visit(names.append)
        for name in names:
            if isinstance(a[name], h5py.Dataset):
                assert np.array_equal(a[name][()], b[name][()]), name
    assert read_modes(tmp_path / "cli.h5").provenance["softening"] == 0.9
    assert (tmp_path / "script.vtu").stat().st_size > 1000 and (tmp_path / "cli.vtu").stat().st_size > 1000


def test_cli_refuses_a_config_typo_naming_the_key(tmp_path, capsys):
    cfg = tmp_path / "config.yaml"
    cfg.write_text("modes: {n_modes: -3}\n")
    assert main(["modes", "whatever.ply", "--out", str(tmp_path / "m.h5"), "--config", str(cfg)]) == 2
    assert "modes.n_modes" in capsys.readouterr().err


def test_upper_face_is_thicker_above_the_nose_tip():
    vertices, faces = face.face_mesh(2000)
    thickness = shell_model.ShellModel.from_config(vertices, faces, THIN).thickness
    y = vertices[faces].mean(axis=1)[:, 1]
    nose_y = vertices[np.argmax(vertices[:, 2]), 1]
    assert np.all(thickness[y > nose_y + 5.0] == THIN["thickness"]["upper_mm"])
    assert np.all(thickness[y < nose_y + 5.0] == THIN["thickness"]["default_mm"])


def test_the_command_line_and_the_workflows_script_write_the_same_deck(tmp_path):
    """Both doors onto deck_file: `facemodes deck` and scripts/calculix_deck.py write the same CalculiX deck."""
    from doors import run_script

    assert main(["face", "--out", str(tmp_path / "face.ply"), "--nodes", "300", "--seed", "2"]) == 0
    settings = {"modes": {"n_modes": 7}}
    (tmp_path / "c.yaml").write_text("modes: {n_modes: 7}\n")
    assert main(["deck", str(tmp_path / "face.ply"), "--out", str(tmp_path / "cli.inp"), "--config",
                 str(tmp_path / "c.yaml")]) == 0
    run_script("calculix_deck", config=settings, log=tmp_path / "deck.log", input={"mesh": tmp_path / "face.ply"},
               output={"deck": tmp_path / "script.inp"})
    deck = (tmp_path / "cli.inp").read_text()
    assert deck == (tmp_path / "script.inp").read_text() and "*FREQUENCY\n7\n" in deck  # modes.n_modes asked
