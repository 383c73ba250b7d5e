"""One file format as the registry (facemodes.io.registry) knows it: its name, its kind in the user's words, how a
file of it is recognised, and how `facemodes info` describes one (with the format's own reader).

Each io module declares its formats beside its reader and writer, as a module-level tuple FORMATS of Format; the
registry gathers them, so a new format is declared in one place. Kept apart from the registry's lookup so that the
modules declaring formats (and the workflow rules whose code they are) do not depend on how files are looked up."""

from __future__ import annotations

import contextlib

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


@contextlib.contextmanager
def open_hdf5(path, error=ValueError):
    """An HDF5 file opened for reading; one that is not (cut short, another format, missing) refused as `error`
    naming it: h5py's own message does not name the file."""
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise error(f"{path}: not a readable HDF5 file ({' '.join(str(exc).split())})") from None
    with f:
        yield f


def hdf5_attributes(path) -> dict:
    """An HDF5 file's root attributes but its format and version: what made it (its provenance)."""
    with open_hdf5(path) as f:
        return {k: plain(v) for k, v in f.attrs.items() if k not in ("format", "format_version")}


def value_range(values, unit: str) -> str:
    """'0.1 to 2.3 mm', or 'none' for no values."""
    values = np.asarray(values, float)
    return f"{values.min():.3g} to {values.max():.3g} {unit}" if values.size else "none"


# ---------------------------------------------------------------- reading an HDF5 file: what is in it, checked

# Deflate, the compression h5py and meshio write, packs at most 1032 bytes into one: a compressed dataset that
# declares more than that over what it stores is not data that was written.
_MOST_PACKED = 1032


def check_contained(f, path, error=ValueError) -> None:
    """Refuse an open HDF5 file whose data is not all its own, or not all there: a soft or external link, a
    dataset stored in another file (external storage) or made of other files' (virtual), a dataset that declares
    more data than it stores. Every facemodes HDF5 reader calls it on opening, before it reads a dataset: through
    any of these a file makes the readers (and `facemodes info`) read another file on the machine, or allocate for
    data that is not there. facemodes writes none of them."""
    from h5py import h5d, h5l, h5o

    links = []
    # Links, not objects: visiting objects would pass soft and external links by without saying.
    f.id.links.visit(lambda name, info: links.append((name.decode(errors="replace"), info.type)), info=True)
    for name, kind in links:
        if kind == h5l.TYPE_SOFT:
            raise error(f"{path}: /{name} is a soft link (to {f.get(name, getlink=True).path}) — refused: a "
                        f"facemodes file holds its datasets under their own names")
        if kind == h5l.TYPE_EXTERNAL:
            link = f.get(name, getlink=True)
            raise error(f"{path}: /{name} is an external link (to {link.path} in {link.filename}) — refused: a "
                        f"facemodes file holds its data itself")
        if kind != h5l.TYPE_HARD:
            raise error(f"{path}: /{name} is a link of a user-defined kind ({kind}) — refused")
        item = h5o.open(f.id, name.encode())  # the low-level object: h5py's own wrapper costs many times more
        if isinstance(item, h5d.DatasetID):
            _check_stored(item, name, path, error)


def _check_stored(dataset, name: str, path, error) -> None:
    from h5py import h5d, h5s

    plist = dataset.get_create_plist()
    if plist.get_layout() == h5d.VIRTUAL:
        raise error(f"{path}: dataset /{name} is virtual (its data is other datasets', in other files) — refused")
    if plist.get_external_count():
        outside = plist.get_external(0)[0].decode(errors="replace")
        raise error(f"{path}: dataset /{name} stores its data outside the file (external storage, in {outside}) "
                    f"— refused")
    space = dataset.get_space()
    if space.get_simple_extent_type() == h5s.NULL:  # an empty dataspace: nothing to read
        return
    declared = space.get_simple_extent_npoints() * dataset.get_type().get_size()
    stored = dataset.get_storage_size()
    most = stored * (_MOST_PACKED if plist.get_nfilters() else 1)
    if declared > most:
        raise error(f"{path}: dataset /{name} declares {shape_text(space.shape)} values ({declared} bytes) but "
                    f"stores {stored} bytes — refused (a damaged or edited file)")


def shape_text(shape) -> str:
    return " x ".join(str(s) for s in shape) if len(shape) else "a scalar"


