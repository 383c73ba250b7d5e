"""The semantic basis file (HDF5): the principal expression fields and the semantic modes made from them;
layout in docs/coding-files.md."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from .atomic import replacing
from .format import Datasets, Description, Format, hdf5_attributes, open_hdf5
from .header import is_format, write_header


SEMANTIC_FORMAT = "facemodes-semantic"
SEMANTIC_VERSION = 2


def write_semantic(path, expressions: list[str], principal: np.ndarray, shapes: np.ndarray, attrs=None) -> None:
    """The semantic basis: the principal expression fields it starts from (E x n x 3, mm) and its shapes
    (k' x n x 3, mass-orthonormal over the translational DOFs). Atomic."""
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        write_header(f.attrs, SEMANTIC_FORMAT, SEMANTIC_VERSION, attrs)
        opts = dict(track_times=False)
        f.create_dataset("expressions", data=np.array(expressions, dtype=h5py.string_dtype()), **opts)
        f.create_dataset("principal", data=principal, **opts).attrs["units"] = "mm"
        f.create_dataset("shapes", data=shapes, **opts)



def read_semantic(path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The semantic basis file that write_semantic writes: (expressions, principal (E, n, 3) mm, shapes (k', n, 3)),
    refused (one line) unless whole: its storage and its datasets' shapes checked before they are read, its numbers
    finite."""
    path = Path(path)
    with open_hdf5(path) as f:
        if not is_format(f.attrs, SEMANTIC_FORMAT):
            raise ValueError(f"{path}: not a facemodes semantic basis file (format attribute {f.attrs.get('format')!r})")
        version = int(f.attrs.get("format_version", -1))
        if version != SEMANTIC_VERSION:
            raise ValueError(f"{path}: semantic basis file version {version}, this facemodes reads version "
                             f"{SEMANTIC_VERSION}")
        d = Datasets(f, path)
        d.expect("expressions", ("E",), "text")
        d.expect("principal", ("E", "n", 3))
        d.expect("shapes", ("k", "n", 3))
        return d.text("expressions"), d.read("principal", finite=True), d.read("shapes", finite=True)


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_semantic(path) -> Description:
    names, principal, shapes = read_semantic(path)
    return [f"{len(shapes)} semantic modes on {shapes.shape[1]} nodes, starting from the {len(names)} principal "
            f"expressions {', '.join(names)}"], hdf5_attributes(path)


FORMATS = (Format(SEMANTIC_FORMAT, "semantic basis", _describe_semantic, recorded="hdf5"),)
