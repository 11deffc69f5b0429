"""One BLAS thread for the small dense products of the fits."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache

import numpy  # noqa: F401  (loads numpy's BLAS before the scan)
import scipy.linalg  # noqa: F401  (and scipy's)
from threadpoolctl import ThreadpoolController


@cache
def _controller() -> ThreadpoolController:
    # scanning the loaded libraries costs milliseconds, too much per fit: once per process
    return ThreadpoolController()


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with every loaded BLAS on one thread (restored afterwards).

    The small products of the solvers gain nothing from threads and would compete with
    the joblib workers of a sweep.
    """
    with _controller().limit(limits=1, user_api="blas"):
        yield
