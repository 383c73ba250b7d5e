"""Figures a person looks at: mode shapes coloured by their normal displacement, frequency against mode number.
Each plotting function saves its PNG and returns the (closed) matplotlib Figure, so a test can read what it shows."""

from __future__ import annotations

import numpy as np

from ..io.figure import pyplot, save_figure
from ..io.modes import ModalBasis
from ..io.rig import Rig


def face_frame(vertices: np.ndarray) -> np.ndarray:
    """Rows: across, up, toward the viewer, from the principal axes of the vertices; the viewer is on the side of
    the surface's most central extreme along the normal axis (the nose tip; the other extreme is on the border,
    the cheeks' back edge of a face area that wraps around), 'up' along the longest axis: +y in a face's own frame
    (the face looks along +z), -y in a camera's frame (y down, the face looks back at the camera, along -z)."""
    centred = vertices - vertices.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    up, across, normal = axes[0], axes[1], axes[2]
    depth = centred @ normal
    in_plane = lambda i: np.linalg.norm(centred[i] - depth[i] * normal)
    if in_plane(np.argmax(depth)) > in_plane(np.argmin(depth)):
        normal = -normal
    if up[1] * np.sign(normal[2] or 1.0) < 0:
        up = -up
    across = np.cross(up, normal)
    return np.stack([across, up, normal])


def front_to_back(vertices: np.ndarray, faces: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """The faces ordered farthest first along the frame's viewing axis, so that a 2D drawing in that order shows
    the nearest surface where the face overlaps itself in projection (the nose's sides, the nostrils)."""
    depth = (vertices[faces].mean(axis=1) - vertices.mean(axis=0)) @ frame[2]
    return faces[np.argsort(depth, kind="stable")]


def plot_mode_shapes(basis: ModalBasis, path, n: int = 6, columns: int = 3):
    """The first `n` mode shapes, the front view of the face, coloured by the signed displacement along the
    surface's normal (positive toward the viewer) over the mode's largest displacement magnitude, on a diverging
    scale centred on zero so that the nodal lines are the white bands; each titled with its number and frequency
    in Hz."""
    from ..io.mesh import border_loops, vertex_normals

    plt = pyplot()
    n = min(n, basis.n_modes)
    rows = int(np.ceil(n / columns))
    frame = face_frame(basis.vertices)
    xy = (basis.vertices - basis.vertices.mean(axis=0)) @ frame[:2].T
    drawn = front_to_back(basis.vertices, basis.faces, frame)
    normals = vertex_normals(basis.vertices, basis.faces)
    if (normals @ frame[2]).sum() < 0:  # the mesh's winding decides the normals' side: make + the viewer's
        normals = -normals
    # The outline in grey: a clamped border does not move, and would be white on white.
    loops = border_loops(np.asarray(basis.faces))
    outline = xy[np.r_[loops[0], loops[0][:1]]] if loops else np.zeros((0, 2))
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 3.8 * rows), squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        ax.set_axis_off()
        if i >= n:
            continue
        # Over the largest |u|, not the largest normal part: a mode that moves mostly in the surface's plane
        # stays pale instead of looking like a bending mode.
        largest = max(float(np.linalg.norm(basis.shapes[i], axis=1).max()), np.finfo(float).tiny)
        normal = np.einsum("ij,ij->i", basis.shapes[i], normals) / largest
        tpc = ax.tripcolor(xy[:, 0], xy[:, 1], drawn, normal, shading="gouraud", cmap="RdBu_r", vmin=-1, vmax=1)
        ax.plot(*outline.T, color="0.55", lw=0.6)
        ax.set_aspect("equal")
        ax.set_title(f"mode {i + 1}: {basis.frequency_hz[i]:.3g} Hz", fontsize=10)
    fig.colorbar(tpc, ax=axes.ravel().tolist(), shrink=0.6,
                 label="normal displacement, relative to the mode's\nlargest |displacement| (+ toward the viewer)")
    what = ("Natural modes of the neutral face" if basis.provenance.get("basis") != "laplace-beltrami"
            else "Laplace-Beltrami basis of the neutral face (membrane frequencies)")
    fig.suptitle(f"{what}, front view:\ndisplacement along the surface normal, white where it is zero (nodal lines)")
    save_figure(fig, path)
    plt.close(fig)
    return fig


