"""The avatar's expression surfaces, avatar/EXPRESSION.ply (PLY): the FE surface moved by the expression, with its
displacement as three vertex properties; and EXPRESSION.vtu (VTK XML), the neutral FE surface with the displacement as
one vector, which ParaView and VTK see (their PLY readers drop custom properties); layout in docs/avatar-files.md."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .format import Description, Format
from .mesh import point_data_names, read_mesh, write_surface

DISPLACEMENT = tuple(f"displacement_{axis}" for axis in "xyz")


def write_avatar_ply(path, vertices, faces, displacement) -> None:
    """The expression surface (vertices + displacement) as PLY, its displacement as three vertex properties
    displacement_x, _y, _z (mm): PLY has no vector properties, and meshio's writer skips (n, 3) point data."""
    displacement = np.asarray(displacement, float)
    write_surface(path, np.asarray(vertices, float) + displacement, faces,
                  point_data={name: displacement[:, i] for i, name in enumerate(DISPLACEMENT)})


def write_avatar_vtu(path, vertices, faces, displacement) -> None:
    """The FE surface (the neutral) as VTU with the expression's displacement as one (n, 3) point data vector, mm:
    ParaView's Warp By Vector shows the expression, and `facemodes project` reads it as a take."""
    write_surface(path, np.asarray(vertices, float), faces, point_data={"displacement": np.asarray(displacement, float)})


def read_avatar_ply(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(expression vertices, faces, displacement) of a PLY that write_avatar_ply wrote."""
    mesh = read_mesh(path)
    try:
        d = np.column_stack([mesh.point_data[name] for name in DISPLACEMENT])
    except KeyError as exc:
        raise ValueError(f"{path}: no displacement_x, _y, _z vertex properties") from exc
    return np.asarray(mesh.points, float), mesh.get_cells_type("triangle"), d


# ---------------------------------------------------------------- what `facemodes info` says of them


def _is_avatar_ply(path) -> bool:
    return set(DISPLACEMENT) <= point_data_names(path)


def _describe_avatar_ply(path) -> Description:
    points, faces, d = read_avatar_ply(path)
    return [f"{len(points)} nodes, {len(faces)} triangles (mm): the FE surface moved by the expression",
            f"displacement (vertex properties displacement_x, _y, _z) up to {np.linalg.norm(d, axis=1).max():.3g} mm"
            ], {}


def _is_avatar_folder(folder) -> bool:
    return any(_is_avatar_ply(p) for p in Path(folder).glob("*.ply"))


def _describe_avatar_folder(folder) -> Description:
    folder = Path(folder)
    names = sorted(p.stem for p in folder.glob("*.ply") if _is_avatar_ply(p))
    kinds = sorted({p.suffix for p in folder.iterdir() if p.stem in names})
    return [f"{len(names)} expressions ({', '.join(names)}), each as {', '.join(kinds)}; texture.png the neutral's "
            f"left image"], {}


# The folder facemodes.report.avatar.avatar_files writes: its texture, and per expression the files above.
FORMATS = (Format("avatar-ply", "avatar expression surface", _describe_avatar_ply, suffixes=(".ply",),
                  test=_is_avatar_ply),
           Format("avatar-folder", "avatar files", _describe_avatar_folder, marker="texture.png",
                  test=_is_avatar_folder))
