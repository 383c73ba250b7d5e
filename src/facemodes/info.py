"""`facemodes info`: what a facemodes file is (its format and version), what it holds, and what made it.

The file is looked up in the one registry of formats (facemodes.io.registry: every io module declares its formats
beside its reader and writer) and described by its format, with that format's own reader: a file that `info`
describes is one the pipeline reads, and a broken one gets that reader's error. Provenance: the HDF5 files'
attributes (the package and library versions, the configuration's checksum, the inputs they were made from); the
rig file's backend, board and views.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class FileInfo:
    path: str
    kind: str  # in the user's words: "rig", "modes", "coordinates", ...
    format: str = ""
    format_version: int | None = None
    summary: list[str] = field(default_factory=list)
    provenance: dict = field(default_factory=dict)

    def text(self) -> str:
        head = f"{self.path}: {self.kind}"
        if self.format:
            head += f" ({self.format}" + (f", version {self.format_version})" if self.format_version is not None
                                          else ")")
        lines = [head] + [f"  {s}" for s in self.summary]
        if self.provenance:
            lines.append("  provenance:")
            lines += [f"    {k}: {v}" for k, v in sorted(self.provenance.items())]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"path": self.path, "kind": self.kind, "format": self.format, "format_version": self.format_version,
                "summary": self.summary, "provenance": self.provenance}


def describe(path) -> FileInfo:
    """What the facemodes file (or folder) at `path` is; ValueError, one line naming it, when it is none."""
    try:
        return _describe(Path(path))
    except (KeyError, IndexError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: a facemodes file with a part missing or malformed ({type(exc).__name__}: "
                         f"{exc})") from None


def _describe(path: Path) -> FileInfo:
    from .io import registry

    fmt = registry.find(path)
    summary, provenance = fmt.describe(path)
    head = registry.header(path, fmt)
    version = head.get("format_version")
    return FileInfo(str(path), fmt.kind, head.get("format", ""), None if version is None else int(version),
                    list(summary), dict(provenance))
