"""Writing files so that nothing is ever half-written, and a set of files appears as a set.

One file writer (:func:`replacing`, :func:`replacing_all` for several files that belong together) and one folder
writer (:func:`replacing_dir`): everything is made under a hidden temporary name beside its final name
(``.NAME.tmp-HOST-PID.EXT``), then renamed into place. A failure, Ctrl-C or SIGTERM (Snakemake, SLURM or `timeout`
cancelling a job) removes the temporary; what a SIGKILL leaves behind is swept by the next write to that folder
(temporaries of this host whose process is gone).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import signal
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

from .format import Format

_HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname().split(".")[0]) or "host"
_TMP = re.compile(r"^\.(?P<stem>.*)\.(?:tmp|old)-(?P<host>[A-Za-z0-9-]+)-(?P<pid>\d+)(?P<suffix>\.[^.]*)?$")
MANIFEST = "facemodes-set.json"


class SetError(ValueError):
    """A folder whose files are not the set that was written together (a mixed or incomplete set)."""


def temporary_name(path, kind: str = "tmp") -> Path:
    """The hidden temporary beside `path`, same suffix (writers that go by the extension still work)."""
    path = Path(path)
    return path.with_name(f".{path.stem}.{kind}-{_HOST}-{os.getpid()}{path.suffix}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep(folder) -> list[Path]:
    """Remove the temporaries in `folder` left by killed writers (this host, process gone); returns them."""
    removed = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = _TMP.match(entry.name)
        if not m or m["host"] != _HOST or int(m["pid"]) == os.getpid() or _alive(int(m["pid"])):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        removed.append(entry)
    return removed


# SIGTERM becomes SystemExit while a temporary exists, so the `except BaseException` below removes it; the
# handler is put back when the last temporary is gone (and only replaced where nobody installed their own).
_lock = threading.Lock()
_depth = 0
_previous = None


def _on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def _cleanup_on_sigterm() -> Iterator[None]:
    global _depth, _previous
    main = threading.current_thread() is threading.main_thread()
    with _lock:
        if main and _depth == 0:
            current = signal.getsignal(signal.SIGTERM)
            _previous = current
            if current in (signal.SIG_DFL, None):
                signal.signal(signal.SIGTERM, _on_sigterm)
        _depth += main
    try:
        yield
    finally:
        with _lock:
            _depth -= main
            if main and _depth == 0 and _previous is not None:
                if signal.getsignal(signal.SIGTERM) is _on_sigterm:
                    signal.signal(signal.SIGTERM, _previous)
                _previous = None


@contextlib.contextmanager
def _cancel_held() -> Iterator[None]:
    """SIGTERM and SIGINT held back while a set's files are renamed into place: a cancel that comes between two
    renames lands after the last one, so the set is the new one whole, never part new and part old. Held by
    Python's handlers, not the thread's signal mask: the kernel may hand a process signal to any thread (numpy's
    BLAS pool has several), and Python then runs its handler in the main thread whatever that thread's mask."""
    if threading.current_thread() is not threading.main_thread():
        yield  # handlers can be set from the main thread only
        return
    caught = []
    signals = (signal.SIGTERM, signal.SIGINT)
    previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum)) for s in signals}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        for signum in dict.fromkeys(caught):
            signal.raise_signal(signum)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


@contextlib.contextmanager
def replacing_all(*paths) -> Iterator[list[Path]]:
    """Yield a temporary path beside each of `paths`; when the block succeeds rename them all into place, when it
    fails (or is cancelled) remove them all: files that belong together (a modes file and its VTU, a figure
    pair) appear together or not at all. A cancel (SIGTERM, Ctrl-C) during the renames takes effect after the
    last one."""
    paths = [Path(p) for p in paths]
    tmps = [temporary_name(p) for p in paths]
    for path in paths:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(f"{path}: cannot make its folder {path.parent} ({exc.strerror or exc})") from exc
    for folder in {p.parent for p in paths}:
        sweep(folder)
    with _cleanup_on_sigterm():
        try:
            yield tmps
            for tmp, path in zip(tmps, paths):
                if not tmp.exists():
                    raise OSError(f"{path}: the writer produced no file")
            with _cancel_held():
                for tmp, path in zip(tmps, paths):
                    os.replace(tmp, path)
        except BaseException as exc:
            for tmp in tmps:
                _remove(tmp)
            if isinstance(exc, OSError) and any(t.name in str(exc) for t in tmps):
                raise _named(exc, tmps, paths) from exc
            raise


def _named(exc: OSError, tmps, paths) -> OSError:
    """A writer's error that names the hidden temporary, told of the file the user asked for."""
    message = " ".join(str(exc).split())
    for tmp, path in zip(tmps, paths):
        message = message.replace(str(tmp), str(path)).replace(tmp.name, path.name)
    return OSError(message if str(paths[0]) in message or paths[0].name in message else f"{paths[0]}: {message}")


