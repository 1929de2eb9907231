"""The compiled kernel on several threads gives the same bits as on one: trajectories, samples, summaries, errors."""

import numpy as np
import pytest

from afsmc_blocks import AgentSpec, build_network, graph, simulate
from afsmc_blocks.engines.kernel import compiler, default_threads
from afsmc_blocks.engines.record import Record
from afsmc_blocks.errors import SimulationDivergedError, SingularPhiError
from afsmc_blocks.plants import quadrotor
from afsmc_blocks.scenario import ScenarioError, load_scenario

pytestmark = pytest.mark.skipif(compiler() is None, reason="needs a C compiler")

#: More agents than the kernel's smallest threaded loop (AFSMC_THREAD_MIN = 2048 in flat_engine.c).
N = 2600


def _network(kind: str, seed: int = 5, bad: int | None = None, shortest: float = 0.0):
    rng = np.random.default_rng(seed)
    agents = [AgentSpec(quadrotor(), {"x": rng.uniform(-0.5, 0.5), "y": rng.uniform(-0.5, 0.5),
                                      "phi": rng.uniform(-0.02, 0.02), "theta": rng.uniform(-0.02, 0.02)},
                        parameters={"m": 2.0 + 0.1 * (k % 3)}) for k in range(N)]
    if bad is not None:  # an agent that starts rolling fast and tips over within the run
        agents[bad - 1] = AgentSpec(quadrotor(), {"phi": 1.4, "phidot": 20.0})
    g = graph.star(N) if kind == "star" else graph.random_spanning_tree(N, seed=seed)
    delays = {(j, i): (shortest, 0.02, 0.05)[(i + j) % 3] for j, i, _ in g.edges}
    return build_network(g, agents, reference=[1.0, 1.0], delay=delays if kind == "tree" else 0.05)


@pytest.fixture(scope="module", params=["star", "tree"])
def network(request):
    return _network(request.param)


@pytest.mark.parametrize("method", ["rk4", "dopri5"])
def test_two_and_three_threads_give_the_bits_of_one(network, method):
    record = Record.of(["x1", "u", "s", "summary", "states", "links"], agents=(1, 2, 777, N))
    runs = [simulate(network, 0.08, engine="flat", backend="c", method=method, output_step=0.02, record=record,
                     threads=threads) for threads in (1, 2, 3)]
    assert runs[0].t.size == 5 and runs[0].outputs.shape[1] > 40
    for other in runs[1:]:
        np.testing.assert_array_equal(other.t, runs[0].t)
        np.testing.assert_array_equal(other.outputs, runs[0].outputs)
        np.testing.assert_array_equal(other.states, runs[0].states)
        assert (other.steps, other.rejected_steps, other.rhs_evaluations) == (runs[0].steps, runs[0].rejected_steps,
                                                                              runs[0].rhs_evaluations)


def test_a_run_that_fails_fails_the_same_way_on_any_number_of_threads():
    network = _network("star", bad=1999)  # a leaf of the star: only it tips over
    errors = []
    for threads in (1, 2):
        with pytest.raises(SimulationDivergedError) as info:
            simulate(network, 0.5, engine="flat", backend="c", output_step=0.1, record=Record.of("summary"),
                     threads=threads)
        errors.append(str(info.value))
    assert errors[0] == errors[1] and "agent 1999" in errors[0]


def test_threads_are_validated_and_have_a_default(monkeypatch):
    net = _network("star")
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="threads must be a whole number >= 1"):
            simulate(net, 0.01, engine="flat", threads=bad)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert default_threads() == 3
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert default_threads() >= 1
    assert load_scenario("quadrotor_paper", ["simulation.threads=2"]).threads == 2
    with pytest.raises(ScenarioError, match=r"simulation\.threads: must be > 0, got 0 \(a whole number in "
                                            r"\[1, 1024\]\)"):
        load_scenario("quadrotor_paper", ["simulation.threads=0"])


@pytest.fixture(scope="module", params=["star", "tree"])
def delayed_network(request):
    """Every link delayed (the tree's delays 0.01, 0.02 and 0.05 s): the adaptive steps are made agent by agent."""
    return _network(request.param, shortest=0.01)


def _by_agent_then_by_stage(monkeypatch, run):
    """What ``run()`` returns (the error, for a run that expects one) with the adaptive steps made agent by agent,
    then stage by stage (``flat_adaptive.STEPS_BY_AGENT``)."""
    from afsmc_blocks.engines import flat_adaptive

    results = []
    for by_agent in (True, False):
        monkeypatch.setattr(flat_adaptive, "STEPS_BY_AGENT", by_agent)
        results.append(run())
    return results


@pytest.mark.parametrize("method", ["bs23", "dopri5"])
@pytest.mark.parametrize("threads", [1, 2])
def test_steps_made_agent_by_agent_give_the_bits_of_steps_made_stage_by_stage(delayed_network, method, threads,
                                                                                 monkeypatch):
    """With every link delayed the kernel makes an adaptive step agent by agent (all of an agent's stages in a row);
    stage by stage (as with a T = 0 link) gives the same samples, states, steps and evaluations."""
    record = Record.of(["x1", "u", "s", "summary", "states", "links"], agents=(1, 2, 777, N))
    first, other = _by_agent_then_by_stage(monkeypatch, lambda: simulate(
        delayed_network, 0.08, engine="flat", backend="c", method=method, output_step=0.02, record=record,
        threads=threads))
    assert first.t.size == 5 and first.steps > 4 and first.every_step.t.size == first.steps + 1
    np.testing.assert_array_equal(other.outputs, first.outputs)
    np.testing.assert_array_equal(other.states, first.states)
    np.testing.assert_array_equal(other.every_step.t, first.every_step.t)  # the metric signals of every step
    np.testing.assert_array_equal(other.every_step.outputs, first.every_step.outputs)
    assert (other.steps, other.rejected_steps, other.rhs_evaluations) == (first.steps, first.rejected_steps,
                                                                          first.rhs_evaluations)


