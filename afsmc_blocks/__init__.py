"""afsmc-blocks: synchronised adaptive fuzzy sliding-mode control of networked
under-actuated systems under communication delay, as python-control blocks.

Typical use::

    from afsmc_blocks import paper, simulate
    net = paper.quadrotor_network()          # chain 1 -> 2 -> 3, T = 0.5 s
    result = simulate(net, 15.0)             # exact delays, method of steps
    fast = simulate(net, 15.0, engine="flat")  # the same, as one vectorised right-hand side
    result["agent2.x1[0]"]                   # any named signal

The names below are imported on first use, so that ``import afsmc_blocks`` (and the ``afsmc``
command line) loads neither python-control, scipy, sympy nor matplotlib until a name needs them.
"""

from __future__ import annotations

import importlib

__all__ = ["graph", "paper", "plants", "ControllerSettings", "afsmc_controller", "exact_delay",
           "pade_delay", "FuzzyBasis", "gaussian_basis", "step_metrics", "sync_metrics", "AgentSpec",
           "Network", "build_network", "SimulationResult", "simulate", "simulate_flat", "flat_system"]
__version__ = "0.1.0"

#: Where each public name lives (a submodule, or a name in one).
_HOMES = {"graph": ("graph", None), "paper": ("paper", None), "plants": ("plants", None),
          "ControllerSettings": ("settings", "ControllerSettings"), "afsmc_controller": ("controllers", None),
          "exact_delay": ("delay", None), "pade_delay": ("delay", None), "FuzzyBasis": ("fuzzy", None),
          "gaussian_basis": ("fuzzy", None), "step_metrics": ("metrics", None), "sync_metrics": ("metrics", None),
          "AgentSpec": ("network", None), "Network": ("network", None), "build_network": ("network", None),
          "SimulationResult": ("engines", None), "simulate": ("engines", None), "simulate_flat": ("engines", None),
          "flat_system": ("flat_nlsys", None)}


def __getattr__(name: str):
    """Import a public name on first access (PEP 562)."""
    if name not in _HOMES:
        raise AttributeError(f"module 'afsmc_blocks' has no attribute {name!r}")
    module, attribute = _HOMES[name]
    value = importlib.import_module(f".{module}", __name__)
    if module != name:
        value = getattr(value, attribute or name)
    globals()[name] = value
    return value


def __dir__():
    return sorted([*globals(), *__all__])
