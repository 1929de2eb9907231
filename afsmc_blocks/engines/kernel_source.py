"""The C source of the flat engine's kernel, generated per kind of agent from the symbolic definitions (sympy).

**What is generated.** One *kind* (:class:`~afsmc_blocks.engines.kinds.AgentKind`) per (plant,
structure of the controller settings, leader or follower) that occurs in the network. Its functions
evaluate one agent: ``own`` (the cascaded state, the measured signals and the model terms ``f1``,
``Jf``, ``Phi`` or ``G4``/``H4`` from the plant's symbolic definition), ``slide`` (``e``, ``s``),
``control`` (``u``, the adaptive derivatives, ``det Phi``), ``dyn`` (the plant's ``z_dot``) and
``domain``. The law is :func:`afsmc_blocks.law.symbolic.law_template`: the gains, the reference and the
graph weights are per-agent run-time parameters, the model terms are computed once by ``own``, and a
follower's neighbours are one virtual neighbour that delivers the weighted mean of what the agent
receives. Besides these, each kind has one ``block`` function: the whole evaluation of up to
:data:`LANES` agents of the kind at once (own terms, ``s``, its fuzzy basis, control and derivative in
one pass, every common subexpression computed once), in a loop over the agents that the compiler
vectorises, one agent per SIMD lane: its inputs and outputs are structures of arrays (value ``k`` of
lane ``l`` at ``k * LANES + l``), and exp, sin and cos are ``flat_math.h``'s, which vectorise
(``block_exact`` is the same code with libm's sin and cos, for the rare argument beyond
``AFSMC_TRIG_MAX``). The generated source depends on the plants and the settings structure only, never on N,
the graph, the gains or the delays. It goes in place of the ``AFSMC_KINDS`` line of the fixed file
``flat_engine.c`` (with ``fmus/afsmc_rk4.h``, ``fmus/afsmc_links.h`` and ``flat_math.h`` inlined);
:mod:`afsmc_blocks.engines.kernel` compiles
and caches it, so this module (and sympy) is imported only when a kernel is not in the cache.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import sympy as sp

from ..codegen.c_source import CPrinter, emit_stages
from ..errors import CompiledBackendError
from ..law.settings import GAIN_NAMES, ControllerSettings, settings_structure
from ..law.symbolic import ModelTerms, law_template
from ..plants.base import Plant
from .kinds import AgentKind

__all__ = ["kernel_source", "KernelSource", "block_layout"]

def block_layout(n: int, measured: int, plant_states: int, controller_states: int) -> dict:
    """Where a ``block`` function finds its inputs and puts its outputs: the first value of each part.

    Inputs: the plant state ``z``, the controller states ``th``, the sum of the received x-parts ``R`` and ``s``
    ``Rs``. Outputs: ``x``, ``w``, ``f1`` and ``Jf``, ``s``, ``e``, ``u``, the adaptive derivatives, ``det Phi``
    and ``max |Phi_ij|``, ``z_dot`` and the largest argument of sin or cos; ``in_size``, ``out_size``: the values
    per lane. ``flat_engine.c`` computes the same offsets (``BlockLayout``).

    Parameters
    ----------
    n : int
        Channels.
    measured, plant_states, controller_states : int
        The kind's ``w``, ``z`` and controller states.
    """
    sizes_in = {"z": plant_states, "th": controller_states, "R": 4 * n, "Rs": n}
    sizes_out = {"x": 4 * n, "w": measured, "terms": 2 * n, "s": n, "e": 4 * n, "u": n, "dth": controller_states,
                 "ds": 2, "zdot": plant_states, "big": 1}
    layout, at = {}, 0
    for name, size in sizes_in.items():
        layout[f"in_{name}"], at = at, at + size
    layout["in_size"], at = at, 0
    for name, size in sizes_out.items():
        layout[f"out_{name}"], at = at, at + size
    layout["out_size"] = at
    return layout

@dataclass(frozen=True)
class KernelSource:
    """A kernel's generated C source.

    Attributes
    ----------
    text : str
        The whole translation unit.
    shared : tuple of int
        Per kind: how many functions of the state its ``own`` computes for its ``dyn``.
    """

    text: str
    shared: tuple


class _KernelPrinter(CPrinter):
    """The kernel's printer: ``Max`` and ``Min`` as the inline ``afsmc_max``/``afsmc_min`` of
    ``flat_engine.c`` (fmax and fmin without a library call); symbols without a C name are collected
    in :attr:`missing`."""

    def __init__(self, names: dict):
        super().__init__(names)
        self.missing: set = set()

    def _print_Symbol(self, expr):
        if expr not in self.names:
            self.missing.add(str(expr))
        return super()._print_Symbol(expr)

    def _nested(self, name: str, args) -> str:
        if len(args) == 1:
            return self._print(args[0])
        return f"{name}({self._print(args[0])}, {self._nested(name, args[1:])})"

    def _print_Max(self, expr):
        return self._nested("afsmc_max", expr.args)

    def _print_Min(self, expr):
        return self._nested("afsmc_min", expr.args)


def _function(signature: str, stages, outputs: list[tuple[str, sp.Symbol]], names: dict, what: str) -> str:
    """A C function computing ``stages`` (CSE per stage) and storing ``outputs`` (C target, symbol)."""
    printer = _KernelPrinter(dict(names))
    lines = [f"static void {signature} {{", *emit_stages(stages, printer)]
    if printer.missing:
        raise CompiledBackendError(f"{what} uses symbols the compiled backend has no value for: "
                                   f"{', '.join(sorted(printer.missing))}")
    lines += [f"    {target} = {printer.names[sym]};" for target, sym in outputs]
    return "\n".join(lines + ["}", ""])


def _outputs(name: str, exprs) -> list[tuple[sp.Symbol, sp.Expr]]:
    """Assignments ``__<name>_<k> = exprs[k]``."""
    return [(sp.Symbol(f"__{name}_{k}"), sp.sympify(e)) for k, e in enumerate(exprs)]


@dataclass(frozen=True)
class _PlantCode:
    """The plant's functions of a kind (``own``, ``dyn``, ``domain``): the same for leaders and followers."""

    code: str
    shared: int


