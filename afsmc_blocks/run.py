"""Run one scenario: build, simulate, measure, and write the run folder.

The run folder holds ``trajectories.csv`` (``t``, the plant's own signals of every kept agent by their names,
``agent<i>.<state>`` and ``agent<i>.<input>``, then one column per controller signal, ``agent<i>.<signal>[k]``,
and the other states), ``columns.json`` (the unit and description of every column,
:mod:`afsmc_blocks.engines.columns`), ``metrics.json`` (the contract below), the picture of the network
``network.png`` (:mod:`afsmc_blocks.network_picture`), the figures ``summary.png``, ``outputs.png``,
``inputs.png``, ``sliding.png`` and one per group of plant states such as ``attitude.png``
(:mod:`afsmc_blocks.figures`), and the plots of ``x^1`` and ``E(t)``, ``consensus.png`` and ``sync_error.png``.

``metrics.json``::

    {"scenario": str, "controller": str, "engine": str, "backend": "numpy" | "c" | null,
     "method": "rk4" | "bs23" | "dopri5", "diverged": bool, "error": str | null,
     "record": {"signals": [str] | "all", "agents": [int] | "all", "links": bool, "states": bool,
                "summary": bool},
     "agents": {"<i>": {"role": "leader" | "follower",
                        "channels": [{"rise_time": s, "t10": s, "t90": s, "overshoot_pct": %,
                                      "undershoot_pct": %, "peak": value, "settling_time": s,
                                      "iae": value·s}, ...]}},
     "sync": {"ise": value²·s, "final_error": value, "final_tracking": value, "holds": bool} | null,
     "timing": {"build_s": s, "simulate_s": s, "accuracy_s": s},
     "accuracy": {"estimated": bool, "method": str, "note": str | null,
                  "quantities": {"positions": e, "sliding": e, "weights": e},
                  "companion": {"engine": "flat", "backend": str, "method": str, "dt": s, "rtol": ..., ...},
                  "metrics": {"agents": {"<i>": [{"rise_time": e, ...}, ...]}, "sync": {"ise": e, ...}},
                  "target": e | null, "reached": bool | null, "warning": str | null,
                  "chosen": {"target": e, "chosen": {...}, "trials": [...], ...} | null}}

A channel that starts at its reference has every metric ``null``; so does a level never reached.
``agents`` has the agents whose ``x1`` was kept (``simulation.record``); ``sync`` comes from ``x1`` of
every agent or from the summary, and is ``null`` when the run kept neither.
``accuracy`` is the run's estimated global error (:mod:`afsmc_blocks.accuracy`): the largest over
samples, agents and channels per quantity (of what the run kept), and one estimate per metric
(``null`` where the companion run does not reach a level the run reaches). With
``simulation.accuracy``, ``target`` is it, ``chosen`` the settings chosen and their trials, and
``warning`` says why it was not reached.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from .accuracy import (
    AccuracyChoice,
    AccuracyEstimate,
    Integration,
    accuracy_document,
    choose_integration,
    estimate_accuracy,
    summary_line,
    target_reached,
)
from .digits import DIGITS_NOTE
from .engines import SimulationResult, resolve_backend, simulate
from .engines.memory import build_bytes, check_memory
from .engines.record import Record
from .errors import SimulationDivergedError
from .network import Network
from .plants import get_plant
from .report import format_metrics_table, plot_network, run_metrics
from .run_files import write_run_files
from .scenario import Scenario

__all__ = ["RunOutcome", "run_scenario", "metrics_document", "CHANNEL_KEYS"]

#: Keys of every channel entry in ``metrics.json``.
CHANNEL_KEYS = ("rise_time", "t10", "t90", "overshoot_pct", "undershoot_pct", "peak", "settling_time", "iae")



@dataclass
class RunOutcome:
    """What one run produced.

    Attributes
    ----------
    scenario : Scenario
    network : Network
    result : SimulationResult or None
        None when the simulation diverged.
    metrics : dict or None
        From :func:`~afsmc_blocks.report.network_metrics`.
    document : dict
        The content of ``metrics.json``.
    error : SimulationDivergedError or None
    files : list of Path
        Files written (empty when no folder was given).
    accuracy : AccuracyEstimate or None
        The run's estimated global error (:func:`~afsmc_blocks.accuracy.estimate_accuracy`).
    choice : AccuracyChoice or None
        The settings chosen for ``simulation.accuracy`` (None without a target).
    """

    scenario: Scenario
    network: Network
    result: SimulationResult | None
    metrics: dict | None
    document: dict
    error: SimulationDivergedError | None = None
    files: list = field(default_factory=list)
    accuracy: AccuracyEstimate | None = None
    choice: AccuracyChoice | None = None

    @property
    def columns(self) -> dict:
        """The unit and description of every column of ``trajectories.csv``, by column name (empty when the run
        diverged): :attr:`~afsmc_blocks.engines.result.SimulationResult.column_info`."""
        return {} if self.result is None else self.result.column_info

    @property
    def diverged(self) -> bool:
        """True when the simulation blew up."""
        return self.error is not None

    def table(self) -> str:
        """The per-agent metric table (or the divergence message)."""
        if self.metrics is None:
            return f"diverged: {self.error}"
        errors = None if self.accuracy is None else self.accuracy.metric_errors
        table = format_metrics_table(self.metrics, channel_names=channel_names(self.scenario), errors=errors)
        return table if errors is None else f"{table}\n{DIGITS_NOTE}"

    def accuracy_summary(self) -> str:
        """The run's estimated errors and, with ``simulation.accuracy``, whether the target was reached."""
        return "accuracy: none (the run diverged)" if self.accuracy is None else summary_line(self.accuracy,
                                                                                              self.choice)

    @property
    def accuracy_reached(self) -> bool | None:
        """Whether ``simulation.accuracy`` was reached (None: no target, or no estimate)."""
        if self.choice is None or self.accuracy is None:
            return None
        return target_reached(self.accuracy, self.choice.target)


