"""The ``afsmc`` command line: run scenarios and reproduce the paper.

Exit codes: 0 success, 2 bad input (nothing is written; also an output path that cannot be written,
checked before any work), 3 the simulation diverged (the run folder holds the trajectories up to the
blow-up), 4 a run that did not reach its requested accuracy (``--accuracy``, ``simulation.accuracy``;
everything is written and metrics.json says how far it got), 1 a sweep whose workers could not go on
(resumable), 130 interrupted by Ctrl-C (SIGINT) and 143 by SIGTERM: nothing is written and a previous
output is left as it was (``afsmc run --keep-partial`` writes the samples so far, labelled
``"status": "interrupted"``); an interrupted sweep resumes when rerun.

Every command writes its folder (or file) as one transaction (:mod:`afsmc_blocks.output_folder`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

from .engines import BACKENDS, METHODS
from .scenario import ENGINES
from .settings import VARIANTS

__all__ = ["main", "EXIT_OK", "EXIT_BAD_INPUT", "EXIT_DIVERGED", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_INACCURATE",
           "EXIT_TERMINATED"]

EXIT_OK, EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 1, 130
#: A run whose estimated error is above the accuracy it was asked for (results written).
EXIT_INACCURATE = 4
#: Stopped by SIGTERM (``kill PID``): 128 + 15, as a shell reports it.
EXIT_TERMINATED = 143

_SIGNAL_NAMES = {signal.SIGINT: "Ctrl-C (SIGINT)", signal.SIGTERM: "SIGTERM"}


class _Signals:
    """The signal that stopped the command, if any (set by the handler :func:`_stop_on_signals` installs)."""

    received: int | None = None

    @property
    def exit_code(self) -> int:
        return EXIT_TERMINATED if self.received == signal.SIGTERM else EXIT_INTERRUPTED

    @property
    def name(self) -> str:
        return _SIGNAL_NAMES.get(self.received, _SIGNAL_NAMES[signal.SIGINT])


_SIGNALS = _Signals()


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[_Signals]:
    """SIGINT and SIGTERM both stop the command as Ctrl-C does (:class:`KeyboardInterrupt`); the handlers
    before are restored afterwards."""

    def handler(signum, frame):
        _SIGNALS.received = signum
        raise KeyboardInterrupt(_SIGNAL_NAMES[signum])

    _SIGNALS.received = None
    if threading.current_thread() is not threading.main_thread():  # only the main thread may take signals
        yield _SIGNALS
        return
    previous = {sig: signal.getsignal(sig) for sig in _SIGNAL_NAMES}
    for sig in _SIGNAL_NAMES:
        signal.signal(sig, handler)
    try:
        yield _SIGNALS
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _out_folder(args, default: Path, marker: str) -> Path:
    """``--out`` (or the default), checked before any work (:func:`~afsmc_blocks.output_folder.check_folder`)."""
    from .output_folder import check_folder

    return check_folder(Path(args.out) if args.out else default, "--out", marker)


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line as every other bad input: ``afsmc run: error: argument --threads:
    ... (afsmc run --help lists the options)``."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} ({self.prog} --help lists the options)\n")


def _number(kind: type, low: float, *, included: bool = True, what: str = "") -> Callable[[str], float]:
    """An argparse type: a finite number of ``kind`` (int or float) at least ``low`` (above it if not included)."""
    bound = f"{'>=' if included else '>'} {low:g}"
    noun = "a whole number" if kind is int else "a finite number"

    def convert(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {noun} {bound}{what}, got {text!r}") from None
        if not math.isfinite(value) or value < low or (not included and value == low):
            raise argparse.ArgumentTypeError(f"must be {noun} {bound}{what}, got {text!r}")
        return value

    convert.__name__ = kind.__name__
    return convert


_SECONDS = " (seconds)"


def _options(args) -> dict[str, str]:
    """The scenario keys the command's options set, as ``key=value`` -> the option as typed."""
    given = {}
    if args.controller:
        given[f'controller.variant="{args.controller}"'] = f"--controller {args.controller}"
    if getattr(args, "engine", None):
        given[f'simulation.engine="{args.engine}"'] = f"--engine {args.engine}"
    if getattr(args, "method", None):
        given[f'simulation.method="{args.method}"'] = f"--method {args.method}"
    if getattr(args, "accuracy", None) is not None:
        given[f"simulation.accuracy={args.accuracy!r}"] = f"--accuracy {args.accuracy!r}"
    if getattr(args, "threads", None) is not None:
        given[f"simulation.threads={args.threads}"] = f"--threads {args.threads}"
    return given