@dataclass(frozen=True)
class _PlantStages:
    """A plant's expressions as the kernel computes them (sympy): ``own``'s two stages and ``dyn``'s.

    Attributes
    ----------
    own : list of list of (Symbol, Expr)
        x, w and the functions of the state that ``z_dot`` shares (``sh``); then the model terms the settings use.
    outputs : list of (str, Symbol)
        ``own``'s outputs: C target and symbol.
    physics : list of (Symbol, Expr)
        ``z_dot`` in ``z``, ``u``, the true parameters, the assumed ones and ``sh``.
    own_names, dyn_names : dict
        C names of the inputs of ``own`` and ``dyn`` (arrays ``z``, ``pm``, ``pt``, ``u``, ``sh``).
    shared : list of Symbol
        The ``sh`` symbols.
    """

    own: list
    outputs: list
    physics: list
    own_names: dict
    dyn_names: dict
    shared: list


def _plant_stages(plant: Plant, phi_mode: str) -> _PlantStages:
    """What ``own`` and ``dyn`` compute for a plant (with the model terms ``phi_mode`` needs)."""
    d, n = plant.definition, plant.n
    p = [sp.Symbol(k) for k in plant.parameter_names]
    p_hat = [sp.Symbol(f"{k}_hat") for k in plant.parameter_names]
    terms = ModelTerms.of(n)
    where = terms.positions()

    # own: x = T(z) and w(z) with the assumed parameters, then the model terms the settings need
    used = [*terms.f1, *terms.jf]
    exprs = [*d.f1, *plant.Jf]
    if phi_mode == "model":
        used, exprs = used + list(terms.phi), exprs + list(plant.Phi)
    elif phi_mode == "exact":
        used, exprs = used + list(terms.g4) + list(terms.h4), exprs + list(plant.G4) + list(plant.H4)
    own_names = {**{z: f"z[{k}]" for k, z in enumerate(d.z)}, **{s: f"pm[{k}]" for k, s in enumerate(p)},
                 **{s: f"pm[{k}]" for k, s in enumerate(p_hat)}}
    # the functions of the state (sin, cos, ...) that z_dot needs and own can compute too: with the true
    # parameters only in z_dot, those of z and the assumed parameters; computed once, in own
    allowed = set(d.z) | set(p_hat)
    shared = sorted({f for e in d.z_dot for f in e.atoms(sp.Function) if f.free_symbols <= allowed}, key=sp.srepr)
    shared_symbols = [sp.Symbol(f"__sh_{k}") for k in range(len(shared))]
    own = [list(zip(d.x, d.x_of_z)) + list(zip(d.w, d.w_of_z)) + list(zip(shared_symbols, shared)),
           list(zip(used, exprs))]
    outputs = ([(f"x[{k}]", s) for k, s in enumerate(d.x)] + [(f"w[{k}]", s) for k, s in enumerate(d.w)]
               + [(f"terms[{where[s]}]", s) for s in used] + [(f"sh[{k}]", s) for k, s in enumerate(shared_symbols)])
    # the physics: true parameters p, the inner loops' assumed ones p_hat
    dyn_names = {**{z: f"z[{k}]" for k, z in enumerate(d.z)}, **{v: f"u[{k}]" for k, v in enumerate(d.u)},
                 **{s: f"pt[{k}]" for k, s in enumerate(p)}, **{s: f"pm[{k}]" for k, s in enumerate(p_hat)},
                 **{s: f"sh[{k}]" for k, s in enumerate(shared_symbols)}}
    physics = _outputs("zdot", [e.xreplace(dict(zip(shared, shared_symbols))) for e in d.z_dot])
    return _PlantStages(own, outputs, physics, own_names, dyn_names, shared_symbols)


