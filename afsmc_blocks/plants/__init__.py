"""Under-actuated plants, each defined once symbolically (see :mod:`.base`).

``docs/new_plant.md`` shows how to add one: a module with a :class:`PlantDefinition`, passed to
:func:`derive`, and a line in the registry below.
"""

from .base import DomainBound, Plant, PlantDefinition, PlantHeader, derive, derive_on_demand
from .block import plant_block, plant_output_names
from .cartpole_model import CARTPOLE_PARAMETERS, cartpole
from .inertia_wheel_model import INERTIA_WHEEL_FUZZY_SCALE, INERTIA_WHEEL_GAMMA, INERTIA_WHEEL_PARAMETERS, inertia_wheel
from .parameter_domains import ParameterDomain
from .quadrotor_model import QUADROTOR_PARAMETERS, quadrotor
from .rip_model import RIP_PARAMETERS, rip
from .tora_model import TORA_GAMMA, TORA_PARAMETERS, tora

__all__ = ["Plant", "PlantDefinition", "PlantHeader", "DomainBound", "ParameterDomain", "derive", "derive_on_demand",
           "rip", "quadrotor", "inertia_wheel", "tora",
           "cartpole", "RIP_PARAMETERS", "QUADROTOR_PARAMETERS", "INERTIA_WHEEL_PARAMETERS", "TORA_PARAMETERS",
           "CARTPOLE_PARAMETERS", "INERTIA_WHEEL_GAMMA", "INERTIA_WHEEL_FUZZY_SCALE", "TORA_GAMMA", "get_plant",
           "PLANT_NAMES", "plant_block", "plant_output_names"]

_FACTORIES = {"rip": rip, "quadrotor": quadrotor, "inertia_wheel": inertia_wheel, "tora": tora,
              "cartpole": cartpole}
#: The names :func:`get_plant` (and a scenario's ``plant.name``) knows.
PLANT_NAMES = tuple(_FACTORIES)


def get_plant(name: str) -> Plant:
    """The plant registered under ``name``.

    Parameters
    ----------
    name : str
        ``"rip"``, ``"quadrotor"``, ``"inertia_wheel"``, ``"tora"`` or ``"cartpole"``.

    Returns
    -------
    Plant

    Raises
    ------
    KeyError
        With the list of known plants, if ``name`` is not one of them.
    """
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise KeyError(f"unknown plant '{name}'; known plants: {', '.join(_FACTORIES)}") from None
    return factory()
