"""The flat engine's compiled (C) backend against its numpy backend and the block engine; its errors,
its compile cache, Ctrl-C; and the diagram that the flat engine never builds."""

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from afsmc_blocks import graph, paper, simulate, simulate_flat
from afsmc_blocks.cli import EXIT_BAD_INPUT, EXIT_OK, main
from afsmc_blocks.engines import flat_c, kernel, resolve_backend
from afsmc_blocks.engines.flat_model import FlatNetwork
from afsmc_blocks.engines.record import EVERY_STEP_SUMMARY, Record, plan_record
from afsmc_blocks.errors import CompiledBackendError, SimulationDivergedError, SingularPhiError
from afsmc_blocks.law.controllers import ControllerSettings
from afsmc_blocks.network.wiring import AgentSpec, build_network
from afsmc_blocks.plants import quadrotor, rip
from afsmc_blocks.scenario import load_scenario
from support import LINK_MODEL_NAMES, PLANT_SCENARIOS, link_models, quadrotors_with, random_tree_network

pytestmark = pytest.mark.skipif(kernel.compiler() is None, reason="no C compiler")

TOL = 1e-10  # different rounding of the same arithmetic (observed <= 1e-13 over these horizons)
HORIZON = 0.75  # past one delay (T = 0.5 s): the delayed packets are in play
DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"


def assert_backends_agree(net, t_final, *, blocks=False, **kwargs):
    """C against numpy (and the block engine): same grid, labels, work, ring, and values to TOL."""
    c = simulate_flat(net, t_final, backend="c", **kwargs)
    numpy = simulate_flat(net, t_final, backend="numpy", **kwargs)
    assert (c.backend, numpy.backend) == ("c", "numpy")
    assert c.history_bytes == numpy.history_bytes and c.rhs_evaluations == numpy.rhs_evaluations
    references = [numpy] + ([simulate(net, t_final, engine="blocks", **kwargs)] if blocks else [])
    for ref in references:
        assert c.output_labels == ref.output_labels and c.state_labels == ref.state_labels
        assert c.step == ref.step
        np.testing.assert_array_equal(c.t, ref.t)
        assert np.abs(c.states - ref.states).max() <= TOL
        assert np.abs(c.outputs - ref.outputs).max() <= TOL
    assert np.abs(c.states[-1] - c.states[0]).max() > 1e-2  # the network moved: the comparison says something
    return c, numpy


@pytest.mark.parametrize("builder", [paper.rip_network, paper.quadrotor_network], ids=["rip", "quadrotor"])
def test_c_backend_agrees_with_numpy_and_the_block_engine(builder):
    assert_backends_agree(builder(), HORIZON, blocks=True, output_step=0.01)


@pytest.mark.parametrize("name", LINK_MODEL_NAMES)
def test_c_backend_agrees_on_every_link_model(name):
    """Varying, random, lossy and sampled links (docs/theory.md §10.9): the same packets at the same instants."""
    assert_backends_agree(quadrotors_with(link_models()[name]), 0.4, output_step=0.01)


@pytest.mark.parametrize("builder,settings", [
    (paper.rip_network, dict(variant="conventional")),
    (paper.rip_network, dict(variant="conventional_k")),
    (paper.quadrotor_network, dict(variant="conventional")),
    (paper.quadrotor_network, dict(variant="conventional_k")),
    (paper.quadrotor_network, dict(phi_mode="exact")),
], ids=["rip-conventional", "rip-conventional_k", "quadrotor-conventional", "quadrotor-conventional_k",
        "quadrotor-phi-exact"])
def test_c_backend_agrees_on_the_controller_variants(builder, settings):
    assert_backends_agree(builder(settings=ControllerSettings(**settings)), HORIZON, output_step=0.01)


def test_c_backend_agrees_with_a_robust_model_and_per_agent_settings():
    """Fig. 7 (assumed inertias) plus one agent with its own gains and phi_mode: two kinds of follower,
    per-agent gains and parameters."""
    agents = [AgentSpec(quadrotor(), z0, model_parameters=paper.ROBUST_MODEL,
                        settings=ControllerSettings(c=4.0, gamma=0.5, phi_mode="exact") if k == 2 else None)
              for k, z0 in enumerate(paper.QUADROTOR_INITIAL)]
    net = build_network(graph.chain(3), agents, reference=[1.0, 1.0], delay=0.5)
    assert_backends_agree(net, HORIZON, output_step=0.01)