@pytest.mark.parametrize("threads", [1, 2])
def test_a_step_made_agent_by_agent_fails_as_one_made_stage_by_stage(threads, monkeypatch):
    failing_network = _network("star", bad=1999)  # a leaf of the star tips over

    def run():
        with pytest.raises(SimulationDivergedError) as info:
            simulate(failing_network, 0.5, engine="flat", backend="c", method="bs23", output_step=0.002,
                     record=Record.of("summary"), threads=threads)
        return info.value

    errors = _by_agent_then_by_stage(monkeypatch, run)
    assert str(errors[0]) == str(errors[1]) and "agent 1999" in str(errors[0])
    np.testing.assert_array_equal(errors[0].partial.outputs, errors[1].partial.outputs)
    assert errors[0].partial.t.size > 3


def test_a_step_whose_agent_fails_within_it_is_made_again_stage_by_stage(monkeypatch):
    """Agent 4 pitches towards 90 degrees so fast that a stage inside a step finds Phi singular: the step made agent
    by agent is made again stage by stage, which reports what it always has."""
    agents = [AgentSpec(quadrotor(), {"x": 0.1 * k}) for k in range(6)]
    agents[3] = AgentSpec(quadrotor(), {"theta": 1.55, "thetadot": 100.0})
    network = build_network(graph.star(6), agents, reference=[1.0, 1.0], delay=0.05)

    def run():
        with pytest.raises(SingularPhiError) as info:
            simulate(network, 0.3, engine="flat", backend="c", method="bs23", output_step=1e-4)
        return info.value

    errors = _by_agent_then_by_stage(monkeypatch, run)
    assert str(errors[0]) == str(errors[1]) and "agent 4: Phi is singular" in str(errors[0])
    assert errors[0].time == errors[1].time > 0
    np.testing.assert_array_equal(errors[0].partial.outputs, errors[1].partial.outputs)
    assert errors[0].partial.t.size >= 2


def test_a_collapsing_step_names_the_state_of_the_largest_error_as_stage_by_stage(monkeypatch):
    """Agent 11 of a star of 17 (the followers fill two blocks of the kernel's lanes) pitches towards 90 degrees, where
    the model's 1 / cos(theta) blows up: dopri5's step collapses. Made agent by agent, the error ratios of a whole
    block are searched in the lanes at once; stage by stage, agent after agent: both name the same state, at the same
    time."""
    agents = [AgentSpec(quadrotor(), {"x": 0.1 * k}) for k in range(17)]
    agents[10] = AgentSpec(quadrotor(), {"theta": 1.5, "thetadot": 30.0})
    network = build_network(graph.star(17), agents, reference=[1.0, 1.0], delay=0.05)

    def run():
        with pytest.raises(SimulationDivergedError, match=r"step fell below 1e-10 s .* largest error in "
                                                          r"(plant|afsmc)11_") as info:
            simulate(network, 0.2, engine="flat", backend="c", method="dopri5", output_step=0.01)
        return info.value

    errors = _by_agent_then_by_stage(monkeypatch, run)
    assert str(errors[0]) == str(errors[1]) and errors[0].agent == 11
    assert errors[0].time == errors[1].time > 0


@pytest.mark.parametrize("method", ["rk4", "dopri5"])
def test_link_models_give_the_bits_of_one_thread(method):
    """A star whose links vary, lose packets at random and sample (docs/theory.md §10.9): the kernel's loops over
    the modelled links run on the threads too, each link by the same operations. (The adaptive method steps onto
    every arrival of every link: its star has the smooth links only, whose arrivals are shared.)"""
    from afsmc_blocks.links.models import LinkModel

    base = _network("star")
    kinds = (LinkModel("sinusoid", T0=0.05, amplitude=0.01, frequency=2.0),
             LinkModel("uniform", Tmin=0.01, Tmax=0.03, sample_period=0.01, loss=0.2, seed=4),
             LinkModel("constant", T=0.02, sample_period=0.01, loss=0.2, seed=4))
    if method != "rk4":
        kinds = (kinds[0], LinkModel("constant", T=0.02, sample_period=0.01))
    delays = {(j, i): kinds[i % len(kinds)] for j, i, _ in base.graph.edges}
    network = build_network(base.graph, base.agents, reference=[1.0, 1.0], delay=delays)
    record = Record.of(["x1", "summary", "links"], agents=(1, 2, 3, 4, N))
    runs = [simulate(network, 0.06, engine="flat", backend="c", method=method, output_step=0.02, record=record,
                     threads=threads) for threads in (1, 2)]
    np.testing.assert_array_equal(runs[1].outputs, runs[0].outputs)
    np.testing.assert_array_equal(runs[1].states, runs[0].states)
    assert np.abs(runs[0].outputs[-1] - runs[0].outputs[0]).max() > 0
