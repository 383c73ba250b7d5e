"""Synthesis for an avatar: coordinates to a full, hole-free expression surface on the actor's FE mesh, textured
from the actor's neutral image, and a short animation from neutral to the expression. Files: docs/avatar-files.md.

The avatar is built from the actor's semantic basis (coding.semantic_basis): its first E vectors span the actor's
E mean expressions, so E coordinates per expression rebuild the measured mean fields; the natural modes of the
shell alone hold only a small part of a face's motion (docs/coding-files.md)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..coding import projection as coding
from ..io.animation import write_animation_xdmf
from ..io.atomic import replacing
from ..io.displacements import take_expression
from ..io.avatar import write_avatar_ply, write_avatar_vtu
from ..io.glb import write_glb
from ..io.images import write_image
from ..io.obj import write_textured_obj


@dataclass
class Avatar:
    """An actor's expressions in its semantic basis: what the avatar files hold."""

    expressions: list[str]
    targets: np.ndarray  # (E, n, 3): the first E semantic modes, mm per unit coordinate (the morph targets)
    coordinates: np.ndarray  # (E, E): each expression's semantic coordinates, the mean over its takes
    n_takes: np.ndarray  # (E,)
    measured: np.ndarray  # (E, n, 3) mm: the measured mean fields (node by node over the takes that saw the node)
    error: np.ndarray  # (E,) |synthesised - measured|_M / |measured|_M
    max_error_mm: np.ndarray  # (E,) largest node distance between synthesised and measured
    take_residual: np.ndarray  # (takes,) each take's relative misfit with these E coordinates, mass norm
    take_coordinates: np.ndarray  # (takes, E) each take's semantic coordinates
    takes: list[str]  # the takes' names, expression/take

    @property
    def n_coordinates(self) -> int:
        return len(self.targets)

    @property
    def displacement(self) -> np.ndarray:
        """The synthesised expression fields (E, n, 3), mm."""
        return coding.synthesize(self.targets, self.coordinates)


def semantic_targets(expressions, principal, semantic_shapes, M) -> np.ndarray:
    """The avatar's morph targets: the first E semantic modes (E expressions), (E, n, 3) mm per unit coordinate,
    refused unless the e-th spans the e-th mean expression `principal[e]` with the ones before it."""
    E = len(expressions)
    targets = np.asarray(semantic_shapes[:E], float)
    principal = np.asarray(principal, float)
    # The first E semantic modes span the means unless Gram-Schmidt dropped one (a mean that the others make up):
    # then the i-th target is no longer the i-th expression's, and the names would lie.
    for e in range(E):  # the e-th mean lies in the span of the first e + 1 modes, not of the first e
        before = coding.project(targets[:e], M, principal[e]).residual[0] if e else 1.0
        if before < 1e-7 or coding.project(targets[: e + 1], M, principal[e]).residual[0] > 1e-6:
            raise ValueError(f"the semantic basis does not start with the mean expressions (expression "
                             f"{expressions[e]} is not in its first {e + 1} modes: it depends on the others)")
    return targets


def semantic_avatar(expressions, principal, semantic_shapes, M, displacement, valid, takes) -> Avatar:
    """Each expression's coordinates on the first E semantic modes (E expressions; semantic_targets): every take
    projected (least squares over its valid nodes), then averaged over the expression's takes; compared with the
    measured mean fields `principal` (E, n, 3). `takes` name the rows of `displacement` as `expression/take`."""
    E = len(expressions)
    principal = np.asarray(principal, float)
    targets = semantic_targets(expressions, principal, semantic_shapes, M)
    fit = coding.project(targets, M, displacement, valid)
    labels = [take_expression(t) for t in takes]
    missing = [e for e in expressions if e not in labels]
    if missing:
        raise ValueError(f"no take of expression(s) {', '.join(missing)} among the displacements")
    stats = coding.expression_statistics(fit.coordinates, labels)
    order = [stats.expressions.index(e) for e in expressions]
    coords, n_takes = stats.mean[order], stats.n_takes[order]
    synthesised = coding.synthesize(targets, coords)
    diff = (synthesised - principal).reshape(E, -1)
    flat = principal.reshape(E, -1)
    norm = np.sqrt(np.einsum("ij,ij->i", flat, (M @ flat.T).T))
    error = np.sqrt(np.einsum("ij,ij->i", diff, (M @ diff.T).T)) / np.maximum(norm, np.finfo(float).tiny)
    max_error = np.linalg.norm(synthesised - principal, axis=2).max(axis=1)
    return Avatar(list(expressions), targets, coords, n_takes, principal, error, max_error, fit.residual,
                  fit.coordinates, list(takes))