def test_c_backend_agrees_on_a_30_agent_random_tree_with_per_link_delays():
    """T in {0, 0.05, 0.1, 0.25} per link (T = 0: feedthrough links), per-agent true masses."""
    net = random_tree_network(30, seed=5, delays=[0.0, 0.05, 0.1, 0.25])
    assert 0.0 in net.delays.values()
    assert_backends_agree(net, 0.35, output_step=0.05)


def test_c_backend_agrees_with_zero_delays_on_a_cycle():
    """T = 0 on a bidirectional chain: the packets are exchanged in two phases, no fixed point needed."""
    agents = [AgentSpec(rip(), z0) for z0 in paper.RIP_INITIAL]
    net = build_network(graph.bidirectional_chain(3), agents, reference=[0.0], delay=0.0)
    assert_backends_agree(net, 0.5, output_step=0.01)


@pytest.mark.parametrize("name", PLANT_SCENARIOS)
def test_c_backend_agrees_on_the_new_plants(name):
    """The packaged scenario of each plant (chain, T = 0.5 s, the plant-scaled gains)."""
    assert_backends_agree(load_scenario(name).build(), HORIZON, output_step=0.01)


def _both_raise(net, t_final, error, match, **kwargs):
    raised = []
    for backend in ("numpy", "c"):
        with pytest.raises(error, match=match) as info:
            simulate_flat(net, t_final, backend=backend, **kwargs)
        raised.append(info.value)
    assert type(raised[0]) is type(raised[1])
    assert (raised[0].time, raised[0].agent, str(raised[0])) == (raised[1].time, raised[1].agent, str(raised[1]))
    return raised[1]


def test_divergence_is_reported_with_the_same_time_and_agent():
    """The printed sign of eq. 23/24 blows up within a step: the controller sees non-finite signals."""
    net = paper.rip_network(settings=ControllerSettings(adaptive_sign="paper"))
    error = _both_raise(net, 25.0, SimulationDivergedError, "non-finite signals reached the controller")
    assert 0 < error.time < 25.0


def test_domain_violation_is_reported_with_the_same_time_and_agent():
    net = paper.quadrotor_network()
    x0 = net.initial_state()
    labels = simulate_flat(net, 1e-3, backend="numpy").state_labels
    x0[labels.index("plant3_theta")] = 1.5
    x0[labels.index("plant3_thetadot")] = 30.0
    error = _both_raise(net, 0.2, SimulationDivergedError, r"\|theta\| = .* reached 1.571", x0=x0)
    assert error.agent == 3 and 0 < error.time < 0.01


def test_singular_phi_is_reported_with_the_same_time_agent_and_message():
    """Agent 2 at the altitude where the autopilot's thrust is exactly zero: Phi = 0 at t = 0."""
    net = paper.quadrotor_network()
    x0 = net.initial_state()
    labels = simulate_flat(net, 1e-3, backend="numpy").state_labels
    x0[labels.index("plant2_z")] = 9.81 / 4  # kz_p (z_ref - z) = -g exactly
    error = _both_raise(net, 0.2, SingularPhiError, r"agent 2: Phi is singular \(det = 0\)", x0=x0)
    assert error.time == 0.0


def test_unsupported_networks_and_missing_compiler(monkeypatch):
    pade = paper.rip_network(delay_model="pade", pade_order=2)
    with pytest.raises(CompiledBackendError, match="backend='c' cannot run this network: the network has Padé links"):
        simulate_flat(pade, 0.1, backend="c")
    assert simulate_flat(pade, 0.01, backend="auto").backend == "numpy"
    assert simulate(pade, 0.01, engine="flat").backend == "numpy"
    with pytest.raises(ValueError, match="unknown flat-engine backend 'gpu'; choose one of: auto, numpy, c"):
        simulate_flat(paper.rip_network(), 0.1, backend="gpu")
    with pytest.raises(ValueError, match="the block engine has no backends"):
        simulate(paper.rip_network(), 0.1, engine="blocks", backend="c")
    monkeypatch.setenv("CC", "no-such-compiler")
    net = paper.rip_network()
    with pytest.raises(CompiledBackendError, match="no C compiler: 'no-such-compiler' is not installed"):
        simulate_flat(net, 0.1, backend="c")
    assert resolve_backend(net) == "numpy" and simulate_flat(net, 0.01).backend == "numpy"


