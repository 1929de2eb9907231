"""The flat engine's adaptive methods (bs23, dopri5): their tableaux, convergence to the fixed-step
reference, the Hermite delay history (delivered packets are the senders' logged packets exactly T
earlier), delays without a common step, determinism across chunks, Ctrl-C, memory, errors, options."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from afsmc_blocks import graph, paper, simulate, simulate_flat
from afsmc_blocks.cli import EXIT_BAD_INPUT, EXIT_OK, main
from afsmc_blocks.engines import METHODS, flat_adaptive, kernel
from afsmc_blocks.engines.flat_adaptive import ADAPTIVE_METHODS, PAIRS, breakpoints
from afsmc_blocks.engines.flat_model import FlatNetwork
from afsmc_blocks.engines.memory import run_bytes
from afsmc_blocks.engines.record import plan_record
from afsmc_blocks.errors import CompiledBackendError, DelayError, SimulationDivergedError, SingularPhiError
from afsmc_blocks.law.controllers import ControllerSettings
from afsmc_blocks.network.wiring import AgentSpec, build_network
from afsmc_blocks.plants import quadrotor, rip
from afsmc_blocks.scenario import ScenarioError, load_scenario
from afsmc_blocks.signals import PACKET_FIELDS
from support import link_models, quadrotors_with, random_tree_network

pytestmark = pytest.mark.skipif(kernel.compiler() is None, reason="no C compiler")

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
HORIZON = 4.0  # eight delays of 0.5 s: the history and its kinks are in play


def positions(result):
    return result.outputs[:, [k for k, label in enumerate(result.output_labels) if "_x1[" in label]]


# --------------------------------------------------------------------------- the tableaux
def _rk_solve(a, b, c, f, y0, t_final, n):
    h, y, t = t_final / n, y0, 0.0
    for _ in range(n):
        k = []
        for j in range(len(c)):
            k.append(f(t + c[j] * h, y + h * sum(a[j][i] * k[i] for i in range(j))))
        y, t = y + h * sum(bj * kj for bj, kj in zip(b, k)), t + h
    return y


@pytest.mark.parametrize("name", ADAPTIVE_METHODS)
def test_each_pair_has_its_stated_orders(name):
    """Observed convergence order of both solutions on y' = cos(t) y (exact: exp(sin t))."""
    pair = PAIRS[name]
    a = [[float(v) for v in row] for row in pair.a]
    c = [float(v) for v in pair.c]
    exact = math.exp(math.sin(2.0))
    for weights, order in ((pair.b, pair.order), (pair.b_hat, pair.error_order)):
        b = [float(v) for v in weights]
        errors = [abs(_rk_solve(a, b, c, lambda t, y: math.cos(t) * y, 1.0, 2.0, n) - exact) for n in (64, 128)]
        observed = math.log2(errors[0] / errors[1])
        assert abs(observed - order) < 0.3, (name, order, observed)


@pytest.mark.parametrize("name", ADAPTIVE_METHODS)
def test_each_dense_output_has_its_stated_order(name):
    """One step of y' = cos(t) y from t = 0.3, interpolated inside: the error falls as h^(dense_order + 1)
    (bs23's cubic Hermite: h^4; dopri5's quartic: h^5)."""
    pair = PAIRS[name]
    a = [[float(v) for v in row] for row in pair.a]
    c, P = [float(v) for v in pair.c], [[float(v) for v in row] for row in pair.dense]

    def error(h, theta=0.5, t0=0.3):
        y0 = math.exp(math.sin(t0))
        k = []
        for j in range(len(c)):
            y = y0 + h * sum(a[j][i] * k[i] for i in range(j))
            k.append(math.cos(t0 + c[j] * h) * y)
        y = y0 + h * sum(k[i] * sum(P[i][q] * theta ** (q + 1) for q in range(len(P[0]))) for i in range(len(c)))
        return abs(y - math.exp(math.sin(t0 + theta * h)))

    observed = math.log2(error(0.1) / error(0.05))
    assert abs(observed - (pair.dense_order + 1)) < 0.3, (name, observed)


