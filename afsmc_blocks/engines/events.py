"""Fixed-step RK4 with events: the block engine's integrator when a diagram has hybrid blocks (docs/theory.md §10.8).

The grid ``t_n = n h`` of :func:`~afsmc_blocks.engines.rk4.run_rk4` stays: the step still divides every link
delay, and samples are still taken at grid points. A step is first taken whole, with the stage-exact delay ring;
then

* a **state event** (an event indicator of a hybrid block changed between ``> 0`` and ``<= 0`` over the step) is
  located by bisection on the step's dense output, the cubic Hermite through the end states and derivatives,
  to :data:`EVENT_TOLERANCE` seconds; the step is redone by RK4 up to the event (and bisected on RK4 itself if
  that state has not crossed yet);
* a **time event** (a block's next event time inside the step) cuts the step there, so it lands on the
  integration's points; at a grid point it ends the step;
* a **step event** (a block asks for Event Mode after a completed integrator step) is handled where the step
  ends.

At an event the blocks' event iteration runs (:meth:`~afsmc_blocks.engines.hybrid.DiagramEvents.iterate`),
continuous states may be reset, and integration restarts from there with the rest of the grid step, in pieces
when more events follow. A block that asks to terminate stops the run cleanly: the result ends at that time with
``terminated`` set and the reason in ``termination``.

The delay ring keeps whole grid steps: for a step cut into pieces it records, at the grid's stage times, the link
inputs on the trajectory that was actually integrated (stage 0 at the step's start after its events, stages 1
and 2 at its middle from the dense output, stage 3 at its end before the events there), and inside the pieces a
delayed link delivers :meth:`~afsmc_blocks.engines.ring.DelayRing.read_between`. A discontinuity of a sender at
``t*`` reaches its receivers at ``t* + T``, inside their step like any kink of an input (order drops in that step
only).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import SimulationDivergedError
from .driver import Position, Samples, drive
from .grid import SamplePlan, hermite
from .hybrid import DiagramEvents, Termination

__all__ = ["run_rk4_events", "EVENT_TOLERANCE"]

#: How precisely a state event is located, in seconds (relative to ``max(1, |t|)``).
EVENT_TOLERANCE = 1e-12


def run_rk4_events(evaluate: Callable, clock: dict, record: Callable, events: DiagramEvents, x: np.ndarray,
                   h: float, n_steps: int, plan: SamplePlan, *, sample: Callable, check: Callable,
                   progress: bool = False, fine: np.ndarray | None = None) -> tuple[Samples, Termination | None]:
    """Integrate ``n_steps`` grid steps of ``h`` with events (see the module documentation).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(t, x) -> (xdot, y, u_all)``: the diagram at ``(t, x)``; its delayed links read where ``clock``
        says.
    clock : dict
        The position the delayed links read: ``step`` and ``stage`` on the grid, or ``theta`` (the fraction of
        ``step``) between stage times; set here before every evaluation.
    record : callable
        ``record(n, j, u_all)`` stores the link inputs of stage ``j`` of step ``n`` in the delay rings.
    events : DiagramEvents
        The diagram's hybrid blocks (built on an ``evaluate`` that reads ``clock``).
    x : ndarray
        Initial state.
    h : float
        The grid step.
    n_steps : int
        Number of grid steps.
    plan : SamplePlan
        The output grid, every sample on a grid step (:func:`~afsmc_blocks.engines.grid.fixed_grid` with
        ``exact_samples``: steps cut by events are not interpolated across); a sample is taken there after the
        events, and one at the end.
    sample : callable
        ``sample(y, u_all) -> outputs`` of a stored sample.
    check : callable
        ``check(t, x)`` after every step or piece; raises when the run diverged.
    progress : bool, default False
        Show a tqdm progress bar.
    fine : ndarray of int, optional
        Columns of ``sample(y, u_all)`` kept at every grid step (the metric signals).

    Returns
    -------
    samples, termination : Samples, Termination or None
    """
    times, outs, states = [], [], []
    every_t, every = [], []
    wanted = set(plan.step.tolist())
    count = [0]
    stop: list[Termination | None] = [None]
    tol_t = 1e-9 * h
    state = {"x": x}

    def at(n: int, j: int, t: float, xs: np.ndarray):
        clock.update(step=n, stage=j, theta=None)
        count[0] += 1
        return evaluate(t, xs)

    def between(n: int, t: float, xs: np.ndarray):
        clock.update(step=n, stage=0, theta=min(max((t - n * h) / h, 0.0), 1.0))
        count[0] += 1
        return evaluate(t, xs)

    def place(n: int, t: float) -> None:
        """Put the clock where an evaluation at ``t`` (in step ``n`` or at its end) reads."""
        if abs(t - (n + 1) * h) <= tol_t:
            clock.update(step=n + 1, stage=0, theta=None)
        elif abs(t - n * h) <= tol_t:
            clock.update(step=n, stage=0, theta=None)
        else:
            clock.update(step=n, stage=0, theta=(t - n * h) / h)

    def point(n: int, t: float, xs: np.ndarray):
        place(n, t)
        count[0] += 1
        return evaluate(t, xs)

    def rk4(n: int, ta: float, xa: np.ndarray, fa: np.ndarray, hs: float, whole: bool) -> np.ndarray:
        if whole:
            k2, _, u = at(n, 1, ta + hs / 2, xa + hs / 2 * fa)
            record(n, 1, u)
            k3, _, u = at(n, 2, ta + hs / 2, xa + hs / 2 * k2)
            record(n, 2, u)
            k4, _, u = at(n, 3, ta + hs, xa + hs * k3)
            record(n, 3, u)
        else:
            k2 = between(n, ta + hs / 2, xa + hs / 2 * fa)[0]
            k3 = between(n, ta + hs / 2, xa + hs / 2 * k2)[0]
            k4 = point(n, ta + hs, xa + hs * k3)[0]
        return xa + hs / 6 * (fa + 2 * k2 + 2 * k3 + k4)

    def events_at(n: int, t: float, xs: np.ndarray, u_all: np.ndarray, fired: set, event_time: float) -> np.ndarray:
        """Step completed at ``t``: step events, then the event iteration (time events are due there)."""
        more, request = events.step_completed(t, xs, u_all)
        if request is not None:
            stop[0] = request
            return xs
        place(n, t)
        xs, _, request = events.iterate(event_time, xs, fired | more)
        if request is not None:
            stop[0] = request
        return xs

    def locate(n: int, ta: float, xa: np.ndarray, fa: np.ndarray, za: np.ndarray, hs: float, xb: np.ndarray,
               fb: np.ndarray):
        """The first crossing in the piece ``[ta, ta + hs]``: its time and the RK4 state, derivative, inputs and
        indicators just after it."""
        lo, hi = 0.0, 1.0
        width = EVENT_TOLERANCE * max(1.0, abs(ta + hs))
        while (hi - lo) * hs > width:
            mid = 0.5 * (lo + hi)
            xm = hermite(xa, fa, xb, fb, hs, mid)
            _, _, um = between(n, ta + mid * hs, xm)
            if events.crossed(za, events.indicators(ta + mid * hs, xm, um)):
                hi = mid
            else:
                lo = mid
        while True:  # RK4 up to the crossing; its state must have crossed too, else bisect on RK4 itself
            xc = rk4(n, ta, xa, fa, hi * hs, False)
            fc, _, uc = point(n, ta + hi * hs, xc)
            zc = events.indicators(ta + hi * hs, xc, uc)
            if events.crossed(za, zc) or hi >= 1.0:
                return ta + hi * hs, xc, fc, uc, zc
            lo, hi = hi, min(1.0, hi + 2 * max(hi - lo, width / hs))

    def split(n: int, x0: np.ndarray, f0: np.ndarray, z0: np.ndarray) -> np.ndarray:
        """Step ``n`` in pieces ending at its events; records its ring stages from the trajectory."""
        t0, t1 = n * h, (n + 1) * h
        ta, xa, fa, za = t0, x0, f0, z0
        pieces, u_end = [], None
        while ta < t1 - tol_t and stop[0] is None:
            te = events.next_time()
            if te <= ta + tol_t:
                raise SimulationDivergedError(ta, None, f"a block reports its next time event at t = {te:.9g} s, "
                                                        "which is not after the current time")
            tb = te if te < t1 - tol_t else t1
            hs = tb - ta
            xb = rk4(n, ta, xa, fa, hs, False)
            fb, _, ub = point(n, tb, xb)
            zb = events.indicators(tb, xb, ub)
            fired = events.crossed(za, zb)
            if fired:
                tb, xb, fb, ub, zb = locate(n, ta, xa, fa, za, hs, xb, fb)
                fired = events.crossed(za, zb)
            pieces.append((ta, xa, fa, tb, xb, fb))
            check(tb, xb)
            if abs(tb - t1) <= tol_t:
                u_end = ub
            event_time = te if abs(te - tb) <= tol_t else tb
            xb = events_at(n, tb, xb, ub, fired, event_time)
            ta, xa = tb, xb
            if ta < t1 - tol_t and stop[0] is None:
                fa, _, ua = point(n, ta, xa)
                za = events.indicators(ta, xa, ua)
        if stop[0] is None:
            tm = t0 + h / 2
            a, xs_a, fs_a, b, xs_b, fs_b = next((p for p in pieces if p[0] <= tm <= p[3]), pieces[-1])
            xm = hermite(xs_a, fs_a, xs_b, fs_b, b - a, (tm - a) / (b - a) if b > a else 0.0)
            _, _, um = at(n, 1, tm, xm)
            record(n, 1, um)
            record(n, 2, um)
            record(n, 3, u_end)
        return xa

    def advance(n0: int, n1: int, position: Position) -> None:
        x = state["x"]
        for n in range(n0, n1):
            if stop[0] is not None:
                return
            position.step = n
            t0, t1 = n * h, (n + 1) * h
            f0, y0, u0 = at(n, 0, t0, x)
            record(n, 0, u0)
            if n == 0:  # events due at the start (discrete inputs, time events at t = 0)
                x, changed, request = events.iterate(0.0, x, set())
                if request is not None:
                    stop[0] = request
                    state["x"] = x
                    return
                if changed:
                    f0, y0, u0 = at(n, 0, t0, x)
                    record(n, 0, u0)
            row = sample(y0, u0) if n in wanted or fine is not None else None
            if n in wanted:
                times.append(t0)
                outs.append(row)
                states.append(x.copy())
            if fine is not None:
                every_t.append(t0)
                every.append(np.asarray(row)[fine])
            z0 = events.indicators(t0, x, u0)
            te = events.next_time()
            if te >= t1 - tol_t:
                x1 = rk4(n, t0, x, f0, h, True)
                _, _, u1 = at(n + 1, 0, t1, x1)
                if not events.crossed(z0, events.indicators(t1, x1, u1)):
                    check(t1, x1)
                    x = events_at(n, t1, x1, u1, set(), te if abs(te - t1) <= tol_t else t1)
                    state["x"] = x
                    continue
            x = split(n, x, f0, z0)
            state["x"] = x
        state["x"] = x

    def finish() -> None:
        x = state["x"]
        if stop[0] is not None:
            t = stop[0].time
            n = min(int(np.floor(t / h + 1e-9)), n_steps)
            _, y, u = point(n, t, x)
        else:
            t = n_steps * h
            _, y, u = at(n_steps, 0, t, x)
        times.append(t)
        outs.append(sample(y, u))
        states.append(x.copy())
        if fine is not None:
            if every_t and every_t[-1] >= t:  # stopped at the start of a step: that row is this one
                every_t.pop()
                every.pop()
            every_t.append(t)
            every.append(np.asarray(outs[-1])[fine])

    def chunk(done: int) -> int:
        return n_steps if stop[0] is not None else 50

    try:
        _, interrupted = drive(advance, finish, n_steps, h, progress=progress, chunk=chunk)
    except SimulationDivergedError as exc:  # the samples so far go with it (Samples.result)
        return Samples(times, outs, states, False, count[0], diverged=exc), stop[0]
    return Samples(times, outs, states, interrupted, count[0], every_step_t=np.asarray(every_t),
                   every_step=np.asarray(every)), stop[0]