# What a dataset may hold: numbers, integers, booleans (or 0/1 integers), text.
_KINDS = {"number": "fiu", "integer": "iu", "bool": "biu", "text": "SUO"}


class Datasets:
    """An open HDF5 file's datasets, checked before they are read: the file's storage (check_contained), each
    dataset's presence, kind and declared shape, the shapes against each other (named extents such as "n" must
    agree wherever they appear) and against counts the header gives (`known`). Then read, finite where NaN has
    no meaning. Every error is one line naming the file and the dataset, raised as `error`."""

    def __init__(self, f, path, error=ValueError):
        check_contained(f, path, error)
        self.f, self.path, self.error = f, path, error
        self.extents: dict[str, tuple[int, str]] = {}  # a named extent: its size and what gave it

    def known(self, extent: str, size: int, source: str) -> None:
        """An extent the header gives (`source` says where, e.g. "its grid_shape attribute")."""
        self.extents[extent] = (int(size), source)

    def size(self, extent: str) -> int:
        return self.extents[extent][0]

    def expect(self, name: str, dims: tuple, kind: str = "number", optional: bool = False) -> bool:
        """Whether dataset `name` is there (refused when missing but not `optional`), refused unless it holds
        `kind` and its declared shape is `dims`: sizes, or names of extents, the first dataset to name one
        giving its size."""
        import h5py

        if name not in self.f:
            if optional:
                return False
            raise self.error(f"{self.path}: no dataset /{name}")
        d = self.f[name]
        if not isinstance(d, h5py.Dataset):
            raise self.error(f"{self.path}: /{name} is a group, not a dataset")
        want = " x ".join(str(x) for x in dims) if dims else "a scalar"
        if d.shape is None or len(d.shape) != len(dims):
            raise self.error(f"{self.path}: dataset /{name} is {'empty' if d.shape is None else shape_text(d.shape)}"
                             f", expected {want}")
        if d.dtype.kind not in _KINDS[kind]:
            raise self.error(f"{self.path}: dataset /{name} holds {d.dtype}, expected {kind} values")
        new = {}
        for size, dim in zip(d.shape, dims):
            if not isinstance(dim, str):
                expected, source = dim, ""
            elif dim in self.extents or dim in new:
                expected, given = self.extents[dim] if dim in self.extents else (new[dim], f"/{name}")
                source = f" ({dim} = {expected} from {given})"
            else:
                new[dim] = expected = size
            if size != expected:
                raise self.error(f"{self.path}: dataset /{name} is {shape_text(d.shape)}, expected {want}{source}")
        self.extents.update({dim: (size, f"/{name}") for dim, size in new.items()})
        return True

    def read(self, name: str, finite: bool = False) -> np.ndarray:
        """Dataset `name`'s values (expect it first); refused when `finite` and one is NaN or infinite."""
        values = self.f[name][()]
        if finite:
            self.finite(name, values)
        return values

    def finite(self, name: str, values, where=None, allow_inf: bool = False) -> None:
        """Refuse NaN or infinite values of dataset `name` (where `where`, a mask of its leading axes, is true);
        `allow_inf`: only NaN."""
        values = np.asarray(values)
        bad = np.isnan(values) if allow_inf else ~np.isfinite(values)
        if where is not None:
            bad &= np.asarray(where, bool).reshape(np.shape(where) + (1,) * (bad.ndim - np.ndim(where)))
        if bad.any():
            what = "NaN" if allow_inf else "NaN or infinite"
            at = ", ".join(str(i) for i in np.argwhere(bad)[0])
            held = " where it is valid" if where is not None else ""
            raise self.error(f"{self.path}: dataset /{name} holds {int(bad.sum())} {what} values{held} (the first at "
                             f"[{at}])")

    def indices(self, name: str, values, extent: str) -> None:
        """Refuse indices of dataset `name` outside 0 .. size of `extent` - 1."""
        values = np.asarray(values)
        n = self.size(extent)
        bad = (values < 0) | (values >= n)
        if bad.any():
            at = ", ".join(str(i) for i in np.argwhere(bad)[0])
            raise self.error(f"{self.path}: dataset /{name} holds index {values[bad][0]} at [{at}], outside 0 to "
                             f"{n - 1} ({extent} = {n} from {self.extents[extent][1]})")

    def text(self, name: str) -> list[str]:
        return [t.decode() if isinstance(t, bytes) else str(t) for t in self.f[name][()]]