def test_a_tableau_that_is_not_fsal_is_refused():
    bs = PAIRS["bs23"]
    with pytest.raises(ValueError, match="not FSAL"):
        flat_adaptive.EmbeddedPair("bad", 3, 2, bs.c, bs.a[:-1] + (bs.b_hat,), bs.b, bs.b_hat, bs.dense, 3)
    with pytest.raises(ValueError, match="dense output must end"):
        flat_adaptive.EmbeddedPair("bad", 3, 2, bs.c, bs.a, bs.b, bs.b_hat, bs.dense[::-1], 3)


def test_methods_are_listed_once():
    assert METHODS == ("rk4", *ADAPTIVE_METHODS)


def test_breakpoints_are_the_sums_of_up_to_three_delays():
    np.testing.assert_allclose(breakpoints([0.3, 0.5, 0.0], 1.2), [0.3, 0.5, 0.6, 0.8, 0.9, 1.0, 1.1, 1.2])
    assert breakpoints([0.0], 2.0).tolist() == [2.0]
    assert breakpoints([0.5], 1.0).tolist() == [0.5, 1.0]  # t_final itself only once
    many = breakpoints(np.random.default_rng(0).uniform(0.1, 1.0, 200), 15.0)  # 1.3 million sums
    assert len(many) <= 100_001 and np.diff(many).min() > 1e-8 * 15 and many[-1] == 15.0


def test_a_step_lands_exactly_on_the_horizon():
    """A network at rest: the steps grow fast, and the last one starts before t_final / 2, where bp - t + t
    need not be bp. The run ends exactly at t_final, the same way every time."""
    net = paper.rip_network()
    t_final = 0.021761058701956732
    runs = [simulate_flat(net, t_final, x0=np.zeros(net.initial_state().size), method="bs23") for _ in range(3)]
    work = {(r.steps, r.rejected_steps, r.rhs_evaluations) for r in runs}
    assert work == {(runs[0].steps, 0, runs[0].rhs_evaluations)}
    assert runs[0].t[-1] == t_final and runs[0].steps <= 5


# --------------------------------------------------------------------------- accuracy
@pytest.fixture(scope="module")
def references():
    """RK4 references on the paper networks, with the change from doubling their step.

    The RIP network's first 0.1 s is a fast transient of the weights: at dt = 1e-3 halving the step
    still moves the positions by 2e-4, so its reference takes dt = 1e-3 / 64.
    """
    out = {}
    for name, builder, dt in (("quadrotor", paper.quadrotor_network, 1e-3), ("rip", paper.rip_network, 1e-3 / 64)):
        net = builder()
        ref = simulate_flat(net, HORIZON, dt=dt, output_step=0.01, backend="c")
        coarse = simulate_flat(net, HORIZON, dt=2 * dt, output_step=0.01, backend="c")
        out[name] = (net, ref, np.abs(positions(coarse) - positions(ref)).max())
    return out


@pytest.mark.parametrize("network", ["quadrotor", "rip"])
@pytest.mark.parametrize("method", ADAPTIVE_METHODS)
def test_adaptive_methods_converge_to_the_fixed_step_reference(references, network, method):
    net, ref, step_doubling_change = references[network]
    assert step_doubling_change < 1e-8  # RK4: the reference's own error is about 1/15 of this
    errors = []
    for tol in (1e-6, 1e-8, 1e-10):
        result = simulate_flat(net, HORIZON, output_step=0.01, method=method, rtol=tol, atol=tol)
        assert result.method == method and result.backend == "c"
        np.testing.assert_array_equal(result.t, ref.t)
        assert result.output_labels == ref.output_labels and result.state_labels == ref.state_labels
        errors.append(np.abs(positions(result) - positions(ref)).max())
    assert errors[0] > 10 * errors[1] > 100 * errors[2], errors  # each 100x tighter: >= 10x closer
    assert errors[2] < 1e-8  # docs/theory.md §10: tightening the tolerance changes the trajectories by < 1e-8
    assert np.abs(result.states - ref.states).max() < 1e-6  # the weights too
    assert np.abs(ref.states[-1] - ref.states[0]).max() > 0.5  # the network moved