def gltf_extras(avatar: Avatar) -> dict:
    """What the .glb says about its expressions besides the weights (the viewer shows the captions)."""
    return {"n_coordinates": avatar.n_coordinates,
            "captions": {name: caption(avatar, e).replace("\n", ", ") for e, name in enumerate(avatar.expressions)},
            "error": {name: float(avatar.error[e]) for e, name in enumerate(avatar.expressions)},
            "max_error_mm": {name: float(avatar.max_error_mm[e]) for e, name in enumerate(avatar.expressions)},
            "n_takes": {name: int(avatar.n_takes[e]) for e, name in enumerate(avatar.expressions)}}


def caption(avatar: Avatar, e: int) -> str:
    """What a figure says under an expression: its coordinate count and its error against the measured mean."""
    name = avatar.expressions[e]
    takes = avatar.take_residual[[take_expression(t) == name for t in avatar.takes]]
    return (f"{name}: {avatar.n_coordinates} semantic coordinates\n"
            f"error {100 * avatar.error[e]:.1f} %, max {avatar.max_error_mm[e]:.2f} mm\n"
            f"its takes: {100 * np.median(takes):.1f} % median")


def texture_coordinates(vertices_left, K, dist, image_size) -> np.ndarray:
    """UV (n, 2) in [0, 1] of vertices (left camera frame, mm) in the left image: OBJ's v runs upward."""
    px = cv2.projectPoints(np.asarray(vertices_left, float).reshape(-1, 1, 3), np.zeros(3), np.zeros(3), np.asarray(K, float),
                           np.asarray(dist, float))[0].reshape(-1, 2)
    w, h = image_size
    return np.column_stack([(px[:, 0] + 0.5) / w, 1.0 - (px[:, 1] + 0.5) / h])


def write_texture(path, texture_image) -> None:
    """The avatar's texture: the neutral's left image (the FE mesh's texture coordinates point into it)."""
    write_image(path, texture_image)


def write_animation(folder, vertices, faces, displacement, frames: int = 12, name: str = "expression",
                    note: str = "") -> dict:
    """Neutral to expression in `frames` steps: an XDMF time series (ParaView; facemodes.io.animation) and a GIF
    preview (front view, coloured by displacement magnitude with a colour bar in mm, titled with the expression's
    name, how far along it is and `note`, e.g. the coordinates used).
    Returns the paths written."""
    from ..io.figure import pyplot

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    xdmf = folder / f"{name}.xdmf"
    heavy = write_animation_xdmf(xdmf, vertices, faces, displacement, frames)

    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    fig, draw = animation_figure(vertices, faces, displacement, frames, name, note)
    gif = folder / f"{name}.gif"
    with replacing(gif) as tmp_gif:
        FuncAnimation(fig, draw, frames=frames).save(tmp_gif, writer=PillowWriter(fps=6))
    plt.close(fig)
    return {"xdmf": xdmf, "h5": heavy, "gif": gif}


