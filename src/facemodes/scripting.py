"""Support for the workflow's thin scripts: their output and any traceback go to the rule's log."""

from __future__ import annotations

import contextlib
import sys
import traceback
from pathlib import Path


@contextlib.contextmanager
def logged(log_path):
    """Send stdout and stderr to `log_path`; on an error write it there (naming what failed) and re-raise so that
    Snakemake marks the job failed and deletes its incomplete outputs."""
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log:
        old = sys.stdout, sys.stderr
        sys.stdout = sys.stderr = log
        try:
            yield
        except Exception as exc:
            print(f"error: {exc}", file=log)
            traceback.print_exc(file=log)
            raise
        finally:
            sys.stdout, sys.stderr = old
