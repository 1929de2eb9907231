"""Helpers and constants that test modules import (``from support import ...``); fixtures stay in conftest.py.

``tests/`` is on ``sys.path`` through pytest's ``pythonpath`` setting (pyproject.toml), so this module is
found by name whatever the import mode, unlike ``conftest`` (there is a root conftest.py too).
"""

from afsmc_blocks import graph
from afsmc_blocks.network import AgentSpec, build_network
from afsmc_blocks.plants import rip

#: The FMU tests' native reference run: horizon, step (the FMUs' default rk4_step) and output spacing.
FMI_HORIZON, FMI_DT, FMI_OUT = 1.6, 1e-3, 0.04


def fmi_small_network(graph_=None, reference=(0.0,), settings=None):
    """Three pendulums near upright, chain 1 -> 2 -> 3, T = 0.2 s (a mild transient)."""
    agents = [AgentSpec(rip(), z) for z in ({"q1": 0.02, "q2": 0.01}, {"q1": -0.02, "q2": -0.01},
                                            {"q1": 0.01, "q2": 0.02})]
    return build_network(graph_ or graph.chain(3), agents, reference=list(reference), delay=0.2, settings=settings)