def animation_figure(vertices, faces, displacement, frames: int = 12, name: str = "expression", note: str = ""):
    """The GIF's figure, its last frame drawn, and draw(i), which draws its frame i of `frames` (write_animation
    saves them)."""
    from ..io.figure import pyplot
    from .figures import face_frame, front_to_back

    plt = pyplot()
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    steps = np.linspace(0.0, 1.0, frames)
    frame = face_frame(vertices)
    drawn = front_to_back(vertices, np.asarray(faces), frame)  # the nearest surface on top (the nose's sides)
    magnitude = np.linalg.norm(displacement, axis=1)
    vmax = max(magnitude.max(), 1e-9)
    # One frame for every picture, the neutral's and the expression's extent: autoscaling each would make the
    # face jump in size.
    ends = [(vertices + t * displacement - vertices.mean(axis=0)) @ frame[:2].T for t in (0.0, 1.0)]
    low, high = np.min([e.min(axis=0) for e in ends], axis=0), np.max([e.max(axis=0) for e in ends], axis=0)
    pad = 0.04 * (high - low)
    fig = plt.figure(figsize=(3.6, 4.6))
    ax = fig.add_axes([0.02, 0.14, 0.96, 0.72])
    # Its own axes, drawn once: draw() clears the face's axes every frame, and the scale is the same in all.
    bar = fig.colorbar(ScalarMappable(Normalize(0, vmax), "magma"), cax=fig.add_axes([0.15, 0.08, 0.7, 0.025]),
                       orientation="horizontal")
    bar.set_label("displacement magnitude (mm)", fontsize=8)
    bar.ax.tick_params(labelsize=7)

    def draw(i):
        ax.clear()
        ax.set_axis_off()
        xy = (vertices + steps[i] * displacement - vertices.mean(axis=0)) @ frame[:2].T
        ax.tripcolor(xy[:, 0], xy[:, 1], drawn, steps[i] * magnitude, shading="gouraud", cmap="magma",
                     vmin=0, vmax=vmax)
        ax.set_xlim(low[0] - pad[0], high[0] + pad[0])
        ax.set_ylim(low[1] - pad[1], high[1] + pad[1])
        ax.set_aspect("equal")
        ax.set_title(f"{name}: {100 * steps[i]:.0f} % of the way from the neutral" + (f"\n{note}" if note else ""),
                     fontsize=9)

    draw(frames - 1)
    return fig, draw


