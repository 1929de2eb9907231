"""A network of build_network as a jitcdde problem, written for jitcdde's speed (the benchmarks' independent solver).

jitcdde (G. Ansmann, "Efficiently and easily integrating differential equations with JiTCODE, JiTCDDE, and
JiTCSDE", Chaos 28, 043116, 2018) integrates ``y' = f(t, y, y(t - tau_1), ...)`` with the Bogacki-Shampine pair and
a cubic Hermite past, from symbolic ``f`` compiled to C. Its documentation's advice for large networks is followed
here: SymEngine expressions throughout (no sympy on the hot path), the common subexpressions found once per kind of
agent and passed as *helpers* (jitcdde computes each once per evaluation), no simplification and no sympy CSE at
compile time (``simplify=False, do_cse=False``), one anchor look-up per distinct delay
(``automatic_anchor_helpers``), chunks of one agent's code, and the default compiler flags
(``-O3 -ffast-math -march=native``).

The equations are the flat engine's (docs/theory.md §10, exact delays): a link ``j -> i`` of delay ``T`` delivers
``P_j(t - T)``, the packet agent ``j`` had at ``t - T``; its x-parts are functions of ``z_j(t - T)``, its ``s``
part needs what ``j`` received then, ``P_k(t - T - T_kj)``, whose x-parts are functions of ``z_k(t - T - T_kj)``
(``s`` depends on x-parts only: two levels). Before ``t = 0`` jitcdde's constant past ``z(0)`` gives the packets
``P(0)``, the flat engine's pre-history. A follower's neighbours act through the weighted mean ``R / d`` of their
packets (:func:`afsmc_blocks.law.symbolic.law_template`), so one template per kind of agent serves every
neighbourhood; the gains, reference, weights and parameters are inlined as numbers (the compiler folds them).

Per kind of agent (plant, settings, role, numbers), two templates in SymEngine with their common subexpressions
(``symengine.cse``): the *evaluation* (``z_dot`` and the adaptive derivatives from ``z``, the weights and the mean
packet) and the *packet* (``P`` from ``z`` and the mean of the x-parts received). An agent instantiates them by
substituting symbols for symbols: its state ``y(k)``, the helpers of the delayed states ``y(k, t - D)`` and of the
packets it receives; every common subexpression becomes a helper of its own. A delayed packet is one set of
helpers, shared by every receiver (the star's leader packet: once, not once per follower).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from unittest import mock

__all__ = ["JitcddeModel", "jitcdde_network"]


@dataclass
class JitcddeModel:
    """A jitcdde problem of a network and what building it took.

    Attributes
    ----------
    dde : jitcdde.jitcdde
        Not yet compiled.
    helpers : int
        Helpers (jitcdde's intermediate values) in all.
    helpers_per_agent : int
        Of the evaluation template of the largest kind (the chunk size).
    templates_s : float
        Seconds to derive and CSE the templates (SymEngine).
    instantiate_s : float
        Seconds to instantiate them for every agent and build the jitcdde object.
    """

    dde: object
    helpers: int
    helpers_per_agent: int
    templates_s: float
    instantiate_s: float


def _templates(network, i, labels):
    """The two templates of agent ``i``'s kind (SymEngine, CSE'd) and the symbols they are written in."""
    import symengine as se
    import sympy as sp

    from afsmc_blocks.law.settings import GAIN_NAMES
    from afsmc_blocks.law.symbolic import law_template

    spec, law = network.agents[i - 1], network.blocks[f"afsmc{i}"].role.law
    plant, settings, d = spec.plant, law.settings, spec.plant.definition
    n = plant.n
    senders = network.graph.neighbours(i)
    leader = not senders
    template = law_template(plant, settings, leader)
    terms = template.terms
    p_model = dict(zip(plant.parameter_names, law.p_model.tolist()))
    p_true = dict(zip(plant.parameter_names, plant.parameter_vector(spec.parameters).tolist()))
    numbers = {**{sp.Symbol(f"gain_{g}"): float(getattr(settings, g)) for g in GAIN_NAMES},
               **{sp.Symbol(f"ref_{k}"): float(r) for k, r in enumerate(network.reference)},
               sp.Symbol("b_pin"): float(network.graph.pinning[i - 1])}
    if not leader:
        numbers[sp.Symbol("a_1")] = float(sum(senders.values()))
    model_terms = dict(zip(terms.f1, d.f1)) | dict(zip(terms.jf, plant.Jf))
    if settings.phi_mode == "model":
        model_terms |= dict(zip(terms.phi, plant.Phi))
    elif settings.phi_mode == "exact":
        model_terms |= dict(zip(terms.g4, plant.G4)) | dict(zip(terms.h4, plant.H4))
    hat = {sp.Symbol(f"{k}_hat"): v for k, v in p_model.items()}
    model = {sp.Symbol(k): v for k, v in p_model.items()}
    cascaded = dict(zip(d.x, [e.xreplace(model | hat) for e in d.x_of_z]))
    cascaded |= dict(zip(d.w, [e.xreplace(model | hat) for e in d.w_of_z]))

    def in_z(expressions, parameters):
        """sympy -> SymEngine, the model terms, x and w written out in z, the parameters as numbers."""
        out = []
        for e in expressions:
            e = se.sympify(e)
            e = e.subs({se.sympify(k): se.sympify(v) for k, v in model_terms.items()})
            e = e.subs({se.sympify(k): se.Float(v) for k, v in (numbers | parameters).items()})
            e = e.subs({se.sympify(k): se.sympify(v) for k, v in cascaded.items()})
            out.append(e.subs({se.sympify(k): se.Float(v) for k, v in (model | hat).items()}))
        return out

    thrust = dict(zip(d.u, law_u := in_z(template.law.u, {})))
    true = {sp.Symbol(k): v for k, v in p_true.items()}
    z_dot = [se.sympify(e).subs({se.sympify(k): se.Float(v) for k, v in (true | hat).items()})
             .subs({se.sympify(k): v for k, v in thrust.items()}) for e in d.z_dot]
    del law_u
    evaluation = z_dot + in_z([*template.law.dtheta, *template.law.dxi], {})
    packet = in_z(template.law.packet, {})
    symbols = {"z": [se.sympify(s) for s in d.z], "th": [se.sympify(s) for s in template.law.states],
               "mean": [se.sympify(s) for s in template.mean_packet], "n": n}
    return se.cse(evaluation), se.cse(packet), symbols


def jitcdde_network(network, labels: list[str]) -> JitcddeModel:
    """The network as a jitcdde problem, not yet compiled (see the module docstring).

    Parameters
    ----------
    network : Network
        A network of build_network with constant exact delays.
    labels : list of str
        Its state labels (``SimulationResult.state_labels``): the flat engine's state layout.

    Returns
    -------
    JitcddeModel
    """
    import symengine as se
    from jitcdde import jitcdde, t, y

    from afsmc_blocks.law.settings import settings_key

    start = time.perf_counter()
    kinds, kind_of = {}, {}
    for i in range(1, network.n_agents + 1):
        spec, law = network.agents[i - 1], network.blocks[f"afsmc{i}"].role.law
        senders = network.graph.neighbours(i)
        key = (id(spec.plant), settings_key(law.settings), not senders, float(network.graph.pinning[i - 1]),
               float(sum(senders.values())), tuple(law.p_model.tolist()),
               tuple(spec.plant.parameter_vector(spec.parameters).tolist()))
        if key not in kinds:
            kinds[key] = _templates(network, i, labels)
        kind_of[i] = kinds[key]
    templates_s = time.perf_counter() - start

    start = time.perf_counter()
    helpers: list = []
    first = {i: labels.index(f"plant{i}_{network.agents[i - 1].plant.state_names[0]}")
             for i in range(1, network.n_agents + 1)}
    weights0 = {i: labels.index(f"afsmc{i}_theta_hat_NB[0]") for i in range(1, network.n_agents + 1)}
    delayed, packets = {}, {}

    def instantiate(cse, sub, tag):
        """The template's outputs for one agent: each common subexpression a helper named ``tag_k``."""
        replacements, reduced = cse
        sub = dict(sub)
        for k, (symbol, expr) in enumerate(replacements):
            helper = se.Symbol(f"{tag}_{k}")
            helpers.append((helper, expr.subs(sub)))
            sub[symbol] = helper
        return [e.subs(sub) for e in reduced]

    def state(i, D):
        """Agent i's plant state at t - D: y(k) now, else one helper per delayed state."""
        count = len(kind_of[i][2]["z"])
        if D == 0:
            return [y(first[i] + k) for k in range(count)]
        if (i, D) not in delayed:
            names = [se.Symbol(f"z{i}_d{round(D * 1e9)}_{k}") for k in range(count)]
            helpers.extend((name, y(first[i] + k, t - D)) for k, name in enumerate(names))
            delayed[(i, D)] = names
        return delayed[(i, D)]

    def mean(i, D, with_s):
        """What agent i receives at t - D, as the mean R / d of its neighbours' packets (5n, or 4n x-parts)."""
        senders = network.graph.neighbours(i)
        n = kind_of[i][2]["n"]
        size = 5 * n if with_s else 4 * n
        total = float(sum(senders.values()))
        parts = [packet(j, D + network.delays[(j, i)])[:size] for j in sorted(senders)]
        if len(parts) == 1 and float(next(iter(senders.values()))) == total:
            return parts[0]
        return [sum((se.Float(a / total) * p[k] for a, p in zip((senders[j] for j in sorted(senders)), parts)),
                    se.Integer(0)) for k in range(size)]

    def packet(j, D):
        """Helpers of agent j's packet at t - D (shared by every receiver)."""
        if (j, D) not in packets:
            _, template, symbols = kind_of[j]
            sub = dict(zip(symbols["z"], state(j, D)))
            if symbols["mean"]:
                sub |= dict(zip(symbols["mean"][:4 * symbols["n"]], mean(j, D, False)))
            values = instantiate(template, sub, f"p{j}_d{round(D * 1e9)}")
            names = [se.Symbol(f"P{j}_d{round(D * 1e9)}_{k}") for k in range(len(values))]
            helpers.extend(zip(names, values))
            packets[(j, D)] = names
        return packets[(j, D)]

    rhs = [None] * len(labels)
    per_agent = 0
    for i in range(1, network.n_agents + 1):
        template, _, symbols = kind_of[i]
        sub = dict(zip(symbols["z"], state(i, 0.0)))
        sub |= {s: y(weights0[i] + k) for k, s in enumerate(symbols["th"])}
        if symbols["mean"]:
            sub |= dict(zip(symbols["mean"], mean(i, 0.0, True)))
        before = len(helpers)
        values = instantiate(template, sub, f"a{i}")
        per_agent = max(per_agent, len(helpers) - before)
        nz = len(symbols["z"])
        rhs[first[i]:first[i] + nz] = values[:nz]
        rhs[weights0[i]:weights0[i] + len(values) - nz] = values[nz:]
    assert all(e is not None for e in rhs), "a state of the layout has no equation"
    delays = sorted({D for (_, D) in delayed})
    # the helpers are made in dependency order; jitcxde_common's own sort is recursive and quadratic (a
    # RecursionError from about a thousand helpers), so it is not run
    helpers, rhs = _named(helpers, rhs)
    with mock.patch("jitcdde._jitcdde.sort_helpers", list):
        dde = _anchors_only(jitcdde)(rhs, helpers=helpers, delays=delays, max_delay=max(delays),
                                      automatic_anchor_helpers=True, verbose=False)
    return JitcddeModel(dde, len(helpers), per_agent, templates_s, time.perf_counter() - start)