def plot_frequencies(basis: ModalBasis, path, label: str | None = None):
    """Natural frequency against mode number."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    k = np.arange(1, basis.n_modes + 1)
    ax.plot(k, basis.frequency_hz, "o-", ms=3, label=label)
    ax.set_xlabel("mode number")
    ax.set_ylabel("natural frequency (Hz)")
    ax.set_title(f"Natural frequency against mode number ({basis.provenance.get('solver', '')} solver, "
                 f"{basis.provenance.get('boundary', '')} border)"
                 if basis.provenance.get("basis") != "laplace-beltrami" else
                 "Laplace-Beltrami basis: frequency against mode number\n"
                 "(a membrane of tension over areal density 1 mm^2/s^2)", fontsize=10)
    ax.grid(alpha=0.3)
    if label:
        ax.legend()
    save_figure(fig, path)
    plt.close(fig)
    return fig


def plot_coordinates(stats, path, n_modes: int | None = None):
    """Coordinates against mode number for each expression, mean and take-to-take spread (the paper's figure 7):
    the first `n_modes` (None: all of them). Coordinates are in the units of the mass-normalised modes, mm sqrt(t)."""
    plt = pyplot()
    k = stats.mean.shape[1] if n_modes is None else min(n_modes, stats.mean.shape[1])
    fig, axes = plt.subplots(len(stats.expressions), 1, figsize=(max(8.0, 0.16 * k), 2.2 * len(stats.expressions)),
                             sharex=True, squeeze=False)
    modes = np.arange(1, k + 1)
    for ax, name, mean, std, n in zip(axes[:, 0], stats.expressions, stats.mean, stats.std, stats.n_takes):
        ax.bar(modes, mean[:k], yerr=std[:k], capsize=2 if k <= 60 else 0, color="tab:blue", ecolor="0.3")
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_ylabel(r"coordinate (mm $\sqrt{\mathrm{t}}$)")
        ax.set_title(f"{name} ({n} takes)", fontsize=10, loc="left")
    axes[-1, 0].set_xlabel("mode number")
    axes[-1, 0].set_xlim(0.4, k + 0.6)
    from matplotlib.ticker import MaxNLocator

    axes[-1, 0].xaxis.set_major_locator(MaxNLocator(integer=True))  # mode numbers, not 2.5
    shown = "all" if k == stats.mean.shape[1] else f"the first {k} of"
    fig.suptitle(f"Expression coordinates ({shown} {stats.mean.shape[1]} modes): mean and standard deviation "
                 "over takes")
    save_figure(fig, path)
    plt.close(fig)
    return fig


def plot_truncation(ks, curves: dict, path):
    """Relative reconstruction error (mass norm) against the number of kept basis vectors, one line per basis;
    `curves` maps a label to (takes, len(ks)) errors; the line is the median over takes, the band min to max."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, errors in curves.items():
        errors = 100 * np.asarray(errors)
        line, = ax.plot(ks, np.median(errors, axis=0), label=label)
        ax.fill_between(ks, errors.min(axis=0), errors.max(axis=0), color=line.get_color(), alpha=0.2)
    ax.axhline(5, color="0.4", ls="--", lw=0.8, label="5 %")
    ax.set_xlabel("number of coordinates kept")
    ax.set_ylabel("relative error, mass norm (%)")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3)
    ax.set_title("Coding error of the takes against the number of coordinates kept\n"
                 "(line: median over takes; band: min to max)", fontsize=10)
    # Below the axes: the curves fall across the whole plot, and no corner inside it stays free.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize=8, frameon=False)
    save_figure(fig, path)
    plt.close(fig)
    return fig