def test_work_counts_add_up():
    """One evaluation at the start, stages - 1 per attempted step (FSAL), one per later sample."""
    net = paper.quadrotor_network()
    for method in ADAPTIVE_METHODS:
        result = simulate_flat(net, 2.0, output_step=0.1, method=method)
        attempts = result.steps + result.rejected_steps
        assert result.rhs_evaluations == 1 + (PAIRS[method].stages - 1) * attempts + (len(result.t) - 1)
        assert result.step == pytest.approx(2.0 / result.steps)
    capped = simulate_flat(net, 2.0, output_step=0.1, method="dopri5", max_step=0.01)
    assert capped.steps >= 200


# --------------------------------------------------------------------------- the delay history
def _chain_with_two_delays(delays):
    agents = [AgentSpec(quadrotor(), z0) for z0 in paper.QUADROTOR_INITIAL]
    return build_network(graph.chain(3), agents, reference=[1.0, 1.0], delay={(1, 2): delays[0], (2, 3): delays[1]})


@pytest.mark.parametrize("method", ADAPTIVE_METHODS)
def test_delivered_packets_are_the_senders_logged_packets_exactly_T_earlier(method):
    """docs/theory.md §10: the delivered packet (x1, x2, f1, Jf and s) at t is the sender's at t - T, and P(0)
    before T."""
    net = _chain_with_two_delays((0.3, 0.5))
    result = simulate_flat(net, 1.5, output_step=0.01, method=method)
    checked = 0
    for (j, i), T in net.delays.items():
        shift = round(T / 0.01)
        for fld in PACKET_FIELDS:
            for k in range(2):
                delivered = result[f"link{j}to{i}_{fld}[{k}]"]
                sent = result[f"agent{j}.{fld}[{k}]"]
                np.testing.assert_allclose(delivered[shift:], sent[:-shift], rtol=0, atol=1e-12)
                np.testing.assert_array_equal(delivered[:shift], np.full(shift, sent[0]))
                checked += np.ptp(sent[:-shift]) > 1e-3
    assert checked >= 10  # most fields moved: the identity is not between constants


def test_delays_without_a_common_step():
    """T = 0.5 and 0.5 sqrt(2): no common step for rk4; both adaptive methods agree with each other."""
    net = _chain_with_two_delays((0.5, 0.5 * math.sqrt(2)))
    with pytest.raises(DelayError, match="no common step"):
        simulate_flat(net, 1.0)
    bs = simulate_flat(net, HORIZON, output_step=0.01, method="bs23", rtol=1e-10, atol=1e-10)
    dp = simulate_flat(net, HORIZON, output_step=0.01, method="dopri5", rtol=1e-11, atol=1e-11)
    assert np.abs(positions(bs) - positions(dp)).max() < 1e-8
    assert np.abs(positions(bs)[-1] - positions(bs)[0]).max() > 0.5


def test_zero_delay_links_and_per_link_delays_on_a_random_tree():
    """T in {0, 0.05, 0.1, 0.25} per link, 30 agents: T = 0 links deliver the current packet."""
    net = random_tree_network(30, seed=5, delays=[0.0, 0.05, 0.1, 0.25])
    ref = simulate_flat(net, 0.8, output_step=0.05, backend="c")
    result = simulate_flat(net, 0.8, output_step=0.05, method="bs23", rtol=1e-10, atol=1e-10)
    assert np.abs(positions(result) - positions(ref)).max() < 1e-8
    assert np.abs(result.states - ref.states).max() < 1e-6


def test_delayed_cycles_mixed_delays_and_a_leader_that_receives():
    """A bidirectional chain with a different delay on each direction, one of them 0: the sender's
    in-neighbour is the receiver itself, and the leader (agent 1) listens to agent 2."""
    agents = [AgentSpec(quadrotor(), z0) for z0 in paper.QUADROTOR_INITIAL]
    delay = {(1, 2): 0.5, (2, 1): 0.3, (2, 3): 0.0, (3, 2): 0.2}
    net = build_network(graph.bidirectional_chain(3), agents, reference=[1.0, 1.0], delay=delay)
    assert net.graph.neighbours(1)  # the leader receives
    ref = simulate_flat(net, 2.0, output_step=0.01, backend="c")
    for method in ADAPTIVE_METHODS:
        result = simulate_flat(net, 2.0, output_step=0.01, method=method, rtol=1e-10, atol=1e-10)
        assert np.abs(positions(result) - positions(ref)).max() < 1e-8, method
    assert np.abs(positions(ref)[-1] - positions(ref)[0]).max() > 0.1


