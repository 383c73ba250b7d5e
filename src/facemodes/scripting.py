"""Support for the workflow's thin scripts: their output and any traceback go to the rule's log."""

from __future__ import annotations

import contextlib
import os
import sys
import traceback
from pathlib import Path


@contextlib.contextmanager
def logged(log_path):
    """Send stdout and stderr to `log_path`, the process' file descriptors 1 and 2 too: compiled libraries
    (pycolmap's glog, OpenCV, PyMeshLab) write there, not to sys.stderr, and their lines belong in the rule's log,
    not on the workflow's console. On an error write it there (naming what failed) and re-raise so that Snakemake
    marks the job failed and deletes its incomplete outputs."""
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w", buffering=1) as log:
        old = sys.stdout, sys.stderr
        for stream in old:
            stream.flush()
        saved = {fd: os.dup(fd) for fd in (1, 2)}
        for fd in saved:
            os.dup2(log.fileno(), fd)
        sys.stdout = sys.stderr = log
        try:
            yield
        except Exception as exc:
            print(f"error: {exc}", file=log)
            traceback.print_exc(file=log)
            raise
        finally:
            log.flush()
            sys.stdout, sys.stderr = old
            for fd, copy in saved.items():
                os.dup2(copy, fd)
                os.close(copy)