def channel_names(scenario: Scenario):
    """Names of the channels of the scenario's plant in tables: the positions of a multi-channel plant
    (``x``, ``y`` for the quadrotor, whose ``x^1`` is exactly its position), None for one channel (the table
    then has no channel column).

    Parameters
    ----------
    scenario : Scenario
    """
    header = get_plant(scenario.plant).header
    if len(header.inputs) == 1:
        return None
    return header.positions or tuple(f"x1[{k}]" for k in range(len(header.inputs)))


def _record_entry(record: Record | None) -> dict:
    record = record or Record()
    return {"signals": "all" if record.signals is None else list(record.signals),
            "agents": "all" if record.agents is None else list(record.agents), "links": record.links,
            "states": record.states, "summary": record.summary}


def metrics_document(scenario: Scenario, network: Network, metrics: dict | None, timing: dict,
                     error: Exception | None = None, engine: str = "blocks", backend: str | None = None,
                     record: Record | None = None) -> dict:
    """The ``metrics.json`` content of a run.

    Parameters
    ----------
    scenario : Scenario
    network : Network
    metrics : dict or None
        From :func:`~afsmc_blocks.report.network_metrics` (None when diverged).
    timing : dict
        ``build_s`` and ``simulate_s`` wall seconds.
    error : Exception, optional
        The divergence, if any.
    engine : str
        The engine that ran.
    backend : str, optional
        The flat engine's backend that ran (``numpy`` or ``c``).
    record : Record, optional
        What the run kept (None: everything).
    """
    doc = {"scenario": scenario.name, "controller": scenario.settings.variant, "engine": engine, "backend": backend,
           "method": scenario.method, "diverged": error is not None, "error": None if error is None else str(error),
           "record": _record_entry(record), "agents": {}, "sync": None, "timing": timing}
    if metrics is not None:
        for i, channels in metrics["agents"].items():
            role = "leader" if network.graph.is_leader(i) else "follower"
            doc["agents"][str(i)] = {
                "role": role,
                "channels": [dict.fromkeys(CHANNEL_KEYS) if m is None else m.as_dict() for m in channels]}
        sync = metrics["sync"]
        if sync is not None:
            doc["sync"] = {"ise": sync.ise, "final_error": sync.final_error, "final_tracking": sync.final_tracking,
                           "holds": sync.holds}
    return doc


