"""Memory pages for hlstab's runs: numpy's transparent-hugepage advice switched off.

On Linux numpy advises the kernel to back every array of 4 MB and more with
transparent huge pages (``madvise(MADV_HUGEPAGE)``).  Where the kernel's THP
``defrag`` policy is ``madvise`` (a common default), every first touch of such an
array may stall in direct memory compaction.  On the project's 2-core machine
(Firecracker VM, kernel 6.18) that makes fresh large arrays cost 3-12 ms per MB
to fill instead of 0.4 ms, and the published chart-set sweep spent 1-3 s of its
wall time in page faults (the eigenvalue arrays, their stacking, the parts and
the HDF5 write).  hlstab's hot loops run in compiled kernels on per-point data,
so huge pages give it no speed back.

`small_pages` switches the advice off for the duration of a run (and
restores it); `worker_env` does the same for local worker processes
(numpy reads ``NUMPY_MADVISE_HUGEPAGE`` at import).  A user who sets
``NUMPY_MADVISE_HUGEPAGE`` keeps their choice.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator

__all__ = ["small_pages", "worker_env"]

#: numpy's documented switch (``numpy.org/doc/stable/reference/global_state.html``)
ENV_NAME = "NUMPY_MADVISE_HUGEPAGE"


def worker_env() -> dict[str, str]:
    """Environment of local worker processes: no huge-page advice, unless the user set
    ``NUMPY_MADVISE_HUGEPAGE`` (their setting is passed on)."""
    return {ENV_NAME: os.environ.get(ENV_NAME, "0")}


@contextlib.contextmanager
def small_pages() -> Iterator[None]:
    """Inside the block, numpy allocates without the huge-page advice (unless the user set
    ``NUMPY_MADVISE_HUGEPAGE``); the previous setting is restored afterwards."""
    setter: Callable[[bool], bool] | None = None
    if ENV_NAME not in os.environ:
        import numpy._core.multiarray as multiarray

        # numpy's runtime toggle behind the environment variable (None: another numpy
        # layout, left as it is)
        setter = getattr(multiarray, "_set_madvise_hugepage", None)
    if setter is None:
        yield
        return
    previous = setter(False)
    try:
        yield
    finally:
        setter(previous)
