"""The python-control block of a plant, derived from its symbolic definition."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..roles import BlockRole
from .base import Plant

if TYPE_CHECKING:
    import control as ct

__all__ = ["plant_block", "plant_output_names"]


def plant_output_names(plant: Plant) -> list[str]:
    """Outputs of a plant block: ``x1[k]..x4[k]`` then ``w[j]``."""
    n = plant.n
    return [f"x{k}[{c}]" for k in range(1, 5) for c in range(n)] + [
        f"w[{j}]" for j in range(len(plant.measured_names))]


def plant_block(plant: Plant, *, name: str, parameters: Mapping[str, float] | None = None,
                model_parameters: Mapping[str, float] | None = None,
                agent: int | None = None, initial_state=None) -> ct.NonlinearIOSystem:
    """A plant as a python-control block: original-model states, cascaded outputs.

    The physics use the *true* ``parameters``. What the agent computes from its
    measurements — the cascaded coordinates, the measured signals ``w`` and any inner
    loop (the quadrotor's altitude/yaw autopilot) — uses ``model_parameters``.

    Parameters
    ----------
    plant : Plant
    name : str
        Block name (no dots).
    parameters : mapping, optional
        True parameter overrides.
    model_parameters : mapping, optional
        Assumed parameter overrides (default: the true parameters).
    agent : int, optional
        The agent number, used in error messages of the simulation engine.
    initial_state : array_like, optional
        Where the plant starts (original coordinates; default zeros).

    Returns
    -------
    control.NonlinearIOSystem
        States :attr:`Plant.state_names`, inputs ``u[k]``, outputs :func:`plant_output_names`;
        no direct feedthrough. ``block.role`` is its :class:`~afsmc_blocks.roles.BlockRole`
        (kind ``plant``, with the agent, the initial state and the model's domain check).

    Examples
    --------
    >>> from afsmc_blocks.plants import rip
    >>> block = plant_block(rip(), name="plant1")
    >>> block.state_labels, block.output_labels
    (['q1', 'p1', 'q2', 'p2'], ['x1[0]', 'x2[0]', 'x3[0]', 'x4[0]'])
    """
    import control as ct

    p_true = plant.parameter_vector(parameters)
    p_model = plant.parameter_vector(model_parameters if model_parameters is not None else parameters)

    def update(t, z, u, params):
        return plant.dynamics(z, u, p_true, p_model)

    def output(t, z, u, params):
        return np.concatenate([plant.to_cascaded(z, p_model), plant.measured(z, p_model)])

    block = ct.nlsys(update, output, inputs=[f"u[{c}]" for c in range(plant.n)],
                     outputs=plant_output_names(plant), states=list(plant.state_names),
                     name=name, params={})
    block.direct_feedthrough = False
    block.role = BlockRole(kind="plant", agent=agent,
                           initial_state=None if initial_state is None else np.asarray(initial_state, dtype=float),
                           domain_violation=plant.domain_violation)
    return block
