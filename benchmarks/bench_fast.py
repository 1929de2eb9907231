"""Where a user waits: the command line's start, the paper's run end to end, and swarms of 10^3 to 10^5 agents.

Run from the repository root (the numbers of docs/performance.md, section "Where a user waits")::

    .venv/bin/python benchmarks/bench_fast.py startup [--baseline OTHER/.venv/bin/afsmc]   # ~3 min
    .venv/bin/python benchmarks/bench_fast.py scale                                      # ~1 h on 2 shared cores
    .venv/bin/python benchmarks/bench_fast.py scale --sizes 100000 --graphs star --methods dopri5   # some rows
    .venv/bin/python benchmarks/bench_fast.py scale --sizes 10000 100000 --horizons 1   # the 1 vs 2 thread pairs
    .venv/bin/python benchmarks/bench_fast.py table                                      # the tables, from the file

``startup`` times, each in a fresh process and side by side in one run: ``afsmc --help``, ``afsmc run
--help`` and a bad-input exit (best of five, with the heavy modules each imports, by
``python -X importtime``); ``afsmc run diagrams/quadrotor_paper.toml`` with the defaults, cold (an
empty cache folder: the kernel and the numpy functions are generated and compiled) and warm (the
second run), against the same run with ``--engine blocks`` and, with ``--baseline``, against another
installation's ``afsmc`` (the default before this version picked the block engine for N <= 10).

``scale`` runs quadrotor swarms (``diagrams/quadrotor_swarm.toml``: T = 0.5 s on every link, the
summary of the agents recorded every 0.01 s) on a star and on a random tree, for N = 10^3, 10^4, 10^5,
1 s and 20 s, RK4 (dt = 1e-3) and dopri5 (its default tolerances), each case in a fresh process: wall
and CPU seconds of the build and of the run, the right-hand-side evaluations, and the peak resident
memory of the whole process; every case on 2 threads, the 1 s cases of N >= 10^4 on 1 thread too.
The runs may take 8 GiB (``AFSMC_MEMORY_LIMIT``): a case whose memory estimate is larger is refused
with its estimate, as a user's run would be. Load averages are recorded before and after every case
(the machine is shared). RK4 over 20 s at N = 10^5 (80 000 evaluations of 10^5 agents) is left out.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).with_name("results_fast.json")
PYTHON = sys.executable
AFSMC = str(Path(PYTHON).with_name("afsmc"))
HEAVY = ("control", "scipy", "sympy", "matplotlib", "fmpy")
#: (N, graph, method, horizon, threads) of the scale benchmark: every combination on 2 threads, and the 1 s runs of
#: N >= 10^4 on one thread too (the kernel's threads engage from 2048 agents on). The random trees are deep (about
#: e ln N levels) and string-unstable with the paper's gains and T = 0.5 s: N = 1000 diverges at t = 5.15 s in agent
#: 943 (so did the version before this one, to the digit), so their 20 s runs are the RK4 one of N = 1000 only.
CASES = [(n, kind, method, horizon, threads)
         for n in (1000, 10_000, 100_000) for kind in ("star", "random_tree") for method in ("rk4", "dopri5")
         for horizon in (1.0, 20.0) for threads in ((1, 2) if horizon == 1.0 and n >= 10_000 else (2,))
         if not (n == 100_000 and method == "rk4" and horizon == 20.0)
         and not (kind == "random_tree" and horizon == 20.0 and (n > 1000 or method != "rk4"))]
#: The memory the scale benchmark's runs may take (the machine is shared): larger runs are refused with their estimate.
MEMORY_LIMIT = "8G"


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def _timed(command: list[str], env: dict | None = None) -> dict:
    """Wall time, CPU time (user + system of the child) and exit code of a command in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env={**os.environ, **(env or {})}, cwd=ROOT)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "code": done.returncode, "stderr": done.stderr[-400:]}


