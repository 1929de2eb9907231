"""Classical fixed-step RK4 with stage callbacks: the integrator of the block engine and the numpy flat engine.

The C kernel and the FMUs run the same scheme from one C header (``fmus/afsmc_rk4.h``), with the
same order of operations, so their results agree with these to rounding.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import SimulationDivergedError
from .driver import Position, Samples, drive

__all__ = ["run_rk4"]


def run_rk4(stage: Callable, x: np.ndarray, h: float, n_steps: int, stride: int, *, sample: Callable,
            check: Callable, progress: bool = False) -> Samples:
    """Integrate ``n_steps`` RK4 steps of ``h`` from ``x``, sampling every ``stride`` steps.

    Parameters
    ----------
    stage : callable
        ``stage(n, j, t, x) -> (xdot, aux)`` for stage ``j`` (0..3) of step ``n``; an exact
        delay engine records the stage values it needs here.
    x : ndarray
        Initial state.
    h : float
        Step.
    n_steps : int
        Number of steps.
    stride : int
        A sample every ``stride`` steps (from the stage-0 ``aux``), and one at the end.
    sample : callable
        ``sample(aux) -> outputs`` of the stored sample.
    check : callable
        ``check(t, x)`` after every step; raises when the run diverged.
    progress : bool, default False
        Show a tqdm progress bar.

    Returns
    -------
    Samples
        With ``diverged`` set when ``check`` or ``stage`` raised
        :class:`~afsmc_blocks.errors.SimulationDivergedError` (:meth:`Samples.result` raises it).
    """
    times, outs, states = [], [], []
    current = [x]

    def advance(n0: int, n1: int, position: Position) -> None:
        x = current[0]
        for n in range(n0, n1):
            position.step = n
            t = n * h
            k1, aux = stage(n, 0, t, x)
            if n % stride == 0:
                times.append(t)
                outs.append(sample(aux))
                states.append(x.copy())
            k2 = stage(n, 1, t + h / 2, x + h / 2 * k1)[0]
            k3 = stage(n, 2, t + h / 2, x + h / 2 * k2)[0]
            k4 = stage(n, 3, t + h, x + h * k3)[0]
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            current[0] = x
            check(t + h, x)

    def finish() -> None:
        # final sample: the packets at t_final need the stage-0 history of step n_steps
        x = current[0]
        _, aux = stage(n_steps, 0, n_steps * h, x)
        times.append(n_steps * h)
        outs.append(sample(aux))
        states.append(x.copy())

    try:
        n, interrupted = drive(advance, finish, n_steps, h, progress=progress, chunk=lambda n0: 100)
    except SimulationDivergedError as exc:  # the samples so far go with it (Samples.result)
        return Samples(times, outs, states, False, 0, diverged=exc)
    return Samples(times, outs, states, interrupted, 4 * n + (1 if not interrupted else 0))
