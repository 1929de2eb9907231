"""The flat engine's adaptive methods against jitcdde, like for like: the same network, equal accuracy, one thread.

Run from the repository root (needs the ``bench`` extra: jitcdde)::

    .venv/bin/python benchmarks/bench_jitcdde.py                          # N = 30 ... 10^4, jitcdde to 1000
    .venv/bin/python benchmarks/bench_jitcdde.py --sizes 30 100           # some sizes
    .venv/bin/python benchmarks/bench_jitcdde.py --jitcdde-max 10000      # jitcdde at N = 10^4 too (its gcc: long)
    .venv/bin/python benchmarks/bench_jitcdde.py --sizes 10000 --threads  # one against two threads again, alone
    .venv/bin/python benchmarks/bench_jitcdde.py --sizes 10000 --add      # a size added to the stored rows

The network is ``bench_engines.swarm(N)``: a star of quadrotors, agent 1 pinned and sending to every other
agent over T = 0.5 s, 20 s, seeded initial states. jitcdde integrates the model of
``benchmarks/jitcdde_model.py`` (written as jitcdde's documentation advises for speed) with its Bogacki-Shampine
pair at rtol = atol = 1e-8, stepping on the initial discontinuities. Every solution is compared with one
reference, the flat engine's dopri5 at rtol = atol = 1e-12, at the samples (every 0.5 s); at N = 30 jitcdde at
1e-11 is compared with it too, an independent check of the reference.

For each method of the flat engine (``bs23``, jitcdde's pair, and ``dopri5``) the rows are the run at jitcdde's
tolerance and its cost *at equal accuracy*: at jitcdde's largest state error, read off the method's work-precision
line (a ladder of tolerances) between the two runs that bracket it. Both sides count their right-hand-side
evaluations, accepted and rejected steps, and time apart the start-up (jitcdde: the symbolic model; the flat
engine: flattening the network and loading its kernel), the compilation (jitcdde's gcc run, in a fresh process each
size; the flat engine's kernel is compiled once for every size and is loaded from its cache) and the integration
alone (jitcdde: its ``integrate`` calls; the flat engine: ``SimulationResult.timing``). CPU seconds
(``time.process_time``) are the measure, on one thread (OpenBLAS's too), the least of :data:`REPEATS` runs up to
N = 1000; the load average is stored beside every row. jitcdde's code generation is made linear in its helpers
(``jitcdde_model``: the same C, the same bits), without which N = 1000 does not compile in hours.
jitcdde runs in a child process with an unlimited stack (its generated code keeps the helpers and the stage vectors
on the stack: megabytes from N = 10^4); that process also times the flat engine at jitcdde's tolerance, a run of
each method after each of jitcdde's (:data:`REPEATS`), for ratios measured in the same seconds.

At N = 10^4 the flat engine also runs on two threads (wall seconds, the speed-up over one thread; one and two in
turn, the least of three each).
Results: ``benchmarks/results_jitcdde.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

# One thread on both sides: OpenBLAS's threads, woken by numpy's algebra before a run, spin on the other core for a
# while after it, and their CPU is counted in the process's (the runs' measure) -- set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the checkout, not an installed copy
sys.path.insert(0, str(HERE))

from bench_engines import swarm  # noqa: E402

from afsmc_blocks import simulate_flat  # noqa: E402
from afsmc_blocks.engines.record import Record  # noqa: E402

__all__ = ["main", "jitcdde_worker", "equal_accuracy"]

HORIZON, OUTPUT_STEP = 20.0, 0.5
SIZES = (30, 100, 300, 1000, 10_000)
TOLERANCE = 1e-8  # jitcdde's run
REFERENCE_TOLERANCE = 1e-12  # the flat engine's dopri5 reference
CHECK_TOLERANCE = 1e-11  # jitcdde against the reference, at CHECK_SIZE
CHECK_SIZE = 30
#: Above this many agents the flat engine's runs keep the states at the samples only, not the metric signals of every
#: agent at every step (2n N values a step, which at N = 10^4 and 10^4 steps is gigabytes a run); jitcdde keeps
#: the states at the samples only, always.
TRACE_MAX = 1000
#: the flat engine's tolerances tried, loosest first (rtol = atol)
LADDER = {"bs23": (3e-8, 1e-8, 3e-9, 1e-9), "dopri5": (1e-6, 3e-7, 1e-7, 3e-8, 1e-8)}
#: Each integration is timed this many times and the least CPU time kept, on both sides, up to REPEAT_MAX agents; once
#: above it. INTERLEAVED: the machine is a shared virtual one whose pace drifts by up to 1.5x over minutes (the same
#: run: 0.18 s, then 0.28 s seven minutes later), so jitcdde's process also times the flat engine at jitcdde's
#: tolerance, a run of each method after each of its own: the ratios of those are taken in the same seconds.
REPEATS, REPEAT_MAX = 3, 1000


def _repeats(n: int) -> int:
    return REPEATS if n <= REPEAT_MAX else 1


def _positions(labels: list[str]) -> list[int]:
    return [k for k, lab in enumerate(labels) if lab.startswith("plant") and lab.endswith(("_x", "_y"))]


def _errors(states: np.ndarray, reference) -> dict:
    """Largest absolute differences from the reference at its samples after t = 0: every state, the positions."""
    gap = np.abs(np.asarray(states) - reference.states[1:])
    return {"state_error": float(gap.max()), "position_error": float(gap[:, _positions(reference.state_labels)].max())}


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


# --------------------------------------------------------------------------------------------- jitcdde's side
class _Counting:
    """jitcdde's C integrator, counting step attempts and accepted steps (three evaluations an attempt)."""

    def __init__(self, inner):
        self._inner, self.attempts, self.accepted = inner, 0, 0

    def get_next_step(self, *args):
        self.attempts += 1
        return self._inner.get_next_step(*args)

    def accept_step(self, *args):
        self.accepted += 1
        return self._inner.accept_step(*args)

    def __getattr__(self, name):
        return getattr(self._inner, name)