def test_the_kernel_refuses_agents_whose_states_do_not_follow_each_other():
    """The kernel forms, copies and checks each agent's states X[z_off .. c_off + nc) in one piece, and takes the
    largest error ratio agent by agent in state order: a layout with the controller states before the plant's is
    refused, not integrated with states left out."""
    model = FlatNetwork(paper.quadrotor_network(), None)
    kernel.KernelNetwork(model, 1e-3)  # build_network's layout
    group = model.groups[0]
    group.z, group.c = group.c, group.z
    with pytest.raises(CompiledBackendError, match="plant then controller, do not follow each other in agent order"):
        kernel.KernelNetwork(model, 1e-3)


def test_kernels_are_cached_and_do_not_depend_on_the_network_size(tmp_path, monkeypatch):
    monkeypatch.setenv("AFSMC_CACHE_DIR", str(tmp_path))
    small = paper.rip_network()
    first = simulate_flat(small, 0.05, backend="c")
    libraries = sorted(tmp_path.glob("*.so"))
    assert len(libraries) == 1 and libraries[0].with_suffix(".c").is_file()

    def no_compiler(*args, **kwargs):
        raise AssertionError(f"gcc ran again: {args}")

    monkeypatch.setattr(subprocess, "run", no_compiler)
    again = simulate_flat(small, 0.05, backend="c")
    np.testing.assert_array_equal(again.states, first.states)
    # more agents, other gains, delays and graph: the same kinds, so the same kernel
    agents = [AgentSpec(rip(), {"q1": 0.02 * k}) for k in range(12)]
    larger = build_network(graph.random_spanning_tree(12, seed=3), agents, reference=[0.0], delay=0.3,
                           settings=ControllerSettings(c1=4.0, c=2.0, gamma=0.5))
    assert simulate_flat(larger, 0.05, backend="c").backend == "c"
    assert sorted(tmp_path.glob("*.so")) == libraries


def test_ctrl_c_keeps_the_finished_chunks(monkeypatch):
    net = paper.rip_network()
    full = simulate_flat(net, 0.5, output_step=0.01, backend="c")
    calls = []

    def planner():
        def chunk(done):  # asked before each C call: Ctrl-C arrives before the third
            calls.append(done)
            if len(calls) == 3:
                raise KeyboardInterrupt
            return 37
        return chunk

    monkeypatch.setattr(flat_c, "chunk_planner", planner)
    with pytest.warns(UserWarning, match="simulation interrupted at t = "):
        part = simulate_flat(net, 0.5, output_step=0.01, backend="c")
    done = calls[2]  # two chunks finished
    assert part.interrupted and part.rhs_evaluations == 4 * done + 1
    assert len(part.t) == len(range(0, done, 10)) and 0 < part.t[-1] < 0.5
    np.testing.assert_array_equal(part.states, full.states[:len(part.t)])


def test_a_summary_run_makes_no_output_labels_and_keeps_the_parameters_of_each_agent():
    """Recording the summary only, the kernel never makes the labels of every output (millions at 10^5 agents);
    its parameter rows, filled group by group, are each agent's own (the masses differ agent by agent)."""
    agents = [AgentSpec(quadrotor(), {"x": 0.1 * k}, parameters={"m": 2.0 + 0.1 * k}) for k in range(6)]
    model = FlatNetwork(build_network(graph.star(6), agents, reference=[1.0, 1.0], delay=0.1), None)
    bound = kernel.KernelNetwork(model, 1e-3, plan=plan_record(model, Record.of("summary")))
    assert "output_labels" not in vars(model) and bound.every_step_labels == list(EVERY_STEP_SUMMARY)
    rows = bound.prm.reshape(6, -1)
    masses = [g.p_true[g.law.plant.parameter_names.index("m")] for g in model.groups]
    for g, m in zip(model.groups, masses):
        np.testing.assert_array_equal(rows[g.rows, g.law.plant.parameter_names.index("m") + len(
            g.law.plant.parameter_names)], m)
    assert sorted(np.concatenate(masses)) == [2.0 + 0.1 * k for k in range(6)]