def plot_confusion(confusion, names, path, title="Leave-one-take-out recognition"):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.5, 4))
    confusion = np.asarray(confusion)
    image = ax.imshow(confusion, cmap="Blues", vmin=0)
    # The count in white on the dark half of the colour map, black on the light half, so every count reads.
    middle = confusion.max() / 2 if confusion.size else 0
    for i in range(len(names)):
        for j in range(len(names)):
            ax.text(j, i, str(confusion[i, j]), ha="center", va="center",
                    color="white" if confusion[i, j] > middle else "black")
    from matplotlib.ticker import MaxNLocator

    bar = fig.colorbar(image, ax=ax, shrink=0.8, label="takes")
    bar.ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of takes, not 2.5
    ax.set_xticks(range(len(names)), names, rotation=45)
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("predicted expression")
    ax.set_ylabel("true expression")
    accuracy = np.trace(confusion) / max(confusion.sum(), 1)
    ax.set_title(f"{title}: {100 * accuracy:.0f} % correct", fontsize=10)
    save_figure(fig, path)
    plt.close(fig)
    return fig


def plot_calibration(rig: Rig, path):
    """Per-view reprojection error of the rig calibration, left and right; views left out are marked."""
    plt = pyplot()
    views = rig.views
    x = np.arange(len(views))
    fig, ax = plt.subplots(figsize=(max(6, 0.35 * len(views)), 3.5))
    left = [v["rms_left_px"] if v["used"] else np.nan for v in views]
    right = [v["rms_right_px"] if v["used"] else np.nan for v in views]
    ax.bar(x - 0.2, left, 0.4, label="left")
    ax.bar(x + 0.2, right, 0.4, label="right")
    for i, v in enumerate(views):
        if not v["used"]:
            ax.text(i, 0, "left out", rotation=90, ha="center", va="bottom", fontsize=7, color="tab:red")
    ax.set_xticks(x, [v["name"] for v in views], rotation=90, fontsize=7)
    ax.set_xlabel("calibration view (image name)")
    ax.set_ylabel("RMS reprojection error (px)")
    ax.set_title(f"Calibration: RMS reprojection error per view ({rig.backend}; overall {rig.rms_px:.3f} px, "
                 f"epipolar {rig.epipolar_rms_px:.3f} px)", fontsize=10)
    # Beside the axes: the bars of a good calibration are all about as tall, so no corner inside stays free.
    ax.legend(title="camera", loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8, title_fontsize=8)
    save_figure(fig, path)
    plt.close(fig)
    return fig


def plot_registration(registration, path, errors_mm=None, title: str = "Template registered onto the face"):
    """The registered template, front view, coloured by its distance to the actor's surface (or, given
    `errors_mm` (n,), by each node's error to its true corresponding point: the phantom's), mm; nodes past the
    measured border or in filled holes in grey, as they carry no measurement."""
    plt = pyplot()
    v, f = np.asarray(registration.vertices), np.asarray(registration.faces)
    frame = face_frame(v)
    xy = (v - v.mean(axis=0)) @ frame[:2].T
    drawn = front_to_back(v, f, frame)
    valid = np.asarray(registration.valid, bool)
    values = np.asarray(registration.distance_mm if errors_mm is None else errors_mm, float)
    judged = valid & np.isfinite(values)
    top = float(np.percentile(values[judged], 99)) if judged.any() else 1.0
    measured = drawn[judged[drawn].all(axis=1)]
    fig, ax = plt.subplots(figsize=(5, 5.6))
    ax.triplot(xy[:, 0], xy[:, 1], drawn, color="0.8", lw=0.3)
    tpc = ax.tripcolor(xy[:, 0], xy[:, 1], measured, np.where(judged, values, 0.0), shading="gouraud",
                       cmap="viridis", vmin=0.0, vmax=max(top, 1e-6))
    ax.set_aspect("equal")
    ax.set_axis_off()
    what = "distance to the measured surface" if errors_mm is None else "error to the true corresponding point"
    fig.colorbar(tpc, ax=ax, shrink=0.7, label=f"{what}, mm")
    shown = values[judged]
    ax.set_title(f"{title}\n{what}: median {np.median(shown) if shown.size else 0:.3g} mm; grey: past the "
                 f"measured border or in a filled hole ({100 * (1 - valid.mean()):.0f} % of the nodes)", fontsize=9)
    save_figure(fig, path)
    plt.close(fig)
    return fig


