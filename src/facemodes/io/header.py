"""The header every facemodes file starts with: its format name and version, then the attributes it records
(provenance, units, parameters). One helper for HDF5 attributes and for JSON objects alike."""

from __future__ import annotations


def write_header(target, format_name: str, version: int, attrs: dict | None = None) -> None:
    """`format`, `format_version`, then `attrs` in their order, into an HDF5 file's (or dataset's) `.attrs` or a
    dict that becomes a JSON file."""
    target["format"], target["format_version"] = format_name, version
    for key, value in (attrs or {}).items():
        target[key] = value


def is_format(attrs, format_name: str, version: int | None = None) -> bool:
    """Whether a header names `format_name` (and `version`, when given)."""
    return attrs.get("format") == format_name and (version is None or attrs.get("format_version") == version)
