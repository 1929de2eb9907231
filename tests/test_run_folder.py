"""The output folder's life: one whole, labelled run or nothing; paths checked first; Ctrl-C, SIGTERM, divergence,
provenance."""

import numpy as np
import pytest

from afsmc_blocks import paper, simulate
from afsmc_blocks.controllers import ControllerSettings
from afsmc_blocks.engines.record import Record
from afsmc_blocks.errors import SimulationDivergedError

# ---------------------------------------------------------------- divergence


@pytest.mark.parametrize("engine,backend,method", [("blocks", "auto", "rk4"), ("flat", "numpy", "rk4"),
                                                   ("flat", "c", "rk4"), ("flat", "c", "dopri5")])
def test_a_divergence_carries_the_samples_up_to_the_blow_up(engine, backend, method):
    """The partial trajectory is the run's own: the same samples as a run that stops just before the blow-up."""
    net = paper.rip_network(settings=ControllerSettings(adaptive_sign="paper"))
    with pytest.raises(SimulationDivergedError) as info:
        simulate(net, 1.0, engine=engine, backend=backend, method=method, output_step=0.01)
    partial = info.value.partial
    assert partial is not None and np.isfinite(partial.outputs).all() and np.isfinite(partial.states).all()
    assert partial.t[-1] <= info.value.time < partial.t[-1] + 0.01 + 1e-12  # every sample before the blow-up
    before = simulate(net, float(partial.t[-1]), engine=engine, backend=backend, method=method, output_step=0.01)
    np.testing.assert_array_equal(partial.t, before.t)
    if method == "rk4":  # the same steps: the same numbers
        np.testing.assert_array_equal(partial.outputs, before.outputs)
        np.testing.assert_array_equal(partial.states, before.states)
    else:  # the adaptive steps near the end depend on the horizon; the samples agree to the tolerance
        np.testing.assert_allclose(partial.outputs, before.outputs, rtol=1e-5, atol=1e-6)
    assert partial.output_labels == before.output_labels and not partial.interrupted


def test_a_divergence_keeps_what_the_run_keeps():
    net = paper.rip_network(settings=ControllerSettings(adaptive_sign="paper"))
    record = Record(signals=("x1",), agents=(1, 3), links=False, states=False)
    with pytest.raises(SimulationDivergedError) as info:
        simulate(net, 1.0, engine="blocks", output_step=0.01, record=record)
    full = pytest.raises(SimulationDivergedError, simulate, net, 1.0, engine="blocks", output_step=0.01).value.partial
    partial = info.value.partial
    assert partial.output_labels == ["agent1_x1[0]", "agent3_x1[0]"]
    np.testing.assert_array_equal(partial.outputs[:, 1], full["agent3.x1[0]"])
