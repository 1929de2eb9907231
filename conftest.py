"""Session-wide test settings for the tests and the doctests of the package."""

import os
from pathlib import Path

import pytest

#: Where the tests keep compiled kernels and generated numpy functions between sessions: each is stored under a hash
#: of everything it is generated from, so a kept one can never be stale, and a second session skips sympy and gcc.
TEST_CACHE = Path(__file__).resolve().parent / "build" / "test-cache"


@pytest.fixture(scope="session", autouse=True)
def compiled_kernel_cache():
    """Kernels of the flat engine's C backend go to :data:`TEST_CACHE` (``AFSMC_CACHE_DIR``; notebooks and other
    subprocesses inherit it), not the user's cache."""
    previous = os.environ.get("AFSMC_CACHE_DIR")
    TEST_CACHE.mkdir(parents=True, exist_ok=True)
    os.environ["AFSMC_CACHE_DIR"] = str(TEST_CACHE)
    yield os.environ["AFSMC_CACHE_DIR"]
    if previous is None:
        os.environ.pop("AFSMC_CACHE_DIR", None)
    else:
        os.environ["AFSMC_CACHE_DIR"] = previous