def _overrides(args) -> list[str]:
    return [*(args.set or []), *_options(args)]


def _run(args) -> int:
    from .run import run_scenario
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario, _overrides(args), _options(args))
    out = _out_folder(args, Path("runs") / scenario.name, "metrics.json")
    for warning in scenario.warnings:
        print(f"afsmc: warning: {warning}", file=sys.stderr)
    print(f"{scenario.name}: {scenario.description or scenario.plant} — {scenario.n_agents} agents, "
          f"controller {scenario.settings.variant}, engine {scenario.resolved_engine()}, horizon {scenario.horizon} s")
    with warnings.catch_warnings():  # an interrupt is said below, in the summary, not as a warning
        warnings.filterwarnings("ignore", message="simulation interrupted at", category=UserWarning)
        outcome = run_scenario(scenario, out, progress=True, backend=args.backend, keep_partial=args.keep_partial,
                               command=args.command_line)
    timing = outcome.document["timing"]
    took = (f"build {timing['build_s']:.2f} s, simulate {timing['simulate_s']:.2f} s, accuracy estimate "
            f"{timing['accuracy_s']:.2f} s")
    if outcome.interrupted:
        reached = (f"t = {outcome.t_end:.6g} s of {scenario.horizon:g} s" if outcome.t_end is not None else
                   f"its start (horizon {scenario.horizon:g} s)")
        if args.keep_partial:
            print(outcome.table())
            print(f"INTERRUPTED at {reached}: {took}; wrote the partial run to {out}/ "
                  "(metrics.json: \"status\": \"interrupted\")")
        else:
            print(f"INTERRUPTED at {reached}: {took}; nothing written, {out}/ is as it was (--keep-partial "
                  "writes the samples so far)")
        print(f"afsmc: interrupted by {_SIGNALS.name}", file=sys.stderr)
        return _SIGNALS.exit_code
    print(outcome.table())
    print(outcome.accuracy_summary())
    if outcome.diverged:
        kept = "the trajectories up to it, the plots and" if outcome.partial is not None else "only"
        print(f"DIVERGED at t = {outcome.error.time:.6g} s of {scenario.horizon:g} s: {took}; wrote {kept} "
              f"metrics.json to {out}/")
        print(f"afsmc: {outcome.error}", file=sys.stderr)
        return EXIT_DIVERGED
    print(f"{took}; wrote {out}/")
    if outcome.accuracy_reached is False:
        print(f"afsmc: {outcome.document['accuracy']['warning']}", file=sys.stderr)
        return EXIT_INACCURATE
    return EXIT_OK


def _reproduce(args) -> int:
    if args.diagrams is not None and not Path(args.diagrams).is_dir():
        raise ValueError(f"--diagrams {args.diagrams}: not a folder; give the folder of the scenario files (e.g. a "
                         "copy of the packaged ones: quadrotor_paper.toml, rip_paper.toml, ...), or leave it out")
    from .reproduce import reproduce

    report = reproduce(_out_folder(args, Path("runs/reproduce"), "report.md"), diagrams=args.diagrams,
                       horizon=args.horizon, engine=args.engine, progress=sys.stderr.isatty())
    print(f"wrote {report}")
    return EXIT_OK


