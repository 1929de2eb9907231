"""Large arrays on ordinary pages: numpy's advice to back them with huge pages can stall their first use.

On Linux numpy marks every array of 4 MiB or more ``MADV_HUGEPAGE``. Where the kernel's transparent huge
pages are set to ``defrag = madvise`` (a common default), the first touch of such memory compacts memory
synchronously until a huge page is free; on a machine whose memory is fragmented (a long-running virtual
machine with a full page cache) that costs about 20 ms per MiB, 16 s for the 800 MB of a run of 10^5
agents (numpy's tracker describes it in gh-31590, "Setting MADV_HUGEPAGE on heap allocations can adversely
affect the behavior of later allocations"). Measured here for 10^5 quadrotors on a star: building the
network 4.5 s with the advice and 2.4 s without, and the same run over 1 s of dopri5 on one thread 76.0 s
and 65.5 s, the steps themselves no slower without huge pages. :func:`ordinary_pages` turns numpy's advice off while a
network is built and simulated, and puts back what it was; the environment variable
``NUMPY_MADVISE_HUGEPAGE``, when set, is the user's choice and is left alone. The advice is one switch for the
whole process: a thread that allocates while another is inside :func:`ordinary_pages` gets ordinary pages too
(a matter of speed only, never of results).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import numpy as np

__all__ = ["ordinary_pages"]


def _switch():
    """numpy's setter of the huge-page advice (private, the one the variable sets at import), or None."""
    core = getattr(np, "_core", None) or getattr(np, "core", None)
    return getattr(getattr(core, "multiarray", None), "_set_madvise_hugepage", None)


@contextlib.contextmanager
def ordinary_pages() -> Iterator[None]:
    """Within the block, arrays numpy allocates are not advised onto huge pages.

    Nothing changes when ``NUMPY_MADVISE_HUGEPAGE`` is set or this numpy has no such advice.
    """
    switch = _switch()
    if switch is None or "NUMPY_MADVISE_HUGEPAGE" in os.environ:
        yield
        return
    previous = switch(False)
    try:
        yield
    finally:
        switch(previous)