# ----------------------------------------------------------------------------- jitcdde's code generation, linear
# compile_C names every helper in a table (``self.substitutions``: helper -> ``get_f_helper(k)``, the k-th helper
# jitcdde computes) and substitutes the whole table into every helper and every entry of ``f``. SymEngine starts
# each substitution by copying the table, so the code generation is quadratic in the helpers: 67 s of CPU at
# N = 100, 1053 s at N = 300, hours at N = 1000, almost all of it these copies. The helpers are named here as jitcdde
# would name them, each expression substituted with the names it uses only, and jitcdde's table keeps the anchors
# (one per delay). The C jitcdde writes is the same text; its integration gives the same bits (checked at N = 30).
def _named(helpers: list, rhs: list) -> tuple[list, list]:
    """The helpers and equations with every helper written as jitcdde's ``get_f_helper(k)``."""
    import symengine as se

    get = se.Function("get_f_helper")
    index = {symbol: get(k) for k, (symbol, _) in enumerate(helpers)}

    def named(expression):
        used = {s: index[s] for s in expression.free_symbols if s in index}
        return expression.subs(used) if used else expression

    return [(symbol, named(expression)) for symbol, expression in helpers], [named(e) for e in rhs]


def _anchors_only(jitcdde_class):
    """jitcdde whose substitution table keeps only the anchors (its helpers already carry their names)."""

    class AnchorsOnly(dict):
        def __setitem__(self, key, value):
            if str(value).startswith("get_f_anchor_helper"):
                super().__setitem__(key, value)

    class Named(jitcdde_class):
        @property
        def substitutions(self):
            return self._named_substitutions

        @substitutions.setter
        def substitutions(self, table):
            self._named_substitutions = AnchorsOnly(table)

    return Named