def test_the_flat_engine_never_builds_the_diagram():
    net = paper.quadrotor_network()
    x0 = net.initial_state()
    for backend in ("c", "numpy"):
        result = simulate_flat(net, 0.01, backend=backend, x0=x0)
    assert not net.has_system  # nor did initial_state()
    assert net.system.state_labels == result.state_labels and net.system.output_labels == result.output_labels
    assert net.has_system and net.system is net.system
    np.testing.assert_array_equal(x0, net.initial_state())


def test_cli_runs_the_flat_engine_with_a_chosen_backend(tmp_path):
    scenario = str(DIAGRAMS / "rip_paper.toml")
    out = tmp_path / "run"
    short = ["--set", "simulation.horizon=0.2"]
    assert main(["run", scenario, "--out", str(out), "--engine", "flat", "--backend", "c", *short]) == EXIT_OK
    doc = json.loads((out / "metrics.json").read_text())
    assert (doc["engine"], doc["backend"]) == ("flat", "c")
    assert main(["run", scenario, "--out", str(out), "--engine", "blocks", "--backend", "c", *short]) == EXIT_BAD_INPUT


def test_the_block_function_takes_each_sin_cos_and_exp_of_a_value_once():
    """The block function's stages are reduced one at a time: its model terms take sin and cos of the cascaded state,
    which the plant's stage has taken of the same states already; the generated code takes each once."""
    bound = kernel.KernelNetwork(FlatNetwork(paper.quadrotor_network(), None), 1e-3)
    source = bound.kernel.path.with_suffix(".c").read_text()
    body = source[source.index("static void block_0("):]
    body = body[:body.index("\n}\n")]
    same = {}  # a value declared as another name is that name's
    for name, other in re.findall(r"const double (\w+) = ([A-Za-z_]\w*);", body):
        same[name] = same.get(other, other)
    calls = [(function, re.sub(r"\b\w+\b", lambda word: same.get(word.group(0), word.group(0)), argument))
             for function, argument in re.findall(r"afsmc_(sin|cos|exp)\(([^()]*)\)", body)]
    assert len(calls) >= 12 and {name for name, _ in calls} == {"sin", "cos", "exp"}
    assert len(set(calls)) == len(calls), sorted(call for call in calls if calls.count(call) > 1)


@pytest.mark.parametrize("method", ["bs23", "dopri5"])
def test_the_kernel_without_avx512_gives_the_bits_of_the_native_one(method, monkeypatch):
    """With AVX-512 the adaptive step moves agents into and out of the SIMD lanes by transposes in registers and
    searches the error ratios of all lanes at once; without it (another machine) scalar loops do: the same bits.
    On a both-ways ring every agent receives two packets; 19 quadrotors make two full blocks of 8 and a short one."""
    rng = np.random.default_rng(3)
    agents = [AgentSpec(quadrotor(), {"x": rng.uniform(-0.5, 0.5), "y": rng.uniform(-0.5, 0.5),
                                      "phi": rng.uniform(-0.02, 0.02)}) for _ in range(19)]
    net = build_network(graph.ring(19, both_ways=True), agents, reference=[1.0, 1.0], delay=0.05)
    record = Record.of(["x1", "u", "s", "summary", "states", "links"], agents=(1, 2, 9, 19))

    def run():
        return simulate_flat(net, 0.3, backend="c", method=method, output_step=0.01, record=record, threads=1,
                             rtol=1e-9, atol=1e-9)

    native = run()
    monkeypatch.setattr(kernel, "NATIVE_FLAG", "-mno-avx512f")  # the portable build: another cache key
    portable = run()
    assert native.steps > 20 and native.every_step.t.size == native.steps + 1
    np.testing.assert_array_equal(portable.outputs, native.outputs)
    np.testing.assert_array_equal(portable.states, native.states)
    np.testing.assert_array_equal(portable.every_step.outputs, native.every_step.outputs)
    assert (portable.steps, portable.rejected_steps) == (native.steps, native.rejected_steps)