def run_scenario(scenario: Scenario, out_dir=None, *, progress: bool = False, engine: str | None = None,
                 backend: str = "auto", record: Record | None = None, threads: int | None = None) -> RunOutcome:
    """Build and simulate a scenario; write its run folder when ``out_dir`` is given.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario (:func:`~afsmc_blocks.scenario.load_scenario`).
    out_dir : path-like, optional
        Folder for ``trajectories.csv``, ``metrics.json`` and the plots (created).
    progress : bool
        Show a progress bar while simulating.
    engine : str, optional
        ``blocks``, ``flat`` or ``fmu`` (co-simulation of agent FMUs, communication step ``dt``);
        default: the scenario's choice.
    backend : {"auto", "numpy", "c"}
        The flat engine's backend (:func:`afsmc_blocks.simulate`); other engines take only ``auto``.
    record : Record, optional
        What the run keeps (default: the scenario's ``simulation.record``).
    threads : int, optional
        Threads of the compiled kernel (default: the scenario's ``simulation.threads``, else the cores).

    Returns
    -------
    RunOutcome
        A diverged run is returned (``outcome.diverged``), not raised; its folder then holds
        ``metrics.json`` with ``"diverged": true`` and the message, and ``network.png``.
    """
    engine = engine or scenario.resolved_engine()
    record = record if record is not None else scenario.record
    # a network too large to build is refused before it is built (the engines check the run itself)
    check_memory(build_bytes(scenario.n_agents, scenario.graph.n_links), f"building {scenario.n_agents} agents")
    t0 = time.perf_counter()
    network = scenario.build()
    t1 = time.perf_counter()
    # the backend is known before the run (a diverged run records it too); bad combinations fail here
    resolved = resolve_backend(network, backend, scenario.method) if engine == "flat" else None
    integration = Integration(scenario.method, scenario.dt, scenario.rtol, scenario.atol, scenario.max_step)
    choice = None
    if scenario.accuracy is not None:  # the step or the tolerances for the target, from trials on the flat engine
        choice = choose_integration(network, integration, scenario.accuracy, t_final=scenario.horizon,
                                    output_step=scenario.output_step, max_steps=scenario.max_steps, record=record)
        integration = choice.integration
    t_sim = time.perf_counter()
    result = metrics = error = None
    try:
        result = simulate(network, scenario.horizon, engine=engine, backend=backend, output_step=scenario.output_step,
                          progress=progress, record=record, threads=threads or scenario.threads,
                          **integration.options())
        metrics = run_metrics(network, result)
    except SimulationDivergedError as exc:
        error = exc
    t2 = time.perf_counter()
    estimate = estimate_accuracy(network, result, integration, engine=engine, metrics=metrics,
                                 companion=None if choice is None else choice.companion, record=record)
    timing = {"build_s": t1 - t0, "simulate_s": t2 - t_sim,
              "accuracy_s": (t_sim - t1) + (time.perf_counter() - t2)}
    doc = metrics_document(scenario, network, metrics, timing, error, engine, resolved, record)
    doc["accuracy"] = accuracy_document(estimate, choice)
    outcome = RunOutcome(scenario, network, result, metrics, doc, error, accuracy=estimate, choice=choice)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        outcome.files.append(out / "metrics.json")
        (out / "metrics.json").write_text(json.dumps(doc, indent=2))
        if result is not None:
            outcome.files.append(result.to_csv(out / "trajectories.csv"))
            outcome.files += plot_network(network, result, out, title=f"{scenario.name} ({scenario.settings.variant})",
                                          channel_names=channel_names(scenario))
        outcome.files += write_run_files(network, result, out, title=f"{scenario.name} ({scenario.settings.variant})")
    return outcome