def _integrate(dde, x0: np.ndarray, times: np.ndarray, tolerance: float, count: bool = False):
    dde.purge_past()
    dde.constant_past(x0)
    # jitcdde's smallest step (1e-10) stops the tight check run near the kinks: 1e-13 there
    dde.set_integration_parameters(rtol=tolerance, atol=tolerance, **({"min_step": 1e-13} if tolerance < 1e-9 else {}))
    dde._initiate()  # the C integrator for this past (outside the timed part)
    counter = None
    if count:
        dde.DDE = counter = _Counting(dde.DDE)
    cpu, wall = time.process_time(), time.perf_counter()
    dde.step_on_discontinuities()
    states = np.array([dde.integrate(t) for t in times])
    return states, time.process_time() - cpu, time.perf_counter() - wall, counter


def jitcdde_worker(n: int, tolerances: list[float], out: str) -> None:
    """Build, compile and integrate the N-agent network with jitcdde (in this process); results to ``out``.

    Parameters
    ----------
    n : int
        Agents.
    tolerances : list of float
        rtol = atol of each integration.
    out : str
        Path of the JSON summary; the states go to ``out`` with the suffix ``.npz``.
    """
    from jitcdde_model import jitcdde_network

    warnings.simplefilter("ignore")
    os.chdir(tempfile.mkdtemp(prefix="jitcdde_"))  # setuptools builds the module here
    network = swarm(n)
    probe = simulate_flat(network, OUTPUT_STEP, output_step=OUTPUT_STEP, method="dopri5", threads=1)
    labels = probe.state_labels
    cpu = time.process_time()
    model = jitcdde_network(network, labels)
    setup_cpu = time.process_time() - cpu
    cpu, wall, children = time.process_time(), time.perf_counter(), os.times()
    model.dde.compile_C(simplify=False, do_cse=False, chunk_size=model.helpers_per_agent, verbose=False)
    after = os.times()
    gcc = after.children_user + after.children_system - children.children_user - children.children_system
    row = {"N": n, "helpers": model.helpers, "helpers_per_agent": model.helpers_per_agent,
           "setup_cpu_s": setup_cpu, "templates_s": model.templates_s, "instantiate_s": model.instantiate_s,
           "compile_wall_s": time.perf_counter() - wall, "compile_cpu_s": time.process_time() - cpu + gcc,
           "gcc_cpu_s": gcc, "runs": []}
    x0 = probe.states[0]
    times = np.arange(1, round(HORIZON / OUTPUT_STEP) + 1) * OUTPUT_STEP
    arrays = {}
    for tolerance in tolerances:
        timed, beside = [], {method: [] for method in LADDER}
        for _ in range(_repeats(n)):  # jitcdde and the flat engine in turn, in the same seconds (see INTERLEAVED)
            timed.append(_integrate(model.dde, x0, times, tolerance))
            if tolerance == TOLERANCE:
                for method in LADDER:
                    beside[method].append(_run(network, method, tolerance).timing["integrate_cpu_s"])
        states, cpu_s, wall_s, _ = min(timed, key=lambda run: run[1])
        if tolerance == TOLERANCE:
            row["interleaved"] = {"jitcdde_cpu_s": [run[1] for run in timed], **{f"{m}_cpu_s": v for m, v in
                                                                                beside.items()}}
        _, _, _, counter = _integrate(model.dde, x0, times, tolerance, count=True)  # the same steps, counted
        row["runs"].append({"tolerance": tolerance, "integrate_cpu_s": cpu_s, "integrate_wall_s": wall_s,
                            "attempts": counter.attempts, "accepted": counter.accepted,
                            "rejected": counter.attempts - counter.accepted, "rhs_evaluations": 3 * counter.attempts})
        arrays[f"tol_{tolerance:g}"] = states
    np.savez(out + ".npz", **arrays)
    Path(out).write_text(json.dumps(row))