def test_zero_delays_on_a_cycle():
    agents = [AgentSpec(rip(), z0) for z0 in paper.RIP_INITIAL]
    net = build_network(graph.bidirectional_chain(3), agents, reference=[0.0], delay=0.0)
    ref = simulate_flat(net, 0.5, dt=1e-3 / 32, output_step=0.01, backend="c")  # the RIP transient: see above
    result = simulate_flat(net, 0.5, output_step=0.01, method="dopri5", rtol=1e-10, atol=1e-10)
    assert np.abs(positions(result) - positions(ref)).max() < 1e-8
    assert np.abs(ref.states[-1] - ref.states[0]).max() > 1e-2


# --------------------------------------------------------------------------- runs
def test_results_do_not_depend_on_where_the_run_is_cut(monkeypatch):
    net = paper.quadrotor_network()
    whole = simulate_flat(net, 2.0, output_step=0.05, method="bs23")
    monkeypatch.setattr(flat_adaptive, "chunk_planner", lambda: (lambda done: 1))  # a C call per 1 ms
    cut = simulate_flat(net, 2.0, output_step=0.05, method="bs23")
    np.testing.assert_array_equal(cut.states, whole.states)
    np.testing.assert_array_equal(cut.outputs, whole.outputs)
    assert (cut.steps, cut.rejected_steps, cut.rhs_evaluations) == (whole.steps, whole.rejected_steps,
                                                                    whole.rhs_evaluations)


def test_ctrl_c_keeps_the_finished_samples(monkeypatch):
    net = paper.quadrotor_network()
    whole = simulate_flat(net, 2.0, output_step=0.05, method="dopri5")
    original, calls = flat_adaptive.AdaptiveRun.advance, []

    def advance(self, X, t_stop):
        calls.append(t_stop)
        if len(calls) == 3:
            raise KeyboardInterrupt
        original(self, X, t_stop)

    monkeypatch.setattr(flat_adaptive.AdaptiveRun, "advance", advance)
    with pytest.warns(UserWarning, match="interrupted"):
        part = simulate_flat(net, 2.0, output_step=0.05, method="dopri5")
    assert part.interrupted and 1 < len(part.t) < len(whole.t)
    np.testing.assert_array_equal(part.states, whole.states[:len(part.t)])


def test_the_history_does_not_grow_with_the_horizon():
    net = paper.quadrotor_network()
    short = simulate_flat(net, 3.0, output_step=0.1, method="bs23")
    long = simulate_flat(net, 12.0, output_step=0.1, method="bs23")
    assert long.steps > short.steps
    assert long.history_bytes == short.history_bytes > 0


@pytest.mark.parametrize("delays,wrapped_part", [((0.02, 0.1), "start"), ((0.01, 0.1), "end")])
def test_the_history_grows_in_place_without_changing_the_run(monkeypatch, delays, wrapped_part):
    """From a first block of one step the history grows by half many times, also while it wraps around (the
    ring's start is then moved after the old end, or its older part to the new end): the run is the same."""
    net = _chain_with_two_delays(delays)
    whole = simulate_flat(net, HORIZON, output_step=0.05, method="dopri5")
    original, growths = flat_adaptive.AdaptiveRun.advance, []

    def advance(self, X, t_stop):
        cap, head = self.ad.cap, self.ad.head
        original(self, X, t_stop)
        if self.ad.cap > cap:
            growths.append((cap, head, self.ad.cap))

    monkeypatch.setattr(flat_adaptive, "HISTORY_FIRST_BLOCK", 1)
    monkeypatch.setattr(flat_adaptive, "chunk_planner", lambda: (lambda done: 1))  # at most a step or two per call
    monkeypatch.setattr(flat_adaptive.AdaptiveRun, "advance", advance)
    small = simulate_flat(net, HORIZON, output_step=0.05, method="dopri5")
    assert len(growths) >= 8 and growths[0] == (0, 0, 1) and small.history_bytes < whole.history_bytes
    wrapped = {"start" if new - old >= head else "end" for old, head, new in growths if head > 0}
    assert wrapped_part in wrapped
    np.testing.assert_array_equal(small.states, whole.states)
    np.testing.assert_array_equal(small.outputs, whole.outputs)


