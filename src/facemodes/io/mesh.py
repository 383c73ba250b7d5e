"""Triangle surfaces: reading, checking and the topology the shell model needs.

Every mesh enters the package through :func:`read_surface`, so every stage refuses the same bad meshes with the
same messages. Units are millimetres throughout.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .format import Description, Format


class MeshError(ValueError):
    """A surface that the shell model cannot use; the message names the file and the problem."""


def read_mesh(path: str | os.PathLike):
    """The meshio.Mesh of any file meshio reads, its point data and all; MeshError naming the file otherwise."""
    import meshio

    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: no such file")
    try:
        return meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many types, and some readers call sys.exit
        raise MeshError(f"{path}: cannot be read as a mesh ({exc})") from exc


def read_triangles(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read any triangle mesh meshio reads, unchecked (a measured mesh may have islands and holes): vertices
    (n, 3) float64 mm, faces (m, 3) int64."""
    mesh = read_mesh(path)
    faces = [block.data for block in mesh.cells if block.type == "triangle"]
    faces = np.concatenate(faces).astype(np.int64) if faces else np.zeros((0, 3), np.int64)
    vertices = np.asarray(mesh.points, dtype=np.float64)
    if vertices.ndim == 2 and vertices.shape[1] == 2:
        vertices = np.column_stack([vertices, np.zeros(len(vertices))])
    declared, _ = declared_size(path)
    if declared is not None and declared > len(vertices):  # a reader that stops where the data does says nothing
        raise MeshError(f"{path}: its header declares {declared} nodes but it holds {len(vertices)} (cut short or "
                        "damaged)")
    return vertices, faces