def _run_jitcdde(n: int, tolerances: list[float]) -> tuple[dict, dict]:
    """jitcdde in a child process with an unlimited stack: its summary and its states by tolerance."""
    out = tempfile.mktemp(suffix=".json", prefix=f"jitcdde_{n}_")

    def unlimited_stack():
        resource.setrlimit(resource.RLIMIT_STACK, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))

    command = [sys.executable, __file__, "--worker", str(n), "--tolerances", *map(str, tolerances), "--out", out]
    subprocess.run(command, check=True, preexec_fn=unlimited_stack)
    row = json.loads(Path(out).read_text())
    with np.load(out + ".npz") as data:
        states = {key: data[key] for key in data.files}
    for path in (out, out + ".npz"):
        os.remove(path)
    return row, states


# --------------------------------------------------------------------------------------------- the flat engine
def _record(network) -> Record | None:
    """What the flat engine's runs keep (:data:`TRACE_MAX`): everything, or the states at the samples."""
    return None if network.n_agents <= TRACE_MAX else Record(signals=(), links=False)


def _run(network, method: str, tolerance: float, threads: int = 1, horizon: float = HORIZON):
    """One flat-engine run of the comparison: to ``horizon``, the samples, rtol = atol = ``tolerance``."""
    return simulate_flat(network, horizon, output_step=OUTPUT_STEP, method=method, rtol=tolerance, atol=tolerance,
                         threads=threads, record=_record(network))


def _flat(network, method: str, tolerance: float, reference) -> dict:
    runs = []
    for _ in range(_repeats(network.n_agents)):
        cpu, wall = time.process_time(), time.perf_counter()
        result = _run(network, method, tolerance)
        runs.append((result, time.process_time() - cpu, time.perf_counter() - wall))
    result, cpu, wall = min(runs, key=lambda run: run[0].timing["integrate_cpu_s"])
    integrate = result.timing["integrate_cpu_s"]
    return {"method": method, "tolerance": tolerance, "threads": 1, "call_cpu_s": cpu, "call_wall_s": wall,
            "integrate_cpu_s": integrate, "integrate_wall_s": result.timing["integrate_s"],
            "startup_cpu_s": cpu - integrate, "accepted": result.steps, "rejected": result.rejected_steps,
            "rhs_evaluations": result.rhs_evaluations,
            "us_per_agent_eval": 1e6 * integrate / result.rhs_evaluations / network.n_agents,
            **_errors(result.states[1:], reference)}


