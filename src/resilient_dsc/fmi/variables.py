"""The FMU's variables: one :class:`Variable` per scalar, value reference = position in the
model's ``r[]`` array (see :mod:`resilient_dsc.fmi.model_description`).

:func:`gain_parameters` lists subsystem ``i``'s gains as FMI parameters named after the paper's
symbols (``D1``, ``b1_2``, ``alpha1_3``, ``kappa1_2``, ...) with the C statement that copies
each into the law's gains struct (:func:`resilient_dsc.export_c.generator.law_code`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..control.gains import DominationGains, Gains, ProposedGains
from ..expr import variables_of


@dataclass(frozen=True)
class Variable:
    """One FMI 2.0 ``ScalarVariable`` of type Real."""

    name: str
    causality: str  #: parameter, input, output or local
    variability: str  #: fixed, continuous or discrete
    initial: str | None  #: exact, calculated or None (inputs)
    description: str
    start: float | None = None
    unit: str | None = None
    derivative_of: str | None = None  #: name of the state this is the derivative of
    #: names of the states/inputs an output or derivative depends on (model structure)
    depends: tuple[str, ...] = field(default=())


def parameter(name: str, value: float, description: str, unit: str | None = None) -> Variable:
    return Variable(name, "parameter", "fixed", "exact", description, float(value), unit)


@dataclass(frozen=True)
class GainParameters:
    """Subsystem ``i``'s gains as parameters, and the C that fills ``{p}gains`` from ``r[]``."""

    variables: tuple[Variable, ...]
    fill: tuple[str, ...]  #: C statements with ``{g}`` (struct pointer) and ``{r}`` slots


def derivative_variables(plant, u_depends=None) -> list[Variable]:
    """The variables ``der(x_i,j)`` of (1), each with what it depends on: the states and inputs
    its psi reads, and ``x_i,j+1`` (``u_i`` for the last state). ``u_depends[i-1]``: what
    ``u_i`` stands for where it is computed inside the model (the closed loop's controller
    states and output); None: ``u_i`` is an input."""
    derivs: list[Variable] = []
    for i, sub in enumerate(plant.subsystems, 1):
        for j, e in enumerate(sub.psi, 1):
            deps = {v for v in variables_of(e) if v != "t"}
            deps.add(f"x{i}_{j + 1}" if j < sub.n else f"u{i}")
            if u_depends is not None and f"u{i}" in deps:
                deps.discard(f"u{i}")
                deps.update(u_depends[i - 1])
            derivs.append(
                Variable(
                    f"der(x{i}_{j})",
                    "local",
                    "continuous",
                    "calculated",
                    f"d x_{i},{j} / dt of (1)",
                    derivative_of=f"x{i}_{j}",
                    depends=tuple(sorted(deps)),
                )
            )
    return derivs


def gain_parameters(gains: Gains, i: int) -> GainParameters:
    """The parameters of subsystem ``i``'s law with their start values (docs/method.md §2, §6).

    The C statements reference parameter values as ``R[name]`` placeholders, resolved by the
    caller to ``r[vr]``.
    """
    vs: list[Variable] = []
    fill: list[str] = []

    def scalar(name, member, value, text, unit=None):
        vs.append(parameter(name, value, text, unit))
        fill.append(f"g->{member} = R[{name}];")

    def vector(stem, member, values, text, first=1, unit=None):
        for j, v in enumerate(values, first):
            vs.append(parameter(f"{stem}{i}_{j}", v, text.format(j=j), unit))
            fill.append(f"g->{member}[{j - first}] = R[{stem}{i}_{j}];")

    def observer_start():
        for j, v in enumerate(gains.xhat0, 1):
            vs.append(parameter(f"xhat{i}_{j}_0", v, f"observer initial state xhat_{i},{j}(0)"))
            fill.append(f"g->xh0[{j - 1}] = R[xhat{i}_{j}_0];")

    if isinstance(gains, ProposedGains):
        n = gains.n
        scalar(f"D{i}", "D", gains.D, f"observer gain D_{i} >= 1 of (3)")
        vector("b", "b", gains.b, f"Hurwitz coefficient b_{i},{{j}} of the observer (3)")
        vector("alpha", "alpha", gains.alpha, f"control gain alpha_{i},{{j}} of (25), (30), (35)")
        vector(
            "kappa",
            "kappa",
            gains.kappa,
            f"filter time constant kappa_{i},{{j}} of (16)",
            first=2,
            unit="s",
        )
        scalar(f"delta{i}", "delta", gains.delta, f"smoothing constant delta_{i} of (35)")
        rho = gains.rho if gains.adaptive else 0.0
        scalar(f"rho{i}", "rho", rho, f"adaptation gain rho_{i} of (26) (0: nonadaptive)")
        scalar(f"sigma{i}", "sigma", gains.sigma, f"sigma-modification sigma_{i} of (26)")
        for j, v in enumerate(gains.k, 1):
            vs.append(parameter(f"k{i}_{j}", v, f"A2 bound k_{i},{j} used in H_{i} of (35)"))
        for m in range(1, n + 1):  # kbar_m = sum_(j=m..n) k_j, summed left to right as Python
            terms = " + ".join(f"R[k{i}_{j}]" for j in range(m, n + 1))
            fill.append(f"g->kbar[{m - 1}] = 0.0 + {terms};")
        observer_start()
        pihat0 = gains.Pihat0 if gains.adaptive else 0.0
        scalar(f"Pihat{i}_0", "pihat0", pihat0, f"initial adaptive gain Pihat_{i}(0) of (26)")
    elif isinstance(gains, DominationGains):
        scalar(f"L{i}", "L", gains.L, f"domination scaling gain L_{i} (docs/method.md §6)")
        vector("a", "a", gains.a, f"domination observer coefficient a_{i},{{j}}")
        vector("c", "c", gains.c, f"domination feedback coefficient c_{i},{{j}}")
        observer_start()
    else:  # pragma: no cover - Gains is a closed union
        raise TypeError(f"no FMU parameters for {type(gains).__name__}")
    return GainParameters(tuple(vs), tuple(fill))


def state_descriptions(kind: str, i: int, n: int) -> list[str]:
    """Descriptions of controller ``i``'s state entries (layout of control/laws.py)."""
    out = [f"observer state xhat_{i},{j} of (3)" for j in range(1, n + 1)]
    if kind != "domination":
        out += [f"filter state nubar_{i},{j} of (16)" for j in range(2, n + 1)]
        out += [f"adaptive gain Pihat_{i} of (26)"]
    return out