def read_surface(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle surface with meshio and check it for the shell model: vertices (n, 3) float64 mm, faces
    (m, 3) int64."""
    vertices, faces = read_triangles(path)
    check_surface(vertices, faces, name=str(path))
    return vertices, faces


def read_face_surface(path: str | os.PathLike, need_border: bool = True,
                      max_nodes: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A surface to build the face's shell model on: no more than `max_nodes` nodes (MAX_SHELL_NODES; from the
    file's header first, where it has one, before its data is read), :func:`read_surface`'s checks, a border when
    the model holds one (clamped or pinned), and a face's size in mm."""
    max_nodes = MAX_SHELL_NODES if max_nodes is None else max_nodes
    if Path(path).is_file():
        check_shell_size(path, *declared_size(path), max_nodes=max_nodes, declared=True)
    vertices, faces = read_triangles(path)
    check_shell_size(path, len(vertices), len(faces), max_nodes=max_nodes)
    check_surface(vertices, faces, name=str(path), need_border=need_border)
    check_face_size(vertices, name=str(path))
    return vertices, faces


# The shell model's memory grows with its nodes (docs/benchmarks.md): a surface with more nodes than facemodes repair
# makes (the schema's repair.target_nodes maximum) is refused before a model is built on it.
MAX_SHELL_NODES = 200_000


def check_shell_size(name, nodes: int | None, triangles: int | None = None, max_nodes: int = MAX_SHELL_NODES,
                     declared: bool = False) -> None:
    """Raise :class:`MeshError` when a surface is too large to build a shell model on: more than `max_nodes`
    nodes, or (where only its triangles are known, as in an STL file's header) more than twice as many triangles,
    as a surface has about two per node. `declared`: the counts are the file header's."""
    if nodes is not None and nodes > max_nodes:
        size = f"{nodes} nodes"
    elif triangles is not None and triangles > 2 * max_nodes:
        size = f"{triangles} triangles"
    else:
        return
    raise MeshError(f"{name}: {size}{' (its header says)' if declared else ''}, over the {max_nodes} nodes a shell "
                    f"model is built on (its memory grows with the nodes): remesh it smaller with facemodes repair "
                    f"--nodes N (N at most {max_nodes})")


def declared_size(path) -> tuple[int | None, int | None]:
    """The node and triangle (cell) counts a mesh file's header declares, read without its data (PLY, VTU,
    legacy VTK, OFF; binary STL its triangles only); None for what the format or the file does not say."""
    import re
    import struct

    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(1 << 16)
        size = path.stat().st_size
    except OSError:
        return None, None
    count = lambda pattern: sum(int(n) for n in re.findall(pattern, head, re.M)) \
        if re.search(pattern, head, re.M) else None
    suffix = path.suffix.lower()
    if head.startswith(b"ply"):
        return count(rb"^element vertex (\d+)"), count(rb"^element face (\d+)")
    if suffix == ".vtu":
        return count(rb'NumberOfPoints="(\d+)"'), count(rb'NumberOfCells="(\d+)"')
    if suffix == ".vtk":
        return count(rb"^POINTS (\d+)"), count(rb"^CELLS (\d+)")
    if suffix == ".off":
        words = re.sub(rb"#[^\n]*", b"", head).split()
        if len(words) >= 3 and words[0].endswith(b"OFF") and words[1].isdigit() and words[2].isdigit():
            return int(words[1]), int(words[2])
    if suffix == ".stl" and len(head) >= 84:
        triangles = struct.unpack("<I", head[80:84])[0]
        if 84 + 50 * triangles == size:  # binary (an ASCII STL, "solid ...", has no count)
            return None, triangles
    return None, None


def write_surface(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, point_data=None) -> None:
    """Write a triangle surface atomically (temporary name in the same folder, then rename)."""
    import meshio

    from .atomic import replacing

    path = Path(path)
    suffix = "".join(path.suffixes[-2:]) if "".join(path.suffixes[-2:]) in meshio.extension_to_filetypes \
        else path.suffix
    if suffix.lower() not in meshio.extension_to_filetypes:
        raise MeshError(f"{path}: meshio writes no {suffix or 'extension-less'} file; name it .ply, .obj, .stl or "
                        f".vtu")
    with replacing(path) as tmp:
        try:
            meshio.write(tmp, meshio.Mesh(vertices, [("triangle", np.asarray(faces, np.int32))],
                                          point_data=point_data or {}))
            if suffix.lower() == ".ply":
                _drop_write_time(tmp)
        except OSError as exc:  # the disk's or the process's limits: an OSError still, naming the file asked for
            error = OSError(f"{path}: cannot be written ({_write_failure(exc)})")
            error.errno = exc.errno
            raise error from None
        except (Exception, SystemExit) as exc:  # meshio raises many types; name the file asked for, not the temporary
            raise MeshError(f"{path}: cannot be written ({' '.join(str(exc).replace(str(tmp), str(path)).split())})") from exc


def _write_failure(exc: OSError) -> str:
    import errno

    if exc.errno == errno.EFBIG:  # Python ignores SIGXFSZ, so a write past `ulimit -f` fails with EFBIG
        return "file too large: over the file size limit (ulimit -f) or the file system's largest file"
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "no space left on the disk or in the quota"
    return exc.strerror or str(exc)


def _drop_write_time(ply_path: Path) -> None:
    """meshio's PLY header carries the time of writing ("comment Created by meshio v5.3.5, 2026-...T..."): drop
    the time, so that the same surface gives the same bytes (run-to-run comparisons, set manifests)."""
    import re

    data = ply_path.read_bytes()
    end = data.find(b"end_header")
    if end < 0:
        return
    header = re.sub(rb"(comment Created by meshio[^,\n]*), [0-9T:.\-]+", rb"\1", data[:end])
    ply_path.write_bytes(header + data[end:])


def edges_of(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (e, 2) sorted per row, and how many faces use each."""
    all_edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    edges, counts = np.unique(all_edges, axis=0, return_counts=True)
    return edges, counts


def border_loops(faces: np.ndarray) -> list[np.ndarray]:
    """The border (edges of one triangle) as closed loops of vertex indices, longest first. Each loop runs the way
    most of its edges' triangles run (so a hole's loop is oriented against its fill's triangles), and a vertex where
    loops touch (a pinch) is walked through once per loop: every border edge is in exactly one loop."""
    faces = np.asarray(faces, np.int64)
    edges, counts = edges_of(faces)
    border = edges[counts == 1].tolist()
    forward = set(map(tuple, faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).tolist()))
    at: dict[int, list[int]] = {}
    for i, (a, b) in enumerate(border):
        at.setdefault(a, []).append(i)
        at.setdefault(b, []).append(i)
    used = np.zeros(len(border), bool)
    loops = []
    for first in range(len(border)):
        if used[first]:
            continue
        used[first] = True
        start, cur = border[first]
        loop = [start]
        while cur != start:
            loop.append(cur)
            nxt = next((i for i in at[cur] if not used[i]), None)
            if nxt is None:  # an open chain (a non-manifold border): ends here
                break
            used[nxt] = True
            a, b = border[nxt]
            cur = b if a == cur else a
        along = sum((loop[i], loop[(i + 1) % len(loop)]) in forward for i in range(len(loop)))
        loops.append(np.array(loop if 2 * along >= len(loop) else loop[::-1], dtype=np.int64))
    return sorted(loops, key=len, reverse=True)


def border_vertices(faces: np.ndarray) -> np.ndarray:
    """Sorted indices of all vertices on any border loop."""
    edges, counts = edges_of(faces)
    return np.unique(edges[counts == 1])


def n_components(n_vertices: int, faces: np.ndarray) -> int:
    """Connected components of the vertex graph spanned by the faces."""
    from scipy.sparse.csgraph import connected_components

    e = faces[:, [0, 1, 1, 2]].reshape(-1, 2)
    graph = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    return connected_components(graph, directed=False)[0]


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (n, 3); zero at a vertex no triangle uses."""
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    out = np.zeros_like(vertices, dtype=float)
    for k in range(3):
        np.add.at(out, faces[:, k], n)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), np.finfo(float).tiny)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    p = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def min_angles_deg(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Smallest interior angle of every triangle, degrees."""
    p = vertices[faces]
    angles = []
    for i in range(3):
        a = p[:, (i + 1) % 3] - p[:, i]
        b = p[:, (i + 2) % 3] - p[:, i]
        lengths = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        # A zero-length edge (two corners at one point) is a 0 degree angle, not NaN.
        cos = np.where(lengths > 0, np.einsum("ij,ij->i", a, b) / np.where(lengths > 0, lengths, 1.0), 1.0)
        angles.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.min(angles, axis=0)


# A triangle with a smaller angle is degenerate for the shell: its stiffness in one direction all but vanishes, a
# mechanism at 0 Hz that leads the modal basis (a 0 degree triangle beside a filled mouth did that to a face).
MIN_ANGLE_DEG = 1.0


def check_surface(vertices: np.ndarray, faces: np.ndarray, name: str = "mesh", need_border: bool = False) -> None:
    """Raise :class:`MeshError` naming `name` and the first problem found; silent when the surface is usable."""
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise MeshError(f"{name}: vertices must be an (n, 3) array, got shape {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise MeshError(f"{name}: no triangles (the shell model needs a triangle surface)")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise MeshError(f"{name}: {bad.sum()} vertices have NaN or infinite coordinates (first: vertex {np.flatnonzero(bad)[0]})")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"{name}: faces refer to vertices outside 0..{len(vertices) - 1}")
    unused = np.setdiff1d(np.arange(len(vertices)), faces)
    if len(unused):
        raise MeshError(f"{name}: {len(unused)} vertices belong to no triangle (first: vertex {unused[0]})")
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    area = face_areas(vertices, faces)
    degenerate = repeated | (area <= 1e-12 * max(np.ptp(vertices, axis=0).max(), 1.0) ** 2)
    if degenerate.any():
        raise MeshError(f"{name}: {degenerate.sum()} degenerate triangles of zero area (first: face {np.flatnonzero(degenerate)[0]})")
    angles = min_angles_deg(vertices, faces)
    sliver = angles < MIN_ANGLE_DEG
    if sliver.any():
        first = np.flatnonzero(sliver)[0]
        raise MeshError(f"{name}: {sliver.sum()} degenerate triangles with an angle under {MIN_ANGLE_DEG:g} degree "
                        f"(first: face {first}, {angles[first]:.2g} deg, vertices {faces[first].tolist()}); the shell "
                        "would have a 0 Hz mechanism there (facemodes repair remeshes a surface)")
    edges, counts = edges_of(faces)
    if (counts > 2).any():
        a, b = edges[counts > 2][0]
        raise MeshError(f"{name}: {np.sum(counts > 2)} non-manifold edges shared by more than two triangles (first: {a}-{b})")
    components = n_components(len(vertices), faces)
    if components > 1:
        raise MeshError(f"{name}: {components} separate components; the shell model needs one connected surface")
    if need_border and not (counts == 1).any():
        raise MeshError(f"{name}: no border (a closed surface); a clamped or pinned border needs one")


FACE_EXTENT_MM = (20.0, 2000.0)  # a face is 100-300 mm across; outside this a mesh is in other units, or no face


def check_face_size(vertices: np.ndarray, name: str = "mesh") -> None:
    """Raise :class:`MeshError` when the surface's largest extent is no face's in millimetres (a mesh in metres
    is 0.1-0.3 across, and its modes come out a thousand times too high, with no other sign)."""
    finite = np.asarray(vertices, float)
    finite = finite[np.isfinite(finite).all(axis=1)]
    extent = float(np.ptp(finite, axis=0).max()) if len(finite) else 0.0
    low, high = FACE_EXTENT_MM
    if extent < low:
        hint = " (in metres? scale it by 1000)" if extent < 1.0 else " (in centimetres? scale it by 10)"
        raise MeshError(f"{name}: {extent:.3g} across, but a face is 100-300 mm and facemodes works in mm{hint}")
    if extent > high:
        raise MeshError(f"{name}: {extent:.3g} across, but a face is 100-300 mm and facemodes works in mm (in "
                        f"micrometres or another unit? scale it to mm)")


def structured_plate(a_mm: float, b_mm: float, nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """A flat a x b rectangle in the z = 0 plane, nx x ny cells each cut into two triangles (alternating diagonals)."""
    x, y = np.meshgrid(np.linspace(0, a_mm, nx + 1), np.linspace(0, b_mm, ny + 1), indexing="xy")
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    idx = np.arange((nx + 1) * (ny + 1)).reshape(ny + 1, nx + 1)
    v00, v10, v01, v11 = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    flip = ((np.arange(ny)[:, None] + np.arange(nx)[None, :]) % 2).astype(bool)
    t1 = np.where(flip[..., None], np.stack([v00, v10, v11], -1), np.stack([v00, v10, v01], -1))
    t2 = np.where(flip[..., None], np.stack([v00, v11, v01], -1), np.stack([v10, v11, v01], -1))
    faces = np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)])
    return vertices, faces.astype(np.int64)


def _closest_on_triangles(p, a, b, c):
    """Closest points on triangles (a, b, c) to points p, all (n, 3): barycentric weights (n, 3) (Ericson,
    Real-Time Collision Detection, 5.1.5, vectorised over the Voronoi regions of the triangle)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        w = np.column_stack([va / denom, vb / denom, vc / denom])  # inside the face
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    regions = [  # (condition, weights), later ones win; the face interior is the default
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.column_stack([1 - t_ab, t_ab, 0 * t_ab])),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.column_stack([1 - t_ac, 0 * t_ac, t_ac])),
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), np.column_stack([0 * t_bc, 1 - t_bc, t_bc])),
        ((d1 <= 0) & (d2 <= 0), np.tile([1.0, 0, 0], (len(p), 1))),
        ((d3 >= 0) & (d4 <= d3), np.tile([0, 1.0, 0], (len(p), 1))),
        ((d6 >= 0) & (d5 <= d6), np.tile([0, 0, 1.0], (len(p), 1))),
    ]
    for cond, weights in regions:
        w[cond] = weights[cond]
    return w