def _analyze(args) -> int:
    from .output_folder import output_folder
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario, _overrides(args), _options(args))
    out = _out_folder(args, Path("runs") / scenario.name / "analysis", "analysis.json")
    chart_axes = _chart_axes(args) if args.chart else None
    if chart_axes is not None:  # an unknown key or a bad value fails now, before the analysis runs
        load_scenario(args.scenario, _overrides(args) + [f"{chart_axes[0]}={float(chart_axes[1][0])!r}",
                                                         f"{chart_axes[2]}={float(chart_axes[3][0])!r}"])
    with output_folder(out, marker="analysis.json") as folder:  # the analysis and its chart, replacing one whole
        _analyze_into(args, scenario, folder, chart_axes)
    print(f"wrote {out}/")
    return EXIT_OK


def _analyze_into(args, scenario, folder: Path, chart_axes) -> None:
    from .analyze import analyze_scenario
    from .scenario import load_scenario

    doc = analyze_scenario(scenario, folder, order=args.order, t_max=args.t_max, grid=args.grid,
                           confirm_horizon=args.confirm_horizon, engine=args.engine, orders=args.orders,
                           method=args.analysis_method, count=args.count)
    point = doc["point"]
    print(f"{scenario.name}: consensus point residual {point['residual']:.2e}, weights shifted by "
          f"{point['weight_shift']:.3g}; rightmost eigenvalue (weights frozen) {doc['rightmost_frozen'][0]:.4g}"
          f"{doc['rightmost_frozen'][1]:+.4g}j; {doc['adaptive']['zero_modes']} zero modes from the adaptive weights")
    print(f"delay margin: {doc['delay_margin']} ({doc['margin_note']})")
    spectrum = doc["spectrum"]
    lead = spectrum["roots"][0]
    print(f"exact roots ({doc['method']} method): rightmost {lead[0]:.6g}{lead[1]:+.6g}j at the scenario's delays, "
          f"degree {spectrum['degree']}, converged {spectrum['converged']} (moved {spectrum['movement']:.1e})")
    for crossing in doc["crossings"][:6]:
        if crossing["frequency"] is not None:
            print(f"  crossing at T = {crossing['delay']:.6g} s, omega = {crossing['frequency']:.5g} rad/s, "
                  f"{'into' if crossing['direction'] > 0 else 'out of'} the right half-plane")
    for side, check in (doc["margin_check"] or {}).items():
        print(f"  nonlinear check {side} the margin, T = {check['delay']:.4g} s: perturbation grows at "
              f"{check['measured_rate']:+.4f}/s (linearisation {check['predicted_rate']:+.4f}/s Padé, "
              f"{check['predicted_rate_exact']:+.4f}/s exact)")
    if chart_axes is not None:
        from .analysis import stability_chart

        base = _overrides(args)
        chart = stability_chart(lambda extra: load_scenario(args.scenario, base + extra), *chart_axes,
                                engine=args.engine, count=args.count, progress=print)
        files = chart.write(folder)
        print(f"chart {chart_axes[0]} x {chart_axes[2]}: {chart.stable.sum()} of {chart.stable.size} points stable, "
              f"{chart.seconds:.1f} s; wrote {', '.join(f.name for f in files)}")


