"""Figures a person looks at: mode shapes coloured by displacement magnitude, frequency against mode number."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .fem import ModalBasis


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> None:
    """Save atomically so a crash never leaves half a picture that Snakemake would take as done."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    os.replace(tmp, path)


def face_frame(vertices: np.ndarray) -> np.ndarray:
    """Rows: across, up, toward the viewer, from the principal axes of the vertices; the viewer is on the side the
    surface bulges to (a face's nose), 'up' along the longest axis."""
    centred = vertices - vertices.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    up, across, normal = axes[0], axes[1], axes[2]
    if np.max(centred @ normal) < -np.min(centred @ normal):
        normal = -normal
    if up[1] < 0:
        up = -up
    across = np.cross(up, normal)
    return np.stack([across, up, normal])


def plot_mode_shapes(basis: ModalBasis, path, n: int = 6, columns: int = 3) -> None:
    """The first `n` mode shapes, the front view of the face, coloured by displacement magnitude (as the paper's
    figure 5), each titled with its frequency in Hz."""
    plt = _pyplot()
    n = min(n, basis.n_modes)
    rows = int(np.ceil(n / columns))
    frame = face_frame(basis.vertices)
    xy = (basis.vertices - basis.vertices.mean(axis=0)) @ frame[:2].T
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 3.8 * rows), squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        ax.set_axis_off()
        if i >= n:
            continue
        magnitude = np.linalg.norm(basis.shapes[i], axis=1)
        tpc = ax.tripcolor(xy[:, 0], xy[:, 1], basis.faces, magnitude / magnitude.max(), shading="gouraud",
                           cmap="viridis", vmin=0, vmax=1)
        ax.set_aspect("equal")
        ax.set_title(f"mode {i + 1}: {basis.frequency_hz[i]:.0f} Hz", fontsize=10)
    fig.colorbar(tpc, ax=axes.ravel().tolist(), shrink=0.6, label="|displacement| / max")
    fig.suptitle("Natural modes of the neutral face (front view)")
    _save(fig, path)
    plt.close(fig)


def plot_frequencies(basis: ModalBasis, path, label: str | None = None) -> None:
    """Natural frequency against mode number."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    k = np.arange(1, basis.n_modes + 1)
    ax.plot(k, basis.frequency_hz, "o-", ms=3, label=label)
    ax.set_xlabel("mode number")
    ax.set_ylabel("natural frequency (Hz)")
    ax.set_title(f"{basis.provenance.get('solver', '')} solver, {basis.provenance.get('boundary', '')} border")
    ax.grid(alpha=0.3)
    if label:
        ax.legend()
    _save(fig, path)
    plt.close(fig)
