"""Parameter sweeps and Monte Carlo studies of scenarios, local or on a Dask cluster, resumable.

One module per concept:

* :mod:`~afsmc_blocks.sweep.spec`: the sweep file (base scenario, ``[fixed]``, ``[grid]``, ``[random]``);
* :mod:`~afsmc_blocks.sweep.points`: the deterministic list of points and their stable ids;
* :mod:`~afsmc_blocks.sweep.execute`: one point -> one row (never raises);
* :mod:`~afsmc_blocks.sweep.store`: the crash-safe journal, ``results.parquet`` / ``results.csv``, resume;
* :mod:`~afsmc_blocks.sweep.backends`: local worker processes or Dask;
* :mod:`~afsmc_blocks.sweep.runner`: all of it together (``afsmc sweep``);
* :mod:`~afsmc_blocks.sweep.plot`: heat maps, curves and histograms.

Typical use::

    from afsmc_blocks.sweep import load_sweep, run_sweep
    result = run_sweep(load_sweep("diagrams/sweep_delay_margin.toml"), "runs/delay_margin", workers=2)
    result.counts      # {'ok': ..., 'diverged': ..., 'error': ...}
"""

from .backends import DaskBackend, LocalBackend, SweepBackendError
from .execute import execute_point
from .plot import plot_sweep
from .points import Point, expand_points
from .runner import SweepInterrupted, SweepResult, format_summary, run_sweep
from .spec import SweepError, SweepSpec, load_sweep, parse_sweep
from .store import SweepStore

__all__ = ["load_sweep", "parse_sweep", "SweepSpec", "SweepError", "Point", "expand_points", "execute_point",
           "SweepStore", "LocalBackend", "DaskBackend", "SweepBackendError", "run_sweep", "SweepResult",
           "SweepInterrupted", "format_summary", "plot_sweep"]