def closest_points(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, candidates: int = 16):
    """For each point, the closest point on the surface: (face index (n,), barycentric weights (n, 3), distance
    (n,) mm). Candidate faces are the `candidates` nearest by centroid, which is exact on meshes whose faces are
    of similar size (as measured and remeshed faces are)."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, float)
    centroids = vertices[faces].mean(axis=1)
    k = min(candidates, len(faces))
    _, near = cKDTree(centroids).query(points, k=k)
    near = near.reshape(len(points), k)
    best_d = np.full(len(points), np.inf)
    best_f = np.zeros(len(points), np.int64)
    best_w = np.zeros((len(points), 3))
    for j in range(k):
        f = faces[near[:, j]]
        w = _closest_on_triangles(points, vertices[f[:, 0]], vertices[f[:, 1]], vertices[f[:, 2]])
        q = np.einsum("ij,ijk->ik", w, vertices[f])
        d = np.linalg.norm(points - q, axis=1)
        better = d < best_d
        best_d[better], best_f[better], best_w[better] = d[better], near[better, j], w[better]
    return best_f, best_w, best_d


# ---------------------------------------------------------------- what `facemodes info` says of them


def point_data_names(path) -> set[str]:
    """The names of a mesh file's point data: what tells its formats apart (facemodes.io.registry)."""
    path = Path(path)
    stat = path.stat()
    return _point_data_names(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=8)
def _point_data_names(path: str, mtime_ns: int, size: int) -> frozenset:
    # Cached by the file's time and size: each format of a suffix asks in turn, the file is read once.
    return frozenset(read_mesh(path).point_data)


def _describe_surface(path) -> Description:
    mesh = read_mesh(path)
    triangles = sum(len(c.data) for c in mesh.cells if c.type == "triangle")
    summary = [f"{len(mesh.points)} nodes, {triangles} triangles (mm)"]
    if mesh.point_data:
        summary.append(f"point data: {', '.join(sorted(mesh.point_data))}")
    return summary, {}


# Any surface: a measured neutral (DIR/neutral.ply), a textured avatar OBJ, a user's mesh.
FORMATS = (Format("surface-mesh", "surface mesh", _describe_surface, suffixes=(".ply", ".vtu", ".vtk", ".obj",
                                                                               ".stl", ".off"), fallback=True),)