def animation_files(modes_path, source_path, out, only=None, frames: int = 12, scale: float = 1.0,
                    n_modes: int | None = None):
    """`facemodes animate`: neutral-to-expression animations (write_animation) in the folder `out` of every take of a
    coordinates file, every expression mean of a statistics file, or every mean expression field of a semantic
    basis file (`only`: those named), the coordinates synthesised on the modes file's first `n_modes` modes (all
    of the file's by default), displacements times `scale`. The files of one call appear together, when all are
    written (a cancel leaves none); none may be an input. Returns (name, files, what it was made from, largest
    displacement mm) per animation."""
    from ..coding import projection as coding
    from ..io import registry
    from ..io.atomic import replacing_all, staging_folder
    from ..io.outputs import check_outputs
    from ..io.coordinates import read_coordinates
    from ..io.modes import read_modes
    from ..io.semantic import read_semantic
    from ..io.statistics import read_statistics

    basis = read_modes(modes_path)
    fmt = registry.find(source_path).name
    if fmt == "facemodes-statistics":
        stats = read_statistics(source_path)
        names, rows, what = stats.expressions, stats.mean, "expression"
    elif fmt == "facemodes-coordinates":
        p, names = read_coordinates(source_path)
        rows, what = p.coordinates, "take"
    elif fmt == "facemodes-semantic":
        # The actor's mean expression fields themselves (hole-free), which the semantic basis starts from: all of
        # the measured motion, where the natural modes' coordinates keep only part of it.
        names, fields, _ = read_semantic(source_path)
        if n_modes is not None:
            raise ValueError(f"{source_path}: --n-modes applies to coordinates, a semantic file holds the "
                             "expression fields themselves")
        if fields.shape[1] != len(basis.vertices):
            raise ValueError(f"{source_path}: fields on {fields.shape[1]} nodes, {modes_path} has "
                             f"{len(basis.vertices)}")
        what = "expression"
    else:
        raise ValueError(f"{source_path}: not a coordinates, statistics or semantic basis file (format {fmt!r})")
    chosen = only or names
    for name in chosen:
        if name not in names:
            raise ValueError(f"{source_path}: no {what} {name!r} (has {', '.join(names)})")
    if fmt != "facemodes-semantic" and rows.shape[1] > basis.n_modes:
        raise ValueError(f"{source_path}: {rows.shape[1]} coordinates, {modes_path} has {basis.n_modes} modes")
    k = None if fmt == "facemodes-semantic" else min(n_modes or rows.shape[1], rows.shape[1])
    out = Path(out)
    finals = {name: {kind: out / f"{name.replace('/', '_')}.{kind}" for kind in ("xdmf", "h5", "gif")}
              for name in chosen}
    check_outputs({"modes": [Path(modes_path)], "coordinates": [Path(source_path)]},
                  {f"{name} {kind}": (path, False) for name, files in finals.items() for kind, path in files.items()})
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out}: exists and is not a folder")
    for name, files in finals.items():  # an earlier animation of the name is replaced, nothing else is
        there = [p for p in files.values() if p.exists()]
        if there and not _is_animation(files["xdmf"]):
            raise FileExistsError(f"{there[0]}: exists and is not part of an earlier animation of {name!r}; not "
                                  "replacing it (choose another folder)")
    done = []
    # Made in a staging folder beside them, then renamed into place as one set (the XDMF names its heavy data by
    # its file name, which the move keeps).
    with staging_folder(out / "animations") as staging:
        for name in chosen:
            i = names.index(name)
            d = scale * (fields[i] if k is None else coding.synthesize(basis.shapes[:k], rows[i][:k]))
            files = write_animation(staging, basis.vertices, basis.faces, d, frames=frames,
                                    name=name.replace("/", "_"))
            done.append((name, {kind: finals[name][kind] for kind in files},
                         "the mean field" if k is None else f"{k} coordinates", float(np.linalg.norm(d, axis=1).max())))
        paths = [path for files in finals.values() for path in files.values()]
        with replacing_all(*paths) as tmps:
            for path, tmp in zip(paths, tmps):
                os.replace(staging / path.name, tmp)
    return done


def _is_animation(xdmf: Path) -> bool:
    from ..io import registry

    try:
        return xdmf.is_file() and registry.find(xdmf).name == "animation-xdmf"
    except ValueError:
        return False


def vertex_grey(uv, texture_image, blur_px: float = 4.0) -> np.ndarray:
    """The texture's grey value at every vertex (bilinear), 0-1, low-passed first: a mesh vertex samples the skin's
    tone (eyes, brows, lips), not single speckles."""
    h, w = texture_image.shape[:2]
    texture_image = cv2.GaussianBlur(texture_image.astype(np.float32), (0, 0), blur_px) if blur_px else texture_image
    mx = (uv[:, 0] * w - 0.5).astype(np.float32)[:, None]
    my = ((1 - uv[:, 1]) * h - 0.5).astype(np.float32)[:, None]
    return cv2.remap(texture_image.astype(np.float32), mx, my, cv2.INTER_LINEAR).ravel() / 255.0


def _lambert(moved, faces, frame) -> np.ndarray:
    """Per-vertex brightness 0.3-1 of a surface lit from above, in front (a picture, not a renderer)."""
    normals = np.zeros_like(moved)
    fn = np.cross(moved[faces[:, 1]] - moved[faces[:, 0]], moved[faces[:, 2]] - moved[faces[:, 0]])
    for corner in range(3):
        np.add.at(normals, faces[:, corner], fn)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), np.finfo(float).tiny)
    if (normals @ frame[2]).sum() < 0:
        normals = -normals
    light = frame.T @ np.array([0.3, 0.5, 1.0]) / np.linalg.norm([0.3, 0.5, 1.0])
    return 0.3 + 0.7 * np.clip(normals @ light, 0, 1)