def _plant_functions(plant: Plant, phi_mode: str) -> _PlantCode:
    """``own`` (x, w and the model terms ``phi_mode`` needs), ``dyn`` (z_dot) and ``domain`` of a plant."""
    d = plant.definition
    what = f"plant '{plant.name}'"
    stages = _plant_stages(plant, phi_mode)
    own = _function("own_@K@(const double *z, const double *pm, double *x, double *w, double *terms, double *sh)",
                    stages.own, stages.outputs, stages.own_names, what)
    dyn = _function("dyn_@K@(const double *z, const double *u, const double *pt, const double *pm, const double *sh, "
                    "double *zdot)", [stages.physics],
                    [(f"zdot[{k}]", lhs) for k, (lhs, _) in enumerate(stages.physics)], stages.dyn_names, what)
    bounds = [f"    if (!(fabs(z[{plant.state_names.index(b.state)}]) < {float(b.limit)!r})) return 1;"
              for b in d.domain]
    domain = "\n".join(["static int domain_@K@(const double *z) {", *bounds, "    (void)z;", "    return 0;", "}", ""])
    return _PlantCode(own + dyn + domain, shared=len(stages.shared))


def _law_names(plant: Plant, template, leader: bool, received) -> dict:
    """C names of the law template's inputs: x, the model terms, the weights, the constants ``g[k]`` and (a
    follower) what the virtual neighbour delivers, ``received[k]``."""
    n = plant.n
    law, terms = template.law, template.terms
    # (mapped when printing: substituting into the expressions would rebuild, and re-simplify, every Max)
    constants = {**{sp.Symbol(f"gain_{g}"): k for k, g in enumerate(GAIN_NAMES)},
                 **{sp.Symbol(f"ref_{k}"): len(GAIN_NAMES) + k for k in range(n)},
                 sp.Symbol("b_pin"): len(GAIN_NAMES) + n, sp.Symbol("a_1"): len(GAIN_NAMES) + n + 1}
    return {**{x: f"x[{k}]" for k, x in enumerate(plant.definition.x)},
            **{s: f"terms[{k}]" for s, k in terms.positions().items()},
            **{s: f"th[{k}]" for k, s in enumerate(law.states)}, **{s: f"g[{k}]" for s, k in constants.items()},
            **({} if leader else dict(zip(template.mean_packet, received)))}


def _law_functions(plant: Plant, settings: ControllerSettings, leader: bool) -> str:
    """``slide`` and ``control``: :func:`~afsmc_blocks.law.symbolic.law_template` printed in C (the virtual
    neighbour delivers ``R / d``)."""
    n = plant.n
    template = law_template(plant, settings, leader)
    law = template.law
    degree = f"g[{len(GAIN_NAMES) + n + 1}]"
    received = [f"(R[{k}] / {degree})" for k in range(4 * n)] + [f"(Rs[{k}] / {degree})" for k in range(n)]
    names = _law_names(plant, template, leader, received)
    what = f"the law for plant '{plant.name}'"
    sliding = _outputs("s", law.packet[4 * n:]) + _outputs("e", law.e)
    slide = _function("slide_@K@(const double *x, const double *terms, const double *R, const double *g, double *s, "
                      "double *e)", [sliding],
                      [(f"s[{k}]", lhs) for k, (lhs, _) in enumerate(sliding[:n])]
                      + [(f"e[{k}]", lhs) for k, (lhs, _) in enumerate(sliding[n:])], names, what)
    u, dth = _outputs("u", law.u), _outputs("dth", [*law.dtheta, *law.dxi])
    check = _outputs("ds", [law.phi.det(), sp.Max(*[sp.Abs(e) for e in law.phi])])
    control = _function("control_@K@(const double *x, const double *terms, const double *R, const double *Rs, "
                        "const double *th, const double *g, double *u, double *dth, double *ds)", [u + dth + check],
                        [(f"u[{k}]", lhs) for k, (lhs, _) in enumerate(u)]
                        + [(f"dth[{k}]", lhs) for k, (lhs, _) in enumerate(dth)]
                        + [(f"ds[{k}]", lhs) for k, (lhs, _) in enumerate(check)], names, what)
    return slide + control


