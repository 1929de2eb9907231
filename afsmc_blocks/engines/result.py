"""The result of every engine: trajectories of the diagram's outputs and states on the output grid."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..signals import display_name

__all__ = ["SimulationResult"]

#: Rows :meth:`SimulationResult.to_csv` converts to text at a time.
_CSV_ROWS = 256


@dataclass
class SimulationResult:
    """Trajectories of every diagram output and state on the output grid.

    Attributes
    ----------
    t : ndarray, shape (K,)
    outputs : ndarray, shape (K, n_outputs)
        Columns named by :attr:`output_labels` (diagram labels ``agent<i>_<signal>[k]``).
    states : ndarray, shape (K, n_states)
    step : float
        The integration step actually used (the fixed step, which divides every link delay; for an adaptive
        method the mean accepted step).
    interrupted : bool
        True if the run was stopped with Ctrl-C; the trajectories end where it stopped.
    rhs_evaluations : int
        Right-hand-side evaluations of the whole network (four per RK4 step, plus the start).
    history_bytes : int
        Memory held by the exact-delay history (bounded by the longest delay, not the horizon).
    backend : str or None
        The flat engine's backend that ran (``numpy`` or ``c``); None for the block engine.
    method : str
        The integration method: ``rk4`` (fixed step), or an adaptive pair of the flat engine
        (``bs23``, ``dopri5``; then :attr:`step` is the mean accepted step).
    steps : int
        Steps taken (accepted steps for an adaptive method).
    rejected_steps : int
        Steps an adaptive method tried and rejected (0 for ``rk4``).
    engine : str
        The engine that ran (``blocks``, ``flat``, ``fmu``, ...).
    terminated : bool
        True if a block (an FMU) asked to stop the simulation; the trajectories end at that time, with a last
        sample there.
    termination : str
        Who asked to stop, when and why (empty unless :attr:`terminated`).
    every_step : SimulationResult or None
        The metric signals at every integration step below the horizon and at the horizon (``x1`` and ``x2`` of
        the agents whose metrics are computed, and the summary's ``sync_error`` and ``tracking_error``): the
        metrics are computed on it, so that they do not depend on the output grid (docs/theory.md §11). None
        when the engine keeps none (a bare diagram, the co-simulation engine).
    """

    t: np.ndarray
    outputs: np.ndarray
    states: np.ndarray
    output_labels: list[str]
    state_labels: list[str]
    step: float
    interrupted: bool = False
    rhs_evaluations: int = 0
    history_bytes: int = 0
    backend: str | None = None
    method: str = "rk4"
    steps: int = 0
    rejected_steps: int = 0
    engine: str = "blocks"
    terminated: bool = False
    termination: str = ""
    every_step: SimulationResult | None = None
    _index: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        for k, label in enumerate(self.output_labels):
            self._index[label] = ("outputs", k)
            self._index[display_name(label)] = ("outputs", k)
        for k, label in enumerate(self.state_labels):
            self._index.setdefault(label, ("states", k))

    def __getitem__(self, name: str) -> np.ndarray:
        """One signal or state by name (``agent1.x1[0]``, ``agent1_x1[0]`` or a state label)."""
        try:
            where, k = self._index[name]
        except KeyError:
            raise KeyError(f"no signal or state '{name}'; outputs are e.g. "
                           f"{', '.join(self.output_labels[:4])}, ...") from None
        return getattr(self, where)[:, k]

    def agent_signal(self, agent: int, signal: str) -> np.ndarray:
        """All channels of an agent's signal, shape (K, n).

        Parameters
        ----------
        agent : int
            Agent number (from 1).
        signal : str
            A signal name of :data:`~afsmc_blocks.signals.AGENT_SIGNALS`.
        """
        prefix = f"agent{agent}_{signal}["
        cols = [k for k, lab in enumerate(self.output_labels) if lab.startswith(prefix)]
        if not cols:
            raise KeyError(f"agent {agent} has no signal '{signal}'")
        return self.outputs[:, cols]

    @property
    def columns(self) -> list[str]:
        """CSV column names: ``t``, every output (``agent<i>.<signal>[k]``), every state."""
        return ["t", *map(display_name, self.output_labels), *self.state_labels]

    def to_csv(self, path) -> Path:
        """Write ``t``, every output and every state as CSV; return the path.

        Parameters
        ----------
        path : path-like
            The file to write.
        """
        path = Path(path)
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.columns)
            for start in range(0, len(self.t), _CSV_ROWS):  # a block of rows at a time: bounded memory
                stop = start + _CSV_ROWS
                writer.writerows(np.column_stack([self.t[start:stop], self.outputs[start:stop],
                                                  self.states[start:stop]]).tolist())
        return path