def _draw(ax, vertices, faces, frame, values, displacement=None, cmap="gray", vmin=0.0, vmax=1.0):
    """The front view of the (moved) surface coloured by per-vertex `values`; the neutral's centre stays put."""
    from .figures import front_to_back

    moved = vertices if displacement is None else vertices + displacement
    xy = (moved - vertices.mean(axis=0)) @ frame[:2].T
    drawn = front_to_back(vertices, np.asarray(faces), frame)  # the nearest surface on top (the nose's sides)
    art = ax.tripcolor(xy[:, 0], xy[:, 1], drawn, values, shading="gouraud", cmap=cmap, vmin=vmin, vmax=vmax)
    ax.set_aspect("equal")
    ax.set_axis_off()
    return art


def front_view(vertices, faces, grey, displacement=None, size_px=(240, 300)) -> np.ndarray:
    """The textured, shaded front view of the neutral moved by `displacement`, as an RGB array (h, w, 3): the
    panel plot_avatars draws, on a fixed frame (the neutral's), so two views compare pixel by pixel."""
    from ..io.figure import pyplot

    fig = _front_figure(vertices, faces, grey, displacement, size_px)
    image = _pixels(fig)
    pyplot().close(fig)
    return image


def _front_figure(vertices, faces, grey, displacement=None, size_px=(240, 300), title=None):
    """front_view's figure, open; a `title` takes a band at the top (the face's axes shrink to below it)."""
    from ..io.figure import pyplot
    from .figures import face_frame

    plt = pyplot()
    frame = face_frame(vertices)
    moved = vertices if displacement is None else vertices + displacement
    fig = plt.figure(figsize=(size_px[0] / 100, size_px[1] / 100), dpi=100)
    band = 0.0 if not title else 0.1
    ax = fig.add_axes([0, 0, 1, 1 - band])
    if title:
        fig.text(0.5, 1 - band / 2, title, ha="center", va="center", fontsize=10)
    _draw(ax, vertices, faces, frame, grey * _lambert(moved, faces, frame), displacement)
    xy = (vertices - vertices.mean(axis=0)) @ frame[:2].T
    pad = 0.08 * np.ptp(xy, axis=0)
    ax.set_xlim(xy[:, 0].min() - pad[0], xy[:, 0].max() + pad[0])
    ax.set_ylim(xy[:, 1].min() - pad[1], xy[:, 1].max() + pad[1])
    return fig