def plot_spread(spread, path):
    """Per expression, how much of its spread in the population's coordinates is the person (between actors)
    and how much the take (within one actor), as stacked bars of the two variances' shares."""
    plt = pyplot()
    share = np.nan_to_num(np.asarray(spread.person_share, float))
    x = np.arange(len(spread.expressions))
    fig, ax = plt.subplots(figsize=(1.0 + 0.7 * len(x), 3.8))
    ax.bar(x, share, color="tab:orange", label="the person (between actors)")
    ax.bar(x, 1 - share, bottom=share, color="tab:blue", label="the take (within an actor)")
    ax.set_xticks(x, spread.expressions, rotation=45, ha="right")
    ax.set_ylim(0, 1)
    ax.set_ylabel("share of the expression's spread")
    ax.set_title("How much of each expression is the person", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.35), ncol=2, fontsize=8, frameon=False)
    save_figure(fig, path)
    plt.close(fig)
    return fig


def plot_coordinate_series(time_s, coordinates, path, n_modes: int = 6, recognised=None, confidence=None,
                           title: str = ""):
    """A sequence take's coordinates against time (s): its first `n_modes` modes; with `recognised` and
    `confidence` (per frame, coding.projection.recognize_frames), the expression read from each frame and how sure
    the reading is, below."""
    plt = pyplot()
    rows = 2 if recognised is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, 2.8 * rows), sharex=True, squeeze=False)
    ax = axes[0, 0]
    for m in range(min(n_modes, coordinates.shape[1])):
        ax.plot(time_s, coordinates[:, m], label=f"mode {m + 1}")
    ax.set_ylabel("coordinate, mm sqrt(t)")
    ax.legend(fontsize=7, ncol=3, frameon=False)
    ax.set_title(title or "Coordinates against time", fontsize=10)
    if recognised is not None:
        ax = axes[1, 0]
        names = list(dict.fromkeys(recognised))
        level = np.array([names.index(r) for r in recognised])
        points = ax.scatter(time_s, level, c=confidence, cmap="viridis", vmin=0, vmax=1, s=14)
        ax.set_yticks(range(len(names)), names)
        ax.set_ylim(-0.5, len(names) - 0.5)
        fig.colorbar(points, ax=list(axes[:, 0]), label="confidence", fraction=0.04)
        ax.set_title("The expression read from each frame", fontsize=10)
    axes[-1, 0].set_xlabel("time, s")
    save_figure(fig, path)
    plt.close(fig)
    return fig


def readings(time_s, labels) -> str:
    """Which expression a sequence was read as from when: "read as neutral from 0.00 s, smile from 0.04 s"."""
    runs = [(labels[0], time_s[0])] + [(b, t) for a, b, t in zip(labels, labels[1:], time_s[1:]) if a != b]
    return "read as " + ", ".join(f"{name} from {t:.2f} s" for name, t in runs)


def series_figure_file(series_path, out, statistics_path=None, n_modes: int = 6, take: str | None = None):
    """`facemodes plot-series`: a sequence take's time series (facemodes project --series) as the figure
    plot_coordinate_series draws; with the actor's statistics, each frame's expression and its confidence
    (coding.projection.recognize_frames). Returns (time_s, labels or None, confidence or None)."""
    from ..coding.projection import recognize_frames
    from ..io.coordinates import read_coordinate_series_csv

    takes, time_s, coordinates = read_coordinate_series_csv(series_path)
    names = list(dict.fromkeys(takes))
    if take is None and len(names) > 1:
        raise ValueError(f"{series_path}: {len(names)} sequence takes ({', '.join(names[:3])}, ...): say which")
    take = take or names[0]
    if take not in names:
        raise ValueError(f"{series_path}: no sequence take {take!r} (it has {', '.join(names[:3])})")
    rows = [i for i, t in enumerate(takes) if t == take]
    labels = confidence = None
    if statistics_path is not None:
        from ..io.statistics import read_statistics

        labels, confidence = recognize_frames(coordinates[rows], read_statistics(statistics_path))
    plot_coordinate_series(time_s[rows], coordinates[rows], out, n_modes, labels, confidence, take)
    return time_s[rows], labels, confidence