def _chart_axes(args):
    """``(x_key, x_values, y_key, y_values)`` of ``--chart`` from ``--chart-range`` and ``--chart-points``."""
    import numpy as np

    from .analysis.chart import DELAY_KEYS, ChartError
    from .scenario import canonical_key

    if args.chart_points < 2:
        raise ChartError(f"--chart-points must be at least 2, got {args.chart_points}")
    if canonical_key(args.chart[0]) == canonical_key(args.chart[1]):
        raise ChartError(f"--chart: the two keys must differ, got {args.chart[0]!r} and {args.chart[1]!r} (both "
                         f"{canonical_key(args.chart[0])})")
    ranges = {}
    for item in args.chart_range or []:
        key, sep, text = item.partition("=")
        lo, sep2, hi = text.partition(":")
        try:
            lo_v, hi_v = float(lo), float(hi)
        except ValueError:
            raise ChartError(f"--chart-range {item}: expected KEY=LO:HI with numbers, e.g. controller.c=1:5") from None
        if not sep or not sep2 or not (lo_v < hi_v):
            raise ChartError(f"--chart-range {item}: expected KEY=LO:HI with LO < HI")
        ranges[canonical_key(key.strip())] = (lo_v, hi_v)  # delay and delay.T are one key
    unknown = set(ranges) - {canonical_key(key) for key in args.chart}
    if unknown:
        raise ChartError(f"--chart-range names {sorted(unknown)}, which are not --chart keys {args.chart}")
    axes = []
    for key in args.chart:
        if canonical_key(key) in ranges:
            lo_v, hi_v = ranges[canonical_key(key)]
        elif key in DELAY_KEYS:
            lo_v, hi_v = 0.0, args.t_max
        else:
            raise ChartError(f"--chart {key}: give its range, e.g. --chart-range {key}=LO:HI")
        if key in DELAY_KEYS and lo_v < 0:
            raise ChartError(f"--chart-range {key}: delays must be >= 0 s, got {lo_v!r}")
        axes += [key, np.linspace(lo_v, hi_v, args.chart_points)]
    return tuple(axes)


def _export_fmu(args) -> int:
    from .fmi import export_fmu
    from .output_folder import check_file
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario, list(args.set or []))
    if args.agent > scenario.n_agents:
        raise ValueError(f"--agent {args.agent}: {scenario.source} has agents 1..{scenario.n_agents}")
    if args.out is not None:  # before the code generation and the compiler
        check_file(args.out, "--out", suffix=".fmu")
    interfaces = {"me": ("me",), "cs": ("cs",), "both": ("me", "cs")}[args.kind]
    path = export_fmu(scenario.build(), args.agent, args.out, kind=args.block, interfaces=interfaces,
                      fmi_version=args.fmi)
    print(f"wrote {path}")
    return EXIT_OK