@pytest.mark.parametrize("method", ADAPTIVE_METHODS)
def test_no_step_is_kept_that_no_link_asks_for(method):
    """A link of delay T asks at t <= t_final for t - T: over a horizon no longer than the shortest delay
    every packet is P(0) and nothing is kept; the history holds y, f (and dopri5's theta^4 coefficient)
    for each plant state of the senders and of their in-neighbours, per step."""
    net = _chain_with_two_delays((0.3, 0.5))
    assert simulate_flat(net, 0.3, output_step=0.01, method=method).history_bytes == 0
    longer = simulate_flat(net, 0.6, output_step=0.01, method=method)
    states = 2 * len(quadrotor().state_names)  # agents 1 and 2: the senders (agent 1 is agent 2's in-neighbour)
    assert PAIRS[method].history_values == {"bs23": 2, "dopri5": 3}[method]
    capacities, cap = [], flat_adaptive.HISTORY_FIRST_BLOCK  # the ring grows by half from its first block
    while cap < 10 ** 5:
        capacities.append(cap)
        cap += cap // 2
    held = {8 * (c * (2 + PAIRS[method].history_values * states) + 2 * states) for c in capacities}
    assert longer.history_bytes in held and longer.steps > flat_adaptive.HISTORY_FIRST_BLOCK
    # the memory estimate before a run counts the first block of the same agents
    model = FlatNetwork(net, None)
    estimate = run_bytes(model, plan_record(model, None), 61, method=method)
    assert estimate["delay history"] == min(held)


def test_scenarios_and_the_cli_run_adaptive_methods(tmp_path):
    scenario = load_scenario(DIAGRAMS / "quadrotor_paper.toml",
                             ["simulation.method=dopri5", "simulation.rtol=1e-8", "simulation.horizon=2"])
    assert (scenario.method, scenario.rtol, scenario.atol, scenario.resolved_engine()) == ("dopri5", 1e-8, None, "flat")
    out = tmp_path / "run"
    assert main(["run", str(DIAGRAMS / "quadrotor_paper.toml"), "--set", "simulation.method=bs23", "--set",
                 "simulation.horizon=2", "--out", str(out)]) == EXIT_OK
    doc = json.loads((out / "metrics.json").read_text())
    assert (doc["engine"], doc["backend"], doc["method"], doc["diverged"]) == ("flat", "c", "bs23", False)
    assert main(["run", str(DIAGRAMS / "rip_paper.toml"), "--method", "dopri5", "--set", "simulation.horizon=1",
                 "--out", str(out)]) == EXIT_OK
    assert json.loads((out / "metrics.json").read_text())["method"] == "dopri5"
    assert main(["run", str(DIAGRAMS / "rip_paper.toml"), "--method", "dopri5", "--engine", "blocks", "--out",
                 str(tmp_path / "no")]) == EXIT_BAD_INPUT
    assert not (tmp_path / "no").exists()


# --------------------------------------------------------------------------- errors
def test_divergence_is_reported():
    """The printed sign of eq. 23/24 blows up (rk4 finds it too)."""
    net = paper.rip_network(settings=ControllerSettings(adaptive_sign="paper"))
    with pytest.raises(SimulationDivergedError) as rk4:
        simulate_flat(net, 25.0, backend="c")
    with pytest.raises(SimulationDivergedError) as bs23:
        simulate_flat(net, 25.0, method="bs23")
    assert bs23.value.time == pytest.approx(rk4.value.time, abs=0.05)


