"""Each file-format promise the docs make, checked on the written file."""

import xml.etree.ElementTree as ET

import meshio
import numpy as np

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
