"""Sweep benchmark: points per second on 1 and 2 local worker processes and on a 2-worker Dask LocalCluster.

Run from the repository root (a few minutes on 2 cores)::

    .venv/bin/python benchmarks/bench_sweep.py            # the table of docs/performance.md
    .venv/bin/python benchmarks/bench_sweep.py --points 8 --horizon 2

The sweep: the paper's quadrotor network (diagrams/quadrotor_paper.toml) over a grid of delays x
exchange gains, ``--horizon`` seconds at dt = 0.01 per point, the flat engine. Every backend runs
the same points into a fresh folder, and the rows are compared (they must be identical apart
from the wall time). The wall time of a run includes starting its workers (the fork server, or
the Dask cluster's workers already running: the cluster's own start is timed separately), the
up-front validation of every point and the consolidation of results.parquet. The start-up
column is the wall time of a 2-point sweep of two steps per point on the same backend.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout, not an installed copy

from afsmc_blocks.sweep import load_sweep, run_sweep  # noqa: E402

__all__ = ["sweep_text", "measure", "main"]


def sweep_text(points: int, horizon: float) -> str:
    """A sweep file of ``points`` points (delays x 2 gains) of ``horizon`` seconds each.

    Parameters
    ----------
    points : int
        An even number of points.
    horizon : float
        Simulated seconds per point.
    """
    delays = [round(0.1 * (k + 1), 3) for k in range(points // 2)]
    return f"""
name = "bench_sweep"
scenario = "{(ROOT / 'diagrams' / 'quadrotor_paper.toml').as_posix()}"
[fixed]
simulation.horizon = {horizon}
simulation.dt = 0.01
[grid]
delay.T = {delays}
controller.c = [1.0, 3.0]
"""


def measure(spec_path: Path, out: Path, **backend) -> dict:
    """Run the sweep once into ``out``; wall time, CPU time of this process and points per second.

    Parameters
    ----------
    spec_path : Path
        The sweep file.
    out : Path
        A fresh folder.
    **backend
        ``workers=`` or ``scheduler=`` for :func:`~afsmc_blocks.sweep.run_sweep`.
    """
    start = time.perf_counter()
    result = run_sweep(load_sweep(spec_path), out, **backend)
    wall = time.perf_counter() - start
    point_s = [r["wall_s"] for r in result.rows]
    return {"points": result.done, "wall_s": wall, "points_per_s": result.done / wall,
            "mean_point_wall_s": sum(point_s) / len(point_s), "counts": result.counts,
            "rows": [{k: v for k, v in r.items() if k != "wall_s"} for r in result.rows]}


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark, print the table and write ``benchmarks/results_sweep.json``.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``--points``, ``--horizon``, ``--no-dask``, ``--out``).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=16, help="points per run (even; default 16)")
    parser.add_argument("--horizon", type=float, default=4.0, help="simulated seconds per point (default 4)")
    parser.add_argument("--no-dask", action="store_true")
    parser.add_argument("--out", default=str(Path(__file__).with_name("results_sweep.json")))
    args = parser.parse_args(argv)

    load_before = os.getloadavg()
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        spec_path, tiny_path = Path(tmp) / "bench.toml", Path(tmp) / "tiny.toml"
        spec_path.write_text(sweep_text(args.points, args.horizon))
        tiny_path.write_text(sweep_text(2, 0.02))  # start-up cost: two points of two steps

        def both(name, **backend):
            tiny = measure(tiny_path, Path(tmp) / f"{name}-tiny", **backend)
            runs[name] = measure(spec_path, Path(tmp) / name, **backend)
            runs[name]["startup_s"] = tiny["wall_s"]

        for workers in (1, 2):
            both(f"local, {workers} worker{'s' if workers > 1 else ''}", workers=workers)
        if not args.no_dask:
            from distributed import LocalCluster

            start = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                              dashboard_address=":0") as cluster:
                startup = time.perf_counter() - start
                both("Dask LocalCluster, 2 workers", scheduler=cluster.scheduler_address)
                runs["Dask LocalCluster, 2 workers"]["cluster_start_s"] = startup
    reference = runs["local, 1 worker"]["rows"]
    print(f"{args.points} points of {args.horizon} s (quadrotor network, dt = 0.01, flat engine); "
          f"load average before: {load_before[0]:.2f}, after: {os.getloadavg()[0]:.2f}")
    print(f"{'backend':30} {'wall s':>7} {'points/s':>9} {'speed-up':>9} {'start-up s':>10} "
          f"{'points/s w/o start-up':>22} {'s/point':>8}  rows identical")
    base = runs["local, 1 worker"]["points_per_s"]
    for name, run in runs.items():
        same = run["rows"] == reference
        run["points_per_s_without_startup"] = run["points"] / max(1e-9, run["wall_s"] - run["startup_s"])
        print(f"{name:30} {run['wall_s']:7.1f} {run['points_per_s']:9.3f} {run['points_per_s'] / base:8.2f}x "
              f"{run['startup_s']:10.1f} {run['points_per_s_without_startup']:22.3f} {run['mean_point_wall_s']:8.2f}"
              f"  {same}")
        run["identical_to_1_worker"] = same
    for run in runs.values():
        run.pop("rows")
    doc = {"points": args.points, "horizon_s": args.horizon, "dt": 0.01, "cpu_count": os.cpu_count(),
           "load_average_before": load_before,
           "load_average_after": os.getloadavg(), "python": platform.python_version(), "runs": runs}
    Path(args.out).write_text(json.dumps(doc, indent=2))
    print(f"wrote {args.out}")
    return doc


if __name__ == "__main__":
    main()