def test_a_collapsed_step_is_checked_at_its_trial_state(monkeypatch):
    """An accepted step swaps the state's two buffers instead of copying its new state; a step that collapses is
    checked at the trial state it left in the run's ``xn`` (a plant out of its domain says more than the collapse).
    That is the trial, not the accepted state, after an odd number of accepted steps (the buffers swapped) as after an
    even one: agent 3 pitches towards 90 degrees at three rates, whose collapses come after 98, 99 and 97 steps."""
    seen = []
    check = flat_adaptive.AdaptiveRun._check

    def record(self, code, X):
        if code == 4:  # STEP_UNDERFLOW
            seen.append((self.ad.accepted, self.arrays["xn"].copy(), X.copy()))
        check(self, code, X)

    monkeypatch.setattr(flat_adaptive.AdaptiveRun, "_check", record)
    net = paper.quadrotor_network()
    labels = simulate_flat(net, 1e-3, backend="numpy").state_labels
    for rate in (30.0, 32.0, 33.0):
        x0 = net.initial_state()
        x0[labels.index("plant3_theta")], x0[labels.index("plant3_thetadot")] = 1.5, rate
        with pytest.raises(SimulationDivergedError, match="step fell below 1e-10 s"):
            simulate_flat(net, 0.2, x0=x0, method="dopri5")
    assert len(seen) == 3 and {accepted % 2 for accepted, _, _ in seen} == {0, 1}
    for _, trial, state in seen:  # the collapsing step's trial, blown up far from the state it started from
        assert np.abs(trial - state).max() > 1.0


def test_domain_edge_and_singular_phi_are_reported():
    net = paper.quadrotor_network()
    labels = simulate_flat(net, 1e-3, backend="numpy").state_labels
    x0 = net.initial_state()
    x0[labels.index("plant3_theta")] = 1.5
    x0[labels.index("plant3_thetadot")] = 30.0
    with pytest.raises(SimulationDivergedError, match=r"\|theta\| = .* reached 1.571") as rk4:
        simulate_flat(net, 0.2, x0=x0, backend="c")
    # theta reaches pi/2, where the model's 1 / cos(theta) blows up: the step collapses on the way there
    collapsed = r"step fell below 1e-10 s .* largest error in (plant|afsmc)3_"
    with pytest.raises(SimulationDivergedError, match=collapsed) as info:
        simulate_flat(net, 0.2, x0=x0, method="dopri5")
    assert info.value.agent == 3 and 0 < info.value.time <= rk4.value.time
    x0 = net.initial_state()
    x0[labels.index("plant2_z")] = 9.81 / 4  # the autopilot's thrust is exactly zero: Phi = 0 at t = 0
    with pytest.raises(SingularPhiError, match=r"agent 2: Phi is singular \(det = 0\)") as info:
        simulate_flat(net, 0.2, x0=x0, method="bs23")
    assert info.value.time == 0.0


@pytest.mark.parametrize("kwargs,error,match", [
    (dict(method="rk45"), ValueError,
     "unknown integration method 'rk45'; choose one of: rk4, bs23, dopri5, bdf, radau"),
    (dict(rtol=1e-6), ValueError, "rtol set the adaptive methods' error control; method='rk4' takes a fixed step"),
    (dict(method="bs23", backend="numpy"), ValueError, "the numpy backend integrates with method='rk4' only"),
    (dict(method="bs23", rtol=0.0), ValueError, "rtol must be positive and finite, got 0.0"),
    (dict(method="dopri5", atol=float("nan")), ValueError, "atol must be positive and finite, got nan"),
    (dict(method="dopri5", max_step=-1.0), ValueError, "max_step must be positive and finite (or inf), got -1.0"),
    (dict(method="bs23", output_step=0.0), ValueError, "output_step must be positive and finite, got 0.0"),
])
def test_bad_options_are_refused(kwargs, error, match):
    with pytest.raises(error, match=match.replace("(", r"\(").replace(")", r"\)")):
        simulate_flat(paper.rip_network(), 0.1, **kwargs)