def equal_accuracy(runs: list[dict], target: float) -> dict | None:
    """The method's cost at the error ``target`` (jitcdde's), read off its work-precision line.

    Between the two runs of the ladder whose largest state errors bracket ``target``, the CPU time and the
    evaluations are interpolated linearly in log(error) (a method's cost is a power of its error); the tolerance
    likewise. None when no two runs bracket it.

    Parameters
    ----------
    runs : list of dict
        Runs of one method (``tolerance``, ``state_error``, ``integrate_cpu_s``, ``rhs_evaluations``), loosest first.
    target : float
        The error to match.
    """
    for loose, tight in zip(runs, runs[1:]):
        if tight["state_error"] <= target <= loose["state_error"]:
            span = np.log(loose["state_error"]) - np.log(tight["state_error"])
            w = 0.0 if span == 0 else (np.log(loose["state_error"]) - np.log(target)) / span

            def between(key, w=w, loose=loose, tight=tight):
                return float(np.exp((1 - w) * np.log(loose[key]) + w * np.log(tight[key])))

            return {"tolerance": between("tolerance"), "integrate_cpu_s": between("integrate_cpu_s"),
                    "rhs_evaluations": round(between("rhs_evaluations")), "state_error": target,
                    "between": [loose["tolerance"], tight["tolerance"]]}
    return None


def _row(n: int, with_jitcdde: bool) -> dict:
    row = {"N": n, "load_before": _load(), "every_step_trace": n <= TRACE_MAX}
    network = swarm(n)
    _run(network, "dopri5", TOLERANCE, horizon=OUTPUT_STEP)  # the kernel compiled or loaded, outside the timing
    reference = _run(network, "dopri5", REFERENCE_TOLERANCE)
    row["reference"] = {"method": "dopri5", "tolerance": REFERENCE_TOLERANCE, "accepted": reference.steps}
    target = None
    if with_jitcdde:
        tolerances = [TOLERANCE] + ([CHECK_TOLERANCE] if n == CHECK_SIZE else [])
        jit, states = _run_jitcdde(n, tolerances)
        for run in jit["runs"]:
            run |= _errors(states[f"tol_{run['tolerance']:g}"], reference)
            run["us_per_agent_eval"] = 1e6 * run["integrate_cpu_s"] / run["rhs_evaluations"] / n
        row["jitcdde"] = jit
        target = jit["runs"][0]["state_error"]
        both = jit["interleaved"]
        both["ratios"] = {m: min(both[f"{m}_cpu_s"]) / min(both["jitcdde_cpu_s"]) for m in LADDER}
        print(f"  N = {n}: jitcdde compile {jit['compile_cpu_s']:.1f} s CPU, integrate "
              f"{jit['runs'][0]['integrate_cpu_s']:.3f} s CPU, error {target:.1e}", flush=True)
    for method, ladder in LADDER.items():
        runs = [_flat(network, method, tol, reference) for tol in ladder]
        same = next(r for r in runs if r["tolerance"] == TOLERANCE)
        chosen = equal_accuracy(runs, target) if target is not None else None
        row[method] = {"runs": runs, "same_tolerance": same, "equal_accuracy": chosen}
        if target is not None:
            j = row["jitcdde"]["runs"][0]["integrate_cpu_s"]
            same["over_jitcdde"] = same["integrate_cpu_s"] / j
            if chosen is not None:
                chosen["over_jitcdde"] = chosen["integrate_cpu_s"] / j
        print(f"  N = {n}: {method} at 1e-8 {same['integrate_cpu_s']:.3f} s CPU, error {same['state_error']:.1e}"
              + (f"; at equal accuracy (tol {chosen['tolerance']:g}) {chosen['integrate_cpu_s']:.3f} s"
                 if chosen else "")
              + (f"; at 1e-8 in turn with jitcdde {row['jitcdde']['interleaved']['ratios'][method]:.2f}x"
                 if target is not None else ""), flush=True)
    if n >= 10_000:
        row["threads"] = _threads(network)
    row["load_after"] = _load()
    return row


def _threads(network) -> dict:
    """One and two threads at jitcdde's tolerance, in turn (1, 2, 1, 2, ...: the machine's pace drifts), the least
    wall time of each of :data:`REPEATS`; whether the two give the same bits."""
    out = {}
    for method in LADDER:
        runs = {1: [], 2: []}
        for _ in range(REPEATS):
            for threads in (1, 2):
                runs[threads].append(_run(network, method, TOLERANCE, threads))
        one, two = (min(r.timing["integrate_s"] for r in runs[k]) for k in (1, 2))
        out[method] = {"one_wall_s": one, "two_wall_s": two, "speedup": one / two, "repeats": REPEATS,
                       "same_bits": all(np.array_equal(r.states, runs[1][0].states) for r in runs[1] + runs[2])}
        print(f"  N = {network.n_agents}: {method} on two threads {out[method]['speedup']:.2f}x "
              f"({one:.2f} s -> {two:.2f} s wall)", flush=True)
    return out