def _sweep(args) -> int:
    import signal

    from .sweep import (
        SweepBackendError,
        SweepError,
        SweepInterrupted,
        format_summary,
        load_sweep,
        plot_sweep,
        run_sweep,
    )
    from .sweep.spec import METRICS

    spec = load_sweep(args.sweep)
    if args.metric is not None and args.metric not in METRICS:
        raise SweepError(f"--metric: unknown metric '{args.metric}'; known: {', '.join(METRICS)}")
    out = Path(args.out) if args.out else Path("runs") / spec.name
    total = spec.n_points
    shape = [f"{' x '.join(str(len(a.values)) for a in spec.grid)} grid"] if spec.grid else []
    shape += [f"{spec.draws} draws"] if spec.random else []
    print(f"{spec.name}: {spec.description or spec.scenario_path.name} — {total} points ({' x '.join(shape)}), "
          f"base scenario {spec.scenario_path.name}")
    for note in spec.notes:
        print(f"note: {note}")
    previous = signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # `kill PID` stops as cleanly as Ctrl-C
    try:
        result = run_sweep(spec, out, workers=args.workers, scheduler=args.scheduler,
                           progress=sys.stderr.isatty(), retry_errors=args.retry_errors, log=print)
    except SweepInterrupted as exc:
        print(format_summary(exc.result, args.metric))
        print(f"afsmc: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SweepBackendError as exc:
        print(f"afsmc: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(format_summary(result, args.metric))
    print("wrote " + ", ".join(str(f) for f in result.files))
    if args.plot:
        paths = plot_sweep(spec, result.rows, out / "plots", [args.metric] if args.metric else None)
        print("plots: " + ", ".join(str(p) for p in paths))
    return EXIT_OK


#: The positional argument of run, analyze and export-fmu (resolved by scenario.find_scenario).
_SCENARIO_HELP = "scenario file or packaged scenario name, e.g. quadrotor_paper or my_scenario.toml"


def _names(kind: str) -> list[str]:
    """The packaged names for the help texts (none when the package data is missing: the command says why)."""
    from .errors import AFSMCError
    from .scenario import packaged_names

    try:
        return list(packaged_names(kind))
    except AFSMCError:
        return ["none installed"]


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="afsmc", description="Synchronised adaptive fuzzy sliding-mode control of networked under-actuated "
        "systems under communication delay.",
        epilog="Exit codes: 0 success, 2 bad input or an output path that cannot be written (nothing written), "
        "3 simulation diverged (the run up to it written), 4 requested accuracy not reached (results written), "
        "130 Ctrl-C, 143 SIGTERM (nothing written, a previous output left as it was; run --keep-partial writes "
        "the samples so far); sweeps: 130 interrupted, 1 workers failed (both resumable).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="simulate one scenario and write its run folder",
                         description="Simulate a scenario: a TOML file, or the name of a packaged scenario "
                         f"({', '.join(_names('scenario'))}). Writes trajectories.csv, metrics.json, "
                         "scenario.toml, consensus.png and sync_error.png into --out (default "
                         "runs/<scenario-name>/), replacing a previous run there whole once the new one is complete.")
    run.add_argument("scenario", help=_SCENARIO_HELP)
    run.add_argument("--out", help="output folder (default: runs/<scenario-name>/)")
    run.add_argument("--controller", choices=VARIANTS, help="controller variant (overrides controller.variant)")
    run.add_argument("--engine", choices=ENGINES, help="simulation engine (overrides simulation.engine)")
    run.add_argument("--backend", choices=BACKENDS, default="auto",
                     help="how the flat engine runs: compiled C (gcc, cached) or numpy; auto = C when gcc is "
                          "installed and the links are exact (default)")
    run.add_argument("--method", choices=METHODS,
                     help="integration (overrides simulation.method): rk4 = fixed step dt (default); bs23, dopri5 = "
                          "error-controlled steps of the flat engine (C backend; simulation.rtol, simulation.atol)")
    run.add_argument("--accuracy", type=_number(float, 0, included=False), metavar="E",
                     help="largest error wanted in the positions (overrides simulation.accuracy): the step (rk4, "
                          "at most simulation.dt) or the tolerances are chosen for it from trial runs; exit code 4 "
                          "when the run's own error estimate stays above it")
    run.add_argument("--threads", type=_number(int, 1), metavar="N",
                     help="threads of the flat engine's C backend (overrides simulation.threads; default: the cores; "
                          "they pay from a few thousand agents on, with the same results for any N)")
    run.add_argument("--keep-partial", dest="keep_partial", action="store_true",
                     help="when Ctrl-C or SIGTERM stops the run, write the samples so far into --out, labelled "
                          "\"status\": \"interrupted\" in metrics.json (replacing a previous run there); by default "
                          "an interrupted run writes nothing and leaves --out as it was")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario key (dotted, TOML value; agents[k].initial.x for agent k), as a sweep "
                          "axis does; short forms: delay=T (= delay.T: every link, replacing delay.links), "
                          "graph=chain|star|bidir (= graph.kind: drops an explicit adjacency), agents=N "
                          "(= generate.count, scenarios with [generate]). Repeatable.")
    run.set_defaults(handler=_run)

    ana = sub.add_parser("analyze", help="linearise a scenario around consensus; eigenvalues and delay sweep",
                         description="Simulate the scenario to get the adaptive weights, find the consensus point, "
                         "linearise it exactly (the delay network's characteristic roots, and Padé links beside them), "
                         "find every delay where roots cross the imaginary axis, and sweep the delay. Writes "
                         "analysis.json and plots into --out (default runs/<scenario-name>/analysis/). The scenario is "
                         f"a TOML file or a packaged scenario ({', '.join(_names('scenario'))}).")
    ana.add_argument("scenario", help=_SCENARIO_HELP)
    ana.add_argument("--out", help="output folder")
    ana.add_argument("--order", type=_number(int, 1), default=4, help="Padé order of the linearisation (default 4)")
    ana.add_argument("--t-max", dest="t_max", type=_number(float, 0, included=False, what=_SECONDS), default=4.0,
                     help="largest delay swept (default 4 s)")
    ana.add_argument("--orders", type=_number(int, 1), nargs="+", default=[2, 4, 6], metavar="K",
                     help="Padé orders of the delay sweep; the largest also finds the margin (default 2 4 6)")
    ana.add_argument("--grid", type=_number(int, 2), default=25, help="delays of the coarse margin search (default 25)")
    ana.add_argument("--confirm-horizon", dest="confirm_horizon", type=_number(float, 0, what=_SECONDS), default=50.0,
                     help="seconds of the nonlinear check on each side of a margin (0 skips it; default 50)")
    ana.add_argument("--engine", choices=("blocks", "flat"), default="flat",
                     help="engine of the simulation that gives the weights (default flat)")
    ana.add_argument("--method", dest="analysis_method", choices=("spectral", "pade"), default="spectral",
                     help="how the margin and the crossings are found: spectral = the exact characteristic roots of "
                          "the delay network (default), pade = the Padé network's rightmost eigenvalue")
    ana.add_argument("--count", type=_number(int, 1), default=10,
                     help="rightmost characteristic roots reported (default 10)")
    ana.add_argument("--chart", nargs=2, metavar=("KEY1", "KEY2"),
                     help="also write a stability chart over two scenario keys (as --set spells them, e.g. delay.T "
                          "controller.c) into chart.png, chart.json and chart.csv")
    ana.add_argument("--chart-range", dest="chart_range", action="append", metavar="KEY=LO:HI",
                     help="range of a chart key (needed except for delay.T, which defaults to 0:--t-max). Repeatable.")
    ana.add_argument("--chart-points", dest="chart_points", type=_number(int, 2), default=12,
                     help="values per chart axis (default 12)")
    ana.add_argument("--controller", choices=VARIANTS, help="controller variant")
    ana.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key (as in run)")
    ana.set_defaults(handler=_analyze)

    fmu = sub.add_parser("export-fmu", help="export one agent of a scenario as a standalone FMI 2.0 or 3.0 FMU",
                         description="Generate C from the symbolic definitions, compile it with gcc and write an FMU "
                         "(Model Exchange and/or Co-Simulation) of one agent, its plant or its controller. The "
                         f"scenario is a TOML file or a packaged scenario ({', '.join(_names('scenario'))}).")
    fmu.add_argument("scenario", help=_SCENARIO_HELP)
    fmu.add_argument("--agent", type=_number(int, 1), required=True, help="the agent to export (from 1)")
    fmu.add_argument("--out", help="the .fmu to write (default <plant>_<block><agent>.fmu in fmus/build/ of a source "
                     "checkout, else in ~/.cache/afsmc_blocks/fmus/)")
    fmu.add_argument("--fmi", choices=("2", "3"), default="2", help="FMI version: 2 (2.0, default) or 3 (3.0)")
    fmu.add_argument("--kind", choices=("me", "cs", "both"), default="both", help="FMI interface(s) (default both)")
    fmu.add_argument("--block", choices=("agent", "plant", "controller"), default="agent",
                     help="plant + controller (default), the plant alone, or the controller alone")
    fmu.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key (as in run)")
    fmu.set_defaults(handler=_export_fmu)

    swp = sub.add_parser("sweep", help="run a parameter sweep / Monte Carlo study of a scenario (resumable)",
                         description="Run every point of a sweep file (a base scenario, grid axes and random draws; "
                         f"a TOML file or a packaged sweep: {', '.join(_names('sweep'))}) with the flat engine, on "
                         "local worker processes or a Dask cluster. Rows go to DIR/journal.jsonl as points finish "
                         "and to DIR/results.parquet and DIR/results.csv; rerunning the same command resumes an "
                         "interrupted sweep.",
                         epilog="Exit codes: 0 done, 2 bad sweep file (nothing written), 130 interrupted and 1 workers "
                         "failed (both resumable: rerun the command).")
    swp.add_argument("sweep", help="sweep file or packaged sweep name, e.g. sweep_delay_margin or my_sweep.toml (its "
                     "scenario is relative to it)")
    swp.add_argument("--out", help="sweep folder (default: runs/<sweep-name>/)")
    swp.add_argument("--workers", type=_number(int, 1), help="local worker processes (default: the number of cores)")
    swp.add_argument("--scheduler", metavar="ADDRESS",
                     help="run on a Dask distributed cluster, e.g. tcp://host:8786 (pip install afsmc-blocks[sweep])")
    swp.add_argument("--plot", action="store_true", help="write heat maps / curves / histograms into DIR/plots/")
    swp.add_argument("--metric", help="metric of the summary and the plots (default: the sweep's report.metric)")
    swp.add_argument("--retry-errors", dest="retry_errors", action="store_true",
                     help="recompute the points recorded with status 'error'")
    swp.set_defaults(handler=_sweep)

    rep = sub.add_parser("reproduce", help="run every paper experiment and write report.md",
                         description="Run the paper's experiments (both controllers where the paper compares them) "
                         "and labelled extra variants; write DIR/report.md side by side with the paper's numbers.")
    rep.add_argument("--out", default="runs/reproduce", help="report folder (default: runs/reproduce)")
    rep.add_argument("--diagrams", help="folder of the scenario files (default: the packaged scenarios)")
    rep.add_argument("--horizon", type=_number(float, 0, included=False, what=_SECONDS),
                     help="override every scenario's horizon (seconds)")
    rep.add_argument("--engine", choices=("blocks", "flat"), help="simulation engine for every run")
    rep.set_defaults(handler=_reproduce)
    return parser


