"""Where a plant parameter has a physical meaning: masses, lengths and gravity are positive, and so on.

Every shipped plant declares the domain of each of its parameters in its :class:`~.base.PlantHeader`
(``parameter_domains``). A scenario (file, ``--set``, per-agent values, each sweep point) whose true or
assumed parameters lie outside is refused before anything is built or simulated, with the plant,
the parameter, the value and the domain in the message (:meth:`~.base.PlantHeader.parameter_problem`).

The domains are plain data: checking them needs no sympy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ParameterDomain", "positive", "nonnegative", "real"]


@dataclass(frozen=True)
class ParameterDomain:
    """The interval a parameter's value must lie in, and what the parameter is.

    Parameters
    ----------
    what : str
        What the parameter is, for messages (``"the pole's mass"``).
    low, high : float
        The bounds (``-inf`` and ``inf`` for none).
    low_included, high_included : bool
        Whether a bound itself is allowed (never for an infinite one).
    why : str
        Why values outside make no sense, for messages (may be empty).

    Examples
    --------
    >>> mass = positive("the cart's mass")
    >>> mass.contains(1.0), mass.contains(0.0), mass.text
    (True, False, '> 0')
    """

    what: str
    low: float = -math.inf
    high: float = math.inf
    low_included: bool = False
    high_included: bool = False
    why: str = ""

    def __post_init__(self):
        if not self.low < self.high:
            raise ValueError(f"parameter domain of {self.what}: low ({self.low}) must be below high ({self.high})")

    def contains(self, value: float) -> bool:
        """Whether ``value`` is a finite number inside the domain.

        Parameters
        ----------
        value : float
        """
        if not math.isfinite(value):
            return False
        above = value >= self.low if self.low_included else value > self.low
        below = value <= self.high if self.high_included else value < self.high
        return above and below

    @property
    def text(self) -> str:
        """The domain as a reader writes it: ``> 0``, ``>= 0``, ``in (0, 1]``, ``any finite number``."""
        lower = math.isfinite(self.low)
        upper = math.isfinite(self.high)
        if lower and upper:
            return (f"in {'[' if self.low_included else '('}{self.low:g}, {self.high:g}"
                    f"{']' if self.high_included else ')'}")
        if lower:
            return f"{'>=' if self.low_included else '>'} {self.low:g}"
        if upper:
            return f"{'<=' if self.high_included else '<'} {self.high:g}"
        return "any finite number"


def positive(what: str, why: str = "") -> ParameterDomain:
    """The domain ``> 0`` (masses, lengths, inertias, gravity).

    Parameters
    ----------
    what : str
        What the parameter is.
    why : str
        Why it must be positive (optional).
    """
    return ParameterDomain(what, low=0.0, why=why)


def nonnegative(what: str, why: str = "") -> ParameterDomain:
    """The domain ``>= 0`` (drag coefficients, an inertia that may vanish).

    Parameters
    ----------
    what : str
        What the parameter is.
    why : str
        Why it cannot be negative (optional).
    """
    return ParameterDomain(what, low=0.0, low_included=True, why=why)


def real(what: str) -> ParameterDomain:
    """Any finite number (a set-point, a signed angular momentum).

    Parameters
    ----------
    what : str
        What the parameter is.
    """
    return ParameterDomain(what)
