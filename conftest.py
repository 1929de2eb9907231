"""Session-wide test settings for the tests and the doctests of the package."""

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def compiled_kernel_cache(tmp_path_factory):
    """Kernels of the flat engine's C backend are compiled into a temporary folder, not the user's cache
    (``AFSMC_CACHE_DIR``; notebooks and other subprocesses inherit it)."""
    previous = os.environ.get("AFSMC_CACHE_DIR")
    os.environ["AFSMC_CACHE_DIR"] = str(tmp_path_factory.mktemp("afsmc_kernels"))
    yield os.environ["AFSMC_CACHE_DIR"]
    if previous is None:
        os.environ.pop("AFSMC_CACHE_DIR", None)
    else:
        os.environ["AFSMC_CACHE_DIR"] = previous
