"""What the exact output grid and the metrics on every step cost: ratios side by side in one run.

For each network, CPU time of a run of the flat engine's C backend (and of the block engine on the paper's
quadrotors) in four variants, each the best of ``--repeat``:

* **grid on the steps** (T = 0.5 s): the output step 0.01 s is a whole number of steps, nothing is interpolated;
* **grid between the steps** (T = 0.50037 s, h = T / 501): the samples come from the stored steps around them
  (engines/grid.py: Hermite states, the outputs' cubic through four steps);
* each of the two **without the metric signals at every step** (the kernel keeps no trace; what every run cost
  before the metrics were computed on the integrator's steps).

    python benchmarks/bench_time_grid.py [--repeat 3] [--json benchmarks/results_time_grid.json]

The load average is printed with the table; the numbers of docs/performance.md come from it.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from contextlib import contextmanager
from unittest import mock

import numpy as np

from afsmc_blocks import paper, simulate
from afsmc_blocks.engines import blocks as block_engine
from afsmc_blocks.engines import kernel as compiled
from afsmc_blocks.scenario import load_scenario


@contextmanager
def without_trace():
    """Runs that keep no metric signals at every step (the kernel's and the block engine's trace switched off)."""
    empty = (np.zeros(0, dtype=int), [])
    with mock.patch.object(compiled, "metric_agents", lambda record, n: []), \
            mock.patch.object(compiled, "EVERY_STEP_SUMMARY", ()), \
            mock.patch.object(block_engine, "every_step_columns", lambda labels, agents=None: empty):
        yield


def best(run, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        run()
        times.append(time.process_time() - t0)
    return min(times)


def networks():
    """(name, build(T) -> (network, record), horizon, engine); the swarms keep what ``simulation.record = "auto"``
    keeps: everything up to 100 agents, the summary beyond."""
    yield "quadrotor_paper (3 agents, 15 s)", (lambda T: (paper.quadrotor_network(delay=T), None)), 15.0, "flat"
    yield "quadrotor_paper (3 agents, 2 s)", (lambda T: (paper.quadrotor_network(delay=T), None)), 2.0, "blocks"
    for n in (100, 2000):
        def build(T, n=n):
            scenario = load_scenario("quadrotor_swarm", [f"agents={n}", f"delay.T={T}"])
            return scenario.build(), scenario.record
        yield f"quadrotor_swarm ({n} agents, 2 s)", build, 2.0, "flat"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    for name, build, horizon, engine in networks():
        row = {"network": name, "engine": engine}
        for label, T in (("on", 0.5), ("between", 0.50037)):
            network, record = build(T)
            simulate(network, 0.02, engine=engine, output_step=0.01, record=record)  # compile, warm

            def run(network=network, horizon=horizon, engine=engine, record=record):
                return simulate(network, horizon, engine=engine, output_step=0.01, record=record)

            row[f"{label}_s"] = best(run, args.repeat)
            with without_trace():
                row[f"{label}_no_trace_s"] = best(run, args.repeat)
        rows.append(row)
        print(row, flush=True)
    load = os.getloadavg()
    print(f"\nload average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (2 cores)\n")
    print("| network | engine | on the steps | between the steps | trace cost (on) | trace cost (between) | "
          "between / on |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['network']} | {r['engine']} | {r['on_s']:.3f} s | {r['between_s']:.3f} s | "
              f"{r['on_s'] / r['on_no_trace_s']:.2f}x | {r['between_s'] / r['between_no_trace_s']:.2f}x | "
              f"{r['between_s'] / r['on_s']:.2f}x |")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"load": load, "rows": rows}, handle, indent=1)


if __name__ == "__main__":
    main()
