"""What a run keeps: all outputs and states, some signals of some agents, or statistics over the agents.

A network of 10^5 agents has millions of outputs and states; stored at every sample they take
gigabytes. :class:`Record` says what to keep: the agent signals (``x1``, ``s``, ...), the agents,
the link outputs, the states, and the *summary*: statistics over all agents at every sample,

* ``x1_mean[k]``, ``x1_min[k]``, ``x1_max[k]``: the mean, smallest and largest ``x^1`` of channel k;
* ``sync_error``: ``E(t) = (sum_{i != 1} ||x_i^1 - x_1^1||^2)^(1/2)``, the synchronisation error against
  agent 1 of docs/theory.md §11;
* ``tracking_error``: ``max_i ||x_i^1 - x_d||_inf``;
* ``u_absmax``, ``s_absmax``: the largest ``|u|`` and ``|s|`` over agents and channels.

The plant's own signals by name (``agent2.theta``, ``agent2.u3``: :mod:`afsmc_blocks.engines.columns`) follow
what is kept: a kept agent's plant states are named when the record keeps states, its inputs when it keeps
``u``. The summary keeps no per-agent column; its statistics have units and descriptions as every column does.

The compiled engines keep only what is asked for (:class:`RecordPlan`: column indices into the full
output row and the state, and the summary computed in C at every sample); the other engines run in
full and :func:`select` cuts their result down the same way, so that every engine gives the same
columns. :func:`summary_columns` is the reference computation of the summary from full trajectories.

Besides the samples, every engine keeps the *metric signals* at every integration step
(:attr:`~afsmc_blocks.engines.result.SimulationResult.every_step`, :func:`every_step_columns`): ``x1``
and its derivative ``x2`` of the agents whose ``x1`` is kept, and with a summary its ``sync_error``,
``tracking_error`` and the slope of ``E^2`` (:data:`EVERY_STEP_SUMMARY`). That is channels x agents x
steps, so a large network keeps the summary's three columns only.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..signals import AGENT_SIGNALS, signal_label
from .result import SimulationResult

__all__ = ["Record", "RecordPlan", "plan_record", "select", "summary_labels", "summary_columns", "SUMMARY_SIGNALS",
           "RECORD_WORDS", "EVERY_STEP_SIGNALS", "EVERY_STEP_SUMMARY", "metric_agents", "every_step_columns"]

#: The statistics of the summary, per channel (``x1_*``) or over all channels (the others).
SUMMARY_SIGNALS = ("x1_mean", "x1_min", "x1_max", "sync_error", "tracking_error", "u_absmax", "s_absmax")
#: The words a record list may hold besides agent signal names.
RECORD_WORDS = ("states", "links", "summary")
#: The agent signals kept at every integration step for the metrics: ``x1`` and its derivative ``x2``
#: (docs/theory.md §2), which the crossings and integrals interpolate with.
EVERY_STEP_SIGNALS = ("x1", "x2")
#: The summary columns kept at every integration step when a run keeps the summary: ``E``, the tracking error and
#: ``d(E^2)/dt = 2 sum_{i != 1} (x_i^1 - x_1^1)·(x_i^2 - x_1^2)``, the slope the ISE's Hermite cubic needs.
EVERY_STEP_SUMMARY = ("sync_error", "tracking_error", "sync_error_sq_rate")


@dataclass(frozen=True)
class Record:
    """What a run keeps.

    Attributes
    ----------
    signals : tuple of str or None
        Agent signals kept (names of :data:`~afsmc_blocks.signals.AGENT_SIGNALS`); None: all of them.
    agents : tuple of int or None
        The agents (numbered from 1) whose signals and states are kept; None: all.
    links : bool
        Keep what every link delivered (``link<j>to<i>_<field>[k]``).
    states : bool
        Keep the state trajectories (of the kept agents).
    summary : bool
        Keep the statistics over all agents (:data:`SUMMARY_SIGNALS`).
    """

    signals: tuple | None = None
    agents: tuple | None = None
    links: bool = True
    states: bool = True
    summary: bool = False

    def __post_init__(self):
        if self.signals is not None:
            signals = tuple(self.signals)
            unknown = [s for s in signals if s not in AGENT_SIGNALS]
            if unknown:
                raise ValueError(f"unknown signal(s) {unknown} to record; agent signals are {', '.join(AGENT_SIGNALS)}"
                                 f" (and the words {', '.join(RECORD_WORDS)})")
            object.__setattr__(self, "signals", tuple(s for s in AGENT_SIGNALS if s in signals))
        if self.agents is not None:
            agents = tuple(int(a) for a in self.agents)
            if not agents or min(agents) < 1 or len(set(agents)) != len(agents):
                raise ValueError(f"the agents to record must be distinct numbers from 1, got {list(self.agents)}")
            object.__setattr__(self, "agents", tuple(sorted(agents)))

    @classmethod
    def of(cls, words: str | Sequence[str], agents: Sequence[int] | None = None) -> Record:
        """A record from the words a scenario uses: ``"all"``, ``"summary"``, or a list of agent signal names and
        ``states``, ``links``, ``summary``.

        Parameters
        ----------
        words : str or sequence of str
        agents : sequence of int, optional
            The agents to keep (None: all).

        Raises
        ------
        ValueError
            For an unknown word.

        Examples
        --------
        >>> Record.of(["s", "x1", "summary"])
        Record(signals=('x1', 's'), agents=None, links=False, states=False, summary=True)
        """
        if isinstance(words, str):
            if words == "all":
                return cls(agents=None if agents is None else tuple(agents))
            if words == "summary":
                return cls(signals=(), links=False, states=False, summary=True)
            raise ValueError(f"record '{words}' is not 'all', 'summary' or a list of signals")
        words = list(words)
        signals = tuple(w for w in words if w not in RECORD_WORDS)
        return cls(signals=signals, agents=None if agents is None else tuple(agents), links="links" in words,
                   states="states" in words, summary="summary" in words)

    @property
    def everything(self) -> bool:
        """True when nothing is left out and no summary is added (a run's full result)."""
        return self.signals is None and self.agents is None and self.links and self.states and not self.summary

    def check_agents(self, n_agents: int) -> None:
        """Raise ``ValueError`` when an agent to record is not in a network of ``n_agents``.

        Parameters
        ----------
        n_agents : int
        """
        if self.agents is not None and max(self.agents) > n_agents:
            raise ValueError(f"agent {max(self.agents)} is to be recorded, but the network has {n_agents} agents")


def metric_agents(record: Record | None, n_agents: int) -> list[int]:
    """The agents whose metrics a run computes: those whose ``x1`` it keeps.

    Parameters
    ----------
    record : Record or None
        None: everything.
    n_agents : int
        Agents of the network.
    """
    record = record or Record()
    if record.signals is not None and "x1" not in record.signals:
        return []
    return list(range(1, n_agents + 1)) if record.agents is None else sorted(set(record.agents))


def every_step_columns(output_labels: Sequence[str],
                       agents: Sequence[int] | None = None) -> tuple[np.ndarray, list[str]]:
    """Where the metric signals (:data:`EVERY_STEP_SIGNALS`) of ``agents`` are in an output row, and their labels.

    Parameters
    ----------
    output_labels : sequence of str
        The labels of the row (``agent<i>_<signal>[k]``, ...).
    agents : sequence of int, optional
        The agents (from 1); default every agent with an output ``agent<i>_x1[0]``.

    Returns
    -------
    columns : ndarray of int
    labels : list of str
        Agent by agent, ``x1`` then ``x2``, channel by channel; agents without those outputs are left out.
    """
    index = {label: k for k, label in enumerate(output_labels)}
    if agents is None:
        agents = sorted({int(m.group(1)) for label in output_labels if (m := _AGENT_X1.match(label))})
    columns, labels = [], []
    for i in agents:
        for name in EVERY_STEP_SIGNALS:
            c = 0
            while signal_label(i, name, c) in index:
                columns.append(index[signal_label(i, name, c)])
                labels.append(signal_label(i, name, c))
                c += 1
    return np.asarray(columns, dtype=int), labels


_AGENT_X1 = re.compile(r"agent(\d+)_x1\[0\]$")


def _every_step(result: SimulationResult | None, record: Record, n_agents: int, reference) -> SimulationResult | None:
    """The metric signals of a full run cut down to what ``record`` keeps, with the summary's sync columns."""
    if result is None:
        return None
    columns, labels = every_step_columns(result.output_labels, metric_agents(record, n_agents))
    values = result.outputs[:, columns]
    if record.summary:
        n = len(np.asarray(reference).reshape(-1))
        index = {label: k for k, label in enumerate(result.output_labels)}
        x1, x2 = (result.outputs[:, [[index[signal_label(i, name, c)] for c in range(n)]
                                     for i in range(1, n_agents + 1)]].transpose(1, 0, 2) for name in ("x1", "x2"))
        error = np.sqrt(((x1[1:] - x1[:1]) ** 2).sum(axis=(0, 2)))
        tracking = np.abs(x1 - np.asarray(reference, dtype=float)).max(axis=(0, 2))
        rate = 2 * ((x1[1:] - x1[:1]) * (x2[1:] - x2[:1])).sum(axis=(0, 2))
        values = np.column_stack([values, error, tracking, rate])
        labels = [*labels, *EVERY_STEP_SUMMARY]
    return SimulationResult(t=result.t, outputs=values, states=result.states[:, :0], output_labels=labels,
                            state_labels=[], step=result.step, interrupted=result.interrupted, engine=result.engine)


def summary_labels(n: int) -> list[str]:
    """The columns of the summary of an n-channel network, in order.

    Parameters
    ----------
    n : int
        Channels.

    Examples
    --------
    >>> summary_labels(1)
    ['x1_mean[0]', 'x1_min[0]', 'x1_max[0]', 'sync_error', 'tracking_error', 'u_absmax', 's_absmax']
    """
    return ([f"x1_{stat}[{k}]" for stat in ("mean", "min", "max") for k in range(n)]
            + ["sync_error", "tracking_error", "u_absmax", "s_absmax"])


def summary_columns(x1: np.ndarray, u: np.ndarray, s: np.ndarray, reference) -> np.ndarray:
    """The summary at every sample, from the trajectories of all agents (the reference computation).

    Parameters
    ----------
    x1, u, s : ndarray, shape (N, K, n)
        ``x^1``, ``u`` and ``s`` of every agent (agent 1 first) at K samples.
    reference : array_like, shape (n,)
        ``x_d``.

    Returns
    -------
    ndarray, shape (K, 3n + 4)
        In the order of :func:`summary_labels`.
    """
    x1, u, s = (np.asarray(a, dtype=float) for a in (x1, u, s))
    error = np.sqrt(((x1[1:] - x1[:1]) ** 2).sum(axis=(0, 2)))
    tracking = np.abs(x1 - np.asarray(reference, dtype=float)).max(axis=(0, 2))
    return np.column_stack([x1.mean(axis=0), x1.min(axis=0), x1.max(axis=0), error, tracking,
                            np.abs(u).max(axis=(0, 2)), np.abs(s).max(axis=(0, 2))])


@dataclass(frozen=True)
class RecordPlan:
    """A :class:`Record` laid out on a flattened network: which columns of the full output row and which states.

    Attributes
    ----------
    record : Record
    output_columns : ndarray of int or None
        Positions in the full output row of the kept outputs (None: all, in order).
    state_columns : ndarray of int or None
        Positions in the state of the kept states (None: all).
    output_labels, state_labels : list of str
        Their labels; the summary's (:func:`summary_labels`) follow the outputs.
    n_summary : int
        Number of summary columns (0 without a summary).
    """

    record: Record
    output_columns: np.ndarray | None
    state_columns: np.ndarray | None
    output_labels: list
    state_labels: list
    n_summary: int

    @property
    def n_outputs(self) -> int:
        """Columns of the stored outputs (the kept outputs and the summary)."""
        return len(self.output_labels)

    @property
    def n_states(self) -> int:
        """Columns of the stored states."""
        return len(self.state_labels)


def plan_record(model, record: Record | None) -> RecordPlan:
    """Lay ``record`` out on a flattened network (:class:`~afsmc_blocks.engines.flat_model.FlatNetwork`).

    Parameters
    ----------
    model : FlatNetwork
    record : Record or None
        None: everything.

    Returns
    -------
    RecordPlan
    """
    record = record or Record()
    record.check_agents(model.n_agents)
    if record.everything:
        return RecordPlan(record, None, None, model.output_labels, model.state_labels, 0)
    agents = range(1, model.n_agents + 1) if record.agents is None else record.agents
    signals = AGENT_SIGNALS if record.signals is None else record.signals
    n = model.n
    columns, labels = [], []
    for i in agents:
        m = int(model.measured[i - 1])
        position = int(model.output_offset[i - 1])
        for name in AGENT_SIGNALS:
            count = m if name == "w" else n
            if name in signals:
                columns.append(np.arange(position, position + count))
                labels += [signal_label(i, name, c) for c in range(count)]
            position += count
    if record.links:
        columns.append(np.arange(model.link_out, model.n_outputs))
        labels += [label for k in range(len(model.links)) for label in model.link_output_labels(k)]
    state_columns, state_labels = [], []
    if record.states:
        for i in agents:
            start = int(model.state_offset[i - 1])
            state_columns.append(np.arange(start, start + model.plant_states[i - 1] + model.controller_states[i - 1]))
            state_labels += model.agent_state_labels(i)
        if record.agents is None and model.n_states > model.agent_states:  # Padé link states
            state_columns.append(np.arange(model.agent_states, model.n_states))
            state_labels += model.state_labels[model.agent_states:]
    summary = summary_labels(n) if record.summary else []
    return RecordPlan(record, np.concatenate(columns).astype(int) if columns else np.zeros(0, dtype=int),
                      np.concatenate(state_columns).astype(int) if state_columns else np.zeros(0, dtype=int),
                      labels + summary, state_labels, len(summary))


def select(result: SimulationResult, record: Record | None, n_agents: int, reference) -> SimulationResult:
    """Cut a full result down to what ``record`` keeps (the engines that always run in full).

    Parameters
    ----------
    result : SimulationResult
        A full result of a network (outputs ``agent<i>_<signal>[k]``, ``link<j>to<i>_...``).
    record : Record or None
        None: the result as it is.
    n_agents : int
        Agents of the network.
    reference : array_like
        ``x_d`` (for the summary).

    Returns
    -------
    SimulationResult
    """
    if record is None or record.everything:
        return result
    record.check_agents(n_agents)
    agents = set(range(1, n_agents + 1) if record.agents is None else record.agents)
    signals = set(AGENT_SIGNALS if record.signals is None else record.signals)
    outputs = []
    for k, label in enumerate(result.output_labels):
        head, _, tail = label.partition("_")
        if head.startswith("agent") and head[5:].isdigit():
            if int(head[5:]) in agents and tail.partition("[")[0] in signals:
                outputs.append(k)
        elif label.startswith("link") and record.links:
            outputs.append(k)
    states = []
    if record.states:
        owned = {f"{kind}{i}_" for i in agents for kind in ("plant", "afsmc")}
        for k, label in enumerate(result.state_labels):
            block = label[:label.index("_") + 1] if "_" in label else label
            if block in owned or (record.agents is None and label.startswith("link")):
                states.append(k)
    values = result.outputs[:, outputs]
    labels = [result.output_labels[k] for k in outputs]
    if record.summary:
        n = len(np.asarray(reference).reshape(-1))
        index = {label: k for k, label in enumerate(result.output_labels)}
        per_agent = [result.outputs[:, [[index[signal_label(i, name, c)] for c in range(n)]
                                        for i in range(1, n_agents + 1)]].transpose(1, 0, 2)
                     for name in ("x1", "u", "s")]
        values = np.column_stack([values, summary_columns(*per_agent, reference)])
        labels += summary_labels(n)
    return SimulationResult(t=result.t, outputs=values, states=result.states[:, states], output_labels=labels,
                            state_labels=[result.state_labels[k] for k in states], step=result.step,
                            interrupted=result.interrupted, rhs_evaluations=result.rhs_evaluations,
                            history_bytes=result.history_bytes, backend=result.backend, method=result.method,
                            steps=result.steps, rejected_steps=result.rejected_steps, engine=result.engine,
                            terminated=result.terminated, termination=result.termination,
                            every_step=_every_step(result.every_step, record, n_agents, reference))
