"""Where a command may write, checked before its work starts: never over one of its own inputs, and only into a
folder it can write in (a read-only or full target is refused up front, not after the computation).

`check_outputs` is the one place every `facemodes` command passes through (cli.main, from the options each
subcommand marks as outputs); the workflow's rules need no such check, since Snakemake refuses a rule whose
output is one of its inputs and makes the output folders itself."""

from __future__ import annotations

import errno
import os
from pathlib import Path

from .atomic import temporary_name

# The probe writes this much: a target with less free space than this fails here, before the work, not after it.
PROBE_BYTES = 1 << 20


class OutputError(ValueError):
    """An output that would overwrite an input, or two outputs that are one file."""


def _inside(path: Path, folder: Path) -> bool:
    return path != folder and folder in path.parents


def _same(a: Path, b: Path) -> bool:
    if a == b:
        return True
    try:
        return os.path.samefile(a, b)  # a hard link or another spelling of one file
    except OSError:
        return False


def check_outputs(inputs: dict[str, list[Path]], outputs: dict[str, tuple[Path, bool]]) -> None:
    """Refuse outputs that would harm an input. `inputs`: each argument's name and its paths; `outputs`: each
    option's name, its path and whether it is a folder the command replaces as a whole. OutputError, one line
    naming the option, the path and the input it would harm."""
    ins = [(name, Path(p), Path(p).resolve()) for name, paths in inputs.items() for p in paths if p is not None]
    seen = {}
    for flag, (out, is_folder) in outputs.items():
        target = Path(out).resolve()
        for name, given, resolved in ins:
            if _same(target, resolved):
                raise OutputError(f"{flag} {out}: is the input {name} ({given}); facemodes never writes over its "
                                  "inputs: choose another path")
            if resolved.is_dir() and _inside(target, resolved) and target.exists():
                raise OutputError(f"{flag} {out}: would replace a file of the input folder {given} ({name}): "
                                  "choose a path outside it")
            if is_folder and _inside(resolved, target):
                raise OutputError(f"{flag} {out}: the folder would be replaced, and it holds the input {name} "
                                  f"({given}): choose another folder")
        for other, path in seen.items():
            if target == path:
                raise OutputError(f"{flag} {out}: is also {other}: give each output its own path")
        seen[flag] = target


def probe_folder(flag: str, out) -> None:
    """Make `out`'s folder and write (then remove) PROBE_BYTES there, as the command's own temporaries will be: an
    OSError naming the option and the folder when that cannot be done (read-only, full, not a folder)."""
    out = Path(out)
    folder = out.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"{flag} {out}: cannot make its folder {folder} ({exc.strerror or exc})") from None
    probe = temporary_name(folder / "probe", "tmp")
    try:
        with open(probe, "wb") as f:
            f.write(bytes(PROBE_BYTES))
            f.flush()
            os.fsync(f.fileno())  # a file system that defers allocation reports a full disk here, not at write
    except OSError as exc:
        reason = ("no space left" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else
                  f"the process' file size limit, ulimit -f, is under {PROBE_BYTES >> 20} MiB"
                  if exc.errno == errno.EFBIG else exc.strerror or str(exc))
        raise OSError(f"{flag} {out}: cannot write in {folder} ({reason})") from None
    finally:
        try:
            probe.unlink()
        except OSError:
            pass
