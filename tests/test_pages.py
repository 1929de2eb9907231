"""Networks are built and simulated without numpy's huge-page advice (afsmc_blocks/pages.py), and it is put back."""

import numpy as np
import pytest

from afsmc_blocks import pages, simulate
from support import fmi_small_network

_core = getattr(np, "_core", None) or np.core
numpy_advice = _core.multiarray._get_madvise_hugepage
set_numpy_advice = _core.multiarray._set_madvise_hugepage


@pytest.fixture
def advice(monkeypatch):
    """numpy's advice as it was is put back after the test; the environment does not choose it."""
    monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE", raising=False)
    before = numpy_advice()
    yield
    set_numpy_advice(before)


@pytest.mark.parametrize("before", [True, False])
def test_the_advice_is_off_inside_and_as_it_was_after(advice, before):
    set_numpy_advice(before)
    with pages.ordinary_pages():
        assert numpy_advice() is False
        big = np.zeros(1 << 20)  # 8 MiB: an array numpy would advise onto huge pages
    assert big.sum() == 0.0 and numpy_advice() is before
    with pytest.raises(RuntimeError), pages.ordinary_pages():
        raise RuntimeError("a failed block puts the advice back too")
    assert numpy_advice() is before


def test_the_environment_variable_is_the_users_choice(advice, monkeypatch):
    set_numpy_advice(True)
    monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
    with pages.ordinary_pages():
        assert numpy_advice() is True


def test_building_and_simulating_run_on_ordinary_pages(advice, monkeypatch):
    set_numpy_advice(True)
    seen = []
    real = pages._switch()

    def recording(enabled):
        seen.append(enabled)
        return real(enabled)

    monkeypatch.setattr(pages, "_switch", lambda: recording)
    network = fmi_small_network()
    assert seen == [False, True]
    simulate(network, 0.01, engine="flat", backend="numpy")
    assert seen == [False, True, False, True] and numpy_advice() is True
