"""One file format as the registry (facemodes.io.registry) knows it: its name, its kind in the user's words, how a
file of it is recognised, and how `facemodes info` describes one (with the format's own reader).

Each io module declares its formats beside its reader and writer, as a module-level tuple FORMATS of Format; the
registry gathers them, so a new format is declared in one place. Kept apart from the registry's lookup so that the
modules declaring formats (and the workflow rules whose code they are) do not depend on how files are looked up."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

Description = tuple[list, dict]  # (summary lines, provenance {name: value})


@dataclass(frozen=True)
class Format:
    name: str  # unique; when `recorded`, the name the file records as its `format`
    kind: str  # what the file is, in the user's words ("modal basis")
    describe: Callable[[Path], Description]  # the summary and the provenance, read with the format's reader
    recorded: str = ""  # "hdf5" (root attribute `format`) or "json" (key `format`): the file names its format
    first_line: str = ""  # a CSV or TSV table: how its first line starts
    suffixes: tuple[str, ...] = ()  # how its file names end (".ply", ".repair.json"), lower case
    test: Callable[[Path], bool] | None = None  # whether a file of one of `suffixes` (a folder with `marker`) is it
    marker: str = ""  # a folder: the file in it that says what the folder is
    fallback: bool = False  # taken only when no other format of its suffix (or folder) is the file's


def plain(value):
    """An HDF5 attribute as a plain Python value (text, number, list)."""
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    if isinstance(value, np.ndarray):
        return [plain(v) for v in value.tolist()] if value.dtype.kind in "OS" else value.tolist()
    return value.item() if hasattr(value, "item") else value


def hdf5_attributes(path) -> dict:
    """An HDF5 file's root attributes but its format and version: what made it (its provenance)."""
    import h5py

    with h5py.File(path, "r") as f:
        return {k: plain(v) for k, v in f.attrs.items() if k not in ("format", "format_version")}


def value_range(values, unit: str) -> str:
    """'0.1 to 2.3 mm', or 'none' for no values."""
    values = np.asarray(values, float)
    return f"{values.min():.3g} to {values.max():.3g} {unit}" if values.size else "none"