def main(argv=None) -> int:
    """Entry point of ``afsmc``; returns the exit code.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default: ``sys.argv[1:]``: the process's own command line, which an interrupt then ends
        with its exit code, :func:`_exit_with`).
    """
    code = _main(argv)
    if argv is None and code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        _exit_with(code)
    return code


def _main(argv) -> int:
    args = _parser().parse_args(argv)
    args.command_line = ["afsmc", *argv] if argv is not None else list(sys.argv)
    if args.command == "sweep":  # sweeps handle their own signals (and resume)
        return _handle(args)
    from .engines.driver import interrupts_propagate

    with _stop_on_signals() as received:
        try:
            if args.command == "run":  # a run keeps the samples so far (--keep-partial)
                return _handle(args)
            with interrupts_propagate():  # a cut-short simulation would make a wrong analysis or report
                return _handle(args)
        except KeyboardInterrupt:
            print(f"afsmc: interrupted by {received.name}; nothing written, the output is as it was",
                  file=sys.stderr)
            return received.exit_code


def _exit_with(code: int) -> None:
    """End the process now with ``code``, its output flushed (an interrupted command's own process).

    CPython marks a process whose :class:`KeyboardInterrupt` passed through ``exec`` of a string (dataclasses and
    namedtuples make their methods so, while a module is imported) as killed by SIGINT at exit, even when the
    interrupt was caught: a SIGTERM then looked like a Ctrl-C to the shell (exit -2 instead of 143, one run in
    two when the signal came during the imports). Every output is complete or removed by then."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _handle(args) -> int:
    """The command's handler, with the package's errors turned into messages and exit codes."""
    from .errors import AFSMCError, SimulationDivergedError

    try:
        return args.handler(args)
    except SimulationDivergedError as exc:
        print(f"afsmc: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except (AFSMCError, ValueError, KeyError) as exc:
        print(f"afsmc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