def _pixels(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def write_front_view(path, vertices, faces, grey, displacement=None, title=None):
    """front_view as a PNG (480 x 600 px): what the expression looks like, one picture per expression, with
    `title` above the face. Returns the (closed) Figure."""
    from ..io.figure import pyplot

    fig = _front_figure(vertices, faces, grey, displacement, size_px=(480, 600), title=title)
    write_image(path, _pixels(fig)[..., ::-1])
    pyplot().close(fig)
    return fig


ARROW_SCALE = 3.0


def _arrows(ax, vertices, frame, displacement, n: int = 120) -> None:
    """The in-plane motion of the nodes that move most (at most n of them, spread by a greedy pick), drawn
    ARROW_SCALE times longer than it is: a smile's millimetres are a few pixels at the figure's scale."""
    magnitude = np.linalg.norm(displacement, axis=1)
    if magnitude.max() <= 0:
        return
    xy = (vertices - vertices.mean(axis=0)) @ frame[:2].T
    uv = displacement @ frame[:2].T
    spacing = 0.04 * np.ptp(xy, axis=0).max()
    chosen = []
    for i in np.argsort(-magnitude):
        if magnitude[i] < 0.25 * magnitude.max() or len(chosen) >= n:
            break
        if all(np.hypot(*(xy[i] - xy[j])) > spacing for j in chosen):
            chosen.append(i)
    chosen = np.array(chosen, int)
    # Arrows start at the moved point's neutral position: the texture under them is the neutral's.
    ax.quiver(xy[chosen, 0], xy[chosen, 1], uv[chosen, 0], uv[chosen, 1], angles="xy", scale_units="xy",
              scale=1 / ARROW_SCALE, color="#ffd21f", width=0.006, headwidth=3.5, headlength=4)


def plot_avatars(path, vertices, faces, avatar: Avatar, grey):
    """The textured avatar from the front, neutral and each expression synthesised from its semantic coordinates
    (top), and the same expressions coloured by displacement magnitude on one scale (bottom); each titled with
    its coordinate count and its error against the measured mean."""
    from ..io.figure import pyplot, save_figure
    from .figures import face_frame

    plt = pyplot()
    frame = face_frame(vertices)
    fields = avatar.displacement
    E = len(avatar.expressions)
    vmax = max(float(np.linalg.norm(fields, axis=2).max()), 1e-9)
    fig, axes = plt.subplots(2, E + 1, figsize=(2.6 * (E + 1), 7.0), squeeze=False)
    _draw(axes[0, 0], vertices, faces, frame, grey * _lambert(vertices, faces, frame))
    axes[0, 0].set_title("neutral", fontsize=9)
    axes[1, 0].set_axis_off()
    for e in range(E):
        moved = vertices + fields[e]
        _draw(axes[0, e + 1], vertices, faces, frame, grey * _lambert(moved, faces, frame), fields[e])
        _arrows(axes[0, e + 1], vertices, frame, fields[e])
        axes[0, e + 1].set_title(caption(avatar, e), fontsize=8)
        art = _draw(axes[1, e + 1], vertices, faces, frame, np.linalg.norm(fields[e], axis=1), fields[e],
                    cmap="magma", vmax=vmax)
        axes[1, e + 1].set_title(f"{avatar.expressions[e]}: |displacement|", fontsize=8)
    fig.colorbar(art, ax=axes[1].tolist(), shrink=0.7, label="displacement magnitude (mm)")
    fig.suptitle(f"Avatar: each mean expression from {avatar.n_coordinates} semantic coordinates, true scale "
                 f"(texture: the neutral's left image; arrows: the motion in the picture's plane x {ARROW_SCALE:g})",
                 fontsize=9)
    save_figure(fig, path)
    plt.close(fig)
    return fig


def _representative_takes(avatar: Avatar) -> list[int]:
    """Per expression, the take whose misfit is its expression's median (the typical take, not the best)."""
    labels = [take_expression(t) for t in avatar.takes]
    rows = []
    for name in avatar.expressions:
        members = [i for i, label in enumerate(labels) if label == name]
        ranked = sorted(members, key=lambda i: avatar.take_residual[i])
        rows.append(ranked[(len(ranked) - 1) // 2])
    return rows


def plot_fields(path, vertices, faces, avatar: Avatar, displacement=None, valid=None):
    """Measured against synthesised, per expression (rows): the measured mean field's magnitude, the synthesised
    one's (one colour scale for every field panel) and the magnitude of their difference (its own scale), on the
    neutral face from the front; with `displacement` (takes, n, 3) and `valid`, the same for a typical take
    (measured nodes only; white where it was not measured), synthesised from its own coordinates."""
    import matplotlib.tri as mtri

    from ..io.figure import pyplot, save_figure
    from .figures import face_frame, front_to_back

    plt = pyplot()
    frame = face_frame(vertices)
    xy = (vertices - vertices.mean(axis=0)) @ frame[:2].T
    faces = front_to_back(vertices, np.asarray(faces), frame)  # the nearest surface on top (the nose's sides)
    synthesised = avatar.displacement
    panels = []  # per row: (title, field magnitude, nodes shown) triples for field, synthesised, error
    for e, name in enumerate(avatar.expressions):
        row = [(f"{name}: measured mean ({avatar.n_takes[e]} takes)", np.linalg.norm(avatar.measured[e], axis=1), None),
               (f"synthesised, {avatar.n_coordinates} semantic coordinates", np.linalg.norm(synthesised[e], axis=1),
                None),
               (f"|difference|: {100 * avatar.error[e]:.1f} %", np.linalg.norm(synthesised[e] - avatar.measured[e],
                                                                                  axis=1), None)]
        if displacement is not None:
            t = _representative_takes(avatar)[e]
            shown = np.ones(len(vertices), bool) if valid is None else np.asarray(valid[t], bool)
            field = coding.synthesize(avatar.targets, avatar.take_coordinates[t])
            row += [(f"take {avatar.takes[t]}: measured", np.linalg.norm(displacement[t], axis=1), shown),
                    (f"synthesised, {avatar.n_coordinates} coordinates", np.linalg.norm(field, axis=1), None),
                    (f"|difference|: {100 * avatar.take_residual[t]:.1f} %",
                     np.linalg.norm(field - displacement[t], axis=1), shown)]
        panels.append(row)
    columns = len(panels[0])
    field_columns = [c for c in range(columns) if c % 3 != 2]
    vmax = max(max(float(np.nanmax(np.where(p[2] if p[2] is not None else True, p[1], 0))) for p in
                   (row[c] for c in field_columns)) for row in panels) or 1e-9
    emax = max(max(float(np.max(np.where(row[c][2] if row[c][2] is not None else True, row[c][1], 0)))
                   for c in range(2, columns, 3)) for row in panels) or 1e-9
    fig, axes = plt.subplots(len(panels), columns, figsize=(2.7 * columns, 3.0 * len(panels)), squeeze=False)
    for r, row in enumerate(panels):
        for c, (title, values, shown) in enumerate(row):
            ax = axes[r, c]
            tri = mtri.Triangulation(xy[:, 0], xy[:, 1], faces)
            if shown is not None:
                tri.set_mask(~shown[faces].all(axis=1))
            error = c % 3 == 2
            art = ax.tripcolor(tri, np.where(np.isfinite(values), values, 0), shading="gouraud",
                               cmap="viridis" if error else "magma", vmin=0, vmax=emax if error else vmax)
            ax.plot(*xy[np.r_[_outline(faces), _outline(faces)[:1]]].T, color="0.6", lw=0.5)
            ax.set_aspect("equal")
            ax.set_axis_off()
            shown_values = values if shown is None else values[shown]
            ax.set_title(f"{title}\nmax {np.max(shown_values):.2f} mm", fontsize=7.5)
            if error:
                error_art = art
            else:
                field_art = art
    fig.subplots_adjust(bottom=0.1, top=0.9, wspace=0.05, hspace=0.25)
    fig.colorbar(field_art, cax=fig.add_axes([0.12, 0.05, 0.34, 0.015]), orientation="horizontal",
                 label="displacement magnitude (mm), measured and synthesised")
    fig.colorbar(error_art, cax=fig.add_axes([0.56, 0.05, 0.34, 0.015]), orientation="horizontal",
                 label="difference magnitude (mm)")
    fig.suptitle(f"Measured against synthesised from {avatar.n_coordinates} semantic coordinates", fontsize=10)
    save_figure(fig, path)
    plt.close(fig)
    return fig


def _outline(faces) -> np.ndarray:
    """The longest border loop of the mesh (the face's outline), for drawing."""
    from ..io.mesh import border_loops

    loops = border_loops(np.asarray(faces))
    return np.asarray(loops[0]) if loops else np.zeros(0, int)


def neutral_texture(basis, rig_path, left_path, right_path):
    """The avatar's texture: the neutral's left image and the FE surface's texture coordinates in it, through the
    calibrated left camera (the FE mesh is in that camera's frame). Returns (image, uv (n, 2))."""
    from ..io.rig import read_rig
    from ..measure.reconstruct import read_image_pair

    rig = read_rig(rig_path)
    image, _ = read_image_pair(left_path, right_path, rig, rig_path)
    return image, texture_coordinates(basis.vertices, rig.left.K, rig.left.dist, tuple(rig.image_size))


def avatar_files(modes_path, semantic_path, displacements_path, rig_path, left_path, right_path, folder, glb,
                 viewer_page, figure, fields, title: str = "facemodes avatar", log=None) -> Avatar:
    """`facemodes avatar` and the workflow's synthesis rule: an actor's avatar from its modes, its semantic basis
    and its takes (semantic_avatar), textured by the neutral's left image through the calibrated left camera (the
    FE mesh is in that camera's frame): in `folder` each expression's PLY, textured OBJ, animation and front view
    with the texture; `glb` (glTF morph targets), `viewer_page` (HTML playing it), `figure` (the avatars) and
    `fields` (coded against measured fields)."""
    from ..io.semantic import read_semantic
    from . import gltf, viewer

    say = log or (lambda message: None)
    basis, d = coding.read_basis_and_takes(modes_path, [displacements_path])
    names, principal, semantic_shapes = read_semantic(semantic_path)
    # An expression's files are named after it: one named as the folder's own files would overwrite them.
    own = {Path(p).stem for p in (glb, viewer_page, figure, fields) if Path(p).parent == Path(folder)} | {"texture"}
    clash = sorted(own & set(names))
    if clash:
        raise ValueError(f"{semantic_path}: expression {clash[0]!r} has the name of the avatar folder's own "
                         f"{clash[0]}.* files; rename it in the takes")
    M = basis.mass_translational
    # The best coding the actor has: its semantic basis, whose first E vectors span its E mean expressions.
    body = semantic_avatar(names, principal, semantic_shapes, M, d.displacement, d.valid, d.takes)
    natural = coding.synthesize(basis.shapes, coding.project(basis.shapes, M, principal).coordinates)
    for e, name in enumerate(body.expressions):
        say(f"{name}: {body.n_coordinates} semantic coordinates, largest displacement "
            f"{np.linalg.norm(body.displacement[e], axis=1).max():.2f} mm (measured mean "
            f"{np.linalg.norm(principal[e], axis=1).max():.2f} mm; {basis.n_modes} natural modes "
            f"{np.linalg.norm(natural[e], axis=1).max():.2f} mm), error {100 * body.error[e]:.2f} %")
    say(f"takes coded with {body.n_coordinates} semantic coordinates: median error "
        f"{100 * np.median(body.take_residual):.1f} %")
    image, uv = neutral_texture(basis, rig_path, left_path, right_path)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_texture(folder / "texture.png", image)
    grey = vertex_grey(uv, image)
    for e, name in enumerate(body.expressions):
        field = body.displacement[e]
        write_avatar_ply(folder / f"{name}.ply", basis.vertices, basis.faces, field)
        write_avatar_vtu(folder / f"{name}.vtu", basis.vertices, basis.faces, field)
        write_textured_obj(folder / f"{name}.obj", basis.vertices + field, basis.faces, uv, folder / "texture.png")
        write_animation(folder, basis.vertices, basis.faces, field, name=name,
                        note=f"{body.n_coordinates} semantic coordinates")
        write_front_view(folder / f"{name}.png", basis.vertices, basis.faces, grey, field,
                         title=f"{name}\n{body.n_coordinates} semantic coordinates; texture: the neutral's left image")
    plot_avatars(figure, basis.vertices, basis.faces, body, grey)
    plot_fields(fields, basis.vertices, basis.faces, body, d.displacement, d.valid)
    model = gltf.glb_bytes(basis.vertices, basis.faces, uv, image, body.targets, names,
                           {name: body.coordinates[e] for e, name in enumerate(names)}, gltf_extras(body))
    write_glb(glb, model)
    viewer.write_viewer(viewer_page, model, title)
    return body