def _threads_again(rows: list[dict], sizes: list[int]) -> None:
    """Re-measure the threads of the stored rows at ``sizes`` (``--threads``), the rest of each row kept."""
    for row in rows:
        if row["N"] in sizes and row["N"] >= 10_000:
            network = swarm(row["N"])
            _run(network, "dopri5", TOLERANCE, horizon=OUTPUT_STEP)  # the kernel loaded, outside the timing
            row["threads"] = _threads(network) | {"load": [_load()]}


def _table(rows: list[dict]) -> str:
    lines = ["| N | jitcdde compile CPU s | jitcdde integrate CPU s | evals (acc / rej) | error | "
             "bs23 at 1e-8: CPU s (ratio) | evals (acc / rej) | error | bs23 equal accuracy: tol, CPU s (ratio) | "
             "dopri5 equal accuracy: tol, CPU s (ratio) | evals | error | in turn at 1e-8: bs23, dopri5 | load |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        j = r.get("jitcdde", {}).get("runs", [{}])[0]
        b, be, de = r["bs23"]["same_tolerance"], r["bs23"]["equal_accuracy"], r["dopri5"]["equal_accuracy"]

        def ratio(run):
            return f" ({run['over_jitcdde']:.2f}×)" if run and "over_jitcdde" in run else ""

        def turns(row):
            ratios = row.get("jitcdde", {}).get("interleaved", {}).get("ratios")
            return f"{ratios['bs23']:.2f}×, {ratios['dopri5']:.2f}×" if ratios else "—"

        def chosen(run):
            return f"{run['tolerance']:.1e}, {run['integrate_cpu_s']:.3f}{ratio(run)}" if run else "—"

        jit = (f"{r['jitcdde']['compile_cpu_s']:.1f} | {j['integrate_cpu_s']:.3f} | {j['rhs_evaluations']:,} "
               f"({j['accepted']} / {j['rejected']}) | {j['state_error']:.1e}") if j else "— | — | — | —"
        lines.append(f"| {r['N']} | {jit} | {b['integrate_cpu_s']:.3f}{ratio(b)} | {b['rhs_evaluations']:,} "
                     f"({b['accepted']} / {b['rejected']}) | {b['state_error']:.1e} | {chosen(be)} | {chosen(de)} | "
                     + (f"{de['rhs_evaluations']:,} | {de['state_error']:.1e}" if de else "— | —")
                     + f" | {turns(r)} | {r['load_before'][0]:.1f}–{r['load_after'][0]:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    """Run the comparison, print its table and write ``benchmarks/results_jitcdde.json``.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``--sizes``, ``--jitcdde-max``, ``--out``).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    parser.add_argument("--jitcdde-max", type=int, default=1000, help="largest N jitcdde runs at")
    parser.add_argument("--out", default=str(HERE / "results_jitcdde.json"))
    parser.add_argument("--add", action="store_true",
                        help="keep the rows of --out at the other sizes (each row keeps its own load average)")
    parser.add_argument("--threads", action="store_true",
                        help="only re-measure one against two threads of the stored rows at --sizes (N >= 10^4)")
    parser.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--tolerances", type=float, nargs="*", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        jitcdde_worker(args.worker, args.tolerances, args.out)
        return {}
    warnings.simplefilter("ignore")
    if args.threads:
        report = json.loads(Path(args.out).read_text())
        _threads_again(report["rows"], args.sizes)
        Path(args.out).write_text(json.dumps(report, indent=1))
        return report
    kept = []
    if args.add and Path(args.out).is_file():
        kept = [r for r in json.loads(Path(args.out).read_text())["rows"] if r["N"] not in args.sizes]
    rows = []
    for n in args.sizes:
        rows.append(_row(n, n <= args.jitcdde_max))
        rows_now = sorted(kept + rows, key=lambda r: r["N"])
        report = {"rows": rows_now, "horizon_s": HORIZON, "tolerance": TOLERANCE, "load_average": _load()}
        Path(args.out).write_text(json.dumps(report, indent=1))  # kept after every size
    print(_table(report["rows"]))
    return report


if __name__ == "__main__":
    main()