def test_max_step_caps_the_steps():
    net = paper.quadrotor_network()
    free = simulate_flat(net, 1.0, output_step=0.1, method="dopri5", max_step=math.inf)
    capped = simulate_flat(net, 1.0, output_step=0.1, method="dopri5", max_step=2e-4)
    assert free.steps < 200 and capped.steps >= 5000
    assert np.abs(positions(free) - positions(capped)).max() < 1e-6


def test_without_a_compiler_runs_say_so(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "no-such-compiler")
    with pytest.raises(CompiledBackendError, match="no C compiler: 'no-such-compiler' is not installed"):
        simulate_flat(paper.rip_network(), 0.1, method="bs23")
    from afsmc_blocks.app.run import run_scenario

    scenario = load_scenario(DIAGRAMS / "rip_paper.toml", ["simulation.method=bs23", "simulation.horizon=0.1"])
    with pytest.raises(CompiledBackendError, match="no C compiler"):
        run_scenario(scenario)


def test_adaptive_methods_refuse_pade_networks_and_the_block_engine():
    with pytest.raises(CompiledBackendError, match="Padé links.*use method='rk4'"):
        simulate_flat(paper.rip_network(delay_model="pade", pade_order=2), 0.1, method="bs23")
    with pytest.raises(ValueError, match="the block engine integrates with method='rk4'"):
        simulate(paper.rip_network(), 0.1, engine="blocks", method="bs23")


@pytest.mark.parametrize("overrides,match", [
    (["simulation.method=rk45"], "simulation.method"),
    (["simulation.rtol=1e-6"], "simulation.rtol: sets the error control of an adaptive method"),
    (["simulation.method=bs23", "simulation.engine=blocks"], "simulation.method: 'bs23' is an adaptive method"),
    (["simulation.method=bs23", "simulation.atol=-1"], "simulation.atol"),
])
def test_bad_scenario_methods_are_refused(overrides, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(DIAGRAMS / "quadrotor_paper.toml", overrides)


def _positions(result):
    """The state columns of the positions (x, y)."""
    return [k for k, label in enumerate(result.state_labels) if label.split("_", 1)[1] in ("x", "y")]


# --------------------------------------------------------------------------- link models (docs/theory.md §10.9)
@pytest.mark.parametrize("name", ["sinusoid", "table", "sampled-zero-delay"])
def test_the_adaptive_methods_agree_with_a_fine_rk4(name):
    """Where the fixed step keeps its order (varying delays, sends and arrivals on steps) RK4 at 0.25 ms is within
    1e-8 of dopri5 and bs23 at tight tolerances, in the positions."""
    net = quadrotors_with(link_models()[name])
    rk4 = simulate(net, 1.5, engine="flat", backend="c", dt=2.5e-4, output_step=0.01)
    for method in ("dopri5", "bs23"):
        adaptive = simulate(net, 1.5, engine="flat", method=method, rtol=1e-11, atol=1e-13, output_step=0.01)
        assert np.abs(adaptive.states[:, _positions(rk4)] - rk4.states[:, _positions(rk4)]).max() < 1e-8, method


def test_random_arrivals_make_rk4_first_order_and_the_adaptive_methods_step_onto_them():
    """Arrivals between steps: RK4 integrates a jump inside a step and converges at first order to what dopri5 and
    bs23, which land on every arrival, agree on."""
    net = quadrotors_with(link_models()["uniform-fifo-loss"])
    dopri5 = simulate(net, 1.5, engine="flat", method="dopri5", rtol=1e-11, atol=1e-13, output_step=0.01)
    bs23 = simulate(net, 1.5, engine="flat", method="bs23", rtol=1e-11, atol=1e-13, output_step=0.01)
    pos = _positions(dopri5)
    assert np.abs(dopri5.states[:, pos] - bs23.states[:, pos]).max() < 1e-9
    errors = [np.abs(simulate(net, 1.5, engine="flat", backend="c", dt=dt, output_step=0.01).states[:, pos]
                     - dopri5.states[:, pos]).max() for dt in (1e-3, 2.5e-4)]
    assert 2.5 < errors[0] / errors[1] < 8 and errors[1] < 1e-4, errors  # first order: 4x for a 4x smaller step