@contextlib.contextmanager
def replacing(path) -> Iterator[Path]:
    """Yield a temporary path beside `path` (same suffix); rename it to `path` when the block succeeds, remove it
    when it fails. Readers, and Snakemake, never see a partial file."""
    with replacing_all(path) as (tmp,):
        yield tmp


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(folder) -> Path:
    """List every file under `folder` with its size and SHA-256 (MANIFEST), so readers can tell a set written
    together from a mixed one."""
    folder = Path(folder)
    files = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST):
        files[path.relative_to(folder).as_posix()] = {"bytes": path.stat().st_size, "sha256": _digest(path)}
    manifest = folder / MANIFEST
    manifest.write_text(json.dumps({"format": "facemodes-set", "format_version": 1, "files": files}, indent=1))
    return manifest


def check_set(folder, names) -> None:
    """Raise SetError unless each of `names` in `folder` is the file its manifest lists (same size and SHA-256)."""
    folder = Path(folder)
    try:
        listed = json.loads((folder / MANIFEST).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SetError(f"{folder}: no readable {MANIFEST} (not a complete set written by facemodes; write it "
                       f"again)") from exc
    for name in names:
        path, entry = folder / name, listed.get(name)
        if entry is None:
            raise SetError(f"{path}: not part of the set {folder / MANIFEST} lists")
        if not path.is_file():
            raise SetError(f"{path}: missing from the set {folder / MANIFEST} lists")
        if path.stat().st_size != entry["bytes"] or _digest(path) != entry["sha256"]:
            raise SetError(f"{path}: not the file written with the rest of {folder} (a mixed set: another run "
                           f"replaced it, or it was copied in); write the folder again")


# Snakemake marks a directory output with this file; it is the run's, not the user's.
SNAKEMAKE_MARKER = ".snakemake_timestamp"


def foreign_files(directory) -> list[str]:
    """The files under `directory` (relative paths, hidden ones too) that its manifest does not list (all of them
    without a manifest): what replacing the folder would lose of the user's."""
    directory = Path(directory)
    try:
        listed = set(json.loads((directory / MANIFEST).read_text())["files"]) | {MANIFEST}
    except (OSError, ValueError, KeyError, TypeError):
        listed = set()
    found = []
    for path in sorted(directory.rglob("*")):
        if (path.is_dir() and not path.is_symlink()) or path.name == SNAKEMAKE_MARKER:
            continue
        rel = path.relative_to(directory).as_posix()
        if rel not in listed:
            found.append(rel)
    return found


@contextlib.contextmanager
def staging_folder(beside) -> Iterator[Path]:
    """A hidden temporary folder beside `beside` (same file system, so its files can be renamed into place),
    removed when the block ends, however it ends; one a SIGKILL leaves is swept like any temporary."""
    beside = Path(beside)
    beside.parent.mkdir(parents=True, exist_ok=True)
    sweep(beside.parent)
    tmp = temporary_name(beside, "tmp")
    with _cleanup_on_sigterm():
        _remove(tmp)
        tmp.mkdir()
        try:
            yield tmp
        finally:
            _remove(tmp)


@contextlib.contextmanager
def replacing_dir(directory, check: bool = True, manifest: bool = True) -> Iterator[Path]:
    """Yield an empty temporary folder beside `directory`; when the block succeeds write its manifest and put it
    in the place of `directory` (an earlier one is renamed aside, then removed), so the folder's files always
    come from one run. A failure or cancellation removes the temporary. An existing `directory` is replaced only
    when it holds nothing but the set its manifest lists (foreign_files): other files in it are the user's, and are
    refused rather than removed (`check` False: the caller has checked). Without `manifest`, no manifest is
    written (a format with its own marker)."""
    directory = Path(directory)
    if directory.is_dir() and check:
        foreign = foreign_files(directory)
        if foreign:
            raise FileExistsError(f"{directory}: holds other files ({', '.join(foreign[:3])}"
                                  f"{', ...' if len(foreign) > 3 else ''}); not replacing it (choose an empty or new "
                                  f"folder)")
    if directory.exists() and not directory.is_dir():
        raise FileExistsError(f"{directory}: exists and is not a folder")
    old = temporary_name(directory, "old")
    with staging_folder(directory) as tmp:
        yield tmp
        if manifest:
            write_manifest(tmp)
        moved = False
        if directory.exists():
            _remove(old)
            os.replace(directory, old)
            moved = True
        try:
            os.replace(tmp, directory)
        except BaseException:
            if moved:
                os.replace(old, directory)
            raise
        _remove(old)


# ---------------------------------------------------------------- what `facemodes info` says of a set


def _describe_manifest(path):
    listed = json.loads(Path(path).read_text())["files"]
    size = sum(entry["bytes"] for entry in listed.values())
    return [f"{len(listed)} files written together ({size / 1e6:.3g} MB): " + ", ".join(list(listed)[:8])
            + (", ..." if len(listed) > 8 else "")], {}


def _describe_set(folder):
    lines, provenance = _describe_manifest(Path(folder) / MANIFEST)
    try:
        check_set(folder, json.loads((Path(folder) / MANIFEST).read_text())["files"])
        lines.append("every file is the one written with the set")
    except SetError as exc:
        lines.append(f"not the set written: {exc}")
    return lines, provenance


FORMATS = (Format("facemodes-set", "files written as one set (their manifest)", _describe_manifest, recorded="json"),
           Format("set-folder", "a folder written as one set", _describe_set, marker=MANIFEST, fallback=True))