def _best(command: list[str], times: int = 5, env: dict | None = None) -> dict:
    runs = [_timed(command, env) for _ in range(times)]
    best = min(runs, key=lambda r: r["wall_s"])
    return {**best, "median_wall_s": sorted(r["wall_s"] for r in runs)[times // 2]}


def _imports(arguments: list[str]) -> dict:
    """What ``afsmc ARGUMENTS`` imports (``python -X importtime``): the total and the heavy packages."""
    probe = "import sys; from afsmc_blocks.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass"
    done = subprocess.run([PYTHON, "-X", "importtime", "-c", probe, *arguments], capture_output=True, text=True,
                          cwd=ROOT)
    cumulative = {}
    for line in done.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            _, total, name = (part.strip() for part in line.split("|"))
            if total.isdigit():
                cumulative[name.strip()] = int(total)
    top = sum(us for name, us in cumulative.items() if "." not in name)
    return {"import_s": top / 1e6, "heavy": sorted(m for m in HEAVY if m in cumulative),
            "modules": len(cumulative)}


def startup(baseline: str | None) -> dict:
    """The command line's start and the paper's run end to end (see the module docstring)."""
    report = {"load_before": _load()}
    bad = [AFSMC, "run", "quadrotor_paper", "--set", "controller.c9=1"]
    for name, command in (("help", [AFSMC, "--help"]), ("run_help", [AFSMC, "run", "--help"]), ("bad_input", bad)):
        report[name] = {**_best(command), **_imports(command[1:])}
        if baseline:
            report[f"{name}_baseline"] = _best([baseline, *command[1:]])
    scratch = Path(tempfile.mkdtemp(prefix="afsmc-bench-"))
    try:
        out = str(scratch / "run")
        paper = ["run", "diagrams/quadrotor_paper.toml", "--out", out]
        cache = {"AFSMC_CACHE_DIR": str(scratch / "cache")}
        report["paper_cold"] = _timed([AFSMC, *paper], cache)
        report["paper_warm"] = _best([AFSMC, *paper], 3, cache)
        report["paper_blocks"] = _timed([AFSMC, *paper, "--engine", "blocks"], cache)
        if baseline:
            base_cache = {"AFSMC_CACHE_DIR": str(scratch / "baseline-cache")}
            report["paper_baseline_default"] = _timed([baseline, *paper], base_cache)
            _timed([baseline, *paper, "--engine", "flat"], base_cache)  # its kernel, compiled once
            report["paper_baseline_flat_warm"] = _best([baseline, *paper, "--engine", "flat"], 3, base_cache)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    report["load_after"] = _load()
    return report


def run_case(n: int, kind: str, method: str, horizon: float, threads: int) -> dict:
    """One scale case in this process (the parent runs each in a fresh one, for its peak memory)."""
    from afsmc_blocks import simulate
    from afsmc_blocks.engines.flat_model import FlatNetwork
    from afsmc_blocks.engines.grid import delay_steps, fixed_grid
    from afsmc_blocks.engines.memory import available_bytes, format_bytes, run_bytes
    from afsmc_blocks.engines.record import plan_record
    from afsmc_blocks.errors import MemoryEstimateError, SimulationDivergedError
    from afsmc_blocks.scenario import load_scenario

    start, cpu = time.perf_counter(), time.process_time()
    scenario = load_scenario("quadrotor_swarm", [f"agents={n}", f'graph.kind="{kind}"', "graph.seed=1",
                                                 f"simulation.horizon={horizon}", f'simulation.method="{method}"',
                                                 'simulation.record="summary"'])
    network = scenario.build()
    row = {"N": n, "graph": kind, "method": method, "horizon_s": horizon, "threads": threads,
           "build_wall_s": time.perf_counter() - start, "build_cpu_s": time.process_time() - cpu}
    model = FlatNetwork(network, None)
    plan = plan_record(model, scenario.record)
    samples = int(round(horizon / scenario.output_step)) + 1
    steps = None if method != "rk4" else delay_steps(model.delay, fixed_grid(horizon, scenario.dt, model.delay,
                                                                             scenario.output_step).h)
    estimate = run_bytes(model, plan, samples, ring_steps=steps, method=None if method == "rk4" else method)
    row["estimate_bytes"], row["estimate"] = estimate.total, estimate.describe()
    del model
    start, cpu = time.perf_counter(), time.process_time()
    try:
        result = simulate(network, horizon, engine="flat", method=method, dt=scenario.dt,
                          output_step=scenario.output_step, record=scenario.record, threads=threads)
    except MemoryEstimateError as exc:
        return {**row, "refused": str(exc), "available": format_bytes(available_bytes() or 0)}
    except SimulationDivergedError as exc:
        return {**row, "diverged": str(exc), "run_wall_s": None}
    row |= {"run_wall_s": time.perf_counter() - start, "run_cpu_s": time.process_time() - cpu,
            "rhs_evaluations": result.rhs_evaluations, "steps": result.steps, "rejected_steps": result.rejected_steps,
            "history_bytes": result.history_bytes, "E_final": float(result["sync_error"][-1]),
            "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}
    row["us_per_agent_eval"] = 1e6 * row["run_cpu_s"] / (row["rhs_evaluations"] * n)
    return row


def scale(cases: list[tuple], progress=None) -> list[dict]:
    """Every case in a fresh process, after one short run that compiles the kernel; ``progress(rows)`` after each."""
    subprocess.run([PYTHON, __file__, "case", "1000", "star", "rk4", "0.01", "1"], check=True, capture_output=True)
    rows = []
    for case in cases:
        load = _load()
        done = subprocess.run([PYTHON, __file__, "case", *map(str, case)], capture_output=True, text=True,
                              env={**os.environ, "AFSMC_MEMORY_LIMIT": MEMORY_LIMIT})
        try:
            row = json.loads(done.stdout.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            row = dict(zip(("N", "graph", "method", "horizon_s", "threads"), case), error=done.stderr[-600:])
        row["load_before"], row["load_after"] = load, _load()
        rows.append(row)
        print(json.dumps(row), flush=True)
        if progress is not None:
            progress(rows)
    return rows


def _fmt(value, spec: str) -> str:
    return "—" if value is None else format(value, spec)


def table(report: dict) -> str:
    """The markdown tables of docs/performance.md from a results file."""
    lines = []
    start = report.get("startup")
    if start:
        lines += ["| command | wall s (best of 5) | CPU s | imports s (`-X importtime`) | heavy modules imported |",
                  "|---|---:|---:|---:|---|"]
        for key, label in (("help", "`afsmc --help`"), ("run_help", "`afsmc run --help`"),
                           ("bad_input", "`afsmc run quadrotor_paper --set controller.c9=1` (exit 2)")):
            r = start[key]
            base = start.get(f"{key}_baseline")
            lines.append(f"| {label} | {r['wall_s']:.2f}" + (f" (before: {base['wall_s']:.2f})" if base else "")
                         + f" | {r['cpu_s']:.2f} | {r['import_s']:.2f} | {', '.join(r['heavy']) or 'none'} |")
        lines += ["", "| `afsmc run diagrams/quadrotor_paper.toml` | wall s | CPU s |", "|---|---:|---:|"]
        for key, label in (("paper_cold", "defaults, cold (empty cache: generate and compile)"),
                           ("paper_warm", "defaults, warm (best of 3)"), ("paper_blocks", "`--engine blocks`"),
                           ("paper_baseline_default", "before this version, defaults (the block engine)"),
                           ("paper_baseline_flat_warm", "before this version, `--engine flat`, warm")):
            if key in start:
                lines.append(f"| {label} | {start[key]['wall_s']:.2f} | {start[key]['cpu_s']:.2f} |")
        lines.append(f"\nLoad average (1, 5, 15 min): {start['load_before']} before, {start['load_after']} after.")
    rows = report.get("scale")
    if rows:
        lines += ["", "| N | graph | method | horizon s | threads | build s | run wall s | run CPU s | RHS evals | "
                  "µs per agent-eval | peak RSS | E(t_f) | load before |",
                  "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for r in rows:
            if "refused" in r or "error" in r or "diverged" in r:
                # a failed process's last line is its error; a diverged run says where
                why = r.get("refused") or r.get("diverged") or r["error"].strip().splitlines()[-1]
                why = why[:160].replace("|", "\\|")  # a bar would end the table's cell
                lines.append(f"| {r['N']} | {r['graph']} | {r['method']} | {r['horizon_s']:g} | {r['threads']} | "
                             f"{_fmt(r.get('build_wall_s'), '.1f')} | not run: {why} | | | | | | {r['load_before']} |")
                continue
            lines.append(f"| {r['N']} | {r['graph']} | {r['method']} | {r['horizon_s']:g} | {r['threads']} | "
                         f"{r['build_wall_s']:.1f} | {r['run_wall_s']:.1f} | {r['run_cpu_s']:.1f} | "
                         f"{r['rhs_evaluations']} | {r['us_per_agent_eval']:.2f} | "
                         f"{r['peak_rss_bytes'] / 2**30:.2f} GiB | {r['E_final']:.2e} | {r['load_before']} |")
        pairs = {}
        for r in rows:
            if r.get("run_wall_s") is not None:
                pairs.setdefault((r["N"], r["graph"], r["method"], r["horizon_s"]), {})[r["threads"]] = r
        lines += ["", "| N | graph | method | horizon s | wall 1 thread | wall 2 threads | speed-up |",
                  "|---:|---|---|---:|---:|---:|---:|"]
        for (n, kind, method, horizon), by in pairs.items():
            if 1 in by and 2 in by:
                lines.append(f"| {n} | {kind} | {method} | {horizon:g} | {by[1]['run_wall_s']:.1f} | "
                             f"{by[2]['run_wall_s']:.1f} | {by[1]['run_wall_s'] / by[2]['run_wall_s']:.2f}× |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Run a part of the benchmark (``startup``, ``scale``, ``table``; ``case`` is one scale case).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("part", choices=("startup", "scale", "table", "case"))
    parser.add_argument("case", nargs="*", help="for 'case': N graph method horizon threads")
    parser.add_argument("--baseline", help="another installation's afsmc, for the startup comparison")
    parser.add_argument("--sizes", type=int, nargs="*", help="scale: only these N")
    parser.add_argument("--graphs", nargs="*", help="scale: only these graphs (star, random_tree)")
    parser.add_argument("--methods", nargs="*", help="scale: only these methods (rk4, dopri5)")
    parser.add_argument("--horizons", type=float, nargs="*", help="scale: only these horizons (1, 20)")
    parser.add_argument("--out", default=str(RESULTS))
    args = parser.parse_args(argv)
    if args.part == "case":
        n, kind, method, horizon, threads = args.case
        print(json.dumps(run_case(int(n), kind, method, float(horizon), int(threads))))
        return
    out = Path(args.out)
    report = json.loads(out.read_text()) if out.is_file() else {}
    if args.part == "startup":
        report["startup"] = startup(args.baseline)
    elif args.part == "scale":
        cases = [c for c in CASES if (not args.sizes or c[0] in args.sizes) and (not args.graphs or c[1] in args.graphs)
                 and (not args.methods or c[2] in args.methods) and (not args.horizons or c[3] in args.horizons)]
        key = ("N", "graph", "method", "horizon_s", "threads")
        kept = [r for r in report.get("scale", []) if tuple(r[k] for k in key) not in set(cases)]

        def save(rows):
            report["scale"] = sorted(kept + rows, key=lambda r: CASES.index(tuple(r[k] for k in key))
                                     if tuple(r[k] for k in key) in CASES else len(CASES))
            out.write_text(json.dumps(report, indent=2))

        save(scale(cases, save))
    if args.part != "table":
        out.write_text(json.dumps(report, indent=2))
    print(table(report))


if __name__ == "__main__":
    main()