class _BlockPrinter(_KernelPrinter):
    """The printer of a ``block`` function: exp, sin and cos as ``flat_math.h``'s (``exact``: libm's sin and cos),
    the arguments of sin and cos collected (:attr:`trig_arguments`), integer and half-integer powers as products
    and square roots (vectorised, where ``pow`` is a call)."""

    def __init__(self, names: dict, exact: bool):
        super().__init__(names)
        self.exact, self.trig_arguments = exact, []

    def _trig(self, name, expr):
        argument = self._print(expr.args[0])
        self.trig_arguments.append(argument)
        return f"{name if self.exact else 'afsmc_' + name}({argument})"

    def _print_sin(self, expr):
        return self._trig("sin", expr)

    def _print_cos(self, expr):
        return self._trig("cos", expr)

    def _print_exp(self, expr):
        return f"afsmc_exp({self._print(expr.args[0])})"

    def _print_Pow(self, expr):
        base, exponent = expr.base, expr.exp
        if exponent.is_Integer and 2 <= abs(int(exponent)) <= 4:
            product = "*".join([self.parenthesize(base, 50)] * abs(int(exponent)))
            return f"({product})" if exponent > 0 else f"(1.0/({product}))"
        if exponent.is_Rational and exponent.q == 2 and abs(exponent.p) in (1, 3):
            root = f"sqrt({self._print(base)})"
            value = root if abs(exponent.p) == 1 else f"({self.parenthesize(base, 50)}*{root})"
            return value if exponent > 0 else f"(1.0/{value})"
        return super()._print_Pow(expr)


_DECLARATION = re.compile(r"^(\s*)const double (\w+) = (.*?);(\s*/\*.*\*/)?$")
_IDENTIFIER = re.compile(r"\b[A-Za-z_]\w*\b")


def _in_names(expression: str, same: Mapping[str, str]) -> str:
    """``expression`` with each name that stands for another (``same``) written as that one."""
    return _IDENTIFIER.sub(lambda word: same.get(word.group(0), word.group(0)), expression)


