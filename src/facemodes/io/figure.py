"""Figure files (PNG): matplotlib without a display, and the one way a figure is saved (atomically)."""

from __future__ import annotations

from .atomic import replacing


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> None:
    """Save atomically so a crash never leaves half a picture that Snakemake would take as done."""
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
