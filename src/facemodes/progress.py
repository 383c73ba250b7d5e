"""Progress bars for the long stages (phantom, reconstruct, track): tqdm on the terminal, nothing elsewhere (a
rule's log, a pipe, CI), so that logs hold results, not bar redraws."""

from __future__ import annotations

import sys


def progress(iterable=None, total=None, desc: str | None = None, unit: str = "it"):
    """tqdm over `iterable` (or a bar of `total` steps to update), drawn on stderr only when it is a terminal."""
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, disable=None, leave=False,
                dynamic_ncols=True)