def _values_once(lines: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """Straight-line declarations with every value computed once across the stages.

    The stages are reduced one at a time (:func:`~afsmc_blocks.codegen.c_source.emit_stages`), so a value an
    earlier stage has computed is computed again when a later one reaches it under another name: the block
    function's model terms take sin and cos of the cascaded state ``x``, which the plant's own stage has taken of
    ``z`` already (``x`` is ``z`` reordered). A declaration of a bare name makes it stand for that name; a
    declaration whose expression, in those names, was declared before becomes the earlier name. The values left are
    made by the same operations on the same values in the same order: the same bits.

    Returns
    -------
    list of str, dict
        The declarations (each still declared, the repeated ones as copies) and which name stands for which.
    """
    same: dict[str, str] = {}
    first: dict[str, str] = {}
    out = []
    for line in lines:
        match = _DECLARATION.match(line)
        if not match:
            out.append(line)
            continue
        indent, name, expression, comment = match.groups()
        expression = _in_names(expression, same)
        if _IDENTIFIER.fullmatch(expression):
            same[name] = same.get(expression, expression)
        elif expression in first:
            same[name] = expression = first[expression]
        else:
            first[expression] = name
        out.append(f"{indent}const double {name} = {expression};{comment or ''}")
    return out, same


def _block_function(plant: Plant, settings: ControllerSettings, leader: bool, exact: bool) -> str:
    """``block_@K@`` (or ``block_exact_@K@``): the whole evaluation of the agents of lanes ``lo .. hi`` of a block
    (:func:`block_layout`; parameters ``p``, value ``k`` of lane ``l`` at ``k * AFSMC_LANES + l``), one pass, every
    common subexpression of the stages computed once: x, w, the model terms, s and e, the fuzzy basis of s, u, the
    adaptive derivatives and the Phi check, z_dot."""
    from ..law.symbolic import symbolic_basis

    d, n = plant.definition, plant.n
    stages = _plant_stages(plant, settings.phi_mode)
    template = law_template(plant, settings, leader, sliding_symbols=True)
    law = template.law
    n_param = len(plant.parameter_names)
    layout = block_layout(n, len(d.w), len(d.z), len(law.states))

    def name(part, k, array="in"):
        return f"{array}[({layout[f'{array}_{part}'] + k}) * AFSMC_LANES + l]"

    degree = f"g{len(GAIN_NAMES) + n + 1}"
    received = [f"(R{k} / {degree})" for k in range(4 * n)] + [f"(Rs{k} / {degree})" for k in range(n)]
    law_names = {s: c.replace("[", "").replace("]", "") for s, c in _law_names(plant, template, leader,
                                                                               received).items()}
    own_names = {s: c.replace("[", "").replace("]", "") for s, c in stages.own_names.items()}
    # z_dot's parameters are the true ones, the same symbols as the model's in the rest: named apart
    true = {sp.Symbol(k): sp.Symbol(f"__true_{k}") for k in plant.parameter_names}
    true_names = {true[sp.Symbol(k)]: f"pt{j}" for j, k in enumerate(plant.parameter_names)}
    printer = _BlockPrinter({**own_names, **law_names, **true_names}, exact)
    sliding = list(zip(law.s_symbols, law.packet[4 * n:])) + _outputs("e", law.e)
    basis = [(w, b) for k in range(n)
             for w, b in zip(law.w_symbols[k * settings.basis.size:(k + 1) * settings.basis.size],
                             symbolic_basis(law.s_symbols[k], settings, safe=True))]
    u, dth = _outputs("u", law.u), _outputs("dth", [*law.dtheta, *law.dxi])
    check = _outputs("ds", [law.phi.det(), sp.Max(*[sp.Abs(e) for e in law.phi])])
    physics = [(lhs, e.xreplace({**dict(zip(d.u, [s for s, _ in u])), **true})) for lhs, e in stages.physics]
    terms = ModelTerms.of(n)
    body, same = _values_once(emit_stages([*stages.own, sliding, basis, u + dth + check, physics], printer,
                                          indent="        "))
    if printer.missing:
        raise CompiledBackendError(f"the block evaluation of plant '{plant.name}' uses symbols the compiled backend "
                                   f"has no value for: {', '.join(sorted(printer.missing))}")
    names = printer.names
    outputs = ([(name("x", k, "out"), s) for k, s in enumerate(d.x)]
               + [(name("w", k, "out"), s) for k, s in enumerate(d.w)]
               + [(name("terms", k, "out"), s) for k, s in enumerate([*terms.f1, *terms.jf])]
               + [(name("s", k, "out"), s) for k, s in enumerate(law.s_symbols)]
               + [(name("e", k, "out"), s) for k, (s, _) in enumerate(sliding[n:])]
               + [(name("u", k, "out"), s) for k, (s, _) in enumerate(u)]
               + [(name("dth", k, "out"), s) for k, (s, _) in enumerate(dth)]
               + [(name("ds", k, "out"), s) for k, (s, _) in enumerate(check)]
               + [(name("zdot", k, "out"), s) for k, (s, _) in enumerate(physics)])
    loads = ([f"        const double z{k} = {name('z', k)};" for k in range(len(d.z))]
             + [f"        const double th{k} = {name('th', k)};" for k in range(len(law.states))]
             + [f"        const double R{k} = {name('R', k)};" for k in range(4 * n)]
             + [f"        const double Rs{k} = {name('Rs', k)};" for k in range(n)]
             + [f"        const double pm{k} = p[({k}) * AFSMC_LANES + l];" for k in range(n_param)]
             + [f"        const double pt{k} = p[({n_param + k}) * AFSMC_LANES + l];" for k in range(n_param)]
             + [f"        const double g{k} = p[({2 * n_param + k}) * AFSMC_LANES + l];"
                for k in range(len(GAIN_NAMES) + n + 3)])
    arguments = dict.fromkeys(_in_names(a, same) for a in printer.trig_arguments)  # each value once
    big = " ".join(f"largest = afsmc_max(largest, fabs({a}));" for a in arguments)
    label = "exact_" if exact else ""
    lines = [f"static void block_{label}@K@(long lo, long hi, const double *restrict in, const double *restrict p, "
             "double *restrict out) {",
             *([] if exact else ["#pragma omp simd"]),
             "    for (long l = lo; l < hi; l++) {", *loads, *body,
             *[f"        {target} = {names[sym]};" for target, sym in outputs],
             "        double largest = 0.0;", *([f"        {big}"] if big and not exact else []),
             f"        {name('big', 0, 'out')} = largest;", "    }", "}", ""]
    return "\n".join(lines)


@dataclass(frozen=True)
class _KindCode:
    """The generated functions of one kind (names with the suffix ``@K@``) and its sizes."""

    code: str
    measured: int
    controller_states: int
    parameters: int
    shared: int
    plant_states: int


_GENERATED: dict = {}


def _remembered(key: tuple, keep, make):
    """``make()``, remembered under ``key`` in this process (generation takes seconds); ``keep`` is held
    with it, so that the ``id`` in the key stays valid."""
    if key not in _GENERATED:
        _GENERATED[key] = (keep, make())
    return _GENERATED[key][1]


def _kind_code(plant: Plant, settings: ControllerSettings, leader: bool) -> _KindCode:
    """The C functions of one kind of agent, named with the suffix ``@K@`` (replaced by the kind's index)."""
    plant_code = _remembered(("plant", id(plant), settings.phi_mode), plant,
                             lambda: _plant_functions(plant, settings.phi_mode))
    law_code = _remembered(("law", id(plant), settings_structure(settings), leader), plant,
                           lambda: _law_functions(plant, settings, leader))
    block_code = _remembered(("block", id(plant), settings_structure(settings), leader), plant,
                             lambda: _block_function(plant, settings, leader, exact=False)
                             + _block_function(plant, settings, leader, exact=True))
    role = "leader" if leader else "follower"
    header = (f"/* kind @K@: {plant.name}, {settings.variant}, phi_mode {settings.phi_mode}, adaptive sign "
              f"{settings.adaptive_sign}, {settings.basis.size} MFs, {role} */\n")
    return _KindCode(header + plant_code.code + law_code + block_code, measured=len(plant.definition.w),
                     controller_states=2 * plant.n * settings.basis.size, parameters=len(plant.parameter_names),
                     shared=plant_code.shared, plant_states=len(plant.definition.z))


def kernel_source(kinds: Sequence[AgentKind], template: str, headers: Mapping[str, str]) -> KernelSource:
    """The C source of a kernel: the generated functions of ``kinds``, their table and the engine.

    Parameters
    ----------
    kinds : sequence of AgentKind
        In the order of their indices in the table.
    template : str
        The text of ``flat_engine.c`` (the loops, with the ``AFSMC_KINDS`` line).
    headers : mapping of str to str
        The headers the template includes (``afsmc_rk4.h`` and ``afsmc_links.h`` from the FMU templates' folder,
        ``flat_math.h``), by name: each is inlined where the template includes it (one file to compile).

    Returns
    -------
    KernelSource
    """
    parts, table, shared = [], [], []
    for k, kind in enumerate(kinds):
        generated = _kind_code(kind.plant, kind.settings, kind.leader)
        shared.append(generated.shared)
        parts.append(generated.code.replace("@K@", str(k)))
        table.append(f"    {{own_{k}, slide_{k}, control_{k}, dyn_{k}, domain_{k}, block_{k}, block_exact_{k}, "
                     f"{generated.measured}, {generated.controller_states}, {generated.parameters}, "
                     f"{generated.plant_states}}},")
    generated = "\n".join(["/* generated by afsmc_blocks.engines.kernel from the symbolic definitions; do not edit */",
                           *parts, "static const Kind KINDS[] = {", *table, "};"])
    if "\nAFSMC_KINDS\n" not in template:
        raise CompiledBackendError("the kernel template lacks the AFSMC_KINDS line where the generated code goes")
    for name, text in headers.items():
        include = f'\n#include "{name}"\n'
        if include not in template:
            raise CompiledBackendError(f"the kernel template lacks the include of {name}")
        template = template.replace(include, "\n" + text + "\n")  # one file to compile
    return KernelSource(template.replace("\nAFSMC_KINDS\n", "\n" + generated + "\n"), tuple(shared))
