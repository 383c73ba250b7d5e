"""The thread pools of the libraries the package calls, held back where their idle threads would take the cores
from its own parallel work: they spin for a while after each call before they sleep."""

from __future__ import annotations

import contextlib


def on_one_thread(**select):
    """The thread pools threadpoolctl `select`s (its keywords: user_api="blas", internal_api="openblas", ...) on
    one thread for a block; without threadpoolctl (the `fast` and `live` extras), nothing changes."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:
        return contextlib.nullcontext()
    return ThreadpoolController().select(**select).limit(limits=1)


def openblas_on_one_thread():
    """numpy's OpenBLAS on one thread while PARDISO works (fem.eigen), MKL's threads left to it: the products,
    bound by memory, lose less on one thread than the solves gain (`python bench/modes.py --no-ccx --profile`,
    with and without --no-thread-limit; docs/benchmarks.md)."""
    return on_one_thread(internal_api="openblas")
