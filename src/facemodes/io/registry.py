"""Every file format facemodes writes, in one registry: the FORMATS each io module declares beside its reader and
writer (facemodes.io.format.Format), and the lookup of the format of a file or folder that `facemodes info` makes.

A file is recognised by what it records first: an HDF5 file by its `format` attribute, a JSON file by its `format`
key, a CSV or TSV table by its first line; then by how its name ends, the formats of one ending told apart by their
`test` of the content, a format marked `fallback` (any surface mesh) taken last. A folder is recognised by its
marker file (and its test). Errors are one line naming the file and what is wrong (ValueError)."""

from __future__ import annotations

import functools
import importlib
import json
import pkgutil
from pathlib import Path

from .format import Format

TABLES = (".csv", ".tsv")


@functools.cache
def formats() -> tuple[Format, ...]:
    """Every io module's FORMATS, modules in name order, formats in each module's order."""
    from .. import io

    found = []
    for module in sorted(m.name for m in pkgutil.iter_modules(io.__path__)):
        found += getattr(importlib.import_module(f"{io.__name__}.{module}"), "FORMATS", ())
    names = [f.name for f in found]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise RuntimeError(f"file formats declared twice: {', '.join(twice)}")
    return tuple(found)


def find(path) -> Format:
    """The format of the file or folder at `path`; ValueError naming the file when it is none facemodes writes."""
    path = Path(path)
    if path.is_dir():
        return _folder(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    name = path.name.lower()
    if name.endswith(".json"):
        return _json(path)
    if name.endswith(TABLES):
        return _table(path)
    if _is_hdf5(path):
        return _hdf5(path)
    found = _by_name(path)
    if found is None:
        claimed = [f.kind for f in formats() if any(name.endswith(s) for s in f.suffixes)]
        if claimed:
            raise ValueError(f"{path}: not a file facemodes writes (none of: {'; '.join(claimed)})")
        endings = sorted({s for f in formats() for s in f.suffixes if not s.endswith((".h5", ".json"))})
        raise ValueError(f"{path}: not a file facemodes writes (it writes HDF5, JSON, CSV and TSV tables, and "
                         f"{', '.join(endings)} files)")
    return found


def header(path, fmt: Format) -> dict:
    """The format name and version a file records (a folder: its marker file's), {} when it records none."""
    path = Path(path)
    if fmt.marker:
        marker = path / fmt.marker
        try:
            return header(marker, find(marker))
        except ValueError:  # a marker of no format of its own (an image): the folder records none
            return {}
    if fmt.recorded == "hdf5":
        from .format import open_hdf5, plain

        with open_hdf5(path) as f:
            return {k: plain(f.attrs[k]) for k in ("format", "format_version") if k in f.attrs}
    if fmt.recorded == "json":
        data = json.loads(path.read_text())
        return {k: data[k] for k in ("format", "format_version") if k in data}
    return {}


def _by_name(path: Path, candidates=None) -> Format | None:
    """The format whose file names end as this one's and whose test the file passes; the fallbacks last."""
    name = path.name.lower()
    candidates = [f for f in (formats() if candidates is None else candidates)
                  if any(name.endswith(s) for s in f.suffixes)]
    # The most specific ending first (".repair.json" before ".json"), fallbacks after every other.
    candidates.sort(key=lambda f: (f.fallback, -max(len(s) for s in f.suffixes if name.endswith(s))))
    for fmt in candidates:
        if fmt.test is None or _passes(fmt, path):
            return fmt
    return None


def _passes(fmt: Format, path: Path) -> bool:
    try:
        return bool(fmt.test(path))
    except Exception:  # a file its test cannot read is not of that format; the fallback's reader names the fault
        return False


def _is_hdf5(path: Path) -> bool:
    import h5py

    return h5py.is_hdf5(path)


def _hdf5(path: Path) -> Format:
    from .format import open_hdf5, plain

    with open_hdf5(path) as f:
        name = plain(f.attrs["format"]) if "format" in f.attrs else None
    if name is None:
        found = _by_name(path)
        if found is None:
            raise ValueError(f"{path}: an HDF5 file without a format attribute: not a facemodes file")
        return found
    recorded = {f.name: f for f in formats() if f.recorded == "hdf5"}
    if name not in recorded:
        raise ValueError(f"{path}: HDF5 format {name!r} is not one facemodes knows ({', '.join(sorted(recorded))})")
    return recorded[name]


def _json(path: Path) -> Format:
    try:
        data = json.loads(path.read_text())
    except RecursionError:
        raise ValueError(f"{path}: not readable JSON (nested too deep to read)") from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not readable JSON ({exc})") from None
    name = data.get("format") if isinstance(data, dict) else None
    recorded = {f.name: f for f in formats() if f.recorded == "json"}
    if name in recorded:
        return recorded[name]
    if name is not None:
        raise ValueError(f"{path}: JSON format {name!r} is not one facemodes knows ({', '.join(sorted(recorded))})")
    found = _by_name(path, [f for f in formats() if not f.recorded])
    if found is None:
        raise ValueError(f"{path}: JSON without a facemodes format key: not a facemodes file")
    return found


def _table(path: Path) -> Format:
    try:
        with open(path, newline="") as f:
            first = f.readline().rstrip("\r\n")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable text table ({exc})") from None
    for fmt in formats():
        if fmt.first_line and first.startswith(fmt.first_line):
            return fmt
    raise ValueError(f"{path}: a CSV file facemodes does not write (header {first[:60]!r})")


def _folder(path: Path) -> Format:
    folders = sorted((f for f in formats() if f.marker), key=lambda f: f.fallback)
    for fmt in folders:
        if (path / fmt.marker).is_file() and (fmt.test is None or _passes(fmt, path)):
            return fmt
    raise ValueError(f"{path}: a folder facemodes did not write (it writes: "
                     f"{'; '.join(f'{f.kind}, holding {f.marker}' for f in folders)})")
